//! `coordinator scale`: one coordinator feeding many slots, simulated. The real sans-IO
//! [`Scheduler`] runs in virtual time against virtual workers; evaluation times are drawn from
//! real evaluations of the job, and the coordinator's CPU per result is charged to its one loop.
//! It prints the slots' utilisation for each slot count.

use crate::ga::{Evolution, TrialPlan};
use crate::scheduler::{Event, Order, QueryId, Scheduler, Task, WorkerId};
use protocol::message::{EvalItem, EvalReply, EvalRequest, EvalResult, Score, WorkerHello};
use protocol::{Envelope, Job, Message};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, VecDeque};
use std::path::PathBuf;
use std::time::Duration;

/// `coordinator scale`: utilisation of 1 to thousands of slots, simulated.
#[derive(Debug, clap::Args)]
pub struct ScaleArgs {
    /// The job: its work items per generation (islands × population × trials) and, from real
    /// evaluations of its first generation in its last phase, the evaluation times.
    #[arg(long)]
    pub job: PathBuf,
    /// Work items per generation instead of the job's (as if it had more islands or trials).
    #[arg(long)]
    pub items: Option<usize>,
    /// Real evaluations the times are drawn from.
    #[arg(long, default_value_t = 100)]
    pub sample: usize,
    /// Slot counts to simulate (repeatable).
    #[arg(long = "slots", default_values_t = [1, 16, 64, 256, 1024, 4096])]
    pub slots: Vec<usize>,
    /// Slots per virtual worker.
    #[arg(long, default_value_t = 16)]
    pub slots_per_worker: usize,
    /// Generations simulated per slot count.
    #[arg(long, default_value_t = 10)]
    pub generations: u32,
    /// The coordinator's CPU per result it takes, µs (deploy/SCALING.md: about 420 measured).
    #[arg(long, default_value_t = 420.0)]
    pub coordinator_us: f64,
    /// One-way network latency, µs.
    #[arg(long, default_value_t = 200.0)]
    pub latency_us: f64,
    /// Seed of the draws.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum ScaleError {
    #[error(transparent)]
    Job(#[from] protocol::JobError),
    #[error(transparent)]
    Ga(#[from] crate::ga::GaError),
    #[error("--sample must be at least 1")]
    NoSample,
}

/// What one simulated slot count gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Utilisation {
    pub slots: usize,
    pub workers: usize,
    /// Per generation: slot time busy over slot time available, from the round's start to
    /// its last result.
    pub per_generation: Vec<f64>,
    /// Virtual seconds for all generations.
    pub seconds: f64,
    pub requests: u64,
}

/// Runs `coordinator scale` and prints its table.
pub fn run(args: &ScaleArgs) -> Result<(), ScaleError> {
    if args.sample == 0 {
        return Err(ScaleError::NoSample);
    }
    let job = Job::load(&args.job)?;
    let items = args.items.unwrap_or_else(|| work_items(&job));
    let times = sample_times(&job, args.sample, args.seed)?;
    let mut sorted = times.clone();
    sorted.sort();
    let at = |q: f64| sorted[((sorted.len() - 1) as f64 * q) as usize].as_secs_f64();
    println!(
        "{}: {items} work items a generation; evaluation times from {} real evaluations: median {:.3} s (p10 {:.3}, p90 {:.3})",
        job.name(), times.len(), at(0.5), at(0.1), at(0.9)
    );
    println!("| slots | workers | utilisation, mean (lowest generation) | run s | requests |");
    println!("|---:|---:|---:|---:|---:|");
    for &slots in &args.slots {
        let cost = Costs {
            per_result: Duration::from_secs_f64(args.coordinator_us * 1e-6),
            latency: Duration::from_secs_f64(args.latency_us * 1e-6),
        };
        let u = simulate(
            slots,
            args.slots_per_worker,
            items,
            args.generations,
            &times,
            cost,
            args.seed,
        );
        let mean = u.per_generation.iter().sum::<f64>() / u.per_generation.len() as f64;
        let low = u
            .per_generation
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        println!(
            "| {} | {} | {:.1} % ({:.1} %) | {:.1} | {} |",
            u.slots,
            u.workers,
            100.0 * mean,
            100.0 * low,
            u.seconds,
            u.requests
        );
    }
    Ok(())
}

/// Islands × population × trials of the job's first generation.
fn work_items(job: &Job) -> usize {
    let population = job.ga().population.at(0, job.ga().generations);
    let islands = job.islands().map_or(1, |i| i.count as usize);
    islands * population * job.trial_count() as usize
}

/// Wall times of `n` real evaluations: the job's generation-0 individuals (then again, on the
/// seeds of their further trials) in its last phase, one after another on this thread.
fn sample_times(job: &Job, n: usize, seed: u64) -> Result<Vec<Duration>, crate::ga::GaError> {
    let genes = job.layout().genes().to_vec();
    let e = Evolution::try_with_phases(job.ga().clone(), genes, job.gene_phases(), seed)?;
    let e = match job.trials() {
        Some(t) => e.with_trials(TrialPlan::from(t)),
        None => e,
    };
    let (population, phase) = (e.population(), job.phases().len().saturating_sub(1) as u32);
    Ok((0..n)
        .map(|i| {
            let (index, trial) = (i % population.len(), (i / population.len()) as u32);
            let item = EvalItem {
                eval_id: i as u64,
                genome: population[index].clone(),
                seed: e.eval_seed(index, trial),
                phase,
            };
            Duration::from_micros(worker::answer(job, &item).micros)
        })
        .collect())
}

#[derive(Debug, Clone, Copy)]
struct Costs {
    per_result: Duration,
    latency: Duration,
}

/// Something due at a moment of virtual time.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Due {
    /// A request reaches its worker.
    Arrive(usize, QueryId),
    /// The worker finished the part of a request it was running.
    PartDone(usize, QueryId),
    /// A reply (its results, or the end of the stream) reaches the coordinator.
    Deliver(QueryId, Option<(Vec<u8>, usize)>),
}

