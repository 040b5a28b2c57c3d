//! The tunnel arm of §5.4 (scenarios/tunnel-arm.toml).

use protocol::Job;
use std::path::Path;
use worker::replay;

fn job() -> Job {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/tunnel-arm.toml");
    Job::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn column(e: &worker::Episode, name: &str) -> Vec<f64> {
    let i = e.columns.iter().position(|c| c == name).unwrap();
    e.rows.iter().map(|r| r[i]).collect()
}

#[test]
#[ignore]
fn explore() {
    let job = job();
    let text = std::env::var("GENOME").unwrap();
    let genome: Vec<f64> = text.split(',').map(|s| s.trim().parse().unwrap()).collect();
    let network = job.layout.decode(&genome).unwrap();
    let e = replay(&job, &network, 0).unwrap();
    let t = column(&e, "time");
    let names = ["tip.x", "tip.y", "tip.z", "elbow.x", "elbow.z", "j1.axis1.angle", "j2.axis1.angle"];
    let cols: Vec<Vec<f64>> = names.iter().map(|n| column(&e, n)).collect();
    for i in (0..t.len()).step_by(6) {
        let row: Vec<String> = cols.iter().map(|c| format!("{:7.3}", c[i])).collect();
        println!("{:5.2} {}", t[i], row.join(" "));
    }
    println!("{:?}", e.evaluation);
}
