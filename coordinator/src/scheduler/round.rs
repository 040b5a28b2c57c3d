//! One generation's evaluations: each task's result, holders, failures and opinions waiting for
//! a second, the queue of tasks to send, and when a round gives up.

use super::lease::Item;
use super::{eval_id, Counters, Failing, Lease, Order, Task, WorkerId};
use protocol::message::{EvalItem, Score};
use std::collections::VecDeque;

/// An evaluation whose requests keep failing stops the run after this many failures.
pub const MAX_ERRORS_PER_EVALUATION: u32 = 5;

/// One task of a round and what became of it.
#[derive(Debug)]
pub(super) struct TaskState {
    pub(super) task: Task,
    pub(super) result: Option<Score>,
    /// Live requests holding it.
    pub(super) holders: u32,
    /// Failed requests (refusals and worker failures, not time-outs or deaths).
    pub(super) errors: u32,
    /// Results waiting for a second opinion (verification), by worker.
    pub(super) opinions: Vec<(WorkerId, Score)>,
}

/// One generation's evaluations.
#[derive(Debug)]
pub(super) struct Round {
    /// Distinguishes a generation evaluated again after a roll-back from its first attempt.
    pub(super) serial: u64,
    pub(super) generation: u32,
    /// By position in the round (a lease's `Item::index`).
    pub(super) tasks: Vec<TaskState>,
    /// Tasks without a result.
    pub(super) remaining: usize,
    pub(super) queue: VecDeque<usize>,
    /// A task failed too often: nothing more is sent.
    pub(super) given_up: bool,
    /// A repeat waits for a worker other than the one that answered; said once per round.
    pub(super) told_waiting: bool,
}

impl Round {
    pub(super) fn new(serial: u64, generation: u32, tasks: Vec<Task>) -> Self {
        let n = tasks.len();
        Self {
            serial,
            generation,
            tasks: tasks
                .into_iter()
                .map(|task| TaskState {
                    task,
                    result: None,
                    holders: 0,
                    errors: 0,
                    opinions: Vec::new(),
                })
                .collect(),
            remaining: n,
            queue: (0..n).collect(),
            given_up: false,
            told_waiting: false,
        }
    }

    /// Eligible queued tasks: without a result and held by no request.
    pub(super) fn queued(&self) -> usize {
        self.queue
            .iter()
            .filter(|&&i| self.tasks[i].result.is_none() && self.tasks[i].holders == 0)
            .count()
    }

    /// A request's tasks of this round that a copy could take: without a result, held by it
    /// alone.
    pub(super) fn open_items(&self, lease: &Lease) -> Vec<usize> {
        if lease.round != self.serial {
            return Vec::new();
        }
        lease
            .items
            .iter()
            .map(|i| i.index)
            .filter(|&i| self.tasks[i].result.is_none() && self.tasks[i].holders == 1)
            .collect()
    }

    /// Whether `worker` gave one of the opinions on task `i` that wait for a second.
    pub(super) fn has_opinion(&self, i: usize, worker: &WorkerId) -> bool {
        self.tasks[i].opinions.iter().any(|(w, _)| w == worker)
    }

    /// Task `i` goes out in one more request: what the request asks.
    pub(super) fn hold(&mut self, i: usize) -> EvalItem {
        let t = &mut self.tasks[i];
        t.holders += 1;
        EvalItem {
            eval_id: eval_id(self.generation, t.task.index),
            genome: t.task.genome.clone(),
            seed: t.task.seed,
            phase: t.task.phase,
        }
    }

    /// Takes up to `n` tasks for `worker` from the front of the queue. A task waiting for a
    /// second opinion stays queued for another worker: not the one that gave an opinion, and
    /// only one that `may_repeat`.
    pub(super) fn take_batch(
        &mut self,
        n: usize,
        worker: &WorkerId,
        may_repeat: bool,
    ) -> Vec<usize> {
        let mut batch = Vec::with_capacity(n);
        let mut theirs = Vec::new();
        while batch.len() < n {
            let Some(i) = self.queue.pop_front() else {
                break;
            };
            let t = &self.tasks[i];
            if t.result.is_some() || t.holders > 0 || batch.contains(&i) {
                continue;
            }
            let waiting = !t.opinions.is_empty();
            match self.has_opinion(i, worker) || (waiting && !may_repeat) {
                true => theirs.push(i),
                false => batch.push(i),
            }
        }
        for i in theirs.into_iter().rev() {
            self.queue.push_front(i);
        }
        batch
    }

    /// Gives tasks of a request back, once each (when answered, or when the request is
    /// settled without their answer): re-queued unless they have a result or are held
    /// elsewhere, a failure (or the request's refusal) counted towards giving up.
    pub(super) fn release<'a>(
        &mut self,
        items: impl IntoIterator<Item = &'a Item>,
        refused: Option<&String>,
        counters: &mut Counters,
        out: &mut Vec<Order>,
    ) {
        for item in items {
            let t = &mut self.tasks[item.index];
            t.holders -= 1;
            let reason = item.failure.clone().or_else(|| {
                (!item.answered)
                    .then(|| refused.map(|r| format!("refused: {r}")))
                    .flatten()
            });
            if let Some(reason) = reason.filter(|_| t.result.is_none()) {
                t.errors += 1;
                if t.errors >= MAX_ERRORS_PER_EVALUATION {
                    self.given_up = true;
                    out.push(Order::GiveUp(Failing {
                        generation: self.generation,
                        index: t.task.index,
                        tries: t.errors,
                        reason,
                    }));
                }
            }
            if t.result.is_none() && t.holders == 0 {
                self.queue.push_front(item.index);
                match item.answered && item.failure.is_none() {
                    true => counters.repeated += 1,
                    false => counters.redispatched += 1,
                }
            }
        }
    }

    /// Task `i`'s result is `score`: recorded once, its opinions dropped.
    pub(super) fn accept(&mut self, i: usize, score: Score, out: &mut Vec<Order>) {
        let t = &mut self.tasks[i];
        t.opinions.clear();
        t.result = Some(score);
        self.remaining -= 1;
        out.push(Order::Record {
            index: t.task.index,
            score,
        });
    }
}
