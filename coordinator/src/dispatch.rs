//! The Zenoh side of dispatch: liveliness, hello and evaluation queries turned into
//! [`Scheduler`] events, its orders into queries.

use crate::scheduler::{
    Counters, Event, Failing, HelloFailure, Order, QueryId, Scheduler, Task, WorkerId,
};
use crate::verify::Verifier;
use protocol::message::{Score, WorkerHello};
use protocol::{keys, Envelope, Message};
use std::collections::HashMap;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tokio::task::AbortHandle;
use tokio_util::sync::CancellationToken;
use tracing::{instrument, warn};
use zenoh::liveliness::LivelinessToken;
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::sample::SampleKind;
use zenoh::Session;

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
    events_tx: mpsc::UnboundedSender<Event>,
    events_rx: mpsc::UnboundedReceiver<Event>,
    /// The reading task of each request in flight, to stop when the scheduler cancels it.
    queries: HashMap<QueryId, AbortHandle>,
    /// Set when the scheduler asks for a roll-back; ends the round.
    rolled_back: Option<u32>,
    liveliness: AbortHandle,
    _token: LivelinessToken,
}

impl Drop for Dispatcher {
    fn drop(&mut self) {
        self.liveliness.abort();
        self.queries.values().for_each(AbortHandle::abort);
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
        let (events_tx, events_rx) = mpsc::unbounded_channel();
        // The worker hears who asks, so it can say why it is refused.
        let ours = Envelope::encode(&Message::Hello(WorkerHello {
            worker_id: format!("coordinator of run {run_id}"),
            slots: 0,
            simulator: simulator.clone(),
        }))?;
        let (s, tx) = (session.clone(), events_tx.clone());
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
                            let _ = tx.send(Event::Hello { worker, hello });
                        });
                    }
                    SampleKind::Delete => {
                        let _ = tx.send(Event::Left { worker });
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
            events_tx,
            events_rx,
            queries: HashMap::new(),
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
            let event = self.next_event(shutdown).await?;
            self.handle(event, &mut |_, _, _| {})?;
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
            let event = self.next_event(shutdown).await?;
            self.handle(event, &mut on_done)?;
        }
        Ok(match self.rolled_back.take() {
            Some(generation) => RoundEnd::RollBack { generation },
            None => RoundEnd::Complete,
        })
    }

    fn now(&self) -> Duration {
        self.origin.elapsed()
    }

    /// The next event from the bus, or a tick when the scheduler wants one.
    async fn next_event(&mut self, shutdown: &CancellationToken) -> Result<Event, DispatchError> {
        let wake = self
            .scheduler
            .next_wakeup()
            .map_or(IDLE_TICK, |at| at.saturating_sub(self.now()).min(IDLE_TICK));
        tokio::select! {
            _ = shutdown.cancelled() => Err(DispatchError::Cancelled),
            e = self.events_rx.recv() => Ok(e.expect("the dispatcher holds a sender")),
            _ = tokio::time::sleep(wake) => Ok(Event::Tick),
        }
    }

    fn handle(
        &mut self,
        event: Event,
        on_done: &mut impl FnMut(usize, &Score, usize),
    ) -> Result<(), DispatchError> {
        if let Event::Ended { query } = &event {
            self.queries.remove(query);
        }
        let orders = self.scheduler.handle(self.now(), event);
        self.execute(orders, on_done)
    }

    fn execute(
        &mut self,
        orders: Vec<Order>,
        on_done: &mut impl FnMut(usize, &Score, usize),
    ) -> Result<(), DispatchError> {
        for order in orders {
            match order {
                Order::Send {
                    query,
                    worker,
                    request,
                    lease,
                } => {
                    let frame = Envelope::encode(&Message::Evaluate(request))?;
                    let task = tokio::spawn(request_evaluations(
                        self.session.clone(),
                        keys::worker_eval(worker.as_str()),
                        frame,
                        // The scheduler expires the lease itself; Zenoh's own time-out only
                        // cleans up after it.
                        lease * 2 + Duration::from_secs(1),
                        query,
                        self.events_tx.clone(),
                    ));
                    self.queries.insert(query, task.abort_handle());
                }
                Order::Cancel { query } => {
                    if let Some(task) = self.queries.remove(&query) {
                        task.abort();
                    }
                }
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
        Ok(())
    }
}

/// Sends one request and passes its replies on as events, then the end of its stream.
async fn request_evaluations(
    session: Session,
    key: String,
    frame: Vec<u8>,
    timeout: Duration,
    query: QueryId,
    tx: mpsc::UnboundedSender<Event>,
) {
    let replies = session
        .get(key)
        .payload(frame)
        .consolidation(ConsolidationMode::None)
        .target(QueryTarget::All)
        .timeout(timeout)
        .await;
    match replies {
        Ok(replies) => {
            while let Ok(reply) = replies.recv_async().await {
                let reply = match reply.into_result() {
                    Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                    Err(e) => Err(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
                };
                let _ = tx.send(Event::Reply { query, reply });
            }
        }
        Err(e) => {
            let reply = Err(format!("the query could not be sent: {e}"));
            let _ = tx.send(Event::Reply { query, reply });
        }
    }
    let _ = tx.send(Event::Ended { query });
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
