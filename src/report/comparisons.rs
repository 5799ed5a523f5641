//! Paired comparisons of an experiment: every arm (a tau schedule at a rho, or a baseline)
//! against its references over the same (track, seed, part) sessions of the same user, as the
//! mean paired difference with a 95 % percentile-bootstrap interval over those pairs.
//!
//! A session is scored in the user's own utility (see [`crate::search::users`]): `hit@r`
//! (something in the top 1 % by the utility shown by round r) and `regret@r` (best utility in
//! the database minus the best shown by round r, z units), at r = 1, 3, 5 and the last round;
//! and by its final diversity (mean pairwise D of the last round). References: `random` and
//! `music_fit` pair with every arm that is not themselves; `no_feedback` pairs with each
//! schedule at its own tau and rho; `raw_sim` (added whenever the grid has both) pairs each
//! schedule run with max Sim normalised with the schedule of the same tau and rho run raw, the
//! `normalize_sim` ablation. Each interval's resamples are seeded from what it compares,
//! so the table has the same bytes whatever the thread count.
//!
//! Reads only the merged `runs` and `rounds` tables (plain data).

use std::collections::BTreeMap;

use anyhow::Result;
use polars::prelude::DataFrame;
use rayon::prelude::*;

use super::tables::{Col, Table, column_f64, column_str};
use crate::util::stats::{Interval, cluster_bootstrap_mean};

/// The metrics compared, in table order: name and what it reads.
pub fn metric_names(last_round: usize) -> Vec<(String, Metric)> {
    let mut v = Vec::new();
    for r in [1, 3, 5] {
        v.push((format!("hit@{r}"), Metric::Hit(r)));
    }
    v.push(("hit@last".to_string(), Metric::Hit(last_round)));
    for r in [1, 3, 5] {
        v.push((format!("regret@{r}"), Metric::Regret(r)));
    }
    v.push(("regret@last".to_string(), Metric::Regret(last_round)));
    v.push(("regret_pct@5".to_string(), Metric::RegretPct(5)));
    v.push(("regret_pct@last".to_string(), Metric::RegretPct(last_round)));
    v.push(("mean_rel".to_string(), Metric::MeanRel));
    v.push(("final_diversity".to_string(), Metric::FinalDiversity));
    v
}

/// What a metric reads from a session.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Metric {
    /// hit by round r (1-based; the last round when the session is shorter), 0 or 1.
    Hit(usize),
    /// regret by round r.
    Regret(usize),
    /// The percent of the database better than the best shown by round r.
    RegretPct(usize),
    /// The mean music fit of everything shown (all rounds).
    MeanRel,
    FinalDiversity,
}

/// One session's rounds, as the report needs them.
#[derive(Clone, Debug, Default)]
pub struct SessionScores {
    pub hit: Vec<f64>,
    pub regret: Vec<f64>,
    pub regret_pct: Vec<f64>,
    pub mean_rel: Vec<f64>,
    pub diversity: Vec<f64>,
    /// The independent unit the session belongs to: sessions that share a taste and a track
    /// (by the user's `taste_unit`: the track; the track and seed; or the session itself).
    pub cluster: u64,
}

