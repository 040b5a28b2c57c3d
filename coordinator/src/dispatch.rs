//! The Zenoh side of dispatch: liveliness, hello and evaluation queries turned into
//! [`Scheduler`] events, its orders into queries.

use crate::scheduler::{
    Counters, Event, Failing, HelloFailure, Order, QueryId, Scheduler, Task, WorkerId,
};
use crate::verify::Verifier;
use protocol::message::{EvalRequest, Score, WorkerHello};
use protocol::{keys, Envelope, Message};
use std::collections::{HashMap, HashSet};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tokio::task::AbortHandle;
use tokio_util::sync::CancellationToken;
use tracing::{instrument, warn};
use zenoh::liveliness::LivelinessToken;
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

/// How often a generation with no live worker says so.
const NO_WORKER_NOTICE: Duration = Duration::from_secs(10);
/// With nothing due, the loop still looks up this often (for the notice above).
const IDLE_TICK: Duration = Duration::from_secs(1);

#[derive(Debug, thiserror::Error)]
pub enum DispatchError {
    #[error("zenoh: {0}")]
    Zenoh(#[from] zenoh::Error),
    #[error("the run was cancelled")]
    Cancelled,
    #[error(transparent)]
    Failing(#[from] Failing),
    #[error("an evaluation request does not encode: {0}")]
    Encode(#[from] protocol::MessageError),
}

/// How a generation's evaluation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoundEnd {
    /// Every task has its result.
    Complete,
    /// A quarantined worker's results taken on trust shaped this generation and maybe later
    /// ones: the run must go back to this generation's state.
    RollBack { generation: u32 },
}

/// Sends evaluations to the workers it discovers; one per run.
pub struct Dispatcher {
    session: Session,
    scheduler: Scheduler,
    origin: Instant,
    inputs_tx: mpsc::UnboundedSender<Input>,
    inputs_rx: mpsc::UnboundedReceiver<Input>,
    /// The scheduler's requests in each query on the bus, by the query's number.
    wires: HashMap<u64, Wire>,
    next_wire: u64,
    /// Set when the scheduler asks for a roll-back; ends the round.
    rolled_back: Option<u32>,
    liveliness: AbortHandle,
    _token: LivelinessToken,
}

/// What reaches the dispatcher's loop: a scheduler event, or a reply or the end of one of its
/// queries on the bus (one query carries all the requests a worker was given at once).
enum Input {
    Event(Event),
    Reply {
        wire: u64,
        reply: Result<Vec<u8>, String>,
    },
    Ended {
        wire: u64,
    },
}

/// A request the scheduler ordered sent, with its lease.
type Outgoing = (QueryId, EvalRequest, Duration);

/// The scheduler's requests that went out in one query, and which of them are still read.
struct Wire {
    requests: Vec<QueryId>,
    /// Each evaluation's request, to route a reply by its first result.
    request_of: HashMap<u64, QueryId>,
    /// Requests neither cancelled nor ended.
    live: HashSet<QueryId>,
}

impl Wire {
    /// One worker's requests as one query: its wire, the request of all their chunks, and the
    /// longest of their leases.
    fn of(requests: Vec<Outgoing>) -> (Self, EvalRequest, Duration) {
        let mut w = Wire {
            requests: Vec::new(),
            request_of: HashMap::new(),
            live: HashSet::new(),
        };
        let mut merged: Option<EvalRequest> = None;
        let mut longest = Duration::ZERO;
        for (query, request, lease) in requests {
            w.requests.push(query);
            w.live.insert(query);
            w.request_of
                .extend(request.evals.iter().map(|e| (e.eval_id, query)));
            longest = longest.max(lease);
            match merged.as_mut() {
                Some(m) => m.append(request),
                None => merged = Some(request),
            }
        }
        (w, merged.expect("one request at least"), longest)
    }

    /// The events of one reply: an answer goes to the request holding its first result, a
    /// refusal to each request, anything else to the first one (which counts it as malformed);
    /// none for requests no longer read.
    fn route(&self, reply: Result<Vec<u8>, String>) -> Vec<Event> {
        // A query of one request (long evaluations, one slot free): nothing to read here.
        let decoded = match self.requests.len() {
            1 => None,
            _ => reply.as_ref().ok().map(|f| Envelope::decode(f)),
        };
        let to: Vec<QueryId> = match decoded {
            Some(Ok(Message::Refused(_))) => self.requests.clone(),
            Some(Ok(Message::Reply(r))) => {
                let first = r
                    .results
                    .first()
                    .and_then(|x| self.request_of.get(&x.eval_id));
                vec![*first.unwrap_or(&self.requests[0])]
            }
            _ => vec![self.requests[0]],
        };
        to.into_iter()
            .filter(|q| self.live.contains(q))
            .map(|query| Event::Reply {
                query,
                reply: reply.clone(),
            })
            .collect()
    }

    /// The query's stream ended: the end of each request still read.
    fn ended(self) -> Vec<Event> {
        let live = self.requests.into_iter().filter(|q| self.live.contains(q));
        live.map(|query| Event::Ended { query }).collect()
    }
}

/// Sends `Input::Ended` for its query when the query's reply callback is dropped: zenoh drops
/// it once the query is finished (every reply stream final, or timed out).
struct EndOfQuery {
    wire: u64,
    tx: mpsc::UnboundedSender<Input>,
}

impl Drop for EndOfQuery {
    fn drop(&mut self) {
        let _ = self.tx.send(Input::Ended { wire: self.wire });
    }
}

impl Drop for Dispatcher {
    fn drop(&mut self) {
        self.liveliness.abort();
    }
}

impl Dispatcher {
    pub async fn new(
        session: Session,
        run_id: String,
        job_digest: String,
        simulator: String,
        initial_lease: Duration,
        verifier: Verifier,
    ) -> Result<Self, DispatchError> {
        let subscriber = session
            .liveliness()
            .declare_subscriber(keys::WORKERS)
            .history(true)
            .await?;
        let token = session
            .liveliness()
            .declare_token(format!("gge/coordinator/{run_id}"))
            .await?;
        let (inputs_tx, inputs_rx) = mpsc::unbounded_channel();
        // The worker hears who asks, so it can say why it is refused.
        let ours = Envelope::encode(&Message::Hello(WorkerHello {
            worker_id: format!("coordinator of run {run_id}"),
            slots: 0,
            simulator: simulator.clone(),
        }))?;
        let (s, tx) = (session.clone(), inputs_tx.clone());
        let liveliness = tokio::spawn(async move {
            while let Ok(sample) = subscriber.recv_async().await {
                let Some(id) = keys::worker_id_of(sample.key_expr().as_str()) else {
                    continue;
                };
                let worker = WorkerId::from(id);
                match sample.kind() {
                    SampleKind::Put => {
                        let (s, tx, ours) = (s.clone(), tx.clone(), ours.clone());
                        tokio::spawn(async move {
                            let hello = request_hello(&s, &worker, ours).await;
                            let _ = tx.send(Input::Event(Event::Hello { worker, hello }));
                        });
                    }
                    SampleKind::Delete => {
                        let _ = tx.send(Input::Event(Event::Left { worker }));
                    }
                }
            }
        })
        .abort_handle();
        Ok(Self {
            session,
            scheduler: Scheduler::new(run_id, job_digest, simulator, initial_lease)
                .with_verifier(verifier),
            origin: Instant::now(),
            inputs_tx,
            inputs_rx,
            wires: HashMap::new(),
            next_wire: 0,
            rolled_back: None,
            liveliness,
            _token: token,
        })
    }

    /// Workers alive and accepted.
    pub fn worker_count(&self) -> usize {
        self.scheduler.worker_count()
    }

    pub fn counters(&self) -> &Counters {
        self.scheduler.counters()
    }

    /// The oldest generation a roll-back may go back to, if any.
    pub fn oldest_unconfirmed(&self) -> Option<u32> {
        self.scheduler.oldest_unconfirmed()
    }

    /// Waits until at least `n` workers are alive and accepted.
    pub async fn wait_for_workers(
        &mut self,
        n: usize,
        shutdown: &CancellationToken,
    ) -> Result<(), DispatchError> {
        let mut last_notice = Instant::now();
        while self.worker_count() < n {
            if last_notice.elapsed() >= NO_WORKER_NOTICE {
                self.say_waiting(n).await;
                last_notice = Instant::now();
            }
            let events = self.next_events(shutdown).await?;
            self.handle_all(events, &mut |_, _, _| {})?;
        }
        Ok(())
    }

    /// Says that the run waits for workers; connected to peers but to no router, also why
    /// workers connected only to those peers are not seen (a peer does not route).
    async fn say_waiting(&self, wanted: usize) {
        let routers = self.session.info().routers_zid().await.count();
        let peers = self.session.info().peers_zid().await.count();
        let alive = self.worker_count();
        if routers == 0 && peers > alive {
            warn!(alive, wanted, peers, "waiting for workers; this peer session is linked to {peers} peer(s) and no router: a peer does not forward between two others, so workers linked only to another peer (another coordinator) are not seen here. Connect the workers to this coordinator, or everyone to a router (deploy/README.md)");
        } else {
            warn!(alive, wanted, routers, peers, "waiting for workers");
        }
    }

    /// Evaluates every task of one generation, whatever workers come and go. `on_done(index,
    /// score, workers)` is called once per task, when its result is accepted; after a
    /// [`RoundEnd::RollBack`] those calls are void.
    #[instrument(skip_all, fields(generation, tasks = tasks.len()))]
    pub async fn evaluate(
        &mut self,
        generation: u32,
        tasks: Vec<Task>,
        shutdown: &CancellationToken,
        mut on_done: impl FnMut(usize, &Score, usize),
    ) -> Result<RoundEnd, DispatchError> {
        self.rolled_back = None;
        let orders = self.scheduler.start_round(self.now(), generation, tasks);
        self.execute(orders, &mut on_done)?;
        let mut last_notice = Instant::now();
        while !self.scheduler.round_done() {
            if self.worker_count() == 0 && last_notice.elapsed() >= NO_WORKER_NOTICE {
                warn!(
                    generation,
                    "no worker alive; waiting for one (nothing is lost)"
                );
                last_notice = Instant::now();
            }
            let events = self.next_events(shutdown).await?;
            self.handle_all(events, &mut on_done)?;
        }
        Ok(match self.rolled_back.take() {
            Some(generation) => RoundEnd::RollBack { generation },
            None => RoundEnd::Complete,
        })
    }

    fn now(&self) -> Duration {
        self.origin.elapsed()
    }

    /// The next events from the bus (a reply or the end of a query is one event per request
    /// it concerns), or a tick when the scheduler wants one.
    async fn next_events(
        &mut self,
        shutdown: &CancellationToken,
    ) -> Result<Vec<Event>, DispatchError> {
        let wake = self
            .scheduler
            .next_wakeup()
            .map_or(IDLE_TICK, |at| at.saturating_sub(self.now()).min(IDLE_TICK));
        let input = tokio::select! {
            _ = shutdown.cancelled() => return Err(DispatchError::Cancelled),
            i = self.inputs_rx.recv() => i.expect("the dispatcher holds a sender"),
            _ = tokio::time::sleep(wake) => return Ok(vec![Event::Tick]),
        };
        Ok(match input {
            Input::Event(event) => vec![event],
            Input::Reply { wire, reply } => {
                self.wires.get(&wire).map_or(Vec::new(), |w| w.route(reply))
            }
            Input::Ended { wire } => self.wires.remove(&wire).map_or(Vec::new(), Wire::ended),
        })
    }

    fn handle(
        &mut self,
        event: Event,
        on_done: &mut impl FnMut(usize, &Score, usize),
    ) -> Result<(), DispatchError> {
        let orders = self.scheduler.handle(self.now(), event);
        self.execute(orders, on_done)
    }

    fn handle_all(
        &mut self,
        events: Vec<Event>,
        on_done: &mut impl FnMut(usize, &Score, usize),
    ) -> Result<(), DispatchError> {
        events.into_iter().try_for_each(|e| self.handle(e, on_done))
    }

    /// Carries out the scheduler's orders; the requests for one worker go out in one query.
    fn execute(
        &mut self,
        orders: Vec<Order>,
        on_done: &mut impl FnMut(usize, &Score, usize),
    ) -> Result<(), DispatchError> {
        let mut sends: Vec<(WorkerId, Vec<Outgoing>)> = Vec::new();
        for order in orders {
            match order {
                Order::Send {
                    query,
                    worker,
                    request,
                    lease,
                } => match sends.iter_mut().find(|(w, _)| *w == worker) {
                    Some((_, requests)) => requests.push((query, request, lease)),
                    None => sends.push((worker, vec![(query, request, lease)])),
                },
                Order::Cancel { query } => self.wires.values_mut().for_each(|w| {
                    w.live.remove(&query);
                }),
                Order::Record { index, score } => {
                    on_done(index, &score, self.scheduler.worker_count())
                }
                Order::GiveUp(failing) => return Err(failing.into()),
                Order::RollBack { generation } => {
                    let back = self.rolled_back.map_or(generation, |g| g.min(generation));
                    self.rolled_back = Some(back);
                }
            }
        }
        for (worker, requests) in sends {
            self.send(&worker, requests)?;
        }
        Ok(())
    }

    /// Sends `requests` to `worker` as one query; its replies come back as [`Input`]s.
    fn send(&mut self, worker: &WorkerId, requests: Vec<Outgoing>) -> Result<(), DispatchError> {
        let wire = self.next_wire;
        self.next_wire += 1;
        let (w, merged, longest) = Wire::of(requests);
        let frame = Envelope::encode(&Message::Evaluate(merged))?;
        self.wires.insert(wire, w);
        let tx = self.inputs_tx.clone();
        let end = EndOfQuery {
            wire,
            tx: tx.clone(),
        };
        let sent = self
            .session
            .get(keys::worker_eval(worker.as_str()))
            .payload(frame)
            .consolidation(ConsolidationMode::None)
            .target(QueryTarget::All)
            // The scheduler expires the leases itself; Zenoh's own time-out only cleans up.
            .timeout(longest * 2 + Duration::from_secs(1))
            .callback(move |reply| {
                let _ = &end;
                let reply = match reply.into_result() {
                    Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                    Err(e) => Err(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
                };
                let _ = tx.send(Input::Reply { wire, reply });
            })
            .wait();
        if let Err(e) = sent {
            // Its end follows (the callback is dropped): the requests go out again.
            warn!(worker = %worker, error = %e, "a query could not be sent");
        }
        Ok(())
    }
}

/// Asks a new worker who it is. Its liveliness token may reach us before its queryables'
/// declarations do, so an empty answer is tried again a few times.
async fn request_hello(
    session: &Session,
    worker: &WorkerId,
    ours: Vec<u8>,
) -> Result<WorkerHello, HelloFailure> {
    const TRIES: u32 = 5;
    let mut last = HelloFailure::NoAnswer;
    for _ in 0..TRIES {
        let replies = session
            .get(keys::worker_hello(worker.as_str()))
            .payload(ours.clone())
            .consolidation(ConsolidationMode::None)
            .target(QueryTarget::All)
            .timeout(Duration::from_secs(5))
            .await
            .map_err(|e| HelloFailure::Invalid(format!("the query could not be sent: {e}")))?;
        while let Ok(reply) = replies.recv_async().await {
            let Ok(sample) = reply.into_result() else {
                continue;
            };
            match Envelope::decode(&sample.payload().to_bytes()) {
                Ok(Message::Hello(h)) => return Ok(h),
                Ok(other) => {
                    let kind = protocol::message::kind(&other);
                    last = HelloFailure::Invalid(format!("{kind} instead of a hello"));
                }
                Err(e) => last = HelloFailure::Invalid(e.to_string()),
            }
        }
        if last != HelloFailure::NoAnswer {
            return Err(last);
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    Err(last)
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::message::{EvalItem, EvalReply, EvalResult};

    fn request(ids: &[u64]) -> EvalRequest {
        let evals = ids
            .iter()
            .map(|&eval_id| EvalItem {
                eval_id,
                genome: vec![0.0],
                seed: eval_id,
                phase: 0,
            })
            .collect();
        EvalRequest::one_chunk("r".into(), "d".into(), evals)
    }

    fn reply(ids: &[u64]) -> Result<Vec<u8>, String> {
        let results = ids
            .iter()
            .map(|&eval_id| EvalResult {
                eval_id,
                micros: 1,
                outcome: Err(protocol::message::EvalFailure::Error("x".into())),
            })
            .collect();
        let reply = EvalReply {
            worker_id: "w".into(),
            results,
        };
        Ok(Envelope::encode(&Message::Reply(reply)).unwrap())
    }

    fn to(events: &[Event]) -> Vec<u64> {
        events
            .iter()
            .map(|e| match e {
                Event::Reply { query, .. } | Event::Ended { query } => query.0,
                other => panic!("{other:?}"),
            })
            .collect()
    }

    #[test]
    fn one_workers_requests_go_as_one_query_and_each_reply_back_to_its_own_request() {
        let second = Duration::from_secs(1);
        let (mut wire, merged, longest) = Wire::of(vec![
            (QueryId(7), request(&[1, 2]), second),
            (QueryId(8), request(&[3]), second * 3),
        ]);
        assert_eq!(merged.chunks, [2, 1]);
        assert_eq!(merged.evals.len(), 3);
        assert_eq!(longest, second * 3);
        assert_eq!(to(&wire.route(reply(&[3]))), [8]);
        assert_eq!(to(&wire.route(reply(&[2]))), [7]);
        // A refusal concerns every request of the query; garbage goes to the first, which
        // counts it as malformed; so does a result no request asked for.
        let refusal = Ok(Envelope::encode(&Message::Refused("no".into())).unwrap());
        assert_eq!(to(&wire.route(refusal)), [7, 8]);
        assert_eq!(to(&wire.route(Ok(vec![0xde, 0xad]))), [7]);
        assert_eq!(to(&wire.route(reply(&[99]))), [7]);
        // A cancelled request is no longer read: its replies and its end are dropped.
        wire.live.remove(&QueryId(8));
        assert!(wire.route(reply(&[3])).is_empty());
        assert_eq!(to(&wire.ended()), [7]);
    }
}
