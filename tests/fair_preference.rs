//! The fair preference test's parts, on real data (the bundled sample): capture glitches found
//! and kept out, the music-matched random baseline, tastes drawn per seed, tastes from a table
//! made outside the project, the three ways of deciding, and the experiment that puts them
//! together (clusters, the held-out half).

mod common;

use std::io::Write;
use std::path::Path;

use choreo::search::{Arm, Decider, UserContext, UserSpec};
use choreo::session::simulate::SessionInputs;

fn user(toml_text: &str) -> UserSpec {
    toml::from_str(toml_text).unwrap_or_else(|e| panic!("{e}\n{toml_text}"))
}

fn all() -> Vec<bool> {
    vec![true; common::sample_db().segments.len()]
}

/// The text of a bundled take.
fn take_text(name: &str) -> String {
    let bytes = std::fs::read(common::sample_motion().join(name)).unwrap();
    let mut s = String::new();
    std::io::Read::read_to_string(&mut flate2::read::GzDecoder::new(&bytes[..]), &mut s).unwrap();
    s
}

/// Adds marker-like noise to one joint of a BVH text: its first rotation channel swings by
/// `degrees` one way and the other on alternate frames over `frames`.
fn plant_jitter(text: &str, joint: &str, frames: std::ops::Range<usize>, degrees: f64) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let (mut channel, mut offset, mut pending) = (0usize, None, false);
    let mut motion_at = 0;
    for (i, l) in lines.iter().enumerate() {
        let t: Vec<&str> = l.split_whitespace().collect();
        match t.first().copied() {
            Some("JOINT") | Some("ROOT") => pending = t.get(1) == Some(&joint),
            Some("CHANNELS") => {
                let n: usize = t[1].parse().unwrap();
                if pending && offset.is_none() {
                    // The first rotation channel of the joint.
                    offset = Some(channel + t[2..].iter().position(|c| c.ends_with("rotation")).unwrap());
                }
                pending = false;
                channel += n;
            }
            Some("Frame") if l.contains("Time") => {
                motion_at = i + 1;
                break;
            }
            _ => {}
        }
    }
    let offset = offset.unwrap_or_else(|| panic!("no joint {joint}"));
    let mut out: Vec<String> = lines[..motion_at].iter().map(|s| s.to_string()).collect();
    for (f, l) in lines[motion_at..].iter().enumerate() {
        if !frames.contains(&f) {
            out.push(l.to_string());
            continue;
        }
        let mut v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
        v[offset] += if f % 2 == 0 { degrees } else { -degrees };
        out.push(v.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(" "));
    }
    out.join("\n") + "\n"
}

fn gz(path: &Path, text: &str) {
    let mut e = flate2::write::GzEncoder::new(std::fs::File::create(path).unwrap(), flate2::Compression::fast());
    e.write_all(text.as_bytes()).unwrap();
    e.finish().unwrap();
}

fn build(motion: &Path, db: &Path, database: choreo::motion::quality::DatabaseSettings) -> choreo::features::Database {
    let (manifest, manifest_path) = choreo::motion::database::resolve_manifest(motion, None).unwrap();
    let inputs = choreo::motion::database::BuildInputs {
        motion_dir: motion.to_owned(),
        manifest,
        manifest_path,
        settings: Default::default(),
        database,
        independent: false,
    };
    choreo::features::build_or_load(&inputs, &Default::default(), db).unwrap_or_else(|e| panic!("{e}")).db
}

