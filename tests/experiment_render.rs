//! Rendering inside an experiment: the selected run gets a video, or (where no renderer,
//! adapter or ffmpeg is available) an error recorded in its record, the manifest and the
//! index, while its results are kept.

use std::path::Path;

use choreo::experiment::{run_experiment, ExperimentConfig, RunOptions};

fn repo(p: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p).display().to_string()
}

/// Two runs of a tiny sweep; the first is rendered, at a size that renders in seconds.
fn config(tmp: &Path) -> ExperimentConfig {
    let text = format!(
        r#"
[paths]
cache_dir = "{cache}"

[experiment]
name = "render"
motion = "{motion}"
music = ["{music}"]
seeds = [0, 1]
parts = [2]
rounds = 2
render = "first"
baselines = []

[[users]]
name = "seeker"
kind = "target"
target = {{ kind = "random" }}

[synthesis]
random_baseline = 5

[render]
width = 64
height = 48
fps = 4.0
antialias = "none"
"#,
        cache = tmp.join("cache").display(),
        motion = repo("data/motion/cmu-salsa-sample"),
        music = repo("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"),
    );
    ExperimentConfig::parse(&text, Path::new("render.toml")).unwrap()
}

#[test]
fn a_render_is_a_video_or_a_recorded_error_never_lost_results() {
    let tmp = tempfile::tempdir().unwrap();
    let c = config(tmp.path());
    let out = tmp.path().join("out");
    let s = run_experiment(&c, &RunOptions { out: Some(out.clone()), threads: Some(2), ..Default::default() }).unwrap();
    assert_eq!(s.report.runs_done, 2, "both runs keep their results");
    assert_eq!(s.report.videos.len() + s.report.render_errors.len(), 1, "exactly one run was rendered");
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    if let Some(v) = s.report.videos.first() {
        assert!(out.join(v).is_file(), "{v} missing");
        assert!(index.contains(v.as_str()), "the index links the video");
        eprintln!("rendered {v}");
    } else {
        let (id, err) = &s.report.render_errors[0];
        assert!(index.contains(id.as_str()) && index.contains("rendering failed"), "{index}");
        assert!(manifest.contains(&err[..err.len().min(20)]), "the manifest records the render error");
        eprintln!("render failed as recorded: {err}");
    }
    // Only the first run is selected; the other has no render record.
    let second = &choreo::experiment::grid::grid(&c)[1].id;
    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("runs").join(second).join("done.json")).unwrap()).unwrap();
    assert!(rec["render"].is_null());
}

#[test]
fn a_failed_render_is_recorded_and_the_results_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let c = config(tmp.path());
    let out = tmp.path().join("out");
    // A folder where the video should go: no renderer can write the file.
    let first = &choreo::experiment::grid::grid(&c)[0].id;
    std::fs::create_dir_all(out.join("videos").join(format!("{first}.mp4")).join("blocker")).unwrap();
    let s = run_experiment(&c, &RunOptions { out: Some(out.clone()), threads: Some(2), ..Default::default() }).unwrap();
    assert!(s.failed.is_empty(), "a render failure is not a failed run: {:?}", s.failed);
    assert_eq!(s.report.runs_done, 2);
    assert!(s.report.videos.is_empty());
    assert_eq!(s.report.render_errors.len(), 1);
    let (id, err) = &s.report.render_errors[0];
    assert_eq!(id, first);
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    assert!(index.contains("rendering failed"), "{index}");
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["render"][0]["error"].as_str(), Some(err.as_str()));
    let runs = choreo::report::tables::read_parquet(&out.join("runs.parquet")).unwrap();
    assert_eq!(choreo::report::tables::column_str(&runs, "video").unwrap(), vec![String::new(), String::new()]);
}
