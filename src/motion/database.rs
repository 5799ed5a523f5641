//! The motion database: every BVH take under a folder, cut into 4-count segments.
//!
//! Building it ([`build_or_load_with`]):
//!
//! 1. List the files and read each (bad files are skipped and reported), applying the manifest
//!    (frame time, trim, scale, up axis, labels), with forward kinematics.
//! 2. Deduplicate the skeletons and weigh their joints (alpha).
//! 3. Intensity W(f) of every take.
//! 4. Partner groups from the manifest.
//! 5. Beats: sidecar files, else detected (partners share one grid).
//! 6. Takes, cut into segments of 4 counts.
//!
//! The result is cached in one postcard file with a format version and a key over the inputs'
//! content and all settings; a stale cache is rebuilt. What a later stage derives from the
//! database (the feature tables) is cached in the same file without this module knowing its
//! type: the caller passes the derivation, its name and its settings' key ([`Derived`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::MotionError;
use super::beats::{self, BeatSource, MotionBeatSettings};
use super::bvh;
use super::intensity::{self, IntensitySettings};
use super::manifest::{self, Manifest};
use super::skeleton::{self, Skeleton, UpAxis};
use crate::ids::TakeId;
use crate::util::pod::PodVec;

/// Bump when the stored layout or any computed quantity changes meaning.
pub const FORMAT_VERSION: u32 = 8;

/// Settings of the motion stage (`[motion]`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionSettings {
    /// Joint weights alpha of W(f).
    pub intensity: IntensitySettings,
    /// Motion beat detection.
    pub beats: MotionBeatSettings,
    /// Segment length and hop in counts. Default 4 and 4 (non-overlapping 4-count segments).
    pub segment: SegmentSettings,
}

/// How takes are cut into segments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentSettings {
    /// Counts (beats) per segment. Default 4 (the paper's).
    pub counts: usize,
    /// Counts between the starts of consecutive segments. Default 4 (no overlap).
    pub hop_counts: usize,
}

impl Default for SegmentSettings {
    fn default() -> Self {
        Self { counts: 4, hop_counts: 4 }
    }
}

/// The `role` label of a leader's take (the manifest's `labels = { role = "lead" }`).
pub const LEAD: &str = "lead";
/// The `role` label of a follower's take.
pub const FOLLOW: &str = "follow";

/// One take (one BVH file) after import.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Take {
    /// Path relative to the motion folder, `/`-separated.
    pub path: String,
    pub content_hash: String,
    pub labels: BTreeMap<String, String>,
    /// Index into [`MotionDatabase::skeletons`].
    pub skeleton: usize,
    /// The frame time used (after the manifest's override), seconds.
    pub frame_time_s: f64,
    /// The frame time the file states.
    pub file_frame_time_s: f64,
    /// Frames dropped at the start.
    pub trimmed_frames: usize,
    /// Frames kept.
    pub frames: usize,
    /// File units to metres.
    pub unit_scale: f64,
    pub up_axis: UpAxis,
    /// Channel values of the kept frames (file units, degrees), frame-major.
    pub channels: PodVec<f32>,
    /// World joint positions, metres, Y up, frame-major (`frames * joints`).
    pub positions: PodVec<Vec3>,
    /// W(f) per frame.
    pub intensity: PodVec<f32>,
    /// Tempo of the take, BPM.
    pub tempo_bpm: f64,
    /// Beat times, seconds from the first kept frame.
    pub beats_s: Vec<f64>,
    pub beat_source: BeatSource,
    /// Other takes danced together with this one.
    pub partners: Vec<crate::ids::TakeId>,
    /// The tempo band the detector searched, BPM.
    pub tempo_band_bpm: [f64; 2],
}

impl Take {
    pub fn joints(&self) -> usize {
        self.positions.len().checked_div(self.frames).unwrap_or(0)
    }
    /// World positions of frame `f`.
    pub fn frame_positions(&self, f: usize) -> &[Vec3] {
        let j = self.joints();
        &self.positions[f * j..(f + 1) * j]
    }
    /// Channel values of frame `f`.
    pub fn frame_channels(&self, f: usize, num_channels: usize) -> &[f32] {
        &self.channels[f * num_channels..(f + 1) * num_channels]
    }
    pub fn role(&self) -> Option<&str> {
        self.labels.get("role").map(String::as_str)
    }
    pub fn name(&self) -> &str {
        self.path.rsplit('/').next().unwrap_or(&self.path)
    }
}

/// A 4-count segment of a take.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    pub id: usize,
    pub take: crate::ids::TakeId,
    /// First frame (inclusive) and end frame (exclusive) within the take's kept frames.
    pub start_frame: usize,
    pub end_frame: usize,
    /// The segment's beat times (counts + 1 values: its first beat to the next segment's first).
    pub beats_s: Vec<f64>,
    /// Index of the first beat within the take's beats.
    pub first_beat: usize,
    /// Mean W(f) over the segment's frames.
    pub mean_intensity: f64,
}

/// A file that could not be used, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skipped {
    pub path: String,
    pub error: String,
}

