//! The trigger-network rules (docs/trigger-networks.md, "Execution rules") on small networks,
//! with a fake actuator and no physics: trigger timing, signs and activations, fluent EX,
//! cycles, pruning, resets, priority and concurrency, and the action laws (§4.3, §4.4).

use protocol::network::ChannelKind;
use protocol::network::{Action, ActionKind, Network, Reset, StrategyFn, Subnetwork, Vector, ROOT};
use protocol::Job;
use worker::executor::{start_times, AxisCommand, Executor, NetworkError, Output};

const SENSORS: &[&str] = &["x", "x_dot", "theta", "theta_dot"];
const CHANNELS: &[(&str, ChannelKind)] = &[
    ("cart.force", ChannelKind::Effort),
    ("j1", ChannelKind::Target),
    ("j2", ChannelKind::Target),
];
/// The sensors every step reads: x = 1, so a strategy `g = x` outputs `scale · F`.
const X1: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

/// An effort action outputting `value` each step (a strategy on x = 1 with g = x, F = 1).
fn constant(name: &str, value: f64, priority: f64, duration: Option<f64>) -> Action {
    Action {
        name: name.into(),
        channel: "cart.force".into(),
        priority,
        duration,
        subnetwork: None,
        kind: ActionKind::Strategy {
            input: "x".into(),
            input_norm: 1.0,
            function: StrategyFn::X,
            scale: value,
        },
    }
}

