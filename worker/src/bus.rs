//! Zenoh options shared by both binaries (`--connect`, `--listen`, `--mode`, `--config`, `--credentials`), turned into a `zenoh::Config`.

use crate::credentials::{Credentials, CredentialsError};
use clap::Args;
use std::time::Duration;
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

#[derive(Debug, Clone, Default, Args)]
pub struct BusArgs {
    /// Endpoints to connect to, e.g. `tcp/10.0.0.5:7447` (repeatable).
    #[arg(short = 'e', long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(short = 'l', long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh session mode.
    #[arg(short = 'm', long, value_parser = ["peer", "client"], default_value = "peer")]
    pub mode: String,
    /// A zenoh JSON5 configuration file; the flags above override it.
    #[arg(short = 'c', long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
    /// Enable multicast scouting (off by default: endpoints are explicit).
    #[arg(long)]
    pub scout: bool,
    /// A lab's credentials (deploy/make-certs.sh): ca.pem, cert.pem and key.pem for mutual TLS
    /// (endpoints must then be `tls/…`), and/or a `usrpwd` file of USER:PASSWORD lines.
    #[arg(long, value_name = "DIR", env = "GGE_CREDENTIALS")]
    pub credentials: Option<std::path::PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum BusConfigError {
    #[error("zenoh configuration: {0}")]
    Zenoh(String),
    #[error(transparent)]
    Credentials(#[from] CredentialsError),
}

impl BusArgs {
    pub fn to_config(&self) -> Result<zenoh::Config, BusConfigError> {
        let err =
            |e: Box<dyn std::error::Error + Send + Sync>| BusConfigError::Zenoh(e.to_string());
        let mut c = match &self.config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| BusConfigError::Zenoh(format!("{}: {e}", path.display())))?,
            None => zenoh::Config::default(),
        };
        let json = |v: &[String]| serde_json_list(v);
        c.insert_json5("mode", &format!("\"{}\"", self.mode))
            .map_err(err)?;
        if !self.connect.is_empty() {
            c.insert_json5("connect/endpoints", &json(&self.connect))
                .map_err(err)?;
            // Retry quickly and for ever: a worker may start before its coordinator.
            c.insert_json5(
                "connect/retry",
                "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2.0}",
            )
            .map_err(err)?;
        }
        if !self.listen.is_empty() {
            c.insert_json5("listen/endpoints", &json(&self.listen))
                .map_err(err)?;
        }
        if self.config.is_none() || !self.scout {
            let on = if self.scout { "true" } else { "false" };
            c.insert_json5("scouting/multicast/enabled", on)
                .map_err(err)?;
        }
        // Measured: without this, session opens occasionally take 500 ms.
        c.insert_json5("open/return_conditions/declares", "false")
            .map_err(err)?;
        if let Some(dir) = &self.credentials {
            let creds = Credentials::load(dir)?;
            if creds.tls.is_some() && self.listen.is_empty() {
                // A peer listens on tcp/[::]:0 by default: with TLS only, it listens nowhere.
                c.insert_json5("listen/endpoints", "[]").map_err(err)?;
            }
            let endpoints: Vec<String> = self.connect.iter().chain(&self.listen).cloned().collect();
            creds.apply(&mut c, &endpoints)?;
        }
        Ok(c)
    }
}

/// How long a session may stay connected to nobody before it says so.
pub const ALONE_WARNING: Duration = Duration::from_secs(5);

/// Watches a session's links: says once when it is connected and, every [`ALONE_WARNING`] while
/// it is connected to nobody, why (Zenoh keeps retrying its connect endpoints meanwhile).
pub struct Reachability {
    connect: Vec<String>,
}

impl Reachability {
    /// The watch for a session opened with `config`.
    pub fn of(config: &zenoh::Config) -> Self {
        let json = config.get_json("connect/endpoints").unwrap_or_default();
        let connect = json
            .trim_matches(|c| c == '[' || c == ']')
            .split(',')
            .map(|e| e.trim().trim_matches('"').to_string())
            .filter(|e| !e.is_empty())
            .collect();
        Self { connect }
    }

    /// Runs the watch until `shutdown`.
    pub fn spawn(self, session: zenoh::Session, shutdown: CancellationToken) {
        tokio::spawn(async move {
            let (mut connected, mut alone_since) = (false, tokio::time::Instant::now());
            loop {
                let info = session.info();
                let links = info.routers_zid().await.count() + info.peers_zid().await.count();
                if links > 0 && !connected {
                    info!(links, "connected to the bus");
                } else if links == 0 && (connected || alone_since.elapsed() >= ALONE_WARNING) {
                    alone_since = tokio::time::Instant::now();
                    self.warn_alone(connected).await;
                }
                connected = links > 0;
                tokio::select! {
                    _ = shutdown.cancelled() => return,
                    _ = tokio::time::sleep(Duration::from_millis(250)) => {}
                }
            }
        });
    }

    async fn warn_alone(&self, was_connected: bool) {
        let secs = ALONE_WARNING.as_secs();
        if self.connect.is_empty() {
            warn!(
                "nobody connected to this process's listen endpoints for {secs} s; still waiting"
            );
            return;
        }
        for endpoint in &self.connect {
            let why = diagnose(endpoint).await;
            if was_connected {
                warn!(%endpoint, "lost every link to the bus: {why}; still retrying");
            } else {
                warn!(%endpoint, "not on the bus after {secs} s: {why}; still retrying");
            }
        }
    }
}

/// Why a session to `endpoint` is not up: its address does not take TCP connections, or it does
/// and then refused this process (TLS or user-password credentials, or another protocol).
async fn diagnose(endpoint: &str) -> String {
    let Some((proto, rest)) = endpoint.split_once('/') else {
        return "not a PROTO/ADDRESS endpoint".into();
    };
    let addr = rest.split(['?', '#']).next().unwrap_or(rest);
    if proto != "tcp" && proto != "tls" {
        return format!("no session over {proto}");
    }
    let probe = tokio::net::TcpStream::connect(addr);
    match tokio::time::timeout(Duration::from_secs(2), probe).await {
        Err(_) => format!("{addr} does not answer (no route, or a firewall drops it)"),
        Ok(Err(e)) => format!("cannot reach {addr} ({e}): is the coordinator or router running there?"),
        Ok(Ok(_)) => format!(
            "{addr} takes connections but refused this session: its credentials and this \
             process's (--credentials) are not of one lab, or one side speaks {proto} and the other not"
        ),
    }
}

fn serde_json_list(v: &[String]) -> String {
    let quoted: Vec<String> = v.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", quoted.join(","))
}
