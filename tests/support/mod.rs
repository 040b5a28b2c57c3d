//! Shared by the cluster tests: start real coordinator and worker processes, wait for a run
//! or a log line with a bound, read its run directory, and skip (or, where the test command
//! installed it, fail) a test whose tool is missing.

#![allow(dead_code)]

use std::ffi::OsStr;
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

/// The repository's root (the workspace, one above the coordinator's package).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A job file of tests/jobs.
pub fn job(name: &str) -> PathBuf {
    repo().join("tests/jobs").join(name)
}

/// The first file `name` in a directory of PATH.
pub fn on_path(name: &str) -> Option<PathBuf> {
    std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default())
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

/// A Zenoh peer's configuration for a test's own session: multicast scouting off, and
/// `endpoints` (e.g. `tcp/127.0.0.1:0`) under `key` (`listen/endpoints` or
/// `connect/endpoints`).
pub fn peer_config(key: &str, endpoints: &[&str]) -> zenoh::Config {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", r#""peer""#).unwrap();
    let list: Vec<String> = endpoints.iter().map(|e| format!("{e:?}")).collect();
    config
        .insert_json5(key, &format!("[{}]", list.join(", ")))
        .unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    config
}

/// The text of `scenarios/<name>.toml` with `edits` (text replacements, each of which must
/// apply).
pub fn scenario_text(name: &str, edits: &[(&str, &str)]) -> String {
    let file = repo().join("scenarios").join(format!("{name}.toml"));
    let mut text = std::fs::read_to_string(file).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{name}.toml has no `{from}`");
        text = text.replace(from, to);
    }
    text
}

