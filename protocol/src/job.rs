//! Job files (`scenarios/*.toml`): their schema, loading with file/line errors, validation, digest.

use crate::fitness::{FitnessSpec, Formula};
use crate::layout::{Layout, NetworkSpec};
use crate::phase::{Phase, PhaseSpec};
use crate::robot::Robot;
use crate::scene::{RobotScene, Scene};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Files a job names (robot descriptions): the path as the job writes it, and the file's text.
pub type Includes = BTreeMap<String, String>;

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

/// A probability in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct Probability(pub f64);

impl TryFrom<f64> for Probability {
    type Error = String;
    fn try_from(p: f64) -> Result<Self, String> {
        if (0.0..=1.0).contains(&p) {
            Ok(Probability(p))
        } else {
            Err(format!("expected a probability in [0, 1], found {p}"))
        }
    }
}

impl From<Probability> for f64 {
    fn from(p: Probability) -> f64 {
        p.0
    }
}

/// Population size: a number, or `{ max = 200, min = 50 }` shrinking linearly over the generations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PopulationSize {
    Fixed(usize),
    Shrinking { max: usize, min: usize },
}

impl PopulationSize {
    /// The population size in generation `g` (0-based) of `generations`.
    pub fn at(&self, g: u32, generations: u32) -> usize {
        match *self {
            PopulationSize::Fixed(n) => n,
            PopulationSize::Shrinking { max, min } => {
                if generations <= 1 {
                    return max;
                }
                let frac = f64::from(g.min(generations - 1)) / f64::from(generations - 1);
                (max as f64 - frac * (max - min) as f64).round() as usize
            }
        }
    }

