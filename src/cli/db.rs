//! `choreo db ...`: build, inspect and export motion databases.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Subcommand;
use serde::Serialize;

use super::{GlobalArgs, load_config, print_json};
use crate::motion::database::{self, BuildInputs, MotionDatabase};

#[derive(Debug, Subcommand)]
pub enum DbCommand {
    /// Load every BVH under a folder (bad files are skipped and reported), detect the counts,
    /// cut 4-count segments, compute their features, and cache the database.
    Build {
        /// Folder of `.bvh` / `.bvh.gz` files (searched recursively).
        #[arg(long, value_name = "DIR")]
        motion: PathBuf,
        /// Dataset manifest (TOML). Default: `manifest.toml` in the motion folder, if any.
        #[arg(long, value_name = "FILE")]
        manifest: Option<PathBuf>,
        /// Where to write the database. Default: `<cache_dir>/db/<folder name>.choreodb`.
        #[arg(long, value_name = "DB")]
        out: Option<PathBuf>,
        /// Ignore partner declarations: every file's tempo is its own estimate.
        #[arg(long)]
        independent: bool,
        /// Print a JSON summary instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Report on a database's features: S_seg histogram, true-successor ranks, D between and
    /// within roles.
    Inspect {
        /// The database file (from `choreo db build`).
        db: PathBuf,
        /// Print JSON (at least `segments` and `successor_median_rank`).
        #[arg(long)]
        json: bool,
    },
    /// Export the segment table, per-segment features and pairwise tables (Parquet and CSV).
    Export {
        /// The database file.
        db: PathBuf,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

pub use crate::motion::database::default_db_path;

#[derive(Serialize)]
struct FileRow {
    path: String,
    frames: usize,
    frame_time_s: f64,
    tempo_bpm: f64,
    beats: usize,
    segments: usize,
    role: Option<String>,
    labels: std::collections::BTreeMap<String, String>,
    beat_source: crate::motion::beats::BeatSource,
    partners: Vec<String>,
    tempo_band_bpm: [f64; 2],
}

#[derive(Serialize)]
struct PairRow {
    files: Vec<String>,
    tempo_bpm: Vec<f64>,
    /// |a - b| / mean(a, b) of the first two files' tempi.
    disagreement: f64,
}

#[derive(Serialize)]
struct BuildSummary {
    database: String,
    name: String,
    cache_hit: bool,
    files: Vec<FileRow>,
    segments: usize,
    /// Couple segments: both partners of a pair on the same counts (`[synthesis] role =
    /// "couple"`).
    couple_segments: usize,
    skipped: Vec<crate::motion::database::Skipped>,
    missing_partners: Vec<String>,
    partner_tempo_agreement: Vec<PairRow>,
    timings_s: std::collections::BTreeMap<String, f64>,
}

fn summary(
    db: &MotionDatabase,
    path: &Path,
    cache_hit: bool,
    manifest: &crate::motion::manifest::Manifest,
) -> BuildSummary {
    let files = db
        .takes
        .iter()
        .enumerate()
        .map(|(i, t)| FileRow {
            path: t.path.clone(),
            frames: t.frames,
            frame_time_s: t.frame_time_s,
            tempo_bpm: t.tempo_bpm,
            beats: t.beats_s.len(),
            segments: db.segments.iter().filter(|s| s.take.index() == i).count(),
            role: t.role().map(str::to_string),
            labels: t.labels.clone(),
            beat_source: t.beat_source,
            partners: t.partners.iter().map(|&p| db.takes[p].path.clone()).collect(),
            tempo_band_bpm: t.tempo_band_bpm,
        })
        .collect();
    // Tempo agreement over the manifest's partner groups (also when they were ignored).
    let paths: Vec<String> = db.takes.iter().map(|t| t.path.clone()).collect();
    let (groups, _) = manifest.partner_groups(&paths);
    let partner_tempo_agreement = groups
        .iter()
        .map(|g| {
            let tempi: Vec<f64> = g.iter().map(|&i| db.takes[i].tempo_bpm).collect();
            let (a, b) = (tempi[0], tempi[1]);
            PairRow {
                files: g.iter().map(|&i| paths[i].clone()).collect(),
                tempo_bpm: tempi.clone(),
                disagreement: (a - b).abs() / (0.5 * (a + b)),
            }
        })
        .collect();
    BuildSummary {
        database: path.display().to_string(),
        name: db.name.clone(),
        cache_hit,
        files,
        segments: db.segments.len(),
        couple_segments: db.couple_segments(),
        skipped: db.skipped.clone(),
        missing_partners: db.missing_partners.clone(),
        partner_tempo_agreement,
        timings_s: db.timings_s.clone(),
    }
}

fn print_table(s: &BuildSummary) {
    println!("motion database {} ({})", s.name, s.database);
    if s.cache_hit {
        println!("  (loaded from cache: inputs and settings unchanged)");
    }
    println!(
        "{:<28} {:>7} {:>9} {:>8} {:>6} {:>5}  {:<7} beats from",
        "file", "frames", "fps", "tempo", "beats", "segs", "role"
    );
    for f in &s.files {
        println!(
            "{:<28} {:>7} {:>9.3} {:>8.2} {:>6} {:>5}  {:<7} {:?}",
            f.path,
            f.frames,
            1.0 / f.frame_time_s,
            f.tempo_bpm,
            f.beats,
            f.segments,
            f.role.as_deref().unwrap_or("-"),
            f.beat_source
        );
    }
    println!("{} segments in {} files; {} couple segments", s.segments, s.files.len(), s.couple_segments);
    if !s.partner_tempo_agreement.is_empty() {
        let agree = s.partner_tempo_agreement.iter().filter(|p| p.disagreement <= 0.04).count();
        println!("partner tempo agreement (within 4%): {agree} of {} groups", s.partner_tempo_agreement.len());
        for p in &s.partner_tempo_agreement {
            println!(
                "  {:<50} {:>7.2} vs {:>7.2}  {:>5.1}%",
                p.files.join(" + "),
                p.tempo_bpm[0],
                p.tempo_bpm[1],
                100.0 * p.disagreement
            );
        }
    }
    for m in &s.missing_partners {
        println!("warning: partner file {m} named in the manifest was not found");
    }
    for k in &s.skipped {
        println!("skipped {}: {}", k.path, k.error);
    }
}

pub fn run(cmd: DbCommand, global: &GlobalArgs) -> Result<()> {
    let config = load_config(global)?;
    match cmd {
        DbCommand::Build { motion, manifest, out, independent, json } => {
            let (manifest, manifest_path) = database::resolve_manifest(&motion, manifest.as_deref())?;
            let inputs = BuildInputs {
                motion_dir: motion.clone(),
                manifest: manifest.clone(),
                manifest_path,
                settings: config.motion.clone(),
                database: config.database.clone(),
                independent,
            };
            let path = out.unwrap_or_else(|| default_db_path(&config.paths.cache_dir, &motion, independent));
            let built = crate::features::build_or_load(&inputs, &config.features, &path)
                .with_context(|| format!("building the motion database from {}", motion.display()))?;
            let s = summary(&built.db, &path, built.cache_hit, &manifest);
            if json {
                print_json(&s)?;
            } else {
                print_table(&s);
            }
            Ok(())
        }
        DbCommand::Inspect { db, json } => {
            let d = crate::features::read_database(&db)?;
            let r = crate::features::inspect::inspect(&d);
            if json {
                print_json(&r)?;
            } else {
                print!("{}", crate::features::inspect::render_text(&r));
            }
            Ok(())
        }
        DbCommand::Export { db, out } => {
            let d = crate::features::read_database(&db)?;
            let files = crate::report::tables::export_database(&d, &out)?;
            for f in files {
                println!("{}", f.display());
            }
            Ok(())
        }
    }
}
