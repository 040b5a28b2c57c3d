//! GGE cluster worker: the trigger-network executor, the cart-pole and robot scenes, fitness; the Zenoh serving loop.

pub mod answer;
pub mod boxes;
pub mod cartpole;
pub mod evaluate;
pub mod executor;
mod joints;
pub mod measure;
pub mod robot;
pub mod trials;

pub use answer::answer;
pub use evaluate::{evaluate, record, Episode, EvalError, SIMULATOR};
// The Zenoh side.
pub mod bus;
pub mod cli;
pub mod credentials;
pub mod serve;
