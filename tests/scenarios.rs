//! Scenario jobs whose guidance scenarios/README.md reports on, run small through the real
//! coordinator: they must improve on their generation 0.

mod support;

use support::*;

/// The tied a5/a7 of `tunnel-arm-guided` (the layout's tie is checked in
/// protocol/tests/job_files.rs): 30 individuals, 4 generations of b1 and 4 of b1+b2, and the
/// last generation's best (minimised) is below generation 0's.
#[test]
fn a_short_guided_tunnel_arm_run_improves_on_its_generation_0() {
    let tmp = tempfile::tempdir().unwrap();
    let job = edited_scenario(
        tmp.path(),
        "tunnel-arm-guided",
        &[
            ("population = { max = 200, min = 50 }", "population = 30"),
            ("generations = 100", "generations = 8"),
            ("generations = 50", "generations = 4"),
        ],
    );
    let out = tmp.path().join("run");
    run_in_process(&job, &out);
    let best = column(&read(&out, "generations.csv"), "best");
    assert_eq!(best.len(), 8);
    assert!(
        best[7] < best[0],
        "no improvement: best per generation {best:?}"
    );
}
