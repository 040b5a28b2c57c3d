//! GGE cluster worker: the trigger-network executor, the cart-pole and robot scenes, fitness; the Zenoh serving loop.

pub mod boxes;
pub mod cartpole;
pub mod evaluate;
pub mod executor;
pub mod guarded;
mod joints;
pub mod measure;
pub mod robot;

pub use evaluate::{
    evaluate, evaluate_phase, replay, replay_phase, replay_phase_for, Episode, EvalError, SIMULATOR,
};
pub use guarded::{evaluate_guarded, evaluate_item};
// The Zenoh side.
pub mod bus;
pub mod cli;
pub mod credentials;
pub mod serve;
