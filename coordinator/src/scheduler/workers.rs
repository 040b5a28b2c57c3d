//! The worker table: who is here with how many slots, who joins, who leaves, and which worker
//! takes the next request (free capacity; suspects held to one request, and picked last).

use super::{HelloFailure, Order, QueryId, Scheduler, Settled};
use protocol::message::WorkerHello;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::time::Duration;
use tracing::{info, warn};

/// Below this typical evaluation time (or while it is unknown) a worker may hold one request
/// more than its slots: the round trip is then a real share of a request. Above it, a request
/// queued behind a long one on a busy worker would only wait there while others idle.
pub const PIPELINE_BELOW: Duration = Duration::from_millis(1);

/// A worker's id on the bus: the key it serves evaluations under, the id its replies carry.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct WorkerId(String);

impl WorkerId {
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl From<String> for WorkerId {
    fn from(id: String) -> Self {
        Self(id)
    }
}

impl From<&str> for WorkerId {
    fn from(id: &str) -> Self {
        Self(id.to_string())
    }
}

impl fmt::Display for WorkerId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

#[derive(Debug)]
pub(super) struct WorkerState {
    pub(super) slots: usize,
    /// Requests in flight.
    pub(super) requests: usize,
    /// After a time-out, or a request that ended without a reply, the worker gets one
    /// request at a time, and only when no other worker has room, until it answers again.
    pub(super) suspect: bool,
}

impl WorkerState {
    /// Requests it may hold: with `pipelined`, one more than its slots hides the round trip.
    fn capacity(&self, pipelined: bool) -> usize {
        match (self.suspect, pipelined) {
            (true, _) => 1,
            (false, true) => self.slots + 1,
            (false, false) => self.slots,
        }
    }

    /// Slots it has free, for sharing a batch out.
    fn free_slots(&self) -> usize {
        let slots = if self.suspect { 1 } else { self.slots };
        slots.saturating_sub(self.requests)
    }
}

/// The workers alive and accepted, by id.
#[derive(Debug, Default)]
pub(super) struct Workers(BTreeMap<WorkerId, WorkerState>);

impl Workers {
    pub(super) fn len(&self) -> usize {
        self.0.len()
    }

    pub(super) fn ids(&self) -> impl Iterator<Item = &WorkerId> {
        self.0.keys()
    }

    pub(super) fn get_mut(&mut self, worker: &WorkerId) -> Option<&mut WorkerState> {
        self.0.get_mut(worker)
    }

    /// Slots over all workers.
    pub(super) fn slots(&self) -> usize {
        self.0.values().map(|w| w.slots).sum()
    }

    /// Free slots over all workers.
    pub(super) fn free_slots(&self) -> usize {
        self.0.values().map(WorkerState::free_slots).sum()
    }

    /// The worker not in `skip` with the most free capacity (ties to the first id), a suspect
    /// one only if no other has room: a worker whose hello came after its liveliness ended
    /// looks alive, and loses at once every request it is sent.
    pub(super) fn pick(&self, skip: &BTreeSet<WorkerId>, pipelined: bool) -> Option<WorkerId> {
        self.0
            .iter()
            .filter(|(id, w)| w.requests < w.capacity(pipelined) && !skip.contains(*id))
            .min_by(|(a_id, a), (b_id, b)| {
                a.suspect
                    .cmp(&b.suspect)
                    .then(
                        (a.requests * b.capacity(pipelined))
                            .cmp(&(b.requests * a.capacity(pipelined))),
                    )
                    .then(a_id.cmp(b_id))
            })
            .map(|(id, _)| id.clone())
    }

    /// The workers with nothing to do that are not suspect, in id order.
    pub(super) fn idle(&self) -> impl Iterator<Item = &WorkerId> {
        self.0
            .iter()
            .filter(|(_, w)| w.requests == 0 && !w.suspect)
            .map(|(id, _)| id)
    }
}

impl Scheduler {
    pub(super) fn on_hello(&mut self, worker: WorkerId, hello: Result<WorkerHello, HelloFailure>) {
        match hello {
            Ok(_) if self.verifier.is_quarantined(&worker) => {
                self.counters.refused_workers += 1;
                warn!(worker = %worker, "refusing worker: it is quarantined (a result of it differed from the accepted one)");
            }
            Ok(h) if h.simulator == self.simulator => {
                let slots = h.slots.max(1) as usize;
                let state = self.workers.0.entry(worker.clone()).or_insert(WorkerState {
                    slots,
                    requests: 0,
                    suspect: false,
                });
                state.slots = slots;
                info!(worker = %worker, slots, alive = self.workers.len(), "worker joined");
            }
            Ok(h) => {
                self.counters.refused_workers += 1;
                warn!(worker = %worker, theirs = %h.simulator, ours = %self.simulator, "refusing worker: it runs another simulator build, whose fitness would differ");
            }
            Err(reason) => {
                self.counters.refused_workers += 1;
                warn!(worker = %worker, %reason, "refusing worker");
            }
        }
    }

    /// `worker` left (or was quarantined): its requests are cancelled and settled.
    pub(super) fn on_left(&mut self, worker: &WorkerId, out: &mut Vec<Order>) {
        if self.workers.0.remove(worker).is_none() {
            return;
        }
        self.verifier.forget(worker);
        info!(worker = %worker, alive = self.workers.len(), "worker gone");
        let gone: Vec<QueryId> = self
            .leases
            .iter()
            .filter(|(_, l)| l.worker == *worker)
            .map(|(q, _)| *q)
            .collect();
        for query in gone {
            out.push(Order::Cancel { query });
            self.settle(query, Settled::WorkerLeft, out);
        }
    }
}