#[test]
fn a_planted_glitch_is_found_listed_and_kept_out_and_a_clean_database_is_barely_flagged() {
    // The clean sample: fewer than 5 % flagged.
    let clean = common::sample_db();
    let share = clean.quality.glitches.len() as f64 / clean.segments.len() as f64;
    println!(
        "clean sample: {} of {} segments flagged, thresholds jitter {:.3}, jump {:.2} m/s",
        clean.quality.glitches.len(),
        clean.segments.len(),
        clean.quality.jitter_threshold,
        clean.quality.jump_threshold
    );
    assert!(share < 0.05, "{share}");

    // The same takes with a tremble planted in one forearm for 100 frames of one take.
    let dir = tempfile::tempdir().unwrap();
    let motion = dir.path().join("motion");
    std::fs::create_dir_all(&motion).unwrap();
    for e in std::fs::read_dir(common::sample_motion()).unwrap().flatten() {
        std::fs::copy(e.path(), motion.join(e.file_name())).unwrap();
    }
    let planted = 600..700;
    gz(
        &motion.join("60_02_scaled.bvh.gz"),
        &plant_jitter(&take_text("60_02_scaled.bvh.gz"), "rForeArm", planted.clone(), 4.0),
    );
    let db = build(&motion, &dir.path().join("planted.choreodb"), Default::default());
    let hits: Vec<_> = db
        .quality
        .glitches
        .iter()
        .filter(|g| g.file.contains("60_02") && g.start_frame < planted.end && g.end_frame > planted.start)
        .collect();
    println!("planted: {:?}", hits);
    assert!(!hits.is_empty(), "the planted tremble is not flagged: {:?}", db.quality.glitches);
    assert!(hits.iter().all(|g| g.reason == choreo::motion::quality::GlitchReason::Jitter && g.robust_z > 3.5));
    // Nothing far from it in that take is flagged because of it.
    let before: usize = clean.quality.glitches.len();
    assert!(
        db.quality.glitches.len() <= before + hits.len() + 1,
        "{} flagged against {before} clean",
        db.quality.glitches.len()
    );
    // Kept out of candidates and synthesis; `choreo db inspect --json` lists it.
    let allowed = choreo::synthesis::allowed_segments(&db, &Default::default(), Default::default()).unwrap();
    for g in &hits {
        assert!(!allowed[g.segment] && db.is_excluded(g.segment));
    }
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(["db", "inspect", "--json"])
        .arg(dir.path().join("planted.choreodb"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let listed = json["glitch_segments"].as_array().unwrap();
    assert!(
        listed.iter().any(|g| g["file"].as_str().unwrap().contains("60_02")
            && g["reason"] == "jitter"
            && g["start_frame"].as_u64().unwrap() < planted.end as u64),
        "{listed:?}"
    );
    for key in ["file", "start_frame", "end_frame", "reason", "score"] {
        assert!(listed.iter().all(|g| !g[key].is_null()), "{key}");
    }
    // exclude_glitches = false keeps every segment (today's behaviour before the flags).
    let keep = build(
        &motion,
        &dir.path().join("kept.choreodb"),
        choreo::motion::quality::DatabaseSettings { exclude_glitches: false, ..Default::default() },
    );
    assert_eq!(keep.quality.glitches.len(), db.quality.glitches.len());
    let allowed = choreo::synthesis::allowed_segments(&keep, &Default::default(), Default::default()).unwrap();
    assert!(hits.iter().all(|g| allowed[g.segment]));
}

/// The inputs of one session on the sample.
fn inputs<'a>(
    settings: &'a choreo::search::SearchSettings,
    user: &'a UserSpec,
    pct: f64,
    seed: u64,
    arm: Arm,
    allowed: &'a [bool],
) -> SessionInputs<'a> {
    SessionInputs {
        settings,
        music_percentile: pct,
        user,
        seed,
        allowed: Some(allowed),
        arm,
        taste: None,
        part: None,
        music_hash: None,
        taste_seed: None,
    }
}

