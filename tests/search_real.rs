//! Candidate search on the bundled salsa sample: the invariants of Eq. 1 and 3, the Fig. 4
//! behaviour, and relevance feedback helping a target seeker.

mod common;

use choreo::search::users::{Policy, ScriptedRound, TargetSpace, TargetSpec, UserSpec};
use choreo::search::{Schedule, SearchSettings, TermScale};
use choreo::session::simulate::run_session;

fn seeker() -> UserSpec {
    UserSpec::new(
        "seeker",
        Policy::Target {
            target: TargetSpec::Random,
            space: TargetSpace::System,
            likes: 1,
            reject_rest: true,
            second_target: None,
        },
    )
}

fn nobody_likes(rounds: usize) -> UserSpec {
    UserSpec::new("nobody", Policy::Scripted { rounds: vec![ScriptedRound::default(); rounds] })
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
    let settings = SearchSettings {
        rounds: 2,
        rho: Schedule::Constant { value: 0.0 },
        tau: Schedule::Constant { value: 1.0 },
        ..Default::default()
    };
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
                .fold(
                    None,
                    |b: Option<(usize, f64)>, (s, d)| if b.is_none_or(|(_, bd)| d > bd) { Some((s, d)) } else { b },
                );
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
    let noisy = UserSpec {
        temperature: 0.2,
        ..UserSpec::new(
            "noisy",
            Policy::Target {
                target: TargetSpec::Random,
                space: TargetSpace::System,
                likes: 2,
                reject_rest: true,
                second_target: None,
            },
        )
    };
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
    let falling =
        SearchSettings { rounds: 6, tau: Schedule::Linear { start: 1.0, end: 0.0, rounds: 3 }, ..Default::default() };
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
        let found =
            rounds.iter().position(|r| r.target_found == Some(true)).map(|i| i + 1).unwrap_or(settings.rounds + 1);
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
    println!(
        "mean rounds to target over 40 targets: with feedback {a:.2}, feedback ignored (rho = 1, no Rocchio) {b:.2}"
    );
    assert!(a < b, "feedback ({a:.2} rounds) is not faster than no feedback ({b:.2})");
}

/// Rocchio on the kernel: after liking a and rejecting b, the query is 0.75 f(a) - 0.15 f(b),
/// and rel' is lambda rel + (1 - lambda) cos01(query, f(m)), computed here from the kernel
/// by hand.
#[test]
fn rocchio_moves_the_query_and_rel_prime_blends_it() {
    use choreo::search::Session;
    let db = common::sample_db();
    let t = db.features();
    let settings = SearchSettings::default();
    let mut s = Session::new(t, &settings, 0.4);
    let first = s.propose();
    let (a, b) = (first[0], first[1]);
    // Before any feedback rel' is the music fit.
    assert_eq!(s.rel_feedback(a), s.rel()[a]);
    s.record(&first, &[a], &[b]);
    let q = s.query();
    assert_eq!(q.len(), 2);
    assert!((q[&a] - 0.75).abs() < 1e-12 && (q[&b] + 0.15).abs() < 1e-12, "{q:?}");
    let k = |x: usize, y: usize| t.feedback_kernel(x, y);
    let qq = 0.75f64.powi(2) * k(a, a) - 2.0 * 0.75 * 0.15 * k(a, b) + 0.15f64.powi(2) * k(b, b);
    for m in [a, b, first[2], first[5], 0] {
        let qm = 0.75 * k(a, m) - 0.15 * k(b, m);
        let cos = 0.5 * (1.0 + qm / (qq.sqrt() * k(m, m).sqrt()));
        let want = 0.5 * s.rel()[m] + 0.5 * cos;
        assert!((s.rel_feedback(m) - want).abs() < 1e-9, "segment {m}: {} vs {want}", s.rel_feedback(m));
    }
    // The query points at the liked segment rather than the rejected one.
    let fit = |m: usize| s.rel_feedback(m) - 0.5 * s.rel()[m];
    assert!(fit(a) > fit(b) && fit(a) > 0.45, "{} {}", fit(a), fit(b));
    // A second round: a = 1 keeps the old weights, new likes add to them.
    let second = s.propose();
    assert!(second.iter().all(|c| !first.contains(c)));
    s.record(&second, &[second[0]], &[]);
    assert!((s.query()[&a] - 0.75).abs() < 1e-12 && (s.query()[&second[0]] - 0.75).abs() < 1e-12);
}

