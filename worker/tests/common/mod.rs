//! Helpers the worker's tests share: the repository's files and jobs, an evaluation's
//! measurements and an episode's columns.

#![allow(dead_code)] // each test file uses some of them

use protocol::message::Evaluation;
use protocol::Job;
use std::path::{Path, PathBuf};
use worker::Episode;

/// `path` (relative to the repository's root) as a path.
pub fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

/// The text of the repository's file `path`.
pub fn read(path: &str) -> String {
    std::fs::read_to_string(repo(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The scenario job `name` (e.g. `pendulum-pid.toml`).
pub fn job(name: &str) -> Job {
    repo_job(&format!("scenarios/{name}"))
}

/// The scenario job `name` with its text changed by `edit` first.
pub fn job_with(name: &str, edit: impl Fn(String) -> String) -> Job {
    let text = read(&format!("scenarios/{name}"));
    Job::parse(&edit(text), name).unwrap()
}

/// The job at `path` from the repository's root (e.g. `tests/jobs/quadruped-stand.toml`).
pub fn repo_job(path: &str) -> Job {
    Job::load(&repo(path)).unwrap_or_else(|e| panic!("{e}"))
}

/// The measurement `name` of an evaluation.
pub fn measurement(e: &Evaluation, name: &str) -> f64 {
    e.measurements
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no measurement {name} in {:?}", e.measurements))
        .1
}

/// The column `name` of a recorded episode.
pub fn column(e: &Episode, name: &str) -> Vec<f64> {
    let i = e
        .columns
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    e.rows.iter().map(|r| r[i]).collect()
}
