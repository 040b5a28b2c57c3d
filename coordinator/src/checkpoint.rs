//! The coordinator's complete state on disk (`checkpoint.bin`), written atomically during and
//! after every generation, and read back by `--resume`.

use crate::ga::Archipelago;
use crate::output::{write_atomic, OutputError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Bumped whenever [`Checkpoint`] or the file's layout changes (3: phases' `draw` masks; 4: the
/// champion kept by the GA; 5: a checksum; 6: trials, each with its own fitness slot; 7:
/// islands). bincode is not self-describing, so [`Checkpoint::load`] reads this leading number
/// before the rest. The file is `(FORMAT, BLAKE3
/// of the payload, payload)`, the payload the bincode of the [`Checkpoint`], so a damaged file
/// is refused, not misread.
const FORMAT: u32 = 7;
pub const FILE: &str = "checkpoint.bin";

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a checkpoint this build can read: {reason}")]
    Format { path: PathBuf, reason: String },
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    pub format: u32,
    pub run_id: String,
    pub seed: u64,
    /// The job file's text and where it came from: a resumed run needs nothing else.
    pub job_origin: String,
    pub job_source: String,
    /// The files the job names (its robot description).
    pub job_includes: protocol::Includes,
    /// Population, generation, phases (gene masks), RNG, and the fitness of every evaluation of
    /// this generation already finished.
    pub evolution: Archipelago,
    pub exploded: u64,
    pub not_finite: u64,
    /// Rows of `generations.csv` this state accounts for.
    pub rows: u32,
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard()
}

impl Checkpoint {
    pub fn new(
        run_id: String,
        seed: u64,
        job_origin: String,
        job_source: String,
        job_includes: protocol::Includes,
        evolution: Archipelago,
    ) -> Self {
        Checkpoint {
            format: FORMAT,
            run_id,
            seed,
            job_origin,
            job_source,
            job_includes,
            evolution,
            exploded: 0,
            not_finite: 0,
            rows: 0,
        }
    }

    pub fn save(&self, dir: &Path) -> Result<(), OutputError> {
        let path = dir.join(FILE);
        let encode = |e: bincode::error::EncodeError| OutputError::Format {
            path: path.clone(),
            reason: e.to_string(),
        };
        let payload = bincode::serde::encode_to_vec(self, config()).map_err(encode)?;
        let hash: [u8; 32] = blake3::hash(&payload).into();
        let bytes =
            bincode::serde::encode_to_vec((FORMAT, hash, payload), config()).map_err(encode)?;
        write_atomic(&path, &bytes)
    }

    /// The job as this state holds it (its text, origin and the files it names).
    pub fn job(&self) -> Result<protocol::Job, protocol::JobError> {
        protocol::Job::parse_with(
            &self.job_source,
            &self.job_origin,
            self.job_includes.clone(),
        )
    }

    pub fn load(dir: &Path) -> Result<Self, CheckpointError> {
        let path = dir.join(FILE);
        let bytes = std::fs::read(&path).map_err(|source| CheckpointError::Read {
            path: path.clone(),
            source,
        })?;
        let format = |reason: String| CheckpointError::Format {
            path: path.clone(),
            reason,
        };
        // `format` is the first field: read it alone, so an older shape is named, not misread.
        let (written, _): (u32, usize) = bincode::serde::decode_from_slice(&bytes, config())
            .map_err(|e| format(e.to_string()))?;
        if written != FORMAT {
            return Err(format(format!(
                "format {written}, this build reads {FORMAT}; finish the run with the build \
                 that started it"
            )));
        }
        let ((_, hash, payload), _): ((u32, [u8; 32], Vec<u8>), usize) =
            bincode::serde::decode_from_slice(&bytes, config())
                .map_err(|e| format(format!("truncated or damaged ({e})")))?;
        if blake3::hash(&payload) != blake3::Hash::from(hash) {
            return Err(format(
                "damaged: its checksum does not match its contents".to_string(),
            ));
        }
        let (checkpoint, _): (Checkpoint, usize) =
            bincode::serde::decode_from_slice(&payload, config())
                .map_err(|e| format(e.to_string()))?;
        Ok(checkpoint)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_of_another_format_is_named_not_misread() {
        let dir = tempfile::tempdir().unwrap();
        // A format-3 checkpoint: its number, then a shape this build does not have.
        let old = bincode::serde::encode_to_vec((3u32, "run", 7u64), config()).unwrap();
        std::fs::write(dir.path().join(FILE), old).unwrap();
        let e = Checkpoint::load(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains(&format!("format 3, this build reads {FORMAT}"))
                && e.contains("checkpoint.bin"),
            "{e}"
        );
    }
}
