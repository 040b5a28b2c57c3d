//! One evaluation: a genome's (or a network's) episode on the job's scene, its measurements
//! and fitness — pure and deterministic in (job, genome, seed).

use crate::cartpole::{failed, CartPoleSim, State};
use crate::executor::{Executor, NetworkError};
use crate::measure::Meters;
use crate::robot::RobotSim;
use protocol::message::Evaluation;
use protocol::scene::{CartPole, RobotScene, Scene};
use protocol::{FormulaError, Job, LayoutError, Network};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The physics build: fitness differs between builds, so a run never mixes them. Kept in step
/// with `Cargo.lock` by a test.
/// The last part is our own physics revision: bump it with every change that alters an episode
/// (scene building, motors, solver settings, the executor's rules), so workers of two builds
/// never mix in one run.
pub const SIMULATOR: &str = "rapier3d-0.36.1/f32/enhanced-determinism/gge-physics-5";

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EvalError {
    #[error("bad genome: {0}")]
    Genome(#[from] LayoutError),
    #[error("bad network: {0}")]
    Network(#[from] NetworkError),
    #[error(transparent)]
    Formula(#[from] FormulaError),
    #[error("scene kind `{0}` has no dynamics: it only names channels for validating layouts, a worker cannot evaluate it")]
    NoDynamics(&'static str),
}

/// A recorded episode: one row per control step (the state at `time` and the force then
/// applied), then a last row with the final state and force 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// `time`, the scene's sensors, `force`.
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
    pub evaluation: Evaluation,
}

/// Evaluates `genome` in phase `phase` of `job` (0 for a job without phases) with the
/// evaluation seed `seed`: the phase's pruned network ([`Job::network`]), an episode of the
/// phase's steps ([`Job::steps_of`]), scored with the phase's formula.
pub fn evaluate(
    job: &Job,
    genome: &[f64],
    seed: u64,
    phase: usize,
) -> Result<Evaluation, EvalError> {
    let network = job.network(genome, phase)?;
    rescore(
        job,
        phase,
        run(job, &network, seed, job.steps_of(phase), None)?,
    )
}

/// The episode of `network` in phase `phase` for `steps` control steps, recorded step by step
/// and scored with the phase's formula. For the phase's network ([`Job::network`]) and steps
/// ([`Job::steps_of`]) it is the episode [`evaluate`] scores; more steps watch a walk go on
/// past the evaluated episode (for a cart-pole, up to the balancing limit); 0 gives the start
/// state alone.
pub fn record(
    job: &Job,
    network: &Network,
    seed: u64,
    phase: usize,
    steps: u32,
) -> Result<Episode, EvalError> {
    let mut rows = Vec::new();
    let evaluation = run(job, network, seed, steps, Some(&mut rows))?;
    let mut columns = vec!["time".to_string()];
    columns.extend(job.scene().sensors().iter().map(|s| s.to_string()));
    if let Scene::CartPole(_) = job.scene() {
        columns.push("force".into());
    }
    Ok(Episode {
        columns,
        rows,
        evaluation: rescore(job, phase, evaluation)?,
    })
}

/// An episode scored with the `[fitness]` formula, scored again with the phase's own formula if
/// it has one (same rules: an explosion or a non-finite value gives the job's worst fitness).
fn rescore(job: &Job, phase: usize, e: Evaluation) -> Result<Evaluation, EvalError> {
    let Some(formula) = job.phases().get(phase).and_then(|p| p.formula.as_ref()) else {
        return Ok(e);
    };
    let fitness = formula.eval(&e.measurements)?;
    let not_finite = !e.exploded && !fitness.is_finite();
    Ok(Evaluation {
        fitness: if e.exploded || not_finite {
            job.worst()
        } else {
            fitness
        },
        not_finite,
        ..e
    })
}

/// The scene's initial state plus uniform noise in ±initial_noise on each variable, drawn in
/// the order x, ẋ, θ, θ̇ from ChaCha8 seeded with `seed`.
pub fn initial_state(scene: &CartPole, seed: u64) -> State {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = scene.initial_noise;
    State::from_array(scene.initial.map(|v| {
        if noise > 0.0 {
            v + rng.random_range(-noise..=noise)
        } else {
            v
        }
    }))
}

/// Runs the episode: up to `max_steps` steps, stopping at the first failed state.
///
/// Measurements: `steps` balanced (steps after which the state has not failed), `time` =
/// steps·dt, `max_steps`, `final_x`/`final_theta` of the last state (the failing one, if it
/// failed; the last finite one, if it blew up), `mean_abs_x`/`mean_abs_theta` over the states
/// after each step taken (the initial state if none was).
fn run(
    job: &Job,
    network: &Network,
    seed: u64,
    max_steps: u32,
    mut record: Option<&mut Vec<Vec<f64>>>,
) -> Result<Evaluation, EvalError> {
    let scene = job.scene();
    let cp = match scene {
        Scene::CartPole(cp) => cp,
        Scene::Robot(r) => return run_robot(job, r, network, max_steps, record),
        Scene::Channels(_) => return Err(EvalError::NoDynamics(scene.kind())),
    };
    let dt = job.dt();
    let mut executor = Executor::new(network, &scene.sensors(), &scene.channels())?;
    let force_channel = scene
        .channels()
        .iter()
        .position(|(c, _)| *c == "cart.force")
        .expect("cart-pole has cart.force");

    let mut state = initial_state(cp, seed);
    let mut sim = CartPoleSim::new(cp, dt, state);
    let (mut balanced, mut taken) = (0u32, 0u32);
    let (mut sum_x, mut sum_theta) = (0.0, 0.0);
    let mut exploded = false;
    let mut down = failed(cp, &state);
    while !down && balanced < max_steps {
        let t = f64::from(taken) * dt;
        let sensors = state.to_array();
        let force = executor.step(t, dt, &sensors)[force_channel].effort();
        if let Some(rows) = record.as_deref_mut() {
            rows.push([&[t][..], &sensors, &[force]].concat());
        }
        let Some(next) = sim.step(force) else {
            exploded = true;
            break;
        };
        state = next;
        taken += 1;
        sum_x += state.x.abs();
        sum_theta += state.theta.abs();
        down = failed(cp, &state);
        if !down {
            balanced += 1;
        }
    }
    if let Some(rows) = record {
        rows.push([&[f64::from(taken) * dt][..], &state.to_array(), &[0.0]].concat());
    }
    let (mean_abs_x, mean_abs_theta) = if taken == 0 {
        (state.x.abs(), state.theta.abs())
    } else {
        (sum_x / f64::from(taken), sum_theta / f64::from(taken))
    };
    let measurements: Vec<(String, f64)> = [
        ("steps", f64::from(balanced)),
        ("time", f64::from(balanced) * dt),
        ("max_steps", f64::from(max_steps)),
        ("final_x", state.x),
        ("final_theta", state.theta),
        ("mean_abs_x", mean_abs_x),
        ("mean_abs_theta", mean_abs_theta),
    ]
    .into_iter()
    .map(|(n, v)| (n.to_string(), v))
    .collect();
    fitness_of(job, measurements, exploded, taken)
}

/// The evaluation of an episode's measurements: the formula's value, or the job's worst when
/// the simulation blew up or the formula is not finite.
fn fitness_of(
    job: &Job,
    measurements: Vec<(String, f64)>,
    exploded: bool,
    taken: u32,
) -> Result<Evaluation, EvalError> {
    let fitness = job.formula().eval(&measurements)?;
    let not_finite = !exploded && !fitness.is_finite();
    let fitness = if exploded || not_finite {
        job.worst()
    } else {
        fitness
    };
    Ok(Evaluation {
        fitness,
        measurements,
        exploded,
        not_finite,
        steps: taken,
    })
}

/// A robot episode: `steps` control steps, or fewer when the robot falls with `fall.stop`,
/// touches one of `stop_on_touch`, or the simulation blows up.
///
/// Measurements (`measure.rs`): `time` and `steps` simulated, `fallen` (0/1), `fall_time` (s
/// until the fall; the episode's length if none), `touched` (1 if a `stop_on_touch` contact
/// ended it), with a gait `distance`, `drift` and `footsteps`, and the scene's named ones. The
/// evaluation seed is not used: robot episodes have no noise yet.
fn run_robot(
    job: &Job,
    scene: &RobotScene,
    network: &Network,
    steps: u32,
    mut record: Option<&mut Vec<Vec<f64>>>,
) -> Result<Evaluation, EvalError> {
    let model = &scene.robot;
    let names = job.scene().sensors();
    let dt = job.dt();
    let mut executor = Executor::new(network, &names, &job.scene().channels())?;
    let mut sim = RobotSim::new(model, scene, dt);
    let mut values = Vec::with_capacity(names.len());
    sim.sensors(&mut values);
    let mut meters = Meters::new(scene, model, &names, dt, &values);
    let surroundings = model.surroundings();
    let stops: Vec<usize> = scene
        .spec
        .stop_on_touch
        .iter()
        .map(|s| surroundings.iter().position(|n| n == s).expect("validated"))
        .collect();
    let (mut taken, mut exploded, mut touched) = (0u32, false, false);
    while taken < steps {
        let t = f64::from(taken) * dt;
        let outputs = executor.step(t, dt, &values);
        if let Some(rows) = record.as_deref_mut() {
            rows.push([&[t][..], &values].concat());
        }
        if !sim.step(outputs) {
            exploded = true;
            break;
        }
        taken += 1;
        sim.sensors(&mut values);
        if meters.update(taken, &values) {
            break;
        }
        if stops.iter().any(|s| sim.touched(*s)) {
            touched = true;
            break;
        }
    }
    if let Some(rows) = record {
        rows.push([&[f64::from(taken) * dt][..], &values].concat());
    }
    let measurements = meters.measurements(&values, taken, dt, touched);
    fitness_of(job, measurements, exploded, taken)
}
