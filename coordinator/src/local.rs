//! Local worker processes the coordinator starts itself when no network is given.

use std::net::TcpListener;
use std::path::Path;
use std::process::Stdio;
use tokio::process::{Child, Command};

/// A free TCP port on loopback (the OS picks it; there is a short race until Zenoh binds it).
/// Only `compare` needs one: its local workers start before its first run's session and
/// reconnect to every later run on the same port. A single run listens on port 0 instead
/// ([`bound_endpoint`]).
pub fn free_loopback_port() -> std::io::Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// Where local workers connect: `endpoint` (the coordinator's first listen endpoint, on
/// loopback) with a port 0 replaced by the port its session bound, read from the session's
/// `locators` (`tcp/127.0.0.1:41131`); `endpoint` itself when it names a port.
pub fn bound_endpoint(endpoint: &str, locators: &[String]) -> String {
    let Some(base) = endpoint.strip_suffix(":0") else {
        return endpoint.to_string();
    };
    let proto = format!("{}/", base.split('/').next().unwrap_or_default());
    locators
        .iter()
        .filter(|l| l.starts_with(&proto))
        .find_map(|l| l.split(['?', '#']).next()?.rsplit_once(':'))
        .map_or_else(
            || endpoint.to_string(),
            |(_, port)| format!("{base}:{port}"),
        )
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

#[cfg(test)]
mod tests {
    use super::bound_endpoint;

    #[test]
    fn port_zero_becomes_the_port_the_session_bound() {
        let locators = ["udp/127.0.0.1:9".to_string(), "tcp/127.0.0.1:41131".into()];
        assert_eq!(
            bound_endpoint("tcp/127.0.0.1:0", &locators),
            "tcp/127.0.0.1:41131"
        );
        // A listener on every interface is reported on each address; local workers stay on loopback.
        let lan = ["tls/10.0.0.5:7000?iface=eth0".to_string()];
        assert_eq!(
            bound_endpoint("tls/127.0.0.1:0", &lan),
            "tls/127.0.0.1:7000"
        );
        assert_eq!(
            bound_endpoint("tcp/127.0.0.1:7447", &locators),
            "tcp/127.0.0.1:7447"
        );
        // Nothing bound on that protocol: the endpoint as given (the workers' error names it).
        assert_eq!(bound_endpoint("tcp/127.0.0.1:0", &[]), "tcp/127.0.0.1:0");
    }
}
