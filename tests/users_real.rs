//! The simulated users on the bundled database, decision by decision: each kind likes what its
//! own taste (recomputed here from D, the kinetic features, the segment intensity or the
//! script) puts first, and the noise knobs (temperature, random clicks, a change of taste) do
//! what they say, deterministically per seed.

mod common;

use choreo::search::{Decider, TasteTable, UserSpec};

fn user(toml_text: &str) -> UserSpec {
    toml::from_str(toml_text).unwrap_or_else(|e| panic!("{e}\n{toml_text}"))
}

fn all() -> Vec<bool> {
    vec![true; common::sample_db().segments.len()]
}

/// Six candidates of a round: spread over the database.
fn round(k: usize) -> Vec<usize> {
    (0..6).map(|i| (7 + 23 * i + 5 * k) % common::sample_db().segments.len()).collect()
}

fn taste_table() -> TasteTable {
    let db = common::sample_db();
    TasteTable::compute(db, &db.joint_map.clone().unwrap_or_default()).unwrap()
}

fn argmin(c: &[usize], f: impl Fn(usize) -> f64) -> usize {
    *c.iter().min_by(|&&a, &&b| f(a).total_cmp(&f(b)).then(a.cmp(&b))).unwrap()
}

#[test]
fn a_target_seeker_likes_the_candidate_nearest_its_target_in_its_space() {
    let db = common::sample_db();
    let t = db.features();
    let measure = t.measure();
    let target = 40;
    for (space, dist) in [
        ("system", Box::new(|m: usize| measure.dist(m, target)) as Box<dyn Fn(usize) -> f64>),
        (
            "kinetic",
            Box::new(|m: usize| {
                t.kinetic
                    .row(m)
                    .iter()
                    .zip(t.kinetic.row(target))
                    .map(|(a, b)| ((a - b) as f64).powi(2))
                    .sum::<f64>()
                    .sqrt()
            }),
        ),
    ] {
        let u =
            user(&format!("kind = \"target\"\ntarget = {{ kind = \"segment\", id = {target} }}\nspace = \"{space}\""));
        let mut d = Decider::new(&u, db, None, 1, &all()).unwrap();
        for k in 0..5 {
            let c = round(k);
            let (liked, rejected) = d.decide(k, &c);
            assert_eq!(liked, vec![argmin(&c, &dist)], "{space}, round {k}: {c:?}");
            assert_eq!(rejected.len(), 5);
            assert!(rejected.iter().all(|r| c.contains(r) && !liked.contains(r)));
        }
        // The utility is minus the distance, z-scored over the allowed segments.
        let taste = d.taste_at(0).unwrap();
        let z: Vec<f64> = taste.z.clone();
        let mean = z.iter().sum::<f64>() / z.len() as f64;
        let sd = (z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / z.len() as f64).sqrt();
        assert!(mean.abs() < 1e-9 && (sd - 1.0).abs() < 1e-9, "{space}: z has mean {mean}, sd {sd}");
        assert_eq!(taste.raw[target], 0.0);
        assert!(taste.z[target] == taste.best, "{space}: the target is its own best");
        // Shown the target, it likes it.
        let mut with_target = round(0);
        with_target[4] = target;
        assert_eq!(d.decide(0, &with_target).0, vec![target]);
    }
}

#[test]
fn an_intensity_user_likes_the_most_energetic_and_a_style_user_its_weighted_properties() {
    let db = common::sample_db();
    let mut d = Decider::new(&user("kind = \"intensity\"\nlikes = 2"), db, None, 0, &all()).unwrap();
    let c = round(1);
    let (liked, rejected) = d.decide(0, &c);
    let mut by: Vec<usize> = c.clone();
    by.sort_by(|&a, &b| db.segments[b].mean_intensity.total_cmp(&db.segments[a].mean_intensity));
    assert_eq!(liked, by[..2].to_vec());
    assert_eq!(rejected.len(), 4);
    // A style user weighting one property behaves as that property's z-score says.
    let table = taste_table();
    let p = TasteTable::property("foot_speed").unwrap();
    let u = user("kind = \"style\"\nweights = { foot_speed = -1.0 }");
    let mut d = Decider::new(&u, db, Some(&table), 0, &all()).unwrap();
    for k in 0..4 {
        let c = round(k);
        assert_eq!(d.decide(k, &c).0, vec![argmin(&c, |m| table.z[p][m])], "the slowest feet, round {k}");
    }
    // And needs the table.
    assert!(Decider::new(&u, db, None, 0, &all()).is_err());
}

