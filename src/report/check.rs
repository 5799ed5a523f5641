//! Regression checks: the headline measures of an experiment (means over its `runs` table)
//! against a baseline folder's, with tolerances from the config's `[check]` table.
//!
//! ```toml
//! [check]
//! mean_s_seg = { max_drop = 0.05 }          # fail when current < baseline - 0.05
//! rounds_to_target = { max_rise = 1.0 }     # fail when current > baseline + 1.0
//! final_diversity = {}                      # shown, not checked
//! ```

use polars::prelude::DataFrame;
use serde::{Deserialize, Serialize};

/// How far a measure may move against the baseline (absolute, in the measure's units). Both
/// unset: the measure is shown but not checked.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerance {
    /// Largest allowed fall below the baseline.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_drop: Option<f64>,
    /// Largest allowed rise above the baseline.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rise: Option<f64>,
}

impl Tolerance {
    fn drop(v: f64) -> Tolerance {
        Tolerance { max_drop: Some(v), max_rise: None }
    }
    fn rise(v: f64) -> Tolerance {
        Tolerance { max_drop: None, max_rise: Some(v) }
    }
    fn describe(&self) -> String {
        match (self.max_drop, self.max_rise) {
            (None, None) => "-".into(),
            (Some(d), None) => format!("drop <= {d}"),
            (None, Some(r)) => format!("rise <= {r}"),
            (Some(d), Some(r)) => format!("-{d} .. +{r}"),
        }
    }
}

/// `[check]`: a tolerance per headline measure. Each measure is the mean over the runs table
/// (NaN and null left out).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckSettings {
    /// Mean junction S_seg of the synthesized dances. Default `{ max_drop = 0.05 }`.
    pub mean_s_seg: Tolerance,
    /// Beat align score, music beats to motion beats. Default `{ max_drop = 0.05 }`.
    pub bas_music_to_motion: Tolerance,
    /// Beat align score, motion beats to music beats. Default `{ max_drop = 0.05 }`.
    pub bas_motion_to_music: Tolerance,
    /// Rounds until the target is shown (never found counts as rounds + 1). Default
    /// `{ max_rise = 1.0 }`.
    pub rounds_to_target: Tolerance,
    /// Share of searched parts whose target was found. Default `{ max_drop = 0.15 }`.
    pub target_found_fraction: Tolerance,
    /// Diversity of the last round (lower means the search converged). Default `{}`: shown only.
    pub final_diversity: Tolerance,
    /// Smallest D to the target shown by the last round. Default `{}`.
    pub final_best_target_d: Tolerance,
    /// Total 1/S_seg cost of the dances. Default `{}`.
    pub total_cost: Tolerance,
    /// Physical foot contact score (lower is more physical). Default `{}`.
    pub physical_foot_contact: Tolerance,
    /// Share of contact frames with skating feet. Default `{}`.
    pub foot_skating_ratio: Tolerance,
    /// FID of kinetic features against the database. Default `{}`.
    pub fid_k: Tolerance,
    /// FID of geometric features against the database. Default `{}`.
    pub fid_g: Tolerance,
    /// hit@r in the users' own utilities (share of sessions that showed something in the
    /// top 1 % by round r), r = 1, 3, 5 and the last. Defaults: `hit_5 = { max_drop = 0.1 }`,
    /// the others shown.
    pub hit_1: Tolerance,
    pub hit_3: Tolerance,
    pub hit_5: Tolerance,
    pub hit_last: Tolerance,
    /// regret@r in z units of the users' utilities. Defaults: `regret_5 = { max_rise = 0.25 }`,
    /// the others shown.
    pub regret_1: Tolerance,
    pub regret_3: Tolerance,
    pub regret_5: Tolerance,
    pub regret_last: Tolerance,
}

impl Default for CheckSettings {
    fn default() -> Self {
        Self {
            mean_s_seg: Tolerance::drop(0.05),
            bas_music_to_motion: Tolerance::drop(0.05),
            bas_motion_to_music: Tolerance::drop(0.05),
            rounds_to_target: Tolerance::rise(1.0),
            target_found_fraction: Tolerance::drop(0.15),
            final_diversity: Tolerance::default(),
            final_best_target_d: Tolerance::default(),
            total_cost: Tolerance::default(),
            physical_foot_contact: Tolerance::default(),
            foot_skating_ratio: Tolerance::default(),
            fid_k: Tolerance::default(),
            fid_g: Tolerance::default(),
            hit_1: Tolerance::default(),
            hit_3: Tolerance::default(),
            hit_5: Tolerance::drop(0.1),
            hit_last: Tolerance::default(),
            regret_1: Tolerance::default(),
            regret_3: Tolerance::default(),
            regret_5: Tolerance::rise(0.25),
            regret_last: Tolerance::default(),
        }
    }
}

