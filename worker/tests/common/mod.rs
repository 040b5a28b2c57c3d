//! Loading the repository's scenario jobs in the worker's tests.

#![allow(dead_code)]

use protocol::Job;
use std::path::{Path, PathBuf};

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// The scenario job `name` (e.g. `pendulum-pid.toml`).
pub fn job(name: &str) -> Job {
    Job::load(&scenario(name)).unwrap()
}

/// The scenario job `name` with its text changed by `edit` first.
pub fn job_with(name: &str, edit: impl Fn(String) -> String) -> Job {
    let text = std::fs::read_to_string(scenario(name)).unwrap();
    Job::parse(&edit(text), name).unwrap()
}

/// The job at `path` from the repository's root (e.g. `tests/jobs/quadruped-stand.toml`).
pub fn repo_job(path: &str) -> Job {
    Job::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The measurement `name` of an evaluation.
pub fn measurement(e: &protocol::message::Evaluation, name: &str) -> f64 {
    e.measurements
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no measurement {name}"))
        .1
}
