//! A run that survives the real world: stopped, late and killed workers, a killed coordinator,
//! a flood of bad messages, non-finite fitness and exploding simulations. Each test compares
//! the disturbed run's `generations.csv` with an undisturbed one.

mod support;

use protocol::message::{EvalReply, EvalResult, Score, WorkerHello};
use protocol::{Envelope, Message};
use rand::{Rng, SeedableRng};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use support::*;

const JOB: &str = "pendulum-short.toml";

#[test]
fn a_stopped_worker_is_worked_around_and_its_return_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let undisturbed = run_with_workers(JOB, 2, &tmp.path().join("quiet"));
    let dir = tmp.path().join("stopped");
    let (c, port) = coordinator(&job(JOB), &dir, 2);
    let hung = worker(port, "hung");
    let _other = worker(port, "other");
    let mut stopped_at = None;
    finish(c, |line| {
        if line.starts_with("gen 1 ") && stopped_at.is_none() {
            // While generation 2 is being evaluated (at once: its batches take milliseconds).
            hung.signal("STOP");
            stopped_at = Some(std::time::Instant::now());
        }
        // Let it come back a few generations later.
        if line.starts_with("gen 4 ") {
            hung.signal("CONT");
        }
    });
    assert!(stopped_at.is_some());
    assert_eq!(read(&dir, "generations.csv"), undisturbed);
    // Its evaluations were taken over: duplicated by the idle worker, or sent again after their lease.
    assert!(counter(&dir, "straggler_duplicates") + counter(&dir, "timeouts") >= 1);
}

#[test]
fn a_worker_joining_half_way_takes_work_and_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let undisturbed = run_with_workers(JOB, 2, &tmp.path().join("quiet"));
    let dir = tmp.path().join("joined");
    let (c, port) = coordinator(&job(JOB), &dir, 2);
    let w = [worker(port, "first"), worker(port, "second")];
    let mut third = None;
    let mut resumed = false;
    let lines = finish(c, |line| {
        if line.starts_with("gen 2 ") && third.is_none() {
            // The first two stop: the run goes on only once the third has joined and taken
            // their work over (their liveliness outlasts that: Zenoh's lease is 10 s).
            w.iter().for_each(|w| w.signal("STOP"));
            third = Some(worker(port, "third"));
        } else if third.is_some() && !resumed && line.ends_with("workers 3") {
            w.iter().for_each(|w| w.signal("CONT"));
            resumed = true;
        }
    });
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("gen ") && l.ends_with("workers 3")),
        "{lines:#?}"
    );
    assert_eq!(read(&dir, "generations.csv"), undisturbed);
}

#[test]
fn a_killed_coordinator_resumes_to_the_same_result() {
    let tmp = tempfile::tempdir().unwrap();
    let undisturbed = run_with_workers(JOB, 2, &tmp.path().join("quiet"));
    let dir = tmp.path().join("resumed");
    let (lines, at) = killed_and_resumed(JOB, &dir, 3);
    // Checkpoints between generations are at most 100 ms apart: it may be older than gen 3.
    assert!(at >= 1, "no generation was checkpointed: {at}");
    assert_eq!(
        first_generation(&lines),
        at,
        "the resumed run did not start at its checkpoint: {lines:#?}"
    );
    assert_eq!(read(&dir, "generations.csv"), undisturbed);
}

/// Frames a flood peer sends: garbage, truncated, oversized and old-version frames, and
/// well-formed replies that answer nothing.
fn bad_frames(rng: &mut rand_chacha::ChaCha8Rng, eval_id: Option<u64>) -> Vec<Vec<u8>> {
    let garbage: Vec<u8> = (0..rng.random_range(0..512))
        .map(|_| rng.random())
        .collect();
    let reply = |eval_id: u64, fitness: f64| {
        Envelope::encode(&Message::Reply(EvalReply {
            worker_id: "flood".into(),
            results: vec![EvalResult {
                eval_id,
                micros: 1,
                outcome: Ok(Score {
                    fitness,
                    exploded: false,
                    not_finite: false,
                    steps: 1,
                }),
            }],
        }))
        .unwrap()
    };
    let good = reply(u64::MAX, 1e9);
    let mut old = good.clone();
    old[0] = old[0].wrapping_add(1);
    let mut frames = vec![
        garbage,
        good[..good.len() / 2].to_vec(),
        vec![0; 5 << 20],
        old,
        good,
    ];
    if let Some(id) = eval_id {
        // The right evaluation, but a fitness no evaluation can have; and a refusal.
        frames.push(reply(id, f64::NAN));
        frames.push(Envelope::encode(&Message::Refused("flood".into())).unwrap());
    }
    frames
}

