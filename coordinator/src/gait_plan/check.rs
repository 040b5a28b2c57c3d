//! How a planned job compares with another (the template it was written into): each gene's
//! largest range difference, and the plan genome's walk.

use super::{GaitPlanError, Planner};
use protocol::Job;

/// A gene present in both jobs and how far its ranges moved: the largest |difference| of the
/// four interval bounds (init and feasible), and of the interval middles.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneDifference {
    pub name: String,
    pub bounds: f64,
    pub middle: f64,
}

/// Per gene of `old` that `new` also has, in `old`'s order.
pub fn differences(old: &Job, new: &Job) -> Vec<GeneDifference> {
    let theirs = new.layout().genes();
    old.layout()
        .genes()
        .iter()
        .filter_map(|g| {
            let n = theirs.iter().find(|n| n.name == g.name)?;
            let bounds = [
                g.init.lo - n.init.lo,
                g.init.hi - n.init.hi,
                g.feasible.lo - n.feasible.lo,
                g.feasible.hi - n.feasible.hi,
            ];
            let middle = (g.init.lo + g.init.hi - n.init.lo - n.init.hi) / 2.0;
            Some(GeneDifference {
                name: g.name.clone(),
                bounds: bounds.iter().fold(0.0, |m: f64, d| m.max(d.abs())),
                middle: middle.abs(),
            })
        })
        .collect()
}

/// `max` and median |middle difference| over the `.target` genes, and the five largest.
pub fn summary(d: &[GeneDifference]) -> String {
    let mut targets: Vec<&GeneDifference> =
        d.iter().filter(|g| g.name.ends_with(".target")).collect();
    if targets.is_empty() {
        return "no target genes in common".to_string();
    }
    targets.sort_by(|a, b| b.middle.total_cmp(&a.middle));
    let n = targets.len();
    let median = if n % 2 == 1 {
        targets[n / 2].middle
    } else {
        (targets[n / 2 - 1].middle + targets[n / 2].middle) / 2.0
    };
    let same = targets.iter().filter(|g| g.middle < 5e-5).count();
    let bounds = targets.iter().fold(0.0, |m: f64, g| m.max(g.bounds));
    let others = d
        .iter()
        .filter(|g| !g.name.ends_with(".target"))
        .fold(0.0, |m: f64, g| m.max(g.bounds));
    let mut out = format!(
        "{n} target genes: init centre differs from the template's by max {:.4} rad, median \
         {median:.4} rad ({same} of {n} the same to 4 decimals); largest bound difference \
         {bounds:.4} rad; other genes' largest bound difference {others:.4}\nlargest:",
        targets[0].middle,
    );
    for g in targets.iter().take(5) {
        out += &format!(" {} {:.4};", g.name, g.middle);
    }
    out
}

/// One phase's episode of a genome: whether it fell, and how far and in how many steps it went.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseRun {
    pub phase: String,
    pub seconds: f64,
    pub fallen: bool,
    pub fall_time: f64,
    pub distance: f64,
    pub footsteps: f64,
}

impl PhaseRun {
    /// `phase b1 (6.7 s): stands, 0.001 m, 0 footsteps`.
    pub fn line(&self) -> String {
        let state = if self.fallen {
            format!("falls at {:.2} s", self.fall_time)
        } else {
            "stands".to_string()
        };
        format!(
            "phase {} ({:.1} s): {state}, hip forward {:.3} m, {} footsteps",
            self.phase, self.seconds, self.distance, self.footsteps
        )
    }
}

/// The plan genome of `job` (each gene at its init middle) in every phase, as evaluated.
pub fn phases(job: &Job) -> Result<Vec<PhaseRun>, GaitPlanError> {
    let genome = Planner::genome(job);
    let count = job.phases().len().max(1);
    (0..count)
        .map(|p| {
            let e = worker::evaluate(job, &genome, 0, p)
                .map_err(|e| GaitPlanError::Evaluation(e.to_string()))?;
            Ok(PhaseRun {
                phase: job
                    .phases()
                    .get(p)
                    .map_or("all".to_string(), |ph| ph.name.clone()),
                seconds: f64::from(job.steps_of(p)) * job.dt(),
                fallen: e.measurement("fallen") > 0.5,
                fall_time: e.measurement("fall_time"),
                distance: e.measurement("distance"),
                footsteps: e.measurement("footsteps"),
            })
        })
        .collect()
}
