//! `coordinator report DIR`: (re)writes `report.html` for an existing run directory, its job
//! read from the directory's checkpoint, or `comparison.html` and every run's report for a
//! comparison directory.

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::report::{write_comparison, write_run_report, ReportError};
use std::path::{Path, PathBuf};

/// `coordinator report`: a run's or a comparison's report, written again.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// A run directory (with `checkpoint.bin` and `best.toml`) or a comparison directory
    /// (with `comparison.md`).
    pub dir: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum RewriteError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Job(#[from] protocol::JobError),
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error("{0}: neither a run directory (checkpoint.bin) nor a comparison (comparison.md)")]
    NotARun(PathBuf),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Writes the report of the run or comparison in `dir`; the pages written.
pub fn rewrite_report(dir: &Path) -> Result<Vec<PathBuf>, RewriteError> {
    if dir.join("checkpoint.bin").is_file() {
        return Ok(vec![run_report(dir)?]);
    }
    let md = dir.join("comparison.md");
    if !md.is_file() {
        return Err(RewriteError::NotARun(dir.to_path_buf()));
    }
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RewriteError::Io { path, source }
    };
    let mut written = Vec::new();
    // A comparison's runs are `<job>/seed-<n>/`.
    let mut runs = Vec::new();
    for job in std::fs::read_dir(dir).map_err(io(dir))?.flatten() {
        let Ok(seeds) = std::fs::read_dir(job.path()) else {
            continue;
        };
        let seeds = seeds.flatten().map(|e| e.path());
        runs.extend(
            seeds.filter(|p| p.join("checkpoint.bin").is_file() && p.join("best.toml").is_file()),
        );
    }
    runs.sort();
    for run in runs {
        written.push(run_report(&run)?);
    }
    let markdown = std::fs::read_to_string(&md).map_err(io(&md))?;
    // The comparison's name is its table's heading.
    let name = markdown
        .lines()
        .find_map(|l| l.strip_prefix("## "))
        .unwrap_or("comparison")
        .to_string();
    written.push(write_comparison(dir, &name, &markdown)?);
    Ok(written)
}

/// The report of the run in `dir`, its job as the checkpoint holds it.
fn run_report(dir: &Path) -> Result<PathBuf, RewriteError> {
    let job = Checkpoint::load(dir)?.job()?;
    Ok(write_run_report(&job, dir)?)
}
