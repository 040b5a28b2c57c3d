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
    /// Their worker ids: the coordinator trusts these results without repeating them. Each
    /// has a random part, so a process elsewhere does not guess one.
    pub ids: Vec<String>,
}

impl LocalWorkers {
    /// Starts `n` workers, each `exe worker --connect ENDPOINT --slots 1`: the same build as the
    /// coordinator, with its `credentials` (needed on a `tls/` endpoint).
    pub fn spawn(
        exe: &Path,
        n: usize,
        endpoint: &str,
        credentials: Option<&Path>,
    ) -> std::io::Result<Self> {
        let run_tag = std::process::id();
        let ids: Vec<String> = (0..n)
            .map(|i| format!("local-{run_tag}-{i}-{:016x}", rand::random::<u64>()))
            .collect();
        let children = ids
            .iter()
            .map(|id| {
                Command::new(exe)
                    .args(["worker", "--connect", endpoint, "--slots", "1", "--id", id])
                    .args(
                        credentials
                            .map(|c| ["--credentials".as_ref(), c.as_os_str()])
                            .into_iter()
                            .flatten(),
                    )
                    .args(["--parent-pid", &run_tag.to_string()])
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .kill_on_drop(true)
                    .spawn()
            })
            .collect::<std::io::Result<Vec<_>>>()?;
        Ok(Self { children, ids })
    }
}
