//! Shared helpers for the integration tests: the bundled data and databases built from it.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use choreo::motion::database::{self, BuildInputs};

pub mod server;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A path inside the repository.
pub fn repo(p: &str) -> PathBuf {
    root().join(p)
}

/// A path inside the repository, as text (for configs written by tests).
pub fn repo_str(p: &str) -> String {
    repo(p).display().to_string()
}

/// An experiment config on the bundled sample and Vibe Ace with one simulated user (`seeker`,
/// a random-target seeker): `[paths]` with `cache`, `[experiment]` with `name` and the lines
/// of `experiment`, the user, then `tables` (more TOML: schedules, stage tables).
pub fn experiment_toml(cache: &Path, name: &str, experiment: &str, tables: &str) -> String {
    format!(
        "[paths]\ncache_dir = \"{}\"\n\n[experiment]\nname = \"{name}\"\nmotion = \"{}\"\nmusic = \
            [\"{}\"]\n{}\n\n[[users]]\nname = \"seeker\"\nkind = \"target\"\ntarget = {{ kind = \"random\" \
            }}\n\n{}\n",
        cache.display(),
        sample_motion().display(),
        vibe_ace().display(),
        experiment.trim(),
        tables.trim()
    )
}

pub fn sample_motion() -> PathBuf {
    root().join("data/motion/cmu-salsa-sample")
}

pub fn vibe_ace() -> PathBuf {
    root().join("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg")
}

pub fn caribbean() -> PathBuf {
    root().join("data/music/hr-savino-caribbean.ogg")
}

/// `../shared` when it exists (the full data), for the larger checks.
pub fn shared() -> Option<PathBuf> {
    let p = root().join("../shared/data");
    p.is_dir().then_some(p)
}

/// The music tracks (`.ogg`, `.mp3`) under `shared/music`, searched recursively, sorted.
pub fn music_tracks_under(shared: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if matches!(p.extension().and_then(|x| x.to_str()), Some("ogg") | Some("mp3")) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&shared.join("music"), &mut out);
    out.sort();
    out
}

/// Builds a database from a motion folder into `dir` with default settings.
pub fn build_db(motion: &Path, manifest: Option<&Path>, dir: &Path, independent: bool) -> choreo::features::Database {
    let (manifest, manifest_path) = database::resolve_manifest(motion, manifest).expect("manifest");
    let inputs = BuildInputs {
        motion_dir: motion.to_owned(),
        manifest,
        manifest_path,
        settings: Default::default(),
        database: Default::default(),
        independent,
    };
    choreo::features::build_or_load(&inputs, &Default::default(), &dir.join("test.choreodb")).expect("build").db
}

/// The bundled sample database (built once per test binary).
pub fn sample_db() -> &'static choreo::features::Database {
    static DB: std::sync::OnceLock<choreo::features::Database> = std::sync::OnceLock::new();
    DB.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let db = build_db(&sample_motion(), None, dir.path(), false);
        std::mem::forget(dir);
        db
    })
}

/// The analysis of a bundled track (no cache).
pub fn analysis(path: &Path) -> choreo::music::MusicAnalysis {
    choreo::music::analyze_file(path, &Default::default()).expect("analysis")
}

/// The `choreo` binary run from the project folder with `cache` as its cache folder.
pub fn choreo_cli(cache: &Path, args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(args)
        .current_dir(root())
        .env("CHOREO_CACHE_DIR", cache)
        .env_remove("RUST_LOG")
        .output()
        .expect("the binary runs")
}

/// Runs [`choreo_cli`] and expects an error (exit 2, no panic); returns stderr.
pub fn choreo_fails(cache: &Path, args: &[&str]) -> String {
    let o = choreo_cli(cache, args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(
        o.status.code(),
        Some(2),
        "choreo {args:?}: exit status {} (errors exit 2, a panic 101):\n{err}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(!err.contains("panicked") && !err.contains("memory allocation"), "choreo {args:?} crashed:\n{err}");
    err
}
