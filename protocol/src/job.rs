//! Job files (`scenarios/*.toml`): the file as written ([`JobFile`]), and the [`Job`] it compiles
//! to — scene, layout, formula and phases checked against each other — with the texts workers
//! receive and the digest that names them.

use crate::extends;
use crate::fitness::{FitnessSpec, Formula};
use crate::ga::GaConfig;
use crate::islands::IslandsSpec;
use crate::layout::{Layout, LayoutError};
use crate::network::Network;
use crate::network_spec::NetworkSpec;
use crate::phase::{self, GenePhase, Phase, PhaseSpec};
use crate::scene::{Scene, SceneSpec};
use crate::source::{Includes, JobError, Source};
use crate::trials::{TrialsSpec, Varies};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

fn default_steps() -> u32 {
    3000
}

/// The `[simulation]` table of a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Step in seconds; the scene's default when absent (1/30 s rigid body, 0.02 s classic).
    #[serde(default)]
    pub dt: Option<f64>,
    /// Episode horizon in steps.
    #[serde(default = "default_steps")]
    pub steps: u32,
    /// Seconds the run's champion is replayed for at the end of a run (`replay.csv` in the run
    /// directory), e.g. longer than it was trained; absent: its phase's episode length.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay_seconds: Option<f64>,
}

/// A job file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// The one seed that drives everything random in a run.
    pub seed: u64,
    pub scene: SceneSpec,
    #[serde(default = "default_simulation")]
    pub simulation: SimulationSpec,
    pub network: NetworkSpec,
    pub fitness: FitnessSpec,
    pub ga: GaConfig,
    /// Evolution in phases (`[[phases]]`, see [`crate::phase`]); none: one phase of the whole
    /// network and the `[fitness]` formula.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phases: Vec<PhaseSpec>,
    /// Randomised trials (`[trials]`, see [`crate::trials`]); none: one noise-free episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trials: Option<TrialsSpec>,
    /// The island model (`[islands]`, see [`crate::islands`]); none: one population.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub islands: Option<IslandsSpec>,
}

fn default_simulation() -> SimulationSpec {
    SimulationSpec {
        dt: None,
        steps: default_steps(),
        replay_seconds: None,
    }
}

/// A loaded, checked job: what its file says, compiled; its texts; its digest. A job is never
/// changed after it is made: [`Job::with_generations`] makes another, with its own digest.
#[derive(Debug, Clone)]
pub struct Job {
    name: String,
    description: String,
    seed: u64,
    scene: Scene,
    simulation: SimulationSpec,
    ga: GaConfig,
    /// `[fitness] worst`.
    worst: f64,
    layout: Layout,
    formula: Formula,
    /// The `[[phases]]`, checked; empty: one phase of the whole network.
    phases: Vec<Phase>,
    /// The `[trials]`, checked.
    trials: Option<TrialsSpec>,
    /// The `[islands]`, checked.
    islands: Option<IslandsSpec>,
    /// The job file's text, as sent to workers.
    source: String,
    /// The files the job names, sent to workers with it.
    includes: Includes,
    /// BLAKE3 of `source` and `includes`, hex: how workers name and cache the job.
    digest: String,
}

impl Job {
    pub fn load(path: &Path) -> Result<Self, JobError> {
        let origin = path.display().to_string();
        let written = std::fs::read_to_string(path).map_err(|source| JobError::Read {
            origin: origin.clone(),
            source,
        })?;
        let text = extends::flatten(path, &written)?;
        // An extending job's lines are those of the flattened text (base and overlay merged).
        let origin = if text == written {
            origin
        } else {
            format!("{origin} (flattened with the file it extends)")
        };
        let mut includes = Includes::new();
        let named = toml::from_str::<JobFile>(&text).ok();
        if let Some(robot) = named.as_ref().and_then(|f| f.scene.robot_file()) {
            let at = path.parent().unwrap_or(Path::new("")).join(robot);
            let body = std::fs::read_to_string(&at).map_err(|source| JobError::Read {
                origin: at.display().to_string(),
                source,
            })?;
            includes.insert(robot.to_string(), body);
        }
        Self::parse_with(&text, &origin, includes)
    }

