//! One evolvable quantity: its initialisation interval, feasible interval, or fixed value (§4.2,
//! §4.7; docs/trigger-networks.md, "Gene counts beside the thesis's").

use serde::{Deserialize, Serialize};

/// A closed interval `[lo, hi]` with finite bounds and `lo <= hi`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "[f64; 2]", into = "[f64; 2]")]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    pub fn new(lo: f64, hi: f64) -> Result<Self, String> {
        if !lo.is_finite() || !hi.is_finite() {
            return Err(format!(
                "an interval needs finite bounds, found [{lo}, {hi}]"
            ));
        }
        if lo > hi {
            return Err(format!("an interval needs lo <= hi, found [{lo}, {hi}]"));
        }
        Ok(Self { lo, hi })
    }

    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }

    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    pub fn contains_interval(&self, other: &Interval) -> bool {
        self.lo <= other.lo && other.hi <= self.hi
    }

    pub fn clamp(&self, x: f64) -> f64 {
        x.clamp(self.lo, self.hi)
    }
}

impl TryFrom<[f64; 2]> for Interval {
    type Error = String;
    fn try_from([lo, hi]: [f64; 2]) -> Result<Self, String> {
        Interval::new(lo, hi)
    }
}

impl From<Interval> for [f64; 2] {
    fn from(i: Interval) -> Self {
        [i.lo, i.hi]
    }
}

/// How a job file gives one gene: `{ fixed = v }`, or `{ init = [a, b], feasible = [c, d] }`
/// (`feasible` defaults to `init`; `init` must lie inside `feasible`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawGeneSpec", into = "RawGeneSpec")]
pub enum GeneSpec {
    Fixed(f64),
    Evolved { init: Interval, feasible: Interval },
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGeneSpec {
    #[serde(skip_serializing_if = "Option::is_none")]
    fixed: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    init: Option<Interval>,
    #[serde(skip_serializing_if = "Option::is_none")]
    feasible: Option<Interval>,
}

impl TryFrom<RawGeneSpec> for GeneSpec {
    type Error = String;
    fn try_from(raw: RawGeneSpec) -> Result<Self, String> {
        match (raw.fixed, raw.init, raw.feasible) {
            (Some(v), None, None) if v.is_finite() => Ok(GeneSpec::Fixed(v)),
            (Some(v), None, None) => Err(format!("a fixed gene needs a finite value, found {v}")),
            (Some(_), _, _) => Err(
                "a gene is either `fixed = v` or has `init`/`feasible` intervals, not both".into(),
            ),
            (None, Some(init), feasible) => {
                let feasible = feasible.unwrap_or(init);
                if !feasible.contains_interval(&init) {
                    return Err(format!(
                        "the initialisation interval [{}, {}] must lie inside the feasible interval [{}, {}]",
                        init.lo, init.hi, feasible.lo, feasible.hi
                    ));
                }
                Ok(GeneSpec::Evolved { init, feasible })
            }
            (None, None, Some(feasible)) => Ok(GeneSpec::Evolved {
                init: feasible,
                feasible,
            }),
            (None, None, None) => {
                Err("a gene needs `fixed = v` or an `init = [lo, hi]` interval".into())
            }
        }
    }
}

impl From<GeneSpec> for RawGeneSpec {
    fn from(g: GeneSpec) -> Self {
        match g {
            GeneSpec::Fixed(v) => RawGeneSpec {
                fixed: Some(v),
                init: None,
                feasible: None,
            },
            GeneSpec::Evolved { init, feasible } => RawGeneSpec {
                fixed: None,
                init: Some(init),
                feasible: Some(feasible),
            },
        }
    }
}

impl GeneSpec {
    pub fn fixed(v: f64) -> Self {
        GeneSpec::Fixed(v)
    }

    pub fn range(lo: f64, hi: f64) -> Self {
        let i = Interval { lo, hi };
        GeneSpec::Evolved {
            init: i,
            feasible: i,
        }
    }
}

/// How an evolved gene is read when a genome is decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GeneKind {
    /// A real value, used as it is.
    Real,
    /// A real value in `[0, n)`, read as the choice `floor(x)` clamped to `0..n` (§4.7).
    Discrete(usize),
}

/// One evolvable gene of a layout, as the GA sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneDef {
    /// Where the gene sits in the network, e.g. `a_theta.scale` or `root->a_x.value`.
    pub name: String,
    pub init: Interval,
    pub feasible: Interval,
    pub kind: GeneKind,
}

impl GeneKind {
    /// The value a gene stands for, after discretisation.
    pub fn decode(self, x: f64) -> f64 {
        match self {
            GeneKind::Real => x,
            GeneKind::Discrete(n) => (x.floor().max(0.0) as usize).min(n.saturating_sub(1)) as f64,
        }
    }
}
