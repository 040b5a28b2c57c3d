//! `coordinator compare`: runs several jobs with the same budget over several seeds, each run as
//! `coordinator --job` runs it, and tabulates their final fitness (`comparison.md`, `comparison.csv`).

use crate::checkpoint::Checkpoint;
use crate::cli::{CliError, CompareArgs, EvalArgs, RunArgs};
use crate::local::{free_loopback_port, LocalWorkers};
use crate::run::{Evaluators, RunError};
use protocol::ga::PopulationSize;
use protocol::{Job, JobError};
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};
use tokio_util::sync::CancellationToken;
use toml::Spanned;
use tracing::{info, instrument};

#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error("{origin}: cannot read the comparison file: {error}")]
    Read {
        origin: String,
        error: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Syntax { origin: String, message: String },
    #[error("{origin}:{line}: {message}")]
    Invalid {
        origin: String,
        line: usize,
        message: String,
    },
    #[error("{origin}:{line}: {error}")]
    Job {
        origin: String,
        line: usize,
        error: JobError,
    },
    #[error(transparent)]
    Cli(#[from] CliError),
    #[error("cannot start local workers from {exe}: {error}")]
    Spawn { exe: PathBuf, error: std::io::Error },
    #[error("job {job}, seed {seed}: {error}")]
    Run {
        job: String,
        seed: u64,
        error: RunError,
    },
    #[error("{path}: {reason}")]
    Results { path: PathBuf, reason: String },
    #[error("{path}: {error}")]
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("interrupted after {done} of {total} runs; the same command continues the comparison")]
    Interrupted { done: usize, total: usize },
}

/// A comparison file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparisonFile {
    pub name: String,
    /// Every job runs once per seed (the seed replaces the job's own).
    pub seeds: Spanned<Vec<u64>>,
    /// The `name` of the job the ratios are against.
    pub baseline: Spanned<String>,
    /// Allow jobs whose population or generation budgets differ.
    #[serde(default)]
    pub allow_different_budgets: bool,
    pub jobs: Vec<JobEntry>,
}

/// One `[[jobs]]` entry.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobEntry {
    /// The job file, relative to the comparison file.
    pub job: Spanned<PathBuf>,
    /// The thesis's final average fitness for this job, where it gives one.
    pub thesis_mean: Option<f64>,
}

impl ComparisonFile {
    /// Problems that do not need the jobs: where (a byte span of the file) and what.
    pub fn validate(&self) -> Result<(), (Range<usize>, String)> {
        let seeds = self.seeds.get_ref();
        if seeds.is_empty() {
            return Err((
                self.seeds.span(),
                "seeds must list at least one seed".into(),
            ));
        }
        if let Some(s) = seeds
            .iter()
            .enumerate()
            .find_map(|(i, s)| seeds[..i].contains(s).then_some(s))
        {
            return Err((self.seeds.span(), format!("seed {s} is listed twice")));
        }
        if self.jobs.is_empty() {
            return Err((
                0..0,
                "a comparison needs at least one [[jobs]] entry".into(),
            ));
        }
        for (i, entry) in self.jobs.iter().enumerate() {
            if self.jobs[..i]
                .iter()
                .any(|e| e.job.get_ref() == entry.job.get_ref())
            {
                return Err((
                    entry.job.span(),
                    format!("job {} is listed twice", entry.job.get_ref().display()),
                ));
            }
            if let Some(t) = entry.thesis_mean.filter(|t| !t.is_finite()) {
                return Err((
                    entry.job.span(),
                    format!("thesis_mean must be a finite number, found {t}"),
                ));
            }
        }
        Ok(())
    }
}

/// A loaded comparison: the file, and its jobs with the budget override applied.
#[derive(Debug, Clone)]
pub struct Comparison {
    pub file: ComparisonFile,
    pub jobs: Vec<Job>,
    /// Index into `jobs` of the baseline.
    pub baseline: usize,
    /// `--generations`, if it replaced the jobs' own budgets.
    pub generations_override: Option<u32>,
}

fn line_at(text: &str, at: usize) -> usize {
    protocol::Source::new("", text).line_at(at)
}