impl SessionScores {
    pub fn value(&self, m: Metric) -> f64 {
        let at = |v: &[f64], r: usize| if v.is_empty() { f64::NAN } else { v[r.clamp(1, v.len()) - 1] };
        match m {
            Metric::Hit(r) => at(&self.hit, r),
            Metric::Regret(r) => at(&self.regret, r),
            Metric::RegretPct(r) => at(&self.regret_pct, r),
            Metric::MeanRel => crate::util::mean(&self.mean_rel).unwrap_or(f64::NAN),
            Metric::FinalDiversity => self.diversity.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// An arm's identity: its label (`exp`, `random`, `no_feedback(exp)`), the schedule name of
/// the runs table, the tau label and the rho label.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ArmKey {
    pub label: String,
    pub schedule: String,
    pub tau: String,
    pub rho: String,
    /// Whether max Sim was normalised over the pool.
    pub normalize_sim: bool,
    /// The feedback kind (`rocchio`, `learned`; empty for baselines without one, and in
    /// tables written before the learned feedback).
    pub feedback: String,
}

impl ArmKey {
    pub fn is_baseline(&self) -> bool {
        matches!(self.schedule.as_str(), "random" | "music_fit" | "no_feedback" | "random_music")
    }
}

/// The label of an arm in tables and legends.
pub fn arm_label(schedule: &str, schedule_of: &str) -> String {
    if matches!(schedule, "no_feedback" | "random_music") && !schedule_of.is_empty() {
        format!("{schedule}({schedule_of})")
    } else {
        schedule.to_string()
    }
}

/// The cluster of a session: what it shares its taste with (see [`SessionScores::cluster`]).
pub fn cluster_of(taste_unit: &str, user: &str, music: &str, seed: i64, part: u32) -> u64 {
    let key = match taste_unit {
        "fixed" => format!("{user}|{music}"),
        "seed" => format!("{user}|{music}|{seed}"),
        _ => format!("{user}|{music}|{seed}|{part}"),
    };
    crate::util::fnv1a(&key)
}

/// Every session of the experiment: (arm, user) -> (track, seed, part) -> scores; arms in the
/// order they first appear in the runs table (grid order).
pub struct Sessions {
    pub arms: Vec<ArmKey>,
    pub users: Vec<String>,
    pub by: BTreeMap<(ArmKey, String), BTreeMap<(String, i64, u32), SessionScores>>,
}

/// Reads the sessions from the merged tables.
pub fn sessions(runs: &DataFrame, rounds: &DataFrame) -> Result<Sessions> {
    let run = column_f64(runs, "run")?;
    let sched = column_str(runs, "schedule")?;
    let of = column_str(runs, "schedule_of").unwrap_or_else(|_| sched.clone());
    let tau = column_str(runs, "tau")?;
    let rho = column_str(runs, "rho")?;
    let user = column_str(runs, "user")?;
    let music = column_str(runs, "music")?;
    let seed = column_f64(runs, "seed")?;
    let norm = column_f64(runs, "normalize_sim").unwrap_or_else(|_| vec![0.0; run.len()]);
    let feedback = column_str(runs, "feedback").unwrap_or_else(|_| vec![String::new(); run.len()]);
    // Tables written before tastes were clustered: every session its own unit.
    let unit = column_str(runs, "taste_unit").unwrap_or_else(|_| vec!["session".to_string(); run.len()]);
    let mut arms: Vec<ArmKey> = Vec::new();
    let mut users: Vec<String> = Vec::new();
    let mut of_run: BTreeMap<u32, (ArmKey, String, String, i64, String)> = BTreeMap::new();
    for i in 0..run.len() {
        let key = ArmKey {
            label: arm_label(&sched[i], &of[i]),
            schedule: sched[i].clone(),
            tau: tau[i].clone(),
            rho: rho[i].clone(),
            normalize_sim: norm[i] == 1.0,
            feedback: feedback[i].clone(),
        };
        if !arms.contains(&key) {
            arms.push(key.clone());
        }
        if !users.contains(&user[i]) {
            users.push(user[i].clone());
        }
        of_run.insert(run[i] as u32, (key, user[i].clone(), music[i].clone(), seed[i] as i64, unit[i].clone()));
    }
    let r_run = column_f64(rounds, "run")?;
    let r_part = column_f64(rounds, "part")?;
    let r_hit = column_f64(rounds, "hit").unwrap_or_else(|_| vec![f64::NAN; r_run.len()]);
    let r_regret = column_f64(rounds, "regret").unwrap_or_else(|_| vec![f64::NAN; r_run.len()]);
    let r_pct = column_f64(rounds, "regret_pct").unwrap_or_else(|_| vec![f64::NAN; r_run.len()]);
    let r_rel = column_f64(rounds, "mean_rel").unwrap_or_else(|_| vec![f64::NAN; r_run.len()]);
    let r_div = column_f64(rounds, "diversity")?;
    let mut by: BTreeMap<(ArmKey, String), BTreeMap<(String, i64, u32), SessionScores>> = BTreeMap::new();
    // The rounds table is sorted by run, part, round.
    for i in 0..r_run.len() {
        let Some((arm, u, m, s, unit)) = of_run.get(&(r_run[i] as u32)) else { continue };
        let part = r_part[i] as u32;
        let e = by
            .entry((arm.clone(), u.clone()))
            .or_default()
            .entry((m.clone(), *s, part))
            .or_insert_with(|| SessionScores { cluster: cluster_of(unit, u, m, *s, part), ..Default::default() });
        e.hit.push(r_hit[i]);
        e.regret.push(r_regret[i]);
        e.regret_pct.push(r_pct[i]);
        e.mean_rel.push(r_rel[i]);
        e.diversity.push(r_div[i]);
    }
    Ok(Sessions { arms, users, by })
}

/// One row of the `comparisons` table.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub metric: String,
    /// The arm's label (`exp`, `music_fit`, `no_feedback(exp)`).
    pub schedule: String,
    pub tau: String,
    pub rho: String,
    pub user: String,
    pub reference: String,
    /// Mean over pairs of arm minus reference, with its 95 % bootstrap interval.
    pub diff: f64,
    pub lo: f64,
    pub hi: f64,
    pub pairs: usize,
    /// Independent units the pairs fall in (the bootstrap resamples these).
    pub clusters: usize,
    pub arm_mean: f64,
    pub reference_mean: f64,
}

impl Comparison {
    pub fn excludes_zero(&self) -> bool {
        self.lo > 0.0 || self.hi < 0.0
    }
}

/// The reference arm of `arm` for `reference`, if the experiment has one.
fn reference_of<'a>(arms: &'a [ArmKey], arm: &ArmKey, reference: &str) -> Option<&'a ArmKey> {
    if arm.schedule == reference {
        return None;
    }
    match reference {
        "no_feedback" | "raw_sim" if arm.is_baseline() => None,
        "raw_sim" if !arm.normalize_sim => None,
        "raw_sim" => arms.iter().find(|a| !a.is_baseline() && !a.normalize_sim && a.tau == arm.tau && a.rho == arm.rho),
        // The arm's own twin where it has one (a twin per feedback kind), else the one of its
        // tau and rho (twins are made once per distinct tau and rho).
        "no_feedback" => arms
            .iter()
            .find(|a| {
                a.schedule == "no_feedback" && a.label == arm_label("no_feedback", &arm.label) && a.rho == arm.rho
            })
            .or_else(|| {
                arms.iter().find(|a| {
                    a.schedule == "no_feedback" && a.tau == arm.tau && a.rho == arm.rho && a.feedback == arm.feedback
                })
            }),
        "random_music" if arm.is_baseline() => None,
        "random_music" => arms.iter().find(|a| {
            a.schedule == "random_music" && a.label == arm_label("random_music", &arm.label) && a.rho == arm.rho
        }),
        other => arms.iter().find(|a| a.schedule == other),
    }
}

