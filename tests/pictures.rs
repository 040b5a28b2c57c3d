//! Pictures of a run, checked as a person would look at them: `coordinator replay --gif
//! --filmstrip` writes a GIF and a PNG strip, and the run's `report.html`, opened in headless
//! Chromium, draws its plot, its network and a non-empty 3-D view without a console error.
//!
//! Chromium is Debian's package `chromium` (`.ci/run` installs it). Without it the browser test
//! fails, saying so, unless `GGE_SKIP_BROWSER=1` is set (for a machine without it).

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use support::*;

/// A short cart-pole run into `dir/run`: its run directory.
fn short_run(dir: &Path) -> PathBuf {
    let out = dir.join("run");
    run_in_process(&job("pendulum-short.toml"), &out);
    out
}

#[test]
fn replay_writes_a_gif_and_a_filmstrip() {
    let tmp = tempfile::tempdir().unwrap();
    let run = short_run(tmp.path());
    let (gif, strip) = (tmp.path().join("replay.gif"), tmp.path().join("strip.png"));
    let out = Command::new(COORDINATOR)
        .args(["replay", "--job"])
        .arg(job("pendulum-short.toml"))
        .arg("--best")
        .arg(run.join("best.toml"))
        .args(["--seconds", "2", "--speed", "2", "--frames", "4", "--gif"])
        .arg(&gif)
        .arg("--filmstrip")
        .arg(&strip)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("filmstrip of 4 frames"), "{stdout}");
    let png = tiny_skia::Pixmap::load_png(&strip).unwrap();
    assert_eq!((png.width(), png.height()), (4 * 320 + 3 * 4, 240));
    // 2 s at twice real time, 20 frames a second: 1 s of animation, 21 frames (both ends).
    let mut frames = 0;
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(&gif).unwrap())
        .unwrap();
    assert_eq!((decoder.width(), decoder.height()), (400, 300));
    while let Some(f) = decoder.read_next_frame().unwrap() {
        assert_eq!(f.delay, 5);
        frames += 1;
    }
    assert_eq!(frames, 21, "{stdout}");
}

/// The browser, if there is one: `None` (and the test passes, saying why) with
/// `GGE_SKIP_BROWSER=1`; a failure naming the package without it.
fn chromium() -> Option<PathBuf> {
    for name in ["chromium", "chromium-browser"] {
        for dir in std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()) {
            let path = dir.join(name);
            if path.is_file() {
                return Some(path);
            }
        }
    }
    if std::env::var("GGE_SKIP_BROWSER").is_ok_and(|v| v == "1") {
        eprintln!("SKIPPED: no chromium on PATH and GGE_SKIP_BROWSER=1: report.html was not opened in a browser");
        return None;
    }
    panic!("no chromium on PATH: install Debian's package `chromium` (.ci/run does), or set GGE_SKIP_BROWSER=1 to skip the browser test");
}

/// Runs headless Chromium on `page` with `args`, killed after a bound; its stdout and stderr
/// (through files: a pipe would fill with the dumped page and stall the browser).
fn headless(browser: &Path, profile: &Path, page: &Path, args: &[&str]) -> (String, String) {
    let (out, err) = (profile.with_extension("out"), profile.with_extension("err"));
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--enable-logging=stderr",
            "--no-first-run",
            "--hide-scrollbars",
            "--virtual-time-budget=4000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(format!("file://{}", page.display()))
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .expect("chromium starts");
    let deadline = Instant::now() + Duration::from_secs(90);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium did not finish within 90 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let read = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
    (read(&out), read(&err))
}

#[test]
fn the_run_report_draws_in_a_browser() {
    let tmp = tempfile::tempdir().unwrap();
    let run = short_run(tmp.path());
    let page = run.join("report.html");
    let html = std::fs::read_to_string(&page).expect("the run wrote report.html");
    for id in ["plot", "network", "filmstrip", "replay", "job"] {
        assert!(
            html.contains(&format!("<section id=\"{id}\"")),
            "no {id} section"
        );
    }
    assert!(!html.contains("src=\"http"), "the page fetches nothing");
    let Some(browser) = chromium() else { return };
    let profile = tmp.path().join("profile");
    let (dom, log) = headless(&browser, &profile, &page, &["--dump-dom"]);
    let status = dom
        .lines()
        .find_map(|l| {
            l.split("<pre id=\"status\" hidden=\"\">report-status ")
                .nth(1)
        })
        .unwrap_or_else(|| panic!("the viewer wrote no status; browser log:\n{log}"));
    let status = status.split('<').next().unwrap().replace("&quot;", "\"");
    let v: serde_json::Value = serde_json::from_str(&status).unwrap();
    assert_eq!(
        v["errors"],
        serde_json::json!([]),
        "console errors: {status}\n{log}"
    );
    assert!(v["plotPaths"].as_u64().unwrap() > 0, "no plot: {status}");
    assert!(
        v["networkNodes"].as_u64().unwrap() >= 2,
        "no network: {status}"
    );
    assert!(
        v["canvasPixels"].as_u64().unwrap() > 2000,
        "empty 3-D view: {status}\n{log}"
    );
    assert!(!log.contains("Uncaught"), "{log}");
    let shot = tmp.path().join("report.png");
    let screenshot = format!("--screenshot={}", shot.display());
    headless(
        &browser,
        &profile,
        &page,
        &[&screenshot, "--window-size=1280,2600"],
    );
    let png = tiny_skia::Pixmap::load_png(&shot).expect("a screenshot");
    let distinct: std::collections::HashSet<&[u8]> = png.data().chunks(4).collect();
    assert!(
        distinct.len() > 200,
        "a blank screenshot: {} colours",
        distinct.len()
    );
    if let Ok(keep) = std::env::var("GGE_KEEP_SCREENSHOT") {
        std::fs::copy(&shot, keep).unwrap();
    }
}
