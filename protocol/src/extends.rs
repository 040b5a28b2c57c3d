//! A job file that extends another (`extends = "biped.toml"`): the base's tables with this
//! file's laid over them, flattened to the one text a job is parsed, digested and sent as.

use crate::source::{JobError, Source};
use std::path::Path;
use toml_edit::{DocumentMut, Item, Table};

/// How many files one `extends` chain may name before it is taken for a circle.
const MAX_DEPTH: usize = 8;

/// The job text of the file at `path` with its `extends` chain flattened: `text` itself when it
/// extends nothing. Each base is read relative to the file that names it and flattened first.
/// Over a base, a table merges key by key (recursively); any other value, an inline table or an
/// array of tables (`[[phases]]`, `[[network.actions]]`) included, replaces the base's whole.
pub fn flatten(path: &Path, text: &str) -> Result<String, JobError> {
    flatten_at(path, text, 0)
}

fn flatten_at(path: &Path, text: &str, depth: usize) -> Result<String, JobError> {
    let origin = path.display().to_string();
    let source = Source::new(&origin, text);
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| source.syntax(e.to_string()))?;
    let Some(named) = doc.remove("extends") else {
        return Ok(text.to_string());
    };
    let Some(base_name) = named.as_str() else {
        return Err(source.invalid(
            "extends",
            "`extends` names the job file this one builds on, as a string, e.g. \"biped.toml\"",
        ));
    };
    if depth + 1 >= MAX_DEPTH {
        return Err(source.invalid(
            "extends",
            format!("`extends` chains through more than {MAX_DEPTH} files: a file extends itself?"),
        ));
    }
    let base_path = path.parent().unwrap_or(Path::new("")).join(base_name);
    let base_text = std::fs::read_to_string(&base_path).map_err(|e| {
        source.invalid(
            "extends",
            format!(
                "cannot read `{}`, which it extends: {e}",
                base_path.display()
            ),
        )
    })?;
    let flat = flatten_at(&base_path, &base_text, depth + 1)?;
    let mut base: DocumentMut =
        flat.parse()
            .map_err(|e: toml_edit::TomlError| JobError::Syntax {
                origin: base_path.display().to_string(),
                message: e.to_string(),
            })?;
    overlay(base.as_table_mut(), doc.as_table());
    Ok(base.to_string())
}

/// `over`'s keys written into `base`: tables merge, everything else replaces.
fn overlay(base: &mut Table, over: &Table) {
    for (key, item) in over.iter() {
        match (base.get_mut(key), item) {
            (Some(Item::Table(into)), Item::Table(from)) => overlay(into, from),
            _ => {
                base.insert(key, item.clone());
            }
        }
    }
}
