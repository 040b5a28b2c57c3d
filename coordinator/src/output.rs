//! The run directory: `generations.csv`, `best.toml`, `summary.toml`, and the per-generation line.

use crate::ga::Champion;
use crate::ga::GenerationStats;
use protocol::{Job, Network};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The header of `generations.csv`: the fields of [`GenerationStats`].
pub const CSV_HEADER: [&str; 6] = ["generation", "evaluations", "best", "mean", "min", "std"];

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: PathBuf, reason: String },
}

fn csv_error(path: &Path, e: csv::Error) -> OutputError {
    OutputError::Format {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The best individual of a run, as `best.toml` holds it: enough to replay it exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Best {
    pub job: String,
    /// Digest of the job text it was evolved on.
    pub digest: String,
    /// The job's phase its fitness was measured in (0 without phases); `network` is that
    /// phase's network, and replay uses it.
    #[serde(default)]
    pub phase: u32,
    pub generation: u32,
    pub index: usize,
    /// The evaluation seed its fitness was measured with (with trials: its first trial's).
    pub seed: u64,
    pub fitness: f64,
    /// With `[trials]`: each trial's fitness (their reduction is `fitness`) and seed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trials: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trial_seeds: Vec<u64>,
    /// Every evolved gene, in layout order (the exact values).
    pub genome: Vec<f64>,
    /// The same genes by name, for reading.
    pub genes: toml::Table,
    /// The trigger network the genome stands for.
    pub network: Network,
}

impl Best {
    pub fn new(job: &Job, champion: &Champion) -> Self {
        let Champion {
            phase,
            generation,
            index,
            seed,
            fitness,
            ref trials,
            ref trial_seeds,
            ref genome,
        } = *champion;
        let genome = genome.clone();
        let genes = job
            .layout()
            .genes()
            .iter()
            .zip(&genome)
            .map(|(g, v)| (g.name.clone(), toml::Value::Float(g.kind.decode(*v))))
            .collect();
        let network = job
            .network(&genome, phase as usize)
            .expect("a genome the GA made fits its layout and phases");
        Best {
            job: job.name().to_string(),
            digest: job.digest().to_string(),
            phase,
            generation,
            index,
            seed,
            fitness,
            trials: trials.clone(),
            trial_seeds: trial_seeds.clone(),
            genome,
            genes,
            network,
        }
    }

    pub fn load(path: &Path) -> Result<Self, OutputError> {
        let text = std::fs::read_to_string(path).map_err(io(path))?;
        toml::from_str(&text).map_err(|e| OutputError::Format {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })
    }
}

/// Writes a file atomically: a reader sees the old or the new content, never half of one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// The rows of a `generations.csv`, read with the header it must have.
pub fn read_generations(path: &Path) -> Result<Vec<GenerationStats>, OutputError> {
    let format = |reason: String| OutputError::Format {
        path: path.to_path_buf(),
        reason,
    };
    let mut reader = csv::Reader::from_path(path).map_err(|e| format(e.to_string()))?;
    let header = reader.headers().map_err(|e| format(e.to_string()))?;
    if header.iter().ne(CSV_HEADER) {
        return Err(format(format!(
            "the header is not {}",
            CSV_HEADER.join(",")
        )));
    }
    reader
        .deserialize()
        .collect::<Result<_, _>>()
        .map_err(|e| format(e.to_string()))
}

/// `generations.csv`'s writer: its header, then one row per generation.
fn csv_writer<W: std::io::Write>(w: W) -> Result<csv::Writer<W>, csv::Error> {
    let mut csv = csv::WriterBuilder::new().has_headers(false).from_writer(w);
    csv.write_record(CSV_HEADER)?;
    Ok(csv)
}

/// An open run directory.
pub struct RunDir {
    pub path: PathBuf,
    csv: csv::Writer<std::fs::File>,
}

impl RunDir {
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        std::fs::create_dir_all(path).map_err(io(path))?;
        let csv_path = path.join("generations.csv");
        let file = std::fs::File::create(&csv_path).map_err(io(&csv_path))?;
        let mut csv = csv_writer(file).map_err(|e| csv_error(&csv_path, e))?;
        // The header on disk at once: a run killed in its first generation leaves a valid file.
        csv.flush().map_err(io(&csv_path))?;
        Ok(Self {
            path: path.to_path_buf(),
            csv,
        })
    }

    /// Reopens a run directory, keeping the header and the first `rows` rows of `generations.csv`
    /// (a row written after the last checkpoint is dropped: its generation runs again).
    pub fn resume(path: &Path, rows: u32) -> Result<Self, OutputError> {
        let csv_path = path.join("generations.csv");
        // Killed in its first generation, a run of an older build may have left no header.
        let mut kept = match rows {
            0 => Vec::new(),
            _ => read_generations(&csv_path)?,
        };
        if kept.len() < rows as usize {
            return Err(OutputError::Format {
                path: csv_path,
                reason: format!("expected at least {rows} rows to resume from"),
            });
        }
        kept.truncate(rows as usize);
        let mut text = csv_writer(Vec::new()).map_err(|e| csv_error(&csv_path, e))?;
        for row in &kept {
            text.serialize(row).map_err(|e| csv_error(&csv_path, e))?;
        }
        let text = text
            .into_inner()
            .map_err(|e| csv_error(&csv_path, e.into_error().into()))?;
        write_atomic(&csv_path, &text)?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&csv_path)
            .map_err(io(&csv_path))?;
        Ok(Self {
            path: path.to_path_buf(),
            csv: csv::WriterBuilder::new()
                .has_headers(false)
                .from_writer(file),
        })
    }

    pub fn record(&mut self, s: &GenerationStats) -> Result<(), OutputError> {
        let path = self.path.join("generations.csv");
        self.csv.serialize(s).map_err(|e| csv_error(&path, e))?;
        self.csv.flush().map_err(io(&path))
    }

    pub fn write_best(&self, best: &Best) -> Result<(), OutputError> {
        let path = self.path.join("best.toml");
        let text = toml::to_string(best).map_err(|e| OutputError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let header = format!(
            "# Best individual of job `{}`, generation {}, fitness {}\n",
            best.job, best.generation, best.fitness
        );
        write_atomic(&path, (header + &text).as_bytes())?;
        // The same network as a Graphviz drawing (Fig. 4.14 / 5.16): `dot -Tpng best.dot`.
        write_atomic(
            &self.path.join("best.dot"),
            protocol::dot::to_dot(&best.network).as_bytes(),
        )
    }

    /// `fitness.svg`: best, mean and min fitness per generation, from `generations.csv`.
    pub fn write_plot(&self, title: &str) -> Result<(), OutputError> {
        let rows = read_generations(&self.path.join("generations.csv"))?;
        let path = self.path.join("fitness.svg");
        let svg =
            crate::plot::fitness_svg(title, &crate::plot::points_of(&rows)).map_err(|reason| {
                OutputError::Format {
                    path: path.clone(),
                    reason,
                }
            })?;
        write_atomic(&path, svg.as_bytes())
    }

    pub fn write_summary<T: Serialize>(&self, summary: &T) -> Result<(), OutputError> {
        let path = self.path.join("summary.toml");
        let text = toml::to_string(summary).map_err(|e| OutputError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        write_atomic(&path, text.as_bytes())
    }
}

/// The line printed per generation.
pub fn generation_line(
    s: &GenerationStats,
    evals_per_s: f64,
    workers: usize,
    exploded: u64,
    not_finite: u64,
) -> String {
    let mut line = format!(
        "gen {}  best {:.4}  mean {:.4}  min {:.4}  std {:.4}  evals/s {:.1}  workers {}",
        s.generation, s.best, s.mean, s.min, s.std, evals_per_s, workers
    );
    if exploded > 0 {
        line.push_str(&format!("  exploded {exploded}"));
    }
    if not_finite > 0 {
        line.push_str(&format!("  non-finite fitness {not_finite}"));
    }
    line
}
