//! Controls that check the preference harness itself, run through `choreo run`'s library entry
//! on real data: a user whose utility is pure noise gains nothing over random candidates (no
//! gain shown, and both arms' hit@5 at the exact value any policy has for such a user), and a user whose utility is the system's own Sim to a hidden
//! segment gains clearly (the interval excludes 0). On the full salsa set when `../shared` is
//! there, on the bundled sample otherwise. Also: the users' config errors.
//!
//! A fixed seed set is one deterministic draw: a 95 % interval of a true null excludes 0 for
//! about 1 in 20 seed sets, whatever their size (the sample's seeds 0-15 are such a set:
//! -0.150 [-0.275, -0.013]). The null itself was checked at scale: over 10,000 sample sessions
//! (seeds 5000-6999) hit@1 is 0.0767 for the search and 0.0756 for random, against the exact
//! 1 - C(154, 6) / C(156, 6) = 0.0757 of any policy that shows 6 unseen segments, and every
//! paired hit@r interval includes 0.

mod common;

use std::path::Path;

use choreo::experiment::{ExperimentConfig, RunOptions, run_experiment};

/// The comparisons table of a small controls experiment: schedule `exp` at rho 0.5 against
/// `random`, for a noise user and a Sim-target user.
fn controls(out: &Path) -> polars::prelude::DataFrame {
    let (motion, manifest, music, seeds) = match common::shared() {
        Some(shared) => (
            shared.join("motion/cmu-salsa"),
            format!("manifest = \"{}\"", common::root().join("configs/datasets/cmu-salsa.toml").display()),
            shared.join("music/librosa-data/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"),
            "[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]",
        ),
        // The sample's 8 takes hold 156 segments (top 1 % = 2): 200 pairs.
        None => (
            common::sample_motion(),
            String::new(),
            common::vibe_ace(),
            "[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, \
                27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39]",
        ),
    };
    let text = format!(
        r#"
[paths]
cache_dir = "{cache}"

[experiment]
name = "controls"
motion = "{motion}"
{manifest}
music = ["{music}"]
seeds = {seeds}
parts = [4, 10, 16, 22, 28]
rounds = 6
rho = [0.5]
users = ["noise", "sim-target"]
render = "none"
measures_random = 0
baselines = ["random"]
fix = "none"

[[experiment.schedules]]
name = "exp"
tau = {{ kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }}

[[users]]
name = "noise"
kind = "noise"

[[users]]
name = "sim-target"
kind = "target"
target = {{ kind = "random" }}
space = "system"
"#,
        cache = out.join("cache").display(),
        motion = motion.display(),
        music = music.display(),
    );
    let config = ExperimentConfig::parse(&text, Path::new("controls.toml")).expect("the controls config parses");
    let opts = RunOptions {
        out: Some(out.join("report")),
        threads: None,
        shard: Default::default(),
        command: vec!["test".into()],
        skip_report: false,
    };
    let s = run_experiment(&config, &opts).expect("the controls run");
    assert!(s.failed.is_empty(), "{:?}", s.failed);
    choreo::report::tables::read_parquet(&out.join("report/comparisons.parquet")).expect("comparisons table")
}

fn row(df: &polars::prelude::DataFrame, metric: &str, user: &str) -> (f64, f64, f64, f64) {
    use choreo::report::tables::{column_f64, column_str};
    let (m, s, u, r) = (
        column_str(df, "metric").unwrap(),
        column_str(df, "schedule").unwrap(),
        column_str(df, "user").unwrap(),
        column_str(df, "reference").unwrap(),
    );
    let (d, lo, hi, n) = (
        column_f64(df, "diff").unwrap(),
        column_f64(df, "lo").unwrap(),
        column_f64(df, "hi").unwrap(),
        column_f64(df, "pairs").unwrap(),
    );
    let i = (0..m.len())
        .find(|&i| m[i] == metric && s[i] == "exp" && u[i] == user && r[i] == "random")
        .unwrap_or_else(|| panic!("no {metric} row for {user}"));
    (d[i], lo[i], hi[i], n[i])
}

/// P(hit@5) of any policy that shows 6 new segments a round to a user whose utility is iid
/// noise: 1 - C(N - 30, k) / C(N, k), N the segments it may be shown, k = ceil(1 % of N).
/// Whatever a policy learns from the likes, the unseen segments' noise is exchangeable, so
/// this holds exactly for the search and for random alike.
fn exact_null_hit5(n: usize) -> f64 {
    let k = ((n as f64 * 0.01).ceil() as usize).max(1);
    1.0 - (0..k).map(|i| (n - 30 - i) as f64 / (n - i) as f64).product::<f64>()
}