#[test]
fn the_music_matched_random_baseline_shows_what_the_search_would_in_music_fit_and_nothing_else() {
    let db = common::sample_db();
    // Over both roles' segments (the whole sample): the gaps below are measured on that pool.
    let allowed =
        choreo::synthesis::allowed_segments(db, &Default::default(), choreo::synthesis::role::RoleSetting::Any)
            .unwrap();
    let seeker = user("kind = \"target\"\ntarget = { kind = \"random\" }\nspace = \"kinetic\"\ntemperature = 0.3");
    let (mut worst_round, mut gaps, mut same) = (0.0f64, Vec::new(), 0usize);
    for rho in [0.3, 0.7] {
        let settings = choreo::search::SearchSettings {
            rho: choreo::search::Schedule::Constant { value: rho },
            rounds: 8,
            ..Default::default()
        };
        for (seed, pct) in [(1u64, 0.1), (2, 0.5), (3, 0.9), (4, 0.3)] {
            let search =
                choreo::session::simulate::run_arm(db, &inputs(&settings, &seeker, pct, seed, Arm::Search, &allowed))
                    .unwrap();
            let matched = choreo::session::simulate::run_arm(
                db,
                &inputs(&settings, &seeker, pct, seed, Arm::RandomMusic, &allowed),
            )
            .unwrap();
            let random =
                choreo::session::simulate::run_arm(db, &inputs(&settings, &seeker, pct, seed, Arm::Random, &allowed))
                    .unwrap();
            assert_eq!(search.rounds.len(), matched.rounds.len());
            for (a, b) in search.rounds.iter().zip(&matched.rounds) {
                worst_round = worst_round.max((a.mean_rel - b.mean_rel).abs());
                same += a.candidates.iter().filter(|c| b.candidates.contains(c)).count();
            }
            let mean = |s: &choreo::session::simulate::SessionResult| {
                s.rounds.iter().map(|r| r.mean_rel).sum::<f64>() / s.rounds.len() as f64
            };
            gaps.push((mean(&search) - mean(&matched), mean(&search) - mean(&random)));
            // The draw is its own: each segment shown once, only allowed ones.
            let shown: Vec<usize> = matched.rounds.iter().flat_map(|r| r.candidates.iter().copied()).collect();
            let mut distinct = shown.clone();
            distinct.sort_unstable();
            distinct.dedup();
            assert_eq!(distinct.len(), shown.len());
            assert!(shown.iter().all(|&s| allowed[s]));
        }
    }
    println!(
        "mean rel gaps (search - random_music, search - random): {gaps:?}; worst round {worst_round:.4}; shared candidates {same}"
    );
    for (m, _) in &gaps {
        assert!(m.abs() <= 0.02, "random_music's mean rel is {m:+.4} off the search's");
    }
    // Plain random is not matched (the search fits the music at rho 0.7 far better).
    assert!(gaps.iter().any(|(_, r)| *r > 0.1), "{gaps:?}");
    assert!(worst_round < 0.06, "a round's mean rel is {worst_round:.4} off");
    // It is not a copy of the search's candidates.
    assert!(same < 8 * 8 * 6 / 4, "{same} of the search's candidates shown again");
}

#[test]
fn a_drawn_taste_is_one_per_seed_reproducible_and_written_out() {
    let a = UserSpec::drawn_weights(3, 11);
    assert_eq!(a, UserSpec::drawn_weights(3, 11));
    assert_eq!(a.len(), 3);
    assert!(a.values().all(|w| (0.5..=1.5).contains(&w.abs())), "{a:?}");
    let others: Vec<_> = (12..20).map(|s| UserSpec::drawn_weights(3, s)).collect();
    assert!(others.iter().filter(|o| **o != a).count() >= 7, "{others:?}");
    let u = user("kind = \"style\"\ndraw = 3");
    assert_eq!(u.taste_unit(), choreo::search::TasteUnit::Seed);
    let text = u.describe_taste(11);
    for (k, v) in &a {
        assert!(text.contains(&format!("{k} {v:+.2}")), "{text}");
    }
    // The decider uses it: the same taste seed gives the same utilities, whatever the session.
    let db = common::sample_db();
    let table = choreo::search::TasteTable::compute(db, &db.joint_map.clone().unwrap_or_default()).unwrap();
    let cx = |seed, taste_seed| UserContext {
        taste: Some(&table),
        seed,
        taste_seed: Some(taste_seed),
        allowed: &[],
        music_rel: None,
        replay: None,
    };
    let allowed = all();
    let z = |seed, ts| {
        Decider::in_context(&u, db, &UserContext { allowed: &allowed, ..cx(seed, ts) })
            .unwrap()
            .taste_at(0)
            .unwrap()
            .z
            .clone()
    };
    assert_eq!(z(1, 11), z(2, 11));
    assert_ne!(z(1, 11), z(1, 12));
    // And the utility is the weighted sum of the properties it names.
    let expected: Vec<f64> = (0..db.segments.len())
        .map(|m| a.iter().map(|(k, w)| w * table.z[choreo::search::TasteTable::property(k).unwrap()][m]).sum())
        .collect();
    let d = Decider::in_context(&u, db, &UserContext { allowed: &allowed, ..cx(1, 11) }).unwrap();
    let raw = &d.taste_at(0).unwrap().raw;
    assert!(raw.iter().zip(&expected).all(|(x, y)| (x - y).abs() < 1e-9));
    // Bad draws are named.
    for (bad, want) in [
        ("draw = 0", "draw must lie"),
        ("draw = 7", "draw must lie"),
        ("draw = 2\nweights = { travel = 1.0 }", "either weights or draw"),
    ] {
        let err = user(&format!("kind = \"style\"\n{bad}")).validate().unwrap_err().to_string();
        assert!(err.contains(want), "{err}");
    }
}

