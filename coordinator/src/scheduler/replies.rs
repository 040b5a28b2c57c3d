//! A reply's way in: whether it answers its request (worker, evaluations, finite fitness), how
//! replies that do not are counted, and an answer's results and failures taken.

use super::lease::{Lease, Settled};
use super::opinions::Opinion;
use super::{Order, QueryId, Scheduler};
use protocol::message::EvalReply;
use protocol::{Envelope, Message, MessageError};
use std::collections::BTreeSet;
use std::time::Duration;
use tracing::warn;

impl Scheduler {
    pub(super) fn on_reply(
        &mut self,
        query: QueryId,
        reply: Result<Vec<u8>, String>,
        out: &mut Vec<Order>,
    ) {
        let message = reply.map(|frame| Envelope::decode(&frame));
        let Some(lease) = self.leases.get_mut(&query) else {
            return self.after_answer(query, message);
        };
        let message = match message {
            Ok(Ok(message)) => message,
            Ok(Err(e)) => return self.malformed(query, e.to_string()),
            Err(text) => return self.malformed(query, format!("an error reply: {text}")),
        };
        match message {
            Message::Reply(reply) => {
                let current = self.round.as_ref().map(|r| r.serial);
                match judge(lease, &reply) {
                    Err(reason) => self.malformed(query, reason),
                    // A copy of a reply already taken.
                    Ok(None) => self.counters.stale_replies += 1,
                    Ok(Some(at)) if current == Some(lease.round) => {
                        self.on_answer(query, at, reply, out)
                    }
                    Ok(Some(at)) => {
                        // An answer for a generation already complete: only its slot matters.
                        self.counters.stale_replies += 1;
                        let items = &mut lease.items[at..at + reply.results.len()];
                        items.iter_mut().for_each(|i| i.answered = true);
                        if lease.items.iter().all(|i| i.answered) {
                            self.settle(query, Settled::Answered, out)
                        }
                    }
                }
            }
            Message::Refused(reason) => {
                self.counters.refused_by_worker += 1;
                warn!(worker = %lease.worker, %reason, "request refused");
                lease.refused = Some(reason);
            }
            other => {
                let reason = format!("{} instead of a reply", protocol::message::kind(&other));
                self.malformed(query, reason)
            }
        }
    }

    /// A reply on a request already answered (its stream still open), or on one unknown.
    fn after_answer(
        &mut self,
        query: QueryId,
        message: Result<Result<Message, MessageError>, String>,
    ) {
        let Some(lease) = self.streaming.get(&query) else {
            self.counters.stale_replies += 1;
            return;
        };
        match message {
            Ok(Ok(Message::Reply(r))) if judge(lease, &r) == Ok(None) => {
                self.counters.stale_replies += 1
            }
            Ok(Ok(Message::Refused(_))) => self.counters.refused_by_worker += 1,
            Ok(Ok(other)) => {
                let reason = format!("{} after the answer", protocol::message::kind(&other));
                self.malformed(query, reason)
            }
            Ok(Err(e)) => self.malformed(query, e.to_string()),
            Err(text) => self.malformed(query, format!("an error reply: {text}")),
        }
    }

    fn malformed(&mut self, query: QueryId, reason: String) {
        self.counters.malformed_replies += 1;
        warn!(query = query.0, %reason, "reply rejected");
    }

    /// Takes a judged answer to request `query` of the current round, for its items from
    /// `at` on: its scores as opinions, its failures towards giving up, those tasks given
    /// back; the request settled once every item has its answer; then quarantines the workers
    /// its scores showed lying.
    fn on_answer(&mut self, query: QueryId, at: usize, reply: EvalReply, out: &mut Vec<Order>) {
        let lease = self.leases.get_mut(&query).expect("the request is live");
        let round = self
            .round
            .as_mut()
            .expect("the answer is of the current round");
        let mut liars = BTreeSet::new();
        let answered = &mut lease.items[at..at + reply.results.len()];
        for (item, result) in answered.iter_mut().zip(reply.results) {
            item.answered = true;
            match result.outcome {
                Ok(score) => {
                    self.clock.observe(Duration::from_micros(result.micros));
                    let mut opinion = Opinion {
                        round: &mut *round,
                        verifier: &mut self.verifier,
                        counters: &mut self.counters,
                        out: &mut *out,
                    };
                    liars.extend(opinion.take(item.index, &lease.worker, score));
                }
                Err(failure) => {
                    self.counters.failed_evaluations += 1;
                    warn!(worker = %lease.worker, index = item.index, %failure, "evaluation failed");
                    item.failure = Some(failure.to_string());
                }
            }
        }
        round.release(answered.iter(), None, &mut self.counters, out);
        if let Some(w) = self.workers.get_mut(&lease.worker) {
            w.suspect = false;
        }
        if lease.items.iter().all(|i| i.answered) {
            self.settle(query, Settled::Answered, out);
        }
        self.quarantine_liars(&liars, out);
    }
}

/// Whether `reply` answers `lease`: from its worker, results for consecutive evaluations of
/// it in order, each a finite fitness or a failure. `Some(k)`: an answer for its items from `k`
/// on, none of them answered yet; `None`: a copy of an answer already taken.
fn judge(lease: &Lease, reply: &EvalReply) -> Result<Option<usize>, String> {
    if reply.worker_id != lease.worker.as_str() {
        return Err(format!(
            "a reply from {} to a request to {}",
            reply.worker_id, lease.worker
        ));
    }
    let first = reply.results.first().ok_or("a reply without results")?;
    let at = lease
        .items
        .iter()
        .position(|i| i.eval_id == first.eval_id)
        .ok_or_else(|| {
            format!(
                "a result for evaluation {}, which was not asked",
                first.eval_id
            )
        })?;
    let items = lease
        .items
        .get(at..at + reply.results.len())
        .ok_or_else(|| {
            format!(
                "{} results from evaluation {} on, in a request of {} evaluations",
                reply.results.len(),
                first.eval_id,
                lease.items.len()
            )
        })?;
    for (item, result) in items.iter().zip(&reply.results) {
        if result.eval_id != item.eval_id {
            return Err(format!(
                "a result for evaluation {} where {} was asked",
                result.eval_id, item.eval_id
            ));
        }
        if let Ok(score) = &result.outcome {
            if !score.fitness.is_finite() {
                return Err(format!("fitness {} is not a finite number", score.fitness));
            }
        }
    }
    match items.iter().filter(|i| i.answered).count() {
        0 => Ok(Some(at)),
        n if n == items.len() => Ok(None),
        n => Err(format!(
            "{} results of which {n} were answered before",
            items.len()
        )),
    }
}
