//! Trigger timing, concurrency and action laws of the executor (§4.3, §4.4).

use protocol::network::{Action, ActionKind, Network, StrategyFn, Vector, ROOT};
use protocol::scene::ChannelKind;
use worker::executor::{start_times, Executor, NetworkError};

const SENSORS: &[&str] = &["x", "x_dot", "theta", "theta_dot"];
const CHANNELS: &[(&str, ChannelKind)] = &[
    ("cart.force", ChannelKind::Effort),
    ("arm.target", ChannelKind::Target),
];

fn constant(name: &str, value: f64, priority: f64, duration: Option<f64>) -> Action {
    // A strategy on x with g = x reads x = 1 as 1: output = scale · F.
    Action {
        name: name.into(),
        channel: "cart.force".into(),
        priority,
        duration,
        kind: ActionKind::Strategy {
            input: "x".into(),
            input_norm: 1.0,
            function: StrategyFn::X,
            scale: value,
        },
    }
}

fn vector(source: &str, target: &str, magnitude: f64) -> Vector {
    Vector {
        source: source.into(),
        target: target.into(),
        magnitude,
    }
}

fn network(actions: Vec<Action>, vectors: Vec<Vector>) -> Network {
    Network {
        force_scale: 1.0,
        time_unit: 1.0,
        actions,
        vectors,
    }
}

#[test]
fn trigger_times_follow_magnitudes_and_durations() {
    let net = network(
        vec![
            constant("a", 1.0, 0.0, Some(2.0)),
            constant("b", 1.0, 0.0, Some(1.0)),
            constant("c", 1.0, 0.0, None),
            constant("d", 1.0, 0.0, None),
            constant("e", 1.0, 0.0, None),
            constant("orphan", 1.0, 0.0, None),
        ],
        vec![
            vector(ROOT, "a", 0.5), // a at 0.5 (root: magnitude in time units)
            vector("a", "b", 1.5),  // b at 0.5 + 1.5·2 = 3.5
            vector("b", "c", 0.0),  // c with b: 3.5
            vector("c", "d", 0.25), // continuous source, m < 1: 3.5 + 0.25·1
            vector("c", "e", 1.0),  // continuous source, m ≥ 1: never
            vector("a", "d", 1.0),  // d also waits for a's end: max(3.75, 2.5)
        ],
    );
    let starts = start_times(&net).unwrap();
    assert_eq!(
        starts,
        vec![Some(0.5), Some(3.5), Some(3.5), Some(3.75), None, None]
    );
}

#[test]
fn a_node_waits_for_every_input_and_cycles_never_fire() {
    let net = network(
        vec![
            constant("a", 1.0, 0.0, Some(1.0)),
            constant("b", 1.0, 0.0, Some(1.0)),
            constant("c", 1.0, 0.0, Some(1.0)),
        ],
        vec![
            vector(ROOT, "a", 0.0),
            vector("b", "a", 1.0),
            vector("a", "b", 1.0),
            vector("b", "c", 0.0),
        ],
    );
    assert_eq!(start_times(&net).unwrap(), vec![None, None, None]);
    let mut ex = Executor::new(&net, SENSORS, CHANNELS).unwrap();
    for k in 0..100 {
        assert_eq!(
            ex.step(f64::from(k) * 0.1, 0.1, &[1.0, 0.0, 0.0, 0.0])[0],
            0.0
        );
    }
}

#[test]
fn unknown_nodes_sensors_and_channels_are_errors() {
    let net = network(
        vec![constant("a", 1.0, 0.0, None)],
        vec![vector(ROOT, "zz", 0.0)],
    );
    assert_eq!(
        start_times(&net),
        Err(NetworkError::UnknownNode("zz".into()))
    );
    let mut a = constant("a", 1.0, 0.0, None);
    a.channel = "wing.flap".into();
    let e = Executor::new(&network(vec![a], vec![]), SENSORS, CHANNELS).unwrap_err();
    assert!(e.to_string().contains("`wing.flap`"), "{e}");
}

