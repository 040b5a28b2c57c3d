//! `coordinator compare` end to end: two short jobs over two seeds through the cluster (two local
//! workers on loopback, started once), the table and the per-run CSV, and a second invocation
//! that finds every run finished.

mod support;

use std::path::Path;
use support::*;

fn compare(file: &Path, out: &Path) -> Vec<String> {
    finish(start_compare(file, out), |_| {})
}

fn start_compare(file: &Path, out: &Path) -> Proc {
    coordinator_plain(&[
        "compare".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--local-workers".as_ref(),
        "2".as_ref(),
        "--no-progress".as_ref(),
        "--eval-timeout".as_ref(),
        "10".as_ref(),
    ])
}

/// The `mean` of the last row of a run's `generations.csv`.
fn last_mean(run_dir: &Path) -> f64 {
    *column(&read(run_dir, "generations.csv"), "mean")
        .last()
        .unwrap()
}

/// The comparison's `comparison.md` and `comparison.html` (also printed in `lines`): the
/// baseline's row, a ratio for the other job, links to every run's report. Returns the Markdown.
fn check_report(out: &Path, lines: &[String]) -> String {
    let md = read(out, "comparison.md");
    // The same table as a page, linking every run's report.
    let html = read(out, "comparison.html");
    assert!(
        html.contains("<table>") && html.contains("pendulum-short-wide"),
        "{html}"
    );
    assert!(html.matches("/report.html\"").count() >= 2, "{html}");
    let row_of = |name: &str| {
        md.lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap_or_else(|| panic!("no row for {name} in\n{md}"))
            .to_string()
    };
    let baseline: Vec<String> = row_of("pendulum-short-wide")
        .split('|')
        .map(|c| c.trim().to_string())
        .collect();
    // | job | seeds | final mean | final best | best ever | ratio | thesis | thesis ratio | wall |
    assert_eq!(baseline[2], "2", "{md}");
    assert_eq!(baseline[6], "1.00", "{md}");
    assert_eq!(baseline[7], "—", "{md}");
    assert!(
        row_of("pendulum-short")
            .split('|')
            .nth(6)
            .unwrap()
            .trim()
            .parse::<f64>()
            .is_ok(),
        "{md}"
    );
    assert!(
        lines.iter().any(|l| l.starts_with("| pendulum-short |")),
        "the table is printed too"
    );

    md
}

/// `coordinator report` writes the comparison's pages again, each run's report first.
fn report_again(out: &Path, rows: &[csv::StringRecord]) {
    std::fs::remove_file(out.join("comparison.html")).unwrap();
    for row in rows {
        let run = out.join(&row[0]).join(format!("seed-{}", &row[1]));
        std::fs::remove_file(run.join("report.html")).unwrap();
    }
    let again = finish(
        coordinator_plain(&["report".as_ref(), out.as_os_str()]),
        |_| {},
    );
    let written = again.iter().filter(|l| l.starts_with("wrote ")).count();
    assert_eq!(written, 5, "{again:#?}");
}

#[test]
fn two_jobs_over_two_seeds_make_one_table() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("comparison");
    let file = job("pendulum-short.compare.toml");
    let started = std::time::Instant::now();
    let lines = compare(&file, &out);
    eprintln!(
        "comparison of 4 runs: {:.2} s",
        started.elapsed().as_secs_f64()
    );
    assert_eq!(
        lines.iter().filter(|l| l.starts_with("run ")).count(),
        4,
        "{lines:#?}"
    );
    assert!(
        lines
            .iter()
            .filter(|l| l.starts_with("gen "))
            .all(|l| l.contains("workers ")),
        "{lines:#?}"
    );

    let csv_text = read(&out, "comparison.csv");
    let mut reader = csv::Reader::from_reader(csv_text.as_bytes());
    assert_eq!(
        reader.headers().unwrap(),
        vec![
            "job",
            "seed",
            "final_mean",
            "final_best",
            "best_ever",
            "generations",
            "evaluations",
            "wall_s"
        ]
    );
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    let runs: Vec<(&str, &str)> = rows.iter().map(|r| (&r[0], &r[1])).collect();
    assert_eq!(
        runs,
        [
            ("pendulum-short-wide", "1"),
            ("pendulum-short-wide", "2"),
            ("pendulum-short", "1"),
            ("pendulum-short", "2")
        ]
    );
    for row in &rows {
        let dir = out.join(&row[0]).join(format!("seed-{}", &row[1]));
        let final_mean: f64 = row[2].parse().unwrap();
        assert_eq!(final_mean, last_mean(&dir), "{row:?}");
        assert_eq!(&row[5], "8");
        assert_eq!(&row[6], "96");
        assert!(dir.join("summary.toml").is_file() && dir.join("best.toml").is_file());
    }

    let md = check_report(&out, &lines);
    report_again(&out, &rows);
    check_report(&out, &lines);

    // Run again: every run is finished, nothing runs, the same table comes out.
    let again = compare(&file, &out);
    assert_eq!(
        again
            .iter()
            .filter(|l| l.contains("finished already"))
            .count(),
        4,
        "{again:#?}"
    );
    assert!(!again.iter().any(|l| l.starts_with("gen ")), "{again:#?}");
    assert_eq!(read(&out, "comparison.csv"), csv_text);
    assert_eq!(read(&out, "comparison.md"), md);
}

/// `comparison.csv` without its wall-time column.
fn results(dir: &Path) -> Vec<String> {
    read(dir, "comparison.csv")
        .lines()
        .map(|l| {
            l.rsplit_once(',')
                .map_or(l, |(rest, _wall)| rest)
                .to_string()
        })
        .collect()
}

#[test]
fn a_comparison_killed_in_a_run_continues_that_run_to_the_same_table() {
    let tmp = tempfile::tempdir().unwrap();
    let file = job("pendulum-short.compare.toml");
    let quiet = tmp.path().join("quiet");
    compare(&file, &quiet);
    let out = tmp.path().join("killed");
    let mut c = start_compare(&file, &out);
    // Killed (stopped first, so no line is half-written) once the third run has generations.
    let mut third = false;
    let seen = follow(&mut c, |l| {
        third |= l.starts_with("run 3/4");
        !(third && l.starts_with("gen 2 "))
    });
    assert!(
        third && seen.last().is_some_and(|l| l.starts_with("gen 2 ")),
        "{seen:#?}"
    );
    c.signal("STOP");
    c.signal("KILL");
    let _ = c.child.wait();
    let again = compare(&file, &out);
    let finished = again.iter().filter(|l| l.contains("finished already"));
    assert_eq!(finished.count(), 2, "{again:#?}");
    assert!(
        again
            .iter()
            .any(|l| l.starts_with("run 3/4") && l.contains("(continued)")),
        "{again:#?}"
    );
    assert_eq!(results(&out), results(&quiet));
}
