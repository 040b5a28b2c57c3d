//! Lab deployment on loopback: mutual TLS made by deploy/make-certs.sh admits the lab's workers
//! and refuses others (each says why in one line), a worker whose endpoint is down says so and
//! joins once it is up, runs through the project's router (`coordinator router`) with and
//! without TLS access control, and one through a real `zenohd` where one is installed.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use support::*;

const JOB: &str = "pendulum-short.toml";
/// The workers' log filter: our lines and Zenoh's warnings.
const INFO: &str = "info,zenoh=warn";

/// Runs deploy/make-certs.sh into `out` for `hosts`.
fn make_certs(out: &Path, hosts: &[&str]) {
    let status = Command::new(repo().join("deploy/make-certs.sh"))
        .arg(out)
        .args(hosts)
        .stdout(Stdio::null())
        .status()
        .expect("deploy/make-certs.sh runs (it needs openssl)");
    assert!(status.success(), "make-certs.sh failed");
}

fn worker_args<'a>(endpoint: &'a str, id: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["worker", "--connect", endpoint, "--slots", "1", "--id", id];
    args.extend_from_slice(extra);
    args
}

/// `--job JOB --out OUT` of a coordinator with no local workers that waits for `workers`; the
/// bus options are each test's own (TLS, a router).
fn coordinator_args<'a>(
    job: &'a Path,
    out: &'a Path,
    workers: &'a str,
) -> Vec<&'a std::ffi::OsStr> {
    let mut args = job_args(job, out).to_vec();
    let wait = [
        "--local-workers",
        "0",
        "--min-workers",
        workers,
        "--no-progress",
    ];
    args.extend(wait.map(std::ffi::OsStr::new));
    args
}

#[test]
fn lab_workers_join_over_mutual_tls_and_a_foreign_certificate_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let quiet = run_with_workers(JOB, 2, &tmp.path().join("quiet"));
    let (lab, rogue) = (tmp.path().join("lab"), tmp.path().join("rogue"));
    make_certs(&lab, &["coordinator", "w1", "w2"]);
    make_certs(&rogue, &["intruder"]);
    // The intruder trusts the lab's CA, but its own certificate is not the lab's.
    std::fs::copy(lab.join("ca.pem"), rogue.join("intruder/ca.pem")).unwrap();
    let creds = |host: &str, dir: &Path| dir.join(host).display().to_string();
    let (coord_creds, out) = (creds("coordinator", &lab), tmp.path().join("run"));
    let job = job(JOB);
    let mut args = coordinator_args(&job, &out, "2");
    for a in ["--listen", "tls/127.0.0.1:0", "--credentials", &coord_creds] {
        args.push(a.as_ref());
    }
    let (mut coordinator, coordinator_log) = spawn_logged(&args, "warn");
    let endpoint = format!("tls/127.0.0.1:{}", coordinator.bound_port());
    let intruder_creds = creds("intruder", &rogue);
    let intruder_args = worker_args(&endpoint, "intruder", &["--credentials", &intruder_creds]);
    let (_intruder, intruder_log) = spawn_logged(&intruder_args, INFO);
    let refused = line_with(&intruder_log, "not on the bus");
    eprintln!("the intruder says: {refused}");
    let (w1, w2) = (creds("w1", &lab), creds("w2", &lab));
    let _w1 = spawn_logged(&worker_args(&endpoint, "w1", &["--credentials", &w1]), INFO);
    let _w2 = spawn_logged(&worker_args(&endpoint, "w2", &["--credentials", &w2]), INFO);
    finish(coordinator, |_| {});
    assert_eq!(read(&out, "generations.csv"), quiet);
    let coordinator_says: Vec<String> = coordinator_log.try_iter().collect();
    eprintln!("the coordinator says: {coordinator_says:#?}");
    assert!(
        coordinator_says.iter().any(|l| l.contains("certificate")),
        "{coordinator_says:#?}"
    );
    let mut seen = Vec::new();
    while let Ok(line) = intruder_log.try_recv() {
        seen.push(line);
    }
    assert!(
        !seen.iter().any(|l| l.contains("connected to the bus")),
        "the intruder joined: {seen:#?}"
    );
}