/// The rows of a utility CSV: (file key, frame, utility).
fn csv_rows(text: &str) -> Vec<(String, usize, f64)> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("file"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (choreo::search::taste_file::take_key(f[0]), f[1].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect()
}

#[test]
fn a_table_user_reads_utilities_made_outside_and_a_table_that_does_not_match_is_named() {
    let db = common::sample_db();
    let path = common::repo("data/tastes/hands-at-shoulders.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let rows = csv_rows(&text);
    let u = user(&format!("kind = \"table\"\nutility = \"{}\"", path.display()));
    let d = Decider::new(&u, db, None, 0, &all()).unwrap();
    let raw = &d.taste_at(0).unwrap().raw;
    // Each segment takes the row of its file nearest its first frame (in the file's numbering).
    for s in (0..db.segments.len()).step_by(7) {
        let seg = &db.segments[s];
        let take = &db.takes[seg.take];
        let start = seg.start_frame + take.trimmed_frames;
        let key = choreo::search::taste_file::take_key(&take.path);
        let nearest = rows.iter().filter(|r| r.0 == key).min_by_key(|r| (r.1 as i64 - start as i64).abs()).unwrap();
        assert!((nearest.1 as i64 - start as i64).abs() <= 3, "rows every 6 frames: {} vs {start}", nearest.1);
        assert_eq!(raw[s], nearest.2, "segment {s}");
    }
    assert_eq!(u.taste_unit(), choreo::search::TasteUnit::Fixed);
    let dir = tempfile::tempdir().unwrap();
    // Only the lead's takes: half the segments, an error that names the unmatched.
    let lead: String = text.lines().filter(|l| !l.starts_with("61_")).map(|l| format!("{l}\n")).collect();
    let p = dir.path().join("lead.csv");
    std::fs::write(&p, lead).unwrap();
    let err =
        match Decider::new(&user(&format!("kind = \"table\"\nutility = \"{}\"", p.display())), db, None, 0, &all()) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("a table of half the takes was accepted"),
        };
    assert!(err.contains("lead.csv") && err.contains("61_0") && err.contains("90 %"), "{err}");
    // Rows too far from every segment start (every 200 frames) match too few.
    let sparse: String = text
        .lines()
        .filter(|l| {
            l.starts_with("file")
                || l.split(',').nth(1).and_then(|f| f.parse::<usize>().ok()).is_some_and(|f| f % 198 == 0)
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let p = dir.path().join("sparse.csv");
    std::fs::write(&p, sparse).unwrap();
    assert!(
        Decider::new(&user(&format!("kind = \"table\"\nutility = \"{}\"", p.display())), db, None, 0, &all()).is_err()
    );
    // A missing file is named.
    let err = Decider::new(&user("kind = \"table\"\nutility = \"no/such.csv\""), db, None, 0, &all())
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("no/such.csv"), "{err}");
}

#[test]
fn each_decision_rule_likes_what_it_says_on_a_fixed_round() {
    let db = common::sample_db();
    let target = 40;
    let spec = |extra: &str| {
        user(&format!(
            "kind = \"target\"\ntarget = {{ kind = \"segment\", id = {target} }}\nspace = \"kinetic\"\n{extra}"
        ))
    };
    let candidates: Vec<usize> = (0..6).map(|i| (11 + 29 * i) % db.segments.len()).collect();
    let z = Decider::new(&spec(""), db, None, 0, &all()).unwrap().taste_at(0).unwrap().z.clone();
    let best = *candidates.iter().max_by(|&&a, &&b| z[a].total_cmp(&z[b]).then(b.cmp(&a))).unwrap();
    // softmax and probit at temperature 0: the best.
    for rule in ["softmax", "probit"] {
        let mut d = Decider::new(&spec(&format!("decider = \"{rule}\"")), db, None, 0, &all()).unwrap();
        let (liked, rejected) = d.decide(0, &candidates);
        assert_eq!(liked, vec![best], "{rule}");
        assert_eq!(rejected.len(), 5);
    }
    // probit with noise: reproducible per seed, mostly but not always the best.
    let picks = |rule: &str| -> Vec<usize> {
        (0..300)
            .map(|seed| {
                Decider::new(&spec(&format!("decider = \"{rule}\"\ntemperature = 1.0")), db, None, seed, &all())
                    .unwrap()
                    .decide(0, &candidates)
                    .0[0]
            })
            .collect()
    };
    let p = picks("probit");
    assert_eq!(p, picks("probit"));
    let share = p.iter().filter(|&&x| x == best).count() as f64 / p.len() as f64;
    println!("probit at sd 1: the best liked in {share:.2} of 300 sessions");
    assert!(share > 0.3 && share < 0.98, "{share}");
    // satisfice: every candidate in the top `accept` share, and nothing else; maybe nothing.
    for accept in [0.05, 0.3, 0.6] {
        let mut d =
            Decider::new(&spec(&format!("decider = \"satisfice\"\naccept = {accept}")), db, None, 0, &all()).unwrap();
        let bar = d.taste_at(0).unwrap().quantile_from_top(accept);
        let (liked, rejected) = d.decide(0, &candidates);
        let want: Vec<usize> = candidates.iter().copied().filter(|&c| z[c] >= bar).collect();
        assert_eq!(liked, want, "accept {accept}");
        assert_eq!(rejected.len(), 6 - want.len());
    }
    let mut d = Decider::new(&spec("decider = \"satisfice\"\naccept = 0.01"), db, None, 0, &all()).unwrap();
    let poor: Vec<usize> = {
        let mut by: Vec<usize> = (0..db.segments.len()).collect();
        by.sort_by(|&a, &b| z[a].total_cmp(&z[b]));
        by[..6].to_vec()
    };
    let (liked, rejected) = d.decide(0, &poor);
    assert!(liked.is_empty() && rejected.len() == 6, "a satisficer shown nothing good likes nothing");
}

#[test]
fn the_fair_experiment_clusters_by_taste_matches_the_music_and_reports_on_held_out_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let table = common::repo_str("data/tastes/medium-footwork.csv");
    let text = format!(
        r#"
[paths]
cache_dir = "{cache}"

[experiment]
name = "fair"
motion = "{motion}"
music = ["{a}", "{b}"]
seeds = [0, 1, 2, 3]
parts = [4, 10]
rounds = 4
rho = [0.5]
users = ["drawn", "outside"]
render = "none"
measures_random = 0
baselines = ["random_music", "random"]
references = ["random_music", "random"]
select_on = "even_seeds"
fix = "none"

[[experiment.schedules]]
name = "exp"
tau = {{ kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }}

[[experiment.schedules]]
name = "exp-kinetic"
tau = {{ kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }}
feedback_space = "kinetic"

[[users]]
name = "drawn"
kind = "style"
draw = 2
decider = "probit"
temperature = 0.3
music_weight = 0.5

[[users]]
name = "outside"
kind = "table"
utility = "{table}"
"#,
        cache = cache.display(),
        motion = common::sample_motion().display(),
        a = common::vibe_ace().display(),
        b = common::caribbean().display(),
    );
    let config = choreo::experiment::ExperimentConfig::parse(&text, Path::new("fair.toml")).unwrap();
    let out = dir.path().join("out");
    let opts = choreo::experiment::RunOptions { out: Some(out.clone()), threads: Some(2), ..Default::default() };
    let summary = choreo::experiment::run_experiment(&config, &opts).unwrap();
    assert!(summary.failed.is_empty(), "{:?}", summary.failed);
    // The same bytes on one thread: the twins' shadow searches, the drawn tastes and the
    // cluster bootstrap depend on what they are, not on who runs them.
    let one = dir.path().join("one");
    let opts = choreo::experiment::RunOptions { out: Some(one.clone()), threads: Some(1), ..Default::default() };
    assert!(choreo::experiment::run_experiment(&config, &opts).unwrap().failed.is_empty());
    for table in ["runs.parquet", "rounds.parquet", "comparisons.parquet", "selected.parquet"] {
        assert!(std::fs::read(out.join(table)).unwrap() == std::fs::read(one.join(table)).unwrap(), "{table} differs");
    }
    let read = |name: &str| choreo::report::tables::read_parquet(&out.join(name)).unwrap();
    let runs = read("runs.parquet");
    let col = |df: &polars::prelude::DataFrame, c: &str| -> Vec<String> {
        match choreo::report::tables::column_str(df, c) {
            Ok(v) => v,
            Err(_) => choreo::report::tables::column_f64(df, c)
                .unwrap()
                .iter()
                .map(|x| if x.fract() == 0.0 { format!("{}", *x as i64) } else { format!("{x}") })
                .collect(),
        }
    };
    let (user_c, seed_c, taste_c, unit_c, sched_c, fs_c) = (
        col(&runs, "user"),
        col(&runs, "seed"),
        col(&runs, "taste"),
        col(&runs, "taste_unit"),
        col(&runs, "schedule"),
        col(&runs, "feedback_space"),
    );
    // One taste per (user, seed): the same on both tracks and every arm, another for another seed.
    let mut by_seed = std::collections::BTreeMap::new();
    for i in 0..runs.height() {
        if user_c[i] == "drawn" {
            assert_eq!(unit_c[i], "seed");
            let t = by_seed.entry(seed_c[i].clone()).or_insert_with(|| taste_c[i].clone());
            assert_eq!(*t, taste_c[i]);
            assert!(taste_c[i].contains("music fit x 0.5"), "{}", taste_c[i]);
        } else {
            assert_eq!(unit_c[i], "fixed");
        }
        if sched_c[i] == "exp-kinetic" {
            assert_eq!(fs_c[i], "kinetic");
        }
    }
    let distinct: std::collections::BTreeSet<&String> = by_seed.values().collect();
    assert!(distinct.len() >= 3, "{by_seed:?}");
    let cmp = read("comparisons.parquet");
    let (metric, sched, user_, refc, pairs, clusters, diff) = (
        col(&cmp, "metric"),
        col(&cmp, "schedule"),
        col(&cmp, "user"),
        col(&cmp, "reference"),
        col(&cmp, "pairs"),
        col(&cmp, "clusters"),
        col(&cmp, "diff"),
    );
    let mut seen = 0;
    for i in 0..cmp.height() {
        if metric[i] != "hit@5" || refc[i] != "random_music" {
            continue;
        }
        seen += 1;
        let (p, c): (usize, usize) = (pairs[i].parse().unwrap(), clusters[i].parse().unwrap());
        // 2 tracks x 4 seeds x 2 parts = 16 pairs; a drawn taste per seed: 8 clusters; a fixed
        // table taste: one per track.
        assert_eq!(p, 16, "{}", sched[i]);
        assert_eq!(c, if user_[i] == "drawn" { 8 } else { 2 }, "{} {}", sched[i], user_[i]);
    }
    assert_eq!(seen, 4, "exp and exp-kinetic against their own random_music twins, for two users");
    // The music fit of random_music matches its schedule's.
    for i in 0..cmp.height() {
        if metric[i] == "mean_rel" && refc[i] == "random_music" {
            let d: f64 = diff[i].parse().unwrap();
            assert!(d.abs() < 0.02, "{} {}: mean rel {d:+.4} off", sched[i], user_[i]);
        }
    }
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    assert!(
        index.contains("**even seeds**") && index.contains("**odd seeds**") && index.contains("chosen among 2 arms"),
        "{index}"
    );
    let selected = read("selected.parquet");
    assert!(selected.height() > 0);
    // Reported on the odd seeds only: half the pairs.
    assert!(col(&selected, "pairs").iter().all(|p| p == "8"), "{:?}", col(&selected, "pairs"));
}
