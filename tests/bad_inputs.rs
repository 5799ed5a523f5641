//! Hostile inputs found so far (issue 18), one regression test each: a clear error that names
//! the file, field or path and the rule, exit code 2, no panic; or a correct result.

mod common;

use std::io::Read;
use std::path::{Path, PathBuf};

use common::{choreo_cli as choreo, choreo_fails as fails};

/// A shipped take's text with `frames` frames kept and its frame time replaced.
fn take(frames: usize, frame_time: &str) -> String {
    let mut gz =
        flate2::read::GzDecoder::new(std::fs::File::open(common::sample_motion().join("60_01_scaled.bvh.gz")).unwrap());
    let mut text = String::new();
    gz.read_to_string(&mut text).unwrap();
    let (head, motion) = text.split_once("MOTION").unwrap();
    let lines: Vec<&str> = motion.lines().filter(|l| !l.trim().is_empty()).collect();
    let data: Vec<&str> =
        lines.iter().skip_while(|l| !l.trim_start().starts_with("Frame Time")).skip(1).take(frames).copied().collect();
    format!("{head}MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n{}\n", data.join("\n"))
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Regression: a folder whose files all give no segment (here one 1-frame take) built an empty
/// database with exit 0, and `choreo run` on it panicked ("cannot sample empty range").
#[test]
fn a_folder_without_a_segment_is_an_error_that_says_why_for_each_file() {
    let tmp = tempfile::tempdir().unwrap();
    let motion = tmp.path().join("motion");
    write(&motion, "one_frame.bvh", &take(1, "0.0166667"));
    write(&motion, "slow.bvh", &take(400, "1e9"));
    let err = fails(
        tmp.path(),
        &[
            "db",
            "build",
            "--motion",
            motion.to_str().unwrap(),
            "--out",
            tmp.path().join("x.choreodb").to_str().unwrap(),
        ],
    );
    assert!(err.contains("one_frame.bvh") && err.contains("slow.bvh"), "{err}");
    assert!(err.contains("frame time 1000000000 s") && err.contains("0.001-0.5 s"), "{err}");
    assert!(!tmp.path().join("x.choreodb").exists(), "an empty database was written");
    let config = write(
        tmp.path(),
        "e.toml",
        &format!(
            "[experiment]\nname = \"empty\"\nmotion = \"{}\"\nmusic = [\"{}\"]\nparts = [1]\nrender = \
                \"none\"\n\n[[users]]\nname = \"u\"\nkind = \"noise\"\n",
            motion.display(),
            common::vibe_ace().display()
        ),
    );
    let err = fails(tmp.path(), &["run", config.to_str().unwrap(), "--out", tmp.path().join("out").to_str().unwrap()]);
    assert!(err.contains("one_frame.bvh"), "{err}");
}

/// Regression: a frame time of 1e9 s aborted `render` and `metrics --music` with a 15 PB
/// allocation, and 1.0 s was reported as "the feet never move". The frame time is the problem,
/// and the message says so with the plausible range.
#[test]
fn an_absurd_frame_time_is_named_before_anything_is_allocated() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = write(tmp.path(), "bad.bvh", &take(400, "1e9"));
    let good = write(tmp.path(), "good.bvh", &take(400, "0.0166667"));
    let music = common::vibe_ace();
    let out = tmp.path().join("x.mp4");
    for args in [
        vec!["render", bad.to_str().unwrap(), "--out", out.to_str().unwrap()],
        vec!["render", good.to_str().unwrap(), "--frame-time", "1e9", "--out", out.to_str().unwrap()],
        vec!["metrics", bad.to_str().unwrap(), "--music", music.to_str().unwrap()],
    ] {
        let err = fails(tmp.path(), &args);
        assert!(err.contains("frame time") && err.contains("0.001-0.5 s"), "{args:?}: {err}");
    }
    let one_s = write(tmp.path(), "one_second.bvh", &take(400, "1.0"));
    let err = fails(tmp.path(), &["metrics", one_s.to_str().unwrap()]);
    assert!(err.contains("one_second.bvh") && err.contains("frame time 1 s"), "{err}");
    for h in ["-1", "NaN"] {
        let err = fails(
            tmp.path(),
            &["render", good.to_str().unwrap(), &format!("--height-m={h}"), "--out", out.to_str().unwrap()],
        );
        assert!(err.contains("--height-m") && err.contains(h), "{err}");
    }
}