/// A direct `hold` on `channel` with urgency `urgency` s (its duration t_a).
fn hold(name: &str, channel: &str, target: f64, urgency: f64) -> Action {
    Action {
        name: name.into(),
        channel: channel.into(),
        priority: 0.0,
        duration: None,
        subnetwork: None,
        kind: ActionKind::Hold {
            target,
            max_torque: 10.0,
            urgency,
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

fn subnetwork(name: &str, priority: f64) -> Subnetwork {
    Subnetwork {
        name: name.into(),
        priority,
        parent: None,
    }
}

fn network(actions: Vec<Action>, vectors: Vec<Vector>) -> Network {
    Network {
        force_scale: 1.0,
        time_unit: 1.0,
        subnetworks: Vec::new(),
        actions,
        resets: Vec::new(),
        vectors,
    }
}

/// A fake actuator: one joint angle per target channel that moves linearly to the commanded
/// angle so as to arrive when the urgency runs out, and a log of every step's outputs.
struct FakeActuator {
    angles: Vec<f64>,
    log: Vec<Vec<Output>>,
}

impl FakeActuator {
    /// Runs `steps` control steps of `dt` from t = 0.
    fn run(network: &Network, dt: f64, steps: u32) -> Self {
        let mut ex = Executor::new(network, SENSORS, CHANNELS).unwrap();
        let mut fake = FakeActuator {
            angles: vec![0.0; CHANNELS.len()],
            log: Vec::new(),
        };
        for k in 0..steps {
            let out = ex.step(f64::from(k) * dt, dt, &X1).to_vec();
            for (c, o) in out.iter().enumerate() {
                if let Output::Target(AxisCommand::Hold {
                    angle, remaining, ..
                }) = *o
                {
                    let share = if remaining <= dt { 1.0 } else { dt / remaining };
                    fake.angles[c] += (angle - fake.angles[c]) * share;
                }
            }
            fake.log.push(out);
        }
        fake
    }

    fn effort(&self, step: usize) -> f64 {
        self.log[step][0].effort()
    }

    /// The time left to arrive, commanded on target channel `c` at `step`.
    fn remaining(&self, step: usize, c: usize) -> f64 {
        match self.log[step][c] {
            Output::Target(AxisCommand::Hold { remaining, .. }) => remaining,
            ref other => panic!("channel {c} holds no angle: {other:?}"),
        }
    }

    /// The angle commanded on channel `c` at `step` (`None`: free).
    fn target(&self, step: usize, c: usize) -> Option<f64> {
        match self.log[step][c] {
            Output::Target(AxisCommand::Hold { angle, .. }) => Some(angle),
            Output::Target(AxisCommand::Free) => None,
            Output::Effort(_) => panic!("channel {c} is an effort channel"),
        }
    }
}

/// A source `a` (hold, urgency t_a = 2 s, started at t0 = 0.5 s by the root) and a target `b`
/// behind a vector of magnitude `m`: when `b` starts.
fn start_after(m: f64) -> Option<f64> {
    let net = network(
        vec![hold("a", "j1", 1.0, 2.0), hold("b", "j2", 1.0, 2.0)],
        vec![vector(ROOT, "a", 0.5), vector("a", "b", m)],
    );
    let starts = start_times(&net).unwrap();
    assert_eq!(starts[0], Some(0.5), "root vectors delay by |v| time units");
    starts[1]
}

#[test]
fn half_magnitude_fires_half_way_through_the_source() {
    // §4.3.2: |v| = 0.5, t_a = 2 s: b at t0 + 1 s.
    assert_eq!(start_after(0.5), Some(0.5 + 1.0));
    // Zero: together.
    assert_eq!(start_after(0.0), Some(0.5));
}

#[test]
fn unit_magnitude_fires_when_the_source_ends() {
    assert_eq!(start_after(1.0), Some(0.5 + 2.0));
}

#[test]
fn magnitude_above_one_waits_after_the_source_ends() {
    // |v| = 1.5: a delay of t_a·(|v| − 1) = 1 s = t_a/2 after the end.
    assert_eq!(start_after(1.5), Some(0.5 + 2.0 + 1.0));
}

#[test]
fn the_fake_actuator_sees_the_trigger_point_on_the_step_it_falls_on() {
    // b (on j2) starts at 1.5 s: not commanded on the step before, commanded from 1.5 s.
    let net = network(
        vec![hold("a", "j1", 0.6, 2.0), hold("b", "j2", -0.3, 2.0)],
        vec![vector(ROOT, "a", 0.5), vector("a", "b", 0.5)],
    );
    let fake = FakeActuator::run(&net, 0.1, 60);
    assert_eq!(fake.target(4, 1), None);
    assert_eq!(fake.target(5, 1), Some(0.6));
    assert_eq!(fake.target(5, 2), None);
    assert_eq!(fake.target(14, 2), None);
    assert_eq!(fake.target(15, 2), Some(-0.3));
    // a reached its target when its urgency ran out (0.5 + 2 s) and holds it after.
    assert!((fake.angles[1] - 0.6).abs() < 1e-12);
    assert!((fake.angles[2] + 0.3).abs() < 1e-12);
    assert_eq!(fake.target(59, 1), Some(0.6));
}

/// A job with the `channels` scene (no dynamics) and two hold actions `a`, `b`, the root
/// triggering `a`, and one vector written `a -> b` with the given value and activation genes.
fn two_action_job(value: &str, active: &str) -> Job {
    let text = format!(
        r#"
name = "t"
seed = 1
[scene]
kind = "channels"
targets = ["j1", "j2"]
[network]
[[network.actions]]
name = "a"
type = "direct"
channel = "j1"
target = {{ fixed = 0.5 }}
max_torque = {{ fixed = 10.0 }}
urgency = {{ fixed = 2.0 }}
[[network.actions]]
name = "b"
type = "direct"
channel = "j2"
target = {{ fixed = 0.5 }}
max_torque = {{ fixed = 10.0 }}
urgency = {{ fixed = 2.0 }}
[[network.vectors]]
from = "root"
to = "a"
value = {{ fixed = 0.0 }}
[[network.vectors]]
from = "a"
to = "b"
value = {value}
active = {active}
[fitness]
formula = "1"
[ga]
population = 2
generations = 1
crossover = {{ p = 0.0, alpha = 0.0 }}
mutation = {{ p = 0.0 }}
"#
    );
    Job::parse(&text, "t.toml").unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_negative_value_reverses_the_dependency() {
    let job = two_action_job("{ init = [-2.0, 2.0] }", "{ fixed = 1.0 }");
    // v = +0.5: a triggers b half-way through a.
    let net = job.layout().decode(&[0.5]).unwrap();
    assert_eq!(net.vectors[1], vector("a", "b", 0.5));
    assert_eq!(start_times(&net).unwrap(), vec![Some(0.0), Some(1.0)]);
    // v = −0.5: b would trigger a, but nothing triggers b: b is pruned with its vector
    // (§4.3.5), so a starts on the root's vector alone and b never runs.
    let net = job.layout().decode(&[-0.5]).unwrap();
    assert_eq!(net.vectors[1], vector("b", "a", 0.5));
    assert_eq!(start_times(&net).unwrap(), vec![Some(0.0), None]);
}

#[test]
fn a_deactivated_action_is_removed_and_its_successor_does_not_wait_for_it() {
    // §5.4.5: b1 -> a1, a2; a1, a2 -> b2 -> a3. With b1 -> a2 off, a2 never runs and b2
    // starts when a1 ends, "without any impact on the behavior of the network" (§4.3.5).
    let mut net = network(
        vec![
            hold("a1", "j1", 0.1, 1.0),
            hold("a2", "j2", 0.2, 3.0),
            hold("a3", "j1", 0.3, 1.0),
        ],
        vec![
            vector(ROOT, "a1", 0.0),
            vector("a1", "a3", 1.0),
            vector("a2", "a3", 1.0),
        ],
    );
    assert_eq!(start_times(&net).unwrap(), vec![Some(0.0), None, Some(1.0)]);
    // Once a2 is triggered, a3 waits for it again.
    net.vectors.push(vector(ROOT, "a2", 0.0));
    assert_eq!(
        start_times(&net).unwrap(),
        vec![Some(0.0), Some(0.0), Some(3.0)]
    );
}

#[test]
fn a_node_waiting_on_a_cycle_the_root_reaches_still_never_runs() {
    // Pruning removes what the root cannot reach; a reachable cycle still never fires and
    // whatever waits on it waits for ever (Fig. 4.11).
    let net = network(
        vec![
            constant("a1", 1.0, 0.0, Some(1.0)),
            constant("a2", 1.0, 0.0, Some(1.0)),
            constant("after", 1.0, 0.0, Some(1.0)),
        ],
        vec![
            vector(ROOT, "a1", 0.0),
            vector("a2", "a1", 1.0),
            vector("a1", "a2", 1.0),
            vector("a2", "after", 1.0),
        ],
    );
    assert_eq!(start_times(&net).unwrap(), vec![None, None, None]);
}

#[test]
fn activation_below_one_half_removes_the_vector() {
    let job = two_action_job("{ fixed = 1.0 }", "{ init = [0.0, 1.0] }");
    let net = job.layout().decode(&[0.49]).unwrap();
    assert_eq!(net.vectors.len(), 1, "only root -> a is left");
    // b has no active input: it is pruned and never runs.
    assert_eq!(start_times(&net).unwrap(), vec![Some(0.0), None]);
    let net = job.layout().decode(&[0.5]).unwrap();
    assert_eq!(start_times(&net).unwrap(), vec![Some(0.0), Some(2.0)]);
}

#[test]
fn a_node_with_two_inputs_waits_for_both() {
    let net = network(
        vec![
            hold("a", "j1", 0.1, 1.0),
            hold("b", "j1", 0.2, 3.0),
            constant("c", 1.0, 0.0, Some(1.0)),
            constant("only_a", 1.0, 0.0, Some(1.0)),
        ],
        vec![
            vector(ROOT, "a", 0.0),
            vector(ROOT, "b", 0.0),
            vector("a", "c", 1.0),      // fires at 1
            vector("b", "c", 1.0),      // fires at 3
            vector("a", "only_a", 1.0), // fires at 1
        ],
    );
    assert_eq!(
        start_times(&net).unwrap(),
        vec![Some(0.0), Some(0.0), Some(3.0), Some(1.0)]
    );
    let fake = FakeActuator::run(&net, 0.5, 10);
    assert_eq!(fake.effort(2), 1.0, "only_a runs [1, 2)");
    assert_eq!(fake.effort(4), 0.0);
    assert_eq!(fake.effort(6), 1.0, "c runs [3, 4)");
}

#[test]
fn a_cycle_never_fires_and_the_episode_still_ends() {
    // Fig. 4.11: a1 is triggered by the root and by a3; a3 by a2; a2 by a1.
    let net = network(
        vec![
            constant("a1", 1.0, 0.0, Some(1.0)),
            constant("a2", 1.0, 0.0, Some(1.0)),
            constant("a3", 1.0, 0.0, Some(1.0)),
        ],
        vec![
            vector(ROOT, "a1", 0.0),
            vector("a3", "a1", 1.0),
            vector("a1", "a2", 1.0),
            vector("a2", "a3", 1.0),
        ],
    );
    assert_eq!(start_times(&net).unwrap(), vec![None, None, None]);
    let fake = FakeActuator::run(&net, 1.0 / 30.0, 3000);
    assert_eq!(fake.log.len(), 3000);
    assert!((0..3000).all(|k| fake.effort(k) == 0.0));
}

#[test]
fn a_node_whose_inputs_are_all_inactive_never_runs() {
    // Inactive vectors are not in a decoded network: an action with none never runs.
    let net = network(
        vec![
            constant("a", 1.0, 0.0, None),
            constant("orphan", 5.0, 0.0, None),
        ],
        vec![vector(ROOT, "a", 0.0)],
    );
    assert_eq!(start_times(&net).unwrap(), vec![Some(0.0), None]);
    let fake = FakeActuator::run(&net, 0.1, 20);
    assert!((0..20).all(|k| fake.effort(k) == 1.0));
}

/// Two behaviours b1 → b2 → reset → b1: b1 holds j1 at +0.3 for 1 s, then b2 holds it at −0.3
/// for 1 s, then the reset restarts b1.
fn two_behaviour_cycle(restart: &str) -> Network {
    let mut a1 = hold("a1", "j1", 0.3, 1.0);
    a1.subnetwork = Some("b1".into());
    let mut a2 = hold("a2", "j1", -0.3, 1.0);
    a2.subnetwork = Some("b2".into());
    let mut pid = constant("p", 0.0, 0.0, None);
    pid.subnetwork = Some("b1".into());
    pid.kind = ActionKind::Pid {
        input: "x".into(),
        setpoint: 0.0,
        kp: 0.0,
        ki: 1.0,
        kd: 0.0,
    };
    Network {
        force_scale: 1.0,
        time_unit: 1.0,
        subnetworks: vec![subnetwork("b1", 0.0), subnetwork("b2", 0.0)],
        actions: vec![a1, a2, pid],
        resets: vec![Reset {
            name: "reset".into(),
            restart: restart.into(),
        }],
        vectors: vec![
            vector(ROOT, "b1", 0.0),
            vector("b1", "a1", 0.0),
            vector("b1", "p", 0.0),
            vector("a1", "b2", 1.0),
            vector("b2", "a2", 0.0),
            vector("a2", "reset", 1.0),
        ],
    }
}

#[test]
fn a_reset_restarts_a_two_behaviour_cycle() {
    let net = two_behaviour_cycle("b1");
    let fake = FakeActuator::run(&net, 0.1, 100);
    for k in 0..100 {
        let expected = if (k / 10) % 2 == 0 { 0.3 } else { -0.3 };
        assert_eq!(fake.target(k, 1), Some(expected), "step {k}");
    }
    // The PID (ki = 1 on x = 1) is part of b1: its integral restarts with each cycle.
    assert!((fake.effort(9) - 1.0).abs() < 1e-12);
    assert!(
        (fake.effort(19) - 2.0).abs() < 1e-12,
        "b1's PID keeps running into b2"
    );
    assert!(
        (fake.effort(20) - 0.1).abs() < 1e-12,
        "the reset cleared it"
    );
    // Restarting the root gives the same cycle.
    let again = FakeActuator::run(&two_behaviour_cycle(ROOT), 0.1, 100);
    assert_eq!(again.log, fake.log);
}

#[test]
fn each_reset_is_its_own_node() {
    // a's end triggers r1 (the second reset); b, triggered by the root alone, starts at once.
    // Were r1 taken for another node (b), b would wait for a's end at 2 s.
    let mut net = network(
        vec![
            constant("a", 1.0, 0.0, Some(2.0)),
            constant("b", 1.0, 0.0, None),
        ],
        vec![
            vector(ROOT, "a", 0.0),
            vector(ROOT, "b", 0.0),
            vector("a", "r1", 1.0),
        ],
    );
    for name in ["r0", "r1"] {
        net.resets.push(Reset {
            name: name.into(),
            restart: ROOT.into(),
        });
    }
    assert_eq!(start_times(&net).unwrap(), vec![Some(0.0), Some(0.0)]);
}

/// Subnetworks `sa` then `sb` (priority 0) started with the run, each starting at once the
/// actions of `actions` that name it.
fn in_two_subnetworks(actions: Vec<Action>) -> Network {
    let starts: Vec<Vector> = actions
        .iter()
        .map(|a| vector(a.subnetwork.as_deref().unwrap(), &a.name, 0.0))
        .collect();
    let mut net = network(
        actions,
        vec![vector(ROOT, "sa", 0.0), vector(ROOT, "sb", 0.0)],
    );
    net.vectors.extend(starts);
    net.subnetworks = vec![subnetwork("sa", 0.0), subnetwork("sb", 0.0)];
    net
}

fn in_subnetwork(mut action: Action, subnetwork: &str) -> Action {
    action.subnetwork = Some(subnetwork.into());
    action
}

/// Subnetworks sa and sb start with the run; sa's hold puts j2 at 0.7, sb's (applied after it)
/// at -0.7. Resets `resets` (name, the subnetwork it restarts, when the root triggers it) are
/// listed in that order. Returns j2's command at each step of 0.1 s.
fn j2_after_resets(resets: &[(&str, &str, f64)]) -> Vec<Option<f64>> {
    let mut net = in_two_subnetworks(vec![
        in_subnetwork(hold("pa", "j2", 0.7, 0.1), "sa"),
        in_subnetwork(hold("pb", "j2", -0.7, 0.1), "sb"),
    ]);
    for &(name, restart, at) in resets {
        net.vectors.push(vector(ROOT, name, at));
        net.resets.push(Reset {
            name: name.into(),
            restart: restart.into(),
        });
    }
    let fake = FakeActuator::run(&net, 0.1, 20);
    (0..20).map(|k| fake.target(k, 2)).collect()
}

#[test]
fn the_earliest_reset_fires_on_the_step_it_is_due_and_ties_go_to_layout_order() {
    // Restarting sa re-applies pa: j2 turns to 0.7 on the step at 1.0 s (t = 10 · 0.1).
    let sa_from_one =
        |j2: &[Option<f64>]| (0..20).all(|k| j2[k] == Some(if k < 10 { -0.7 } else { 0.7 }));
    // r_sb (due 1.5 s) is listed first, r_sa (due 1.0 s) fires: the earliest wins.
    let j2 = j2_after_resets(&[("r_sb", "sb", 1.5), ("r_sa", "sa", 1.0)]);
    assert!(sa_from_one(&j2), "{j2:?}");
    // Both due at 1.0 s: the first listed wins.
    let j2 = j2_after_resets(&[("r_sa", "sa", 1.0), ("r_sb", "sb", 1.0)]);
    assert!(sa_from_one(&j2), "{j2:?}");
    let j2 = j2_after_resets(&[("r_sb", "sb", 1.0), ("r_sa", "sa", 1.0)]);
    assert!(j2.iter().all(|&c| c == Some(-0.7)), "{j2:?}");
}

#[test]
fn a_timed_action_runs_on_the_steps_before_its_end_and_not_on_the_step_at_it() {
    // Started at 0 for 1 s, steps of 0.1 s: applied at t = 0 … 0.9, not at t = 1.0 (10 · 0.1).
    let net = network(
        vec![constant("a", 1.0, 0.0, Some(1.0))],
        vec![vector(ROOT, "a", 0.0)],
    );
    let fake = FakeActuator::run(&net, 0.1, 15);
    let efforts: Vec<f64> = (0..15).map(|k| fake.effort(k)).collect();
    let expected: Vec<f64> = (0..15).map(|k| if k < 10 { 1.0 } else { 0.0 }).collect();
    assert_eq!(efforts, expected);
}

#[test]
fn an_action_runs_on_a_step_up_to_1e_9_s_before_its_start_bound_included() {
    // The executor's trigger-time tolerance (1e-9 s) absorbs the rounding of k · dt; a step
    // exactly that far before the start counts as on time, one twice as far does not.
    let net = network(
        vec![constant("a", 1.0, 0.0, None)],
        vec![vector(ROOT, "a", 1.0)],
    );
    let effort_at = |t: f64| {
        let mut ex = Executor::new(&net, SENSORS, CHANNELS).unwrap();
        ex.step(t, 0.1, &X1)[0].effort()
    };
    assert_eq!((1.0 - 1e-9) + 1e-9, 1.0, "the boundary is representable");
    assert_eq!(effort_at(1.0 - 1e-9), 1.0);
    assert_eq!(effort_at(1.0 - 2e-9), 0.0);
}

/// The root holds j2 (urgency 0.5 s) and triggers a reset restarting it after `m` s; the
/// hold's time left to arrive at each step of 0.1 s.
fn hold_remaining_with_root_reset(m: f64, steps: u32) -> Vec<f64> {
    let mut net = network(
        vec![hold("h", "j2", 0.7, 0.5)],
        vec![vector(ROOT, "h", 0.0), vector(ROOT, "r", m)],
    );
    net.resets.push(Reset {
        name: "r".into(),
        restart: ROOT.into(),
    });
    let fake = FakeActuator::run(&net, 0.1, steps);
    (0..steps as usize).map(|k| fake.remaining(k, 2)).collect()
}

#[test]
fn a_reset_due_between_steps_fires_on_the_next_one_and_its_epoch_begins_at_its_time() {
    // Due at 0.95 s: it fires on the step at 1.0 s, the hold restarting at 0.95 s.
    let left = hold_remaining_with_root_reset(0.95, 12);
    assert!(left[9].abs() < 1e-12, "{left:?}");
    assert!((left[10] - 0.45).abs() < 1e-12, "{left:?}");
    assert!((left[11] - 0.35).abs() < 1e-12, "{left:?}");
}

#[test]
fn a_zero_time_reset_loop_restarts_its_epoch_at_each_steps_time() {
    // The reset comes due again at its own epoch's time, within the step it fired on: it
    // fires on the next step, and that epoch begins at that step's time, not at the old one.
    let left = hold_remaining_with_root_reset(0.0, 6);
    assert!(left.iter().all(|&r| (r - 0.5).abs() < 1e-12), "{left:?}");
}

#[test]
fn a_zero_time_reset_loop_does_not_hang() {
    let mut net = network(
        vec![constant("a", 1.0, 0.0, None)],
        vec![vector(ROOT, "a", 0.0), vector(ROOT, "reset", 0.0)],
    );
    net.resets.push(Reset {
        name: "reset".into(),
        restart: ROOT.into(),
    });
    let fake = FakeActuator::run(&net, 0.1, 50);
    assert!((0..50).all(|k| fake.effort(k) == 1.0));
}

#[test]
fn the_higher_priority_target_wins_on_one_axis_while_efforts_add() {
    // Subnetwork priority orders first: `lo` (p 0) is applied before `hi` (p 1), whatever
    // the actions' own priorities; inside a subnetwork, action priority orders.
    let mut lo_hold = hold("lo_hold", "j1", -0.5, 1.0);
    lo_hold.subnetwork = Some("lo".into());
    lo_hold.priority = 100.0;
    let mut hi_hold = hold("hi_hold", "j1", 0.5, 1.0);
    hi_hold.subnetwork = Some("hi".into());
    hi_hold.priority = -100.0;
    let mut hi_hold2 = hold("hi_hold2", "j2", 0.2, 1.0);
    hi_hold2.subnetwork = Some("hi".into());
    hi_hold2.priority = 2.0;
    let mut hi_hold1 = hold("hi_hold1", "j2", 0.1, 1.0);
    hi_hold1.subnetwork = Some("hi".into());
    hi_hold1.priority = 1.0;
    let mut lo_push = constant("lo_push", 2.0, 0.0, None);
    lo_push.subnetwork = Some("lo".into());
    let mut hi_push = constant("hi_push", 3.0, 0.0, None);
    hi_push.subnetwork = Some("hi".into());
    let net = Network {
        force_scale: 1.0,
        time_unit: 1.0,
        subnetworks: vec![subnetwork("hi", 1.0), subnetwork("lo", 0.0)],
        actions: vec![hi_hold, hi_hold2, hi_hold1, lo_hold, hi_push, lo_push],
        resets: Vec::new(),
        vectors: ["hi", "lo"]
            .iter()
            .map(|s| vector(ROOT, s, 0.0))
            .chain(
                [
                    ("hi", "hi_hold"),
                    ("hi", "hi_hold2"),
                    ("hi", "hi_hold1"),
                    ("lo", "lo_hold"),
                    ("hi", "hi_push"),
                    ("lo", "lo_push"),
                ]
                .iter()
                .map(|(s, t)| vector(s, t, 0.0)),
            )
            .collect(),
    };
    let fake = FakeActuator::run(&net, 0.1, 20);
    for k in 0..20 {
        assert_eq!(fake.target(k, 1), Some(0.5), "hi's hold corrects lo's");
        assert_eq!(fake.target(k, 2), Some(0.2), "priority 2 after priority 1");
        assert_eq!(fake.effort(k), 5.0, "efforts add up");
    }
}

#[test]
fn subnetworks_of_equal_priority_apply_in_layout_order() {
    // sa comes before sb in the layout, so sb's hold is applied last and wins the axis; the
    // actions are listed the other way round, so only the subnetworks' order decides.
    let net = in_two_subnetworks(vec![
        in_subnetwork(hold("second", "j1", 0.5, 1.0), "sb"),
        in_subnetwork(hold("first", "j1", -0.5, 1.0), "sa"),
    ]);
    let fake = FakeActuator::run(&net, 0.1, 5);
    for k in 0..5 {
        assert_eq!(fake.target(k, 1), Some(0.5), "step {k}");
    }
}

#[test]
fn a_hold_stands_until_another_action_commands_the_axis() {
    let mut free = hold("free", "j1", 0.0, 0.0);
    free.kind = ActionKind::Free { urgency: 0.0 };
    let net = network(
        vec![hold("up", "j1", 0.4, 1.0), free],
        vec![vector(ROOT, "up", 0.0), vector("up", "free", 3.0)],
    );
    let mut ex = Executor::new(&net, SENSORS, CHANNELS).unwrap();
    let at = |ex: &mut Executor, t: f64| ex.step(t, 0.5, &X1)[1];
    let hold_at = |remaining| {
        Output::Target(AxisCommand::Hold {
            angle: 0.4,
            max_torque: 10.0,
            remaining,
        })
    };
    assert_eq!(at(&mut ex, 0.0), hold_at(1.0));
    assert_eq!(at(&mut ex, 0.5), hold_at(0.5));
    assert_eq!(
        at(&mut ex, 1.0),
        hold_at(0.0),
        "the action ended; its hold stands"
    );
    assert_eq!(at(&mut ex, 2.5), hold_at(0.0));
    // free has urgency 0, so no step falls inside it: it still commands once, at 3 s.
    assert_eq!(at(&mut ex, 3.0), Output::Target(AxisCommand::Free));
    assert_eq!(at(&mut ex, 3.5), Output::Target(AxisCommand::Free));
}

#[test]
fn continuous_sources_and_root_delays() {
    let net = network(
        vec![
            constant("a", 1.0, 0.0, Some(2.0)),
            constant("b", 1.0, 0.0, Some(1.0)),
            constant("c", 1.0, 0.0, None),
            constant("d", 1.0, 0.0, None),
            constant("e", 1.0, 0.0, None),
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
    assert_eq!(
        start_times(&net).unwrap(),
        vec![Some(0.5), Some(3.5), Some(3.5), Some(3.75), None]
    );
    // Relays delay in time units too, and a relay with time_unit 2 doubles it.
    let mut net = network(
        vec![constant("a", 1.0, 0.0, None)],
        vec![vector(ROOT, "r", 0.5), vector("r", "a", 1.5)],
    );
    net.subnetworks.push(subnetwork("r", 0.0));
    net.time_unit = 2.0;
    assert_eq!(start_times(&net).unwrap(), vec![Some(4.0)]);
    // So does a continuous source's delay for m < 1: 0.25 · 2 s after c starts.
    let mut net = network(
        vec![constant("c", 1.0, 0.0, None), constant("d", 1.0, 0.0, None)],
        vec![vector(ROOT, "c", 0.0), vector("c", "d", 0.25)],
    );
    net.time_unit = 2.0;
    assert_eq!(start_times(&net).unwrap(), vec![Some(0.0), Some(0.5)]);
}

#[test]
fn unknown_nodes_wrong_channels_and_bad_restarts_are_errors() {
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
    let mut a = constant("a", 1.0, 0.0, None);
    a.channel = "j1".into();
    let e = Executor::new(&network(vec![a], vec![]), SENSORS, CHANNELS).unwrap_err();
    assert!(
        e.to_string()
            .contains("`j1`, which takes a target; a strategy action needs an effort channel"),
        "{e}"
    );
    let e = Executor::new(
        &network(vec![hold("h", "cart.force", 0.0, 1.0)], vec![]),
        SENSORS,
        CHANNELS,
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("a hold action needs a target"),
        "{e}"
    );
    let mut net = network(vec![constant("a", 1.0, 0.0, None)], vec![]);
    net.resets.push(Reset {
        name: "reset".into(),
        restart: "a".into(),
    });
    let e = Executor::new(&net, SENSORS, CHANNELS).unwrap_err();
    assert!(e.to_string().contains("restarts `a`"), "{e}");
}

#[test]
fn strategy_pid_and_boxes_laws() {
    let strategy = Action {
        name: "s".into(),
        channel: "cart.force".into(),
        priority: 0.0,
        duration: None,
        subnetwork: None,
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
    assert_eq!(
        ex.step(0.0, 0.02, &[0.0, 0.0, -0.25, 0.0])[0].effort(),
        -1.25
    );

    let pid = Action {
        name: "p".into(),
        channel: "cart.force".into(),
        priority: 0.0,
        duration: None,
        subnetwork: None,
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
    assert!((ex.step(0.0, dt, &[3.0, 0.0, 0.0, 0.0])[0].effort() - 6.0).abs() < 1e-12);
    // e = 1: 2·1 + 10·(0.2 + 0.1) + 0.5·(1 − 2)/0.1
    assert!((ex.step(dt, dt, &[2.0, 0.0, 0.0, 0.0])[0].effort() - 0.0).abs() < 1e-12);

    let mut right = vec![false; 162];
    right[1 + 3 + 27 + 54] = true; // the upright, centred, still box
    let boxes = Action {
        name: "b".into(),
        channel: "cart.force".into(),
        priority: 0.0,
        duration: None,
        subnetwork: None,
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
    assert_eq!(ex.step(0.0, dt, &[0.0, 0.0, 0.0, 0.0])[0].effort(), 10.0);
    assert_eq!(ex.step(dt, dt, &[0.0, 0.0, -0.001, 0.0])[0].effort(), -10.0);
}