/// Fake workers on `session`: one answers its hello with garbage, one with another protocol
/// version, one with another simulator build, and a token whose key is no worker's.
async fn fake_workers(
    session: &zenoh::Session,
) -> (
    Vec<tokio::task::JoinHandle<()>>,
    Vec<zenoh::liveliness::LivelinessToken>,
) {
    let foreign = Envelope::encode(&Message::Hello(WorkerHello {
        worker_id: "foreign".into(),
        slots: 4,
        simulator: "another-physics-build".into(),
    }))
    .unwrap();
    let mut old = foreign.clone();
    old[0] = old[0].wrapping_add(1);
    let mut keep = Vec::new();
    for (name, hello) in [
        ("garbage", vec![0xde, 0xad, 0xbe, 0xef]),
        ("old", old),
        ("foreign", foreign),
    ] {
        let q = session
            .declare_queryable(format!("gge/worker/fake-{name}/hello"))
            .await
            .unwrap();
        keep.push(tokio::spawn(async move {
            while let Ok(q) = q.recv_async().await {
                let _ = q.reply(q.key_expr().clone(), hello.clone()).await;
            }
        }));
    }
    let mut tokens = Vec::new();
    for name in ["garbage", "old", "foreign"] {
        tokens.push(
            session
                .liveliness()
                .declare_token(format!("gge/worker/fake-{name}"))
                .await
                .unwrap(),
        );
    }
    tokens.push(
        session
            .liveliness()
            .declare_token("gge/worker/bad/key/shape")
            .await
            .unwrap(),
    );
    (keep, tokens)
}

