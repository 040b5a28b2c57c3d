//! A real worker refuses what it must not evaluate, each time with a `Refused` reply that names
//! the reason: a job whose text does not have the digest asked for, a request that is not an
//! evaluation, a frame that does not decode, a request cut into chunks wrongly; and it says in
//! its log when the coordinator asking for its hello runs another physics build. It answers a
//! request of several chunks in parts, each part as soon as it is done.

mod support;

use protocol::message::{EvalItem, EvalRequest, JobBundle, WorkerHello};
use protocol::{keys, Envelope, Job, Message};
use std::sync::mpsc::Receiver;
use std::time::Duration;
use support::*;

const RUN: &str = "refusals";
const WORKER: &str = "refuser";

/// A peer session listening on a loopback port it binds; the port.
async fn session() -> (zenoh::Session, u16) {
    let config = peer_config("listen/endpoints", &["tcp/127.0.0.1:0"]);
    let session = zenoh::open(config).await.unwrap();
    let locators = session.info().locators().await;
    let port = locators
        .iter()
        .find_map(|l| l.to_string().strip_prefix("tcp/127.0.0.1:")?.parse().ok())
        .unwrap_or_else(|| panic!("no loopback TCP locator in {locators:?}"));
    (session, port)
}

/// A worker with `slots` connected to `port`, its stderr lines on the receiver.
fn logged_worker(port: u16, slots: &str) -> (Proc, Receiver<String>) {
    let connect = format!("tcp/127.0.0.1:{port}");
    let args = [
        "worker",
        "--slots",
        slots,
        "--id",
        WORKER,
        "--connect",
        &connect,
    ];
    spawn_logged(&args, "info")
}

/// Waits (30 s at most) for the worker's liveliness token, declared after its queryables.
async fn worker_ready(session: &zenoh::Session) {
    let token = session
        .liveliness()
        .declare_subscriber(keys::worker(WORKER))
        .history(true)
        .await
        .unwrap();
    tokio::time::timeout(Duration::from_secs(30), token.recv_async())
        .await
        .expect("the worker's token within 30 s")
        .unwrap();
}

/// Sends `payload` to `key` and returns the decoded replies (within 20 s).
async fn ask(session: &zenoh::Session, key: String, payload: Vec<u8>) -> Vec<Message> {
    let replies = session
        .get(key)
        .payload(payload)
        // Every reply, as the coordinator reads them (the default keeps the last per key).
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(20))
        .await
        .unwrap();
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        let sample = reply.into_result().expect("a reply, not an error");
        out.push(Envelope::decode(&sample.payload().to_bytes()).unwrap());
    }
    out
}

fn refusal(replies: &[Message]) -> String {
    match replies {
        [Message::Refused(reason)] => reason.clone(),
        other => panic!("expected one refusal, got {other:?}"),
    }
}

fn request(digest: &str) -> Vec<u8> {
    Envelope::encode(&Message::Evaluate(EvalRequest::one_chunk(
        RUN.into(),
        digest.into(),
        vec![EvalItem {
            eval_id: 1,
            genome: vec![0.5, 0.0, 0.0],
            seed: 1,
            phase: 0,
        }],
    )))
    .unwrap()
}