/// Everything the later stages need about the motion.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MotionDatabase {
    pub format_version: u32,
    /// Hash over the inputs' content and every setting that shaped this database.
    pub key: String,
    pub name: String,
    pub motion_dir: String,
    pub skeletons: Vec<Skeleton>,
    /// Per skeleton, the joint weights alpha used for W(f).
    pub alpha: Vec<Vec<f64>>,
    pub takes: Vec<Take>,
    pub segments: Vec<Segment>,
    pub skipped: Vec<Skipped>,
    /// Partner names in the manifest that matched no file.
    pub missing_partners: Vec<String>,
    /// Per input file: (relative path, size, mtime ns, content hash), for cheap cache checks.
    pub inputs: Vec<InputStamp>,
    /// Per-stage wall time of the build, seconds.
    pub timings_s: BTreeMap<String, f64>,
    /// The manifest's joint map, when it sets one (else the measures use `[metrics.joint_map]`).
    pub joint_map: Option<crate::motion::JointMap>,
    /// The joint name patterns of `[motion.intensity] zero_weight_joints` it was built with:
    /// the joints the renderer hides.
    pub hidden_joints: Vec<String>,
    /// Capture quality of every segment and the flagged ones ([`super::quality`]).
    pub quality: super::quality::QualityReport,
}

/// A cheap fingerprint of an input file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputStamp {
    pub path: String,
    pub size: u64,
    pub mtime_ns: u128,
    pub content_hash: String,
}

/// Why the database could not be built at all.
#[derive(Debug, thiserror::Error)]
pub enum DatabaseError {
    #[error("{}: cannot list the motion folder: {source}", path.display())]
    ListFolder { path: PathBuf, source: std::io::Error },
    #[error("{}: no BVH files (.bvh or .bvh.gz) found", path.display())]
    NoFiles { path: PathBuf },
    #[error("{}: none of the {count} BVH files could be used:\n{}", path.display(), errors.join("\n"))]
    NothingUsable { path: PathBuf, count: usize, errors: Vec<String> },
    #[error("{}: no file gave a 4-count segment, so the database would be empty:\n{}", path.display(), reasons.join("\n"))]
    NoSegments { path: PathBuf, reasons: Vec<String> },
    #[error(transparent)]
    Manifest(#[from] crate::util::toml_file::ConfigError),
    #[error("{}: cannot read the database: {message}", path.display())]
    ReadDb { path: PathBuf, message: String },
    #[error("{}: cannot write the database: {source}", path.display())]
    WriteDb { path: PathBuf, source: std::io::Error },
}

/// Lists `.bvh` and `.bvh.gz` files under `dir`, recursively, sorted by relative path.
pub fn list_bvh_files(dir: &Path) -> Result<Vec<(PathBuf, String)>, DatabaseError> {
    let mut out = Vec::new();
    fn walk(base: &Path, dir: &Path, out: &mut Vec<(PathBuf, String)>) -> std::io::Result<()> {
        let mut entries: Vec<_> = std::fs::read_dir(dir)?.filter_map(|e| e.ok()).collect();
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out)?;
            } else {
                let name = p.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
                if name.ends_with(".bvh") || name.ends_with(".bvh.gz") {
                    let rel = p.strip_prefix(base).unwrap_or(&p).to_string_lossy().replace('\\', "/");
                    out.push((p.clone(), rel));
                }
            }
        }
        Ok(())
    }
    walk(dir, dir, &mut out).map_err(|source| DatabaseError::ListFolder { path: dir.to_owned(), source })?;
    out.sort_by(|a, b| a.1.cmp(&b.1));
    Ok(out)
}

/// The default database file for a motion folder: `<cache_dir>/db/<folder name>.choreodb`
/// (`-independent` added when partners are ignored).
pub fn default_db_path(cache_dir: &Path, motion: &Path, independent: bool) -> PathBuf {
    let name = motion
        .canonicalize()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "motion".into());
    let suffix = if independent { "-independent" } else { "" };
    cache_dir.join("db").join(format!("{name}{suffix}.choreodb"))
}

/// Inputs to a database build.
#[derive(Clone, Debug)]
pub struct BuildInputs {
    pub motion_dir: PathBuf,
    pub manifest: Manifest,
    /// The manifest's file, for resolving relative sidecar paths and for messages.
    pub manifest_path: Option<PathBuf>,
    pub settings: MotionSettings,
    /// `[database]`: capture-quality flags and whether they exclude segments.
    pub database: super::quality::DatabaseSettings,
    /// Ignore partner declarations: every file's tempo is its own estimate.
    pub independent: bool,
}

/// Finds the manifest for a motion folder: the given file, else `manifest.toml` in the folder,
/// else an empty manifest.
pub fn resolve_manifest(
    motion_dir: &Path,
    manifest: Option<&Path>,
) -> Result<(Manifest, Option<PathBuf>), DatabaseError> {
    if let Some(p) = manifest {
        return Ok((Manifest::load(p)?, Some(p.to_owned())));
    }
    let beside = motion_dir.join("manifest.toml");
    if beside.is_file() {
        return Ok((Manifest::load(&beside)?, Some(beside)));
    }
    Ok((Manifest::default(), None))
}

