//! Zenoh options shared by both binaries (`--connect`, `--listen`, `--mode`, `--config`), turned into a `zenoh::Config`.

use clap::Args;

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
}

#[derive(Debug, thiserror::Error)]
#[error("zenoh configuration: {0}")]
pub struct BusConfigError(String);

impl BusArgs {
    pub fn to_config(&self) -> Result<zenoh::Config, BusConfigError> {
        let err = |e: Box<dyn std::error::Error + Send + Sync>| BusConfigError(e.to_string());
        let mut c = match &self.config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| BusConfigError(format!("{}: {e}", path.display())))?,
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
        Ok(c)
    }
}

fn serde_json_list(v: &[String]) -> String {
    let quoted: Vec<String> = v.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", quoted.join(","))
}
