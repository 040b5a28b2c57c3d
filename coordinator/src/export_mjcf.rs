//! `coordinator export-mjcf`: a job's robot scene written as a MuJoCo model (MJCF), with the
//! job's physics step and gravity, for MuJoCo to simulate beside us (docs/mujoco.md).

use protocol::mjcf_export::{export, MjcfOptions};
use protocol::scene::Scene;
use protocol::Job;
use std::path::PathBuf;

/// `coordinator export-mjcf`: the job's robot as MJCF.
#[derive(Debug, clap::Args)]
pub struct ExportMjcfArgs {
    /// A job with a robot scene.
    #[arg(long)]
    pub job: PathBuf,
    /// Where to write the model (default: the job's robot description's name, `.xml`, in the
    /// current directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Job(#[from] protocol::JobError),
    #[error("{job}: its scene is not a robot (MJCF models are of robot scenes)")]
    NotARobot { job: String },
    #[error("writing {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Writes the model of `args.job`'s robot scene, with its physics step (`dt / substeps`) and
/// gravity, and says where.
pub fn run(args: &ExportMjcfArgs) -> Result<PathBuf, ExportError> {
    let job = Job::load(&args.job)?;
    let Scene::Robot(scene) = job.scene() else {
        return Err(ExportError::NotARobot {
            job: args.job.display().to_string(),
        });
    };
    let options = MjcfOptions {
        timestep: job.dt() / scene.spec.substeps as f64,
        gravity: scene.spec.gravity,
    };
    let xml = export(&scene.robot, &options);
    let out = (args.out.clone()).unwrap_or_else(|| format!("{}.xml", scene.robot.name).into());
    std::fs::write(&out, xml).map_err(|source| ExportError::Write {
        path: out.clone(),
        source,
    })?;
    Ok(out)
}
