//! The output folder of an experiment, and the records written into it.
//!
//! ```text
//! reports/<name>/
//!   config.toml                 the resolved config (what `choreo report` and `check` read)
//!   manifest.json               versions, revision, host, seeds, timings, skips, render errors
//!   index.md                    figures, headline table, videos
//!   rounds|runs|junctions.{parquet,csv}   merged tables, sorted by run (and part, round / bar)
//!   figures/*.png, *.svg
//!   videos/<run id>.mp4
//!   runs/<run id>/{rounds,run,junctions}.parquet, done.json (written last)
//!   invocations/<shard>-<time>-<pid>.json   one per `choreo run`: inputs, host, threads, timings
//! ```
//!
//! A run is complete when its `done.json` exists and its key matches the config; everything
//! else in its folder is rewritten when it runs again. Timings live only in `done.json`, the
//! invocations and the manifest, never in the tables.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::util::toml_file::InvalidSetting;

/// Version of the records below; a change makes old runs rerun.
pub const RECORD_VERSION: u32 = 4;

pub fn config_path(dir: &Path) -> PathBuf {
    dir.join("config.toml")
}
pub fn runs_dir(dir: &Path) -> PathBuf {
    dir.join("runs")
}
pub fn run_dir(dir: &Path, id: &str) -> PathBuf {
    runs_dir(dir).join(id)
}
pub fn done_path(dir: &Path, id: &str) -> PathBuf {
    run_dir(dir, id).join("done.json")
}
pub fn figures_dir(dir: &Path) -> PathBuf {
    dir.join("figures")
}
pub fn videos_dir(dir: &Path) -> PathBuf {
    dir.join("videos")
}
pub fn invocations_dir(dir: &Path) -> PathBuf {
    dir.join("invocations")
}
/// The video of a run, relative to the experiment folder (as the tables and index write it).
pub fn video_rel(id: &str) -> String {
    format!("videos/{id}.mp4")
}

/// What rendering a run gave.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RenderOutcome {
    /// The video, relative to the experiment folder, when it was written.
    pub video: Option<String>,
    pub error: Option<String>,
    pub adapter: Option<String>,
    pub frames: Option<usize>,
}

/// A part that could not be searched.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkippedPart {
    pub music: String,
    pub part: usize,
    pub bars: usize,
}

/// `runs/<id>/done.json`: written last; its presence (with a matching key) marks the run done.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub version: u32,
    pub index: usize,
    pub id: String,
    /// Hash of everything that shapes the run's results (spec, settings, input contents).
    pub key: String,
    pub seed: u64,
    /// Wall time per stage of this run, seconds.
    pub timings_s: BTreeMap<String, f64>,
    pub skipped_parts: Vec<SkippedPart>,
    /// Present when the run was selected for rendering.
    pub render: Option<RenderOutcome>,
    /// Every file the run wrote (relative to the experiment folder) with its content hash:
    /// a run whose files do not verify is not done.
    #[serde(default)]
    pub files: BTreeMap<String, String>,
}

/// Why a finished run's files are not what it wrote.
#[derive(Debug, thiserror::Error)]
pub enum NotAsWritten {
    #[error("its done.json lists no files")]
    NoFiles,
    #[error("{}: {source}", path.display())]
    Unreadable { path: PathBuf, source: std::io::Error },
    #[error("{}: its content is not what the run wrote (truncated or changed)", path.display())]
    Changed { path: PathBuf },
}

impl RunRecord {
    /// Checks that every file the run wrote is there with the content it had; the error names
    /// the first that is not.
    pub fn verify(&self, dir: &Path) -> Result<(), NotAsWritten> {
        if self.files.is_empty() {
            return Err(NotAsWritten::NoFiles);
        }
        for (rel, hash) in &self.files {
            let p = dir.join(rel);
            let bytes = std::fs::read(&p).map_err(|source| NotAsWritten::Unreadable { path: p.clone(), source })?;
            if crate::util::content_hash(&bytes) != *hash {
                return Err(NotAsWritten::Changed { path: p });
            }
        }
        Ok(())
    }

    /// Reads `done.json` of a run; None when absent or unreadable (the run then counts as not
    /// done).
    pub fn read(dir: &Path, id: &str) -> Option<RunRecord> {
        let text = std::fs::read_to_string(done_path(dir, id)).ok()?;
        let r: RunRecord = serde_json::from_str(&text).ok()?;
        (r.version == RECORD_VERSION && r.id == id).then_some(r)
    }
}