/// The references to compare with: the configured baselines, and `raw_sim` when some schedule
/// with max Sim normalised has a raw twin of the same tau and rho.
pub fn references_for(s: &Sessions, configured: &[String]) -> Vec<String> {
    let mut out = configured.to_vec();
    if s.arms.iter().any(|a| reference_of(&s.arms, a, "raw_sim").is_some()) {
        out.push("raw_sim".into());
    }
    out
}

/// Every comparison, in order: metric, arm (grid order), user, reference.
pub fn compare(s: &Sessions, references: &[String], last_round: usize, draws: usize) -> Vec<Comparison> {
    compare_on(s, references, last_round, draws, |_| true)
}

/// The comparisons over the sessions whose seed `keep` accepts (a held-out half).
pub fn compare_on(
    s: &Sessions,
    references: &[String],
    last_round: usize,
    draws: usize,
    keep: impl Fn(i64) -> bool + Sync,
) -> Vec<Comparison> {
    let metrics = metric_names(last_round);
    let mut cells = Vec::new();
    for (mname, metric) in &metrics {
        for arm in &s.arms {
            for user in &s.users {
                for reference in references {
                    if let Some(r) = reference_of(&s.arms, arm, reference) {
                        cells.push((mname.clone(), *metric, arm.clone(), user.clone(), reference.clone(), r.clone()));
                    }
                }
            }
        }
    }
    cells
        .par_iter()
        .filter_map(|(mname, metric, arm, user, reference, rarm)| {
            let a = s.by.get(&(arm.clone(), user.clone()))?;
            let b = s.by.get(&(rarm.clone(), user.clone()))?;
            let (mut diffs, mut av, mut bv, mut cl) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for (key, sa) in a {
                if !keep(key.1) {
                    continue;
                }
                let Some(sb) = b.get(key) else { continue };
                let (x, y) = (sa.value(*metric), sb.value(*metric));
                if x.is_finite() && y.is_finite() {
                    diffs.push(x - y);
                    av.push(x);
                    bv.push(y);
                    cl.push(sa.cluster);
                }
            }
            if diffs.is_empty() {
                return None;
            }
            let seed = crate::util::KeyHasher::new()
                .add("metric", mname.as_bytes())
                .add("arm", arm.label.as_bytes())
                .add("rho", arm.rho.as_bytes())
                .add("user", user.as_bytes())
                .add("reference", reference.as_bytes())
                .finish();
            let seed = u64::from_str_radix(&seed[..16], 16).unwrap_or(0);
            let (Interval { mean, lo, hi, n }, clusters) = cluster_bootstrap_mean(&diffs, &cl, draws, seed);
            Some(Comparison {
                metric: mname.clone(),
                schedule: arm.label.clone(),
                tau: arm.tau.clone(),
                rho: arm.rho.clone(),
                user: user.clone(),
                reference: reference.clone(),
                diff: mean,
                lo,
                hi,
                pairs: n,
                clusters,
                arm_mean: crate::util::mean(&av).unwrap_or(f64::NAN),
                reference_mean: crate::util::mean(&bv).unwrap_or(f64::NAN),
            })
        })
        .collect()
}