fn population_text(p: &PopulationSize) -> String {
    match p {
        PopulationSize::Fixed(n) => n.to_string(),
        PopulationSize::Shrinking { max, min } => format!("{max} → {min}"),
    }
}

fn budget_text(job: &Job) -> String {
    format!(
        "population {}, {} generations",
        population_text(&job.ga().population),
        job.ga().generations
    )
}

impl Comparison {
    pub fn load(path: &Path, generations: Option<u32>) -> Result<Self, CompareError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| CompareError::Read {
            origin: origin.clone(),
            error,
        })?;
        let base = path.parent().unwrap_or(Path::new(""));
        Self::parse(&text, &origin, base, generations)
    }

    /// Parses and validates a comparison's text and loads its jobs from paths relative to `base`.
    pub fn parse(
        text: &str,
        origin: &str,
        base: &Path,
        generations: Option<u32>,
    ) -> Result<Self, CompareError> {
        let file: ComparisonFile = toml::from_str(text).map_err(|e| CompareError::Syntax {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        let invalid = |span: Range<usize>, message: String| CompareError::Invalid {
            origin: origin.to_string(),
            line: line_at(text, span.start),
            message,
        };
        file.validate().map_err(|(span, m)| invalid(span, m))?;
        let mut jobs: Vec<Job> = Vec::with_capacity(file.jobs.len());
        for entry in &file.jobs {
            let job_error = |error| CompareError::Job {
                origin: origin.to_string(),
                line: line_at(text, entry.job.span().start),
                error,
            };
            let mut job = Job::load(&base.join(entry.job.get_ref())).map_err(job_error)?;
            if let Some(g) = generations {
                job = job.with_generations(g).map_err(job_error)?;
            }
            if let Some(other) = jobs.iter().find(|j| j.name() == job.name()) {
                return Err(invalid(
                    entry.job.span(),
                    format!(
                        "two jobs are named `{}`; their runs would share a directory",
                        other.name()
                    ),
                ));
            }
            let first = jobs.first().unwrap_or(&job);
            let same = first.ga().population == job.ga().population
                && first.ga().generations == job.ga().generations;
            if !same && !file.allow_different_budgets {
                return Err(invalid(
                    entry.job.span(),
                    format!(
                        "job `{}` has {}, job `{}` has {}: a comparison runs every job with the \
                         same budget (or set allow_different_budgets = true)",
                        job.name(),
                        budget_text(&job),
                        first.name(),
                        budget_text(first)
                    ),
                ));
            }
            jobs.push(job);
        }
        let baseline = jobs
            .iter()
            .position(|j| j.name() == file.baseline.get_ref())
            .ok_or_else(|| {
                let names: Vec<&str> = jobs.iter().map(|j| j.name()).collect();
                invalid(
                    file.baseline.span(),
                    format!(
                        "baseline `{}` is not the name of any job; the jobs are named {}",
                        file.baseline.get_ref(),
                        names.join(", ")
                    ),
                )
            })?;
        Ok(Comparison {
            file,
            jobs,
            baseline,
            generations_override: generations,
        })
    }
}

/// One row of `comparison.csv`: one run's result, read from its run directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub job: String,
    pub seed: u64,
    /// Mean fitness of the last generation.
    pub final_mean: f64,
    /// Best fitness of the last generation.
    pub final_best: f64,
    /// Best fitness of the whole run (the champion).
    pub best_ever: f64,
    pub generations: u32,
    pub evaluations: u64,
    /// Wall time of the run (of its last part, if it was continued after an interruption).
    pub wall_s: f64,
}

/// The fields of `summary.toml` the comparison reads.
#[derive(Deserialize)]
struct SummaryFields {
    generations: u32,
    evaluations: u64,
    best_fitness: f64,
    wall_seconds: f64,
}

