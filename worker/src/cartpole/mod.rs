//! The cart-pole scene (§2.5, §5.3): its state, its failure test, and stepping it with either dynamics.

pub mod classic;
pub mod rigid;

use protocol::scene::{CartPole, CartPoleDynamics};

/// The cart-pole state in SI units. θ is the pole's angle from the vertical, positive when the
/// pole leans towards +x (the classic model's sign: a push towards +x makes θ decrease).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    pub x: f64,
    pub x_dot: f64,
    pub theta: f64,
    pub theta_dot: f64,
}

impl State {
    pub fn from_array([x, x_dot, theta, theta_dot]: [f64; 4]) -> Self {
        Self {
            x,
            x_dot,
            theta,
            theta_dot,
        }
    }

    /// `[x, x_dot, theta, theta_dot]`: the order of `Scene::sensors()`.
    pub fn to_array(self) -> [f64; 4] {
        [self.x, self.x_dot, self.theta, self.theta_dot]
    }

    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// Whether the episode has failed in `s`: |x| > x_max or |θ| > θ_max (strict, as the standard
/// classic-control environment tests it).
pub fn failed(scene: &CartPole, s: &State) -> bool {
    s.x.abs() > scene.x_max || s.theta.abs() > scene.theta_max()
}

/// One cart-pole being simulated, with the dynamics its scene names.
pub enum CartPoleSim {
    Classic(classic::Classic),
    RigidBody(Box<rigid::Rigid>),
}

impl CartPoleSim {
    pub fn new(scene: &CartPole, dt: f64, initial: State) -> Self {
        match scene.dynamics {
            CartPoleDynamics::Classic => {
                CartPoleSim::Classic(classic::Classic::new(scene, dt, initial))
            }
            CartPoleDynamics::RigidBody => {
                CartPoleSim::RigidBody(Box::new(rigid::Rigid::new(scene, dt, initial)))
            }
        }
    }

    pub fn state(&self) -> State {
        match self {
            CartPoleSim::Classic(c) => c.state(),
            CartPoleSim::RigidBody(r) => r.state(),
        }
    }

    /// Applies `force` (N, along +x) to the cart for one step; `None` when the simulation blew up
    /// (a non-finite force or state).
    pub fn step(&mut self, force: f64) -> Option<State> {
        let s = match self {
            CartPoleSim::Classic(c) => c.step(force),
            CartPoleSim::RigidBody(r) => r.step(force)?,
        };
        s.is_finite().then_some(s)
    }
}