/// A hostile peer on the run's network: a queryable answering every evaluation request with bad
/// frames, fake workers, and bad queries and puts at every key our processes use; `ready` once
/// all of it is declared.
async fn flood(port: u16, stop: Arc<AtomicBool>, ready: std::sync::mpsc::Sender<()>) {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let session = zenoh::open(peer_config("connect/endpoints", &[&endpoint]))
        .await
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    // Answer every evaluation request of every worker with bad frames. Declared before the fake
    // workers: a peer's declarations arrive in order, so a coordinator that has seen (and
    // refused) the fake workers has seen this queryable too.
    let evals = session
        .declare_queryable("gge/worker/*/eval")
        .await
        .unwrap();
    let answerer = tokio::spawn(async move {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        while let Ok(q) = evals.recv_async().await {
            let id = q
                .payload()
                .and_then(|p| match Envelope::decode(&p.to_bytes()) {
                    Ok(Message::Evaluate(r)) => r.evals.first().map(|e| e.eval_id),
                    _ => None,
                });
            for frame in bad_frames(&mut rng, id) {
                let _ = q.reply(q.key_expr().clone(), frame).await;
            }
        }
    });
    let (keep, tokens) = fake_workers(&session).await;
    let _ = ready.send(());
    // Bad queries and puts at the workers' and the run's keys, until the run is over.
    while !stop.load(Ordering::Relaxed) {
        for frame in bad_frames(&mut rng, Some(0)) {
            for key in ["gge/worker/*/eval", "gge/worker/*/hello", "gge/run/*/job/*"] {
                let _ = session
                    .get(key)
                    .payload(frame.clone())
                    .timeout(Duration::from_millis(200))
                    .await;
            }
            let _ = session.put("gge/worker/flood", frame.clone()).await;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    answerer.abort();
    keep.iter().for_each(|k| k.abort());
    drop(tokens);
    let _ = session.close().await;
}

#[test]
fn a_flood_of_bad_messages_changes_nothing_and_is_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let undisturbed = run_with_workers(JOB, 2, &tmp.path().join("quiet"));
    let dir = tmp.path().join("flooded");
    let (job, out) = (job(JOB), dir.clone());
    let (c, port, log) = logged_coordinator(&job_args(&job, &out), 2, "warn");
    let stop = Arc::new(AtomicBool::new(false));
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (ready_tx, ready) = std::sync::mpsc::channel();
    let flooder = runtime.spawn(flood(port, stop.clone(), ready_tx));
    ready
        .recv_timeout(Duration::from_secs(30))
        .expect("the flood peer is up");
    // The flood is on the network before the first real worker joins: the coordinator has
    // refused its three fake workers (and so has seen its evaluation queryable, declared first).
    let mut seen = Vec::new();
    for _ in 0..3 {
        wait_line(&log, "refusing worker", &mut seen);
    }
    let _w = [worker(port, "a"), worker(port, "b")];
    let lines = finish(c, |_| {});
    stop.store(true, Ordering::Relaxed);
    runtime
        .block_on(async { tokio::time::timeout(Duration::from_secs(10), flooder).await })
        .ok();
    assert!(
        lines
            .iter()
            .filter(|l| l.starts_with("gen "))
            .all(|l| l.ends_with("workers 2")),
        "{lines:#?}"
    );
    assert_eq!(read(&dir, "generations.csv"), undisturbed);
    let summary = read(&dir, "summary.toml");
    assert!(
        counter(&dir, "refused_workers") >= 3,
        "the three fake workers were refused: {summary}"
    );
    assert!(
        counter(&dir, "malformed_replies") >= 6,
        "bad replies were counted: {summary}"
    );
}

#[test]
fn non_finite_fitness_and_exploding_simulations_are_reported() {
    let tmp = tempfile::tempdir().unwrap();
    for (job_file, flag, name) in [
        ("pendulum-divzero.toml", "non-finite fitness", "not_finite"),
        ("pendulum-explodes.toml", "exploded", "exploded"),
    ] {
        let dir = tmp.path().join(job_file);
        let (c, port) = coordinator(&job(job_file), &dir, 2);
        let _w = [worker(port, "a"), worker(port, "b")];
        let lines = finish(c, |_| {});
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with("gen ") && l.contains(flag)),
            "{job_file}: {lines:#?}"
        );
        let summary = read(&dir, "summary.toml");
        assert!(counter(&dir, name) >= 1, "{job_file}: {summary}");
        // The run went on: every generation is there, with finite statistics.
        let csv = read(&dir, "generations.csv");
        assert_eq!(csv.lines().count(), 9, "{csv}");
        assert!(!csv.contains("NaN") && !csv.contains("inf"), "{csv}");
    }
}

#[test]
fn two_runs_share_one_network_and_its_workers_without_seeing_each_other() {
    let tmp = tempfile::tempdir().unwrap();
    let quiet_a = run_with_workers(JOB, 2, &tmp.path().join("quiet-a"));
    let quiet_b = run_with_workers("pendulum-divzero.toml", 2, &tmp.path().join("quiet-b"));
    assert_ne!(quiet_a, quiet_b);
    // Two coordinators, each listening on its own port; both workers connect to both.
    let (dir_a, dir_b) = (tmp.path().join("a"), tmp.path().join("b"));
    let (a, port_a) = coordinator(&job(JOB), &dir_a, 2);
    let (b, port_b) = coordinator(&job("pendulum-divzero.toml"), &dir_b, 2);
    let shared = |id: &str| {
        let child = std::process::Command::new(COORDINATOR)
            .args(["worker", "--slots", "1", "--id", id])
            .args(["--connect", &format!("tcp/127.0.0.1:{port_a}")])
            .args(["--connect", &format!("tcp/127.0.0.1:{port_b}")])
            .env("RUST_LOG", "warn")
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        Proc::new(child)
    };
    let _w = [shared("shared-1"), shared("shared-2")];
    let b = std::thread::spawn(move || finish(b, |_| {}));
    finish(a, |_| {});
    b.join().unwrap();
    assert_eq!(read(&dir_a, "generations.csv"), quiet_a);
    assert_eq!(read(&dir_b, "generations.csv"), quiet_b);
}
