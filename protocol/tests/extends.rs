//! Job files that extend others: tables merge over the base's, other values and arrays of
//! tables replace, and a missing base, a non-string `extends` or a circle are refused.

mod common;

use protocol::Job;
use std::path::{Path, PathBuf};

/// A fresh directory for one test's files.
fn dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gge-extends-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn an_extending_job_is_its_base_with_its_tables_laid_over() {
    let d = dir("overlay");
    let base = common::read("scenarios/pendulum-strategy.toml");
    write(&d, "base.toml", &base);
    let child = write(
        &d,
        "child.toml",
        "extends = \"base.toml\"\nname = \"child\"\n[ga]\ngenerations = 7\n",
    );
    let job = Job::load(&child).unwrap_or_else(|e| panic!("{e}"));
    let parent = Job::load(&d.join("base.toml")).unwrap();
    assert_eq!(job.name(), "child");
    assert_eq!(job.ga().generations, 7, "the overlay's key");
    assert_eq!(
        job.ga().population,
        parent.ga().population,
        "the base's other keys of the same table stay"
    );
    assert_eq!(job.layout().genes(), parent.layout().genes());
    assert!(
        !job.source().contains("extends"),
        "workers get the flattened text"
    );
    assert_ne!(job.digest(), parent.digest());
    // The flattened text is a job by itself: what a worker parses.
    let again = Job::parse(job.source(), "flat").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(again.digest(), job.digest());
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn arrays_of_tables_replace_the_bases_whole() {
    let d = dir("arrays");
    write(
        &d,
        "base.toml",
        &common::read("scenarios/pendulum-strategy.toml"),
    );
    let base = Job::load(&d.join("base.toml")).unwrap();
    assert!(base
        .layout()
        .genes()
        .iter()
        .any(|g| g.name.starts_with("a_theta")));
    // One action and one vector instead of the base's: the layout is only theirs.
    let child = write(
        &d,
        "child.toml",
        r#"extends = "base.toml"
[[network.actions]]
type = "strategy"
name = "push"
channel = "cart.force"
input = "theta"
input_norm = 0.2
scale = { init = [0.0, 1.0], feasible = [-2.0, 2.0] }
[[network.vectors]]
from = "root"
to = "push"
value = { fixed = 0.0 }
"#,
    );
    let job = Job::load(&child).unwrap_or_else(|e| panic!("{e}"));
    let genes = common::gene_names(&job);
    assert_eq!(
        genes,
        ["push.function", "push.scale"],
        "only the overlay's action"
    );
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_missing_base_a_number_and_a_circle_are_refused_with_the_line() {
    let d = dir("refused");
    let missing = write(
        &d,
        "missing.toml",
        "name = \"m\"\nextends = \"nowhere.toml\"\n",
    );
    let e = Job::load(&missing).unwrap_err().to_string();
    assert!(
        e.contains("missing.toml:2:") && e.contains("nowhere.toml"),
        "{e}"
    );
    let number = write(&d, "number.toml", "extends = 3\n");
    let e = Job::load(&number).unwrap_err().to_string();
    assert!(
        e.contains("number.toml:1:") && e.contains("as a string"),
        "{e}"
    );
    let circle = write(&d, "circle.toml", "extends = \"circle.toml\"\n");
    let e = Job::load(&circle).unwrap_err().to_string();
    assert!(e.contains("extends itself"), "{e}");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn biped_robust_is_biped_with_trials() {
    let biped = common::load("scenarios/biped.toml");
    let robust = common::load("scenarios/biped-robust.toml");
    assert_eq!(robust.layout().genes(), biped.layout().genes());
    assert_eq!(robust.phases().len(), biped.phases().len());
    assert!(biped.trials().is_none());
    assert_eq!(robust.trial_count(), 4);
}
