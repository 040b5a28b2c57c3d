//! Evolution in phases (§5.4.5, §6.5): the `[[phases]]` schema, its checks, and which genes each
//! phase evolves, freezes and draws afresh (docs/trigger-networks.md, "Phases").
//!
//! ```toml
//! [[phases]]
//! name = "b1"                # unique
//! subnetworks = ["b1"]       # the relays active in this phase; the top level is always active
//! generations = 50
//! formula = "d_x^5 + d_y^5"  # optional; default: the job's [fitness] formula
//! [[phases]]
//! name = "b1+b2"
//! subnetworks = ["b1", "b2"]
//! generations = 50
//! earlier = "freeze"         # or "evolve" (default): genes evolved in earlier phases
//! new_genes = "draw"         # or "keep" (default): genes this phase is the first to evolve
//! steps = 600                # optional: control steps per episode; default [simulation] steps
//! ```
//!
//! - A relay is active in a phase when it and every relay enclosing it are listed; an action when
//!   its subnetwork is (top-level actions always); the root always; a reset when it restarts the
//!   root or an active relay; a vector when both its ends are. Inactive nodes and vectors are
//!   removed from the phase's network, like nodes the root cannot reach.
//! - A gene belongs to its node or vector and is active with it. It *evolves* in a phase when it
//!   is active and not frozen; the others are copied unchanged from parent to child, so a gene of
//!   a later phase keeps the value it was initialised with until its phase starts, and then starts
//!   from the population the previous phase left.
//! - `earlier = "freeze"`: when the phase starts, every gene an earlier phase evolved (and not yet
//!   frozen) is set in every individual to the previous phase's best individual's value, and never
//!   changes again. `"evolve"`: they go on evolving while active. The first phase has no earlier
//!   genes, so `freeze` is refused there.
//! - `new_genes = "draw"`: when the phase starts, every gene it is the first phase to evolve is
//!   drawn afresh in every individual, uniform in its initialisation interval (uniform even when
//!   generation 0 was placed non-clustering). `"keep"`: they start from the values their lineages carried, which are few once the
//!   earlier phases have converged (the carried genes ride along with the winners). A first
//!   phase has nothing to draw afresh (generation 0 is drawn), so `draw` is refused there.
//! - `steps`: each episode of the phase lasts this many control steps (at least 1; for a
//!   cart-pole, the balancing limit), e.g. a longer walk once standing has been learnt.
//! - `ga.generations` must equal the sum of the phases' generations.

use crate::fitness::{Formula, FormulaError};
use crate::layout::Layout;
use serde::{Deserialize, Serialize};
use toml::Spanned;

/// What happens, when a phase starts, to the genes earlier phases evolved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Earlier {
    /// They go on evolving (while their nodes are active).
    #[default]
    Evolve,
    /// They are set to the previous phase's best individual's values in every individual and
    /// never change again.
    Freeze,
}

/// What happens, when a phase starts, to the genes it is the first phase to evolve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NewGenes {
    /// They start from the values their individuals carried from generation 0.
    #[default]
    Keep,
    /// They are drawn afresh in every individual, uniform in their initialisation intervals.
    Draw,
}

/// One `[[phases]]` table of a job file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseSpec {
    /// Unique among the job's phases.
    pub name: Spanned<String>,
    /// The subnetworks (relay names) active in this phase; top-level nodes are always active.
    pub subnetworks: Vec<Spanned<String>>,
    /// How many generations the phase lasts (at least 1).
    pub generations: Spanned<u32>,
    /// The phase's fitness formula over the scene's measurements; absent: the job's `[fitness]`.
    #[serde(default)]
    pub formula: Option<Spanned<String>>,
    /// What happens to genes earlier phases evolved: `evolve` (default) or `freeze`.
    #[serde(default)]
    pub earlier: Option<Spanned<Earlier>>,
    /// What happens to the genes this phase is the first to evolve: `keep` (default) or `draw`.
    #[serde(default)]
    pub new_genes: Option<Spanned<NewGenes>>,
    /// Control steps of each episode in this phase (at least 1); absent: `[simulation] steps`.
    #[serde(default)]
    pub steps: Option<Spanned<u32>>,
}

