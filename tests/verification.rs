//! Verified results end to end: workers this coordinator did not start are on probation (every
//! result repeated by its own local worker), then sampled; a worker that lies is quarantined,
//! and the run's `generations.csv` is the undisturbed one, whether the lies were caught at once
//! or after some were taken on trust (the run then rolls back).

mod support;

use std::path::{Path, PathBuf};
use support::*;

const JOB: &str = "pendulum-short.toml";
const LIE: f64 = 1e12;

/// A coordinator with one trusted local worker, checking the others' results at `--verify
/// 0.2` after a probation of 5; it starts once the local worker and two others have joined.
fn verifying_coordinator(dir: &Path) -> (Proc, u16) {
    let job = job(JOB);
    let args = [
        "--job".as_ref(),
        job.as_os_str(),
        "--out".as_ref(),
        dir.as_os_str(),
        "--local-workers".as_ref(),
        "1".as_ref(),
        "--verify".as_ref(),
        "0.2".as_ref(),
        "--probation".as_ref(),
        "5".as_ref(),
    ];
    coordinator_with(0, &args, 3)
}

fn best_fitness(dir: &Path) -> f64 {
    read(dir, "summary.toml")
        .lines()
        .find_map(|l| l.strip_prefix("best_fitness = "))
        .expect("summary.toml has best_fitness")
        .parse()
        .unwrap()
}

/// Runs the job with an honest worker and one that lies after its first `after` answers,
/// beside the coordinator's own local worker; checks that the run is the undisturbed one with
/// the liar quarantined, and returns its run directory.
fn run_beside_a_liar(tmp: &Path, after: u64) -> PathBuf {
    let undisturbed = run_with_workers(JOB, 2, &tmp.join("quiet"));
    let dir = tmp.join("lied-to");
    let (c, port) = verifying_coordinator(&dir);
    let _w = [
        worker(port, "honest"),
        lying_worker(port, "liar", LIE, after),
    ];
    finish(c, |_| {});
    let summary = read(&dir, "summary.toml");
    assert_eq!(read(&dir, "generations.csv"), undisturbed, "{summary}");
    assert!(best_fitness(&dir) < LIE, "{summary}");
    assert_eq!(counter(&dir, "quarantined_workers"), 1, "{summary}");
    assert!(counter(&dir, "mismatches") >= 1, "{summary}");
    dir
}

#[test]
fn a_worker_that_lies_on_every_evaluation_is_quarantined_and_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = run_beside_a_liar(tmp.path(), 0);
    let summary = read(&dir, "summary.toml");
    // Its first results were all on probation: none was taken on trust, nothing rolled back.
    assert_eq!(counter(&dir, "rollbacks"), 0, "{summary}");
    // The honest worker's results were repeated and matched.
    assert!(counter(&dir, "confirmed") >= 5, "{summary}");
    // Each confirmation needed the evaluation sent a second time: as a repeat, or as a copy
    // sent while the first was still out (a straggler's, or after a lease ran out).
    let second_sends = counter(&dir, "repeated")
        + counter(&dir, "straggler_duplicates")
        + counter(&dir, "redispatched");
    assert!(counter(&dir, "confirmed") <= second_sends, "{summary}");
}

#[test]
fn a_worker_that_lies_once_verified_is_caught_by_a_sample_and_the_run_rolls_back() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = run_beside_a_liar(tmp.path(), 12);
    let summary = read(&dir, "summary.toml");
    assert!(counter(&dir, "rollbacks") >= 1, "{summary}");
    assert!(counter(&dir, "discarded_results") >= 1, "{summary}");
}