    /// Parses and checks a job's text that names no other file; `origin` names it in errors
    /// (a path, or `job <digest>`).
    pub fn parse(text: &str, origin: &str) -> Result<Self, JobError> {
        Self::parse_with(text, origin, Includes::new())
    }

    /// Parses and checks a job's text with the files it names (its robot description).
    pub fn parse_with(text: &str, origin: &str, includes: Includes) -> Result<Self, JobError> {
        let source = Source::new(origin, text);
        let file: JobFile = source.toml()?;
        let scene = file.scene.compile(source, &includes)?;
        let ga = file.ga;
        ga.validate().map_err(|m| source.invalid("[ga]", m))?;
        let dt = file.simulation.dt.unwrap_or(scene.default_dt());
        file.simulation
            .validate(dt)
            .map_err(|m| source.invalid("[simulation]", m))?;
        let layout = Layout::new(file.network, &scene.sensors(), &scene.channels())
            .map_err(|e| source.invalid(&layout_error_needle(&e), e.to_string()))?;
        let measurements = scene.measurements();
        let spanned = &file.fitness.formula;
        let formula = Formula::parse(spanned.get_ref(), &measurements)
            .map_err(|e| source.invalid_at(spanned.span().start, e.to_string()))?;
        let phases = phase::compile(&file.phases, &layout, &measurements, ga.generations)
            .map_err(|(at, e)| source.invalid_at(at, e.to_string()))?;
        if let Some(t) = &file.trials {
            check_trials(t, &scene, source)?;
        }
        if let Some(i) = &file.islands {
            let smallest = (0..ga.generations.max(1))
                .map(|g| ga.population.at(g, ga.generations))
                .min()
                .unwrap_or(0);
            i.validate(smallest)
                .map_err(|(key, m)| source.invalid_on(source.line_in("[islands]", key), m))?;
        }
        Ok(Job {
            name: file.name,
            description: file.description,
            seed: file.seed,
            simulation: file.simulation,
            worst: file.fitness.worst,
            digest: Self::digest_of(text, &includes),
            source: text.to_string(),
            includes,
            scene,
            ga,
            layout,
            formula,
            phases,
            trials: file.trials,
            islands: file.islands,
        })
    }

    /// This job with a budget of `generations`: its text with `[ga] generations` rewritten (and,
    /// in a job in phases, every phase's `generations`, in proportion to the written ones, each
    /// at least 1), parsed again. The new job has its own digest.
    pub fn with_generations(&self, generations: u32) -> Result<Job, JobError> {
        let source = Source::new(&self.name, &self.source);
        let mut doc: toml_edit::DocumentMut = self
            .source
            .parse()
            .map_err(|e: toml_edit::TomlError| source.syntax(e.to_string()))?;
        doc["ga"]["generations"] = toml_edit::value(i64::from(generations));
        let written: Vec<u32> = self.phases.iter().map(|p| p.generations).collect();
        if !written.is_empty() {
            let shares = split_budget(&written, generations).ok_or_else(|| {
                source.invalid(
                    "[[phases]]",
                    format!(
                        "a budget of {generations} generations cannot give each of the job's {} phases one",
                        written.len()
                    ),
                )
            })?;
            let tables = doc["phases"]
                .as_array_of_tables_mut()
                .expect("a job with phases has [[phases]] tables");
            for (table, g) in tables.iter_mut().zip(shares) {
                table["generations"] = toml_edit::value(i64::from(g));
            }
        }
        let origin = format!("{} (generations {generations})", self.name);
        Self::parse_with(&doc.to_string(), &origin, self.includes.clone())
    }