/// Regression: `[search] rounds = 0` and `search --rounds 0` were accepted and printed an
/// empty table, while `experiment.rounds = 0` was rejected; one rule now. And tau's gamma = 0
/// named the wrong rule.
#[test]
fn zero_rounds_and_a_zero_gamma_are_named_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let db = tmp.path().join("s.choreodb");
    let o = choreo(
        tmp.path(),
        &["db", "build", "--motion", common::sample_motion().to_str().unwrap(), "--out", db.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let music = common::vibe_ace();
    let base = [
        "search",
        "--db",
        db.to_str().unwrap(),
        "--music",
        music.to_str().unwrap(),
        "--part",
        "3",
        "--policy",
        "target",
    ];
    let mut args: Vec<&str> = base.to_vec();
    args.extend(["--rounds", "0"]);
    let err = fails(tmp.path(), &args);
    assert!(err.contains("rounds must be at least 1"), "{err}");
    let cfg = write(tmp.path(), "c.toml", "[search]\nrounds = 0\n");
    let mut args = vec!["--config", cfg.to_str().unwrap()];
    args.extend(base);
    let err = fails(tmp.path(), &args);
    assert!(err.contains("search.rounds must be at least 1"), "{err}");
    let cfg = write(
        tmp.path(),
        "g.toml",
        "[search]\ntau = { kind = \"exponential\", start = 0.9, gamma = 0.0, min = 0.05 }\n",
    );
    let mut args = vec!["--config", cfg.to_str().unwrap()];
    args.extend(base);
    let err = fails(tmp.path(), &args);
    assert!(err.contains("search.tau.gamma must lie in (0, 1]"), "{err}");
}

/// Regression: an output path under a file said only "File exists (os error 17)", an
/// unwritable folder "ffmpeg: writing a frame: Broken pipe" after rendering had started, and
/// `--out x.avi` silently wrote a folder of PNGs named `x.avi/`. Each is now an error naming
/// the path and why, before any work.
#[test]
fn output_paths_are_checked_before_work_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let good = write(tmp.path(), "good.bvh", &take(120, "0.0166667"));
    let file = write(tmp.path(), "a-file", "x");
    let under = file.join("sub/out.mp4");
    let err = fails(tmp.path(), &["render", good.to_str().unwrap(), "--out", under.to_str().unwrap()]);
    assert!(err.contains("a-file") && err.contains("is a file"), "{err}");
    let avi = tmp.path().join("x.avi");
    let err = fails(tmp.path(), &["render", good.to_str().unwrap(), "--out", avi.to_str().unwrap()]);
    assert!(err.contains("x.avi") && err.contains(".mp4"), "{err}");
    assert!(!avi.exists(), "a folder named x.avi was made");
    // choreo run into a folder under a file.
    let config = write(
        tmp.path(),
        "e.toml",
        &format!(
            "[experiment]\nname = \"o\"\nmotion = \"{}\"\nmusic = [\"{}\"]\nparts = [1]\nrender = \
                \"none\"\n\n[[users]]\nname = \"u\"\nkind = \"noise\"\n",
            common::sample_motion().display(),
            common::vibe_ace().display()
        ),
    );
    let err = fails(tmp.path(), &["run", config.to_str().unwrap(), "--out", file.join("out").to_str().unwrap()]);
    assert!(err.contains("a-file is a file"), "{err}");
    // As root every folder is writable, so the permission case is checked only as a user.
    #[cfg(unix)]
    if std::env::var("USER").map(|u| u != "root").unwrap_or(false) {
        use std::os::unix::fs::PermissionsExt;
        let ro = tmp.path().join("ro");
        std::fs::create_dir_all(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        let err = fails(tmp.path(), &["render", good.to_str().unwrap(), "--out", ro.join("x.mp4").to_str().unwrap()]);
        assert!(err.contains("cannot write into"), "{err}");
    }
}