/// The `comparisons` table.
pub fn table(rows: &[Comparison]) -> Table {
    let s = |g: fn(&Comparison) -> &str| Col::Str(rows.iter().map(|r| g(r).to_string()).collect());
    let f = |g: fn(&Comparison) -> f64| Col::F64(rows.iter().map(g).collect());
    Table::new()
        .col("metric", s(|r| &r.metric))
        .col("schedule", s(|r| &r.schedule))
        .col("tau", s(|r| &r.tau))
        .col("rho", s(|r| &r.rho))
        .col("user", s(|r| &r.user))
        .col("reference", s(|r| &r.reference))
        .col("diff", f(|r| r.diff))
        .col("lo", f(|r| r.lo))
        .col("hi", f(|r| r.hi))
        .col("pairs", Col::U32(rows.iter().map(|r| r.pairs as u32).collect()))
        .col("clusters", Col::U32(rows.iter().map(|r| r.clusters as u32).collect()))
        .col("arm_mean", f(|r| r.arm_mean))
        .col("reference_mean", f(|r| r.reference_mean))
        .col("excludes_zero", Col::Bool(rows.iter().map(|r| r.excludes_zero()).collect()))
}

fn fmt_diff(c: &Comparison) -> String {
    format!("{:+.3} [{:+.3}, {:+.3}]", c.diff, c.lo, c.hi)
}

/// A table cell: the difference with its interval and (pairs / clusters), bold when the
/// interval excludes 0.
fn cell(c: Option<&Comparison>) -> String {
    match c {
        Some(c) if c.excludes_zero() => format!("**{}** ({} / {})", fmt_diff(c), c.pairs, c.clusters),
        Some(c) => format!("{} ({} / {})", fmt_diff(c), c.pairs, c.clusters),
        None => "-".into(),
    }
}

/// Whether a comparison's interval says the arm is better (hit up, regret down) or worse.
fn better(c: &Comparison) -> bool {
    if c.metric.starts_with("hit") { c.lo > 0.0 } else { c.hi < 0.0 }
}
fn worse(c: &Comparison) -> bool {
    if c.metric.starts_with("hit") { c.hi < 0.0 } else { c.lo > 0.0 }
}

/// One user's best arm, chosen on one half of the seeds and reported on the other.
#[derive(Clone, Debug, PartialEq)]
pub struct Selected {
    pub user: String,
    pub arm: String,
    pub rho: String,
    /// How many arms it was chosen from.
    pub arms_compared: usize,
    /// Its mean regret@5 on the seeds it was chosen on.
    pub chosen_mean: f64,
    /// Whether it was chosen on the even seeds and reported on the odd (else: all seeds both).
    pub held_out: bool,
    /// Its comparisons with every reference, on the reporting seeds.
    pub rows: Vec<Comparison>,
}