#[test]
fn running_actions_sum_on_effort_and_last_priority_wins_on_target() {
    let mut a = constant("a", 2.0, 5.0, Some(1.0));
    let b = constant("b", 3.0, 1.0, None);
    let mut hi = constant("hi", 7.0, 9.0, None);
    let mut lo = constant("lo", -7.0, -9.0, None);
    hi.channel = "arm.target".into();
    lo.channel = "arm.target".into();
    a.duration = Some(1.0);
    let net = network(
        vec![hi, a, b, lo],
        vec![
            vector(ROOT, "a", 0.0),
            vector(ROOT, "b", 0.5),
            vector(ROOT, "hi", 0.0),
            vector(ROOT, "lo", 0.0),
        ],
    );
    let mut ex = Executor::new(&net, SENSORS, CHANNELS).unwrap();
    let x1 = [1.0, 0.0, 0.0, 0.0];
    let dt = 0.1;
    let out: Vec<[f64; 2]> = (0..15)
        .map(|k| {
            let o = ex.step(f64::from(k) * dt, dt, &x1);
            [o[0], o[1]]
        })
        .collect();
    assert_eq!(out[0], [2.0, 7.0]); // a alone; hi (priority 9) writes after lo (-9)
    assert_eq!(out[4], [2.0, 7.0]);
    assert_eq!(out[5], [5.0, 7.0]); // b from 0.5 s (5·0.1 is 0.5 within 1e-9)
    assert_eq!(out[9], [5.0, 7.0]);
    assert_eq!(out[10], [3.0, 7.0]); // a ran [0, 1)
}

#[test]
fn strategy_pid_and_boxes_laws() {
    let strategy = Action {
        name: "s".into(),
        channel: "cart.force".into(),
        priority: 0.0,
        duration: None,
        kind: ActionKind::Strategy {
            input: "theta".into(),
            input_norm: 0.5,
            function: StrategyFn::X3,
            scale: 0.5,
        },
    };
    let mut net = network(vec![strategy], vec![vector(ROOT, "s", 0.0)]);
    net.force_scale = 20.0;
    let mut ex = Executor::new(&net, SENSORS, CHANNELS).unwrap();
    // 0.5 · 20 · (−0.25/0.5)³ = −1.25
    assert_eq!(ex.step(0.0, 0.02, &[0.0, 0.0, -0.25, 0.0])[0], -1.25);

    let pid = Action {
        name: "p".into(),
        channel: "cart.force".into(),
        priority: 0.0,
        duration: None,
        kind: ActionKind::Pid {
            input: "x".into(),
            setpoint: 1.0,
            kp: 2.0,
            ki: 10.0,
            kd: 0.5,
        },
    };
    let mut ex = Executor::new(
        &network(vec![pid], vec![vector(ROOT, "p", 0.0)]),
        SENSORS,
        CHANNELS,
    )
    .unwrap();
    let dt = 0.1;
    // e = 2: 2·2 + 10·(2·0.1) + 0.5·0 (no derivative on the first step)
    assert!((ex.step(0.0, dt, &[3.0, 0.0, 0.0, 0.0])[0] - 6.0).abs() < 1e-12);
    // e = 1: 2·1 + 10·(0.2 + 0.1) + 0.5·(1 − 2)/0.1
    assert!((ex.step(dt, dt, &[2.0, 0.0, 0.0, 0.0])[0] - 0.0).abs() < 1e-12);

    let mut right = vec![false; 162];
    right[1 + 3 + 27 + 54] = true; // the upright, centred, still box
    let boxes = Action {
        name: "b".into(),
        channel: "cart.force".into(),
        priority: 0.0,
        duration: None,
        kind: ActionKind::Boxes {
            partition: Default::default(),
            force: 10.0,
            right,
        },
    };
    let mut ex = Executor::new(
        &network(vec![boxes], vec![vector(ROOT, "b", 0.0)]),
        SENSORS,
        CHANNELS,
    )
    .unwrap();
    assert_eq!(ex.step(0.0, dt, &[0.0, 0.0, 0.0, 0.0])[0], 10.0);
    assert_eq!(ex.step(dt, dt, &[0.0, 0.0, -0.001, 0.0])[0], -10.0);
}
