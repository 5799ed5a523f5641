//! The learned search (`search.feedback = "learned"`) on the bundled data: the feature bank,
//! the Gaussian-process preference model's posterior (a planted taste recovered, its intervals
//! calibrated, a user without a taste moving it little), and the learned arm in an experiment
//! (the same bytes on any thread count, its `feedback` recorded).

mod common;

use std::path::Path;

use choreo::search::bank::{FeatureBank, bank_for};
use choreo::search::learned::{self, Learner, Prior};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn allowed(db: &choreo::features::Database) -> Vec<bool> {
    choreo::synthesis::allowed_segments(db, &Default::default(), Default::default()).unwrap()
}

fn pool(allowed: &[bool]) -> Vec<usize> {
    (0..allowed.len()).filter(|&m| allowed[m]).collect()
}

/// The bundled sample, its bank over the segments a dance may use, that pool, and a music fit
/// of 0 everywhere (the tests judge the taste alone).
fn sample_bank() -> (&'static choreo::features::Database, std::sync::Arc<FeatureBank>, Vec<usize>, Vec<f64>) {
    let db = common::sample_db();
    let a = allowed(db);
    (db, bank_for(db, &a).unwrap(), pool(&a), vec![0.0; db.segments.len()])
}

fn corr(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma) * (x - ma)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb) * (y - mb)).sum();
    cov / (va * vb).sqrt()
}

/// Rounds of 6 random unseen segments; `judge` gives each round's likes and rejections.
fn rounds(
    bank: &FeatureBank,
    rel_z: &[f64],
    pool: &[usize],
    seed: u64,
    n_rounds: usize,
    judge: impl FnMut(&[usize], &mut ChaCha8Rng) -> (Vec<usize>, Vec<usize>),
) -> Learner {
    shown_rounds(bank, rel_z, pool, seed, n_rounds, 6, judge)
}

/// Rounds of `shown` random unseen segments.
fn shown_rounds(
    bank: &FeatureBank,
    rel_z: &[f64],
    pool: &[usize],
    seed: u64,
    n_rounds: usize,
    per_round: usize,
    judge: impl FnMut(&[usize], &mut ChaCha8Rng) -> (Vec<usize>, Vec<usize>),
) -> Learner {
    learn(Learner::new(), bank, rel_z, pool, seed, n_rounds, per_round, judge)
}

#[allow(clippy::too_many_arguments)]
fn learn(
    mut l: Learner,
    bank: &FeatureBank,
    rel_z: &[f64],
    pool: &[usize],
    seed: u64,
    n_rounds: usize,
    per_round: usize,
    mut judge: impl FnMut(&[usize], &mut ChaCha8Rng) -> (Vec<usize>, Vec<usize>),
) -> Learner {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut left = pool.to_vec();
    for _ in 0..n_rounds {
        let shown: Vec<usize> = (0..per_round).map(|_| left.swap_remove(rng.random_range(0..left.len()))).collect();
        let (liked, rejected) = judge(&shown, &mut rng);
        l.observe(&shown, &liked, &rejected);
        l.fit(bank, rel_z);
    }
    l
}

#[test]
fn the_bank_is_small_named_and_deterministic() {
    let db = common::sample_db();
    // Over both roles' segments, so that the role column has something to tell apart.
    let a = choreo::synthesis::allowed_segments(db, &Default::default(), choreo::synthesis::role::RoleSetting::Any)
        .unwrap();
    let bank = bank_for(db, &a).unwrap();
    assert_eq!(bank.sd.len(), bank.dim);
    assert!(bank.dim >= learned_min_dim() && bank.dim <= choreo::search::bank::MAX_DIM, "dim {}", bank.dim);
    assert!(bank.explained >= choreo::search::bank::EXPLAINED || bank.dim == choreo::search::bank::MAX_DIM);
    assert_eq!(bank.scores.len(), db.segments.len() * bank.dim);
    for name in ["eigen_coordinate_1", "kinetic_1", "geometric_1", "arm_energy", "intensity_percentile", "role_lead"] {
        assert!(bank.columns.iter().any(|c| c == name), "column {name}");
    }
    // Roles exist on the sample (lead and follow): the role column is not constant.
    let role = &bank.z[bank.columns.iter().position(|c| c == "role_lead").unwrap()];
    assert!(role.iter().any(|v| *v > 0.5) && role.iter().any(|v| *v < -0.5));
    // Built again from scratch: the same bits.
    let map = db.joint_map.clone().unwrap_or_default();
    let again = FeatureBank::build(db, &choreo::search::TasteTable::compute(db, &map).unwrap(), &a);
    let same = |a: &[f64], b: &[f64]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
    assert!(same(&again.scores, &bank.scores), "the scores");
    assert!(same(&again.system, &bank.system) && same(&again.local, &bank.local), "the kernel blocks");
    assert_eq!(again.local_length.to_bits(), bank.local_length.to_bits());
}

