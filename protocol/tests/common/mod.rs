//! Helpers the protocol's tests share: files of the repository, and the line a text is on.
#![allow(dead_code)] // each test file uses some of them

use protocol::{Job, Source};
use std::path::{Path, PathBuf};

/// `path` (relative to the repository's root) as a path.
pub fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

/// The text of the repository's file `path`.
pub fn read(path: &str) -> String {
    std::fs::read_to_string(repo(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The repository's job file `path`, loaded.
pub fn load(path: &str) -> Job {
    Job::load(&repo(path)).unwrap_or_else(|e| panic!("{e}"))
}

/// The line of `text` where `needle` first is; it must be there.
pub fn line_of(text: &str, needle: &str) -> usize {
    let at = text
        .find(needle)
        .unwrap_or_else(|| panic!("`{needle}` is not in the text"));
    Source::new("", text).line_at(at)
}

/// The names of a job's genes, in layout order.
pub fn gene_names(job: &Job) -> Vec<&str> {
    job.layout()
        .genes()
        .iter()
        .map(|g| g.name.as_str())
        .collect()
}