fn stamp(path: &Path, rel: &str, previous: Option<&InputStamp>) -> std::io::Result<(InputStamp, Option<Vec<u8>>)> {
    let meta = std::fs::metadata(path)?;
    let size = meta.len();
    let mtime_ns = meta
        .modified()
        .ok()
        .and_then(|m| m.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    if let Some(prev) = previous {
        if prev.size == size && prev.mtime_ns == mtime_ns && prev.path == rel {
            return Ok((prev.clone(), None));
        }
    }
    let bytes = std::fs::read(path)?;
    let content_hash = crate::util::content_hash(&bytes);
    Ok((InputStamp { path: rel.to_string(), size, mtime_ns, content_hash }, Some(bytes)))
}

/// What a later stage derives from the database and stores beside it: its name (also its
/// timing's), the key of its settings, and the derivation.
pub struct Derived<'a, T> {
    pub name: &'a str,
    pub settings_key: String,
    pub derive: &'a (dyn Fn(&MotionDatabase) -> T + Sync),
}

/// The cache key: format version, every input's content hash, the manifest and all settings.
fn build_key(
    stamps: &[InputStamp],
    inputs: &BuildInputs,
    sidecars: &[(String, String)],
    derived: (&str, &str),
) -> String {
    let mut h = crate::util::KeyHasher::new();
    h.add("format", &FORMAT_VERSION.to_le_bytes());
    for s in stamps {
        h.add("file", s.path.as_bytes());
        h.add("hash", s.content_hash.as_bytes());
    }
    for (p, c) in sidecars {
        h.add("sidecar", p.as_bytes());
        h.add("sidecar-hash", c.as_bytes());
    }
    h.add("manifest", toml::to_string(&inputs.manifest).unwrap_or_default().as_bytes());
    h.add("motion", serde_json::to_string(&inputs.settings).unwrap_or_default().as_bytes());
    h.add("database", serde_json::to_string(&inputs.database).unwrap_or_default().as_bytes());
    h.add(derived.0, derived.1.as_bytes());
    h.add("independent", &[inputs.independent as u8]);
    h.finish()
}

/// Outcome of [`build_or_load_with`].
pub struct Built<T> {
    pub db: MotionDatabase,
    /// What [`Derived::derive`] gave (or the cache held).
    pub derived: T,
    pub cache_hit: bool,
}

/// Loads the database and its derived tables at `db_path` if they are current for `inputs` and
/// `derived`'s settings, else builds both and stores them.
pub fn build_or_load_with<T: Serialize + DeserializeOwned>(
    inputs: &BuildInputs,
    db_path: &Path,
    derived: &Derived<T>,
) -> Result<Built<T>, DatabaseError> {
    let t0 = Instant::now();
    let files = list_bvh_files(&inputs.motion_dir)?;
    if files.is_empty() {
        return Err(DatabaseError::NoFiles { path: inputs.motion_dir.clone() });
    }
    let previous = read_header_stamps(db_path);
    let mut stamps = Vec::with_capacity(files.len());
    let mut contents: Vec<Option<Vec<u8>>> = Vec::with_capacity(files.len());
    let mut unreadable: Vec<Skipped> = Vec::new();
    for (abs, rel) in &files {
        let prev = previous.as_ref().and_then(|p| p.iter().find(|s| &s.path == rel));
        match stamp(abs, rel, prev) {
            Ok((s, bytes)) => {
                stamps.push(s);
                contents.push(bytes);
            }
            Err(e) => {
                unreadable.push(Skipped { path: rel.clone(), error: format!("{}: cannot read: {e}", abs.display()) });
                stamps.push(InputStamp {
                    path: rel.clone(),
                    size: 0,
                    mtime_ns: 0,
                    content_hash: format!("unreadable: {e}"),
                });
                contents.push(None);
            }
        }
    }
    let sidecars = sidecar_hashes(inputs, &files);
    let key = build_key(&stamps, inputs, &sidecars, (derived.name, &derived.settings_key));
    if let Ok((db, tables)) = read_db::<T>(db_path) {
        if db.key == key && db.format_version == FORMAT_VERSION {
            tracing::info!(
                "motion database cache hit: {} ({:.0} ms)",
                db_path.display(),
                t0.elapsed().as_secs_f64() * 1e3
            );
            return Ok(Built { db, derived: tables, cache_hit: true });
        }
        tracing::info!("motion database {} is stale: rebuilding", db_path.display());
    }
    let mut db = build(inputs, &files, stamps, contents, key)?;
    let fresh: Vec<Skipped> = unreadable.into_iter().filter(|u| !db.skipped.iter().any(|s| s.path == u.path)).collect();
    db.skipped.extend(fresh);
    db.skipped.sort_by(|a, b| a.path.cmp(&b.path));
    let t = Instant::now();
    let tables = (derived.derive)(&db);
    db.timings_s.insert(derived.name.to_string(), t.elapsed().as_secs_f64());
    write_db(db_path, &db, &tables)?;
    Ok(Built { db, derived: tables, cache_hit: false })
}

