//! Randomised trials end to end: a job without `[trials]` runs exactly as before they existed, and
//! a job with them gives the same generations in process, on one worker and on three, and across
//! a kill in the middle of a generation and `--resume`.

mod support;

use coordinator::checkpoint::Checkpoint;
use std::path::Path;
use std::time::{Duration, Instant};
use support::*;

/// Runs `job_file` in process into `dir`; returns its `generations.csv`.
fn in_process(job_file: &str, dir: &Path) -> String {
    run_in_process(&job(job_file), dir);
    read(dir, "generations.csv")
}

/// `generations.csv` of these jobs as the coordinator wrote them before trials existed (commit
/// 95b4d3f, `--in-process --threads 2`): a job without `[trials]` must reproduce it bit for bit.
#[test]
fn a_job_without_trials_reproduces_the_generations_from_before_trials() {
    let tmp = tempfile::tempdir().unwrap();
    for name in ["pendulum-short", "pendulum-phases", "quadruped-short"] {
        let expected =
            std::fs::read_to_string(job(&format!("expected/{name}.generations.csv"))).unwrap();
        let now = in_process(&format!("{name}.toml"), &tmp.path().join(name));
        assert_eq!(now, expected, "{name}");
    }
}

#[test]
fn trials_give_the_same_run_in_process_and_on_one_or_three_workers() {
    let tmp = tempfile::tempdir().unwrap();
    let local = in_process("pendulum-trials.toml", &tmp.path().join("local"));
    let rows: Vec<&str> = local.lines().collect();
    assert_eq!(rows.len(), 5, "{local}");
    assert!(
        rows[4].starts_with("3,96,"),
        "8 individuals x 3 trials x 4 generations: {local}"
    );
    let one = run_with_workers("pendulum-trials.toml", 1, &tmp.path().join("one"));
    let three = run_with_workers("pendulum-trials.toml", 3, &tmp.path().join("three"));
    assert_eq!(one, local);
    assert_eq!(three, local);
    let best = read(&tmp.path().join("three"), "best.toml");
    assert_eq!(best, read(&tmp.path().join("local"), "best.toml"));
    assert!(
        best.contains("trials = [") && best.contains("trial_seeds = ["),
        "{best}"
    );
}

/// A checkpoint of `dir` in which some individual has some of its trials and not all.
fn partway(dir: &Path) -> Option<Checkpoint> {
    let s = Checkpoint::load(dir).ok()?;
    let e = &s.evolution;
    let part = (0..e.individuals()).any(|i| {
        let t = e.trial_fitness(i);
        t.iter().any(Option::is_some) && t.iter().any(Option::is_none)
    });
    (part && !e.finished()).then_some(s)
}

#[test]
fn a_run_in_trials_killed_between_an_individuals_trials_resumes_to_the_same_result() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(job("pendulum-trials.toml")).unwrap();
    let file = tmp.path().join("trials-wide.toml");
    std::fs::write(&file, text.replace("population = 8", "population = 40")).unwrap();
    let quiet = tmp.path().join("quiet");
    run_in_process(&file, &quiet);

    let dir = tmp.path().join("killed");
    let (mut c, endpoint, _w) = checkpointing_run(&file, &dir, ["ka", "kb"]);
    let deadline = Instant::now() + Duration::from_secs(120);
    let caught = loop {
        assert!(
            Instant::now() < deadline,
            "no checkpoint between an individual's trials"
        );
        assert!(c.child.try_wait().unwrap().is_none(), "the run ended first");
        if partway(&dir).is_some() {
            c.signal("STOP");
            match partway(&dir) {
                Some(state) => break state,
                None => c.signal("CONT"),
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    c.signal("KILL");
    let _ = c.child.wait();
    let lines = resume_on(&endpoint, &dir, &[]);
    assert_eq!(first_generation(&lines), caught.evolution.generation());
    assert_eq!(
        read(&dir, "generations.csv"),
        read(&quiet, "generations.csv")
    );
    assert_eq!(read(&dir, "best.toml"), read(&quiet, "best.toml"));
}

#[test]
fn held_out_trials_of_a_champion_are_a_csv_and_a_summary_line() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    run_in_process(&job("pendulum-trials.toml"), &run);
    let out = tmp.path().join("held-out.csv");
    let c = coordinator_plain(&[
        "replay".as_ref(),
        "--job".as_ref(),
        job("pendulum-trials.toml").as_os_str(),
        "--best".as_ref(),
        run.join("best.toml").as_os_str(),
        "--trials".as_ref(),
        "12".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let lines = finish(c, |_| {});
    let summary = lines.last().unwrap();
    assert!(
        summary.starts_with("fitness over 12 held-out trials of `pendulum-trials`: median"),
        "{lines:#?}"
    );
    let csv = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 13, "{csv}");
    assert!(
        rows[0].starts_with("trial,seed,fitness,exploded,steps"),
        "{}",
        rows[0]
    );
    let seeds: std::collections::BTreeSet<&str> = rows[1..]
        .iter()
        .map(|r| r.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(seeds.len(), 12, "each trial its own seed");
    let best = read(&run, "best.toml");
    assert!(
        rows[1..]
            .iter()
            .all(|r| !best.contains(r.split(',').nth(1).unwrap())),
        "held-out seeds are none of evolution's"
    );
}
