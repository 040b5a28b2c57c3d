//! The classic cart-pole agrees with the standard classic-control CartPole (gymnasium's, "euler")
//! to 1e-9 on every step of the vectors made by `vectors/gen_cartpole_vectors.py`.

use protocol::scene::{CartPole, CartPoleDynamics};
use serde_json::Value;
use worker::cartpole::classic::Classic;
use worker::cartpole::{failed, State};

fn num(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

#[test]
fn classic_matches_gymnasium_step_for_step() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/vectors/classic_cartpole.json"
    );
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let m = &doc["model"];
    let scene = CartPole {
        dynamics: CartPoleDynamics::Classic,
        x_max: num(&m["x_threshold"]),
        theta_max_deg: num(&m["theta_threshold_radians"]).to_degrees(),
        gravity: num(&m["gravity"]),
        cart_mass: num(&m["masscart"]),
        pole_mass: num(&m["masspole"]),
        pole_half_length: num(&m["length"]),
        initial: [0.0; 4],
        initial_noise: 0.0,
        cart_friction: 0.0,
        hinge_damping: 0.0,
    };
    let tau = num(&m["tau"]);
    let gains: Vec<f64> = doc["feedback_gains"]
        .as_array()
        .unwrap()
        .iter()
        .map(num)
        .collect();
    let cases = doc["cases"].as_array().unwrap();
    assert!(cases.len() >= 40);
    let (mut steps, mut worst) = (0, 0.0f64);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let initial: Vec<f64> = case["initial"]
            .as_array()
            .unwrap()
            .iter()
            .map(num)
            .collect();
        let closed_loop = case["closed_loop"].as_bool().unwrap();
        let mut previous: [f64; 4] = initial.try_into().unwrap();
        let mut sim = Classic::new(&scene, tau, State::from_array(previous));
        for (k, step) in case["steps"].as_array().unwrap().iter().enumerate() {
            let want: Vec<f64> = step["state"].as_array().unwrap().iter().map(num).collect();
            // One step from the reference's own previous state, with its force.
            let mut one = Classic::new(&scene, tau, State::from_array(previous));
            let s1 = one.step(num(&step["force"]));
            for (got, want) in s1.to_array().iter().zip(&want) {
                assert!(
                    (got - want).abs() <= 1e-12,
                    "{name} step {k} (one step): {:?} vs {want:?}",
                    s1.to_array()
                );
            }
            previous = want.clone().try_into().unwrap();
            // The whole trajectory from the initial state: the recorded forces, or (closed loop)
            // the generator's feedback law applied to our own state.
            let force = if closed_loop {
                gains
                    .iter()
                    .zip(sim.state().to_array())
                    .map(|(k, v)| k * v)
                    .sum()
            } else {
                num(&step["force"])
            };
            let s = sim.step(force);
            for (got, want) in s.to_array().iter().zip(&want) {
                let err = (got - want).abs();
                worst = worst.max(err);
                assert!(
                    err <= 1e-9,
                    "{name} step {k}: {:?} vs {want:?}",
                    s.to_array()
                );
            }
            assert_eq!(
                failed(&scene, &s),
                step["terminated"].as_bool().unwrap(),
                "{name} step {k}: failure test"
            );
            steps += 1;
        }
    }
    eprintln!("{steps} steps compared, largest difference {worst:e}");
}
