//! Requests in flight: their leases measured from evaluation times, their expiry (time-outs),
//! how a request is settled, and which ones are stragglers worth a copy.

use super::{Order, QueryId, Scheduler, Time, WorkerId};
use std::collections::VecDeque;
use std::time::Duration;
use tracing::{debug, warn};

/// A request is copied to an idle worker once it has run this many times as long as expected,
/// and at least [`STRAGGLER_FLOOR`] (a worker descheduled for a time slice is no straggler).
pub const STRAGGLER_FACTOR: u32 = 3;
pub const STRAGGLER_FLOOR: Duration = Duration::from_millis(50);

/// The lease and the typical evaluation time, both measured: until enough evaluation times are
/// known the lease is `initial`; then `factor ×` the slowest recent evaluation time per
/// evaluation the worker has to make, at least `floor`.
#[derive(Debug, Clone)]
pub struct LeaseClock {
    initial: Duration,
    floor: Duration,
    factor: u32,
    recent: VecDeque<Duration>,
}

impl LeaseClock {
    const WINDOW: usize = 64;
    const MIN_SAMPLES: usize = 4;

    pub fn new(initial: Duration) -> Self {
        Self {
            initial,
            floor: Duration::from_secs(2),
            factor: 5,
            recent: VecDeque::new(),
        }
    }

    /// One evaluation took `took` on its worker.
    pub fn observe(&mut self, took: Duration) {
        if self.recent.len() == Self::WINDOW {
            self.recent.pop_front();
        }
        self.recent.push_back(took);
    }

    /// The mean of the recent evaluation times, once there are enough of them.
    pub fn typical(&self) -> Option<Duration> {
        (self.recent.len() >= Self::MIN_SAMPLES)
            .then(|| self.recent.iter().sum::<Duration>() / self.recent.len() as u32)
    }

    /// What one evaluation is expected to take: the typical time, or the initial lease while
    /// that is unknown.
    pub fn expected(&self) -> Duration {
        self.typical().unwrap_or(self.initial)
    }

    /// The lease of a request whose worker has `evaluations` to make before it can answer.
    pub fn lease(&self, evaluations: usize) -> Duration {
        if self.recent.len() < Self::MIN_SAMPLES {
            return self.initial;
        }
        let slowest = self.recent.iter().max().copied().unwrap_or_default();
        (slowest * self.factor * evaluations.max(1) as u32).max(self.floor)
    }
}

/// One evaluation of a request.
#[derive(Debug)]
pub(super) struct Item {
    /// The task's position in its round.
    pub(super) index: usize,
    pub(super) eval_id: u64,
    pub(super) answered: bool,
    pub(super) failure: Option<String>,
}

/// A request in flight.
#[derive(Debug)]
pub(super) struct Lease {
    pub(super) worker: WorkerId,
    /// The round it belongs to (`Round::serial`).
    pub(super) round: u64,
    pub(super) items: Vec<Item>,
    pub(super) started: Time,
    pub(super) deadline: Time,
    /// How long its answer should take (its evaluations and those ahead of it on the worker).
    pub(super) expected: Duration,
    /// The worker refused it; the reason.
    pub(super) refused: Option<String>,
}

impl Lease {
    /// When it becomes a straggler: [`STRAGGLER_FACTOR`] times its expected time after it
    /// started, at least [`STRAGGLER_FLOOR`].
    pub(super) fn straggler_at(&self) -> Time {
        self.started + (self.expected * STRAGGLER_FACTOR).max(STRAGGLER_FLOOR)
    }
}

/// How a request was settled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Settled {
    Answered,
    Ended,
    Expired,
    WorkerLeft,
}

impl Scheduler {
    /// Expires the leases due by `now`.
    pub(super) fn expire(&mut self, now: Time, out: &mut Vec<Order>) {
        let due: Vec<QueryId> = self
            .leases
            .iter()
            .filter(|(_, l)| l.deadline <= now)
            .map(|(q, _)| *q)
            .collect();
        for query in due {
            let lease = &self.leases[&query];
            self.counters.timeouts += 1;
            warn!(worker = %lease.worker, query = query.0, evaluations = lease.items.len(), lease_ms = (lease.deadline - lease.started).as_millis() as u64, "request timed out; sending its evaluations again");
            if let Some(w) = self.workers.get_mut(&lease.worker) {
                w.suspect = true;
            }
            out.push(Order::Cancel { query });
            self.settle(query, Settled::Expired, out);
        }
    }