impl CheckSettings {
    /// (measure, column of the runs table, tolerance), in report order.
    pub fn measures(&self) -> Vec<(&'static str, &'static str, &Tolerance)> {
        vec![
            ("mean_s_seg", "mean_s_seg", &self.mean_s_seg),
            ("bas_music_to_motion", "bas_music_to_motion", &self.bas_music_to_motion),
            ("bas_motion_to_music", "bas_motion_to_music", &self.bas_motion_to_music),
            ("rounds_to_target", "mean_rounds_to_target", &self.rounds_to_target),
            ("target_found_fraction", "target_found_fraction", &self.target_found_fraction),
            ("final_diversity", "final_diversity", &self.final_diversity),
            ("final_best_target_d", "final_best_target_d", &self.final_best_target_d),
            ("total_cost", "total_cost", &self.total_cost),
            ("physical_foot_contact", "physical_foot_contact", &self.physical_foot_contact),
            ("foot_skating_ratio", "foot_skating_ratio", &self.foot_skating_ratio),
            ("fid_k", "fid_k", &self.fid_k),
            ("fid_g", "fid_g", &self.fid_g),
            ("hit_1", "hit_1", &self.hit_1),
            ("hit_3", "hit_3", &self.hit_3),
            ("hit_5", "hit_5", &self.hit_5),
            ("hit_last", "hit_last", &self.hit_last),
            ("regret_1", "regret_1", &self.regret_1),
            ("regret_3", "regret_3", &self.regret_3),
            ("regret_5", "regret_5", &self.regret_5),
            ("regret_last", "regret_last", &self.regret_last),
        ]
    }
}

/// The outcome for one measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Status {
    /// Within tolerance.
    Ok,
    /// Moved past its tolerance: quality dropped.
    Drop,
    /// Present in the baseline, missing (NaN) now.
    Missing,
    /// No tolerance, or no value on either side: shown only.
    Shown,
}

impl Status {
    pub fn failed(self) -> bool {
        matches!(self, Status::Drop | Status::Missing)
    }
    fn word(self) -> &'static str {
        match self {
            Status::Ok => "OK",
            Status::Drop => "DROP",
            Status::Missing => "MISSING",
            Status::Shown => "-",
        }
    }
}

/// One line of the check.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckRow {
    pub measure: String,
    pub baseline: f64,
    pub current: f64,
    pub change: f64,
    pub tolerance: String,
    pub status: Status,
}

/// The whole check.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckReport {
    pub rows: Vec<CheckRow>,
    pub baseline_runs: usize,
    pub current_runs: usize,
}

impl CheckReport {
    pub fn passed(&self) -> bool {
        !self.rows.iter().any(|r| r.status.failed())
    }
}

/// The mean of a column of the runs table over its finite values (NaN when none or absent).
pub fn column_mean(runs: &DataFrame, column: &str) -> f64 {
    match super::tables::column_f64(runs, column) {
        Ok(v) => {
            let f: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
            crate::util::mean(&f).unwrap_or(f64::NAN)
        }
        Err(_) => f64::NAN,
    }
}

/// Compares the headline measures of `current` with `baseline` (both runs tables).
pub fn compare(baseline: &DataFrame, current: &DataFrame, settings: &CheckSettings) -> CheckReport {
    let rows = settings
        .measures()
        .into_iter()
        .map(|(name, column, tol)| {
            let b = column_mean(baseline, column);
            let c = column_mean(current, column);
            let change = c - b;
            let checked = tol.max_drop.is_some() || tol.max_rise.is_some();
            let status = if !checked || (!b.is_finite() && !c.is_finite()) {
                Status::Shown
            } else if !c.is_finite() || !b.is_finite() {
                if b.is_finite() { Status::Missing } else { Status::Ok }
            } else {
                // A small epsilon so that "exactly at the tolerance" passes despite rounding.
                let dropped = tol.max_drop.is_some_and(|d| change < -d - 1e-12);
                let rose = tol.max_rise.is_some_and(|r| change > r + 1e-12);
                if dropped || rose { Status::Drop } else { Status::Ok }
            };
            CheckRow { measure: name.to_string(), baseline: b, current: c, change, tolerance: tol.describe(), status }
        })
        .collect();
    CheckReport { rows, baseline_runs: baseline.height(), current_runs: current.height() }
}

