//! `coordinator router`: a Zenoh router in this binary (zenoh's own router mode, read from the
//! same JSON5 configuration keys as `zenohd`), so a lab deploys one program.

use tokio_util::sync::CancellationToken;
use tracing::info;
use worker::bus::{BusArgs, BusConfigError};

/// `coordinator router`'s options: where it listens and connects, its configuration file and
/// credentials (the session mode is always `router`).
#[derive(Debug, Clone, clap::Args)]
pub struct RouterArgs {
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable; default: the
    /// configuration's, else zenoh's router default `tcp/[::]:7447`).
    #[arg(short = 'l', long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Other routers to connect to (repeatable).
    #[arg(short = 'e', long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A zenoh JSON5 configuration file, e.g. deploy/zenohd-tls.json5 (TLS, user-password and
    /// access control as `zenohd` reads them); the flags above override it.
    #[arg(short = 'c', long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
    /// A lab's credentials (deploy/make-certs.sh), as for the coordinator and the workers.
    #[arg(long, value_name = "DIR", env = "GGE_CREDENTIALS")]
    pub credentials: Option<std::path::PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum RouterError {
    #[error(transparent)]
    Config(#[from] BusConfigError),
    #[error("cannot open the router: {0}")]
    Open(String),
}

/// Runs the router until `shutdown`, printing `listening on ENDPOINT` for each of its locators.
pub async fn serve(args: RouterArgs, shutdown: CancellationToken) -> Result<(), RouterError> {
    let bus = BusArgs {
        connect: args.connect,
        listen: args.listen,
        mode: "router".to_string(),
        config: args.config,
        scout: false,
        credentials: args.credentials,
    };
    let session = zenoh::open(bus.to_config()?)
        .await
        .map_err(|e| RouterError::Open(e.to_string()))?;
    for locator in session.info().locators().await {
        println!("listening on {locator}");
    }
    info!(zid = %session.zid(), "router running");
    shutdown.cancelled().await;
    session
        .close()
        .await
        .map_err(|e| RouterError::Open(e.to_string()))
}
