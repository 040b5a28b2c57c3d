//! `coordinator`: parse arguments, set up tracing, and run the job (or compare jobs, replay, or serve as a worker).

use anyhow::Context;
use clap::Parser;
use coordinator::cli::{Cli, Command, ReplayArgs};
use tokio_util::sync::CancellationToken;
use worker::cli::{cancel_on_signal, init_tracing};

#[tokio::main]
async fn main() -> std::process::ExitCode {
    init_tracing();
    match run(Cli::parse()).await {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    let shutdown = CancellationToken::new();
    cancel_on_signal(shutdown.clone());
    match cli.command {
        Some(Command::Worker(args)) => {
            worker::cli::serve_retrying(args.into_config()?, shutdown).await?
        }
        Some(Command::Compare(args)) => {
            let report = coordinator::compare::compare(args, shutdown).await?;
            println!(
                "\n{}\ncomparison: {}",
                report.markdown,
                report.out.display()
            );
        }
        Some(Command::Bench(args)) => {
            println!("{}", coordinator::bench::bench(args, shutdown).await?);
        }
        Some(Command::Replay(args)) => replay(args)?,
        Some(Command::Scale(args)) => coordinator::scale::run(&args)?,
        Some(Command::Report(args)) => {
            for page in coordinator::rewrite_report::rewrite_report(&args.dir)? {
                println!("wrote {}", page.display());
            }
        }
        Some(Command::ExportMjcf(args)) => {
            let out = coordinator::export_mjcf::run(&args)?;
            println!("wrote {}", out.display());
        }
        Some(Command::Router(args)) => coordinator::router::serve(args, shutdown).await?,
        Some(Command::GaitPlan(args)) => {
            coordinator::gait_plan::command::run(&args, &mut |line| println!("{line}"))?
        }
        None => {
            let (job, resume) = cli.run.load_job()?;
            if cli.run.describe {
                println!("job {} ({})", job.name(), job.digest());
                println!("{}", job.layout().describe());
                print!("{}", job.describe_phases());
                return Ok(());
            }
            let config = cli.run.into_config(job, resume)?;
            println!("run directory: {}", config.run_dir.display());
            let summary = coordinator::run(config, shutdown).await?;
            println!(
                "done: {} generations, {} evaluations in {:.1} s ({:.1} evals/s), best fitness {}",
                summary.generations,
                summary.evaluations,
                summary.wall_seconds,
                summary.evaluations_per_second,
                summary.best_fitness
            );
        }
    }
    Ok(())
}

/// `coordinator replay`: the champion's episode as CSV (and pictures), or with `--trials N` its
/// held-out trials.
fn replay(args: ReplayArgs) -> anyhow::Result<()> {
    let job = protocol::Job::load(&args.job)?;
    let steps = args.steps.or(args.seconds.map(|s| job.steps_in(s)));
    if let Some(n) = args.trials {
        let best_path = args
            .best
            .context("--trials replays a champion: give --best")?;
        let out = args
            .out
            .unwrap_or_else(|| best_path.with_file_name("trials.csv"));
        if job.trials().is_none() {
            eprintln!(
                "note: {} has no [trials]: its held-out trials vary only what its scene's seed varies",
                job.name()
            );
        }
        let best = coordinator::output::Best::load(&best_path)?;
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let trials = coordinator::held_out::replay_held_out(&job, &best, n, steps, threads)?;
        coordinator::held_out::write_csv(&job, &out, &trials)?;
        println!("{n} held-out trials: {}", out.display());
        println!("{}", coordinator::held_out::summary_line(&job, &trials));
        return Ok(());
    }
    let out = match (&args.out, &args.best) {
        (Some(out), _) => out.clone(),
        (None, Some(best)) => best.with_file_name("replay.csv"),
        (None, None) => unreachable!("clap requires --best or --out"),
    };
    let r = match &args.best {
        Some(best) => coordinator::replay::replay_to_csv(&job, best, &out, steps)?,
        None => coordinator::replay::replay_without_genes(&job, &out, steps)?,
    };
    println!(
        "replayed {} steps, fitness {}: {}",
        r.evaluation.steps,
        r.evaluation.fitness,
        out.display()
    );
    if let Some(line) = coordinator::replay::walk_line(&job, &r.evaluation) {
        println!("{line}");
    }
    for line in coordinator::render::write_pictures(&job, &r.episode, &args.pictures)? {
        println!("{line}");
    }
    Ok(())
}
