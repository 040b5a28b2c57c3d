//! The classic cart-pole equations of Barto, Sutton & Anderson (1983), explicit Euler: the
//! standard classic-control CartPole ("euler" kinematics), with a continuous force.

use super::State;
use protocol::scene::CartPole;

/// The classic model with the job's constants (the standard ones: g 9.8, cart 1.0 kg, pole
/// 0.1 kg, half-length 0.5 m, τ 0.02 s).
#[derive(Debug, Clone)]
pub struct Classic {
    gravity: f64,
    masspole: f64,
    total_mass: f64,
    length: f64,
    polemass_length: f64,
    tau: f64,
    state: State,
}

impl Classic {
    pub fn new(scene: &CartPole, tau: f64, initial: State) -> Self {
        Self {
            gravity: scene.gravity,
            masspole: scene.pole_mass,
            total_mass: scene.cart_mass + scene.pole_mass,
            length: scene.pole_half_length,
            polemass_length: scene.pole_mass * scene.pole_half_length,
            tau,
            state: initial,
        }
    }

    pub fn state(&self) -> State {
        self.state
    }

    /// One Euler step under `force` (N, positive towards +x); the expressions and their order
    /// are the standard environment's, so results agree to rounding.
    pub fn step(&mut self, force: f64) -> State {
        let State {
            x,
            x_dot,
            theta,
            theta_dot,
        } = self.state;
        let costheta = theta.cos();
        let sintheta = theta.sin();
        let temp =
            (force + self.polemass_length * (theta_dot * theta_dot) * sintheta) / self.total_mass;
        let thetaacc = (self.gravity * sintheta - costheta * temp)
            / (self.length * (4.0 / 3.0 - self.masspole * (costheta * costheta) / self.total_mass));
        let xacc = temp - self.polemass_length * thetaacc * costheta / self.total_mass;
        self.state = State {
            x: x + self.tau * x_dot,
            x_dot: x_dot + self.tau * xacc,
            theta: theta + self.tau * theta_dot,
            theta_dot: theta_dot + self.tau * thetaacc,
        };
        self.state
    }
}
