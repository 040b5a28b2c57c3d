//! Verified results end to end: workers this coordinator did not start are on probation (every
//! result repeated by its own local worker), then sampled; a worker that lies is quarantined,
//! and the run's `generations.csv` is the undisturbed one, whether the lies were caught at once
//! or after some were taken on trust (the run then rolls back).

mod support;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::sync::mpsc::Receiver;
use support::*;

const LIE: f64 = 1e12;
/// Results of a new worker that must match before it is sampled.
const PROBATION: u32 = 5;
/// Individuals per generation of the jobs below (pendulum-short's).
const POPULATION: u64 = 12;

/// A coordinator of `job` into `dir` with one trusted local worker, checking the others'
/// results at `--verify 0.2` after a probation of [`PROBATION`]; it starts once the local
/// worker and `others` more have joined. Its log (ours at info) arrives on the receiver.
fn verifying_coordinator(job: &Path, dir: &Path, others: usize) -> (Proc, u16, Receiver<String>) {
    let probation = PROBATION.to_string();
    let mut args = job_args(job, dir).to_vec();
    args.extend(["--local-workers", "1", "--verify", "0.2", "--probation"].map(OsStr::new));
    args.push(probation.as_ref());
    logged_coordinator(&args, 1 + others, "info,zenoh=warn")
}

/// Runs `job` beside the coordinator's own local worker with `workers` (started on the port it
/// is given); checks that the run is the undisturbed one (`undisturbed`: the same job on two
/// trusted workers) with one worker quarantined, and returns its run directory and the
/// coordinator's log.
fn run_lied_to(
    tmp: &Path,
    job: &Path,
    others: usize,
    workers: impl FnOnce(u16) -> Vec<Proc>,
) -> (PathBuf, Vec<String>) {
    let undisturbed = run_job_with_workers(job, 2, &tmp.join("quiet"));
    let dir = tmp.join("lied-to");
    let (c, port, log) = verifying_coordinator(job, &dir, others);
    let _w = workers(port);
    finish(c, |_| {});
    let summary = read(&dir, "summary.toml");
    assert_eq!(read(&dir, "generations.csv"), undisturbed, "{summary}");
    assert!(
        summary_value::<f64>(&dir, "best_fitness") < LIE,
        "{summary}"
    );
    assert_eq!(counter(&dir, "quarantined_workers"), 1, "{summary}");
    assert!(counter(&dir, "mismatches") >= 1, "{summary}");
    (dir, log.try_iter().collect())
}

#[test]
fn a_worker_that_lies_on_every_evaluation_is_quarantined_and_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, _) = run_lied_to(tmp.path(), &job("pendulum-short.toml"), 2, |port| {
        vec![worker(port, "honest"), lying_worker(port, "liar", LIE, 0)]
    });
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

/// The liar answers its first [`HONEST`] evaluations honestly. None of that is left to how the
/// processes interleave:
/// - it is verified before it lies: a generation ends only once every result in it has been
///   settled (each of the liar's on probation repeated by the local worker and matched), and
///   the liar answers fewer than `2 * POPULATION` evaluations in one generation (each of its
///   [`POPULATION`] individuals once, and straggler copies of the local worker's, which runs
///   one at a time), so at its first lie at least `HONEST - 2 * POPULATION + 1` =
///   [`PROBATION`] + 2 of its answers are in generations that ended, all matched;
/// - it is the only worker sampled (the local worker is trusted), so whether each of its
///   verified results is repeated is the verifier's seeded draw in order; the first (0.47 with
///   the verifier's seed) keeps it, and that result taken on trust is what the run rolls back;
/// - it answers enough: the job has 30 generations (360 evaluations), and a lie is caught by
///   the first sample after it (one in five).
const HONEST: u64 = 2 * POPULATION + PROBATION as u64 + 1;

#[test]
fn a_worker_that_lies_once_verified_is_caught_by_a_sample_and_the_run_rolls_back() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(job("pendulum-short.toml")).unwrap();
    let file = tmp.path().join("pendulum-30.toml");
    let longer = text.replace("generations = 8", "generations = 30");
    assert_ne!(longer, text);
    std::fs::write(&file, longer).unwrap();
    let (dir, log) = run_lied_to(tmp.path(), &file, 1, |port| {
        vec![lying_worker(port, "liar", LIE, HONEST)]
    });
    let summary = read(&dir, "summary.toml");
    assert!(counter(&dir, "rollbacks") >= 1, "{summary}");
    assert!(counter(&dir, "discarded_results") >= 1, "{summary}");
    // In this order: verified, quarantined, rolled back.
    let at = |needle: &str| {
        log.iter()
            .position(|l| l.contains(needle) && l.contains("liar"))
            .unwrap_or_else(|| panic!("no {needle:?} line for the liar: {log:#?}"))
    };
    let verified = at("worker verified");
    let quarantined = at("worker quarantined");
    let rolled_back = log
        .iter()
        .position(|l| l.contains("rolling back"))
        .unwrap_or_else(|| panic!("no roll-back line: {log:#?}"));
    assert!(
        verified < quarantined && quarantined < rolled_back,
        "{log:#?}"
    );
}
