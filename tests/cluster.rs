//! The cluster end to end: a real coordinator and real worker processes over Zenoh on loopback.
//!
//! Workers are started as `coordinator worker --connect …`, the serving loop the `worker`
//! binary runs, from the same build.

mod support;

use support::*;

#[test]
fn two_workers_run_a_short_job_to_the_end() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let (c, port) = coordinator(&job("pendulum-short.toml"), &dir, 2);
    let _w = [worker(port, "a"), worker(port, "b")];
    let lines = finish(c, |_| {});
    let gen_lines: Vec<&String> = lines.iter().filter(|l| l.starts_with("gen ")).collect();
    assert_eq!(gen_lines.len(), 8, "{lines:#?}");
    assert!(
        gen_lines
            .iter()
            .all(|l| l.contains("workers 2") && l.contains("evals/s")),
        "{gen_lines:#?}"
    );

    let csv = read(&dir, "generations.csv");
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows[0], "generation,evaluations,best,mean,min,std");
    assert_eq!(rows.len(), 9);
    for (g, cols) in numbers(&csv).iter().enumerate() {
        let row = rows[g + 1];
        assert_eq!(cols[0] as usize, g);
        assert_eq!(cols[1] as usize, 12 * (g + 1));
        assert!(
            cols[4] <= cols[3] && cols[3] <= cols[2],
            "min <= mean <= best: {row}"
        );
    }
    let best = read(&dir, "best.toml");
    assert!(
        best.contains("[network]") && best.contains("a_theta.scale"),
        "{best}"
    );
    let summary = read(&dir, "summary.toml");
    assert!(summary.contains("evaluations = 96"), "{summary}");
    let svg = read(&dir, "fitness.svg");
    assert!(
        svg.starts_with("<svg") && svg.contains("polyline"),
        "{}",
        &svg[..200.min(svg.len())]
    );
    let dot = read(&dir, "best.dot");
    assert!(
        dot.starts_with("digraph") && dot.contains("a_theta"),
        "{dot}"
    );

    // The best individual replays to the fitness the run recorded.
    replay_reproduces_best(&job("pendulum-short.toml"), &dir);
    let episode = read(&dir, "episode.csv");
    assert!(
        episode.starts_with("time,x,x_dot,theta,theta_dot"),
        "{}",
        &episode[..80.min(episode.len())]
    );
    assert!(episode.lines().count() > 10);
}

#[test]
fn one_and_two_workers_give_identical_generations() {
    let tmp = tempfile::tempdir().unwrap();
    let one = run_with_workers("pendulum-short.toml", 1, &tmp.path().join("one"));
    let two = run_with_workers("pendulum-short.toml", 2, &tmp.path().join("two"));
    assert_eq!(one, two);
}

/// Workers of several slots are sent all their requests at once as one query of chunks, and
/// answer each in parts: the run is the one of a single one-slot worker.
#[test]
fn workers_of_several_slots_change_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let one = run_with_workers("pendulum-short.toml", 1, &tmp.path().join("one"));
    let dir = tmp.path().join("slots");
    let (c, port) = coordinator(&job("pendulum-short.toml"), &dir, 2);
    let _w = [
        worker_with_slots(port, "four", 4, &[]),
        worker_with_slots(port, "three", 3, &[]),
    ];
    finish(c, |_| {});
    assert_eq!(read(&dir, "generations.csv"), one);
    assert_eq!(counter(&dir, "malformed_replies"), 0);
}

#[test]
fn a_worker_killed_mid_run_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let undisturbed = run_with_workers("pendulum-short.toml", 2, &tmp.path().join("quiet"));

    let dir = tmp.path().join("killed");
    let (c, port) = coordinator(&job("pendulum-short.toml"), &dir, 2);
    let mut victim = worker(port, "victim");
    let _survivor = worker(port, "survivor");
    let (mut stopped, mut killed) = (false, false);
    finish(c, |line| {
        if !stopped && line.starts_with("gen 2 ") {
            // Stopped, it keeps the share of generation 3 (or, had it answered that before the
            // signal landed, of generation 4) that it is given and never answers: that
            // generation completes only once the survivor has taken the share over.
            victim.signal("STOP");
            stopped = true;
        } else if stopped && !killed && line.starts_with("gen 4 ") {
            victim.child.kill().unwrap();
            killed = true;
        }
    });
    assert!(killed, "the run ended before the worker could be killed");
    let csv = read(&dir, "generations.csv");
    assert_eq!(csv, undisturbed);
    // The victim's evaluations were taken over: copied, sent again after their lease, or after
    // its death.
    let summary = read(&dir, "summary.toml");
    let taken_over = ["straggler_duplicates", "timeouts", "redispatched"]
        .iter()
        .map(|c| counter(&dir, c))
        .sum::<u64>();
    assert!(taken_over >= 1, "{summary}");
}