    pub fn max(&self) -> usize {
        match *self {
            PopulationSize::Fixed(n) => n,
            PopulationSize::Shrinking { max, .. } => max,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Selection {
    /// Fitness-proportionate roulette wheel, eq. 4.1 (the thesis's choice).
    #[default]
    Roulette,
    /// k-way tournament (`tournament_size`).
    Tournament,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Initialisation {
    /// Uniform in each gene's initialisation interval.
    #[default]
    Uniform,
    /// Uniform, but each new individual at least `min_distance` (normalised) from those placed (§2.3.1).
    NonClustering,
}

fn default_b() -> f64 {
    5.0
}
fn default_tournament() -> usize {
    2
}
fn default_min_distance() -> f64 {
    0.1
}

/// BLX-α crossover, applied to a pair with probability `p`; α decreases linearly from `alpha_max`
/// to `alpha_min` (§4.2.3). `alpha = a` sets both.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawCrossover")]
pub struct Crossover {
    pub p: f64,
    pub alpha_max: f64,
    pub alpha_min: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCrossover {
    p: Probability,
    alpha: Option<f64>,
    alpha_max: Option<f64>,
    alpha_min: Option<f64>,
}

impl TryFrom<RawCrossover> for Crossover {
    type Error = String;
    fn try_from(r: RawCrossover) -> Result<Self, String> {
        let (alpha_max, alpha_min) = match (r.alpha, r.alpha_max, r.alpha_min) {
            (Some(a), None, None) => (a, a),
            (None, Some(max), Some(min)) => (max, min),
            _ => return Err("give either `alpha`, or both `alpha_max` and `alpha_min`".into()),
        };
        if !(alpha_min >= 0.0 && alpha_max >= alpha_min && alpha_max.is_finite()) {
            return Err(format!("expected 0 <= alpha_min <= alpha_max, found alpha_min {alpha_min}, alpha_max {alpha_max}"));
        }
        Ok(Crossover {
            p: r.p.0,
            alpha_max,
            alpha_min,
        })
    }
}

/// Non-uniform mutation (§4.2.4) per gene with probability `p`; `b` shapes how fast the step shrinks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mutation {
    pub p: Probability,
    #[serde(default = "default_b")]
    pub b: f64,
}

/// The `[ga]` table of a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaConfig {
    pub population: PopulationSize,
    /// The generation budget g_max.
    pub generations: u32,
    #[serde(default)]
    pub selection: Selection,
    #[serde(default = "default_tournament")]
    pub tournament_size: usize,
    /// Probability reversal, eq. 4.2, for fitness that is a distance to minimise.
    #[serde(default)]
    pub reverse: bool,
    /// The best `elitism` individuals pass unchanged to the next generation (thesis: 0).
    #[serde(default)]
    pub elitism: usize,
    #[serde(default)]
    pub init: Initialisation,
    #[serde(default = "default_min_distance")]
    pub min_distance: f64,
    pub crossover: Crossover,
    pub mutation: Mutation,
    /// Stop once a generation's mean fitness reaches this.
    #[serde(default)]
    pub target_mean: Option<f64>,
    /// Stop once a generation's best fitness reaches this.
    #[serde(default)]
    pub target_best: Option<f64>,
}

impl GaConfig {
    pub fn validate(&self) -> Result<(), String> {
        let (max, min) = match self.population {
            PopulationSize::Fixed(n) => (n, n),
            PopulationSize::Shrinking { max, min } => (max, min),
        };
        if min < 2 || min > max {
            return Err(format!(
                "ga.population needs 2 <= min <= max, found min {min}, max {max}"
            ));
        }
        if self.generations == 0 {
            return Err("ga.generations must be at least 1".into());
        }
        if self.elitism >= min {
            return Err(format!(
                "ga.elitism ({}) must be below the population size ({min})",
                self.elitism
            ));
        }
        if self.selection == Selection::Tournament && !(1..=min).contains(&self.tournament_size) {
            return Err(format!(
                "ga.tournament_size must be in 1..={min}, found {}",
                self.tournament_size
            ));
        }
        if !(self.mutation.b.is_finite() && self.mutation.b >= 0.0) {
            return Err(format!(
                "ga.mutation.b must be a number >= 0, found {}",
                self.mutation.b
            ));
        }
        if !(0.0..=1.0).contains(&self.min_distance) {
            return Err(format!(
                "ga.min_distance must be in [0, 1], found {}",
                self.min_distance
            ));
        }
        Ok(())
    }
}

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
    pub scene: Scene,
    #[serde(default = "default_simulation")]
    pub simulation: SimulationSpec,
    pub network: NetworkSpec,
    pub fitness: FitnessSpec,
    pub ga: GaConfig,
    /// Evolution in phases (`[[phases]]`, see [`crate::phase`]); none: one phase of the whole
    /// network and the `[fitness]` formula.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phases: Vec<PhaseSpec>,
}

fn default_simulation() -> SimulationSpec {
    SimulationSpec {
        dt: None,
        steps: default_steps(),
        replay_seconds: None,
    }
}

/// A loaded, validated job: the file, its compiled layout and formula, and its content digest.
#[derive(Debug, Clone)]
pub struct Job {
    pub file: JobFile,
    pub layout: Layout,
    pub formula: Formula,
    /// The `[[phases]]`, checked; empty: one phase of the whole network.
    pub phases: Vec<Phase>,
    /// The job file's text, as sent to workers.
    pub source: String,
    /// The files the job names, sent to workers with it.
    pub includes: Includes,
    /// BLAKE3 of `source` and `includes`, hex: how workers name and cache the job.
    pub digest: String,
}

/// The 1-based line of the first occurrence of `needle` in `text` (1 if absent).
pub(crate) fn line_of(text: &str, needle: &str) -> usize {
    text.find(needle)
        .map_or(1, |at| text[..at].matches('\n').count() + 1)
}

impl Job {
    pub fn load(path: &Path) -> Result<Self, JobError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| JobError::Read {
            origin: origin.clone(),
            source,
        })?;
        let mut includes = Includes::new();
        if let Ok(JobFile {
            scene: Scene::Robot(r),
            ..
        }) = toml::from_str::<JobFile>(&text)
        {
            let at = path.parent().unwrap_or(Path::new("")).join(&r.robot);
            let robot = std::fs::read_to_string(&at).map_err(|source| JobError::Read {
                origin: at.display().to_string(),
                source,
            })?;
            includes.insert(r.robot, robot);
        }
        Self::parse_with(&text, &origin, includes)
    }

