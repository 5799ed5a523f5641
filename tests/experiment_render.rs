//! Rendering inside an experiment: the selected run gets a video; a render that fails is an
//! error recorded in its record, the manifest and the index, while its results are kept.

mod common;

use std::path::Path;

use choreo::experiment::{ExperimentConfig, RunOptions, run_experiment};

/// Two runs of a tiny sweep; the first is rendered, at a size that renders in seconds.
fn config(tmp: &Path) -> ExperimentConfig {
    let text = common::experiment_toml(
        &tmp.join("cache"),
        "render",
        "seeds = [0, 1]\nparts = [2]\nrounds = 2\nrender = \"first\"\nbaselines = []",
        "[synthesis]\nrandom_baseline = 5\n\n[render]\nwidth = 64\nheight = 48\nfps = 4.0\nantialias = \"none\"",
    );
    ExperimentConfig::parse(&text, Path::new("render.toml")).unwrap()
}

/// Here and in CI a renderer exists (lavapipe, ffmpeg): the selected run must get a video that
/// ffprobe reads, with the run's frames and the music; a machine without one fails this test
/// rather than passing on a recorded error (the failure path is the next test's).
#[test]
fn the_selected_run_gets_a_video_with_its_music() {
    let tmp = tempfile::tempdir().unwrap();
    let c = config(tmp.path());
    let out = tmp.path().join("out");
    let s = run_experiment(&c, &RunOptions { out: Some(out.clone()), threads: Some(2), ..Default::default() }).unwrap();
    assert_eq!(s.report.runs_done, 2, "both runs keep their results");
    assert!(s.report.render_errors.is_empty(), "rendering failed: {:?}", s.report.render_errors);
    assert_eq!(s.report.videos.len(), 1, "exactly one run is rendered: {:?}", s.report.videos);
    let v = &s.report.videos[0];
    let first = &choreo::experiment::grid::grid(&c)[0].id;
    assert!(v.contains(first.as_str()), "the video {v} is not the first run's ({first})");
    let video = out.join(v);
    let probe = std::process::Command::new("ffprobe")
        .args(["-v", "error", "-show_entries", "stream=codec_type,width,height", "-of", "csv=p=0"])
        .arg(&video)
        .output()
        .expect("ffprobe (install ffmpeg)");
    let streams = String::from_utf8_lossy(&probe.stdout);
    assert!(
        probe.status.success() && streams.contains("video,64,48") && streams.contains("audio"),
        "{}: {streams}",
        video.display()
    );
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    assert!(index.contains(v.as_str()), "the index links the video");
    // Only the first run is selected; the other has no render record.
    let second = &choreo::experiment::grid::grid(&c)[1].id;
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("runs").join(second).join("done.json")).unwrap())
            .unwrap();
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
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["render"][0]["error"].as_str(), Some(err.as_str()));
    let runs = choreo::report::tables::read_parquet(&out.join("runs.parquet")).unwrap();
    assert_eq!(choreo::report::tables::column_str(&runs, "video").unwrap(), vec![String::new(), String::new()]);
}
