//! Evolution in phases end to end: a two-phase cart-pole job (tests/jobs/pendulum-phases.toml)
//! through the real coordinator, on bus workers and in process, and resumed across its boundary;
//! a damaged checkpoint is refused; a run killed mid-generation resumes to the same result.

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
    for (g, cols) in numbers(&csv).iter().enumerate() {
        let row = rows[g + 1];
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
    let phase_best = column(&csv, "best")[3..]
        .iter()
        .copied()
        .fold(f64::MIN, f64::max);
    assert_eq!(replay_reproduces_best(&job(JOB), &bus).0, phase_best);
}

/// Killed before the boundary into b1+b2 (generation 3), however late the kill: until then every
/// result needs a second opinion (`--verify 1`, no worker trusted) and the run's two workers are
/// the only ones, one of which lies after its 24th answer. Each evaluation needs one of its
/// answers, so at most 24 evaluations (generations 0 and 1 of 12 individuals) can complete;
/// the next waits for a third opinion that never comes. Resumed on honest workers.
#[test]
fn a_run_killed_before_its_phase_boundary_resumes_to_the_same_result() {
    use coordinator::checkpoint::Checkpoint;
    let tmp = tempfile::tempdir().unwrap();
    let undisturbed = run_with_workers(JOB, 2, &tmp.path().join("quiet"));
    let (dir, file) = (tmp.path().join("resumed"), job(JOB));
    let mut args = job_args(&file, &dir).to_vec();
    args.extend(["--verify", "1", "--probation", "1"].map(std::ffi::OsStr::new));
    let endpoint = hold_port();
    let (mut c, port) = coordinator_with(0, &args, 2);
    endpoint.relay_to(port);
    let honest = worker(endpoint.port, "honest");
    let liar = lying_worker(endpoint.port, "liar", 1e12, 24);
    let seen = follow(&mut c, |l| !l.starts_with("gen 0 "));
    assert!(
        seen.last().is_some_and(|l| l.starts_with("gen 0 ")),
        "{seen:#?}"
    );
    c.signal("STOP");
    let at = Checkpoint::load(&dir)
        .expect("a checkpoint after the first generation")
        .evolution
        .generation();
    c.signal("KILL");
    let _ = c.child.wait();
    assert!((1..3).contains(&at), "the checkpoint is of generation {at}");
    drop(liar);
    let _w = [honest, worker(endpoint.port, "another")];
    let lines = resume_on(&endpoint, &dir, &[]);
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
        let c = std::process::Command::new(COORDINATOR)
            .args([
                "--resume".as_ref(),
                dir.as_os_str(),
                "--in-process".as_ref(),
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let out = output_within(c, LINE_LIMIT, name);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success(),
            "{name}: resumed from a bad checkpoint"
        );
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
    let (mut c, endpoint, _w) = checkpointing_run(&file, &dir, ["ka", "kb"]);
    let mid = |d: &std::path::Path| {
        Checkpoint::load(d).ok().filter(|s| {
            let n = s.evolution.recorded();
            n > 0 && n < s.evolution.individuals() && !s.evolution.finished()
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
    resume_on(&endpoint, &dir, &[]);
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