    /// Frees request `query`'s slot; its evaluations without an answer go back to the queue
    /// unless another request holds them. A refused one counts towards giving up.
    pub(super) fn settle(&mut self, query: QueryId, how: Settled, out: &mut Vec<Order>) {
        let lease = self.leases.remove(&query).expect("a live request");
        let lost = how == Settled::Ended && lease.refused.is_none();
        if let Some(w) = self.workers.get_mut(&lease.worker) {
            w.requests -= 1;
            w.suspect |= lost;
        }
        if lost {
            self.counters.lost_replies += 1;
            debug!(worker = %lease.worker, query = query.0, "no reply; sending its evaluations again");
        }
        if let Some(round) = self.round.as_mut().filter(|r| r.serial == lease.round) {
            // Answered tasks were given back with their answer.
            let unanswered = lease.items.iter().filter(|i| !i.answered);
            round.release(unanswered, lease.refused.as_ref(), &mut self.counters, out);
        }
        if how == Settled::Answered {
            self.streaming.insert(query, lease);
        }
    }

    /// When a request of this round becomes a straggler that an idle worker may copy (one
    /// that did not give an opinion on all it holds), with nothing queued.
    pub(super) fn straggler_wakeup(&self) -> Option<Time> {
        let round = self.round.as_ref().filter(|r| r.queued() == 0)?;
        self.leases
            .values()
            .filter(|l| {
                let open = round.open_items(l);
                let mut idle = self.workers.idle();
                idle.any(|w| open.iter().any(|&i| !round.has_opinion(i, w)))
            })
            .map(Lease::straggler_at)
            .min()
    }

    /// A copy for an idle worker: the first idle worker (by id) with a straggler to copy,
    /// and the tasks it takes.
    pub(super) fn straggler_copy(&self, now: Time) -> Option<(WorkerId, Vec<usize>)> {
        let mut idle = self.workers.idle();
        idle.find_map(|w| self.straggler(now, w).map(|tasks| (w.clone(), tasks)))
    }

    /// The unanswered, singly held tasks of the oldest request of this round that has become
    /// a straggler by `now`, less those `worker` gave an opinion on.
    fn straggler(&self, now: Time, worker: &WorkerId) -> Option<Vec<usize>> {
        let round = self.round.as_ref()?;
        self.leases
            .values()
            .filter(|l| now >= l.straggler_at())
            .map(|l| {
                let mut open = round.open_items(l);
                open.retain(|&i| !round.has_opinion(i, worker));
                (l.started, open)
            })
            .filter(|(_, open)| !open.is_empty())
            .min_by_key(|(started, _)| *started)
            .map(|(_, open)| open)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lease_follows_measured_times() {
        let mut c = LeaseClock::new(Duration::from_secs(30));
        assert_eq!(c.lease(1), Duration::from_secs(30));
        for ms in [100, 200, 300, 400] {
            c.observe(Duration::from_millis(ms));
        }
        assert_eq!(c.lease(1), Duration::from_secs(2));
        c.observe(Duration::from_millis(1000));
        assert_eq!(c.lease(1), Duration::from_secs(5));
        assert_eq!(c.lease(3), Duration::from_secs(15));
    }

    #[test]
    fn a_lease_is_never_below_its_floor_and_forgets_times_older_than_its_window() {
        let mut c = LeaseClock::new(Duration::from_secs(30));
        for _ in 0..LeaseClock::MIN_SAMPLES {
            c.observe(Duration::from_millis(10));
        }
        // 5 × 10 ms is 50 ms: the floor holds it at 2 s.
        assert_eq!(c.lease(1), Duration::from_secs(2));
        assert_eq!(c.lease(10), Duration::from_secs(2));
        c.observe(Duration::from_secs(1));
        assert_eq!(c.lease(1), Duration::from_secs(5));
        // The slow time stays for WINDOW observations, then drops out of the window.
        for _ in 0..LeaseClock::WINDOW - 1 {
            c.observe(Duration::from_millis(10));
        }
        assert_eq!(c.lease(1), Duration::from_secs(5));
        c.observe(Duration::from_millis(10));
        assert_eq!(c.lease(1), Duration::from_secs(2));
        assert_eq!(c.typical(), Some(Duration::from_millis(10)));
    }

    #[test]
    fn an_evaluation_is_expected_to_take_the_initial_lease_until_times_are_known() {
        let mut c = LeaseClock::new(Duration::from_secs(30));
        assert_eq!(c.expected(), Duration::from_secs(30));
        for _ in 0..LeaseClock::MIN_SAMPLES {
            c.observe(Duration::from_millis(10));
        }
        assert_eq!(c.expected(), Duration::from_millis(10));
    }
}