#[test]
fn noise_random_and_scripted_users_do_what_they_say() {
    let db = common::sample_db();
    let decide_all = |u: &UserSpec, seed: u64| -> Vec<Vec<usize>> {
        let mut d = Decider::new(u, db, None, seed, &all()).unwrap();
        (0..6).map(|k| d.decide(k, &round(k)).0).collect()
    };
    // Noise: a taste of its own per seed, the same for the same seed.
    let noise = user("kind = \"noise\"");
    assert_eq!(decide_all(&noise, 4), decide_all(&noise, 4));
    assert_ne!(decide_all(&noise, 4), decide_all(&noise, 5));
    // Random: like_probability 0 likes nothing, 1 likes everything, and rejects nothing.
    for (p, n) in [(0.0, 0), (1.0, 6)] {
        let u = user(&format!("kind = \"random\"\nlike_probability = {p}"));
        let mut d = Decider::new(&u, db, None, 0, &all()).unwrap();
        let (liked, rejected) = d.decide(0, &round(0));
        assert_eq!((liked.len(), rejected.len()), (n, 6 - n));
    }
    // Scripted: positions within the round; a position past the candidates is ignored, and
    // rounds past the script are empty.
    let u = user("kind = \"scripted\"\nrounds = [{ like = [0, 9], reject = [1, 2] }, { like = [3, 4] }]");
    let mut d = Decider::new(&u, db, None, 0, &all()).unwrap();
    let c = round(0);
    assert_eq!(d.decide(0, &c), (vec![c[0]], vec![c[1], c[2]]));
    let c = round(1);
    assert_eq!(d.decide(1, &c), (vec![c[3], c[4]], vec![]));
    assert_eq!(d.decide(2, &round(2)), (vec![], vec![]));
}

#[test]
fn temperature_random_clicks_and_a_change_of_taste() {
    let db = common::sample_db();
    let measure = db.features().measure();
    let base = "kind = \"target\"\ntarget = { kind = \"segment\", id = 40 }\n";
    let best = |c: &[usize]| argmin(c, |m| measure.dist(m, 40));
    let share_best = |u: &UserSpec| -> f64 {
        let mut hits = 0;
        for seed in 0..60 {
            let mut d = Decider::new(u, db, None, seed, &all()).unwrap();
            let c = round(seed as usize % 7);
            hits += (d.decide(0, &c).0 == vec![best(&c)]) as usize;
        }
        hits as f64 / 60.0
    };
    assert_eq!(share_best(&user(base)), 1.0, "temperature 0 takes the best");
    let warm = share_best(&user(&format!("temperature = 1.0\n{base}")));
    assert!(warm < 0.95 && warm > 1.0 / 6.0, "temperature 1: best liked {warm}");
    let hot = share_best(&user(&format!("temperature = 100.0\n{base}")));
    assert!(hot < warm, "hotter, less often the best: {hot} vs {warm}");
    let clicks = share_best(&user(&format!("random_clicks = 1.0\n{base}")));
    assert!(clicks < 0.45, "random clicks: best liked {clicks}");
    // Deterministic per seed, noise and all.
    let u = user(&format!("temperature = 1.0\nrandom_clicks = 0.3\n{base}"));
    let run = |seed| {
        let mut d = Decider::new(&u, db, None, seed, &all()).unwrap();
        (0..5).map(|k| d.decide(k, &round(k))).collect::<Vec<_>>()
    };
    assert_eq!(run(9), run(9));
    // A change of taste: from round 3 on, the second target.
    let u = user(&format!("change_taste_after = 3\nsecond_target = {{ kind = \"segment\", id = 90 }}\n{base}"));
    let mut d = Decider::new(&u, db, None, 0, &all()).unwrap();
    assert_eq!(d.taste_at(2).unwrap().target.as_ref().unwrap().segments, vec![40]);
    assert_eq!(d.taste_at(3).unwrap().target.as_ref().unwrap().segments, vec![90]);
    for k in 0..6 {
        let c = round(k);
        let want = if k < 3 { best(&c) } else { argmin(&c, |m| measure.dist(m, 90)) };
        assert_eq!(d.decide(k, &c).0, vec![want], "round {k}");
    }
}

/// Segments a session may not show have no utility (NaN) and never count as the best.
#[test]
fn segments_outside_the_allowed_set_have_no_utility() {
    let db = common::sample_db();
    let mut allowed = all();
    allowed.iter_mut().step_by(2).for_each(|a| *a = false);
    let d = Decider::new(&user("kind = \"intensity\""), db, None, 0, &allowed).unwrap();
    let t = d.taste_at(0).unwrap();
    assert!(t.z.iter().zip(&allowed).all(|(z, a)| z.is_nan() != *a));
    let best_allowed = (0..allowed.len())
        .filter(|&m| allowed[m])
        .map(|m| db.segments[m].mean_intensity)
        .fold(f64::NEG_INFINITY, f64::max);
    let m = (0..allowed.len()).find(|&m| allowed[m] && db.segments[m].mean_intensity == best_allowed).unwrap();
    assert_eq!(t.z[m], t.best);
}
