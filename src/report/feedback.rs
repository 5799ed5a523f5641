//! Learned against Rocchio: when an experiment's search arms use both feedback kinds, the
//! questions of a learned search answered in one table (`feedback`, the comparisons table's
//! columns, `user` naming the users pooled) and one section of index.md.
//!
//! How it is decided (held out when the experiment selects on even seeds):
//!
//! 1. For each feedback kind, its rho (among its search arms) is the one with the lowest mean
//!    regret@5 pooled over the outside-taste users (`kind = "table"`) on the even seeds.
//! 2. On the odd seeds, pooled over the outside-taste users, hit@5 and regret@5 of the learned
//!    arm against: `random_music` (its own twin), Rocchio (its chosen arm) and `no_feedback`
//!    (its own twin: the search without learning). The interval bootstraps over clusters (a
//!    taste on a track), as every comparison does.
//! 3. The same differences for each outside taste alone, and for the users who are not outside
//!    tastes: a seeker by the system's D against Rocchio (what Rocchio is built for), the
//!    noise user against `random` (a learner must not learn noise).
//!
//! Reads only the sessions of [`super::comparisons::sessions`] and the runs table's `taste`.

use std::collections::BTreeMap;

use super::comparisons::{ArmKey, Comparison, Metric, Sessions};
use crate::util::stats::{Interval, cluster_bootstrap_mean};

/// The search arm of each feedback kind chosen on the choosing seeds (lowest mean regret@5
/// pooled over `users`).
fn chosen(s: &Sessions, kind: &str, users: &[String], choose: &dyn Fn(i64) -> bool) -> Option<ArmKey> {
    let arms: Vec<&ArmKey> = s.arms.iter().filter(|a| !a.is_baseline() && a.feedback == kind).collect();
    arms.into_iter()
        .filter_map(|a| {
            let v: Vec<f64> = users
                .iter()
                .filter_map(|u| s.by.get(&(a.clone(), u.clone())))
                .flat_map(|m| m.iter().filter(|(k, _)| choose(k.1)).map(|(_, x)| x.value(Metric::Regret(5))))
                .filter(|x| x.is_finite())
                .collect();
            crate::util::mean(&v).map(|m| (a, m))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.rho.cmp(&b.0.rho)))
        .map(|(a, _)| a.clone())
}

/// The paired difference of `arm` and `reference` over `users`' sessions on the reporting
/// seeds, bootstrapped over clusters.
#[allow(clippy::too_many_arguments)]
fn paired(
    s: &Sessions,
    users: &[String],
    label: &str,
    arm: &ArmKey,
    reference: &ArmKey,
    metric: (&str, Metric),
    report: &dyn Fn(i64) -> bool,
    draws: usize,
) -> Option<Comparison> {
    let (mut d, mut av, mut bv, mut cl) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for u in users {
        let (Some(a), Some(b)) = (s.by.get(&(arm.clone(), u.clone())), s.by.get(&(reference.clone(), u.clone())))
        else {
            continue;
        };
        for (key, sa) in a {
            let Some(sb) = b.get(key).filter(|_| report(key.1)) else { continue };
            let (x, y) = (sa.value(metric.1), sb.value(metric.1));
            if x.is_finite() && y.is_finite() {
                d.push(x - y);
                av.push(x);
                bv.push(y);
                cl.push(sa.cluster);
            }
        }
    }
    if d.is_empty() {
        return None;
    }
    let seed = crate::util::KeyHasher::new()
        .add("users", label.as_bytes())
        .add("metric", metric.0.as_bytes())
        .add("arm", arm.label.as_bytes())
        .add("rho", arm.rho.as_bytes())
        .add("reference", reference.label.as_bytes())
        .add("reference-rho", reference.rho.as_bytes())
        .finish();
    let seed = u64::from_str_radix(&seed[..16], 16).unwrap_or(0);
    let (Interval { mean, lo, hi, n }, clusters) = cluster_bootstrap_mean(&d, &cl, draws, seed);
    Some(Comparison {
        metric: metric.0.to_string(),
        schedule: arm.label.clone(),
        tau: arm.tau.clone(),
        rho: arm.rho.clone(),
        user: label.to_string(),
        reference: format!("{} (rho {})", reference.label, reference.rho),
        diff: mean,
        lo,
        hi,
        pairs: n,
        clusters,
        arm_mean: crate::util::mean(&av).unwrap_or(f64::NAN),
        reference_mean: crate::util::mean(&bv).unwrap_or(f64::NAN),
    })
}