    /// BLAKE3, hex, of a job's text and the files it names (of the text alone when it names none).
    pub fn digest_of(text: &str, includes: &Includes) -> String {
        let mut hasher = blake3::Hasher::new();
        hasher.update(text.as_bytes());
        for (name, body) in includes {
            hasher.update(b"\0").update(name.as_bytes());
            hasher.update(b"\0").update(body.as_bytes());
        }
        hasher.finalize().to_hex().to_string()
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn description(&self) -> &str {
        &self.description
    }

    /// The job's own seed (a run may be given another).
    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn simulation(&self) -> &SimulationSpec {
        &self.simulation
    }

    pub fn ga(&self) -> &GaConfig {
        &self.ga
    }

    /// `[fitness] worst`: the fitness of an episode that blew up or whose formula is not finite.
    pub fn worst(&self) -> f64 {
        self.worst
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The `[fitness]` formula (phases may have their own: [`Self::formula_of`]).
    pub fn formula(&self) -> &Formula {
        &self.formula
    }

    /// The `[[phases]]`, checked; empty for a job without phases.
    pub fn phases(&self) -> &[Phase] {
        &self.phases
    }

    /// The `[trials]`, checked; `None` for a job of one noise-free episode per individual.
    pub fn trials(&self) -> Option<&TrialsSpec> {
        self.trials.as_ref()
    }

    /// The `[islands]`, checked; `None` for a job of one population.
    pub fn islands(&self) -> Option<&IslandsSpec> {
        self.islands.as_ref()
    }

    /// Evaluations per individual: `[trials] count`, 1 without trials.
    pub fn trial_count(&self) -> u32 {
        self.trials.as_ref().map_or(1, |t| t.count)
    }

    /// The job file's text, as workers receive it.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The files the job names, as workers receive them.
    pub fn includes(&self) -> &Includes {
        &self.includes
    }

    /// How workers name and cache the job: BLAKE3 of its text and the files it names.
    pub fn digest(&self) -> &str {
        &self.digest
    }

    pub fn dt(&self) -> f64 {
        self.simulation.dt.unwrap_or(self.scene.default_dt())
    }

    /// Whether lower fitness is better (probability reversal, eq. 4.2).
    pub fn minimises(&self) -> bool {
        self.ga.reverse
    }

    /// The phase that generation `generation` (0-based) belongs to: 0 for a job without phases,
    /// the last phase past the end of the run.
    pub fn phase_at(&self, generation: u32) -> usize {
        self.phases
            .iter()
            .rposition(|p| p.start <= generation)
            .unwrap_or(0)
    }

    /// The network `genome` stands for in phase `phase`: decoded, then pruned to the phase's
    /// active nodes. A job without phases has one phase, 0, of the whole network.
    pub fn network(&self, genome: &[f64], phase: usize) -> Result<Network, LayoutError> {
        let count = self.phases.len().max(1);
        if phase >= count {
            return Err(LayoutError::UnknownPhase { phase, count });
        }
        let network = self.layout.decode(genome)?;
        Ok(match self.phases.get(phase) {
            Some(p) => self.layout.prune(network, &p.subnetworks),
            None => network,
        })
    }

    /// The fitness formula of phase `phase`: its own, or the job's `[fitness]` formula.
    pub fn formula_of(&self, phase: usize) -> &Formula {
        self.phases
            .get(phase)
            .and_then(|p| p.formula.as_ref())
            .unwrap_or(&self.formula)
    }

    /// Control steps in `seconds` of simulated time (rounded to the nearest step).
    pub fn steps_in(&self, seconds: f64) -> u32 {
        (seconds / self.dt()).round().max(1.0) as u32
    }

    /// Control steps of the champion's replay at the end of a run in `phase`:
    /// `[simulation] replay_seconds`, or the phase's episode length.
    pub fn replay_steps(&self, phase: usize) -> u32 {
        self.simulation
            .replay_seconds
            .map_or(self.steps_of(phase), |s| self.steps_in(s))
    }

    /// The control steps of an episode in phase `phase`: its own `steps`, or `[simulation] steps`.
    pub fn steps_of(&self, phase: usize) -> u32 {
        self.phases
            .get(phase)
            .and_then(|p| p.steps)
            .unwrap_or(self.simulation.steps)
    }

    /// The phases as the GA sees them ([`crate::phase`]); one [`GenePhase::whole_run`] for a
    /// job without phases.
    pub fn gene_phases(&self) -> Vec<GenePhase> {
        phase::gene_phases(&self.phases, &self.layout, self.ga.generations)
    }

    /// A listing of the phases for `--describe`; empty for a job without phases.
    pub fn describe_phases(&self) -> String {
        let mut out = String::new();
        for (i, (p, g)) in self.phases.iter().zip(self.gene_phases()).enumerate() {
            let count = |mask: &[bool]| mask.iter().filter(|&&b| b).count();
            let active = count(&self.layout.active_genes(&p.subnetworks));
            let _ = writeln!(
                out,
                "phase {}: generations {}-{} ({}), subnetworks [{}], formula `{}`, earlier {:?}, new genes {:?}, steps {}; genes: {active} active, {} evolving, {} frozen and {} drawn afresh at its start",
                p.name,
                p.start,
                p.start + p.generations - 1,
                p.generations,
                p.subnetworks.join(", "),
                self.formula_of(i).text(),
                p.earlier,
                p.new_genes,
                self.steps_of(i),
                count(&g.evolving),
                count(&g.freeze),
                count(&g.draw),
            );
        }
        out
    }
}

/// Checks `[trials]` against the scene: what it can vary, and the bodies a push names.
fn check_trials(trials: &TrialsSpec, scene: &Scene, source: Source) -> Result<(), JobError> {
    let (varies, bodies) = match scene {
        Scene::Robot(r) => {
            let bodies = r.robot.bodies.iter().map(|b| b.name.as_str()).collect();
            (Varies::Robot, bodies)
        }
        Scene::CartPole(_) => (Varies::CartPole, Vec::new()),
        Scene::Channels(_) => (Varies::Nothing, Vec::new()),
    };
    trials
        .validate(varies, &bodies)
        .map_err(|p| source.invalid_on(source.line_in("[trials]", p.key), p.message))
}

/// Shares of a budget of `total` generations over phases written with `written` generations:
/// each at least 1, the rest in proportion to the written ones (the remainder to the earliest
/// phases). `None` when `total` is below the number of phases.
fn split_budget(written: &[u32], total: u32) -> Option<Vec<u32>> {
    let n = written.len() as u64;
    let spare = u64::from(total).checked_sub(n)?;
    let sum: u64 = written.iter().map(|&g| u64::from(g)).sum();
    let mut shares: Vec<u64> = written
        .iter()
        .map(|&g| 1 + spare * u64::from(g) / sum)
        .collect();
    let mut left = u64::from(total) - shares.iter().sum::<u64>();
    for s in shares.iter_mut() {
        if left == 0 {
            break;
        }
        *s += 1;
        left -= 1;
    }
    Some(shares.into_iter().map(|s| s as u32).collect())
}

/// The text a layout error's line is found by: the quoted name it is about, else its section.
fn layout_error_needle(e: &LayoutError) -> String {
    use LayoutError as E;
    match e {
        E::UnknownSensor { sensor, .. } => format!("\"{sensor}\""),
        E::UnknownChannel { channel, .. } => format!("\"{channel}\""),
        E::UnknownNode { name, .. } | E::UnknownSubnetwork { name, .. } => format!("\"{name}\""),
        E::DuplicateNode(n) | E::ReservedName(n) | E::NestingCycle(n) => format!("\"{n}\""),
        E::BadAction { action, .. }
        | E::UnknownTwin { action, .. }
        | E::MirrorOfMirror { action, .. }
        | E::MirrorOfBoxes { action, .. }
        | E::MirrorType { action, .. }
        | E::MirrorSign { action, .. } => format!("\"{action}\""),
        E::BadRestart { restart, .. } => format!("restart = \"{restart}\""),
        E::BadVector { from, .. } => format!("from = \"{from}\""),
        E::BadUnguided(_) => "unguided".into(),
        _ => "[network]".into(),
    }
}

impl SimulationSpec {
    /// Checks the step `dt` (the scene's default when the file gives none), the horizon and the
    /// replay length.
    pub fn validate(&self, dt: f64) -> Result<(), String> {
        if !(dt.is_finite() && dt > 0.0 && dt <= 1.0) {
            return Err(format!("simulation.dt must be in (0, 1] s, found {dt}"));
        }
        if self.steps == 0 {
            return Err("simulation.steps must be at least 1".into());
        }
        match self.replay_seconds {
            Some(s) if !(s.is_finite() && s >= dt) => Err(format!(
                "simulation.replay_seconds must be at least one step ({dt} s), found {s}"
            )),
            _ => Ok(()),
        }
    }
}
