//! One evaluation: a genome's (or a network's) episode on the job's scene, its measurements
//! and fitness — pure and deterministic in (job, genome, seed).

use crate::cartpole::{failed, CartPoleSim, State};
use crate::executor::{Executor, NetworkError};
use crate::measure::Meters;
use crate::robot::RobotSim;
use crate::trials::{Conditions, Perturbations};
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
pub const SIMULATOR: &str = "rapier3d-0.36.1/f32/enhanced-determinism/gge-physics-6";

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

/// A recorded episode: one row per control step (the state at `time` and the force, or per
/// robot axis the motor's set point and torque bound, then applied), then a last row with the
/// final state (and force 0, or the last set points with a torque bound of 0: nothing is
/// applied after it).
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// `time`, the scene's sensors, then `force` (cart-pole) or per axis `<j>.axis<k>.setpoint`
    /// and `.torque_bound` (robots).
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
    match job.scene() {
        Scene::CartPole(_) => columns.push("force".into()),
        Scene::Robot(r) => columns.extend(r.robot.axes().into_iter().flat_map(|(j, k)| {
            [
                format!("{j}.axis{k}.setpoint"),
                format!("{j}.axis{k}.torque_bound"),
            ]
        })),
        Scene::Channels(_) => {}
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

/// Runs the episode of `network` for at most `max_steps` control steps, under the conditions
/// `seed` draws when the job has `[trials]` (`trials.rs`), recording each step's row into
/// `record`.
fn run(
    job: &Job,
    network: &Network,
    seed: u64,
    max_steps: u32,
    record: Option<&mut Vec<Vec<f64>>>,
) -> Result<Evaluation, EvalError> {
    let scene = job.scene();
    let trial = job.trials().map(|spec| {
        let conditions = Conditions::draw(spec, job, seed);
        let perturbations = Perturbations::new(spec, job, &conditions, seed);
        (conditions, perturbations)
    });
    match scene {
        Scene::CartPole(cp) => run_cart_pole(job, cp, network, seed, max_steps, record, trial),
        Scene::Robot(r) => run_robot(job, r, network, max_steps, record, trial),
        Scene::Channels(_) => Err(EvalError::NoDynamics(scene.kind())),
    }
}

/// A cart-pole episode: up to `max_steps` steps, stopping at the first failed state.
///
/// Measurements: `steps` balanced (steps after which the state has not failed), `time` =
/// steps·dt, `max_steps`, `final_x`/`final_theta` of the last state (the failing one, if it
/// failed; the last finite one, if it blew up), `mean_abs_x`/`mean_abs_theta` over the states
/// after each step taken (the initial state if none was). Under trial conditions the masses
/// are scaled, and the controller reads noisy, delayed sensors and drives a noisy force; the
/// measurements and the recorded rows are the true state and the force applied.
fn run_cart_pole(
    job: &Job,
    cp: &CartPole,
    network: &Network,
    seed: u64,
    max_steps: u32,
    mut record: Option<&mut Vec<Vec<f64>>>,
    trial: Option<(Conditions, Perturbations)>,
) -> Result<Evaluation, EvalError> {
    let scene = job.scene();
    let dt = job.dt();
    let mut executor = Executor::new(network, &scene.sensors(), &scene.channels())?;
    let force_channel = scene
        .channels()
        .iter()
        .position(|(c, _)| *c == "cart.force")
        .expect("cart-pole has cart.force");
    let mut state = initial_state(cp, seed);
    let (mut sim, mut perturbations) = match trial {
        Some((c, p)) => (CartPoleSim::new(&c.cart_pole(cp), dt, state), Some(p)),
        None => (CartPoleSim::new(cp, dt, state), None),
    };
    let (mut balanced, mut taken) = (0u32, 0u32);
    let (mut sum_x, mut sum_theta) = (0.0, 0.0);
    let mut exploded = false;
    let mut down = failed(cp, &state);
    while !down && balanced < max_steps {
        let t = f64::from(taken) * dt;
        let sensors = state.to_array();
        let outputs = match perturbations.as_mut() {
            None => executor.step(t, dt, &sensors),
            Some(p) => {
                executor.step(t, dt, p.sense(&sensors));
                p.actuate(executor.outputs(), executor.driven())
            }
        };
        let force = outputs[force_channel].effort();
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
    let measurements = [
        ("steps", f64::from(balanced)),
        ("time", f64::from(balanced) * dt),
        ("max_steps", f64::from(max_steps)),
        ("final_x", state.x),
        ("final_theta", state.theta),
        ("mean_abs_x", mean_abs_x),
        ("mean_abs_theta", mean_abs_theta),
    ];
    let measurements = measurements.map(|(n, v)| (n.to_string(), v)).to_vec();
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
/// ended it), with a gait the `GAIT_MEASUREMENTS`, and the scene's named ones. Under trial
/// conditions the robot, its ground and its motors are varied, it may be pushed, and the
/// controller reads noisy, delayed sensors and drives noisy commands; the measurements and the
/// recorded rows are the true episode's.
fn run_robot(
    job: &Job,
    scene: &RobotScene,
    network: &Network,
    steps: u32,
    mut record: Option<&mut Vec<Vec<f64>>>,
    trial: Option<(Conditions, Perturbations)>,
) -> Result<Evaluation, EvalError> {
    let names = job.scene().sensors();
    let dt = job.dt();
    let mut executor = Executor::new(network, &names, &job.scene().channels())?;
    let (mut sim, mut perturbations) = robot_sim(scene, dt, trial);
    let mut values = Vec::with_capacity(names.len());
    sim.sensors(&mut values);
    let mut meters = Meters::new(scene, &scene.robot, &names, dt, &values);
    let surroundings = scene.robot.surroundings();
    let stops: Vec<usize> = scene
        .spec
        .stop_on_touch
        .iter()
        .map(|s| surroundings.iter().position(|n| n == s).expect("validated"))
        .collect();
    let (mut taken, mut exploded, mut touched) = (0u32, false, false);
    while taken < steps {
        let t = f64::from(taken) * dt;
        let outputs = match perturbations.as_mut() {
            None => executor.step(t, dt, &values),
            Some(p) => {
                if let Some((body, force)) = p.push(taken) {
                    sim.push(body, force);
                }
                executor.step(t, dt, p.sense(&values));
                p.actuate(executor.outputs(), executor.driven())
            }
        };
        if let Some(rows) = record.as_deref_mut() {
            rows.push([&[t][..], &values].concat());
        }
        let stepped = sim.step(outputs);
        if let Some(row) = record.as_deref_mut().and_then(|rows| rows.last_mut()) {
            row.extend(sim.setpoints());
        }
        if !stepped {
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
        // Nothing is applied after the last state: the last set points, with no torque.
        let off = sim.setpoints().enumerate();
        let off = off.map(|(i, v)| if i % 2 == 0 { v } else { 0.0 });
        let row = [f64::from(taken) * dt]
            .into_iter()
            .chain(values.iter().copied());
        rows.push(row.chain(off).collect());
    }
    let measurements = meters.measurements(&values, taken, dt, touched);
    fitness_of(job, measurements, exploded, taken)
}

/// The robot's world, varied by the trial's conditions if it has any (masses, ground, start
/// angles, motor strength), and the trial's per-step perturbations.
fn robot_sim(
    scene: &RobotScene,
    dt: f64,
    trial: Option<(Conditions, Perturbations)>,
) -> (RobotSim, Option<Perturbations>) {
    let Some((conditions, perturbations)) = trial else {
        return (RobotSim::new(&scene.robot, scene, dt), None);
    };
    let mut sim = RobotSim::new(&conditions.robot(&scene.robot), scene, dt);
    for (i, angle) in conditions.start.iter().enumerate() {
        sim.start_at(i, *angle);
    }
    for (i, scale) in conditions.motor.iter().enumerate() {
        sim.scale_torque(i, *scale);
    }
    (sim, Some(perturbations))
}
