//! Candidate search on the bundled salsa sample: the invariants of Eq. 1 and 3, the Fig. 4
//! behaviour, and relevance feedback helping a target seeker.

mod common;

use choreo::features::SegmentMeasure;
use choreo::search::users::{Policy, ScriptedRound, TargetSpec};
use choreo::search::{run_session, Schedule, SearchSettings};

fn seeker() -> Policy {
    Policy::Target { target: TargetSpec::Random, likes: 1, temperature: 0.0, reject_rest: true }
}

fn nobody_likes(rounds: usize) -> Policy {
    Policy::Scripted { rounds: vec![ScriptedRound::default(); rounds] }
}

#[test]
fn rounds_show_distinct_candidates_and_never_repeat_excluded_ones() {
    let db = common::sample_db();
    let settings = SearchSettings { rounds: 10, ..Default::default() };
    for seed in 0..5 {
        let rounds = run_session(db, &settings, 0.4, &seeker(), seed, None).unwrap();
        assert_eq!(rounds.len(), 10);
        let mut seen = std::collections::BTreeSet::new();
        for r in &rounds {
            assert_eq!(r.candidates.len(), 6);
            let mut c = r.candidates.clone();
            c.sort_unstable();
            c.dedup();
            assert_eq!(c.len(), 6, "a candidate twice in round {}: {:?}", r.round, r.candidates);
            for x in &r.candidates {
                assert!(seen.insert(*x), "segment {x} shown again in round {} (exclusion is on)", r.round);
            }
            // The seeker likes exactly one and rejects the rest.
            assert_eq!(r.liked.len(), 1);
            assert_eq!(r.rejected.len(), 5);
        }
    }
}

#[test]
fn rho_one_ranks_purely_by_music_fit() {
    let db = common::sample_db();
    let t = db.features();
    let pct = 0.8;
    let mut settings = SearchSettings { rounds: 4, rho: Schedule::Constant { value: 1.0 }, ..Default::default() };
    settings.rocchio.disabled = true;
    let rounds = run_session(db, &settings, pct, &seeker(), 3, None).unwrap();
    let rel: Vec<f64> = t.intensity_percentile.iter().map(|&p| choreo::features::rel(pct, p)).collect();
    let mut order: Vec<usize> = (0..rel.len()).collect();
    order.sort_by(|&a, &b| rel[b].total_cmp(&rel[a]).then(a.cmp(&b)));
    let shown: Vec<usize> = rounds.iter().flat_map(|r| r.candidates.iter().copied()).collect();
    assert_eq!(shown, order[..shown.len()].to_vec());
}

#[test]
fn tau_one_without_likes_is_greedy_max_min_distance() {
    let db = common::sample_db();
    let t = db.features();
    let m = t.measure();
    let settings = SearchSettings { rounds: 2, rho: Schedule::Constant { value: 0.0 }, tau: Schedule::Constant { value: 1.0 }, ..Default::default() };
    let rounds = run_session(db, &settings, 0.5, &nobody_likes(2), 0, None).unwrap();
    let mut excluded = std::collections::BTreeSet::new();
    for r in &rounds {
        // Recompute the greedy choice independently: first the lowest id (all scores tie at 0),
        // then each pick maximises the minimum D to the picks so far (ties to the lower id).
        let pool: Vec<usize> = (0..db.segments.len()).filter(|s| !excluded.contains(s)).collect();
        let mut picks = vec![pool[0]];
        while picks.len() < 6 {
            let best = pool
                .iter()
                .filter(|s| !picks.contains(s))
                .map(|&s| (s, picks.iter().map(|&p| m.dist(s, p)).fold(f64::INFINITY, f64::min)))
                .fold(None, |b: Option<(usize, f64)>, (s, d)| if b.is_none_or(|(_, bd)| d > bd) { Some((s, d)) } else { b });
            picks.push(best.unwrap().0);
        }
        assert_eq!(r.candidates, picks, "round {}", r.round);
        excluded.extend(r.candidates.iter().copied());
    }
}

#[test]
fn the_same_seed_gives_the_same_rounds() {
    let db = common::sample_db();
    let settings = SearchSettings::default();
    let a = run_session(db, &settings, 0.3, &seeker(), 11, None).unwrap();
    let b = run_session(db, &settings, 0.3, &seeker(), 11, None).unwrap();
    assert_eq!(a, b);
    let noisy = Policy::Target { target: TargetSpec::Random, likes: 2, temperature: 0.2, reject_rest: true };
    let c = run_session(db, &settings, 0.3, &noisy, 5, None).unwrap();
    let d = run_session(db, &settings, 0.3, &noisy, 5, None).unwrap();
    assert_eq!(c, d);
    let e = run_session(db, &settings, 0.3, &seeker(), 12, None).unwrap();
    assert_ne!(a, e, "a different seed draws a different target");
}

/// Mean over seeds of each round's diversity.
fn mean_diversity(settings: &SearchSettings, seeds: u64) -> Vec<f64> {
    let db = common::sample_db();
    let mut sums = vec![0.0; settings.rounds];
    for seed in 0..seeds {
        let rounds = run_session(db, settings, (seed as f64 * 0.37) % 1.0, &seeker(), seed, None).unwrap();
        for r in &rounds {
            sums[r.round] += r.diversity;
        }
    }
    sums.iter().map(|s| s / seeds as f64).collect()
}

#[test]
fn diversity_falls_as_tau_falls() {
    // The paper's Fig. 4: with a decreasing tau the candidates converge over the first rounds.
    let falling = SearchSettings { rounds: 6, tau: Schedule::Linear { start: 1.0, end: 0.0, rounds: 3 }, ..Default::default() };
    let d = mean_diversity(&falling, 12);
    println!("diversity per round (tau 1 -> 0 over 3 rounds): {d:.3?}");
    assert!(d[3] < d[0], "diversity at round 3 ({:.3}) is not below round 0 ({:.3})", d[3], d[0]);
    // With tau held at 1 the candidates stay diverse.
    let constant = SearchSettings { rounds: 6, tau: Schedule::Constant { value: 1.0 }, ..Default::default() };
    let c = mean_diversity(&constant, 12);
    println!("diversity per round (tau = 1): {c:.3?}");
    assert!(c[3] > d[3], "tau = 1 keeps candidates more diverse at round 3 ({:.3} vs {:.3})", c[3], d[3]);
}

/// Rounds until the target (or a segment within the radius) is shown, R + 1 when never.
fn rounds_to_target(settings: &SearchSettings, seeds: u64) -> f64 {
    let db = common::sample_db();
    let mut total = 0.0;
    for seed in 0..seeds {
        let rounds = run_session(db, settings, (seed as f64 * 0.61) % 1.0, &seeker(), 100 + seed, None).unwrap();
        let found = rounds.iter().position(|r| r.target_found == Some(true)).map(|i| i + 1).unwrap_or(settings.rounds + 1);
        total += found as f64;
    }
    total / seeds as f64
}

#[test]
fn feedback_finds_the_target_sooner_than_ignoring_it() {
    let with = SearchSettings { rounds: 10, ..Default::default() };
    let mut without = SearchSettings { rounds: 10, rho: Schedule::Constant { value: 1.0 }, ..Default::default() };
    without.rocchio.disabled = true;
    let a = rounds_to_target(&with, 40);
    let b = rounds_to_target(&without, 40);
    println!("mean rounds to target over 40 targets: with feedback {a:.2}, feedback ignored (rho = 1, no Rocchio) {b:.2}");
    assert!(a < b, "feedback ({a:.2} rounds) is not faster than no feedback ({b:.2})");
}