fn learned_min_dim() -> usize {
    choreo::search::bank::MIN_DIM
}

#[test]
fn a_planted_taste_in_the_bank_is_recovered() {
    let (db, bank, p, rel_z) = sample_bank();
    let mut early = Vec::new();
    let mut late = Vec::new();
    for seed in 0..10u64 {
        // A random direction in the bank: the user likes the best of each round by it and
        // rejects the worst two.
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        let w: Vec<f64> = (0..bank.dim).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect();
        let u: Vec<f64> =
            (0..db.segments.len()).map(|m| bank.row(m).iter().zip(&w).map(|(x, y)| x * y).sum()).collect();
        let judge = |shown: &[usize], _: &mut ChaCha8Rng| {
            let mut by: Vec<usize> = shown.to_vec();
            by.sort_by(|x, y| u[*y].total_cmp(&u[*x]));
            (vec![by[0]], vec![by[4], by[5]])
        };
        let truth: Vec<f64> = p.iter().map(|&m| u[m]).collect();
        let mean = |l: &Learner| l.posterior(&bank, &rel_z, &p).iter().map(|x| x.0).collect::<Vec<f64>>();
        early.push(corr(&mean(&rounds(&bank, &rel_z, &p, seed, 1, judge)), &truth));
        late.push(corr(&mean(&rounds(&bank, &rel_z, &p, seed, 8, judge)), &truth));
    }
    let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    eprintln!("planted taste: correlation after 1 round {:.2}, after 8 {:.2}", avg(&early), avg(&late));
    assert!(avg(&late) > 0.7, "after 8 rounds the posterior mean follows the planted taste: {late:?}");
    assert!(avg(&late) > avg(&early) + 0.1, "it learns as the rounds go on: {early:?} -> {late:?}");
}

#[test]
fn the_posterior_intervals_cover_a_taste_drawn_from_the_prior() {
    // Tastes drawn from the model's prior (scale 2, linear, local and system shares 1), choices drawn from its
    // likelihood, the prior known: the 90 % intervals should hold the truth about 90 % of the
    // time (the Laplace approximation makes it rough).
    let (db, bank, p, rel_z) = sample_bank();
    let prior = Prior { scale: 2.0, linear: 1.0, local: 1.0, system: 1.0 };
    let var = prior.variances(bank.dim + 1, bank.local_dim, bank.system_dim);
    let (mut inside, mut total) = (0usize, 0usize);
    let mut buf = Vec::new();
    for seed in 0..30u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(7 + seed);
        let w: Vec<f64> = var.iter().map(|v| v.sqrt() * gauss(&mut rng)).collect();
        let mut value = vec![0.0; db.segments.len()];
        for &m in &p {
            learned::features(&bank, &rel_z, m, &mut buf);
            value[m] = buf.iter().zip(&w).map(|(x, w)| x * w).sum();
        }
        // Rounds of two: the one the likelihood picks is liked, the other rejected (exactly
        // the model's Bradley-Terry choice, weight 1).
        let known = Learner::new().with_fixed_prior(prior);
        let l = learn(known, &bank, &rel_z, &p, seed, 24, 2, |shown, rng| {
            let (i, j) = (shown[0], shown[1]);
            let p_i = 1.0 / (1.0 + (-(value[i] - value[j])).exp());
            if rng.random::<f64>() < p_i { (vec![i], vec![j]) } else { (vec![j], vec![i]) }
        });
        for (&m, (mean, sd)) in p.iter().zip(l.posterior(&bank, &rel_z, &p)) {
            total += 1;
            if (value[m] - mean).abs() <= 1.645 * sd {
                inside += 1;
            }
        }
    }
    let rate = inside as f64 / total as f64;
    eprintln!("90 % intervals cover {:.1} %", 100.0 * rate);
    assert!((0.8..=0.98).contains(&rate), "90 % intervals hold the truth {:.1} % of the time", 100.0 * rate);
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