#[test]
fn a_worker_whose_endpoint_is_down_says_so_and_joins_once_it_is_up() {
    let tmp = tempfile::tempdir().unwrap();
    let quiet = run_with_workers(JOB, 1, &tmp.path().join("quiet"));
    // A port this test holds with nothing listening on it: the endpoint is down until the test
    // relays it to the coordinator, and no other process can take it meanwhile.
    let held = hold_port();
    let endpoint = format!("tcp/127.0.0.1:{}", held.port);
    let (_w, log) = spawn_logged(&worker_args(&endpoint, "early", &[]), INFO);
    let line = line_with(&log, "not on the bus");
    assert!(
        line.contains(&endpoint) && line.contains("cannot reach"),
        "{line}"
    );
    let out = tmp.path().join("run");
    let (c, port) = coordinator(&job(JOB), &out, 1);
    held.relay_to(port);
    line_with(&log, "connected to the bus");
    finish(c, |_| {});
    assert_eq!(read(&out, "generations.csv"), quiet);
}

/// `zenohd` in .tools/bin or on PATH, for the one interoperability case with a real `zenohd`:
/// the project's own router (`coordinator router`) serves every other router test. Without it
/// `test` is not run and says so on the terminal; `GGE_REQUIRE_ZENOHD=1` makes that a failure
/// (CI does not install zenohd).
fn zenohd(test: &str) -> Option<PathBuf> {
    let local = repo().join(".tools/bin/zenohd");
    let found = Some(local)
        .filter(|p| p.is_file())
        .or_else(|| on_path("zenohd"));
    if found.is_none() {
        let why = "no zenohd in .tools/bin or on PATH (the interoperability case; cargo install \
                   zenohd --version 1.10.2 --locked --root .tools runs it)";
        not_run("GGE_REQUIRE_ZENOHD", &format!("lab::{test}"), why);
    }
    found
}

/// A Zenoh router: the project's own (`coordinator router`) or an installed `zenohd`.
enum Router {
    Ours,
    Zenohd(PathBuf),
}

/// Starts `router` with `deploy/zenohd.json5`, or with `deploy/zenohd-tls.json5` and the router
/// credentials in `tls`, listening on a port it picks itself; returns it and its endpoint.
fn start_router(router: &Router, dir: &Path, tls: Option<&Path>) -> (Proc, String) {
    let config = dir.join("zenohd.json5");
    let (file, proto) = match tls {
        Some(_) => ("deploy/zenohd-tls.json5", "tls"),
        None => ("deploy/zenohd.json5", "tcp"),
    };
    let mut text = std::fs::read_to_string(repo().join(file)).unwrap();
    text = text.replace(
        &format!("{proto}/0.0.0.0:7447"),
        &format!("{proto}/127.0.0.1:0"),
    );
    if let Some(creds) = tls {
        text = text.replace("/etc/gge/credentials", &creds.display().to_string());
    }
    std::fs::write(&config, text).unwrap();
    let (mut command, says) = match router {
        Router::Ours => {
            let mut c = Command::new(COORDINATOR);
            c.arg("router");
            (c, "listening on ")
        }
        Router::Zenohd(path) => (Command::new(path), "can be reached at: "),
    };
    let mut child = command
        .arg("-c")
        .arg(&config)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let rx = lines_of(child.stdout.take().expect("piped stdout"));
    let process = Proc::new(child);
    let line = line_with(&rx, &format!("{says}{proto}/127.0.0.1:"));
    let endpoint = line.split(says).nth(1).unwrap().trim().to_string();
    (process, endpoint)
}