#[test]
fn a_worker_refuses_a_foreign_job_a_non_evaluation_and_garbage_and_says_why() {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let (session, port) = session().await;
        let (_worker, log) = logged_worker(port, "1");
        worker_ready(&session).await;
        // It is asked for its hello by a coordinator of another physics build.
        let foreign = Envelope::encode(&Message::Hello(WorkerHello {
            worker_id: "coordinator of another build".into(),
            slots: 0,
            simulator: "another-physics-build".into(),
        }))
        .unwrap();
        let hello = ask(&session, keys::worker_hello(WORKER), foreign).await;
        assert!(matches!(hello.as_slice(), [Message::Hello(h)] if h.worker_id == WORKER));
        let line = line_with(&log, "runs another simulator build");
        assert!(line.contains("another-physics-build"), "{line}");

        // A job served under a digest its text does not have.
        let text = std::fs::read_to_string(job("pendulum-short.toml")).unwrap();
        let real = Job::digest_of(&text, &Default::default());
        let asked = "0".repeat(real.len());
        let bundle = Envelope::encode(&Message::Job(JobBundle {
            digest: asked.clone(),
            source: text,
            includes: Default::default(),
        }))
        .unwrap();
        let served = session
            .declare_queryable(keys::job(RUN, &asked))
            .await
            .unwrap();
        tokio::spawn(async move {
            while let Ok(q) = served.recv_async().await {
                let _ = q.reply(q.key_expr().clone(), bundle.clone()).await;
            }
        });
        let reason = refusal(&ask(&session, keys::worker_eval(WORKER), request(&asked)).await);
        assert!(
            reason.contains(&format!("job text has digest {real}, asked for {asked}")),
            "{reason}"
        );

        // A request that is not an evaluation, and bytes that are no frame.
        let hello_frame = Envelope::encode(&Message::Refused("not a request".into())).unwrap();
        let reason = refusal(&ask(&session, keys::worker_eval(WORKER), hello_frame).await);
        assert!(
            reason.contains("expected an evaluation request"),
            "{reason}"
        );
        let reason = refusal(&ask(&session, keys::worker_eval(WORKER), vec![0xde, 0xad]).await);
        assert!(!reason.is_empty());
        eprintln!("the worker refused garbage with: {reason}");
        session.close().await.unwrap();
    });
}

/// Serves job file `name` to workers under its digest; the digest and the job.
async fn serve_job(session: &zenoh::Session, name: &str) -> (String, Job) {
    let text = std::fs::read_to_string(job(name)).unwrap();
    let digest = Job::digest_of(&text, &Default::default());
    let bundle = Envelope::encode(&Message::Job(JobBundle {
        digest: digest.clone(),
        source: text.clone(),
        includes: Default::default(),
    }))
    .unwrap();
    let served = session
        .declare_queryable(keys::job(RUN, &digest))
        .await
        .unwrap();
    tokio::spawn(async move {
        while let Ok(q) = served.recv_async().await {
            let _ = q.reply(q.key_expr().clone(), bundle.clone()).await;
        }
    });
    (digest.clone(), Job::parse(&text, name).unwrap())
}

#[test]
fn a_request_of_two_chunks_is_answered_in_parts_and_a_wrong_cut_is_refused() {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let (session, port) = session().await;
        let (_worker, _log) = logged_worker(port, "2");
        worker_ready(&session).await;
        let (digest, parsed) = serve_job(&session, "pendulum-short.toml").await;
        let genes = parsed.layout().genes().len();
        let evals: Vec<EvalItem> = (0..6)
            .map(|eval_id| EvalItem {
                eval_id,
                genome: vec![0.1; genes],
                seed: eval_id,
                phase: 0,
            })
            .collect();
        let mut request = EvalRequest::one_chunk(RUN.into(), digest, evals);
        request.chunks = vec![3, 3];
        request.reply_every = 2;
        let frame = Envelope::encode(&Message::Evaluate(request.clone())).unwrap();
        let replies = ask(&session, keys::worker_eval(WORKER), frame).await;
        // Each chunk in a part of 2 and a part of 1, each part's evaluations in order.
        let mut parts: Vec<Vec<u64>> = replies
            .iter()
            .map(|m| match m {
                Message::Reply(r) => r.results.iter().map(|x| x.eval_id).collect(),
                other => panic!("{other:?}"),
            })
            .collect();
        parts.sort();
        assert_eq!(parts, [vec![0, 1], vec![2], vec![3, 4], vec![5]]);

        request.chunks = vec![3, 2];
        let frame = Envelope::encode(&Message::Evaluate(request)).unwrap();
        let reason = refusal(&ask(&session, keys::worker_eval(WORKER), frame).await);
        assert_eq!(reason, "chunks of [3, 2] evaluations in a request of 6");
        session.close().await.unwrap();
    });
}