struct VirtualWorker {
    id: WorkerId,
    slots: usize,
    running: usize,
    waiting: VecDeque<QueryId>,
}

/// One slot count's simulation: the scheduler, its workers, the agenda.
struct Sim<'a> {
    scheduler: Scheduler,
    workers: Vec<VirtualWorker>,
    /// Requests sent and not yet done, with how many of their evaluations are done.
    requests: BTreeMap<QueryId, (EvalRequest, usize)>,
    agenda: BinaryHeap<Reverse<(Duration, u64, Due)>>,
    seq: u64,
    now: Duration,
    /// The coordinator's loop is busy until then.
    free: Duration,
    busy: Duration,
    times: &'a [Duration],
    generation: u32,
    seed: u64,
    cost: Costs,
}

fn simulate(
    slots: usize,
    per_worker: usize,
    items: usize,
    generations: u32,
    times: &[Duration],
    cost: Costs,
    seed: u64,
) -> Utilisation {
    let mut sim = Sim::new(slots, per_worker, times, cost, seed);
    let mut per_generation = Vec::new();
    for g in 0..generations {
        per_generation.push(sim.round(g, items, slots));
    }
    Utilisation {
        slots,
        workers: sim.workers.len(),
        per_generation,
        seconds: sim.now.as_secs_f64(),
        requests: sim.scheduler.counters().requests,
    }
}

impl<'a> Sim<'a> {
    fn new(slots: usize, per_worker: usize, times: &'a [Duration], cost: Costs, seed: u64) -> Self {
        let lease = Duration::from_secs(30);
        let mut scheduler = Scheduler::new("scale".into(), "d".into(), "sim".into(), lease);
        let mut workers = Vec::new();
        let mut left = slots;
        while left > 0 {
            let n = left.min(per_worker.max(1));
            left -= n;
            let id = WorkerId::from(format!("w{}", workers.len()));
            let hello = WorkerHello {
                worker_id: id.to_string(),
                slots: n as u32,
                simulator: "sim".into(),
            };
            scheduler.handle(
                Duration::ZERO,
                Event::Hello {
                    worker: id.clone(),
                    hello: Ok(hello),
                },
            );
            workers.push(VirtualWorker {
                id,
                slots: n,
                running: 0,
                waiting: VecDeque::new(),
            });
        }
        Sim {
            scheduler,
            workers,
            requests: BTreeMap::new(),
            agenda: BinaryHeap::new(),
            seq: 0,
            now: Duration::ZERO,
            free: Duration::ZERO,
            busy: Duration::ZERO,
            times,
            generation: 0,
            seed,
            cost,
        }
    }

    fn at(&mut self, when: Duration, due: Due) {
        self.seq += 1;
        self.agenda.push(Reverse((when, self.seq, due)));
    }

    /// Generation `g` of `items` evaluations; its utilisation of `slots`.
    fn round(&mut self, g: u32, items: usize, slots: usize) -> f64 {
        self.generation = g;
        let (start, busy) = (self.now.max(self.free), self.busy);
        let tasks = (0..items)
            .map(|index| Task {
                index,
                genome: Vec::new(),
                seed: 0,
                phase: 0,
            })
            .collect();
        let orders = self.scheduler.start_round(start, g, tasks);
        self.carry_out(start, orders);
        while !self.scheduler.round_done() {
            self.step();
        }
        let span = self.free.max(self.now) - start;
        (self.busy - busy).as_secs_f64() / (slots as f64 * span.as_secs_f64().max(1e-9))
    }

    /// The next due thing, or a tick the scheduler asked for.
    fn step(&mut self) {
        let next = self.agenda.peek().map(|Reverse((t, _, _))| *t);
        let wake = self.scheduler.next_wakeup();
        if let Some(w) = wake.filter(|&w| next.is_none_or(|n| w < n)) {
            self.now = self.now.max(w);
            return self.deliver(Event::Tick, 0);
        }
        let Reverse((when, _, due)) = self.agenda.pop().expect("a round in progress has work due");
        self.now = self.now.max(when);
        match due {
            Due::Arrive(w, q) => {
                self.workers[w].waiting.push_back(q);
                self.pump(w);
            }
            Due::PartDone(w, q) => self.part_done(w, q),
            Due::Deliver(query, Some((frame, results))) => self.deliver(
                Event::Reply {
                    query,
                    reply: Ok(frame),
                },
                results,
            ),
            Due::Deliver(query, None) => self.deliver(Event::Ended { query }, 0),
        }
    }