/// Two runs of different jobs, as clients of one router, share two workers (as clients too):
/// each run's `generations.csv` is its undisturbed one.
fn two_runs_share_workers(router: &Router) {
    let tmp = tempfile::tempdir().unwrap();
    let quiet_a = run_with_workers(JOB, 2, &tmp.path().join("quiet-a"));
    let quiet_b = run_with_workers("pendulum-divzero.toml", 2, &tmp.path().join("quiet-b"));
    let (_router, endpoint) = start_router(router, tmp.path(), None);
    let client = ["--mode", "client", "--connect", endpoint.as_str()];
    let run = |job_file: &str, out: &Path| {
        let job = job(job_file);
        let mut args = coordinator_args(&job, out, "2");
        args.extend(client.iter().map(std::ffi::OsStr::new));
        let c = coordinator_plain(&args);
        std::thread::spawn(move || finish(c, |_| {}))
    };
    let (dir_a, dir_b) = (tmp.path().join("a"), tmp.path().join("b"));
    let (a, b) = (run(JOB, &dir_a), run("pendulum-divzero.toml", &dir_b));
    let _w: Vec<_> = ["shared-1", "shared-2"]
        .iter()
        .map(|id| spawn_logged(&worker_args(&endpoint, id, &["--mode", "client"]), INFO))
        .collect();
    a.join().unwrap();
    b.join().unwrap();
    assert_eq!(read(&dir_a, "generations.csv"), quiet_a);
    assert_eq!(read(&dir_b, "generations.csv"), quiet_b);
}

#[test]
fn two_runs_share_workers_through_our_router() {
    two_runs_share_workers(&Router::Ours);
}

/// The same through a real `zenohd` 1.10, where one is installed: our processes speak to it.
#[test]
fn two_runs_share_workers_through_a_real_zenohd_router() {
    if let Some(zenohd) = zenohd("two_runs_share_workers_through_a_real_zenohd_router") {
        two_runs_share_workers(&Router::Zenohd(zenohd));
    }
}

/// Through a router with mutual TLS and deploy/zenohd-tls.json5's access-control rules, a
/// process holding a lab worker's certificate runs as a coordinator but gets no worker: its
/// queries to `gge/worker/**` are dropped by the router, while the real coordinator's run
/// completes undisturbed.
#[test]
fn a_worker_certificate_may_not_ask_workers_for_evaluations() {
    let tmp = tempfile::tempdir().unwrap();
    let quiet = run_with_workers(JOB, 2, &tmp.path().join("quiet"));
    let lab = tmp.path().join("lab");
    make_certs(
        &lab,
        &["coordinator=coord", "router=router", "w1", "w2", "w3"],
    );
    let (_router, endpoint) = start_router(&Router::Ours, tmp.path(), Some(&lab.join("router")));
    let creds = |host: &str| lab.join(host).display().to_string();
    let client = |c: String| {
        vec![
            "--mode".to_string(),
            "client".into(),
            "--connect".into(),
            endpoint.clone(),
            "--credentials".into(),
            c,
        ]
    };
    let job_file = job(JOB);
    let run = |out: &Path, c: String, log: &str| {
        let mut args: Vec<std::ffi::OsString> = coordinator_args(&job_file, out, "2")
            .iter()
            .map(|a| a.into())
            .collect();
        args.extend(client(c).into_iter().map(Into::into));
        spawn_logged(&args, log)
    };
    let (rogue_out, out) = (tmp.path().join("rogue"), tmp.path().join("run"));
    let (_rogue, rogue_log) = run(&rogue_out, creds("w3"), INFO);
    let (coordinator, _) = run(&out, creds("coord"), "warn");
    let _workers: Vec<_> = ["w1", "w2"]
        .iter()
        .map(|w| {
            let mut args = vec![
                "worker".to_string(),
                "--slots".into(),
                "1".into(),
                "--id".into(),
                w.to_string(),
            ];
            args.extend(client(creds(w)));
            spawn_logged(&args, INFO)
        })
        .collect();
    finish(coordinator, |_| {});
    assert_eq!(read(&out, "generations.csv"), quiet);
    let said: Vec<String> = rogue_log.try_iter().collect();
    eprintln!("the rogue coordinator says: {said:#?}");
    assert!(
        !said.iter().any(|l| l.contains("worker joined")),
        "{said:#?}"
    );
    let rows = std::fs::read_to_string(rogue_out.join("generations.csv")).unwrap_or_default();
    assert!(rows.lines().count() <= 1, "the rogue evaluated: {rows}");
}