/// Four decimals, or three significant digits for small values (PFC is ~1e-5).
fn num(v: f64) -> String {
    if !v.is_finite() {
        "n/a".into()
    } else if v != 0.0 && v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

/// The check as a fixed-width table with a verdict line.
pub fn render_text(r: &CheckReport, baseline: &str, current: &str) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "regression check: {current} ({} runs) against baseline {baseline} ({} runs)\n",
        r.current_runs, r.baseline_runs
    ));
    s.push_str(&format!(
        "{:<24} {:>10} {:>10} {:>10}  {:<16} {}\n",
        "measure", "baseline", "current", "change", "tolerance", "status"
    ));
    for row in &r.rows {
        let change = if !row.change.is_finite() {
            "n/a".into()
        } else if row.change != 0.0 && row.change.abs() < 1e-3 {
            format!("{:+.3e}", row.change)
        } else {
            format!("{:+.4}", row.change)
        };
        s.push_str(&format!(
            "{:<24} {:>10} {:>10} {:>10}  {:<16} {}\n",
            row.measure,
            num(row.baseline),
            num(row.current),
            change,
            row.tolerance,
            row.status.word()
        ));
    }
    let failed: Vec<&str> = r.rows.iter().filter(|x| x.status.failed()).map(|x| x.measure.as_str()).collect();
    if failed.is_empty() {
        s.push_str("PASS: no headline measure moved past its tolerance\n");
    } else {
        s.push_str(&format!("FAIL: quality dropped in {}\n", failed.join(", ")));
    }
    if r.current_runs != r.baseline_runs {
        s.push_str(&format!(
            "note: the folders hold different numbers of runs ({} against {})\n",
            r.current_runs, r.baseline_runs
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::tables::{Col, Table};

    fn runs(s_seg: &[f64]) -> DataFrame {
        Table::new()
            .col("mean_s_seg", Col::F64(s_seg.to_vec()))
            .col("bas_music_to_motion", Col::F64(vec![0.2; s_seg.len()]))
            .to_frame(false)
            .unwrap()
    }

    #[test]
    fn same_passes_and_worse_fails() {
        let s = CheckSettings::default();
        let a = runs(&[1.9, 1.8]);
        let r = compare(&a, &a, &s);
        assert!(r.passed());
        let b = runs(&[1.7, 1.6]);
        let r = compare(&a, &b, &s);
        assert!(!r.passed());
        let text = render_text(&r, "a", "b");
        assert!(text.contains("mean_s_seg") && text.contains("DROP") && text.contains("FAIL"), "{text}");
        // Better is fine.
        assert!(compare(&b, &a, &s).passed());
    }

    #[test]
    fn a_fall_in_hit_rate_or_a_rise_in_regret_fails() {
        let s = CheckSettings::default();
        let t = |hit: f64, regret: f64| {
            Table::new()
                .col("hit_5", Col::F64(vec![hit; 4]))
                .col("regret_5", Col::F64(vec![regret; 4]))
                .to_frame(false)
                .unwrap()
        };
        assert!(compare(&t(0.6, 0.5), &t(0.55, 0.6), &s).passed());
        let r = compare(&t(0.6, 0.5), &t(0.45, 0.5), &s);
        assert!(!r.passed() && r.rows.iter().any(|x| x.measure == "hit_5" && x.status == Status::Drop));
        let r = compare(&t(0.6, 0.5), &t(0.6, 0.8), &s);
        assert!(!r.passed() && r.rows.iter().any(|x| x.measure == "regret_5" && x.status == Status::Drop));
    }

    #[test]
    fn unknown_measures_are_rejected() {
        let err = toml::from_str::<CheckSettings>("mean_sseg = { max_drop = 0.1 }").unwrap_err().to_string();
        assert!(err.contains("mean_sseg"), "{err}");
        let err = toml::from_str::<CheckSettings>("mean_s_seg = { max_dorp = 0.1 }").unwrap_err().to_string();
        assert!(err.contains("max_dorp"), "{err}");
    }
}