    /// The coordinator takes `event` once its loop is free, `results` results' CPU later.
    fn deliver(&mut self, event: Event, results: usize) {
        let start = self.now.max(self.free);
        self.free = start + self.cost.per_result * results as u32;
        let orders = self.scheduler.handle(start, event);
        self.carry_out(self.free, orders);
    }

    fn carry_out(&mut self, at: Duration, orders: Vec<Order>) {
        for order in orders {
            if let Order::Send {
                query,
                worker,
                request,
                ..
            } = order
            {
                let w = self
                    .workers
                    .iter()
                    .position(|v| v.id == worker)
                    .expect("a worker");
                self.requests.insert(query, (request, 0));
                self.at(at + self.cost.latency, Due::Arrive(w, query));
            }
        }
    }

    /// Starts what worker `w` has room for.
    fn pump(&mut self, w: usize) {
        while self.workers[w].running < self.workers[w].slots {
            let Some(q) = self.workers[w].waiting.pop_front() else {
                return;
            };
            self.workers[w].running += 1;
            self.start_part(w, q);
        }
    }

    /// The time of evaluation `eval_id` (the same for every copy of it).
    fn time_of(&self, eval_id: u64) -> Duration {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ eval_id.rotate_left(17));
        self.times[rng.random_range(0..self.times.len())]
    }

    fn start_part(&mut self, w: usize, q: QueryId) {
        let (request, from) = &self.requests[&q];
        let to = (*from + request.reply_every as usize).min(request.evals.len());
        let took: Duration = request.evals[*from..to]
            .iter()
            .map(|e| self.time_of(e.eval_id))
            .sum();
        self.busy += took;
        self.at(self.now + took, Due::PartDone(w, q));
    }

    fn part_done(&mut self, w: usize, q: QueryId) {
        let (request, from) = self.requests.get(&q).expect("a running request");
        let to = (*from + request.reply_every as usize).min(request.evals.len());
        let results: Vec<EvalResult> = (request.evals[*from..to].iter())
            .map(|e| EvalResult {
                eval_id: e.eval_id,
                micros: self.time_of(e.eval_id).as_micros() as u64,
                outcome: Ok(Score {
                    fitness: 0.0,
                    exploded: false,
                    not_finite: false,
                    steps: 1,
                }),
            })
            .collect();
        let (last, count) = (to == request.evals.len(), results.len());
        let reply = EvalReply {
            worker_id: self.workers[w].id.to_string(),
            results,
        };
        let frame = Envelope::encode(&Message::Reply(reply)).expect("a reply encodes");
        let arrive = self.now + self.cost.latency;
        self.at(arrive, Due::Deliver(q, Some((frame, count))));
        if last {
            self.requests.remove(&q);
            self.at(arrive, Due::Deliver(q, None));
            self.workers[w].running -= 1;
            self.pump(w);
        } else {
            self.requests.get_mut(&q).expect("a running request").1 = to;
            self.start_part(w, q);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn costs(per_result_us: u64) -> Costs {
        Costs {
            per_result: Duration::from_micros(per_result_us),
            latency: Duration::from_micros(200),
        }
    }

    /// Times spread like a biped's: many early falls, some whole walks.
    fn spread() -> Vec<Duration> {
        (1..=20).map(|k| Duration::from_millis(13 * k)).collect()
    }

    #[test]
    fn many_items_per_slot_keep_the_slots_busy_and_few_do_not() {
        let times = spread();
        let many = simulate(64, 16, 64 * 16, 3, &times, costs(50), 1);
        let few = simulate(1024, 16, 200, 3, &times, costs(50), 1);
        let mean =
            |u: &Utilisation| u.per_generation.iter().sum::<f64>() / u.per_generation.len() as f64;
        assert!(mean(&many) > 0.85, "{many:?}");
        assert!(mean(&few) < 0.2, "{few:?}");
    }

    #[test]
    fn the_coordinators_cpu_bounds_the_slots_it_keeps_busy() {
        let times = spread();
        // 0.14 s evaluations on average, 5 ms of coordinator CPU per result: at most about
        // 28 slots busy, so 256 slots sit mostly idle.
        let bound = simulate(256, 16, 256 * 8, 2, &times, costs(5_000), 1);
        let u = bound.per_generation.iter().sum::<f64>() / 2.0;
        assert!(u < 0.2, "{bound:?}");
        let free = simulate(256, 16, 256 * 8, 2, &times, costs(0), 1);
        assert!(free.per_generation[1] > 0.8, "{free:?}");
    }
}