#[test]
fn a_user_without_a_taste_moves_the_posterior_mean_little() {
    let (_, bank, p, rel_z) = sample_bank();
    let spread = |l: &Learner| {
        let m: Vec<f64> = l.posterior(&bank, &rel_z, &p).iter().map(|x| x.0).collect();
        let mu = m.iter().sum::<f64>() / m.len() as f64;
        (m.iter().map(|v| (v - mu) * (v - mu)).sum::<f64>() / m.len() as f64).sqrt()
    };
    let (mut noise, mut taste) = (0.0, 0.0);
    for seed in 0..10u64 {
        // Likes one at random and rejects two at random, whatever is shown.
        noise += spread(&rounds(&bank, &rel_z, &p, seed, 8, |shown, rng| {
            let mut s = shown.to_vec();
            let l = s.swap_remove(rng.random_range(0..s.len()));
            let r1 = s.swap_remove(rng.random_range(0..s.len()));
            let r2 = s.swap_remove(rng.random_range(0..s.len()));
            (vec![l], vec![r1, r2])
        }));
        // The same judgements by a planted taste (the first bank component).
        taste += spread(&rounds(&bank, &rel_z, &p, seed, 8, |shown, _| {
            let mut by = shown.to_vec();
            by.sort_by(|x, y| bank.row(*y)[0].total_cmp(&bank.row(*x)[0]));
            (vec![by[0]], vec![by[4], by[5]])
        }));
    }
    eprintln!("posterior mean spread: noise {noise:.2}, taste {taste:.2}");
    assert!(noise < 0.5 * taste, "noise moves the mean {noise:.2} (summed sd over 10 seeds), a taste {taste:.2}");
}

#[test]
fn the_learned_arm_in_an_experiment_gives_the_same_bytes_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let text = common::experiment_toml(
        &cache,
        "learned-test",
        r#"seeds = [0, 1]
parts = [4, 12]
rounds = 5
rho = [0.5]
baselines = ["random_music", "no_feedback"]
fix = "best_liked"
render = "none"
measures_random = 0"#,
        r#"[[experiment.schedules]]
name = "rocchio"
tau = { kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }

[[experiment.schedules]]
name = "learned"
tau = { kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }
feedback = "learned""#,
    );
    let config = choreo::experiment::ExperimentConfig::parse(&text, Path::new("learned.toml")).unwrap();
    let run = |name: &str, threads: usize| {
        let out = dir.path().join(name);
        let opts =
            choreo::experiment::RunOptions { out: Some(out.clone()), threads: Some(threads), ..Default::default() };
        let s = choreo::experiment::run_experiment(&config, &opts).unwrap();
        assert!(s.failed.is_empty(), "{:?}", s.failed);
        out
    };
    let (two, one) = (run("two", 2), run("one", 1));
    for table in ["runs.parquet", "rounds.parquet", "comparisons.parquet"] {
        assert!(std::fs::read(two.join(table)).unwrap() == std::fs::read(one.join(table)).unwrap(), "{table} differs");
    }
    let runs = choreo::report::tables::read_parquet(&two.join("runs.parquet")).unwrap();
    let feedback = choreo::report::tables::column_str(&runs, "feedback").unwrap();
    let schedule = choreo::report::tables::column_str(&runs, "schedule").unwrap();
    // Each feedback kind has its search and its own no_feedback and random_music twins.
    for kind in ["rocchio", "learned"] {
        for arm in [kind, "no_feedback", "random_music"] {
            assert!(
                feedback.iter().zip(&schedule).any(|(f, x)| f == kind && x == arm),
                "no {arm} run with feedback {kind}: {:?}",
                feedback.iter().zip(&schedule).collect::<Vec<_>>()
            );
        }
    }
    // The learned search shows the same round 0 as Rocchio's (nothing learned yet: music fit
    // and variety choose) and other candidates once it has choices to learn from.
    let rounds = choreo::report::tables::read_parquet(&two.join("rounds.parquet")).unwrap();
    let fb = choreo::report::tables::column_str(&rounds, "feedback").unwrap();
    assert!(fb.iter().any(|f| f == "learned") && fb.iter().any(|f| f == "rocchio"));
    let col = |name: &str| col_of(&rounds, name);
    let (run_of, part, round, shown) = (col("run"), col("part"), col("round"), col("candidates"));
    let run_ids = col_of(&runs, "run");
    let (user, music, seed) = (col_of(&runs, "user"), col_of(&runs, "music"), col_of(&runs, "seed"));
    // (user, music, seed, part, round) -> candidates, for each search arm.
    let mut by: std::collections::BTreeMap<(String, String), std::collections::BTreeMap<String, String>> =
        Default::default();
    for i in 0..round.len() {
        let r = run_ids.iter().position(|x| x == &run_of[i]).unwrap();
        if schedule[r] != "rocchio" && schedule[r] != "learned" {
            continue;
        }
        let key = format!("{} {} {} {} {}", user[r], music[r], seed[r], part[i], round[i]);
        by.entry((schedule[r].clone(), round[i].clone())).or_default().insert(key, shown[i].clone());
    }
    let same = |r: &str| {
        let (a, b) = (&by[&("rocchio".to_string(), r.to_string())], &by[&("learned".to_string(), r.to_string())]);
        assert_eq!(a.len(), b.len());
        a.iter().filter(|(k, v)| b.get(*k) == Some(v)).count() as f64 / a.len() as f64
    };
    assert_eq!(same("0"), 1.0, "round 0 is music fit and variety alone under either feedback");
    assert!(same("2") < 0.5, "by round 2 the learned search shows its own candidates: {}", same("2"));
}