/// The job `text` written into `dir` as `<name>.toml` beside a copy of the scenario robots (the
/// robot paths of scenarios/*.toml are relative); its path.
pub fn beside_scenario_robots(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    for robot in std::fs::read_dir(repo().join("scenarios/robots")).unwrap() {
        let robot = robot.unwrap().path();
        std::fs::copy(&robot, dir.join("robots").join(robot.file_name().unwrap())).unwrap();
    }
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `scenarios/<name>.toml` with `edits` applied ([`scenario_text`]), written into `dir` beside
/// a copy of the scenario robots; its path.
pub fn edited_scenario(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    beside_scenario_robots(dir, name, &scenario_text(name, edits))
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
    worker_with_slots(port, id, 1, extra)
}

/// A worker of `slots` evaluations at once, with `extra` arguments.
pub fn worker_with_slots(port: u16, id: &str, slots: u32, extra: &[&str]) -> Proc {
    let child = Command::new(COORDINATOR)
        .args([
            "worker",
            "--connect",
            &format!("tcp/127.0.0.1:{port}"),
            "--slots",
            &slots.to_string(),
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

/// The coordinator's arguments: `args` (the job, `--job FILE --out DIR`, or the run to
/// resume, `--resume DIR`), listening on loopback port `port` (0: one the OS picks when it
/// binds), waiting for `min_workers` workers. Its workers are the test's, trusted as a cluster
/// of its own machines (`--verify 0`) unless `args` say otherwise; `--local-workers 0` unless
/// `args` say how many.
fn bus_args<'a>(
    args: &[&'a std::ffi::OsStr],
    listen: &'a str,
    min_workers: &'a str,
) -> Vec<&'a std::ffi::OsStr> {
    let has = |flag: &str| args.iter().any(|a| *a == flag);
    let mut bus = vec![
        "--listen",
        listen,
        "--min-workers",
        min_workers,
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
    args.iter()
        .copied()
        .chain(bus.into_iter().map(std::ffi::OsStr::new))
        .collect()
}

/// A coordinator of `args` ([`bus_args`]) on loopback port `port`; returns it and the port it
/// says it bound. Pass 0: a port another process just left may be taken meanwhile. Workers
/// that must find a restarted coordinator on the endpoint they know connect to a
/// [`HeldPort`] instead ([`resume_on`]).
pub fn coordinator_with(port: u16, args: &[&std::ffi::OsStr], min_workers: usize) -> (Proc, u16) {
    let (listen, min_workers) = (format!("tcp/127.0.0.1:{port}"), min_workers.to_string());
    let mut c = coordinator_plain(&bus_args(args, &listen, &min_workers));
    let bound = c.bound_port();
    assert!(
        port == 0 || bound == port,
        "asked for port {port}, bound {bound}"
    );
    (c, bound)
}

/// [`coordinator_with`] on a port of its own, whose log (filter `log`) arrives line by line on
/// the receiver.
pub fn logged_coordinator(
    args: &[&std::ffi::OsStr],
    min_workers: usize,
    log: &str,
) -> (Proc, u16, Receiver<String>) {
    let min_workers = min_workers.to_string();
    let (mut c, rx) = spawn_logged(&bus_args(args, "tcp/127.0.0.1:0", &min_workers), log);
    let bound = c.bound_port();
    (c, bound, rx)
}

/// `--job JOB --out OUT`.
pub fn job_args<'a>(job: &'a Path, out: &'a Path) -> [&'a std::ffi::OsStr; 4] {
    [
        "--job".as_ref(),
        job.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]
}

/// A coordinator of `job` into `out` on a port it binds itself; returns it and that port.
pub fn coordinator(job: &Path, out: &Path, min_workers: usize) -> (Proc, u16) {
    coordinator_with(0, &job_args(job, out), min_workers)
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
    let status = wait_exit(&mut c.child, Duration::from_secs(30), "the coordinator");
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

/// Runs the job file `job_file` of tests/jobs with `workers` workers; returns the run
/// directory's `generations.csv`.
pub fn run_with_workers(job_file: &str, workers: usize, dir: &Path) -> String {
    run_job_with_workers(&job(job_file), workers, dir)
}

/// Runs the job file `job` with `workers` workers; returns the run directory's
/// `generations.csv`.
pub fn run_job_with_workers(job: &Path, workers: usize, dir: &Path) -> String {
    let (c, port) = coordinator(job, dir, workers);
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
    let endpoint = hold_port();
    let (mut c, port) = coordinator(&job(job_file), dir, 2);
    endpoint.relay_to(port);
    let _w = [worker(endpoint.port, "a"), worker(endpoint.port, "b")];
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
    (resume_on(&endpoint, dir, &[]), at)
}

/// A run of `job` into `dir` that checkpoints after every result (`--checkpoint-every 0`),
/// behind a held port so that a resumed run finds its workers again ([`resume_on`]), with two
/// workers of ids `ids`: the coordinator, the held port and the workers.
pub fn checkpointing_run(job: &Path, dir: &Path, ids: [&str; 2]) -> (Proc, HeldPort, [Proc; 2]) {
    let mut args = job_args(job, dir).to_vec();
    args.extend(["--checkpoint-every", "0"].map(std::ffi::OsStr::new));
    let endpoint = hold_port();
    let (c, port) = coordinator_with(0, &args, 2);
    endpoint.relay_to(port);
    let workers = ids.map(|id| worker(endpoint.port, id));
    (c, endpoint, workers)
}

/// Resumes the run in `dir` (with `extra` arguments) on a port of its own, relays `endpoint`
/// (where the run's workers are connected) to it, and follows it to its end.
pub fn resume_on(endpoint: &HeldPort, dir: &Path, extra: &[&std::ffi::OsStr]) -> Vec<String> {
    let mut args = vec!["--resume".as_ref(), dir.as_os_str()];
    args.extend_from_slice(extra);
    let (resumed, port) = coordinator_with(0, &args, 2);
    endpoint.relay_to(port);
    finish(resumed, |_| {})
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

/// The fitness a run's `best.toml` recorded.
pub fn recorded_fitness(run: &Path) -> f64 {
    read(run, "best.toml")
        .lines()
        .find_map(|l| l.strip_prefix("fitness = "))
        .expect("best.toml has a fitness")
        .parse()
        .unwrap()
}

/// `coordinator replay --job JOB --best RUN/best.toml --out RUN/episode.csv` with `extra`
/// arguments (e.g. `--seconds 20`), within [`LINE_LIMIT`]; checks that it succeeded and returns
/// what it printed.
pub fn replay(job: &Path, run: &Path, extra: &[&str]) -> String {
    let (best, out) = (run.join("best.toml"), run.join("episode.csv"));
    let mut args: Vec<&OsStr> = vec!["replay".as_ref(), "--job".as_ref(), job.as_os_str()];
    args.extend([
        OsStr::new("--best"),
        best.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    args.extend(extra.iter().map(OsStr::new));
    coordinator_says(&args)
}

/// The coordinator run with `args` to its end (`RUST_LOG=warn`), within [`LINE_LIMIT`].
pub fn coordinator_output(args: &[&OsStr]) -> std::process::Output {
    let child = Command::new(COORDINATOR)
        .args(args)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the coordinator starts");
    output_within(child, LINE_LIMIT, "coordinator")
}

/// [`coordinator_output`], checked to have succeeded: what it printed.
pub fn coordinator_says(args: &[&OsStr]) -> String {
    let out = coordinator_output(args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}{stderr}");
    stdout
}

/// Replays the run's `best.toml` with `coordinator replay` into `<run>/episode.csv`, checks
/// that the replay reproduces the fitness `best.toml` recorded, and returns that fitness and
/// what the replay printed.
pub fn replay_reproduces_best(job: &Path, run: &Path) -> (f64, String) {
    let recorded = recorded_fitness(run);
    let said = replay(job, run, &[]);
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
    (recorded, said)
}

/// The text of a file of a run directory.
pub fn read(dir: &Path, file: &str) -> String {
    std::fs::read_to_string(dir.join(file))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()))
}

/// A value of the run's `summary.toml`, e.g. `best_fitness`.
pub fn summary_value<T: std::str::FromStr>(dir: &Path, name: &str) -> T
where
    T::Err: std::fmt::Debug,
{
    let summary = read(dir, "summary.toml");
    summary
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{name} = ")))
        .unwrap_or_else(|| panic!("no {name} in {summary}"))
        .parse()
        .unwrap()
}

/// A counter of the run's `summary.toml`, e.g. `redispatched`.
pub fn counter(dir: &Path, name: &str) -> u64 {
    summary_value(dir, name)
}

/// The column `name` of a CSV text with a header row (`generations.csv`, `replay.csv`), one
/// number per row.
pub fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut rows = csv.lines();
    let header = rows.next().unwrap_or_default();
    let at = header
        .split(',')
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header}"));
    rows.map(|row| {
        row.split(',')
            .nth(at)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no number in column {name} of {row}"))
    })
    .collect()
}

/// Every row of a CSV text after its header, as numbers.
pub fn numbers(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .skip(1)
        .map(|row| row.split(',').map(|c| c.parse().unwrap()).collect())
        .collect()
}

/// Waits for `child` to exit, at most `limit`; kills it and fails, naming `what`, past that.
pub fn wait_exit(child: &mut Child, limit: Duration, what: &str) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The output of `child` (stdout and stderr piped), which must exit within `limit`.
pub fn output_within(mut child: Child, limit: Duration, what: &str) -> std::process::Output {
    let read_all = |r: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut r) = r {
                let _ = std::io::Read::read_to_end(&mut r, &mut buf);
            }
            buf
        })
    };
    let stdout = read_all(child.stdout.take().map(|r| Box::new(r) as _));
    let stderr = read_all(child.stderr.take().map(|r| Box::new(r) as _));
    let status = wait_exit(&mut child, limit, what);
    std::process::Output {
        status,
        stdout: stdout.join().unwrap(),
        stderr: stderr.join().unwrap(),
    }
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