#[test]
fn a_user_without_taste_gains_nothing_and_one_who_wants_sim_gains_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let df = controls(dir.path());
    // The database the run used, for the exact null.
    let db_file = std::fs::read_dir(dir.path().join("cache/db"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "choreodb"))
        .unwrap();
    let db = choreo::features::read_database(&db_file).unwrap();
    let allowed = choreo::synthesis::allowed_segments(&db, &Default::default(), Default::default())
        .unwrap()
        .iter()
        .filter(|a| **a)
        .count();
    let h0 = exact_null_hit5(allowed);
    let (d, lo, hi, n) = row(&df, "hit@5", "noise");
    let (search, random) = means(&df, "hit@5", "noise");
    println!(
        "noise user, hit@5 exp - random: {d:+.3} [{lo:+.3}, {hi:+.3}] over {n} pairs; exp {search:.3}, random \
            {random:.3}, exact null {h0:.3} ({allowed} segments)"
    );
    assert!(n >= 60.0, "{n} pairs");
    // No gain shown: a noise user's gain would mean the search reads the hidden utility.
    assert!(lo <= 0.0, "the noise user gains over random: {d:+.3} [{lo:+.3}, {hi:+.3}]");
    // Both arms sit at the exact null, within 4 binomial standard errors (a false alarm about
    // once in 16,000 seed sets; a 95 % interval of a fixed seed set excludes 0 for 1 in 20,
    // which is what a change of the database once drew: -0.183 [-0.367, -0.017]).
    let se = (h0 * (1.0 - h0) / n).sqrt();
    for (arm, v) in [("exp", search), ("random", random)] {
        assert!(
            (v - h0).abs() <= 4.0 * se,
            "{arm}: hit@5 {v:.3} is not the exact null {h0:.3} (4 se = {:.3})",
            4.0 * se
        );
    }
    let (d, lo, hi, n) = row(&df, "hit@5", "sim-target");
    println!("Sim-target user, hit@5 exp - random: {d:+.3} [{lo:+.3}, {hi:+.3}] over {n} pairs");
    assert!(lo > 0.0, "the Sim-target user does not gain clearly over random: {d:+.3} [{lo:+.3}, {hi:+.3}]");
    let (d, lo, hi, _) = row(&df, "regret@5", "sim-target");
    println!("Sim-target user, regret@5 exp - random: {d:+.3} [{lo:+.3}, {hi:+.3}]");
    assert!(hi < 0.0, "the Sim-target user's regret does not fall below random's");
}

/// The arm's and the reference's means of a metric (exp against random).
fn means(df: &polars::prelude::DataFrame, metric: &str, user: &str) -> (f64, f64) {
    use choreo::report::tables::{column_f64, column_str};
    let (m, s, u, r) = (
        column_str(df, "metric").unwrap(),
        column_str(df, "schedule").unwrap(),
        column_str(df, "user").unwrap(),
        column_str(df, "reference").unwrap(),
    );
    let (a, b) = (column_f64(df, "arm_mean").unwrap(), column_f64(df, "reference_mean").unwrap());
    let i = (0..m.len()).find(|&i| m[i] == metric && s[i] == "exp" && u[i] == user && r[i] == "random").unwrap();
    (a[i], b[i])
}

const USERS: &str = r#"
[experiment]
name = "t"
motion = "data/motion/cmu-salsa-sample"
music = ["a.ogg"]
parts = [1]
"#;

fn parse_user(user: &str) -> Result<ExperimentConfig, String> {
    ExperimentConfig::parse(&format!("{USERS}\n[[users]]\nname = \"u\"\n{user}\n"), Path::new("users.toml"))
        .map_err(|e| e.to_string())
}

#[test]
fn users_with_bad_tastes_get_clear_errors() {
    let err = parse_user("kind = \"style\"\nweights = { arm_power = 1.0 }").unwrap_err();
    assert!(
        err.contains("arm_power") && err.contains("arm_energy") && err.contains("turn_rate") && err.contains("travel"),
        "{err}"
    );
    let err = parse_user("kind = \"target\"\ntarget = { kind = \"random\" }\ntemperature = -0.5").unwrap_err();
    assert!(err.contains("temperature") && err.contains("-0.5"), "{err}");
    for bad in ["1.5", "-0.1"] {
        let err = parse_user(&format!("kind = \"noise\"\nrandom_clicks = {bad}")).unwrap_err();
        assert!(err.contains("random_clicks") && err.contains("[0, 1]") && err.contains(bad), "{err}");
    }
    let err = parse_user("kind = \"target\"\ntarget = { kind = \"random\" }\nspace = \"eigen\"").unwrap_err();
    assert!(err.contains("eigen") && err.contains("kinetic"), "{err}");
    let err = parse_user("kind = \"style\"\nweights = { travel = 1.0 }\nchange_taste_after = 3").unwrap_err();
    assert!(err.contains("second_weights"), "{err}");
    // The good ones parse, with their defaults.
    let c = parse_user(
        "kind = \"style\"\nweights = { travel = 1.0, turn_rate = -0.5 }\ntemperature = \
        0.2\nrandom_clicks = 0.1\nchange_taste_after = 3\nsecond_weights = { intensity = 1.0 }",
    )
    .unwrap();
    assert_eq!(c.users[0].change_taste_after, Some(3));
    assert!(parse_user("kind = \"target\"\ntarget = { kind = \"random\" }\nspace = \"geometric\"").is_ok());
}