/// Reads a finished run's result from its `summary.toml` and the last row of `generations.csv`.
pub fn read_run(dir: &Path, job: &str, seed: u64) -> Result<RunResult, CompareError> {
    let results = |path: &Path, reason: String| CompareError::Results {
        path: path.to_path_buf(),
        reason,
    };
    let path = dir.join("summary.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| results(&path, e.to_string()))?;
    let summary: SummaryFields =
        toml::from_str(&text).map_err(|e| results(&path, e.to_string()))?;
    let path = dir.join("generations.csv");
    let rows = crate::output::read_generations(&path).map_err(|e| results(&path, e.to_string()))?;
    let last = rows
        .last()
        .ok_or_else(|| results(&path, "no generation recorded".into()))?;
    Ok(RunResult {
        job: job.to_string(),
        seed,
        final_mean: last.mean,
        final_best: last.best,
        best_ever: summary.best_fitness,
        generations: summary.generations,
        evaluations: summary.evaluations,
        wall_s: summary.wall_seconds,
    })
}

/// What a run directory holds already.
enum Previous {
    /// A finished run of this job, seed and budget.
    Done,
    /// An unfinished one, to continue.
    Unfinished(Box<Checkpoint>),
    /// Nothing usable: run afresh.
    Nothing,
}

fn previous(dir: &Path, job: &Job, seed: u64) -> Previous {
    let Ok(checkpoint) = Checkpoint::load(dir) else {
        return Previous::Nothing;
    };
    let same = checkpoint.seed == seed
        && checkpoint.job_source == job.source()
        && checkpoint.evolution.config() == job.ga();
    match (same, checkpoint.evolution.finished()) {
        (true, true) if dir.join("summary.toml").is_file() => Previous::Done,
        (true, false) => Previous::Unfinished(Box::new(checkpoint)),
        _ => Previous::Nothing,
    }
}

/// Mean and sample standard deviation (none for fewer than two values).
pub fn mean_std(xs: &[f64]) -> (f64, Option<f64>) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let std = (xs.len() >= 2)
        .then(|| (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (mean, std)
}

fn spread(xs: &[f64]) -> String {
    match mean_std(xs) {
        (m, Some(s)) => format!("{m:.1} ± {s:.1}"),
        (m, None) => format!("{m:.1}"),
    }
}

fn ratio(a: f64, b: f64) -> String {
    if b == 0.0 || !(a / b).is_finite() {
        "—".into()
    } else {
        format!("{:.2}", a / b)
    }
}

/// The Markdown report: a paragraph on what was compared and one table row per job.
pub fn table(c: &Comparison, results: &[RunResult]) -> String {
    let column = |job: &str, f: fn(&RunResult) -> f64| -> Vec<f64> {
        results.iter().filter(|r| r.job == job).map(f).collect()
    };
    let baseline = &c.jobs[c.baseline];
    let baseline_mean = mean_std(&column(baseline.name(), |r| r.final_mean)).0;
    let baseline_thesis = c.file.jobs[c.baseline].thesis_mean;
    let seeds: Vec<String> = c.file.seeds.get_ref().iter().map(u64::to_string).collect();
    let budgets: Vec<String> = c.jobs.iter().map(budget_text).collect();
    let budget = if budgets.iter().all(|b| *b == budgets[0]) {
        format!("budget {}", budgets[0])
    } else {
        let each: Vec<String> = c
            .jobs
            .iter()
            .zip(&budgets)
            .map(|(j, b)| format!("`{}` {b}", j.name()))
            .collect();
        format!("budgets differ: {}", each.join("; "))
    };
    let overridden = c.generations_override.map_or(String::new(), |g| {
        format!(" (generations set to {g} by `--generations`, not the jobs' own)")
    });
    let mut md = format!(
        "## {}\n\nSeeds {}; {budget}{overridden}. Fitness is mean ± sample standard deviation \
         over the seeds; ratios are final mean / the final mean of the baseline `{}`; thesis: the \
         dissertation's final average fitness, where it gives one.\n\n",
        c.file.name,
        seeds.join(", "),
        baseline.name()
    );
    md.push_str(
        "| job | seeds | final mean | final best | best ever | ratio | thesis | thesis ratio | wall (s) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (job, entry) in c.jobs.iter().zip(&c.file.jobs) {
        let name = job.name();
        let means = column(name, |r| r.final_mean);
        let (thesis, thesis_ratio) = match (entry.thesis_mean, baseline_thesis) {
            (Some(t), Some(b)) => (t.to_string(), ratio(t, b)),
            (Some(t), None) => (t.to_string(), "—".into()),
            (None, _) => ("—".into(), "—".into()),
        };
        md.push_str(&format!(
            "| {name} | {} | {} | {} | {} | {} | {thesis} | {thesis_ratio} | {:.1} |\n",
            means.len(),
            spread(&means),
            spread(&column(name, |r| r.final_best)),
            spread(&column(name, |r| r.best_ever)),
            ratio(mean_std(&means).0, baseline_mean),
            column(name, |r| r.wall_s).iter().sum::<f64>(),
        ));
    }
    md
}

/// The comparison's outputs.
#[derive(Debug)]
pub struct Report {
    pub out: PathBuf,
    pub markdown: String,
}

fn default_out(file: &Path) -> PathBuf {
    let name = file.file_name().map_or(String::new(), |n| {
        let n = n.to_string_lossy();
        let n = n.strip_suffix(".toml").unwrap_or(&n);
        n.strip_suffix(".compare").unwrap_or(n).to_string()
    });
    PathBuf::from("runs").join(format!("compare-{name}"))
}

fn write_csv(path: &Path, results: &[RunResult]) -> Result<(), CompareError> {
    let write = || -> Result<(), csv::Error> {
        let mut w = csv::Writer::from_path(path)?;
        for r in results {
            w.serialize(r)?;
        }
        w.flush()?;
        Ok(())
    };
    write().map_err(|e| CompareError::Write {
        path: path.to_path_buf(),
        error: std::io::Error::other(e),
    })
}

/// Runs every job of the comparison once per seed, one after another, each through
/// [`crate::run`] into `<out>/<job>/seed-<s>/`; local workers are started once for all runs.
/// Writes `<out>/comparison.md` and `<out>/comparison.csv`.
#[instrument(skip_all, fields(file = %args.file.display()))]
pub async fn compare(
    args: CompareArgs,
    shutdown: CancellationToken,
) -> Result<Report, CompareError> {
    let c = Comparison::load(&args.file, args.generations)?;
    let out = args.out.clone().unwrap_or_else(|| default_out(&args.file));
    let eval = shared_eval(&args.eval)?;
    let seeds = c.file.seeds.get_ref();
    let total = c.jobs.len() * seeds.len();
    let started = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut workers: Option<LocalWorkers> = None;
    let mut results = Vec::with_capacity(total);
    for job in &c.jobs {
        for &seed in seeds {
            let name = job.name().to_string();
            let dir = out.join(&name).join(format!("seed-{seed}"));
            let n = results.len() + 1;
            let resume = match previous(&dir, job, seed) {
                Previous::Done => {
                    println!(
                        "run {n}/{total}: {name} seed {seed} finished already ({})",
                        dir.display()
                    );
                    results.push(read_run(&dir, &name, seed)?);
                    continue;
                }
                Previous::Unfinished(checkpoint) => Some(checkpoint),
                Previous::Nothing => None,
            };
            let run_args = RunArgs {
                job: None,
                resume: None,
                describe: false,
                seed: Some(seed),
                // The comparison has shortened the job already (`--generations`).
                generations: None,
                out: Some(dir.clone()),
                run_id: Some(format!("compare-{started}-{:x}-{n}", std::process::id())),
                eval: eval.clone(),
            };
            let continued = if resume.is_some() { " (continued)" } else { "" };
            let mut config = run_args.into_config(job.clone(), resume)?;
            start_local_once(&mut config.evaluators, &mut workers)?;
            println!(
                "run {n}/{total}: {name} seed {seed}{continued} → {}",
                dir.display()
            );
            let outcome = crate::run(config, shutdown.clone()).await;
            if shutdown.is_cancelled() {
                return Err(CompareError::Interrupted { done: n - 1, total });
            }
            outcome.map_err(|error| CompareError::Run {
                job: name.clone(),
                seed,
                error,
            })?;
            let result = read_run(&dir, &name, seed)?;
            info!(job = %name, seed, final_mean = result.final_mean, best_ever = result.best_ever, wall_s = result.wall_s, "run finished");
            results.push(result);
        }
    }
    drop(workers);
    write_report(out, &c, &results)
}

/// The evaluators of every run: one endpoint for all, so the local workers started for the
/// first run find the next.
fn shared_eval(eval: &EvalArgs) -> Result<EvalArgs, CompareError> {
    let mut eval = eval.clone();
    let bus = &mut eval.bus;
    if !eval.in_process && bus.connect.is_empty() && bus.listen.is_empty() {
        let port = free_loopback_port().map_err(CliError::from)?;
        bus.listen.push(format!("tcp/127.0.0.1:{port}"));
    }
    Ok(eval)
}

/// Starts the comparison's local workers with its first bus run; no run starts its own.
fn start_local_once(
    evaluators: &mut Evaluators,
    workers: &mut Option<LocalWorkers>,
) -> Result<(), CompareError> {
    let Evaluators::Bus {
        local,
        exe,
        endpoint,
        trusted,
        credentials,
        ..
    } = evaluators
    else {
        return Ok(());
    };
    if workers.is_none() && *local > 0 {
        info!(workers = *local, endpoint = %endpoint, "starting local workers for the comparison");
        let spawned = LocalWorkers::spawn(exe, *local, endpoint, credentials.as_deref()).map_err(
            |error| CompareError::Spawn {
                exe: exe.clone(),
                error,
            },
        )?;
        *workers = Some(spawned);
    }
    if let Some(w) = workers {
        trusted.clone_from(&w.ids);
    }
    *local = 0;
    Ok(())
}

/// Writes `comparison.md` and `comparison.csv` into `out`.
fn write_report(
    out: PathBuf,
    c: &Comparison,
    results: &[RunResult],
) -> Result<Report, CompareError> {
    let markdown = table(c, results);
    std::fs::create_dir_all(&out).map_err(|error| CompareError::Write {
        path: out.clone(),
        error,
    })?;
    let md_path = out.join("comparison.md");
    std::fs::write(&md_path, &markdown).map_err(|error| CompareError::Write {
        path: md_path,
        error,
    })?;
    write_csv(&out.join("comparison.csv"), results)?;
    if let Err(e) = crate::report::write_comparison(&out, &c.file.name, &markdown) {
        tracing::warn!("comparison.html not written: {e}");
    }
    Ok(Report { out, markdown })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jobs_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/jobs")
    }

    fn refused(text: &str) -> String {
        Comparison::parse(text, "c.toml", &jobs_dir(), None)
            .expect_err("should be refused")
            .to_string()
    }

    const GOOD: &str = "name = \"short\"\nseeds = [1, 2]\nbaseline = \"pendulum-short\"\n\
        [[jobs]]\njob = \"pendulum-short.toml\"\n[[jobs]]\njob = \"pendulum-short-wide.toml\"\nthesis_mean = 10\n";

    /// A job with another budget than `pendulum-short`'s.
    const PID: &str = "../../scenarios/pendulum-pid.toml";

    #[test]
    fn a_good_file_loads_its_jobs() {
        let c = Comparison::parse(GOOD, "c.toml", &jobs_dir(), Some(3)).unwrap();
        assert_eq!(c.jobs.len(), 2);
        assert_eq!(c.baseline, 0);
        assert!(c.jobs.iter().all(|j| j.ga().generations == 3));
    }

    #[test]
    fn bad_files_are_refused_with_file_and_line() {
        let e = refused(&GOOD.replace("seeds = [1, 2]", "seeds = [1, 2]\nrepeats = 3"));
        assert!(e.starts_with("c.toml: ") && e.contains("repeats"), "{e}");
        let e = refused(&GOOD.replace("[1, 2]", "[1, 1]"));
        assert_eq!(e, "c.toml:2: seed 1 is listed twice");
        let e = refused(&GOOD.replace("baseline = \"pendulum-short\"", "baseline = \"nope\""));
        assert!(e.starts_with("c.toml:3: baseline `nope`"), "{e}");
        let e = refused(&GOOD.replace("pendulum-short-wide.toml", "missing.toml"));
        assert!(
            e.starts_with("c.toml:7: ") && e.contains("missing.toml"),
            "{e}"
        );
        let e = refused(&GOOD.replace("pendulum-short-wide.toml", "pendulum-short.toml"));
        assert!(
            e.starts_with("c.toml:7: job pendulum-short.toml is listed twice"),
            "{e}"
        );
        let e = refused(&GOOD.replace("pendulum-short-wide.toml", PID));
        assert!(
            e.starts_with(
                "c.toml:7: job `pendulum-pid` has population 50, 50 generations, job \
                 `pendulum-short` has population 12, 8 generations"
            ) && e.contains("same budget"),
            "{e}"
        );
    }

    #[test]
    fn different_budgets_only_when_allowed() {
        let text = GOOD.replace("pendulum-short-wide.toml", PID);
        let allowed = format!("allow_different_budgets = true\n{text}");
        Comparison::parse(&allowed, "c.toml", &jobs_dir(), None).unwrap();
    }

    #[test]
    fn every_comparison_file_parses() {
        for dir in ["../scenarios", "../tests/jobs"] {
            let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
            for entry in std::fs::read_dir(dir).unwrap() {
                let path = entry.unwrap().path();
                if path.to_string_lossy().ends_with(".compare.toml") {
                    let text = std::fs::read_to_string(&path).unwrap();
                    let file: ComparisonFile =
                        toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                    file.validate()
                        .unwrap_or_else(|(_, e)| panic!("{}: {e}", path.display()));
                }
            }
        }
    }

    fn result(job: &str, seed: u64, final_mean: f64) -> RunResult {
        RunResult {
            job: job.into(),
            seed,
            final_mean,
            final_best: final_mean + 1.0,
            best_ever: final_mean + 2.0,
            generations: 3,
            evaluations: 36,
            wall_s: 0.5,
        }
    }

    fn row<'a>(md: &'a str, job: &str) -> Vec<&'a str> {
        let line = md
            .lines()
            .find(|l| l.starts_with(&format!("| {job} |")))
            .unwrap_or_else(|| panic!("no row for {job}: {md}"));
        line.split('|').map(str::trim).collect()
    }

    #[test]
    fn ratios_are_final_means_over_the_baselines_and_the_thesis_ratio_needs_both_figures() {
        let c = Comparison::parse(GOOD, "c.toml", &jobs_dir(), None).unwrap();
        let results = [
            result("pendulum-short", 1, 2.0),
            result("pendulum-short", 2, 4.0),
            result("pendulum-short-wide", 1, 6.0),
            result("pendulum-short-wide", 2, 12.0),
        ];
        let md = table(&c, &results);
        // | job | seeds | final mean | final best | best ever | ratio | thesis | thesis ratio | wall |
        let base = row(&md, "pendulum-short");
        assert_eq!(
            &base[2..10],
            [
                "2",
                "3.0 ± 1.4",
                "4.0 ± 1.4",
                "5.0 ± 1.4",
                "1.00",
                "—",
                "—",
                "1.0"
            ]
        );
        let wide = row(&md, "pendulum-short-wide");
        // 9 / 3; the baseline has no thesis figure, so no thesis ratio.
        assert_eq!(
            &wide[2..10],
            [
                "2",
                "9.0 ± 4.2",
                "10.0 ± 4.2",
                "11.0 ± 4.2",
                "3.00",
                "10",
                "—",
                "1.0"
            ]
        );
        // A baseline whose final mean is 0 gives no ratio rather than inf.
        let zero = [
            result("pendulum-short", 1, 0.0),
            result("pendulum-short-wide", 1, 6.0),
        ];
        assert_eq!(row(&table(&c, &zero), "pendulum-short-wide")[6], "—");
    }

    #[test]
    fn mean_and_sample_std() {
        assert_eq!(mean_std(&[3.0]), (3.0, None));
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m, 2.5);
        assert!((s.unwrap() - 1.290_994_448_735_805_6).abs() < 1e-12);
    }
}
