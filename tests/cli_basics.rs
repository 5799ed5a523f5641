//! The command line as a user meets it: help for every command, JSON from `db build`, `db
//! inspect` and `music analyze`, plots, config errors that name the key, `config show`
//! round-tripping, and missing files reported without a panic. Every command runs with
//! `CHOREO_CACHE_DIR` pointing into a temporary folder.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

fn choreo(cache: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(args)
        .env("CHOREO_CACHE_DIR", cache)
        .env_remove("RUST_LOG")
        .output()
        .expect("the binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Runs and expects success; returns stdout.
fn ok(cache: &Path, args: &[&str]) -> String {
    let o = choreo(cache, args);
    assert!(o.status.success(), "choreo {args:?} failed ({}):\n{}", o.status, text(&o.stderr));
    assert!(!text(&o.stderr).contains("panicked"), "{}", text(&o.stderr));
    text(&o.stdout)
}

/// Runs and expects a clean failure (non-zero, no panic); returns stderr.
fn fails(cache: &Path, args: &[&str]) -> String {
    let o = choreo(cache, args);
    let err = text(&o.stderr);
    assert!(!o.status.success(), "choreo {args:?} should fail; stdout:\n{}", text(&o.stdout));
    assert_eq!(
        o.status.code(),
        Some(2),
        "choreo {args:?}: exit status {} (errors exit 2; a panic gives 101):\n{err}",
        o.status
    );
    assert!(!err.contains("panicked"), "choreo {args:?} panicked:\n{err}");
    assert!(err.contains("error"), "choreo {args:?}: no error message:\n{err}");
    err
}

fn squash(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[test]
fn help_for_every_command_exits_zero_and_describes_it() {
    let tmp = tempfile::tempdir().unwrap();
    let top = squash(&ok(tmp.path(), &["--help"]));
    assert!(top.contains("choreographic authoring") && top.contains("Usage: choreo"), "{top}");
    let cases: &[(&[&str], &str)] = &[
        (&["config"], "Show configurations"),
        (&["config", "show"], "resolved configuration"),
        (&["db"], "Build, inspect and export motion databases"),
        (&["db", "build"], "Load every BVH under a folder"),
        (&["db", "inspect"], "Report on a database's features"),
        (&["db", "export"], "Export the segment table"),
        (&["music"], "Analyse music"),
        (&["music", "analyze"], "Decode a track, track its beats"),
        (&["search"], "candidate search session"),
        (&["synth"], "Synthesize a whole dance"),
        (&["render"], "Render a dance"),
        (&["render-candidates"], "Render up to 6 candidates"),
        (&["run"], "Run (or resume) an experiment"),
        (&["report"], "Merge the finished runs"),
        (&["check"], "headline measures"),
        (&["slurm"], "Slurm cluster"),
        (&["metrics"], "Every dance measure"),
        (&["scale"], "The scaling experiment"),
        (&["variety"], "The variety experiment"),
        (&["serve"], "The authoring page"),
    ];
    // Every command clap knows, nested ones too, is in the list above: a new command gets its
    // help checked or this fails.
    fn walk(c: &clap::Command, path: Vec<String>, out: &mut Vec<Vec<String>>) {
        for s in c.get_subcommands().filter(|s| s.get_name() != "help") {
            let mut p = path.clone();
            p.push(s.get_name().to_string());
            out.push(p.clone());
            walk(s, p, out);
        }
    }
    let mut all = Vec::new();
    walk(&<choreo::cli::Cli as clap::CommandFactory>::command(), vec![], &mut all);
    for cmd in &all {
        assert!(
            cases.iter().any(|(c, _)| c.iter().map(|s| s.to_string()).collect::<Vec<_>>() == *cmd),
            "`choreo {}` is not covered by this test",
            cmd.join(" ")
        );
    }
    assert!(all.len() >= cases.len());
    for (cmd, phrase) in cases {
        if cmd.len() == 1 {
            assert!(top.contains(&format!(" {} ", cmd[0])), "top-level help does not list `{}`", cmd[0]);
        }
        let mut args: Vec<&str> = cmd.to_vec();
        args.push("--help");
        let help = squash(&ok(tmp.path(), &args));
        assert!(help.contains(phrase), "`choreo {}` --help lacks {phrase:?}:\n{help}", cmd.join(" "));
        assert!(
            help.contains(&format!("Usage: choreo {}", cmd.join(" "))),
            "`choreo {}` --help:\n{help}",
            cmd.join(" ")
        );
    }
    // The version.
    let v = ok(tmp.path(), &["--version"]);
    assert!(v.contains(env!("CARGO_PKG_VERSION")), "{v}");
    // No subcommand at all: usage on stderr, non-zero.
    let o = choreo(tmp.path(), &[]);
    assert!(!o.status.success() && text(&o.stderr).contains("Usage"));
}

#[test]
fn db_build_and_inspect_print_json() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let db = tmp.path().join("sample.choreodb");
    let motion = common::repo("data/motion/cmu-salsa-sample");
    let out =
        ok(&cache, &["db", "build", "--motion", motion.to_str().unwrap(), "--json", "--out", db.to_str().unwrap()]);
    let j: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("not JSON ({e}):\n{out}"));
    assert!(db.is_file());
    assert_eq!(j["cache_hit"], Value::Bool(false));
    let files = j["files"].as_array().expect("files is an array");
    assert_eq!(files.len(), 8);
    let mut total = 0;
    for f in files {
        let path = f["path"].as_str().unwrap();
        assert!(path.ends_with(".bvh.gz"), "{path}");
        assert!(f["frames"].as_u64().unwrap() > 1800, "{f}");
        assert!((f["frame_time_s"].as_f64().unwrap() - 1.0 / 60.0).abs() < 1e-9, "{f}");
        let tempo = f["tempo_bpm"].as_f64().unwrap();
        assert!((100.0..=220.0).contains(&tempo), "{f}");
        let segs = f["segments"].as_u64().unwrap();
        assert!(segs >= 10, "{f}");
        total += segs;
    }
    let segments = j["segments"].as_u64().unwrap();
    assert_eq!(segments, total, "segments is the sum over files");
    assert_eq!(j["skipped"], Value::Array(vec![]));
    // A second run is a cache hit with the same numbers.
    let again: Value = serde_json::from_str(&ok(
        &cache,
        &["db", "build", "--motion", motion.to_str().unwrap(), "--json", "--out", db.to_str().unwrap()],
    ))
    .unwrap();
    assert_eq!(again["cache_hit"], Value::Bool(true));
    assert_eq!(again["files"], j["files"]);

    let out = ok(&cache, &["db", "inspect", db.to_str().unwrap(), "--json"]);
    let r: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("not JSON ({e}):\n{out}"));
    assert_eq!(r["segments"].as_u64(), Some(segments));
    let rank = r["successor_median_rank"].as_f64().expect("successor_median_rank is a number");
    assert!((1.0..=5.0).contains(&rank), "{rank}");
    // Text output works too.
    let t = ok(&cache, &["db", "inspect", db.to_str().unwrap()]);
    assert!(t.contains(&format!("{segments} segments")), "{t}");

    // Without --out the database goes under $CHOREO_CACHE_DIR.
    ok(&cache, &["db", "build", "--motion", motion.to_str().unwrap()]);
    assert!(cache.join("db").join("cmu-salsa-sample.choreodb").is_file(), "CHOREO_CACHE_DIR is not honoured");
}

