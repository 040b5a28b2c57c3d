//! `worker`: serves evaluations to coordinators over Zenoh (`worker --connect tcp/HOST:7447`).

use clap::Parser;
use tokio_util::sync::CancellationToken;
use worker::cli::{cancel_on_signal, init_tracing, serve_retrying, WorkerArgs};

#[derive(Parser)]
#[command(about = "GGE cluster worker: simulates trigger networks and replies with fitness")]
struct Cli {
    #[command(flatten)]
    worker: WorkerArgs,
}

#[tokio::main]
async fn main() -> std::process::ExitCode {
    init_tracing();
    match run().await {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

async fn run() -> anyhow::Result<()> {
    let config = Cli::parse().worker.into_config()?;
    let shutdown = CancellationToken::new();
    cancel_on_signal(shutdown.clone());
    serve_retrying(config, shutdown).await?;
    Ok(())
}
