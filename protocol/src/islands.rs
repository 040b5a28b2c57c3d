//! The `[islands]` table: the population evolved as several islands, each its own population and
//! random stream, that send copies of their best to their neighbours every few generations (the
//! island model of ECJ and DEAP), deterministic for a seed. docs/islands.md has the details.
//!
//! ```toml
//! [islands]
//! count = 4              # islands, each of [ga] population individuals
//! migrate_every = 5      # generations between migrations
//! migrants = 2           # best individuals each island sends to each neighbour
//! topology = "ring"      # island i sends to i + 1 (the last to the first); or "full": to every other
//! ```

use serde::{Deserialize, Serialize};

/// At most this many islands.
pub const MAX_ISLANDS: u32 = 1024;

/// Which islands an island sends its migrants to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Topology {
    /// Island i to island i + 1, the last to the first.
    #[default]
    Ring,
    /// Every island to every other.
    Full,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IslandsSpec {
    pub count: u32,
    pub migrate_every: u32,
    pub migrants: u32,
    #[serde(default)]
    pub topology: Topology,
}

impl IslandsSpec {
    /// Islands each island receives migrants from.
    pub fn senders(&self) -> u32 {
        match self.topology {
            Topology::Ring => 1.min(self.count - 1),
            Topology::Full => self.count - 1,
        }
    }

    /// Checks the table against the smallest population of the run; the key at fault and why.
    pub fn validate(&self, smallest_population: usize) -> Result<(), (&'static str, String)> {
        if !(1..=MAX_ISLANDS).contains(&self.count) {
            let m = format!(
                "islands.count must be in 1..={MAX_ISLANDS}, found {}",
                self.count
            );
            return Err(("count", m));
        }
        if self.migrate_every == 0 {
            return Err((
                "migrate_every",
                "islands.migrate_every must be at least 1 generation".into(),
            ));
        }
        let arriving = self.migrants as usize * self.senders() as usize;
        if arriving >= smallest_population {
            let m = format!(
                "islands.migrants: {} migrants from each of {} islands would replace {arriving} of an island's {smallest_population} individuals; fewer than its population must arrive",
                self.migrants,
                self.senders()
            );
            return Err(("migrants", m));
        }
        Ok(())
    }
}
