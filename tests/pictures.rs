//! Pictures of a run, checked as a person would look at them: `coordinator replay --gif
//! --filmstrip` writes a GIF and a PNG strip; the run's `report.html`, opened in headless
//! Chromium, draws its plot and its network without a console error; and its 3-D view, opened
//! at two moments of the replay, shows each body of the robot where the replay has it then.
//!
//! Chromium is Debian's package `chromium` (`scripts/test` installs it). Without it the browser
//! tests fail, saying so, unless `GGE_SKIP_BROWSER=1` is set (for a machine without it): they
//! then say SKIPPED on the terminal. In CI (`GGE_CI=1`), or once scripts/test has installed it
//! (`GGE_REQUIRE_BROWSER=1`), they fail without it whatever `GGE_SKIP_BROWSER` says.

mod support;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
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
    let (job, best) = (job("pendulum-short.toml"), run.join("best.toml"));
    let mut args: Vec<&OsStr> = vec!["replay".as_ref(), "--job".as_ref(), job.as_os_str()];
    args.extend([OsStr::new("--best"), best.as_os_str()]);
    args.extend(["--seconds", "2", "--speed", "2", "--frames", "4"].map(OsStr::new));
    args.extend([OsStr::new("--gif"), gif.as_os_str()]);
    args.extend([OsStr::new("--filmstrip"), strip.as_os_str()]);
    let stdout = coordinator_says(&args);
    assert!(stdout.contains("filmstrip of 4 frames"), "{stdout}");
    let png = tiny_skia::Pixmap::load_png(&strip).unwrap();
    assert_eq!((png.width(), png.height()), (4 * 320 + 3 * 4, 240));
    // 2 s at twice real time, 20 frames a second: 1 s of animation, 21 frames (both ends).
    let mut frames = 0;
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(&gif).unwrap())
        .unwrap();
    assert_eq!((decoder.width(), decoder.height()), (640, 480));
    while let Some(f) = decoder.read_next_frame().unwrap() {
        assert_eq!(f.delay, 5);
        frames += 1;
    }
    assert_eq!(frames, 21, "{stdout}");
}

/// The browser, if there is one: `None` (the test then returns, having said SKIPPED) with
/// `GGE_SKIP_BROWSER=1` where the run does not require it; a failure naming the package
/// otherwise.
fn chromium(test: &str) -> Option<PathBuf> {
    if let Some(path) = on_path("chromium").or_else(|| on_path("chromium-browser")) {
        return Some(path);
    }
    let install = "install Debian's package `chromium` (scripts/test does)";
    if std::env::var("GGE_SKIP_BROWSER").is_ok_and(|v| v == "1") {
        let why = format!("no chromium on PATH and GGE_SKIP_BROWSER=1: {install}");
        skip("GGE_REQUIRE_BROWSER", &format!("pictures::{test}"), &why);
        return None;
    }
    panic!("no chromium on PATH: {install}, or set GGE_SKIP_BROWSER=1 to skip the browser tests");
}

/// Runs headless Chromium on `url` with `args`, killed after a bound; its stdout and stderr
/// (through files: a pipe would fill with the dumped page and stall the browser).
fn headless(browser: &Path, profile: &Path, url: &str, args: &[&str]) -> (String, String) {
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
        .arg(url)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .expect("chromium starts");
    wait_exit(&mut child, Duration::from_secs(90), "chromium");
    let read = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
    (read(&out), read(&err))
}

/// The page's status line (`<pre id="status">report-status {…}`) in a dumped DOM.
fn status(dom: &str, log: &str) -> serde_json::Value {
    let status = dom
        .lines()
        .find_map(|l| {
            l.split("<pre id=\"status\" hidden=\"\">report-status ")
                .nth(1)
        })
        .unwrap_or_else(|| panic!("the viewer wrote no status; browser log:\n{log}"));
    let status = status.split('<').next().unwrap().replace("&quot;", "\"");
    serde_json::from_str(&status).unwrap()
}