/// For each user with a utility, the search arm (a schedule at a rho) with the lowest mean
/// regret@5 on the even seeds (all seeds when `held_out` is false), and its comparisons with
/// every reference on the odd seeds (all seeds).
pub fn select_best(
    s: &Sessions,
    references: &[String],
    last_round: usize,
    draws: usize,
    held_out: bool,
) -> Vec<Selected> {
    let choose = |seed: i64| !held_out || seed % 2 == 0;
    let report = |seed: i64| !held_out || seed % 2 != 0;
    let mut out = Vec::new();
    for u in &s.users {
        let candidates: Vec<&ArmKey> =
            s.arms.iter().filter(|a| !a.is_baseline() && s.by.contains_key(&((*a).clone(), u.clone()))).collect();
        let mean_of = |a: &ArmKey| {
            let v: Vec<f64> = s.by[&(a.clone(), u.clone())]
                .iter()
                .filter(|(k, _)| choose(k.1))
                .map(|(_, x)| x.value(Metric::Regret(5)))
                .filter(|x| x.is_finite())
                .collect();
            crate::util::mean(&v)
        };
        let best = candidates
            .iter()
            .filter_map(|a| mean_of(a).map(|m| (*a, m)))
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.label.cmp(&b.0.label)).then(a.0.rho.cmp(&b.0.rho)));
        let Some((arm, chosen_mean)) = best else { continue };
        // The comparisons of that arm alone, with its references, on the reporting seeds.
        let keep: Vec<ArmKey> = s.arms.iter().filter(|a| *a == arm || a.is_baseline()).cloned().collect();
        let sub = Sessions {
            arms: keep.clone(),
            users: vec![u.clone()],
            by: s
                .by
                .iter()
                .filter(|((a, uu), _)| uu == u && keep.contains(a))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
        };
        let rows: Vec<Comparison> = compare_on(&sub, references, last_round, draws, report)
            .into_iter()
            .filter(|c| c.schedule == arm.label && c.rho == arm.rho)
            .collect();
        out.push(Selected {
            user: u.clone(),
            arm: arm.label.clone(),
            rho: arm.rho.clone(),
            arms_compared: candidates.len(),
            chosen_mean,
            held_out,
            rows,
        });
    }
    out
}

