//! The rigid-body cart-pole in rapier3d: sign conventions, agreement with the classic equations
//! at a small step, friction and damping, bit-for-bit determinism, and its speed.

use protocol::scene::{CartPole, CartPoleDynamics};
use std::time::Instant;
use worker::cartpole::classic::Classic;
use worker::cartpole::rigid::Rigid;
use worker::cartpole::State;

fn scene() -> CartPole {
    CartPole {
        dynamics: CartPoleDynamics::RigidBody,
        x_max: 2.4,
        theta_max_deg: 12.0,
        gravity: 9.8,
        cart_mass: 1.0,
        pole_mass: 0.1,
        pole_half_length: 0.5,
        initial: [0.0; 4],
        initial_noise: 0.0,
        cart_friction: 0.0,
        hinge_damping: 0.0,
    }
}

fn state(x: f64, x_dot: f64, theta: f64, theta_dot: f64) -> State {
    State {
        x,
        x_dot,
        theta,
        theta_dot,
    }
}

#[test]
fn initial_state_is_read_back() {
    let s0 = state(0.3, -0.2, 0.1, 0.4);
    let r = Rigid::new(&scene(), 1.0 / 30.0, s0);
    let s = r.state();
    for (got, want) in s.to_array().iter().zip(s0.to_array()) {
        assert!((got - want).abs() < 1e-6, "{s:?} vs {s0:?}");
    }
}

#[test]
fn signs_match_the_classic_model() {
    // A pole leaning towards +x falls further that way.
    let mut r = Rigid::new(&scene(), 1.0 / 30.0, state(0.0, 0.0, 0.05, 0.0));
    let s = (0..5).map(|_| r.step(0.0).unwrap()).last().unwrap();
    assert!(s.theta > 0.05 && s.theta_dot > 0.0, "{s:?}");
    // Pushing the cart towards +x moves it that way and tips the pole back (θ decreases).
    let mut r = Rigid::new(&scene(), 1.0 / 30.0, state(0.0, 0.0, 0.0, 0.0));
    let s = (0..5).map(|_| r.step(10.0).unwrap()).last().unwrap();
    assert!(
        s.x > 0.0 && s.x_dot > 0.0 && s.theta < 0.0 && s.theta_dot < 0.0,
        "{s:?}"
    );
    // An initial velocity carries the cart.
    let mut r = Rigid::new(&scene(), 0.01, state(0.0, 1.0, 0.0, 0.0));
    let s = (0..10).map(|_| r.step(0.0).unwrap()).last().unwrap();
    assert!((s.x - 0.1).abs() < 0.005, "{s:?}");
}

/// The largest difference per state variable between rigid body and classic over 0.3 s.
fn difference_to_classic(dt: f64) -> [f64; 4] {
    let s0 = state(0.0, 0.1, 0.05, -0.1);
    let mut r = Rigid::new(&scene(), dt, s0);
    let mut c = Classic::new(&scene(), dt, s0);
    let mut worst = [0.0f64; 4];
    for k in 0..(0.3 / dt).round() as u32 {
        let f = 5.0 * (f64::from(k) * dt * 20.0).sin();
        let (a, b) = (r.step(f).unwrap().to_array(), c.step(f).to_array());
        for i in 0..4 {
            worst[i] = worst[i].max((a[i] - b[i]).abs());
        }
    }
    worst
}

#[test]
fn converges_to_the_classic_equations_as_the_step_shrinks() {
    // Both integrate the same frictionless model with first-order schemes: their difference
    // halves with the step (measured: θ̇ 6.7e-3 at 2 ms, 3.4e-3 at 1 ms, 1.7e-3 at 0.5 ms).
    let (coarse, fine) = (difference_to_classic(0.002), difference_to_classic(0.001));
    for i in 0..4 {
        assert!(
            fine[i] < 0.6 * coarse[i] && fine[i] < 5e-3,
            "{coarse:?} -> {fine:?}"
        );
    }
}

#[test]
fn rail_friction_and_hinge_damping_dissipate() {
    let run = |friction: f64, damping: f64| {
        let mut sc = scene();
        sc.cart_friction = friction;
        sc.hinge_damping = damping;
        let mut r = Rigid::new(&sc, 1.0 / 30.0, state(0.0, 1.0, 0.0, 1.0));
        (0..10).map(|_| r.step(0.0).unwrap()).last().unwrap()
    };
    let free = run(0.0, 0.0);
    let rubbing = run(0.05, 0.0);
    let damped = run(0.0, 0.05);
    assert!(
        rubbing.x_dot.abs() < free.x_dot.abs() - 0.1,
        "{rubbing:?} vs {free:?}"
    );
    assert!(damped.theta_dot < free.theta_dot, "{damped:?} vs {free:?}");
}

fn trajectory() -> Vec<[u64; 4]> {
    let mut sc = scene();
    sc.cart_friction = 0.01;
    sc.hinge_damping = 0.01;
    let mut r = Rigid::new(&sc, 1.0 / 30.0, state(0.01, -0.02, 0.03, -0.04));
    (0..600)
        .map(|k| {
            let s = r.state();
            let f = 20.0 * s.theta / 0.2
                + 2.0 * s.theta_dot
                + 0.5 * s.x
                + 1.0 * s.x_dot
                + (f64::from(k) * 0.1).sin();
            r.step(f).unwrap().to_array().map(f64::to_bits)
        })
        .collect()
}

#[test]
fn the_same_episode_is_bit_identical() {
    assert_eq!(trajectory(), trajectory());
}

/// `cargo test -p worker --release --test rigid_body -- --ignored --nocapture steps_per_second`
///
/// 3000-step episodes (a fresh world each) under a balancing feedback. A controller that drives
/// the state to rest for minutes on end is slower (~60k steps/s measured): the state decays into
/// f32 subnormals.
#[test]
#[ignore = "a measurement, not a check"]
fn steps_per_second() {
    let (episodes, steps) = (100, 3000);
    let t = Instant::now();
    for e in 0..episodes {
        let a = f64::from(e) / f64::from(episodes) - 0.5;
        let mut r = Rigid::new(
            &scene(),
            1.0 / 30.0,
            state(0.1 * a, -0.1 * a, 0.05 * a, 0.1 * a),
        );
        for k in 0..steps {
            let s = r.state();
            let wobble = (f64::from(k) * 0.05).sin();
            r.step(30.0 * s.theta + 5.0 * s.theta_dot + s.x + 2.0 * s.x_dot + wobble)
                .unwrap();
        }
    }
    let n = f64::from(episodes * steps);
    let dt = t.elapsed().as_secs_f64();
    eprintln!(
        "rigid-body cart-pole: {n} steps in {dt:.3} s = {:.0} steps/s",
        n / dt
    );
}
