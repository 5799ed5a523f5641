//! Experiment configs: unknown keys are rejected by name wherever they appear, and bad inputs
//! (a missing track among several, a part past the end of a song) are reported and skipped,
//! not crashes.

mod common;

use std::path::Path;

use choreo::experiment::{ExperimentConfig, RunOptions, run_experiment};

const BASE: &str = r#"
[experiment]
name = "t"
motion = "data/motion/cmu-salsa-sample"
music = ["data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"]
parts = [1]

[[experiment.schedules]]
name = "exp"
tau = { kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }

[[users]]
name = "seeker"
kind = "target"
target = { kind = "random" }

[check]
mean_s_seg = { max_drop = 0.05 }
"#;

fn parse_err(text: &str) -> String {
    ExperimentConfig::parse(text, Path::new("bad.toml")).expect_err("the config must be rejected").to_string()
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    assert!(ExperimentConfig::parse(BASE, Path::new("ok.toml")).is_ok());
    for (from, to, key) in [
        ("parts = [1]", "parts = [1]\nseedz = [1]", "seedz"),
        ("[check]", "[nonsense]\nx = 1\n[check]", "nonsense"),
        ("name = \"exp\"", "name = \"exp\"\nrhoo = 0.2", "rhoo"),
        ("mean_s_seg = { max_drop = 0.05 }", "mean_sseg = { max_drop = 0.05 }", "mean_sseg"),
        ("mean_s_seg = { max_drop = 0.05 }", "mean_s_seg = { max_dorp = 0.05 }", "max_dorp"),
        ("target = { kind = \"random\" }", "target = { kind = \"random\" }\nlikez = 2", "likez"),
        ("[check]", "[search]\nroundz = 3\n[check]", "roundz"),
    ] {
        let text = BASE.replace(from, to);
        assert_ne!(text, BASE, "the replacement of {from:?} did not apply");
        let err = parse_err(&text);
        assert!(err.contains(key) && err.contains("bad.toml"), "{key}: {err}");
    }
    // A missing required key is named too.
    let err = parse_err(&BASE.replace("parts = [1]\n", ""));
    assert!(err.contains("parts"), "{err}");
}

#[test]
fn a_missing_track_and_a_too_late_part_are_skipped_and_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let text = format!(
        r#"
[paths]
cache_dir = "{cache}"

[experiment]
name = "bad-inputs"
motion = "{motion}"
music = ["{music}", "{missing}"]
seeds = [0]
parts = [2, 999]
rounds = 2
render = "none"
baselines = []

[[users]]
name = "seeker"
kind = "target"
target = {{ kind = "random" }}

[synthesis]
random_baseline = 5
"#,
        cache = tmp.path().join("cache").display(),
        motion = common::repo_str("data/motion/cmu-salsa-sample"),
        music = common::repo_str("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"),
        missing = tmp.path().join("no-such-track.ogg").display(),
    );
    let c = ExperimentConfig::parse(&text, Path::new("bad-inputs.toml")).unwrap();
    let out = tmp.path().join("out");
    let s = run_experiment(&c, &RunOptions { out: Some(out.clone()), threads: Some(2), ..Default::default() })
        .expect("bad inputs are not fatal");
    assert_eq!((s.runs_in_grid, s.executed, s.skipped_music), (2, 1, 1));
    assert!(s.failed.is_empty(), "{:?}", s.failed);
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(manifest.contains("no-such-track.ogg"), "the manifest names the missing file");
    let m: serde_json::Value = serde_json::from_str(&manifest).unwrap();
    assert_eq!(m["skipped_parts"][0]["part"], 999);
    assert_eq!(m["skipped_music"].as_array().map(|a| a.len()), Some(1));
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    assert!(index.contains("no-such-track.ogg") && index.contains("part 999"), "{index}");
    let runs = choreo::report::tables::read_parquet(&out.join("runs.parquet")).unwrap();
    assert_eq!(runs.height(), 1);
}
