//! `coordinator gait-plan`: a biped's key postures by inverse kinematics of its description, a
//! seeded random search over the plan's few numbers, and the job ranges they give
//! (docs/gait-plan.md).

pub mod check;
pub mod command;
pub mod kinematics;
pub mod legs;
pub mod numbers;
pub mod postures;
pub mod search;
pub mod template;

use legs::{Legs, LegsError};
use numbers::Numbers;
use postures::{Posture, PostureError};
use protocol::robot::Robot;
use protocol::{Includes, Job, JobError, Source};
use std::path::{Component, Path, PathBuf};
use template::{Naming, Template, TemplateError};

#[derive(Debug, thiserror::Error)]
pub enum GaitPlanError {
    #[error("{0}: cannot read the file: {1}")]
    Read(String, std::io::Error),
    #[error("{0}: cannot write the file: {1}")]
    Write(String, std::io::Error),
    #[error(transparent)]
    Description(#[from] JobError),
    #[error("{0}: {1}")]
    Legs(String, LegsError),
    #[error(transparent)]
    Posture(#[from] PostureError),
    #[error(transparent)]
    Template(#[from] TemplateError),
    #[error(transparent)]
    Numbers(#[from] numbers::NumbersError),
    #[error("the feet are not given: pass --feet LEFT,RIGHT, or a --job with [scene.gait] feet")]
    NoFeet,
    #[error("--feet needs two body names separated by a comma, found `{0}`")]
    Feet(String),
    #[error("the planned job does not load: {0}")]
    Planned(JobError),
    #[error("the planned genome does not simulate: {0}")]
    Evaluation(String),
    #[error("--out is required: where to write the planned job")]
    NoOut,
    #[error("{0} must be a positive number, found {1}")]
    Positive(&'static str, f64),
}

/// A description's text read into the robot model (URDF by a `.urdf` name, else our TOML).
pub fn load_robot(path: &Path) -> Result<(Robot, String), GaitPlanError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| GaitPlanError::Read(origin.clone(), e))?;
    let robot = protocol::scene::parse_robot(Source::new(&origin, &text))?;
    Ok((robot, text))
}

/// `path` relative to directory `from` (both made absolute first), with `/` separators.
pub fn relative(from: &Path, path: &Path) -> String {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let normal = |p: PathBuf| -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for c in p.components() {
            match c {
                Component::ParentDir => {
                    out.pop();
                }
                Component::Normal(s) => out.push(s.to_string_lossy().into_owned()),
                _ => {}
            }
        }
        out
    };
    let (a, b) = (normal(abs(from)), normal(abs(path)));
    let shared = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut parts = vec!["..".to_string(); a.len() - shared];
    parts.extend(b[shared..].iter().cloned());
    parts.join("/")
}

/// Everything a plan is made against: the description, its legs, and the template job.
pub struct Planner {
    pub robot: Robot,
    pub legs: Legs,
    pub template: Template,
    /// The description's path as the planned job names it, and its text.
    pub robot_name: String,
    pub robot_text: String,
    /// The planned job's name and where it is written (for its errors' origin).
    pub name: String,
    pub origin: String,
    /// Half-width of the init intervals and of the feasible ones around a plan angle (rad).
    pub width: f64,
    pub reach: f64,
}

/// A plan made: its numbers, postures, and the job they give.
pub struct Made {
    pub numbers: Numbers,
    pub postures: [Posture; 6],
    pub text: String,
    pub job: Job,
}

impl Planner {
    /// The postures of `numbers`, and the template with them written in, loaded.
    pub fn make(&self, numbers: &Numbers) -> Result<Made, GaitPlanError> {
        let postures = postures::postures(&self.robot, &self.legs, &numbers.geometry)?;
        let naming = Naming {
            name: &self.name,
            robot: &self.robot_name,
        };
        let text = self.template.write(
            &self.legs,
            &postures,
            numbers,
            (self.width, self.reach),
            &naming,
        )?;
        let mut includes = Includes::new();
        includes.insert(self.robot_name.clone(), self.robot_text.clone());
        let job = Job::parse_with(&text, &self.origin, includes).map_err(GaitPlanError::Planned)?;
        Ok(Made {
            numbers: *numbers,
            postures,
            text,
            job,
        })
    }

    /// The plan's genome of `job`: every gene at the middle of its init interval (a plan angle
    /// for each planned target, the template's middle for the rest).
    pub fn genome(job: &Job) -> Vec<f64> {
        job.layout()
            .genes()
            .iter()
            .map(|g| (g.init.lo + g.init.hi) / 2.0)
            .collect()
    }

    /// The genome indices of the planned targets.
    pub fn angle_genes(&self, job: &Job) -> Vec<usize> {
        let names: Vec<String> = self
            .template
            .planned
            .iter()
            .map(|p| format!("{}.target", p.name))
            .collect();
        let genes = job.layout().genes();
        (0..genes.len())
            .filter(|&i| names.contains(&genes[i].name))
            .collect()
    }
}

/// The feet: `--feet LEFT,RIGHT`, or the template's `[scene.gait] feet`.
pub fn feet_of(feet: Option<&str>, template: Option<&str>) -> Result<[String; 2], GaitPlanError> {
    if let Some(f) = feet {
        let parts: Vec<&str> = f.split(',').map(str::trim).collect();
        return match parts[..] {
            [a, b] if !a.is_empty() && !b.is_empty() => Ok([a.to_string(), b.to_string()]),
            _ => Err(GaitPlanError::Feet(f.to_string())),
        };
    }
    let file: Option<protocol::job::JobFile> = template.and_then(|t| toml::from_str(t).ok());
    let gait = file.and_then(|f| match f.scene {
        protocol::scene::SceneSpec::Robot(r) => r.gait,
        _ => None,
    });
    match gait {
        Some(g) if g.feet.len() == 2 => Ok([g.feet[0].clone(), g.feet[1].clone()]),
        _ => Err(GaitPlanError::NoFeet),
    }
}
