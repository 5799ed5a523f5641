//! Schedules for tau and rho over feedback rounds (round 0 is the first shown).

use serde::{Deserialize, Serialize};

/// A value per round, clamped to [0, 1].
///
/// ```toml
/// tau = { kind = "constant", value = 0.5 }
/// tau = { kind = "linear", start = 0.9, end = 0.1, rounds = 6 }     # reaches `end` at round 6
/// tau = { kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }
/// tau = { kind = "step", values = [0.9, 0.5, 0.2], every = 2 }      # 0.9 for rounds 0-1, ...
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Schedule {
    Constant { value: f64 },
    Linear { start: f64, end: f64, rounds: usize },
    Exponential { start: f64, gamma: f64, min: f64 },
    Step { values: Vec<f64>, every: usize },
}

impl Schedule {
    /// The value at `round` (0-based).
    pub fn at(&self, round: usize) -> f64 {
        let v = match self {
            Schedule::Constant { value } => *value,
            Schedule::Linear { start, end, rounds } => {
                if *rounds == 0 {
                    *end
                } else {
                    let f = (round as f64 / *rounds as f64).min(1.0);
                    start + (end - start) * f
                }
            }
            Schedule::Exponential { start, gamma, min } => (start * gamma.powi(round as i32)).max(*min),
            Schedule::Step { values, every } => {
                let i = round / (*every).max(1);
                values.get(i).or(values.last()).copied().unwrap_or(0.0)
            }
        };
        v.clamp(0.0, 1.0)
    }

    /// A short name for tables and legends.
    pub fn label(&self) -> String {
        match self {
            Schedule::Constant { value } => format!("const {value}"),
            Schedule::Linear { start, end, rounds } => format!("linear {start}->{end}/{rounds}"),
            Schedule::Exponential { start, gamma, min } => format!("exp {start}*{gamma}^r (min {min})"),
            Schedule::Step { values, every } => format!("step {values:?}/{every}"),
        }
    }

    /// Checks the fields; the message names the field and the rule it breaks.
    pub fn validate(&self, name: &str) -> Result<(), crate::util::toml_file::InvalidSetting> {
        let in01 = |field: &str, v: f64| -> Result<(), crate::util::toml_file::InvalidSetting> {
            if v.is_finite() && (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("{name}.{field} must lie in [0, 1], got {v}").into())
            }
        };
        match self {
            Schedule::Constant { value } => in01("value", *value),
            Schedule::Linear { start, end, .. } => in01("start", *start).and(in01("end", *end)),
            Schedule::Exponential { start, gamma, min } => {
                in01("start", *start)?;
                in01("min", *min)?;
                if gamma.is_finite() && *gamma > 0.0 && *gamma <= 1.0 {
                    Ok(())
                } else {
                    Err(format!(
                        "{name}.gamma must lie in (0, 1] (the value is multiplied by it each round, so \
                        it falls or stays), got {gamma}"
                    )
                    .into())
                }
            }
            Schedule::Step { values, every } => {
                if values.is_empty() {
                    return Err(format!("{name}.values must list at least one value").into());
                }
                for (i, v) in values.iter().enumerate() {
                    in01(&format!("values[{i}]"), *v)?;
                }
                if *every == 0 {
                    Err(format!("{name}.every must be at least 1 (rounds per value), got 0").into())
                } else {
                    Ok(())
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules() {
        assert_eq!(Schedule::Constant { value: 0.3 }.at(7), 0.3);
        let l = Schedule::Linear { start: 0.9, end: 0.1, rounds: 4 };
        assert!((l.at(0) - 0.9).abs() < 1e-12 && (l.at(2) - 0.5).abs() < 1e-12 && (l.at(9) - 0.1).abs() < 1e-12);
        let e = Schedule::Exponential { start: 0.8, gamma: 0.5, min: 0.15 };
        assert_eq!(e.at(0), 0.8);
        assert_eq!(e.at(1), 0.4);
        assert_eq!(e.at(3), 0.15);
        let s = Schedule::Step { values: vec![0.9, 0.5], every: 2 };
        assert_eq!((s.at(0), s.at(1), s.at(2), s.at(10)), (0.9, 0.9, 0.5, 0.5));
    }

    #[test]
    fn parses_from_toml() {
        #[derive(Deserialize)]
        struct W {
            tau: Schedule,
        }
        let w: W = toml::from_str("tau = { kind = \"linear\", start = 1.0, end = 0.0, rounds = 5 }").unwrap();
        assert_eq!(w.tau.at(5), 0.0);
        assert!(toml::from_str::<W>("tau = { kind = \"linear\", start = 1.0, ende = 0.0, rounds = 5 }").is_err());
    }

    /// Regression: gamma = 0 (or NaN) was reported as "values must lie in [0, 1]", though 0 is
    /// in [0, 1]; each message now names the field and its rule.
    #[test]
    fn each_bad_field_is_named_with_its_rule() {
        for gamma in [0.0, f64::NAN, 1.5, -0.2] {
            let e =
                Schedule::Exponential { start: 0.9, gamma, min: 0.05 }.validate("search.tau").unwrap_err().to_string();
            assert!(e.contains("search.tau.gamma") && e.contains("(0, 1]"), "{e}");
        }
        let e = Schedule::Linear { start: 1.2, end: 0.1, rounds: 3 }.validate("tau").unwrap_err().to_string();
        assert!(e.contains("tau.start") && e.contains("[0, 1]") && e.contains("1.2"), "{e}");
        let e = Schedule::Step { values: vec![0.5, f64::NAN], every: 1 }.validate("tau").unwrap_err().to_string();
        assert!(e.contains("tau.values[1]"), "{e}");
        assert!(
            Schedule::Step { values: vec![0.5], every: 0 }
                .validate("tau")
                .unwrap_err()
                .to_string()
                .contains("tau.every")
        );
        assert!(Schedule::Constant { value: f64::NAN }.validate("rho").unwrap_err().to_string().contains("rho.value"));
        assert!(Schedule::Exponential { start: 0.9, gamma: 1.0, min: 0.0 }.validate("tau").is_ok());
    }
}