    /// Parses and validates a job's text that names no other file; `origin` names it in errors
    /// (a path, or `job <digest>`).
    pub fn parse(text: &str, origin: &str) -> Result<Self, JobError> {
        Self::parse_with(text, origin, Includes::new())
    }

    /// Parses and validates a job's text with the files it names (its robot description).
    pub fn parse_with(text: &str, origin: &str, includes: Includes) -> Result<Self, JobError> {
        let mut file: JobFile = toml::from_str(text).map_err(|e| JobError::Syntax {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        let invalid = |needle: &str, message: String| JobError::Invalid {
            origin: origin.to_string(),
            line: line_of(text, needle),
            message,
        };
        file.scene.validate().map_err(|m| invalid("[scene]", m))?;
        if let Scene::Robot(scene) = &mut file.scene {
            attach_robot(scene, origin, &includes).map_err(|e| match e {
                Attach::Missing(m) => invalid("robot =", m),
                Attach::Robot(e) => e,
                Attach::Scene(m) => invalid("[scene", m),
            })?;
        }
        file.ga.validate().map_err(|m| invalid("[ga]", m))?;
        let dt = file.simulation.dt.unwrap_or(file.scene.default_dt());
        file.simulation
            .validate(dt)
            .map_err(|m| invalid("[simulation]", m))?;
        let layout = Layout::new(
            file.network.clone(),
            &file.scene.sensors(),
            &file.scene.channels(),
        )
        .map_err(|e| invalid(&layout_error_needle(&e), e.to_string()))?;
        let spanned = &file.fitness.formula;
        let formula =
            Formula::parse(spanned.get_ref(), &file.scene.measurements()).map_err(|e| {
                JobError::Invalid {
                    origin: origin.to_string(),
                    line: text[..spanned.span().start].matches('\n').count() + 1,
                    message: e.to_string(),
                }
            })?;
        let phases =
            crate::phase::compile(&file, &layout).map_err(|(at, e)| JobError::Invalid {
                origin: origin.to_string(),
                line: text[..at].matches('\n').count() + 1,
                message: e.to_string(),
            })?;
        Ok(Job {
            digest: Self::digest_of(text, &includes),
            source: text.to_string(),
            includes,
            file,
            layout,
            formula,
            phases,
        })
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

    pub fn dt(&self) -> f64 {
        self.file
            .simulation
            .dt
            .unwrap_or(self.file.scene.default_dt())
    }

    /// Whether lower fitness is better (probability reversal, eq. 4.2).
    pub fn minimises(&self) -> bool {
        self.file.ga.reverse
    }
}

/// Why a scene's robot description could not be attached.
enum Attach {
    Missing(String),
    Robot(JobError),
    Scene(String),
}

/// Parses the robot description a robot scene names (TOML or URDF, from `includes`) and
/// attaches it to the scene.
fn attach_robot(scene: &mut RobotScene, origin: &str, includes: &Includes) -> Result<(), Attach> {
    let robot_origin = Path::new(origin)
        .parent()
        .unwrap_or(Path::new(""))
        .join(&scene.robot)
        .display()
        .to_string();
    let text = includes.get(&scene.robot).ok_or_else(|| {
        Attach::Missing(format!(
            "the robot description `{}` was not provided",
            scene.robot
        ))
    })?;
    let robot = if scene.robot.ends_with(".urdf") {
        crate::urdf::parse(text, &robot_origin)
    } else {
        Robot::parse(text, &robot_origin)
    }
    .map_err(Attach::Robot)?;
    scene.attach(robot).map_err(Attach::Scene)
}

/// The text a layout error's line is found by: the quoted name it is about, else its section.
fn layout_error_needle(e: &crate::LayoutError) -> String {
    use crate::LayoutError as E;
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
