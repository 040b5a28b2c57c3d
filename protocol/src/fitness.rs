//! Fitness formulas over named measurements, parsed and evaluated with the `exmex` crate.

use exmex::{Express, FlatEx};
use serde::{Deserialize, Serialize};

/// Named values measured over one episode (e.g. `steps`, `final_x`).
pub type Measurements = Vec<(String, f64)>;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FormulaError {
    #[error("fitness formula `{formula}` does not parse: {reason}")]
    Parse { formula: String, reason: String },
    #[error("fitness formula `{formula}` names `{name}`, which is not a measurement of this scene (known: {known})")]
    UnknownName {
        formula: String,
        name: String,
        known: String,
    },
    #[error(
        "fitness formula `{formula}` needs measurement `{name}`, which the episode did not report"
    )]
    Missing { formula: String, name: String },
    #[error("fitness formula `{formula}` failed: {reason}")]
    Eval { formula: String, reason: String },
}

/// A parsed fitness formula, e.g. `t + d_c^5 - d_f^5` or `100 - d^3`.
#[derive(Debug, Clone)]
pub struct Formula {
    text: String,
    expr: FlatEx<f64>,
}

impl Formula {
    /// Parses `text` and checks that every variable is one of `known`.
    pub fn parse(text: &str, known: &[&str]) -> Result<Self, FormulaError> {
        let expr = exmex::parse::<f64>(text).map_err(|e| FormulaError::Parse {
            formula: text.to_string(),
            // exmex appends its internal token dump after the sentence; keep the sentence.
            reason: e
                .to_string()
                .split(", Operator {")
                .next()
                .unwrap_or_default()
                .to_string()
                + &function_prefix_hint(text, known),
        })?;
        if let Some(name) = expr
            .var_names()
            .iter()
            .find(|n| !known.contains(&n.as_str()))
        {
            return Err(FormulaError::UnknownName {
                formula: text.to_string(),
                name: name.clone(),
                known: known.join(", "),
            });
        }
        Ok(Self {
            text: text.to_string(),
            expr,
        })
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    /// Evaluates the formula on an episode's measurements. The result may be NaN or infinite
    /// (a division by zero); the caller decides what that means.
    pub fn eval(&self, measurements: &[(String, f64)]) -> Result<f64, FormulaError> {
        let values = self
            .expr
            .var_names()
            .iter()
            .map(|name| {
                measurements
                    .iter()
                    .find(|(n, _)| n == name)
                    .map(|(_, v)| *v)
                    .ok_or_else(|| FormulaError::Missing {
                        formula: self.text.clone(),
                        name: name.clone(),
                    })
            })
            .collect::<Result<Vec<f64>, _>>()?;
        self.expr.eval(&values).map_err(|e| FormulaError::Eval {
            formula: self.text.clone(),
            reason: e.to_string(),
        })
    }
}

/// A hint for a parse failure caused by a measurement named like `min_z`: exmex reads a name
/// that begins with one of its two-argument functions (`min`, `max`, `atan2`) as that
/// function. Empty when no measurement in `text` is named so.
fn function_prefix_hint(text: &str, known: &[&str]) -> String {
    known
        .iter()
        .filter(|name| text.contains(*name))
        .find_map(|name| {
            ["atan2", "min", "max"]
                .iter()
                .find(|f| name.starts_with(*f) && name.len() > f.len())
                .map(|f| {
                    format!(
                        " (perhaps because measurement `{name}` begins with the function name `{f}`, which the \
                         formula parser reads as that function: rename the measurement)"
                    )
                })
        })
        .unwrap_or_default()
}

/// The `[fitness]` table of a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitnessSpec {
    /// A formula over the scene's measurements.
    pub formula: toml::Spanned<String>,
    /// The fitness given to an episode whose simulation blew up or whose formula is not finite
    /// (a division by zero); it should be no better than any real episode's.
    #[serde(default)]
    pub worst: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_over_named_measurements() {
        let f = Formula::parse("100 - d^3", &["d"]).unwrap();
        assert_eq!(f.eval(&[("d".into(), 2.0)]).unwrap(), 92.0);
        let f = Formula::parse(
            "1000*x - 1000*abs(y) - 2000*abs(theta)",
            &["x", "y", "theta"],
        )
        .unwrap();
        let m = vec![("x".into(), 1.0), ("y".into(), -0.5), ("theta".into(), 0.1)];
        assert!((f.eval(&m).unwrap() - 300.0).abs() < 1e-9);
    }

    #[test]
    fn refuses_unknown_names_and_bad_syntax() {
        assert!(matches!(
            Formula::parse("steps + q", &["steps"]),
            Err(FormulaError::UnknownName { .. })
        ));
        assert!(matches!(
            Formula::parse("steps +* 2", &["steps"]),
            Err(FormulaError::Parse { .. })
        ));
    }

    #[test]
    fn a_measurement_named_like_a_function_is_explained() {
        let Err(FormulaError::Parse { reason, .. }) = Formula::parse("min_z + 1", &["min_z"])
        else {
            panic!("`min_z` parsed");
        };
        assert!(
            reason.contains("`min_z` begins with the function name `min`"),
            "{reason}"
        );
        // Other function names as prefixes parse as plain variables.
        let f = Formula::parse("abs_x * 2", &["abs_x"]).unwrap();
        assert_eq!(f.eval(&[("abs_x".into(), 1.5)]).unwrap(), 3.0);
    }

    #[test]
    fn division_by_zero_is_not_finite() {
        let f = Formula::parse("1 / d", &["d"]).unwrap();
        assert!(!f.eval(&[("d".into(), 0.0)]).unwrap().is_finite());
    }
}
