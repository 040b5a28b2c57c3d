//! Which queued tasks go to which worker in which request: batches of about [`BATCH_WORK`]
//! split over the free slots, repeats kept from the worker they check, copies of stragglers.

use super::lease::{Item, Lease};
use super::{
    Order, QueryId, Scheduler, Time, WorkerId, BATCH_WORK, GUIDED_SHARE, MAX_BATCH, PIPELINE_BELOW,
    REPLY_WORK,
};
use protocol::message::{EvalItem, EvalRequest};
use std::collections::BTreeSet;
use std::time::Duration;
use tracing::warn;

impl Scheduler {
    /// Leases queued tasks to workers with free capacity, least loaded first, in batches split
    /// evenly over the free slots. With the queue empty, an idle worker takes a copy of a
    /// straggler.
    pub(super) fn assign(&mut self, now: Time, out: &mut Vec<Order>) {
        if self.round_done() || self.round.as_ref().is_some_and(|r| r.given_up) {
            return;
        }
        let mut free = self.workers.free_slots();
        let by_time = self.batch_by_time();
        // Workers with room that may take none of the queued tasks (they gave the first opinion).
        let mut skip = BTreeSet::new();
        loop {
            let waiting = self.round.as_ref().expect("a round in progress").queued();
            let (worker, indices) = if waiting > 0 {
                let Some(worker) = self.workers.pick(&skip, self.pipelined()) else {
                    return self.tell_waiting(&skip);
                };
                let n = self.batch_size(waiting, free, by_time);
                let batch = self.next_batch(n, &worker);
                if batch.is_empty() {
                    skip.insert(worker);
                    continue;
                }
                free = free.saturating_sub(1);
                (worker, batch)
            } else {
                let Some((worker, indices)) = self.straggler_copy(now) else {
                    return;
                };
                self.counters.straggler_duplicates += indices.len() as u64;
                (worker, indices)
            };
            self.send(now, worker, indices, out);
        }
    }

    /// Says once per round that queued repeats wait for a worker other than the one whose
    /// result they check.
    fn tell_waiting(&mut self, skip: &BTreeSet<WorkerId>) {
        let round = self.round.as_mut().expect("a round in progress");
        if skip.len() == self.workers.len() && !skip.is_empty() && !round.told_waiting {
            round.told_waiting = true;
            let waiting = round.queued();
            warn!(waiting, workers = ?skip, "results wait for another worker to repeat them (verification is on for workers that are not this coordinator's own; start another, or --verify 0)");
        }
    }

    /// Up to `n` eligible tasks for `worker` from the front of the queue; a result waiting for
    /// a second opinion stays queued for another worker: a trusted one while one is here (so
    /// two colluding workers cannot confirm each other's lies).
    fn next_batch(&mut self, n: usize, worker: &WorkerId) -> Vec<usize> {
        let trusted_here = self.workers.ids().any(|w| self.verifier.is_trusted(w));
        let may_repeat = self.verifier.is_trusted(worker) || !trusted_here;
        let round = self.round.as_mut().expect("a round in progress");
        round.take_batch(n, worker, may_repeat)
    }

    /// Whether workers may hold one request more than their slots: evaluations are short, or
    /// their time is not known yet.
    fn pipelined(&self) -> bool {
        self.clock.typical().is_none_or(|t| t < PIPELINE_BELOW)
    }

    /// Evaluations for the next request, with `waiting` queued and `free` slots: an even share
    /// of the queue over the free slots, at most about [`BATCH_WORK`] of work or, if more and
    /// once evaluation times are measured, 1/[`GUIDED_SHARE`] of the queue's share per slot
    /// (guided self-scheduling: large requests while much is queued, single evaluations at a
    /// generation's end, so its end waits for one evaluation rather than a batch).
    fn batch_size(&self, waiting: usize, free: usize, by_time: usize) -> usize {
        // Until times are measured, one evaluation per request: a batch could outlast the
        // initial lease.
        let guided = match self.clock.typical() {
            Some(_) => waiting.div_ceil(GUIDED_SHARE * self.workers.slots().max(1)),
            None => 1,
        };
        let even = waiting.div_ceil(free.max(1));
        even.min(by_time.max(guided)).clamp(1, MAX_BATCH)
    }

    /// Evaluations per request that make about [`BATCH_WORK`] (1 until times are known).
    fn batch_by_time(&self) -> usize {
        self.evaluations_in(BATCH_WORK)
    }

    /// Evaluations that take about `work` of a slot, at least 1 (1 until times are known).
    fn evaluations_in(&self, work: Duration) -> usize {
        self.clock.typical().map_or(1, |t| {
            let n = work.as_nanos() / t.as_nanos().max(1);
            (n as usize).clamp(1, MAX_BATCH)
        })
    }

    /// Sends tasks `indices` of the round to `worker` as a new request, leased for the work
    /// ahead of it on the worker's slots and its own.
    fn send(&mut self, now: Time, worker: WorkerId, indices: Vec<usize>, out: &mut Vec<Order>) {
        let round = self.round.as_mut().expect("a round to send from");
        let state = self.workers.get_mut(&worker).expect("a known worker");
        // Evaluations ahead of this request on the worker, per slot.
        let ahead: usize = self
            .leases
            .values()
            .filter(|l| l.worker == worker)
            .map(|l| l.items.iter().filter(|i| !i.answered).count())
            .sum::<usize>()
            / state.slots;
        state.requests += 1;
        let n = indices.len();
        let lease = self.clock.lease(ahead + n);
        let evals: Vec<EvalItem> = indices.iter().map(|&i| round.hold(i)).collect();
        let query = QueryId(self.next_query);
        self.next_query += 1;
        self.counters.requests += 1;
        self.counters.dispatched += n as u64;
        let items = indices
            .iter()
            .zip(&evals)
            .map(|(&index, e)| Item {
                index,
                eval_id: e.eval_id,
                answered: false,
                failure: None,
            })
            .collect();
        self.leases.insert(
            query,
            Lease {
                worker: worker.clone(),
                round: round.serial,
                items,
                started: now,
                deadline: now + lease,
                expected: self.clock.expected() * (ahead + n) as u32,
                refused: None,
            },
        );
        let request = EvalRequest {
            run_id: self.run_id.clone(),
            job_digest: self.job_digest.clone(),
            evals,
            chunks: vec![n as u32],
            // Results go back as they are done, about REPLY_WORK of them per reply.
            reply_every: self.evaluations_in(REPLY_WORK).min(n) as u32,
        };
        out.push(Order::Send {
            query,
            worker,
            request,
            lease,
        });
    }
}