/// An input file with its content hash.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputFile {
    pub path: String,
    pub content_hash: String,
}

/// The motion database an invocation used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatabaseInfo {
    pub path: String,
    pub name: String,
    pub key: String,
    pub motion_dir: String,
    pub manifest: Option<String>,
    pub segments: usize,
    pub cache_hit: bool,
    pub files: Vec<InputFile>,
    /// Files that could not be used, with the reason.
    pub skipped: Vec<crate::motion::database::Skipped>,
}

/// One music track an invocation analysed (or could not).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MusicInfo {
    pub path: String,
    pub label: String,
    pub content_hash: Option<String>,
    pub tempo_bpm: Option<f64>,
    pub bars: Option<usize>,
    pub duration_s: Option<f64>,
    /// Why the track was skipped (its runs with it).
    pub error: Option<String>,
}

/// A run that failed (its folder has no `done.json`; the next invocation retries it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FailedRun {
    pub id: String,
    pub error: String,
}

/// `invocations/<...>.json`: one `choreo run`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Invocation {
    pub version: u32,
    pub started_unix_s: f64,
    pub command: Vec<String>,
    pub crate_version: String,
    pub git_revision: String,
    pub host: String,
    pub threads: usize,
    pub shard: Shard,
    pub database: DatabaseInfo,
    pub music: Vec<MusicInfo>,
    pub runs_in_shard: usize,
    /// Runs already done (skipped) and run now.
    pub runs_skipped_done: usize,
    pub runs_executed: usize,
    pub runs_skipped_music: usize,
    pub failed: Vec<FailedRun>,
    /// Wall time per stage of this invocation, seconds (runs: wall time of the parallel part).
    pub timings_s: BTreeMap<String, f64>,
}

impl Invocation {
    /// Every invocation record in the folder, oldest first.
    pub fn read_all(dir: &Path) -> Vec<Invocation> {
        let Ok(entries) = std::fs::read_dir(invocations_dir(dir)) else { return vec![] };
        let mut v: Vec<Invocation> = entries
            .filter_map(|e| e.ok())
            .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
            .filter_map(|e| std::fs::read_to_string(e.path()).ok())
            .filter_map(|t| serde_json::from_str(&t).ok())
            .collect();
        v.sort_by(|a, b| a.started_unix_s.total_cmp(&b.started_unix_s).then(a.shard.index.cmp(&b.shard.index)));
        v
    }
}

/// Seconds since the Unix epoch.
pub fn now_unix_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// The host's name: `/proc/sys/kernel/hostname`, `$HOSTNAME`, or "unknown".
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok().filter(|s| !s.is_empty()))
        .unwrap_or_else(|| "unknown".into())
}

/// `git rev-parse HEAD` of the source tree this binary was built from (or of the current
/// folder), with `-dirty` when it has uncommitted changes; "unknown" without git.
pub fn git_revision() -> String {
    let try_in = |dir: &Path| -> Option<String> {
        let out = std::process::Command::new("git").arg("-C").arg(dir).args(["rev-parse", "HEAD"]).output().ok()?;
        if !out.status.success() {
            return None;
        }
        let rev = String::from_utf8_lossy(&out.stdout).trim().to_string();
        let dirty = std::process::Command::new("git")
            .arg("-C")
            .arg(dir)
            .args(["status", "--porcelain", "--untracked-files=no"])
            .output()
            .ok()
            .is_some_and(|o| o.status.success() && !o.stdout.is_empty());
        Some(if dirty { format!("{rev}-dirty") } else { rev })
    };
    try_in(Path::new(env!("CARGO_MANIFEST_DIR"))).or_else(|| try_in(Path::new("."))).unwrap_or_else(|| "unknown".into())
}

/// Whether a process is alive (Linux: `/proc/<pid>` exists). Elsewhere every pid counts as
/// alive, so nothing of another process is ever removed.
fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") { Path::new(&format!("/proc/{pid}")).exists() } else { true }
}