/// A phase of a loaded job.
#[derive(Debug, Clone)]
pub struct Phase {
    pub name: String,
    pub subnetworks: Vec<String>,
    /// Its first generation, 0-based over the run.
    pub start: u32,
    pub generations: u32,
    /// The phase's own formula; `None`: the job's.
    pub formula: Option<Formula>,
    pub earlier: Earlier,
    pub new_genes: NewGenes,
    /// The phase's episode length in control steps; `None`: `[simulation] steps`.
    pub steps: Option<u32>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PhaseError {
    #[error("two phases are named `{0}`; phase names must be unique")]
    DuplicateName(String),
    #[error(
        "phase `{phase}` names subnetwork `{name}`, which the layout does not have (subnetworks: {known})"
    )]
    UnknownSubnetwork {
        phase: String,
        name: String,
        known: String,
    },
    #[error("phase `{0}` needs at least 1 generation")]
    NoGenerations(String),
    #[error("phase `{0}`: steps must be at least 1, found 0")]
    NoSteps(String),
    #[error("the phases' generations add up to {sum} ({parts}), but ga.generations is {generations}; the two must be equal")]
    GenerationSum {
        sum: u64,
        parts: String,
        generations: u32,
    },
    #[error("phase `{0}` is the first phase: there are no earlier genes to freeze (`earlier` applies from the second phase on)")]
    FreezeFirst(String),
    #[error("phase `{0}` is the first phase: its genes are drawn by the initialisation (`new_genes` applies from the second phase on)")]
    DrawFirst(String),
    #[error("phase `{phase}`: {source}")]
    Formula { phase: String, source: FormulaError },
}

/// Checks a job's `[[phases]]` against its layout, its scene's `measurements` and its
/// `ga.generations`. An error comes with the byte offset in the job text it is about.
pub fn compile(
    specs: &[PhaseSpec],
    layout: &Layout,
    measurements: &[&str],
    generations: u32,
) -> Result<Vec<Phase>, (usize, PhaseError)> {
    let known: Vec<&str> = layout
        .spec()
        .subnetworks
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    let mut phases: Vec<Phase> = Vec::with_capacity(specs.len());
    let mut start = 0u32;
    for (i, spec) in specs.iter().enumerate() {
        let name = spec.name.get_ref();
        if phases.iter().any(|p| &p.name == name) {
            let at = spec.name.span().start;
            return Err((at, PhaseError::DuplicateName(name.clone())));
        }
        let phase = compile_one(spec, i == 0, start, &known, measurements)?;
        start = start.saturating_add(phase.generations);
        phases.push(phase);
    }
    let sum: u64 = phases.iter().map(|p| u64::from(p.generations)).sum();
    if let Some(first) = specs.first() {
        if sum != u64::from(generations) {
            let parts: Vec<String> = phases
                .iter()
                .map(|p| format!("{} {}", p.name, p.generations))
                .collect();
            return Err((
                first.name.span().start,
                PhaseError::GenerationSum {
                    sum,
                    parts: parts.join(" + "),
                    generations,
                },
            ));
        }
    }
    Ok(phases)
}