fn sidecar_hashes(inputs: &BuildInputs, files: &[(PathBuf, String)]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (abs, rel) in files {
        if let Some(p) = inputs.manifest.settings_for(rel).beats_file {
            let full = abs.parent().map(|d| d.join(&p)).unwrap_or(p);
            let hash =
                std::fs::read(&full).map(|b| crate::util::content_hash(&b)).unwrap_or_else(|e| format!("missing: {e}"));
            out.push((full.display().to_string(), hash));
        }
    }
    out
}

/// Per-file import result before beats.
struct Imported {
    rel: String,
    content_hash: String,
    settings: manifest::FileSettings,
    bvh: bvh::BvhFile,
    frame_time_s: f64,
    trimmed: usize,
    unit_scale: f64,
    up: UpAxis,
    channels: Vec<f32>,
    frames: usize,
    positions: Vec<Vec3>,
    beats_file: Option<PathBuf>,
}

/// File units to metres for a file: from the manifest's `height_m` (the rest pose scaled to that
/// height) or its `unit_scale` (default 1).
pub fn unit_scale_of(
    settings: &manifest::FileSettings,
    skeleton: &skeleton::Skeleton,
    path: &Path,
) -> Result<f64, MotionError> {
    match settings.height_m {
        Some(h) => {
            let rest = skeleton.rest_height(settings.up_axis.unwrap_or_default());
            if rest <= 0.0 {
                return Err(MotionError::File {
                    path: path.to_owned(),
                    message: format!("the rest pose has no height, cannot scale to height_m = {h}"),
                });
            }
            Ok(h / rest)
        }
        None => Ok(settings.unit_scale.unwrap_or(1.0)),
    }
}

fn import_one(
    abs: &Path,
    rel: &str,
    bytes: Option<Vec<u8>>,
    content_hash: &str,
    manifest: &Manifest,
) -> Result<Imported, MotionError> {
    let file = match bytes {
        Some(b) => bvh::parse_bvh_bytes(&b, abs),
        None => bvh::read_bvh(abs),
    }?;
    let settings = manifest.settings_for(rel);
    let frame_time_s = settings.frame_time_s.unwrap_or(file.frame_time_s);
    super::check_frame_time(
        abs,
        frame_time_s,
        if settings.frame_time_s.is_some() { "from the manifest" } else { "from the file" },
    )?;
    let trim = settings.trim_start_frames.unwrap_or(0);
    if trim >= file.frames {
        return Err(MotionError::File {
            path: abs.to_owned(),
            message: format!("trimming {trim} frames leaves none of its {}", file.frames),
        });
    }
    let up = settings.up_axis.unwrap_or_default();
    let unit_scale = unit_scale_of(&settings, &file.skeleton, abs)?;
    let nc = file.skeleton.num_channels;
    let frames = file.frames - trim;
    let channels = file.channels[trim * nc..].to_vec();
    let positions = skeleton::forward_kinematics(&file.skeleton, &channels, frames, unit_scale, up);
    let beats_file = settings.beats_file.as_ref().map(|p| abs.parent().map(|d| d.join(p)).unwrap_or(p.clone()));
    Ok(Imported {
        rel: rel.to_string(),
        content_hash: content_hash.to_string(),
        settings,
        bvh: file,
        frame_time_s,
        trimmed: trim,
        unit_scale,
        up,
        channels,
        frames,
        positions,
        beats_file,
    })
}

