//! The `coordinator gait-plan` command: its options read into a planner, the search run, the
//! planned job written, and with `--compare` set against the template.

use super::check::{self, PhaseRun};
use super::legs::Legs;
use super::numbers::Numbers;
use super::search::{self, Found, SearchOptions};
use super::template::{Template, TemplateError};
use super::{feet_of, load_robot, relative, GaitPlanError, Planner};
use crate::cli::GaitPlanArgs;
use protocol::Job;
use std::path::Path;

/// What the command did: the search's result and where the job went.
pub struct Outcome {
    pub found: Found,
    pub out: std::path::PathBuf,
}

fn positive(what: &'static str, x: f64) -> Result<f64, GaitPlanError> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(GaitPlanError::Positive(what, x))
    }
}

/// `--out`, which only `--list` goes without.
fn out_of(args: &GaitPlanArgs) -> Result<&Path, GaitPlanError> {
    args.out.as_deref().ok_or(GaitPlanError::NoOut)
}

/// The template's text with any `extends` chain flattened.
fn template_text(path: &Path) -> Result<String, GaitPlanError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| GaitPlanError::Read(origin, e))?;
    Ok(protocol::extends::flatten(path, &text)?)
}

/// The planner and the starting numbers (the defaults with `--set` applied) of `args`.
pub fn planner(args: &GaitPlanArgs) -> Result<(Planner, Numbers), GaitPlanError> {
    let out = out_of(args)?;
    let (robot, robot_text) = load_robot(&args.robot)?;
    let template_origin = args.template.display().to_string();
    let text = template_text(&args.template)?;
    // A template that does not parse says so, not that it names no feet.
    toml::from_str::<protocol::job::JobFile>(&text)
        .map_err(|e| TemplateError::Syntax(template_origin.clone(), e.to_string()))?;
    let feet = feet_of(args.feet.as_deref(), Some(&text))?;
    let legs = Legs::find(&robot, [&feet[0], &feet[1]])
        .map_err(|e| GaitPlanError::Legs(args.robot.display().to_string(), e))?;
    let template = Template::read(&template_origin, &text, &robot, &legs)?;
    let mut numbers = Numbers::default();
    for s in &args.set {
        numbers = numbers.with(s)?;
    }
    let dir = out.parent().unwrap_or(Path::new(""));
    let name = args.name.clone().unwrap_or_else(|| {
        let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned());
        stem.unwrap_or_else(|| "gait-plan".to_string())
    });
    let planner = Planner {
        robot_name: relative(dir, &args.robot),
        robot_text,
        name,
        origin: out.display().to_string(),
        width: positive("--init-width", args.init_width)?,
        reach: positive("--feasible-width", args.feasible_width)?,
        robot,
        legs,
        template,
    };
    Ok((planner, numbers))
}

/// The search options of `args`.
pub fn search_options(args: &GaitPlanArgs) -> Result<SearchOptions, GaitPlanError> {
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    Ok(SearchOptions {
        budget: args.budget,
        trials: args.trials,
        width: positive("--perturb", args.perturb)?,
        spread: positive("--spread", args.spread)?,
        seed: args.seed,
        threads: threads.max(1),
        min_steps: args.min_steps,
    })
}

/// Plans, searches (within `--budget`) and writes the job; `log` hears the progress.
pub fn plan(args: &GaitPlanArgs, log: &mut dyn FnMut(String)) -> Result<Outcome, GaitPlanError> {
    let (planner, numbers) = planner(args)?;
    let options = search_options(args)?;
    let found = if options.budget == 0 {
        search::unsearched(&planner, &numbers)?
    } else {
        search::search(&planner, &numbers, &options, log)?
    };
    let out = out_of(args)?;
    let write = |e| GaitPlanError::Write(out.display().to_string(), e);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(write)?;
    }
    std::fs::write(out, &found.best.text).map_err(write)?;
    Ok(Outcome {
        found,
        out: out.to_path_buf(),
    })
}

/// `coordinator gait-plan`: `--list`, or the plan written and summed up (and compared).
pub fn run(args: &GaitPlanArgs, log: &mut dyn FnMut(String)) -> Result<(), GaitPlanError> {
    if args.list {
        let mut numbers = Numbers::default();
        for s in &args.set {
            numbers = numbers.with(s)?;
        }
        log(numbers.describe());
        return Ok(());
    }
    let outcome = plan(args, log)?;
    let f = &outcome.found;
    if f.evaluations == 0 {
        log("the plan of the given numbers, unsearched (--budget 0)".to_string());
    } else {
        log(format!(
            "{} plans, {} episodes; the best: {}",
            f.plans,
            f.evaluations,
            search::line(&f.score)
        ));
    }
    log(format!("its numbers:\n{}", f.best.numbers.describe()));
    log(format!("planned job: {}", outcome.out.display()));
    if args.compare {
        compare(args, &f.best.job, log)?;
    }
    Ok(())
}

/// The planned job against the template: per-gene differences, and both genomes' phases.
fn compare(
    args: &GaitPlanArgs,
    planned: &Job,
    log: &mut dyn FnMut(String),
) -> Result<(), GaitPlanError> {
    let template = Job::load(&args.template)?;
    let d = check::differences(&template, planned);
    log(check::summary(&d));
    for (who, job) in [("planned", planned), ("template", &template)] {
        for r in check::phases(job)? {
            log(format!("{who} genome, {}", PhaseRun::line(&r)));
        }
    }
    Ok(())
}
