//! Counts of what the scheduler sent, refused, repeated and threw away (`summary.toml`'s `[dispatch]`).

/// Counts of what the scheduler sent, refused or repeated, reported in `summary.toml`.
#[derive(Debug, Default, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Counters {
    /// Requests sent (each carries one or more evaluations).
    pub requests: u64,
    /// Evaluations sent, copies included.
    pub dispatched: u64,
    /// Evaluations put back in the queue because their request failed.
    pub redispatched: u64,
    /// Requests whose lease expired before their answer.
    pub timeouts: u64,
    /// Requests whose reply stream ended without their answer (the worker died).
    pub lost_replies: u64,
    /// Valid results for an evaluation already accepted (the answer to a straggler's copy).
    pub duplicate_replies: u64,
    /// Replies to a request already settled, or of an earlier generation.
    pub stale_replies: u64,
    /// Replies that are not an answer to their request (undecodable, from someone else,
    /// other evaluations, non-finite fitness, an error reply).
    pub malformed_replies: u64,
    /// Refusals of a request by the worker (unknown job, protocol version).
    pub refused_by_worker: u64,
    /// Evaluations a worker answered with a failure (an error or a panic).
    pub failed_evaluations: u64,
    /// Workers refused at their hello (another simulator build, no valid hello).
    pub refused_workers: u64,
    /// Evaluations sent as copies of ones still running elsewhere.
    pub straggler_duplicates: u64,
    /// Evaluations sent again to check an untrusted worker's result (verification).
    pub repeated: u64,
    /// Untrusted workers' results that another worker's matched bit for bit: a repeat's, or
    /// that of a copy sent to take over from a straggler.
    pub confirmed: u64,
    /// Results that differed from the accepted one: a lie, or a broken worker.
    pub mismatches: u64,
    /// Workers quarantined for a mismatch; their later replies are not read.
    pub quarantined_workers: u64,
    /// Results of quarantined workers thrown away: waiting for a second opinion, or taken on
    /// trust (those roll the run back).
    pub discarded_results: u64,
    /// Times the run went back to an earlier generation's state to drop results taken on trust.
    pub rollbacks: u64,
}