/// A column's values as text, whatever its type (the candidates are a list).
fn col_of(df: &polars::prelude::DataFrame, name: &str) -> Vec<String> {
    let c = df.column(name).unwrap();
    (0..df.height()).map(|i| format!("{}", c.get(i).unwrap())).collect()
}

#[test]
fn the_system_block_carries_the_systems_own_similarity() {
    let (db, bank, p, _) = sample_bank();
    let t = db.features();
    assert!(bank.system_dim > 0 && bank.system_dim <= choreo::search::bank::SYSTEM_DIM);
    assert_eq!(bank.system.len(), db.segments.len() * bank.system_dim);
    // The block's dot products are the cosine-normalised feedback kernel, closely.
    let (mut err, mut pairs) = (0.0, 0usize);
    for &x in &p {
        for &y in &p {
            let k = t.feedback_kernel(x, y) / (t.feedback_kernel(x, x) * t.feedback_kernel(y, y)).sqrt();
            let approx: f64 = bank.system_row(x).iter().zip(bank.system_row(y)).map(|(u, v)| u * v).sum();
            err += (k - approx).abs();
            pairs += 1;
        }
    }
    let err = err / pairs as f64;
    eprintln!(
        "system block: {} coordinates, mean |error| {err:.4}, trace kept {:.3}",
        bank.system_dim, bank.system_explained
    );
    assert!(err < 0.03, "the block approximates the kernel: mean error {err:.4}");
    norms_near_one(&p, |m| bank.system_row(m));
}

/// Every segment's own kernel value is 1, so its squared norm in a kernel block is near 1 (at
/// most 1, and at least 0.5): the same prior variance everywhere, not largest at the edges.
fn norms_near_one<'a>(p: &[usize], row: impl Fn(usize) -> &'a [f64]) {
    for &m in p {
        let n2: f64 = row(m).iter().map(|v| v * v).sum();
        assert!((0.5..=1.0 + 1e-9).contains(&n2), "segment {m}: squared norm {n2:.3}");
    }
}

#[test]
fn a_seeker_by_the_systems_own_similarity_is_learned_through_the_system_block() {
    // A hidden segment sought by the system's D: the best of each random round is liked, the
    // rest rejected. After 4 rounds the posterior mean's best 3 lie near the target, and the
    // system part alone finds it better than the linear part alone (the same scale).
    let (db, bank, p, rel_z) = sample_bank();
    let measure = db.features().measure();
    let utility = |seed: u64| {
        let target = p[(seed as usize * 37 + 5) % p.len()];
        (0..db.segments.len()).map(|m| -measure.dist(m, target)).collect()
    };
    let system_alone = Prior { scale: 2.0, linear: 0.0, local: 0.0, system: 1.0 };
    let (shipped, with, without) = shipped_and_alone(&bank, &rel_z, &p, utility, system_alone);
    eprintln!(
        "seeker: the mean's best 3 beaten by {:.1} % of the pool ({:.1} % by the system part alone, {:.1} % by the linear part alone)",
        100.0 * shipped,
        100.0 * with,
        100.0 * without
    );
    assert!(shipped < 0.12, "the best 3 by the posterior mean are near the target: {shipped:.3}");
    assert!(with < 0.9 * without, "the system block is what finds it: {with:.3} against {without:.3} linear");
}

/// [`best_3_beaten`] averaged over 24 seeds (the utility may depend on the seed): for the
/// shipped learner, under the prior `alone` and under the linear part alone at the same scale.
fn shipped_and_alone(
    bank: &FeatureBank,
    rel_z: &[f64],
    p: &[usize],
    utility: impl Fn(u64) -> Vec<f64>,
    alone: Prior,
) -> (f64, f64, f64) {
    let linear_alone = Prior { scale: alone.scale, linear: 1.0, local: 0.0, system: 0.0 };
    let seeds = 24u64;
    let (mut shipped, mut with, mut without) = (0.0, 0.0, 0.0);
    for seed in 0..seeds {
        let u = utility(seed);
        let score = |l: Learner| best_3_beaten(l, bank, rel_z, p, &u, seed);
        shipped += score(Learner::new());
        with += score(Learner::new().with_fixed_prior(alone));
        without += score(Learner::new().with_fixed_prior(linear_alone));
    }
    let n = seeds as f64;
    (shipped / n, with / n, without / n)
}

