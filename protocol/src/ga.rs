//! The `[ga]` table of a job: population size, selection, initialisation, BLX-α crossover,
//! non-uniform mutation and termination (§4.2, §2.3), with their checks.

use serde::{Deserialize, Serialize};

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