/// The first line containing `needle` (within [`LINE_LIMIT`]).
pub fn line_with(rx: &Receiver<String>, needle: &str) -> String {
    wait_line(rx, needle, &mut Vec::new())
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

/// Whether this run must have the piece `var` names: `GGE_CI=1` (.ci/run sets it: every piece)
/// or `var=1` (scripts/test sets `GGE_REQUIRE_BROWSER` once it has
/// installed or found the tool).
pub fn required(var: &str) -> bool {
    ["GGE_CI", var]
        .iter()
        .any(|v| std::env::var(v).is_ok_and(|v| v == "1"))
}

/// A test whose tool is missing (`why`): fails when the run requires it ([`required`]);
/// otherwise says `SKIPPED <test>: <why>` on the terminal, past the harness's capture of a
/// passing test's output (which would hide it), and returns: the caller then returns too.
pub fn skip(var: &str, test: &str, why: &str) {
    assert!(
        !required(var),
        "{test}: {why}, and this run requires it ({var}=1 or GGE_CI=1)"
    );
    let line = format!("\nSKIPPED {test}: {why} (not required: neither {var}=1 nor GGE_CI=1)\n");
    let _ = std::io::Write::write_all(&mut std::io::stderr(), line.as_bytes());
}

/// An optional test whose tool is missing (`why`): fails only when `var=1` (not with `GGE_CI`,
/// which does not install it), else says `NOT RUN` and why on the terminal.
pub fn not_run(var: &str, test: &str, why: &str) {
    assert!(
        std::env::var(var).as_deref() != Ok("1"),
        "{test}: {why}, and {var}=1"
    );
    let line = format!("\nNOT RUN {test}: {why}\n");
    let _ = std::io::Write::write_all(&mut std::io::stderr(), line.as_bytes());
}

/// A loopback port the test holds from start to end, so that no other process can take it in
/// between: first bound but not listening (a connection to it is refused, as to a port nothing
/// listens on: "the endpoint is down"), then, once [`HeldPort::relay_to`] has named a
/// coordinator's port, listening and relaying every connection to it. Workers connect to the
/// held port; a coordinator killed and resumed binds a port of its own, and the relay is pointed
/// at that one: the workers find the resumed run on the endpoint they knew.
pub struct HeldPort {
    pub port: u16,
    socket: std::sync::Mutex<Option<std::os::fd::OwnedFd>>,
    target: std::sync::Arc<std::sync::atomic::AtomicU16>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// Binds a TCP socket to 127.0.0.1:0 without listening on it.
pub fn hold_port() -> HeldPort {
    use std::os::fd::FromRawFd;
    // SAFETY: plain socket calls on a descriptor this function owns; the address structures
    // are initialised and sized as the calls expect.
    let (fd, port) = unsafe {
        let fd = libc::socket(libc::AF_INET, libc::SOCK_STREAM | libc::SOCK_CLOEXEC, 0);
        assert!(fd >= 0, "socket: {}", std::io::Error::last_os_error());
        let fd = std::os::fd::OwnedFd::from_raw_fd(fd);
        let mut addr: libc::sockaddr_in = std::mem::zeroed();
        addr.sin_family = libc::AF_INET as libc::sa_family_t;
        addr.sin_addr.s_addr = u32::from_ne_bytes([127, 0, 0, 1]);
        let mut len = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
        let raw = std::os::fd::AsRawFd::as_raw_fd(&fd);
        let at = &mut addr as *mut libc::sockaddr_in as *mut libc::sockaddr;
        assert_eq!(
            libc::bind(raw, at, len),
            0,
            "bind: {}",
            std::io::Error::last_os_error()
        );
        assert_eq!(libc::getsockname(raw, at, &mut len), 0, "getsockname");
        (fd, u16::from_be(addr.sin_port))
    };
    HeldPort {
        port,
        socket: std::sync::Mutex::new(Some(fd)),
        target: Default::default(),
        stop: Default::default(),
    }
}

impl HeldPort {
    /// From now on connections to the held port are relayed to 127.0.0.1:`target` (the first
    /// call starts listening); one that cannot reach it is closed, and its peer tries again.
    pub fn relay_to(&self, target: u16) {
        use std::sync::atomic::Ordering;
        self.target.store(target, Ordering::SeqCst);
        let Some(fd) = self.socket.lock().unwrap().take() else {
            return;
        };
        let raw = std::os::fd::AsRawFd::as_raw_fd(&fd);
        // SAFETY: `fd` is a bound TCP socket this value owns.
        assert_eq!(unsafe { libc::listen(raw, 64) }, 0, "listen");
        let listener = std::net::TcpListener::from(fd);
        listener.set_nonblocking(true).unwrap();
        let (target, stop) = (self.target.clone(), self.stop.clone());
        std::thread::spawn(move || {
            // Bounded: the test ends (and drops this port) within its own limits.
            let deadline = Instant::now() + 4 * RUN_LIMIT;
            while !stop.load(Ordering::SeqCst) && Instant::now() < deadline {
                match listener.accept() {
                    Ok((from, _)) => relay(from, target.load(Ordering::SeqCst)),
                    Err(_) => std::thread::sleep(Duration::from_millis(10)),
                }
            }
        });
    }
}

impl Drop for HeldPort {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
    }
}

/// Copies bytes both ways between `from` and 127.0.0.1:`port` until either side closes.
fn relay(from: std::net::TcpStream, port: u16) {
    let to = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    let Ok(to) = std::net::TcpStream::connect_timeout(&to, Duration::from_secs(1)) else {
        return; // dropping `from` closes it
    };
    from.set_nonblocking(false).unwrap();
    let pump = |mut a: std::net::TcpStream, mut b: std::net::TcpStream| {
        std::thread::spawn(move || {
            let _ = std::io::copy(&mut a, &mut b);
            let _ = b.shutdown(std::net::Shutdown::Both);
            let _ = a.shutdown(std::net::Shutdown::Both);
        });
    };
    pump(from.try_clone().unwrap(), to.try_clone().unwrap());
    pump(to, from);
}