/// Eq. 1 and 3 with tau and rho strictly inside (0, 1): the second pick maximises
/// rho rel' + (1 - rho)(tau D~ + (1 - tau) S~), recomputed here from D, Sim and rel.
#[test]
fn the_greedy_step_maximises_eq_1_with_both_terms() {
    use choreo::search::Session;
    let db = common::sample_db();
    let t = db.features();
    let measure = t.measure();
    for normalize_sim in [false, true] {
        let settings = SearchSettings {
            tau: Schedule::Constant { value: 0.6 },
            rho: Schedule::Constant { value: 0.4 },
            normalize_sim,
            terms: TermScale::Scaled,
            ..Default::default()
        };
        let mut s = Session::new(t, &settings, 0.7);
        let r0 = s.propose();
        s.record(&r0, &[r0[3]], &[]);
        let picks = s.propose();
        let pool: Vec<usize> = (0..db.segments.len()).filter(|m| !r0.contains(m)).collect();
        let like: Vec<f64> = pool.iter().map(|&m| measure.sim(m, r0[3])).collect();
        let (lo, hi) = like.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let s_tilde = |i: usize| if normalize_sim { (like[i] - lo) / (hi - lo) } else { like[i] };
        let first = picks[0];
        let d: Vec<f64> = pool.iter().map(|&m| if m == first { f64::NAN } else { measure.dist(m, first) }).collect();
        let dmax = d.iter().copied().filter(|x| x.is_finite()).fold(0.0, f64::max);
        let score = |i: usize| 0.4 * s.rel_feedback(pool[i]) + 0.6 * (0.6 * d[i] / dmax + 0.4 * s_tilde(i));
        let best = (0..pool.len())
            .filter(|&i| pool[i] != first)
            .max_by(|&x, &y| score(x).total_cmp(&score(y)).then(pool[y].cmp(&pool[x])))
            .unwrap();
        assert_eq!(picks[1], pool[best], "normalize_sim {normalize_sim}");
        // And the first pick maximises rho rel' + (1 - rho)(1 - tau) S~ (no D~ yet).
        let score0 = |i: usize| 0.4 * s.rel_feedback(pool[i]) + 0.6 * 0.4 * s_tilde(i);
        let best0 =
            (0..pool.len()).max_by(|&x, &y| score0(x).total_cmp(&score0(y)).then(pool[y].cmp(&pool[x]))).unwrap();
        assert_eq!(first, pool[best0]);
    }
}

/// Ranks onto [0, 1] by hand: the least 0, the largest 1, ties at their average rank; all 0
/// when every value is the same.
fn unit_ranks(v: &[f64]) -> Vec<f64> {
    let n = v.len();
    if v.iter().all(|x| *x == v[0]) {
        return vec![0.0; n];
    }
    v.iter()
        .map(|x| {
            let below = v.iter().filter(|y| *y < x).count() as f64;
            let same = v.iter().filter(|y| *y == x).count() as f64;
            (below + (same - 1.0) / 2.0) / (n - 1) as f64
        })
        .collect()
}