/// Builds the database from scratch, in the steps of the module's docs: import every file
/// ([`import_all`]), deduplicate skeletons and weigh their joints ([`skeletons_of`]), intensity
/// W(f), partner groups ([`partner_groups`]), beats ([`find_beats`]), then takes and segments
/// ([`takes_and_segments`]).
fn build(
    inputs: &BuildInputs,
    files: &[(PathBuf, String)],
    stamps: Vec<InputStamp>,
    contents: Vec<Option<Vec<u8>>>,
    key: String,
) -> Result<MotionDatabase, DatabaseError> {
    let mut timings = BTreeMap::new();
    let t = Instant::now();
    let (imported, mut skipped) = import_all(inputs, files, &stamps, contents);
    timings.insert("import_fk".to_string(), t.elapsed().as_secs_f64());
    if imported.is_empty() {
        return Err(DatabaseError::NothingUsable {
            path: inputs.motion_dir.clone(),
            count: files.len(),
            errors: skipped.iter().map(|s| format!("  {}: {}", s.path, s.error)).collect(),
        });
    }
    let skeletons = skeletons_of(&imported, &inputs.settings.intensity);

    // Intensity and beat novelty per take.
    let t = Instant::now();
    let intensities: Vec<Vec<f32>> = imported
        .par_iter()
        .enumerate()
        .map(|(i, imp)| {
            intensity::intensity(
                &imp.positions,
                imp.bvh.skeleton.num_joints(),
                imp.frame_time_s,
                &skeletons.alpha[skeletons.of_take[i]],
            )
        })
        .collect();
    timings.insert("intensity".to_string(), t.elapsed().as_secs_f64());

    let partners = partner_groups(inputs, &imported);
    let t = Instant::now();
    let beat_results = find_beats(inputs, &imported, &intensities, &partners);
    timings.insert("beats".to_string(), t.elapsed().as_secs_f64());

    let t = Instant::now();
    let (takes, segments) = takes_and_segments(
        inputs,
        imported,
        intensities,
        beat_results,
        &skeletons.of_take,
        &partners.partners,
        &mut skipped,
    );
    timings.insert("segments".to_string(), t.elapsed().as_secs_f64());
    let t = Instant::now();
    let quality = super::quality::assess(
        &take_frames(&takes),
        &segment_frames(&segments),
        |i| skeletons.alpha[takes[i].skeleton].clone(),
        &inputs.database,
    );
    timings.insert("quality".to_string(), t.elapsed().as_secs_f64());
    skipped.sort_by(|a, b| a.path.cmp(&b.path));
    if segments.is_empty() {
        let need = inputs.settings.segment.counts + 1;
        let mut reasons: Vec<String> = skipped.iter().map(|s| format!("  {}: skipped: {}", s.path, s.error)).collect();
        reasons.extend(takes.iter().map(|t| {
            format!(
                "  {}: {} beats in {} frames ({:.1} s), a segment needs {need} beats",
                t.path,
                t.beats_s.len(),
                t.frames,
                t.frames as f64 * t.frame_time_s
            )
        }));
        reasons.sort();
        return Err(DatabaseError::NoSegments { path: inputs.motion_dir.clone(), reasons });
    }

    let name = inputs.manifest.dataset.name.clone().unwrap_or_else(|| {
        inputs.motion_dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "motion".into())
    });
    Ok(MotionDatabase {
        format_version: FORMAT_VERSION,
        key,
        name,
        motion_dir: inputs.motion_dir.display().to_string(),
        skeletons: skeletons.skeletons,
        alpha: skeletons.alpha,
        takes,
        segments,
        skipped,
        missing_partners: partners.missing,
        inputs: stamps,
        timings_s: timings,
        joint_map: inputs.manifest.joint_map.clone(),
        hidden_joints: inputs.settings.intensity.zero_weight_joints.clone(),
        quality,
    })
}

