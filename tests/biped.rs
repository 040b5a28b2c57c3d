//! The biped job end to end: scenarios/biped.toml cut down to its first two phases (b1, then b2
//! with b1 frozen) and a small budget, through the real coordinator with two real workers and
//! in process: the same `generations.csv`, and the champion replays to its recorded fitness.

mod support;

use std::path::{Path, PathBuf};
use support::*;

/// scenarios/biped.toml with 6 individuals, 2 generations of b1 (60 steps) and 2 of b2 (90
/// steps), written into `dir` beside a copy of its robot.
fn short_biped(dir: &Path) -> PathBuf {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(repo.join("scenarios/biped.toml")).unwrap();
    let (head, rest) = text.split_once("\n[[phases]]").unwrap();
    let network = &rest[rest.find("\n[network]").unwrap()..];
    let head = head
        .replace("population = 50", "population = 6")
        .replace("generations = 150", "generations = 4");
    let phases = r#"
[[phases]]
name = "b1"
subnetworks = ["b1"]
generations = 2
steps = 60
formula = "steps + min(d_c, 3.32)^5 - sqrt(f_x^2 + f_y^2)^5"

[[phases]]
name = "b2"
subnetworks = ["b1", "b2"]
generations = 2
steps = 90
formula = "-sqrt(c2_x^2 + c2_y^2)^5 - sqrt(f2_x^2 + f2_y^2)^5"
earlier = "freeze"
new_genes = "draw"
"#;
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::copy(
        repo.join("scenarios/robots/biped.toml"),
        dir.join("robots/biped.toml"),
    )
    .unwrap();
    let path = dir.join("biped-short.toml");
    std::fs::write(&path, format!("{head}\n{phases}{network}")).unwrap();
    path
}

#[test]
fn a_two_phase_biped_run_is_the_same_on_two_workers_and_in_process() {
    let tmp = tempfile::tempdir().unwrap();
    let job = short_biped(tmp.path());
    let bus = tmp.path().join("bus");
    let (c, port) = coordinator(&job, &bus, 2);
    let _w = [worker(port, "a"), worker(port, "b")];
    let lines = finish(c, |_| {});
    let local = tmp.path().join("local");
    run_in_process(&job, &local);
    let csv = read(&bus, "generations.csv");
    assert_eq!(csv, read(&local, "generations.csv"));
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 5, "{csv}");
    let phases: Vec<&str> = lines
        .iter()
        .filter(|l| l.starts_with("gen "))
        .map(|l| l.rsplit("  phase ").next().unwrap())
        .collect();
    assert_eq!(phases, ["b1", "b1", "b2", "b2"]);
    // b1's fitness is the balanced steps plus the shift reward: 60 steps of a biped that does
    // not fall, and a positive shift to the right from the guided start.
    let b1_best: f64 = rows[1].split(',').nth(2).unwrap().parse().unwrap();
    assert!(b1_best > 60.0, "{csv}");
    // The champion (of b2) replays to its recorded fitness, and the run directory keeps it.
    let best = read(&bus, "best.toml");
    assert!(best.contains("\nphase = 1\n"), "{best}");
    assert!(bus.join("replay.csv").exists());
    let recorded: f64 = best
        .lines()
        .find_map(|l| l.strip_prefix("fitness = "))
        .unwrap()
        .parse()
        .unwrap();
    let out = tmp.path().join("replay.csv");
    let replay = std::process::Command::new(COORDINATOR)
        .args(["replay", "--job"])
        .arg(&job)
        .arg("--best")
        .arg(bus.join("best.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(replay.status.success(), "{replay:?}");
    let stdout = String::from_utf8(replay.stdout).unwrap();
    let replayed: f64 = stdout
        .split("fitness ")
        .nth(1)
        .and_then(|s| s.split(':').next())
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(replayed.to_bits(), recorded.to_bits(), "{stdout}");
    // A gait scene ends the replay with the walked line.
    let last = stdout.lines().last().unwrap();
    assert!(
        last.starts_with("walked ") && last.ends_with("fell: no"),
        "{stdout}"
    );
}