#[test]
fn music_analyze_prints_json_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let track = common::repo("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg");
    let out = ok(&cache, &["music", "analyze", track.to_str().unwrap(), "--json", "--no-cache"]);
    let j: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("not JSON ({e}):\n{out}"));
    assert!((j["duration_s"].as_f64().unwrap() - 61.4589).abs() < 0.01, "{}", j["duration_s"]);
    let tempo = j["tempo_bpm"].as_f64().unwrap();
    assert!((tempo - 129.199).abs() / 129.199 < 0.02, "{tempo}");
    let beats: Vec<f64> = j["beats_s"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(beats.len() > 100 && beats.windows(2).all(|w| w[1] > w[0]));
    let bars = j["bars"].as_array().unwrap();
    assert!(bars.len() >= 25, "{} bars", bars.len());
    for b in bars {
        let (s, e, r) = (b["start_s"].as_f64().unwrap(), b["end_s"].as_f64().unwrap(), b["rms_mean"].as_f64().unwrap());
        assert!(s < e && e <= 61.5 && r > 0.0 && r < 1.0, "{b}");
    }
    assert!(!cache.join("music").exists(), "--no-cache must not write the cache");

    // With the cache: written, then the same answer.
    let cached: Value =
        serde_json::from_str(&ok(&cache, &["music", "analyze", track.to_str().unwrap(), "--json"])).unwrap();
    assert!(cache.join("music").is_dir());
    assert_eq!(cached["bars"], j["bars"]);

    let png = tmp.path().join("p.png");
    ok(&cache, &["music", "analyze", track.to_str().unwrap(), "--no-cache", "--plot", png.to_str().unwrap()]);
    let bytes = std::fs::read(&png).expect("the PNG is written");
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 2000, "{} bytes", bytes.len());
    let svg = std::fs::read_to_string(tmp.path().join("p.svg")).expect("the SVG is written beside it");
    assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"), "{}", &svg[..svg.len().min(200)]);
}