#[test]
fn coordinator_report_rewrites_a_runs_report_from_its_replay_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let run = short_run(tmp.path());
    std::fs::remove_file(run.join("report.html")).unwrap();
    // A champion that cannot be replayed: the report must draw the run's own replay.csv.
    let best = read(&run, "best.toml");
    let genome = best.lines().find(|l| l.starts_with("genome = ")).unwrap();
    std::fs::write(
        run.join("best.toml"),
        best.replace(genome, "genome = [1.0]"),
    )
    .unwrap();
    let stdout = coordinator_says(&["report".as_ref(), run.as_os_str()]);
    assert!(stdout.contains("report.html"), "{stdout}");
    let html = read(&run, "report.html");
    assert!(
        html.contains("<table class=\"summary\"><tr><th>job</th><td>pendulum-short</td>"),
        "the run summary is a table"
    );
    for id in ["plot", "network", "filmstrip", "replay", "job"] {
        assert!(
            html.contains(&format!("<section id=\"{id}\"")),
            "no {id} section"
        );
    }
    let out = coordinator_output(&["report".as_ref(), tmp.path().as_os_str()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("neither a run directory"),
        "{stderr}"
    );
}

#[test]
fn a_run_in_progress_has_a_report_that_draws_in_a_browser() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let job = job("pendulum-short.toml");
    let _c = coordinator_plain(&[
        "--job".as_ref(),
        job.as_os_str(),
        "--out".as_ref(),
        run.as_os_str(),
        "--in-process".as_ref(),
        "--no-progress".as_ref(),
        "--generations".as_ref(),
        "100000".as_ref(),
        "--report-every".as_ref(),
        "0".as_ref(),
    ]);
    let page = run.join("report.html");
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while !page.is_file() {
        assert!(
            std::time::Instant::now() < deadline,
            "no report.html within 60 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let html = read(&run, "report.html");
    assert!(
        html.contains("<p id=\"in-progress\">In progress: "),
        "{html}"
    );
    assert!(!run.join("summary.toml").exists(), "the run is still going");
    let Some(browser) = chromium("a_run_in_progress_has_a_report_that_draws_in_a_browser") else {
        return;
    };
    let url = format!("file://{}", page.display());
    let (dom, log) = headless(&browser, &tmp.path().join("profile"), &url, &["--dump-dom"]);
    let v = status(&dom, &log);
    assert_eq!(
        v["errors"],
        serde_json::json!([]),
        "console errors: {v}\n{log}"
    );
    assert!(v["plotPaths"].as_u64().unwrap() > 0, "no plot: {v}");
}

#[test]
fn the_run_report_draws_in_a_browser() {
    let tmp = tempfile::tempdir().unwrap();
    let run = short_run(tmp.path());
    let page = run.join("report.html");
    let html = read(&run, "report.html");
    for id in ["plot", "network", "filmstrip", "replay", "job"] {
        assert!(
            html.contains(&format!("<section id=\"{id}\"")),
            "no {id} section"
        );
    }
    assert!(!html.contains("src=\"http"), "the page fetches nothing");
    let Some(browser) = chromium("the_run_report_draws_in_a_browser") else {
        return;
    };
    let profile = tmp.path().join("profile");
    let url = format!("file://{}", page.display());
    let (dom, log) = headless(&browser, &profile, &url, &["--dump-dom"]);
    let v = status(&dom, &log);
    assert_eq!(
        v["errors"],
        serde_json::json!([]),
        "console errors: {v}\n{log}"
    );
    assert!(v["plotPaths"].as_u64().unwrap() > 0, "no plot: {v}");
    assert!(v["networkNodes"].as_u64().unwrap() >= 2, "no network: {v}");
    assert!(!log.contains("Uncaught"), "{log}");
    let shot = tmp.path().join("report.png");
    let screenshot = format!("--screenshot={}", shot.display());
    headless(
        &browser,
        &profile,
        &url,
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

/// The replay data `report.html` embeds: the parts (name, colour) and, per frame, the time and
/// each part's position and rotation.
fn replay_data(html: &str) -> serde_json::Value {
    let open = "<script id=\"replay-data\" type=\"application/json\">";
    let from = html.find(open).expect("the page has replay data") + open.len();
    let to = from + html[from..].find("</script>").unwrap();
    serde_json::from_str(&html[from..to]).unwrap()
}

/// The centre of part `part` at frame `frame` of the replay data.
fn centre(data: &serde_json::Value, frame: usize, part: usize) -> [f64; 3] {
    let pose = &data["frames"][frame]["poses"][part];
    [0, 1, 2].map(|i| pose[i].as_f64().unwrap())
}

fn numbers_of(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Where the world's point `p` is in a screenshot of the page whose 3-D view is `view` (the
/// page's status: the picture's box on the page and the camera's projection × view matrix).
fn on_screen(view: &serde_json::Value, p: [f64; 3]) -> (f64, f64) {
    let (m, b) = (numbers_of(&view["matrix"]), numbers_of(&view["box"]));
    let point = [p[0], p[1], p[2], 1.0];
    let clip = |row: usize| (0..4).map(|col| m[4 * col + row] * point[col]).sum::<f64>();
    let (x, y) = (clip(0) / clip(3), clip(1) / clip(3));
    (b[0] + (x + 1.0) / 2.0 * b[2], b[1] + (1.0 - y) / 2.0 * b[3])
}

/// Whether `pixel` shows a body of colour `color`, lit: clearly coloured (sky, ground and the
/// grey parts are nearly grey), and of its hue (the colour beyond its grey part points the
/// same way; light and shade scale it).
fn tinted(pixel: [u8; 3], color: [u8; 3]) -> bool {
    let chroma = |c: [u8; 3]| {
        let grey = f64::from(*c.iter().min().unwrap());
        c.map(|v| f64::from(v) - grey)
    };
    let (a, b) = (chroma(pixel), chroma(color));
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let cos = (0..3).map(|i| a[i] * b[i]).sum::<f64>() / (norm(a) * norm(b)).max(1e-9);
    norm(a) > 30.0 && cos > 0.95
}

/// The share of the 5 × 5 pixels around `at` that show a body of colour `color`.
fn share_tinted(png: &tiny_skia::Pixmap, at: (f64, f64), color: [u8; 3]) -> f64 {
    let (cx, cy) = (at.0.round() as i64, at.1.round() as i64);
    let mut hits = 0;
    for (dx, dy) in (-2..=2).flat_map(|dx| (-2..=2).map(move |dy| (dx, dy))) {
        let (x, y) = (cx + dx, cy + dy);
        let p = u32::try_from(x)
            .ok()
            .zip(u32::try_from(y).ok())
            .and_then(|(x, y)| png.pixel(x, y));
        hits += p.is_some_and(|p| tinted([p.red(), p.green(), p.blue()], color)) as u32;
    }
    f64::from(hits) / 25.0
}

/// The report opened at `t` s (`report.html#t=T`, the replay paused there): the page's status
/// of its 3-D view, and a screenshot of the page.
fn view_at(
    browser: &Path,
    dir: &Path,
    page: &Path,
    t: f64,
) -> (serde_json::Value, tiny_skia::Pixmap) {
    let (profile, shot) = (
        dir.join(format!("profile-{t}")),
        dir.join(format!("at-{t}.png")),
    );
    let url = format!("file://{}#t={t}", page.display());
    let screenshot = format!("--screenshot={}", shot.display());
    let args = ["--dump-dom", &screenshot, "--window-size=1280,3200"];
    let (dom, log) = headless(browser, &profile, &url, &args);
    let v = status(&dom, &log);
    assert_eq!(
        v["errors"],
        serde_json::json!([]),
        "console errors: {v}\n{log}"
    );
    let png = tiny_skia::Pixmap::load_png(&shot).expect("a screenshot");
    let b = numbers_of(&v["view"]["box"]);
    assert!(
        b[1] + b[3] <= f64::from(png.height()),
        "the 3-D view is below the screenshot: {v}"
    );
    if let Ok(keep) = std::env::var("GGE_KEEP_VIEWS") {
        std::fs::copy(&shot, Path::new(&keep).join(format!("at-{t}.png"))).unwrap();
    }
    (v["view"].clone(), png)
}

/// tests/jobs/stepper-lift.toml's replay: the frames at which foot fa, then foot fb, is up (the
/// middle of the frames within 1 cm of its highest; each foot up at its moment and down at the
/// other's), after checking that the page's replay data has the feet where the run's
/// `replay.csv` has them.
fn lift_moments(data: &serde_json::Value, run: &Path, feet: [usize; 2]) -> [usize; 2] {
    let frames = data["frames"].as_array().unwrap().len();
    let z = |frame: usize, part: usize| centre(data, frame, part)[2];
    let highest = |part| {
        let top = (0..frames).map(|f| z(f, part)).fold(f64::MIN, f64::max);
        let up: Vec<usize> = (0..frames).filter(|&f| z(f, part) > top - 0.01).collect();
        up[up.len() / 2]
    };
    let moments = feet.map(highest);
    let csv = read(run, "replay.csv");
    let (time, heights) = (
        column(&csv, "time"),
        [column(&csv, "fa.z"), column(&csv, "fb.z")],
    );
    for (i, &m) in moments.iter().enumerate() {
        let (up, down) = (feet[i], feet[1 - i]);
        assert!(
            z(m, up) - z(m, down) > 0.15,
            "the feet at frame {m}: {data}"
        );
        let t = data["frames"][m]["t"].as_f64().unwrap();
        let row = time.iter().position(|&r| (r - t).abs() < 1e-3).unwrap();
        for (k, &foot) in feet.iter().enumerate() {
            let said = heights[k][row];
            assert!(
                (z(m, foot) - said).abs() < 1e-3,
                "replay.csv: {said} at {t} s"
            );
        }
    }
    moments
}

/// The 3-D view draws the robot where the replay has it, at two moments: opened at the moment
/// foot fa is up (and fb down), then at the moment fb is up (and fa down), the screenshot shows
/// each foot's colour around the projection of its centre then, and not around where it is at
/// the other moment (a view that does not go to the moment asked, or that draws a foot at
/// another frame's pose, or does not draw it, fails).
#[test]
fn the_3d_view_shows_each_body_where_the_replay_has_it_at_two_moments() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    run_in_process(&job("stepper-lift.toml"), &run);
    let page = run.join("report.html");
    let data = replay_data(&read(&run, "report.html"));
    let parts = data["parts"].as_array().unwrap();
    let part = |name: &str| parts.iter().position(|p| p["name"] == name).unwrap();
    let feet = [part("fa"), part("fb")];
    let colour = |i: usize| {
        let c = parts[i]["color"].as_u64().unwrap() as u32;
        [(c >> 16) as u8, (c >> 8) as u8, c as u8]
    };
    let moments = lift_moments(&data, &run, feet);
    let Some(browser) =
        chromium("the_3d_view_shows_each_body_where_the_replay_has_it_at_two_moments")
    else {
        return;
    };
    for &m in &moments {
        let t = data["frames"][m]["t"].as_f64().unwrap();
        let (view, png) = view_at(&browser, tmp.path(), &page, t);
        for &foot in &feet {
            let name = parts[foot]["name"].as_str().unwrap();
            let here = on_screen(&view, centre(&data, m, foot));
            let seen = share_tinted(&png, here, colour(foot));
            assert!(
                seen >= 0.8,
                "at {t} s {name} is not drawn around {here:?} ({seen}): {view}"
            );
            for &other in moments.iter().filter(|&&o| o != m) {
                let there = on_screen(&view, centre(&data, other, foot));
                let seen = share_tinted(&png, there, colour(foot));
                let when = &data["frames"][other]["t"];
                assert!(
                    seen <= 0.2,
                    "at {t} s {name} is drawn where it is at {when} s, {there:?} ({seen}): {view}"
                );
            }
        }
        assert_eq!(
            view["index"], m,
            "the page says it drew another frame: {view}"
        );
    }
}