/// The comparisons section of `index.md`: for each reference, a table of hit@5 and regret@5
/// per arm and user, then plain sentences on which differences exclude 0 (beside how many were
/// computed), and the answer: each user's best arm, chosen and reported as [`select_best`] says.
pub fn index_md(rows: &[Comparison], references: &[String], selected: &[Selected]) -> String {
    let mut md = String::new();
    if rows.is_empty() {
        return md;
    }
    md.push_str("## Does the search find what each user wants? Paired comparisons\n\n");
    md.push_str(
        "Each cell: mean paired difference (arm minus reference) over (track, seed, part) sessions of \
        the same user with the same hidden taste, ",
    );
    md.push_str(
        "with its 95 % cluster-bootstrap interval and (pairs / clusters): sessions that share a taste \
        and a track are one cluster, resampled together, ",
    );
    md.push_str(
        "so the interval counts independent tastes and tracks, not sessions. hit@5: something in the \
        top 1 % of the database by the user's own utility shown in the first 5 rounds (higher is better); ",
    );
    md.push_str(
        "regret@5: best utility in the database minus the best shown by round 5, in the utility's z \
        units (lower is better); regret_pct@5 (in the CSV): the percent of the database better than the best \
        shown. Bold: the interval excludes 0. ",
    );
    md.push_str(
        "Every metric at rounds 1, 3, 5 and the last, the music fit shown (mean_rel) and final \
        diversity are in [comparisons.csv](comparisons.csv).",
    );
    let half: Vec<(f64, usize, usize)> =
        rows.iter().filter(|c| c.metric == "hit@5").map(|c| (0.5 * (c.hi - c.lo), c.pairs, c.clusters)).collect();
    if let Some((w, n, _)) = half.iter().copied().max_by(|a, b| a.0.total_cmp(&b.0)) {
        let fewest = half.iter().map(|h| h.1).min().unwrap_or(n);
        let fewest_clusters = half.iter().map(|h| h.2).min().unwrap_or(0);
        md.push_str(&format!(
            " The widest hit@5 interval has a half-width of {w:.3}; every cell has at least \
            {fewest} pairs in at least {fewest_clusters} clusters."
        ));
    }
    md.push_str("\n\n");
    let get = |m: &str, arm: &str, rho: &str, user: &str, r: &str| {
        rows.iter().find(|c| c.metric == m && c.schedule == arm && c.rho == rho && c.user == user && c.reference == r)
    };
    let mut arms: Vec<(String, String)> = Vec::new();
    let mut users: Vec<String> = Vec::new();
    for c in rows {
        if !arms.contains(&(c.schedule.clone(), c.rho.clone())) {
            arms.push((c.schedule.clone(), c.rho.clone()));
        }
        if !users.contains(&c.user) {
            users.push(c.user.clone());
        }
    }
    for r in references {
        if !rows.iter().any(|c| &c.reference == r) {
            continue;
        }
        md.push_str(&format!("### Against `{r}`\n\n| arm | rho | user | hit@5 | regret@5 |\n|---|---|---|---|---|\n"));
        for (arm, rho) in &arms {
            for u in &users {
                let (h, g) = (get("hit@5", arm, rho, u, r), get("regret@5", arm, rho, u, r));
                if h.is_none() && g.is_none() {
                    continue;
                }
                md.push_str(&format!("| {arm} | {rho} | {u} | {} | {} |\n", cell(h), cell(g)));
            }
        }
        md.push('\n');
        for u in &users {
            let of_user: Vec<&Comparison> = rows
                .iter()
                .filter(|c| &c.reference == r && &c.user == u && (c.metric == "hit@5" || c.metric == "regret@5"))
                .collect();
            if of_user.is_empty() {
                continue;
            }
            let better_ones: Vec<String> = of_user
                .iter()
                .filter(|c| better(c))
                .map(|c| format!("{} of `{}` at rho {} ({})", c.metric, c.schedule, c.rho, fmt_diff(c)))
                .collect();
            let worse_ones: Vec<String> = of_user
                .iter()
                .filter(|c| worse(c))
                .map(|c| format!("{} of `{}` at rho {} ({})", c.metric, c.schedule, c.rho, fmt_diff(c)))
                .collect();
            let total = of_user.len();
            md.push_str(&format!(
                "- User `{u}` against `{r}`: {} of the {total} differences computed are better \
                with an interval that excludes 0",
                better_ones.len()
            ));
            if better_ones.is_empty() {
                md.push('.');
            } else {
                md.push_str(&format!(": {}.", better_ones.join("; ")));
            }
            if worse_ones.is_empty() {
                md.push_str(" None is worse with an interval that excludes 0.");
            } else {
                md.push_str(&format!(" Worse, excluding 0: {}.", worse_ones.join("; ")));
            }
            md.push_str(&format!(
                " The other {} include 0: no difference shown.\n",
                total - better_ones.len() - worse_ones.len()
            ));
        }
        if r == "random_music" {
            let rel: Vec<&Comparison> = rows.iter().filter(|c| &c.reference == r && c.metric == "mean_rel").collect();
            if !rel.is_empty() {
                let lo = rel.iter().map(|c| c.diff).fold(f64::INFINITY, f64::min);
                let hi = rel.iter().map(|c| c.diff).fold(f64::NEG_INFINITY, f64::max);
                md.push_str(&format!(
                    "- The music fit is matched: the mean rel shown differs from its \
                    `random_music` twin's by {lo:+.4} to {hi:+.4} over the {} arm-user cells.\n",
                    rel.len()
                ));
            }
        }
        md.push('\n');
    }
    md.push_str(&answer_md(selected, references));
    let raw: Vec<&Comparison> =
        rows.iter().filter(|c| c.reference == "raw_sim" && (c.metric == "hit@5" || c.metric == "regret@5")).collect();
    if !raw.is_empty() {
        let b = raw.iter().filter(|c| better(c)).count();
        let w = raw.iter().filter(|c| worse(c)).count();
        md.push_str(&format!(
            "- Max Sim normalised over the pool against raw (same tau, rho, user and sessions): {b} of {} hit@5 \
                and regret@5 differences are better with an interval that excludes 0, {w} worse, the rest show \
                no difference.\n",
            raw.len()
        ));
    }
    md.push('\n');
    md
}