#[test]
fn unknown_config_keys_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "[motion.beats]\nsmoothing_seconds = 0.1\n").unwrap();
    let err = fails(&cache, &["config", "show", bad.to_str().unwrap()]);
    assert!(err.contains("smoothing_seconds") && err.contains(&bad.display().to_string()), "{err}");
    let motion = common::repo("data/motion/cmu-salsa-sample");
    let err = fails(
        &cache,
        &[
            "--config",
            bad.to_str().unwrap(),
            "db",
            "build",
            "--motion",
            motion.to_str().unwrap(),
            "--out",
            tmp.path().join("x.db").to_str().unwrap(),
        ],
    );
    assert!(err.contains("smoothing_seconds"), "{err}");
    let top = tmp.path().join("top.toml");
    std::fs::write(&top, "[musik]\ntempo = 1\n").unwrap();
    let err = fails(&cache, &["config", "show", top.to_str().unwrap()]);
    assert!(err.contains("musik"), "{err}");
    // An unknown key in a dataset manifest, likewise.
    let manifest = tmp.path().join("manifest.toml");
    std::fs::write(&manifest, "[dataset]\nframe_tme_s = 0.01\n").unwrap();
    let err = fails(
        &cache,
        &[
            "db",
            "build",
            "--motion",
            motion.to_str().unwrap(),
            "--manifest",
            manifest.to_str().unwrap(),
            "--out",
            tmp.path().join("y.db").to_str().unwrap(),
        ],
    );
    assert!(err.contains("frame_tme_s") && err.contains(&manifest.display().to_string()), "{err}");
}

