//! Islands end to end: a job with `[islands]` gives the same generations in process, on one
//! worker and on three, and after a kill and `--resume` (bad tables: protocol/tests/islands.rs).

mod support;

use std::time::{Duration, Instant};
use support::*;

#[test]
fn islands_give_the_same_run_in_process_on_one_or_three_workers_and_after_a_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let local = tmp.path().join("local");
    run_in_process(&job("pendulum-islands.toml"), &local);
    let local = read(&local, "generations.csv");
    let rows: Vec<&str> = local.lines().collect();
    assert_eq!(rows.len(), 7, "{local}");
    assert!(
        rows[6].starts_with("5,432,"),
        "3 islands x 8 individuals x 3 trials x 6 generations: {local}"
    );
    let one = run_with_workers("pendulum-islands.toml", 1, &tmp.path().join("one"));
    let three = run_with_workers("pendulum-islands.toml", 3, &tmp.path().join("three"));
    assert_eq!(one, local);
    assert_eq!(three, local);

    // Killed once generation 2 is under way (checkpoints after every result), then resumed.
    let dir = tmp.path().join("killed");
    let (mut c, endpoint, _w) =
        checkpointing_run(&job("pendulum-islands.toml"), &dir, ["ia", "ib"]);
    let deadline = Instant::now() + Duration::from_secs(120);
    follow(&mut c, |line| {
        assert!(Instant::now() < deadline, "no generation line within 120 s");
        !line.starts_with("gen 1 ")
    });
    c.signal("KILL");
    let _ = c.child.wait();
    let lines = resume_on(&endpoint, &dir, &[]);
    assert!(first_generation(&lines) >= 2, "{lines:#?}");
    assert_eq!(read(&dir, "generations.csv"), local);
}