/// The share of the pool better by `u` than the posterior mean's best 3 (on average over the
/// 3) after 4 rounds of 6 random segments, the best of each liked and the rest rejected.
fn best_3_beaten(l: Learner, bank: &FeatureBank, rel_z: &[f64], p: &[usize], u: &[f64], seed: u64) -> f64 {
    let judge = |shown: &[usize], _: &mut ChaCha8Rng| {
        let mut by = shown.to_vec();
        by.sort_by(|x, y| u[*y].total_cmp(&u[*x]));
        (vec![by[0]], by[1..].to_vec())
    };
    let l = learn(l, bank, rel_z, p, seed, 4, 6, judge);
    let mean = l.posterior(bank, rel_z, p);
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by(|x, y| mean[*y].0.total_cmp(&mean[*x].0));
    order[..3].iter().map(|&i| p.iter().filter(|&&m| u[m] > u[p[i]]).count() as f64 / p.len() as f64).sum::<f64>() / 3.0
}

#[test]
fn the_local_block_carries_a_squared_exponential_kernel_over_the_bank() {
    let (db, bank, p, _) = sample_bank();
    assert!(bank.local_dim > 0 && bank.local_dim <= choreo::search::bank::LOCAL_DIM);
    assert_eq!(bank.local.len(), db.segments.len() * bank.local_dim);
    let unit = |m: usize| -> Vec<f64> { bank.row(m).iter().zip(&bank.sd).map(|(x, s)| x / s).collect() };
    let d2 = |a: usize, b: usize| unit(a).iter().zip(unit(b)).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    // The length is the median distance: about half the pairs are nearer.
    let pairs: Vec<(usize, usize)> =
        p.iter().flat_map(|&x| p.iter().filter(move |&&y| y > x).map(move |&y| (x, y))).collect();
    let l2 = bank.local_length * bank.local_length;
    let nearer = pairs.iter().filter(|&&(x, y)| d2(x, y) < l2).count() as f64 / pairs.len() as f64;
    assert!((0.35..=0.65).contains(&nearer), "the median heuristic: {nearer:.3} of the pairs nearer than the length");
    let err = pairs
        .iter()
        .map(|&(x, y)| {
            let k = (-d2(x, y) / (2.0 * l2)).exp();
            let approx: f64 = bank.local_row(x).iter().zip(bank.local_row(y)).map(|(u, v)| u * v).sum();
            (k - approx).abs()
        })
        .sum::<f64>()
        / pairs.len() as f64;
    eprintln!(
        "local block over a pool of {}: {} coordinates, length {:.3}, mean |error| {err:.4}, trace kept {:.3}",
        p.len(),
        bank.local_dim,
        bank.local_length,
        bank.local_explained
    );
    assert!(err < 0.05, "the block approximates the kernel: mean error {err:.4}");
    norms_near_one(&p, |m| bank.local_row(m));
}

#[test]
fn a_taste_with_its_best_inside_the_database_is_learned_through_the_local_block() {
    // Footwork neither slow nor fast: the utility is minus the squared z of the foot speed,
    // its best at the database's mean. No linear taste can want it; the local block can: the
    // local part alone finds it better than the linear part alone (the same scale), and the
    // shipped learner, the evidence choosing, better still.
    let (_, bank, p, rel_z) = sample_bank();
    let c = bank.columns.iter().position(|c| c == "foot_speed").unwrap();
    let u: Vec<f64> = bank.z[c].iter().map(|z| -z * z).collect();
    let local_alone = Prior { scale: 2.0, linear: 0.0, local: 1.0, system: 0.0 };
    let (shipped, with, without) = shipped_and_alone(&bank, &rel_z, &p, |_| u.clone(), local_alone);
    eprintln!(
        "footwork neither slow nor fast: the mean's best 3 beaten by {:.1} % of the pool ({:.1} % by the local part alone, {:.1} % by \
         the linear part alone)",
        100.0 * shipped,
        100.0 * with,
        100.0 * without
    );
    assert!(shipped < 0.22, "the best 3 by the posterior mean are near the taste's best: {shipped:.3}");
    assert!(
        shipped < with && with < 0.85 * without,
        "the local block is what finds it: {with:.3} against {without:.3} linear"
    );
}
