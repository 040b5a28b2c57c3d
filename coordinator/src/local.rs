//! Local worker processes the coordinator starts itself when no network is given.

use std::net::TcpListener;
use std::path::Path;
use std::process::Stdio;
use tokio::process::{Child, Command};

/// A free TCP port on loopback (the OS picks it; there is a short race until Zenoh binds it).
pub fn free_loopback_port() -> std::io::Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// Local workers; they are killed when this is dropped.
pub struct LocalWorkers {
    pub children: Vec<Child>,
}

impl LocalWorkers {
    /// Starts `n` workers, each `exe worker --connect ENDPOINT --slots 1`: the same build as the coordinator.
    pub fn spawn(exe: &Path, n: usize, endpoint: &str) -> std::io::Result<Self> {
        let run_tag = std::process::id();
        let children = (0..n)
            .map(|i| {
                Command::new(exe)
                    .args(["worker", "--connect", endpoint, "--slots", "1", "--id"])
                    .arg(format!("local-{run_tag}-{i}"))
                    .args(["--parent-pid", &run_tag.to_string()])
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .kill_on_drop(true)
                    .spawn()
            })
            .collect::<std::io::Result<Vec<_>>>()?;
        Ok(Self { children })
    }
}
