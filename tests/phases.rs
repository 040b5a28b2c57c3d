//! Evolution in phases end to end: a two-phase cart-pole job (tests/jobs/pendulum-phases.toml)
//! through the real coordinator, on bus workers and in process, and resumed across its boundary;
//! a damaged checkpoint is refused.

mod support;

use support::*;

const JOB: &str = "pendulum-phases.toml";

#[test]
fn a_two_phase_job_runs_alike_on_the_bus_and_in_process() {
    let tmp = tempfile::tempdir().unwrap();
    let bus = tmp.path().join("bus");
    let (c, port) = coordinator(&job(JOB), &bus, 2);
    let _w = [worker(port, "a"), worker(port, "b")];
    let lines = finish(c, |_| {});
    let local = tmp.path().join("local");
    let local_lines = run_in_process(&job(JOB), &local);

    let csv = read(&bus, "generations.csv");
    assert_eq!(csv, read(&local, "generations.csv"));
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows[0], "generation,evaluations,best,mean,min,std");
    assert_eq!(rows.len(), 7, "{csv}");
    for (g, row) in rows[1..].iter().enumerate() {
        let cols: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
        assert_eq!(cols[0] as usize, g);
        // Every individual is evaluated in every generation (no elitism).
        assert_eq!(cols[1] as usize, 12 * (g + 1));
        // Phase b1 scores `steps` (whole numbers), phase b1+b2 `steps - 100 * mean_abs_x`.
        let whole = [cols[2], cols[4]].iter().all(|v| v.fract() == 0.0);
        assert_eq!(whole, g < 3, "generation {g}: {row}");
    }
    for lines in [&lines, &local_lines] {
        let phases: Vec<&str> = lines
            .iter()
            .filter(|l| l.starts_with("gen "))
            .map(|l| l.rsplit("  phase ").next().unwrap())
            .collect();
        assert_eq!(phases, ["b1", "b1", "b1", "b1+b2", "b1+b2", "b1+b2"]);
    }
    let summary = read(&bus, "summary.toml");
    assert!(
        summary.contains("phase = \"b1+b2\"") && summary.contains("evaluations = 72"),
        "{summary}"
    );
    // The best is of the last phase: its network has both subnetworks, and it replays to the
    // fitness the run recorded, with the phase's formula.
    let best = read(&bus, "best.toml");
    assert!(best.contains("\nphase = 1\n"), "{best}");
    assert!(
        best.contains("name = \"a_x\"") && best.contains("name = \"b2\""),
        "{best}"
    );
    let phase_best = rows[4..]
        .iter()
        .map(|r| r.split(',').nth(2).unwrap().parse::<f64>().unwrap())
        .fold(f64::MIN, f64::max);
    assert_eq!(replay_reproduces_best(JOB, &bus), phase_best);
}

#[test]
fn a_run_killed_before_its_phase_boundary_resumes_to_the_same_result() {
    let tmp = tempfile::tempdir().unwrap();
    let undisturbed = run_with_workers(JOB, 2, &tmp.path().join("quiet"));
    let dir = tmp.path().join("resumed");
    // Stopped right after generation 0's line: its checkpoint is of generation 1 (the next is
    // written 100 ms later at the earliest), before the boundary into phase b1+b2 at 3.
    let (lines, at) = killed_and_resumed(JOB, &dir, 0);
    assert!(
        at < 3,
        "the checkpoint is already past the phase boundary: {at}"
    );
    assert_eq!(first_generation(&lines), at, "{lines:#?}");
    assert!(lines.iter().any(|l| l.starts_with("gen 3 ")), "{lines:#?}");
    assert_eq!(read(&dir, "generations.csv"), undisturbed);
}

