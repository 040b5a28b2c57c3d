//! Shared by the cluster tests: start real coordinator and worker processes, wait for a run
//! with a bound, read its run directory.

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

pub const COORDINATOR: &str = env!("CARGO_BIN_EXE_coordinator");
/// No test waits longer than this for a run.
pub const RUN_LIMIT: Duration = Duration::from_secs(240);
/// No test waits longer than this for a log line.
pub const LINE_LIMIT: Duration = Duration::from_secs(30);

pub fn job(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/jobs")
        .join(name)
}

/// A child process killed when dropped, so a failing test leaves nothing running. When its
/// stdout is piped its lines arrive on `stdout`; lines read before [`follow`] wait in `early`.
pub struct Proc {
    pub child: Child,
    stdout: Option<Receiver<String>>,
    early: Vec<String>,
}

impl Proc {
    pub fn new(child: Child) -> Self {
        Proc {
            child,
            stdout: None,
            early: Vec::new(),
        }
    }

    /// A process whose piped stdout is read line by line from now on.
    pub fn piped(mut child: Child) -> Self {
        let stdout = child.stdout.take().expect("piped stdout");
        Proc {
            stdout: Some(lines_of(stdout)),
            child,
            early: Vec::new(),
        }
    }

    pub fn signal(&self, signal: &str) {
        let ok = Command::new("kill")
            .args([&format!("-{signal}"), &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success(), "kill -{signal} failed");
    }

    /// The port the coordinator says it listens on (its `listening on tcp/127.0.0.1:PORT`
    /// line), within [`LINE_LIMIT`].
    pub fn bound_port(&mut self) -> u16 {
        let rx = self
            .stdout
            .as_ref()
            .expect("a coordinator with piped stdout");
        let line = wait_line(rx, "listening on ", &mut self.early);
        line.rsplit(':').next().unwrap().trim().parse().unwrap()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.signal_quietly("CONT");
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Proc {
    fn signal_quietly(&self, signal: &str) -> std::io::Result<std::process::ExitStatus> {
        Command::new("kill")
            .args([&format!("-{signal}"), &self.child.id().to_string()])
            .stderr(Stdio::null())
            .status()
    }
}

pub fn worker(port: u16, id: &str) -> Proc {
    worker_with(port, id, &[])
}

/// A worker that answers every evaluation after its first `after` with fitness `fitness`.
pub fn lying_worker(port: u16, id: &str, fitness: f64, after: u64) -> Proc {
    let (fitness, after) = (fitness.to_string(), after.to_string());
    worker_with(port, id, &["--lie", &fitness, "--lie-after", &after])
}

pub fn worker_with(port: u16, id: &str, extra: &[&str]) -> Proc {
    let child = Command::new(COORDINATOR)
        .args([
            "worker",
            "--connect",
            &format!("tcp/127.0.0.1:{port}"),
            "--slots",
            "1",
            "--id",
            id,
        ])
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .expect("worker starts");
    Proc::new(child)
}

/// The coordinator with exactly `args` (no bus options of its own: `--in-process`, `compare
/// --local-workers N`, …), its stdout piped for [`follow`] and [`finish`].
pub fn coordinator_plain(args: &[&std::ffi::OsStr]) -> Proc {
    let child = Command::new(COORDINATOR)
        .args(args)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .expect("coordinator starts");
    Proc::piped(child)
}

/// A coordinator listening on loopback port `port` (0: one the OS picks when it binds) that
/// waits for `min_workers` workers; returns it and the port it says it bound. `args` select the
/// job (`--job FILE --out DIR`) or the run to resume (`--resume DIR`). Its workers are the
/// test's, trusted as a cluster of its own machines (`--verify 0`) unless `args` say
/// otherwise; `--local-workers 0` unless `args` say how many.
pub fn coordinator_with(port: u16, args: &[&std::ffi::OsStr], min_workers: usize) -> (Proc, u16) {
    let listen = format!("tcp/127.0.0.1:{port}");
    let min_workers = min_workers.to_string();
    let has = |flag: &str| args.iter().any(|a| *a == flag);
    let mut bus = vec![
        "--listen",
        &listen,
        "--min-workers",
        &min_workers,
        "--no-progress",
        "--eval-timeout",
        "10",
    ];
    if !has("--verify") {
        bus.extend(["--verify", "0"]);
    }
    if !has("--local-workers") {
        bus.extend(["--local-workers", "0"]);
    }
    let all: Vec<&std::ffi::OsStr> = args
        .iter()
        .copied()
        .chain(bus.iter().map(|a| a.as_ref()))
        .collect();
    let mut c = coordinator_plain(&all);
    let bound = c.bound_port();
    assert!(
        port == 0 || bound == port,
        "asked for port {port}, bound {bound}"
    );
    (c, bound)
}

/// A coordinator of `job` into `out` on a port it binds itself; returns it and that port.
pub fn coordinator(job: &Path, out: &Path, min_workers: usize) -> (Proc, u16) {
    coordinator_with(
        0,
        &[
            "--job".as_ref(),
            job.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ],
        min_workers,
    )
}

/// Reads the coordinator's stdout until it exits (within [`RUN_LIMIT`]); `on_line` sees each
/// line and may return `false` to stop reading (the process is then left to the caller).
pub fn follow(c: &mut Proc, mut on_line: impl FnMut(&str) -> bool) -> Vec<String> {
    let deadline = Instant::now() + RUN_LIMIT;
    let mut lines = Vec::new();
    for line in std::mem::take(&mut c.early) {
        let go_on = on_line(&line);
        lines.push(line);
        if !go_on {
            return lines;
        }
    }
    let rx = c.stdout.as_ref().expect("piped stdout");
    loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(line) => {
                let go_on = on_line(&line);
                lines.push(line);
                if !go_on {
                    return lines;
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return lines,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        assert!(
            Instant::now() < deadline,
            "the run did not finish within {RUN_LIMIT:?}; output so far: {lines:#?}"
        );
    }
}

/// Follows the coordinator to its end and checks that it succeeded.
pub fn finish(mut c: Proc, mut on_line: impl FnMut(&str)) -> Vec<String> {
    let lines = follow(&mut c, |l| {
        on_line(l);
        true
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(status) = c.child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the coordinator did not exit");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(
        status.success(),
        "coordinator failed ({status}); output: {lines:#?}"
    );
    lines
}

/// Runs the job file `job` in process (`--in-process`, 2 threads) into `out`; returns its
/// stdout lines.
pub fn run_in_process(job: &Path, out: &Path) -> Vec<String> {
    let c = coordinator_plain(&[
        "--job".as_ref(),
        job.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--in-process".as_ref(),
        "--threads".as_ref(),
        "2".as_ref(),
        "--no-progress".as_ref(),
    ]);
    finish(c, |_| {})
}

/// Runs `job` with `workers` workers; returns the run directory's `generations.csv`.
pub fn run_with_workers(job_file: &str, workers: usize, dir: &Path) -> String {
    let (c, port) = coordinator(&job(job_file), dir, workers);
    let _ws: Vec<Proc> = (0..workers)
        .map(|i| worker(port, &format!("w{i}-{port}")))
        .collect();
    finish(c, |_| {});
    read(dir, "generations.csv")
}

/// Runs `job_file` with 2 workers into `dir`, stops the coordinator (SIGSTOP) as soon as it
/// has printed generation `generation`'s line, reads the generation of the checkpoint it left,
/// kills it (SIGKILL), resumes it from `dir` on the same workers and follows it to its end;
/// returns the resumed run's stdout lines and the checkpoint's generation (where the resumed
/// run must start).
pub fn killed_and_resumed(job_file: &str, dir: &Path, generation: u32) -> (Vec<String>, u32) {
    let (mut c, port) = coordinator(&job(job_file), dir, 2);
    let _w = [worker(port, "a"), worker(port, "b")];
    let line = format!("gen {generation} ");
    let seen = follow(&mut c, |l| !l.starts_with(&line));
    assert!(
        seen.last().is_some_and(|l| l.starts_with(&line)),
        "{seen:#?}"
    );
    c.signal("STOP");
    let at = coordinator::checkpoint::Checkpoint::load(dir)
        .expect("a checkpoint after the first generation")
        .evolution
        .generation();
    c.signal("KILL");
    let _ = c.child.wait();
    // The workers reconnect to the resumed coordinator on the same endpoint.
    let (resumed, _) = coordinator_with(port, &["--resume".as_ref(), dir.as_os_str()], 2);
    (finish(resumed, |_| {}), at)
}

/// The generation of the first `gen N …` line.
pub fn first_generation(lines: &[String]) -> u32 {
    lines
        .iter()
        .find_map(|l| l.strip_prefix("gen "))
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no generation line: {lines:#?}"))
}

/// Replays the run's `best.toml` with `coordinator replay` into `<run>/episode.csv`, checks
/// that the replay reproduces the fitness `best.toml` recorded, and returns that fitness.
pub fn replay_reproduces_best(job_file: &str, run: &Path) -> f64 {
    let recorded: f64 = read(run, "best.toml")
        .lines()
        .find_map(|l| l.strip_prefix("fitness = "))
        .expect("best.toml has a fitness")
        .parse()
        .unwrap();
    let replay = Command::new(COORDINATOR)
        .args(["replay", "--job"])
        .arg(job(job_file))
        .arg("--best")
        .arg(run.join("best.toml"))
        .arg("--out")
        .arg(run.join("episode.csv"))
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let said = String::from_utf8_lossy(&replay.stdout);
    // "replayed N steps, fitness F: PATH": F itself, not a number that starts like it.
    let replayed: f64 = said
        .split_once("fitness ")
        .and_then(|(_, rest)| rest.split_once(':'))
        .and_then(|(f, _)| f.parse().ok())
        .unwrap_or_else(|| panic!("no fitness in what replay said: {said}"));
    assert_eq!(
        replayed.to_bits(),
        recorded.to_bits(),
        "replay said {said}, best.toml has {recorded}"
    );
    recorded
}

/// The text of a file of a run directory.
pub fn read(dir: &Path, file: &str) -> String {
    std::fs::read_to_string(dir.join(file))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()))
}

/// A counter of the run's `summary.toml`, e.g. `redispatched`.
pub fn counter(dir: &Path, name: &str) -> u64 {
    let summary = read(dir, "summary.toml");
    summary
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{name} = ")))
        .unwrap_or_else(|| panic!("no {name} in {summary}"))
        .parse()
        .unwrap()
}

/// The lines of `reader` (a child's stdout or stderr) as they come, read on a thread of their own.
pub fn lines_of(reader: impl std::io::Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(reader).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// A process (stdout piped, for [`finish`]) whose stderr lines arrive on the receiver.
pub fn spawn_logged<S: AsRef<std::ffi::OsStr>>(args: &[S], log: &str) -> (Proc, Receiver<String>) {
    let mut child = Command::new(COORDINATOR)
        .args(args)
        .env("RUST_LOG", log)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("process starts");
    let rx = lines_of(child.stderr.take().expect("piped stderr"));
    (Proc::piped(child), rx)
}

/// The first line containing `needle` (within [`LINE_LIMIT`]), keeping the ones read before it.
pub fn wait_line(rx: &Receiver<String>, needle: &str, seen: &mut Vec<String>) -> String {
    let deadline = Instant::now() + LINE_LIMIT;
    while Instant::now() < deadline {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(100)) {
            if line.contains(needle) {
                return line;
            }
            seen.push(line);
        }
    }
    panic!("no line with {needle:?} within {LINE_LIMIT:?}; lines: {seen:#?}");
}