/// The twin baseline of `arm` named `baseline` (`random_music`, `no_feedback`).
fn twin<'a>(s: &'a Sessions, arm: &ArmKey, baseline: &str) -> Option<&'a ArmKey> {
    let label = super::comparisons::arm_label(baseline, &arm.label);
    s.arms.iter().find(|a| a.schedule == baseline && a.label == label && a.rho == arm.rho)
}

/// The rows, when the experiment has search arms of both kinds (empty otherwise). `tastes`:
/// each user's taste as the runs table describes it.
pub fn summary(s: &Sessions, tastes: &BTreeMap<String, String>, draws: usize, held_out: bool) -> Vec<Comparison> {
    let choose = move |seed: i64| !held_out || seed % 2 == 0;
    let report = move |seed: i64| !held_out || seed % 2 != 0;
    let outside: Vec<String> =
        s.users.iter().filter(|u| tastes.get(*u).is_some_and(|t| t.starts_with("table "))).cloned().collect();
    let (Some(learned), Some(rocchio)) =
        (chosen(s, "learned", &outside, &choose), chosen(s, "rocchio", &outside, &choose))
    else {
        return Vec::new();
    };
    let metrics = [("hit@5", Metric::Hit(5)), ("regret@5", Metric::Regret(5))];
    let mut rows = Vec::new();
    let compare =
        |rows: &mut Vec<Comparison>, users: &[String], label: &str, arm: &ArmKey, reference: Option<&ArmKey>| {
            if let Some(r) = reference {
                for m in metrics {
                    rows.extend(paired(s, users, label, arm, r, m, &report, draws));
                }
            }
        };
    let pooled = "outside tastes (pooled)";
    compare(&mut rows, &outside, pooled, &learned, twin(s, &learned, "random_music"));
    compare(&mut rows, &outside, pooled, &learned, Some(&rocchio));
    compare(&mut rows, &outside, pooled, &learned, twin(s, &learned, "no_feedback"));
    // Rocchio against its own twin, for scale.
    compare(&mut rows, &outside, pooled, &rocchio, twin(s, &rocchio, "random_music"));
    for u in &outside {
        compare(&mut rows, std::slice::from_ref(u), u, &learned, twin(s, &learned, "random_music"));
    }
    let random = s.arms.iter().find(|a| a.schedule == "random").cloned();
    for u in s.users.iter().filter(|u| !outside.contains(u)) {
        let t = tastes.get(u).map(String::as_str).unwrap_or("");
        if t.contains("the system's D") {
            compare(&mut rows, std::slice::from_ref(u), u, &learned, Some(&rocchio));
        } else if t.starts_with("noise") {
            compare(&mut rows, std::slice::from_ref(u), u, &learned, random.as_ref());
            compare(&mut rows, std::slice::from_ref(u), u, &rocchio, random.as_ref());
        }
    }
    rows
}

/// The index.md section (empty without rows).
pub fn index_md(rows: &[Comparison], held_out: bool) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let mut out = String::from("## Learned against Rocchio\n\n");
    out.push_str(if held_out {
        "Each feedback kind's rho chosen on the even seeds (lowest regret@5 pooled over the outside tastes); \
         every difference below on the odd seeds, with its 95 % interval over clusters (a taste on a track).\n\n"
    } else {
        "Each feedback kind's rho chosen and reported on all seeds.\n\n"
    });
    out.push_str("| users | metric | arm | against | difference [95 %] | pairs / clusters | arm | reference |\n");
    out.push_str("|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let strong = if r.excludes_zero() { "**" } else { "" };
        out.push_str(&format!(
            "| {} | {} | {} (rho {}) | {} | {strong}{:+.3} [{:+.3}, {:+.3}]{strong} | {} / {} | {:.3} | {:.3} |\n",
            r.user,
            r.metric,
            r.schedule,
            r.rho,
            r.reference,
            r.diff,
            r.lo,
            r.hi,
            r.pairs,
            r.clusters,
            r.arm_mean,
            r.reference_mean
        ));
    }
    out.push('\n');
    out
}