/// A truncated or damaged `checkpoint.bin` is refused by `--resume` with a line naming the file
/// and what is wrong, and the file is left as it was.
#[test]
fn a_truncated_or_damaged_checkpoint_is_refused_and_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    run_in_process(&job("pendulum-short.toml"), &run);
    let good = std::fs::read(run.join("checkpoint.bin")).unwrap();
    let mut flipped = good.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x10;
    let cases = [
        (
            "truncated",
            good[..good.len() / 2].to_vec(),
            "truncated or damaged",
        ),
        ("flipped", flipped, "damaged: its checksum does not match"),
    ];
    for (name, bytes, says) in cases {
        let dir = tmp.path().join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for file in ["generations.csv", "best.toml", "summary.toml"] {
            std::fs::copy(run.join(file), dir.join(file)).unwrap();
        }
        std::fs::write(dir.join("checkpoint.bin"), &bytes).unwrap();
        let mut c = std::process::Command::new(COORDINATOR)
            .args([
                "--resume".as_ref(),
                dir.as_os_str(),
                "--in-process".as_ref(),
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
        let status = loop {
            if let Some(status) = c.try_wait().unwrap() {
                break status;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "{name}: still running"
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        let mut stderr = String::new();
        std::io::Read::read_to_string(&mut c.stderr.take().unwrap(), &mut stderr).unwrap();
        assert!(!status.success(), "{name}: resumed from a bad checkpoint");
        assert!(
            stderr.contains("checkpoint.bin") && stderr.contains(says),
            "{name}: {stderr}"
        );
        assert_eq!(
            std::fs::read(dir.join("checkpoint.bin")).unwrap(),
            bytes,
            "{name}"
        );
    }
}

/// A run killed (SIGKILL) right after a checkpoint written in the middle of a generation
/// resumes to the undisturbed `generations.csv` and the same totals in `summary.toml`, the
/// evaluations flagged non-finite included (they reach the checkpoint with their fitness).
/// `--checkpoint-every 0` writes a checkpoint after every result; the coordinator is stopped
/// (SIGSTOP) as soon as one holds part of a generation, and killed if its latest still does.
#[test]
fn a_run_killed_mid_generation_resumes_to_the_same_result() {
    use coordinator::checkpoint::Checkpoint;
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(job("pendulum-divzero.toml")).unwrap();
    let file = tmp.path().join("divzero-wide.toml");
    std::fs::write(&file, text.replace("population = 12", "population = 60")).unwrap();
    let quiet = tmp.path().join("quiet");
    let (c, port) = coordinator(&file, &quiet, 2);
    let _w = [worker(port, "qa"), worker(port, "qb")];
    finish(c, |_| {});

    let dir = tmp.path().join("killed");
    let every = ["--checkpoint-every".as_ref(), "0".as_ref()];
    let args = [
        &[
            "--job".as_ref(),
            file.as_os_str(),
            "--out".as_ref(),
            dir.as_os_str(),
        ][..],
        &every[..],
    ]
    .concat();
    let (mut c, port) = coordinator_with(0, &args, 2);
    let _w = [worker(port, "ka"), worker(port, "kb")];
    let mid = |d: &std::path::Path| {
        Checkpoint::load(d).ok().filter(|s| {
            let n = s.evolution.recorded();
            n > 0 && n < s.evolution.population().len() && !s.evolution.finished()
        })
    };
    let deadline = std::time::Instant::now() + RUN_LIMIT;
    let caught = loop {
        assert!(
            std::time::Instant::now() < deadline,
            "no mid-generation checkpoint seen"
        );
        assert!(
            c.child.try_wait().unwrap().is_none(),
            "the run ended before a mid-generation checkpoint was seen"
        );
        if mid(&dir).is_some() {
            c.signal("STOP");
            match mid(&dir) {
                Some(state) => break state,
                None => c.signal("CONT"),
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    };
    c.signal("KILL");
    let _ = c.child.wait();
    let (resumed, _) = coordinator_with(port, &["--resume".as_ref(), dir.as_os_str()], 2);
    finish(resumed, |_| {});
    assert_eq!(
        read(&dir, "generations.csv"),
        read(&quiet, "generations.csv")
    );
    for name in ["evaluations", "exploded", "not_finite", "generations"] {
        assert_eq!(
            counter(&dir, name),
            counter(&quiet, name),
            "{name} (killed with {} of generation {} recorded)",
            caught.evolution.recorded(),
            caught.evolution.generation()
        );
    }
    assert!(
        counter(&quiet, "not_finite") > 0,
        "the job flags some evaluations"
    );
}