/// The default scale (METHOD 4): rel', D~ and S~ each enter Eq. 1 and 3 by its rank over the
/// pool (D~ at each step among the members still to choose from), recomputed here from D,
/// Sim and rel' by counting.
#[test]
fn the_greedy_step_ranks_every_term_over_the_pool() {
    use choreo::search::Session;
    let db = common::sample_db();
    let t = db.features();
    let measure = t.measure();
    let settings = SearchSettings {
        tau: Schedule::Constant { value: 0.6 },
        rho: Schedule::Constant { value: 0.4 },
        ..Default::default()
    };
    assert_eq!(settings.terms, TermScale::Rank, "ranks are the default");
    let mut s = Session::new(t, &settings, 0.7);
    let r0 = s.propose();
    s.record(&r0, &[r0[3]], &[r0[1]]);
    let picks = s.propose();
    let pool: Vec<usize> = (0..db.segments.len()).filter(|m| !r0.contains(m)).collect();
    let rel = unit_ranks(&pool.iter().map(|&m| s.rel_feedback(m)).collect::<Vec<_>>());
    let like = unit_ranks(&pool.iter().map(|&m| measure.sim(m, r0[3])).collect::<Vec<_>>());
    let argmax = |score: &dyn Fn(usize) -> f64, open: &[usize]| {
        *open.iter().max_by(|&&x, &&y| score(x).total_cmp(&score(y)).then(pool[y].cmp(&pool[x]))).unwrap()
    };
    let all: Vec<usize> = (0..pool.len()).collect();
    let first = argmax(&|i| 0.4 * rel[i] + 0.6 * 0.4 * like[i], &all);
    assert_eq!(picks[0], pool[first]);
    let open: Vec<usize> = all.iter().copied().filter(|&i| i != first).collect();
    let d = unit_ranks(&open.iter().map(|&i| measure.dist(pool[i], pool[first])).collect::<Vec<_>>());
    let d_of = |i: usize| d[open.iter().position(|&o| o == i).unwrap()];
    let second = argmax(&|i| 0.4 * rel[i] + 0.6 * (0.6 * d_of(i) + 0.4 * like[i]), &open);
    assert_eq!(picks[1], pool[second]);
    // The scaled rule picks otherwise here: the test tells the two apart.
    let scaled = SearchSettings { terms: TermScale::Scaled, ..settings.clone() };
    let mut s2 = Session::new(t, &scaled, 0.7);
    let r0b = s2.propose();
    s2.record(&r0b, &[r0b[3]], &[r0b[1]]);
    assert_ne!(s2.propose(), picks, "ranks and scaled terms give the same round");
}

/// The spread of Phi's terms is recorded, and normalising max Sim stretches it onto [0, 1].
#[test]
fn phi_spread_is_recorded_and_normalisation_stretches_sim() {
    let db = common::sample_db();
    let spread = |normalize_sim: bool| {
        let settings = SearchSettings { rounds: 4, normalize_sim, terms: TermScale::Scaled, ..Default::default() };
        let rounds = run_session(db, &settings, 0.5, &seeker(), 3, None).unwrap();
        assert_eq!(rounds[0].phi.sim_p90, 0.0, "nothing is liked before round 0");
        assert!(rounds[0].phi.div_p90 > rounds[0].phi.div_p10 && rounds[0].phi.div_p90 <= 1.0);
        let r = &rounds[3].phi;
        assert!(r.sim_p10 <= r.sim_p90 && r.sim_p90 <= 1.0 + 1e-12);
        r.sim_p90 - r.sim_p10
    };
    let (raw, norm) = (spread(false), spread(true));
    println!("max Sim p90 - p10 over the pool at round 3: raw {raw:.3}, normalised {norm:.3}");
    assert!(norm > raw, "normalised {norm} vs raw {raw}");
    // Ranked (the default), both terms spread alike over the pool: p10 and p90 near 0.1 and 0.9.
    let settings = SearchSettings { rounds: 4, ..Default::default() };
    let rounds = run_session(db, &settings, 0.5, &seeker(), 3, None).unwrap();
    for r in &rounds[1..] {
        let p = r.phi;
        for (term, lo, hi) in [("D~", p.div_p10, p.div_p90), ("S~", p.sim_p10, p.sim_p90)] {
            assert!((lo - 0.1).abs() < 0.03 && (hi - 0.9).abs() < 0.03, "round {}: {term} p10 {lo} p90 {hi}", r.round);
        }
    }
}
