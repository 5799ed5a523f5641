//! Regression (issue 18): `kill -9` of `choreo run` while it rendered a video left
//! `videos/.<id>.mp4.<pid>.<n>.mp4` behind, never removed, and an ffmpeg that outlived it. Now
//! the encoder dies with its parent, the resumed run sweeps the temporary, and the folder ends
//! with the same tables and video bytes as an uninterrupted run.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn config(dir: &Path) -> PathBuf {
    let text = common::experiment_toml(
        &dir.join("cache"),
        "kill",
        "seeds = [0, 1]\nparts = [2]\nrounds = 2\nrender = \"first\"\nbaselines = []\nmeasures_random = 0",
        "[render]\nwidth = 96\nheight = 64\nfps = 24.0\nantialias = \"none\"",
    );
    let p = dir.join("kill.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn run(config: &Path, out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(["run", config.to_str().unwrap(), "--out", out.to_str().unwrap(), "--threads", "1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Temporaries of the video sink in `videos/`.
fn temporaries(out: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(out.join("videos"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
                .collect()
        })
        .unwrap_or_default()
}

/// Processes whose command line mentions `needle` (Linux /proc).
fn processes_mentioning(needle: &str) -> Vec<String> {
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().filter_map(|e| e.ok()) {
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) && !cmd.contains("kill_recovery") {
                v.push(format!("{}: {cmd}", e.file_name().to_string_lossy()));
            }
        }
    }
    v
}

#[test]
#[cfg(target_os = "linux")]
fn a_run_killed_while_rendering_resumes_to_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path());
    let whole = tmp.path().join("whole");
    run(&cfg, &whole);

    let killed = tmp.path().join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(["run", cfg.to_str().unwrap(), "--out", killed.to_str().unwrap(), "--threads", "1"])
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let mut seen = Vec::new();
    while t0.elapsed() < Duration::from_secs(120) {
        seen = temporaries(&killed)
            .into_iter()
            .filter(|p| std::fs::metadata(p).map(|m| m.len() > 0).unwrap_or(false))
            .collect();
        if !seen.is_empty() || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!seen.is_empty(), "the render finished before it could be killed");
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let tmp_name = seen[0].file_name().unwrap().to_string_lossy().into_owned();
    // The encoder dies with its parent.
    let t0 = Instant::now();
    while !processes_mentioning(&tmp_name).is_empty() && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        processes_mentioning(&tmp_name).is_empty(),
        "ffmpeg outlived the killed run: {:?}",
        processes_mentioning(&tmp_name)
    );
    assert!(seen[0].exists(), "the killed render left no temporary (the test did not kill it mid-render)");

    run(&cfg, &killed);
    assert!(temporaries(&killed).is_empty(), "temporaries left: {:?}", temporaries(&killed));
    for t in ["runs.parquet", "runs.csv", "rounds.parquet", "junctions.parquet", "comparisons.csv"] {
        let (a, b) = (std::fs::read(whole.join(t)), std::fs::read(killed.join(t)));
        if a.is_err() && b.is_err() {
            continue;
        }
        assert!(a.unwrap() == b.unwrap(), "{t} differs after the resumed run");
    }
    let video = |dir: &Path| {
        let v: Vec<PathBuf> =
            std::fs::read_dir(dir.join("videos")).unwrap().filter_map(|e| e.ok()).map(|e| e.path()).collect();
        assert_eq!(v.len(), 1, "{v:?}");
        std::fs::read(&v[0]).unwrap()
    };
    assert!(video(&whole) == video(&killed), "the resumed video differs from the uninterrupted one");
}