#[test]
fn config_show_prints_toml_that_parses_back() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let out = ok(&cache, &["config", "show"]);
    let c = choreo::config::Config::parse(&out, Path::new("shown.toml")).unwrap_or_else(|e| panic!("{e}\n{out}"));
    assert_eq!(c.paths.cache_dir, cache, "the defaults honour CHOREO_CACHE_DIR");
    let mut want = choreo::config::Config::default();
    want.paths.cache_dir = cache.clone();
    assert_eq!(c, want, "`config show` prints the defaults");
    // A partial file comes back resolved: the value set, every other default filled in.
    let partial = tmp.path().join("partial.toml");
    std::fs::write(&partial, "[features]\neigen_k = 5\n[motion.segment]\nhop_counts = 2\n").unwrap();
    let out = ok(&cache, &["config", "show", partial.to_str().unwrap()]);
    let c = choreo::config::Config::parse(&out, Path::new("shown.toml")).unwrap_or_else(|e| panic!("{e}\n{out}"));
    assert_eq!(c.features.eigen_k, 5);
    assert_eq!(c.motion.segment.hop_counts, 2);
    assert_eq!(c.music, want.music);
    assert_eq!(c.search, want.search);
    // And printing the printed form again gives the same text.
    let shown = tmp.path().join("shown.toml");
    std::fs::write(&shown, &out).unwrap();
    assert_eq!(ok(&cache, &["config", "show", shown.to_str().unwrap()]), out);
}

#[test]
fn missing_files_fail_cleanly_naming_the_path() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let gone = tmp.path().join("no_such_track.ogg");
    let err = fails(&cache, &["music", "analyze", gone.to_str().unwrap(), "--json", "--no-cache"]);
    assert!(err.contains(&gone.display().to_string()), "{err}");
    let gone_dir = tmp.path().join("no_such_motion");
    let err = fails(
        &cache,
        &["db", "build", "--motion", gone_dir.to_str().unwrap(), "--out", tmp.path().join("x.db").to_str().unwrap()],
    );
    assert!(err.contains(&gone_dir.display().to_string()), "{err}");
    let gone_db = tmp.path().join("no_such.choreodb");
    let err = fails(&cache, &["db", "inspect", gone_db.to_str().unwrap(), "--json"]);
    assert!(err.contains(&gone_db.display().to_string()), "{err}");
    let gone_cfg = tmp.path().join("no_such_config.toml");
    let err = fails(&cache, &["--config", gone_cfg.to_str().unwrap(), "config", "show"]);
    assert!(err.contains(&gone_cfg.display().to_string()), "{err}");
    // A file that is not a database.
    let not_db = tmp.path().join("not.choreodb");
    std::fs::write(&not_db, "hello").unwrap();
    let err = fails(&cache, &["db", "inspect", not_db.to_str().unwrap()]);
    assert!(err.contains(&not_db.display().to_string()) && err.contains("not a choreo motion database"), "{err}");
}

/// Every shipped config (stage, experiment and scaling configs, dataset manifests) resolves in
/// `config show`, and what it prints reads back to the same config (the issue: `config show`
/// refused every experiment file with "unknown field `experiment`").
#[test]
fn config_show_resolves_every_shipped_file() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let mut files = Vec::new();
    for dir in ["configs", "configs/datasets", "experiments"] {
        for e in std::fs::read_dir(common::repo(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    files.sort();
    assert!(files.len() >= 7, "{files:?}");
    let mut kinds = std::collections::BTreeSet::new();
    for f in &files {
        let out = ok(&cache, &["config", "show", f.to_str().unwrap()]);
        let kind = out.lines().next().unwrap_or("").to_string();
        kinds.insert(kind.clone());
        let shown = tmp.path().join("shown.toml");
        std::fs::write(&shown, &out).unwrap();
        assert_eq!(
            ok(&cache, &["config", "show", shown.to_str().unwrap()]),
            out,
            "{}: the printed form resolves to itself",
            f.display()
        );
        if kind.contains("experiment") {
            let a = choreo::experiment::ExperimentConfig::load(f).unwrap();
            let mut b = choreo::experiment::ExperimentConfig::load(&shown).unwrap();
            // The printed cache folder is the test's CHOREO_CACHE_DIR.
            b.stages.paths = a.stages.paths.clone();
            assert_eq!(a, b, "{}", f.display());
        }
    }
    for k in ["experiment config", "scaling config", "dataset manifest"] {
        assert!(kinds.iter().any(|x| x.contains(k)), "no shipped {k}: {kinds:?}");
    }
}
