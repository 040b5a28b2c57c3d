//! GGE cluster coordinator: owns the population and the GA, dispatches evaluations to workers
//! over Zenoh, and writes the run directory.

pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod compare;
pub mod dispatch;
pub mod export_mjcf;
pub mod ga;
pub mod gait_plan;
pub mod held_out;
pub mod local;
pub mod network_svg;
pub mod output;
pub mod plot;
pub mod render;
pub mod replay;
pub mod report;
pub mod rewrite_report;
pub mod rollback;
pub mod router;
pub mod run;
pub mod scale;
pub mod scheduler;
pub mod verify;

pub use run::{run, RunConfig, Summary};
