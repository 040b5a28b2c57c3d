//! The texts a job is read from (the job file and the files it names), their errors, and the one
//! way of finding the line a place in a text is on.

use serde::de::DeserializeOwned;
use std::collections::BTreeMap;

/// Files a job names (robot descriptions): the path as the job writes it, and the file's text.
pub type Includes = BTreeMap<String, String>;

/// Why a job (or a file it names) cannot be used: the text's origin, and where available the line.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("{origin}: cannot read the file: {source}")]
    Read {
        origin: String,
        source: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Syntax { origin: String, message: String },
    #[error("{origin}:{line}: {message}")]
    Invalid {
        origin: String,
        line: usize,
        message: String,
    },
}

/// A text being read and the name errors give it (a path, or `job <digest>`).
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    pub origin: &'a str,
    pub text: &'a str,
}

impl<'a> Source<'a> {
    pub fn new(origin: &'a str, text: &'a str) -> Self {
        Source { origin, text }
    }

    /// The 1-based line that byte `offset` is on (the last line past the end).
    pub fn line_at(&self, offset: usize) -> usize {
        let before = &self.text.as_bytes()[..offset.min(self.text.len())];
        before.iter().filter(|&&b| b == b'\n').count() + 1
    }

    /// The line of the first occurrence of `needle` (1 when absent).
    pub fn line_of(&self, needle: &str) -> usize {
        self.text.find(needle).map_or(1, |at| self.line_at(at))
    }

    /// The line of the first `needle` after the first `section` (the section's line when the
    /// needle is not there; 1 when the section is not).
    pub fn line_in(&self, section: &str, needle: &str) -> usize {
        let Some(start) = self.text.find(section) else {
            return 1;
        };
        let at = self.text[start..].find(needle).map_or(start, |i| start + i);
        self.line_at(at)
    }

    /// An error on the line of byte `offset`.
    pub fn invalid_at(&self, offset: usize, message: impl Into<String>) -> JobError {
        self.invalid_on(self.line_at(offset), message)
    }

    /// An error on the line of the first occurrence of `needle`.
    pub fn invalid(&self, needle: &str, message: impl Into<String>) -> JobError {
        self.invalid_on(self.line_of(needle), message)
    }

    /// An error on line `line`.
    pub fn invalid_on(&self, line: usize, message: impl Into<String>) -> JobError {
        JobError::Invalid {
            origin: self.origin.to_string(),
            line,
            message: message.into(),
        }
    }

    /// An error about the text as a whole (its syntax; toml's message carries the line).
    pub fn syntax(&self, message: impl Into<String>) -> JobError {
        JobError::Syntax {
            origin: self.origin.to_string(),
            message: message.into(),
        }
    }

    /// The text as TOML, deserialised into `T`.
    pub fn toml<T: DeserializeOwned>(&self) -> Result<T, JobError> {
        toml::from_str(self.text).map_err(|e| self.syntax(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_counted_from_one_by_offset_and_by_needle() {
        let s = Source::new("f", "a\nbb\nccc");
        assert_eq!(s.line_at(0), 1);
        assert_eq!(s.line_at(2), 2);
        assert_eq!(s.line_at(5), 3);
        assert_eq!(s.line_at(100), 3, "past the end: the last line");
        assert_eq!(s.line_of("cc"), 3);
        assert_eq!(s.line_of("zz"), 1, "absent: line 1");
        let e = s.invalid("bb", "wrong").to_string();
        assert_eq!(e, "f:2: wrong");
        let t = Source::new("g", "c = 1\n[t]\nb = 2\nc = 3");
        assert_eq!(t.line_in("[t]", "c ="), 4, "the needle after the section");
        assert_eq!(t.line_in("[t]", "z ="), 2, "absent: the section's line");
        assert_eq!(t.line_in("[u]", "c ="), 1, "no section: line 1");
    }
}
