//! Command-line options of a worker, shared by the `worker` binary and the coordinator's local workers.

use crate::bus::BusArgs;
use crate::serve::{default_worker_id, WorkerConfig};
use clap::Args;

#[derive(Debug, Clone, Args)]
pub struct WorkerArgs {
    #[command(flatten)]
    pub bus: BusArgs,
    /// This worker's id on the bus (default: host name and process id).
    #[arg(long)]
    pub id: Option<String>,
    /// Evaluations run at once (default: one per core).
    #[arg(long)]
    pub slots: Option<usize>,
    /// Stop when this process ends (how a coordinator's local workers follow it, even after a kill -9).
    #[arg(long, hide = true)]
    pub parent_pid: Option<u32>,
    /// For testing a coordinator's verification only: answer every evaluation with this
    /// fitness instead of the simulated one (a lying worker).
    #[arg(long, hide = true, value_name = "FITNESS")]
    pub lie: Option<f64>,
    /// With `--lie`: answer the first N evaluations honestly (a worker that passes probation).
    #[arg(long, hide = true, value_name = "N", default_value_t = 0)]
    pub lie_after: u64,
}

impl WorkerArgs {
    pub fn into_config(self) -> Result<WorkerConfig, crate::bus::BusConfigError> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Ok(WorkerConfig {
            bus: self.bus.to_config()?,
            id: self.id.unwrap_or_else(default_worker_id),
            slots: self.slots.unwrap_or(cores).max(1),
            parent_pid: self.parent_pid,
            lie: self.lie.map(|fitness| (fitness, self.lie_after)),
        })
    }
}

/// How long a worker that could not open its session waits before it tries again.
pub const REOPEN_DELAY: std::time::Duration = std::time::Duration::from_secs(5);

/// Serves until `shutdown`; a session that does not open (a client whose router is unreachable
/// or refuses it) is reported in one line and tried again every [`REOPEN_DELAY`].
pub async fn serve_retrying(
    config: WorkerConfig,
    shutdown: tokio_util::sync::CancellationToken,
) -> Result<(), crate::serve::ServeError> {
    loop {
        match crate::serve::run(config.clone(), shutdown.clone()).await {
            Err(e) if !shutdown.is_cancelled() => tracing::warn!(
                error = %e,
                "could not open a session on the bus; retrying in {} s",
                REOPEN_DELAY.as_secs()
            ),
            done => return done,
        }
        tokio::select! {
            _ = shutdown.cancelled() => return Ok(()),
            _ = tokio::time::sleep(REOPEN_DELAY) => {}
        }
    }
}

/// Zenoh says why it refused an incoming session (wrong password, wrong certificate) only at
/// debug level, in this module; that and one line per accepted session are what it logs there.
const ZENOH_ACCEPT: &str = "zenoh_transport::unicast::establishment::accept=debug";

/// Logs to stderr, filtered by `RUST_LOG` (default `info`, Zenoh's warnings and its refusals).
pub fn init_tracing() {
    // An empty `RUST_LOG` is no filter at all (everything, zenoh's debug lines included): it
    // counts as unset.
    let set = std::env::var("RUST_LOG")
        .ok()
        .filter(|v| !v.trim().is_empty());
    let filter = set
        .and_then(|v| tracing_subscriber::EnvFilter::try_new(v).ok())
        .unwrap_or_else(|| {
            tracing_subscriber::EnvFilter::new(format!("info,zenoh=warn,{ZENOH_ACCEPT}"))
        });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Cancels `token` on SIGINT or SIGTERM.
pub fn cancel_on_signal(token: tokio_util::sync::CancellationToken) {
    tokio::spawn(async move {
        let mut term =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = async { match term.as_mut() { Some(t) => { t.recv().await; } None => std::future::pending().await } } => {}
        }
        token.cancel();
    });
}
