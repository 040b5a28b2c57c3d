//! Zenoh key expressions. Workers are shared by every run on a network; everything that belongs
//! to a run lives under `gge/run/<run-id>/`.

/// Liveliness token of a worker, and the prefix of its keys.
pub fn worker(worker_id: &str) -> String {
    format!("gge/worker/{worker_id}")
}

/// All workers' liveliness tokens.
pub const WORKERS: &str = "gge/worker/*";

/// The worker's id from its liveliness key, if the key is one.
pub fn worker_id_of(key: &str) -> Option<&str> {
    key.strip_prefix("gge/worker/")
        .filter(|id| !id.is_empty() && !id.contains('/'))
}

/// Queryable on which a worker answers [`crate::message::WorkerHello`].
pub fn worker_hello(worker_id: &str) -> String {
    format!("gge/worker/{worker_id}/hello")
}

/// Queryable on which a worker takes evaluation requests.
pub fn worker_eval(worker_id: &str) -> String {
    format!("gge/worker/{worker_id}/eval")
}

/// Queryable on which a run's coordinator serves its job by digest.
pub fn job(run_id: &str, digest: &str) -> String {
    format!("gge/run/{run_id}/job/{digest}")
}

#[cfg(test)]
mod tests {
    #[test]
    fn worker_ids_come_back_from_their_keys() {
        assert_eq!(super::worker_id_of(&super::worker("w-1")), Some("w-1"));
        assert_eq!(super::worker_id_of("gge/worker/w-1/eval"), None);
        assert_eq!(super::worker_id_of("gge/run/x"), None);
    }
}