/// One phase, checked on its own: the job's subnetworks `known`, the scene's `measurements`;
/// `first` for the first phase, `start` its first generation.
fn compile_one(
    spec: &PhaseSpec,
    first: bool,
    start: u32,
    known: &[&str],
    measurements: &[&str],
) -> Result<Phase, (usize, PhaseError)> {
    let name = spec.name.get_ref();
    let at = spec.name.span().start;
    if let Some(s) = spec
        .subnetworks
        .iter()
        .find(|s| !known.contains(&s.get_ref().as_str()))
    {
        return Err((
            s.span().start,
            PhaseError::UnknownSubnetwork {
                phase: name.clone(),
                name: s.get_ref().clone(),
                known: known.join(", "),
            },
        ));
    }
    let generations = *spec.generations.get_ref();
    if generations == 0 {
        return Err((
            spec.generations.span().start,
            PhaseError::NoGenerations(name.clone()),
        ));
    }
    let earlier = spec
        .earlier
        .as_ref()
        .map_or(Earlier::Evolve, |e| *e.get_ref());
    if first && earlier == Earlier::Freeze {
        let at = spec.earlier.as_ref().map_or(at, |e| e.span().start);
        return Err((at, PhaseError::FreezeFirst(name.clone())));
    }
    let new_genes = spec
        .new_genes
        .as_ref()
        .map_or(NewGenes::Keep, |e| *e.get_ref());
    if first && new_genes == NewGenes::Draw {
        let at = spec.new_genes.as_ref().map_or(at, |e| e.span().start);
        return Err((at, PhaseError::DrawFirst(name.clone())));
    }
    if let Some(steps) = spec.steps.as_ref().filter(|s| *s.get_ref() == 0) {
        return Err((steps.span().start, PhaseError::NoSteps(name.clone())));
    }
    let formula = match &spec.formula {
        None => None,
        Some(f) => Some(Formula::parse(f.get_ref(), measurements).map_err(|source| {
            let phase = name.clone();
            (f.span().start, PhaseError::Formula { phase, source })
        })?),
    };
    Ok(Phase {
        name: name.clone(),
        subnetworks: spec
            .subnetworks
            .iter()
            .map(|s| s.get_ref().clone())
            .collect(),
        start,
        generations,
        formula,
        earlier,
        new_genes,
        steps: spec.steps.as_ref().map(|s| *s.get_ref()),
    })
}

/// What the GA needs of a phase: its length, and which genes it evolves and freezes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenePhase {
    pub name: String,
    pub generations: u32,
    /// Genes crossover and mutation change in this phase; a child takes the others unchanged
    /// from its parent.
    pub evolving: Vec<bool>,
    /// Genes set, when the phase starts, to the previous phase's best individual's values in
    /// every individual (`earlier = "freeze"`); they are not evolving from then on.
    pub freeze: Vec<bool>,
    /// Genes drawn afresh in every individual when the phase starts (`new_genes = "draw"`):
    /// those this phase is the first to evolve.
    pub draw: Vec<bool>,
}

impl GenePhase {
    /// The one phase of a job without `[[phases]]`: every gene evolves for the whole run.
    pub fn whole_run(genes: usize, generations: u32) -> Self {
        GenePhase {
            name: String::new(),
            generations,
            evolving: vec![true; genes],
            freeze: vec![false; genes],
            draw: vec![false; genes],
        }
    }
}

/// The phases as the GA sees them (see the module doc); one [`GenePhase::whole_run`] of
/// `generations` for a job without phases.
pub fn gene_phases(phases: &[Phase], layout: &Layout, generations: u32) -> Vec<GenePhase> {
    let n = layout.genes().len();
    if phases.is_empty() {
        return vec![GenePhase::whole_run(n, generations)];
    }
    let (mut evolved, mut frozen) = (vec![false; n], vec![false; n]);
    let mut out = Vec::with_capacity(phases.len());
    for p in phases {
        let active = layout.active_genes(&p.subnetworks);
        let freeze: Vec<bool> = (0..n)
            .map(|i| p.earlier == Earlier::Freeze && evolved[i] && !frozen[i])
            .collect();
        for i in 0..n {
            frozen[i] |= freeze[i];
        }
        let evolving: Vec<bool> = (0..n).map(|i| active[i] && !frozen[i]).collect();
        let draw: Vec<bool> = (0..n)
            .map(|i| p.new_genes == NewGenes::Draw && evolving[i] && !evolved[i])
            .collect();
        for i in 0..n {
            evolved[i] |= evolving[i];
        }
        out.push(GenePhase {
            name: p.name.clone(),
            generations: p.generations,
            evolving,
            freeze,
            draw,
        });
    }
    out
}