/// Step 1: every file read, its manifest settings applied and its joints placed (in parallel);
/// the files that cannot be used, each with why.
fn import_all(
    inputs: &BuildInputs,
    files: &[(PathBuf, String)],
    stamps: &[InputStamp],
    contents: Vec<Option<Vec<u8>>>,
) -> (Vec<Imported>, Vec<Skipped>) {
    let bar = crate::util::progress_bar(files.len() as u64, "import");
    let jobs: Vec<_> = files.iter().zip(stamps.iter()).zip(contents).collect();
    let results: Vec<Result<Imported, MotionError>> = jobs
        .into_par_iter()
        .map(|(((abs, rel), st), bytes)| {
            let r = if st.content_hash.starts_with("unreadable") {
                Err(MotionError::File { path: abs.clone(), message: "cannot read".into() })
            } else {
                import_one(abs, rel, bytes, &st.content_hash, &inputs.manifest)
            };
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let mut skipped = Vec::new();
    let mut imported = Vec::new();
    for (r, (_, rel)) in results.into_iter().zip(files) {
        match r {
            Ok(i) => imported.push(i),
            Err(error) => {
                tracing::warn!("skipping {rel}: {error}");
                skipped.push(Skipped { path: rel.clone(), error: error.to_string() });
            }
        }
    }
    (imported, skipped)
}

/// The distinct skeletons of the imported files, which one each file has, and the joint
/// weights alpha of W(f) per skeleton.
struct Skeletons {
    skeletons: Vec<Skeleton>,
    of_take: Vec<usize>,
    alpha: Vec<Vec<f64>>,
}

/// Step 2: skeletons deduplicated; a joint "moves" if its channels change in any take of its
/// skeleton, and alpha weighs the moving joints.
fn skeletons_of(imported: &[Imported], settings: &IntensitySettings) -> Skeletons {
    let mut skeletons: Vec<Skeleton> = Vec::new();
    let of_take: Vec<usize> = imported
        .iter()
        .map(|i| match skeletons.iter().position(|s| *s == i.bvh.skeleton) {
            Some(k) => k,
            None => {
                skeletons.push(i.bvh.skeleton.clone());
                skeletons.len() - 1
            }
        })
        .collect();
    let mut moving: Vec<Vec<bool>> = skeletons.iter().map(|s| vec![false; s.num_joints()]).collect();
    for (i, imp) in imported.iter().enumerate() {
        let k = of_take[i];
        let m = skeletons[k].moving_joints(&imp.channels, imp.frames);
        for (a, b) in moving[k].iter_mut().zip(m) {
            *a |= b;
        }
    }
    let alpha: Vec<Vec<f64>> = skeletons.iter().zip(&moving).map(|(s, m)| settings.weights(s, m)).collect();
    Skeletons { skeletons, of_take, alpha }
}

/// Partner groups among the imported files (in imported order).
struct Partners {
    /// Per file, the other files danced with it.
    partners: Vec<Vec<usize>>,
    /// Per file, its group in `groups`.
    group_of: Vec<Option<usize>>,
    groups: Vec<Vec<usize>>,
    /// Partner names in the manifest that matched no file.
    missing: Vec<String>,
}

/// Step 4: the manifest's partner groups (none with `independent`); a group whose frame times
/// differ, or a file in two groups, is left out with a warning.
fn partner_groups(inputs: &BuildInputs, imported: &[Imported]) -> Partners {
    let rels: Vec<String> = imported.iter().map(|i| i.rel.clone()).collect();
    let (mut groups, missing) = inputs.manifest.partner_groups(&rels);
    if inputs.independent {
        groups.clear();
    }
    let mut p = Partners {
        partners: vec![Vec::new(); imported.len()],
        group_of: vec![None; imported.len()],
        groups: Vec::new(),
        missing,
    };
    for g in groups {
        let ft = imported[g[0]].frame_time_s;
        if g.iter().any(|&i| (imported[i].frame_time_s - ft).abs() > 1e-9) {
            tracing::warn!(
                "partners {:?} have different frame times: estimating their beats separately",
                g.iter().map(|&i| &rels[i]).collect::<Vec<_>>()
            );
            continue;
        }
        if g.iter().any(|&i| p.group_of[i].is_some()) {
            tracing::warn!(
                "a file is in two partner groups: {:?}; keeping the first",
                g.iter().map(|&i| &rels[i]).collect::<Vec<_>>()
            );
            continue;
        }
        for &i in &g {
            p.group_of[i] = Some(p.groups.len());
            p.partners[i] = g.iter().cloned().filter(|&k| k != i).collect();
        }
        p.groups.push(g);
    }
    p
}

/// The tempo band a file's beats are searched in.
fn band_of(inputs: &BuildInputs, imp: &Imported) -> [f64; 2] {
    imp.settings.tempo_hint_bpm.unwrap_or(inputs.settings.beats.default_band_bpm)
}

/// Step 5: beats of every file: sidecar files first, then partner groups (one grid for the
/// group), then single takes (in parallel).
fn find_beats(
    inputs: &BuildInputs,
    imported: &[Imported],
    intensities: &[Vec<f32>],
    partners: &Partners,
) -> Vec<Option<Result<beats::BeatResult, MotionError>>> {
    let mut beat_results: Vec<Option<Result<beats::BeatResult, MotionError>>> =
        (0..imported.len()).map(|_| None).collect();
    for (i, imp) in imported.iter().enumerate() {
        if let Some(p) = &imp.beats_file {
            beat_results[i] = Some(
                manifest::read_beats_file(p)
                    .and_then(|b| beats::from_sidecar(b, imp.frames, imp.frame_time_s))
                    .map_err(|e| MotionError::File { path: imp.rel.clone().into(), message: e.to_string() }),
            );
        }
    }
    let units: Vec<Vec<usize>> = {
        let mut u: Vec<Vec<usize>> = partners
            .groups
            .iter()
            .map(|g| g.iter().cloned().filter(|&i| beat_results[i].is_none()).collect::<Vec<_>>())
            .filter(|g: &Vec<usize>| !g.is_empty())
            .collect();
        for i in 0..imported.len() {
            if partners.group_of[i].is_none() && beat_results[i].is_none() {
                u.push(vec![i]);
            }
        }
        u.sort();
        u
    };
    let detected: Vec<(Vec<usize>, Result<beats::BeatResult, MotionError>)> = units
        .into_par_iter()
        .map(|unit| {
            let dancers: Vec<beats::Dancer> = unit
                .iter()
                .map(|&i| beats::Dancer {
                    skeleton: &imported[i].bvh.skeleton,
                    positions: &imported[i].positions,
                    frames: imported[i].frames,
                    intensity: &intensities[i],
                })
                .collect();
            let imp = &imported[unit[0]];
            let r = beats::detect(&dancers, imp.frame_time_s, band_of(inputs, imp), &inputs.settings.beats)
                .map_err(|e| MotionError::File { path: imp.rel.clone().into(), message: e.to_string() });
            (unit, r)
        })
        .collect();
    for (unit, r) in detected {
        for &i in &unit {
            beat_results[i] = Some(r.clone());
        }
    }
    beat_results
}

/// Step 6: a take for every file with beats (the others are skipped, with why), cut into
/// segments; partner indices become take indices.
fn takes_and_segments(
    inputs: &BuildInputs,
    imported: Vec<Imported>,
    intensities: Vec<Vec<f32>>,
    mut beat_results: Vec<Option<Result<beats::BeatResult, MotionError>>>,
    take_skeleton: &[usize],
    partners: &[Vec<usize>],
    skipped: &mut Vec<Skipped>,
) -> (Vec<Take>, Vec<Segment>) {
    let mut takes = Vec::new();
    let mut segments = Vec::new();
    let mut index_of: Vec<Option<usize>> = vec![None; imported.len()];
    for (i, imp) in imported.into_iter().enumerate() {
        let result = match beat_results[i].take() {
            Some(Ok(r)) => r,
            Some(Err(e)) => {
                skipped.push(Skipped { path: imp.rel.clone(), error: e.to_string() });
                continue;
            }
            None => {
                skipped.push(Skipped { path: imp.rel.clone(), error: "no beats".into() });
                continue;
            }
        };
        let take_index = takes.len();
        index_of[i] = Some(take_index);
        let band = band_of(inputs, &imp);
        let intensity = intensities.get(i).cloned().unwrap_or_default();
        let take = Take {
            path: imp.rel.clone(),
            content_hash: imp.content_hash.clone(),
            labels: imp.settings.labels.clone(),
            skeleton: take_skeleton[i],
            frame_time_s: imp.frame_time_s,
            file_frame_time_s: imp.bvh.frame_time_s,
            trimmed_frames: imp.trimmed,
            frames: imp.frames,
            unit_scale: imp.unit_scale,
            up_axis: imp.up,
            channels: PodVec(imp.channels),
            positions: PodVec(imp.positions),
            intensity: PodVec(intensity),
            tempo_bpm: result.tempo_bpm,
            beats_s: result.beats_s.clone(),
            beat_source: result.source,
            partners: partners[i].iter().copied().map(TakeId).collect(),
            tempo_band_bpm: band,
        };
        cut_segments(&take, take_index, &inputs.settings.segment, &mut segments);
        takes.push(take);
    }
    // Partner indices refer to imported order: map them to take indices.
    for take in &mut takes {
        take.partners = take.partners.iter().filter_map(|&p| index_of[p.index()].map(TakeId)).collect();
    }
    (takes, segments)
}

/// Cuts a take into segments of `counts` beats every `hop_counts` beats.
pub fn cut_segments(take: &Take, take_index: usize, settings: &SegmentSettings, out: &mut Vec<Segment>) {
    let counts = settings.counts.max(1);
    let hop = settings.hop_counts.max(1);
    let b = &take.beats_s;
    let mut k = 0;
    while k + counts < b.len() {
        let start_frame = (b[k] / take.frame_time_s).round() as usize;
        let end_frame = ((b[k + counts] / take.frame_time_s).round() as usize).min(take.frames);
        if end_frame > start_frame + 1 {
            let w = &take.intensity[start_frame..end_frame];
            let mean_intensity = w.iter().map(|&v| v as f64).sum::<f64>() / w.len() as f64;
            out.push(Segment {
                id: out.len(),
                take: TakeId(take_index),
                start_frame,
                end_frame,
                beats_s: b[k..=k + counts].to_vec(),
                first_beat: k,
                mean_intensity,
            });
        }
        k += hop;
    }
}

/// What a database file is, in the one binary container ([`crate::util::framed`]).
const FILE: crate::util::framed::Kind =
    crate::util::framed::Kind { magic: b"CHOREODB", what: "choreo motion database", format: FORMAT_VERSION };

/// The small header stored before the body, so that a cache check does not read the body.
#[derive(Serialize, Deserialize)]
struct Header {
    key: String,
    inputs: Vec<InputStamp>,
}

/// Writes the database and its derived tables atomically, in the checksummed container: the
/// header (key and input stamps), then the body (the database, then the tables).
pub fn write_db<T: Serialize>(path: &Path, db: &MotionDatabase, derived: &T) -> Result<(), DatabaseError> {
    let header = Header { key: db.key.clone(), inputs: db.inputs.clone() };
    let h = postcard::to_allocvec(&header)
        .map_err(|e| DatabaseError::WriteDb { path: path.to_owned(), source: std::io::Error::other(e) })?;
    let body = postcard::to_allocvec(&(db, derived))
        .map_err(|e| DatabaseError::WriteDb { path: path.to_owned(), source: std::io::Error::other(e) })?;
    let bytes = crate::util::framed::write(FILE, &h, &body);
    crate::util::write_atomic(path, &bytes).map_err(|source| DatabaseError::WriteDb { path: path.to_owned(), source })
}

fn read_header_stamps(path: &Path) -> Option<Vec<InputStamp>> {
    let h = crate::util::framed::read_header(FILE, path).ok()?;
    postcard::from_bytes::<Header>(&h).ok().map(|h| h.inputs)
}

/// Reads a database file written by [`write_db`]: the database and its derived tables. A file
/// that is truncated, damaged (its checksums), of another format or not a database at all is
/// a [`DatabaseError::ReadDb`] naming it.
pub fn read_db<T: DeserializeOwned>(path: &Path) -> Result<(MotionDatabase, T), DatabaseError> {
    let bytes =
        std::fs::read(path).map_err(|e| DatabaseError::ReadDb { path: path.to_owned(), message: e.to_string() })?;
    decode_db(&bytes, path)
}

/// [`read_db`] of a file's bytes (`path` only names it in messages).
pub fn decode_db<T: DeserializeOwned>(bytes: &[u8], path: &Path) -> Result<(MotionDatabase, T), DatabaseError> {
    let (h, body) = crate::util::framed::read(FILE, bytes).map_err(|e| DatabaseError::ReadDb {
        path: path.to_owned(),
        message: match e {
            crate::util::framed::FrameError::NotThisKind { .. } => e.to_string(),
            _ => format!("{e}: rebuild it with `choreo db build`"),
        },
    })?;
    postcard::from_bytes::<Header>(h)
        .map_err(|e| DatabaseError::ReadDb { path: path.to_owned(), message: format!("bad header: {e}") })?;
    postcard::from_bytes(body)
        .map_err(|e| DatabaseError::ReadDb { path: path.to_owned(), message: format!("damaged body: {e}") })
}

impl MotionDatabase {
    /// Whether segment `s` is kept out of candidates, synthesis and taste scores: flagged by
    /// [`super::quality`] while `exclude_glitches` is on.
    pub fn is_excluded(&self, s: usize) -> bool {
        self.quality.settings.exclude_glitches && self.quality.glitches.iter().any(|g| g.segment == s)
    }

    /// Per segment, whether it is excluded ([`MotionDatabase::is_excluded`]).
    pub fn excluded_mask(&self) -> Vec<bool> {
        let mut m = vec![false; self.segments.len()];
        if self.quality.settings.exclude_glitches {
            for g in &self.quality.glitches {
                if let Some(x) = m.get_mut(g.segment) {
                    *x = true;
                }
            }
        }
        m
    }

    pub fn skeleton_of(&self, take: usize) -> &Skeleton {
        &self.skeletons[self.takes[take].skeleton]
    }
    /// How its skeletons are drawn: the manifest's joint map (else the default one) and the
    /// hidden joints it was built with.
    pub fn figure(&self) -> super::Figure {
        super::Figure {
            joint_map: self.joint_map.clone().unwrap_or_default(),
            hidden_joints: self.hidden_joints.clone(),
        }
    }
    pub fn segment_take(&self, seg: usize) -> &Take {
        &self.takes[self.segments[seg].take]
    }
    /// Positions of a segment's frames (frame-major).
    pub fn segment_positions(&self, seg: usize) -> &[Vec3] {
        let s = &self.segments[seg];
        let t = &self.takes[s.take];
        let j = t.joints();
        &t.positions[s.start_frame * j..s.end_frame * j]
    }
    /// For each segment, its partner's segment of the same counts when it leads a couple
    /// segment; None otherwise.
    ///
    /// A pair is two takes declared partners (`[[partners]]`; one beat grid for both, so their
    /// segments are cut on the same beats). The leader is the take labelled `lead` (or, where
    /// the labels do not tell, the one first in the database) and its partner the pair's other
    /// take. A couple segment needs both pieces: the partner's segment with the same first
    /// beat, covering the same frames on the same beat times. Takes in groups of more than
    /// two, or without a partner, lead none.
    pub fn couple_partners(&self) -> Vec<Option<usize>> {
        let mut out = vec![None; self.segments.len()];
        let mut by_beat: Vec<BTreeMap<usize, usize>> = vec![BTreeMap::new(); self.takes.len()];
        for s in &self.segments {
            by_beat[s.take.index()].insert(s.first_beat, s.id);
        }
        for (t, take) in self.takes.iter().enumerate() {
            let t = TakeId(t);
            let [p] = take.partners[..] else { continue };
            if self.takes[p].partners[..] != [t] || !self.leads(t, p) {
                continue;
            }
            for (&beat, &s) in &by_beat[t.index()] {
                let Some(&q) = by_beat[p.index()].get(&beat) else { continue };
                let (a, b) = (&self.segments[s], &self.segments[q]);
                if a.start_frame == b.start_frame && a.end_frame == b.end_frame && a.beats_s == b.beats_s {
                    out[s] = Some(q);
                }
            }
        }
        out
    }

    /// Couple segments in the database ([`Self::couple_partners`]).
    pub fn couple_segments(&self) -> usize {
        self.couple_partners().iter().filter(|p| p.is_some()).count()
    }

    /// Whether take `t` leads its pair with take `p`: by their role labels, else by order.
    fn leads(&self, t: TakeId, p: TakeId) -> bool {
        match (self.takes[t].role(), self.takes[p].role()) {
            (Some(LEAD), Some(r)) if r != LEAD => true,
            (Some(r), Some(LEAD)) if r != LEAD => false,
            (Some(FOLLOW), Some(r)) if r != FOLLOW => false,
            (Some(r), Some(FOLLOW)) if r != FOLLOW => true,
            _ => t < p,
        }
    }

    /// The successor of a segment in its take (the next segment starting where it ends), if any.
    pub fn true_successor(&self, seg: usize) -> Option<usize> {
        let s = &self.segments[seg];
        self.segments.get(seg + 1).filter(|n| n.take == s.take && n.start_frame == s.end_frame).map(|n| n.id)
    }
}

/// The takes as the capture-quality scores read them.
fn take_frames(takes: &[Take]) -> Vec<super::quality::TakeFrames<'_>> {
    takes
        .iter()
        .map(|t| super::quality::TakeFrames {
            positions: &t.positions[..],
            joints: t.joints(),
            frames: t.frames,
            frame_time_s: t.frame_time_s,
            path: &t.path,
            trimmed_frames: t.trimmed_frames,
        })
        .collect()
}

/// The segments as the capture-quality scores read them.
fn segment_frames(segments: &[Segment]) -> Vec<super::quality::SegmentFrames> {
    segments
        .iter()
        .map(|s| super::quality::SegmentFrames {
            take: s.take.index(),
            start_frame: s.start_frame,
            end_frame: s.end_frame,
        })
        .collect()
}