/// The pid in a temporary's name (`.<name>.<pid>.<nanos>.<ext>`, as [`crate::util::temp_sibling`]
/// makes them and the video sink renames them), if it is one.
fn temporary_pid(name: &str) -> Option<u32> {
    if !name.starts_with('.') {
        return None;
    }
    let mut parts = name.rsplitn(4, '.');
    let ext = parts.next()?;
    let nanos = parts.next()?;
    let pid = parts.next()?;
    let _stem = parts.next().filter(|s| s.len() > 1)?;
    if !matches!(ext, "tmp" | "mp4" | "wav" | "gif") || nanos.parse::<u64>().is_err() {
        return None;
    }
    pid.parse().ok()
}

/// Removes the temporaries that a killed `choreo run` left in an experiment folder (its root,
/// `videos/` and every `runs/<id>/`), unless the process that made them is alive (a shard
/// running beside this one). Returns the files removed, sorted.
pub fn sweep_stale_temporaries(dir: &Path) -> Vec<PathBuf> {
    let mut folders = vec![dir.to_path_buf(), videos_dir(dir)];
    if let Ok(entries) = std::fs::read_dir(runs_dir(dir)) {
        folders.extend(entries.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_dir()));
    }
    let me = std::process::id();
    let mut removed = Vec::new();
    for folder in folders {
        let Ok(entries) = std::fs::read_dir(&folder) else { continue };
        for e in entries.filter_map(|e| e.ok()) {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(pid) = temporary_pid(&name) else { continue };
            if pid != me && !process_alive(pid) && std::fs::remove_file(e.path()).is_ok() {
                removed.push(e.path());
            }
        }
    }
    removed.sort();
    removed
}

/// One slice of the grid: the runs whose index % count == index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

impl Shard {
    pub fn contains(&self, run_index: usize) -> bool {
        run_index % self.count == self.index
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = InvalidSetting;
    /// `i/N` with `0 <= i < N`.
    fn from_str(s: &str) -> Result<Shard, InvalidSetting> {
        let (i, n) =
            s.split_once('/').ok_or_else(|| InvalidSetting(format!("`{s}`: expected i/N, for example 0/4")))?;
        let index: usize = i.trim().parse().map_err(|_| InvalidSetting(format!("`{i}` is not a shard number")))?;
        let count: usize = n.trim().parse().map_err(|_| InvalidSetting(format!("`{n}` is not a shard count")))?;
        if count == 0 || index >= count {
            return Err(InvalidSetting(format!("shard {index}/{count}: need 0 <= i < N")));
        }
        Ok(Shard { index, count })
    }
}

#[cfg(test)]
mod sweep_tests {
    use super::*;

    #[test]
    fn temporaries_are_recognised_by_name() {
        assert_eq!(temporary_pid(".0000-exp-s0.mp4.4242.123456.mp4"), Some(4242));
        assert_eq!(temporary_pid(".run.parquet.7.99.tmp"), Some(7));
        assert_eq!(temporary_pid("run.parquet"), None);
        assert_eq!(temporary_pid(".hidden"), None);
        assert_eq!(temporary_pid(".a.b.c.txt"), None);
    }

    #[test]
    fn stale_temporaries_go_and_live_ones_stay() {
        let dir = tempfile::tempdir().unwrap();
        let run = run_dir(dir.path(), "0000-x");
        std::fs::create_dir_all(&run).unwrap();
        std::fs::create_dir_all(videos_dir(dir.path())).unwrap();
        // A pid that cannot be alive (above Linux's pid_max) and our own, which is.
        let dead = videos_dir(dir.path()).join(".0000-x.mp4.4194999.1.mp4");
        let stale = run.join(".run.parquet.4194999.2.tmp");
        let live = run.join(format!(".rounds.parquet.{}.3.tmp", std::process::id()));
        let kept = run.join("run.parquet");
        for p in [&dead, &stale, &live, &kept] {
            std::fs::write(p, b"x").unwrap();
        }
        let removed = sweep_stale_temporaries(dir.path());
        if cfg!(target_os = "linux") {
            assert_eq!(
                removed,
                vec![stale.clone(), dead.clone()]
                    .into_iter()
                    .collect::<std::collections::BTreeSet<_>>()
                    .into_iter()
                    .collect::<Vec<_>>()
            );
            assert!(!dead.exists() && !stale.exists());
        }
        assert!(live.exists() && kept.exists());
    }
}