/// The answer: per user, the best arm (chosen as [`Selected`] says) against each reference.
fn answer_md(selected: &[Selected], references: &[String]) -> String {
    let mut md = String::from("### The answer\n\n");
    let Some(first) = selected.first() else { return md };
    if first.held_out {
        md.push_str(&format!(
            "Each user's best arm is the search arm (a schedule at a rho) with the lowest mean \
            regret@5 on the **even seeds**, chosen among {} arms; it is reported here on the **odd seeds** \
            only, so that its interval is not flattered by the noise it was chosen for.\n\n",
            first.arms_compared
        ));
    } else {
        md.push_str(&format!(
            "Each user's best arm is the search arm with the lowest mean regret@5, chosen \
            among {} arms and reported on the same seeds (`select_on = \"all_seeds\"`: the best of many arms \
            looks better than it is; `even_seeds` chooses on one half and reports on the other).\n\n",
            first.arms_compared
        ));
    }
    md.push_str(
        "| user | best arm | rho | against | hit@5 | regret@5 | regret_pct@5 |\n|---|---|---|---|---|---|---|\n",
    );
    for sel in selected {
        for r in references {
            let get = |m: &str| sel.rows.iter().find(|c| c.metric == m && &c.reference == r);
            let (h, g, p) = (get("hit@5"), get("regret@5"), get("regret_pct@5"));
            if h.is_none() && g.is_none() {
                continue;
            }
            md.push_str(&format!(
                "| {} | {} | {} | {r} | {} | {} | {} |\n",
                sel.user,
                sel.arm,
                sel.rho,
                cell(h),
                cell(g),
                cell(p)
            ));
        }
    }
    md.push('\n');
    for sel in selected {
        let of = |r: &str| sel.rows.iter().find(|c| c.metric == "regret@5" && c.reference == r);
        let verdict = |c: &Comparison| {
            if better(c) {
                "better: the interval excludes 0"
            } else if worse(c) {
                "worse: the interval excludes 0"
            } else {
                "no difference shown"
            }
        };
        let parts: Vec<String> = references
            .iter()
            .filter_map(|r| of(r).map(|c| format!("against `{r}` {} ({})", fmt_diff(c), verdict(c))))
            .collect();
        if !parts.is_empty() {
            md.push_str(&format!(
                "- `{}`: `{}` at rho {} (chosen at mean regret@5 {:.3}); regret@5 {}.\n",
                sel.user,
                sel.arm,
                sel.rho,
                sel.chosen_mean,
                parts.join("; ")
            ));
        }
    }
    md.push('\n');
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sessions_of(values: &[(&str, &str, f64)]) -> Sessions {
        let mut arms = Vec::new();
        let mut by: BTreeMap<(ArmKey, String), BTreeMap<(String, i64, u32), SessionScores>> = BTreeMap::new();
        for (k, (arm, user, v)) in values.iter().enumerate() {
            let key = ArmKey {
                label: arm.to_string(),
                schedule: arm.to_string(),
                tau: "t".into(),
                rho: "0.5".into(),
                normalize_sim: false,
                feedback: String::new(),
            };
            if !arms.contains(&key) {
                arms.push(key.clone());
            }
            by.entry((key, user.to_string())).or_default().insert(
                ("m".into(), (k % 50) as i64, 0),
                SessionScores {
                    hit: vec![*v],
                    regret: vec![1.0 - v],
                    diversity: vec![0.5],
                    cluster: (k % 50) as u64,
                    ..Default::default()
                },
            );
        }
        Sessions { arms, users: vec!["u".into()], by }
    }

    #[test]
    fn paired_differences_and_their_intervals() {
        // 50 pairs: the schedule hits in 40, random in 10 of the same sessions.
        let mut v = Vec::new();
        for k in 0..50 {
            v.push(("exp", "u", if k < 40 { 1.0 } else { 0.0 }));
        }
        for k in 0..50 {
            v.push(("random", "u", if k < 10 { 1.0 } else { 0.0 }));
        }
        let s = sessions_of(&v);
        let rows = compare(&s, &["random".to_string()], 1, 2000);
        let hit = rows.iter().find(|c| c.metric == "hit@1" && c.schedule == "exp").unwrap();
        assert_eq!(hit.pairs, 50);
        assert!((hit.diff - 0.6).abs() < 1e-12);
        assert!(hit.lo > 0.4 && hit.hi < 0.8 && hit.excludes_zero(), "{hit:?}");
        let regret = rows.iter().find(|c| c.metric == "regret@1" && c.schedule == "exp").unwrap();
        assert!((regret.diff + 0.6).abs() < 1e-12 && regret.hi < 0.0);
        // Random is not compared with itself; the same bytes twice.
        assert!(!rows.iter().any(|c| c.schedule == "random"));
        assert_eq!(rows, compare(&s, &["random".to_string()], 1, 2000));
        let selected = select_best(&s, &["random".to_string()], 1, 2000, false);
        let md = index_md(&rows, &["random".to_string()], &selected);
        assert!(md.contains("**+0.600") && md.contains("2 of the 2 differences"), "{md}");
        assert!(md.contains("(50 / 50)"), "{md}");
    }
}
