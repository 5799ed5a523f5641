//! The variety experiment (`choreo variety CONFIG`): how much a synthesized dance plays the
//! database back against how naturally it joins, over settings of the variety controls
//! ([`crate::synthesis::variety`]), on every track and seed of the config.
//!
//! 1. Every (track, seed) gets the same fixed bars at every point: `fixed_bars` bars drawn at
//!    random, each holding a random allowed segment (a user's fixes, so that seeds differ and the
//!    comparison between points is paired).
//! 2. Each point synthesizes every (track, seed) with its controls; a `random` point beside them
//!    draws random sequences over the same bars (fixed bars kept): variety without naturalness.
//! 3. Per dance: mean junction S_seg (naturalness), the share of successor junctions, the longest
//!    replayed stretch and take run, the share of junctions whose angular-velocity jump is above
//!    the database's p99, foot skating, both Beat Align Scores, the warp factors.
//! 4. Per point and seed, over the tracks: those means, and Div_k of the seed's dances' clips
//!    pooled (as the measures table pools a group's clips; Div is a mean pairwise distance, so it
//!    does not drift with the clip count). Each point's value is the mean over seeds with a 95 %
//!    bootstrap interval over seeds (n = seeds).
//! 5. `variety.parquet` (one row per dance), `variety_points.parquet` (one row per point),
//!    `figures/variety_pareto.png` and `index.md` under `reports/<name>/`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::motion::database::{self, BuildInputs};
use crate::report::tables::{Col, Table};
use crate::synthesis::{self, Slot, SynthesisSettings, variety::Playback};
use crate::util::stats::{Interval, bootstrap_mean};

/// `[variety]`: what is swept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VarietySection {
    /// Name: the output folder is `reports/<name>/` unless `--out` is given.
    pub name: String,
    /// Folder of BVH takes.
    pub motion: PathBuf,
    /// Dataset manifest. Default: `manifest.toml` in the motion folder, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub manifest: Option<PathBuf>,
    /// Music tracks; one that cannot be analysed is reported and left out.
    pub music: Vec<PathBuf>,
    /// Seeds: each draws the fixed bars of every track. Default 0..10.
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Bars fixed per (track, seed), at random bars with random allowed segments. Default 5.
    #[serde(default = "default_fixed")]
    pub fixed_bars: usize,
    /// The settings swept (each overrides `[synthesis]`'s controls). Required, at least one.
    pub points: Vec<VarietyPoint>,
    /// Bootstrap resamples of each interval. Default 2000.
    #[serde(default = "default_draws")]
    pub bootstrap_draws: usize,
}

/// One setting of the controls.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VarietyPoint {
    pub name: String,
    #[serde(default)]
    pub max_take_run: usize,
    #[serde(default)]
    pub reuse_penalty: f64,
    /// Default: `[synthesis] reuse_window`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reuse_window: Option<usize>,
    /// Default: `[synthesis] max_uses` (a segment's uses per dance; a repair heuristic).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_uses: Option<usize>,
    /// Default: `[synthesis] rel_weight` (music fit in the edge cost).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rel_weight: Option<f64>,
    /// Default: `[synthesis] music_band` (the share of segments a bar may take, nearest its
    /// loudness).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub music_band: Option<f64>,
}

fn default_seeds() -> Vec<u64> {
    (0..10).collect()
}
fn default_fixed() -> usize {
    5
}
fn default_draws() -> usize {
    2000
}

/// A variety config: `[variety]` and the stage tables.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VarietyConfig {
    #[serde(flatten)]
    pub stages: crate::config::Config,
    pub variety: VarietySection,
}

crate::config::stages_and_one_table!(VarietyConfig, variety, VarietySection, "a variety config");

impl crate::config::TomlFile for VarietyConfig {
    fn apply(&mut self, overrides: &crate::config::Overrides) {
        crate::config::TomlFile::apply(&mut self.stages, overrides);
    }

    fn resolve(self) -> Result<Self, crate::config::InvalidSetting> {
        let v = &self.variety;
        if v.points.is_empty() {
            return Err("variety.points needs at least one point".into());
        }
        if v.music.is_empty() || v.seeds.is_empty() {
            return Err("variety.music and variety.seeds need at least one entry each".into());
        }
        let mut names: Vec<&str> = v.points.iter().map(|p| p.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!("variety.points: the name `{}` is used twice", w[0]).into());
        }
        if let Some(b) = [RANDOM, PLAYBACK].into_iter().find(|b| names.contains(b)) {
            return Err(format!("variety.points: `{b}` is a baseline's name").into());
        }
        crate::util::toml_file::in_range("variety.bootstrap_draws", v.bootstrap_draws, 100, 100_000)?;
        for p in &v.points {
            self.settings_of(p)
                .validate()
                .map_err(|e| crate::config::InvalidSetting::from(format!("variety point `{}`: {e}", p.name)))?;
        }
        self.stages.validate()?;
        Ok(self)
    }
}

impl VarietyConfig {
    pub fn load(path: &Path) -> Result<VarietyConfig, crate::config::ConfigError> {
        crate::util::toml_file::load(path)
    }

    /// The synthesis settings of a point.
    pub fn settings_of(&self, p: &VarietyPoint) -> SynthesisSettings {
        let mut s = self.stages.synthesis.clone();
        s.max_take_run = p.max_take_run;
        s.reuse_penalty = p.reuse_penalty;
        if let Some(w) = p.reuse_window {
            s.reuse_window = w;
        }
        if let Some(u) = p.max_uses {
            s.max_uses = u;
        }
        if let Some(w) = p.rel_weight {
            s.rel_weight = w;
        }
        if let Some(b) = p.music_band {
            s.music_band = b;
        }
        s
    }
}

/// The random baseline's point name.
pub const RANDOM: &str = "random";
/// The playback baseline's point name: the database played back on the music.
pub const PLAYBACK: &str = "playback";

/// What a job synthesizes: a point of the sweep or a baseline.
#[derive(Clone, Copy)]
enum Group<'a> {
    Point(&'a VarietyPoint),
    Random,
    Playback,
}

impl Group<'_> {
    fn name(&self) -> &str {
        match self {
            Group::Point(p) => &p.name,
            Group::Random => RANDOM,
            Group::Playback => PLAYBACK,
        }
    }
}

/// One measured dance.
#[derive(Clone, Debug, PartialEq)]
pub struct DanceRow {
    pub point: String,
    pub track: String,
    pub seed: u64,
    pub mean_s_seg: f64,
    pub playback: Playback,
    pub junction_jump_share: f64,
    pub foot_skating_ratio: f64,
    pub bas_music_to_motion: f64,
    pub bas_motion_to_music: f64,
    pub warp_median: f64,
    pub warp_min: f64,
    pub warp_max: f64,
    /// The dance's feature clips (kinetic), for the pooled Div_k.
    pub kinetic_clips: Vec<Vec<f32>>,
    /// The same of its segments danced at the database's own tempo (no time warp).
    pub kinetic_clips_own_tempo: Vec<Vec<f32>>,
}

/// One point's summary: each measure's mean over seeds with its interval.
#[derive(Clone, Debug, PartialEq)]
pub struct PointRow {
    pub point: String,
    pub max_take_run: usize,
    pub reuse_penalty: f64,
    pub reuse_window: usize,
    pub measures: BTreeMap<&'static str, Interval>,
}

/// What the database itself scores, for scale.
#[derive(Clone, Debug, PartialEq)]
pub struct DatabaseRow {
    pub div_k: f64,
    pub div_k_clips: usize,
    pub foot_skating_ratio: f64,
    pub jump_p99: f64,
    pub jump_frames: usize,
    pub segments: usize,
    pub takes: usize,
}

pub struct VarietyResult {
    pub dances: Vec<DanceRow>,
    pub points: Vec<PointRow>,
    pub database: DatabaseRow,
    pub tracks: Vec<String>,
    pub skipped: Vec<String>,
}

/// The measures of a point row, in table order, with how each is read.
pub const MEASURES: [(&str, &str); 11] = [
    ("mean_s_seg", "mean junction S_seg (naturalness; higher is smoother)"),
    ("div_k", "Div_k of the seed's dances pooled (variety of movement), as danced on the music"),
    (
        "div_k_own_tempo",
        "Div_k of the same segment sequences danced at the database's own tempo (no time warp): what the search \
            chose, compared like with like with the database's clips",
    ),
    ("successor_share", "share of junctions that are the database played back"),
    ("longest_replay_bars", "longest stretch replayed from one take, bars"),
    ("longest_take_run_bars", "longest run of bars from one take"),
    ("distinct_segment_share", "distinct segments over bars (low: the dance loops over a few transitions)"),
    ("junction_jump_share", "share of junctions above the database's p99 angular-velocity jump"),
    ("foot_skating_ratio", "foot skating ratio"),
    ("bas_music_to_motion", "BAS music→motion (Bailando)"),
    ("bas_motion_to_music", "BAS motion→music (FACT)"),
];

/// The fixed bars of a (track, seed): `n` distinct bars, each a random allowed segment.
pub fn fixed_bars(bars: usize, allowed: &[usize], n: usize, seed: u64, track: &str) -> synthesis::FixedBars {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ crate::util::fnv1a(track));
    let mut out = BTreeMap::new();
    if allowed.is_empty() {
        return out;
    }
    while out.len() < n.min(bars) {
        let bar = rng.random_range(0..bars);
        let seg = allowed[rng.random_range(0..allowed.len())];
        out.entry(bar.into()).or_insert(seg.into());
    }
    out
}

/// Runs the experiment.
pub fn run(config: &VarietyConfig) -> Result<VarietyResult> {
    let v = &config.variety;
    let (manifest, manifest_path) = database::resolve_manifest(&v.motion, v.manifest.as_deref())?;
    let inputs = BuildInputs {
        motion_dir: v.motion.clone(),
        manifest,
        manifest_path,
        settings: config.stages.motion.clone(),
        database: config.stages.database.clone(),
        independent: false,
    };
    let db_file = database::default_db_path(&config.stages.paths.cache_dir, &v.motion, false);
    let db = crate::features::build_or_load(&inputs, &config.stages.features, &db_file)
        .with_context(|| format!("building the motion database from {}", v.motion.display()))?
        .db;
    let metrics = &config.stages.metrics;
    let reference = crate::metrics::evaluate::Reference::of(&db, metrics);
    let labels = super::grid::music_labels(&v.music);
    let mut skipped = Vec::new();
    let mut tracks: Vec<(String, crate::music::MusicAnalysis)> = Vec::new();
    for (path, label) in v.music.iter().zip(&labels) {
        match crate::music::cache::analyze_cached(path, &config.stages.music, Some(&config.stages.paths.cache_dir)) {
            Ok(a) if !a.bars.is_empty() => tracks.push((label.clone(), a)),
            Ok(_) => skipped.push(format!("{}: no full bar of beats", path.display())),
            Err(e) => skipped.push(format!("{}: {e}", path.display())),
        }
    }
    if tracks.is_empty() {
        anyhow::bail!("no track of {} could be analysed: {}", v.name, skipped.join("; "));
    }
    let allowed_mask = synthesis::allowed_segments(&db, &BTreeMap::new(), config.stages.synthesis.role)?;
    let allowed: Vec<usize> = (0..db.segments.len()).filter(|&s| allowed_mask[s]).collect();
    let map = crate::metrics::evaluate::joint_map(&db, metrics);

    // Every (point, track, seed), in that order; the baselines last.
    let mut jobs: Vec<(Group, usize, u64)> = Vec::new();
    for p in v.points.iter().map(Group::Point).chain([Group::Random, Group::Playback]) {
        for t in 0..tracks.len() {
            for &seed in &v.seeds {
                jobs.push((p, t, seed));
            }
        }
    }
    let measured: Vec<Result<DanceRow, String>> = jobs
        .par_iter()
        .map(|&(p, t, seed)| {
            let (label, music) = &tracks[t];
            let fixed = fixed_bars(music.bars.len(), &allowed, v.fixed_bars, seed, label);
            let synth = match p {
                Group::Point(p) => config.settings_of(p),
                _ => config.stages.synthesis.clone(),
            };
            let point = p.name().to_string();
            let what = || format!("{point} on {label}, seed {seed}");
            let plan = match p {
                Group::Point(_) => {
                    synthesis::plan(&db, music, &fixed, &synth).map_err(|e| format!("{}: {e}", what()))?
                }
                Group::Random => random_plan(&db, music, &fixed, &allowed, &synth, seed),
                Group::Playback => playback_plan(&db, music, &fixed, &allowed, seed),
            };
            let dance = synthesis::assemble::assemble(
                &db,
                &synthesis::placements(&plan, music),
                synth.output_fps,
                synth.blend_window_s,
            )
            .map_err(|e| format!("{}: {e}", what()))?;
            let body = crate::metrics::evaluate::dance_body(&dance, map).map_err(|e| format!("{}: {e}", what()))?;
            let (m, kin, _) =
                crate::metrics::measure_with_clips(&body, dance.start_s, &music.beats_s, "music", metrics);
            // The same segments at the database's own tempo: the search's choice without the
            // music's time warp, whose slower playing lowers every kinetic feature.
            let segments: Vec<usize> = plan.bars.iter().map(|b| b.segment).collect();
            let own = synthesis::assemble::assemble(
                &db,
                &synthesis::own_tempo_placements(&db, &segments, dance.start_s),
                synth.output_fps,
                synth.blend_window_s,
            )
            .map_err(|e| format!("{}: {e}", what()))?;
            let own = crate::metrics::evaluate::dance_body(&own, map).map_err(|e| format!("{}: {e}", what()))?;
            let (kin_own, _) = crate::metrics::clip_features(
                &own,
                &crate::metrics::geometric::BodyScale::of(&own),
                metrics.clip_s,
                metrics.upstream_quirks,
            );
            let jumps = crate::metrics::junctions::dance_junction_jumps(&dance, metrics.jump_setting());
            let mut warps: Vec<f64> = plan.bars.iter().map(|b| b.warp).collect();
            warps.sort_by(f64::total_cmp);
            Ok(DanceRow {
                point,
                track: label.clone(),
                seed,
                mean_s_seg: plan.mean_s_seg,
                playback: plan.playback.clone(),
                junction_jump_share: if jumps.is_empty() {
                    f64::NAN
                } else {
                    jumps.iter().filter(|&&j| j > reference.jumps.p99).count() as f64 / jumps.len() as f64
                },
                foot_skating_ratio: m.foot_skating_ratio,
                bas_music_to_motion: m.bas_music_to_motion,
                bas_motion_to_music: m.bas_motion_to_music,
                warp_median: crate::util::median(&warps).unwrap_or(f64::NAN),
                warp_min: warps.first().copied().unwrap_or(f64::NAN),
                warp_max: warps.last().copied().unwrap_or(f64::NAN),
                kinetic_clips: kin,
                kinetic_clips_own_tempo: kin_own,
            })
        })
        .collect();
    let mut dances = Vec::new();
    for r in measured {
        match r {
            Ok(d) => dances.push(d),
            Err(e) => skipped.push(e),
        }
    }

    // The database for scale: Div_k of all its clips, its takes' skating.
    let takes_skating: Vec<f64> = db
        .takes
        .iter()
        .filter_map(|t| crate::metrics::evaluate::take_body(&db, t, map).ok())
        .map(|b| crate::metrics::foot::foot_skating(&b, &metrics.skating).ratio)
        .collect();
    let z = |rows: &[Vec<f32>]| -> Vec<Vec<f64>> { crate::metrics::fid::z_scored(rows, &reference.kinetic).0 };
    let database = DatabaseRow {
        div_k: crate::metrics::fid::diversity(&z(&reference.kinetic)),
        div_k_clips: reference.kinetic.len(),
        foot_skating_ratio: crate::util::mean(&takes_skating).unwrap_or(f64::NAN),
        jump_p99: reference.jumps.p99,
        jump_frames: reference.jumps.frames,
        segments: db.segments.len(),
        takes: db.takes.len(),
    };

    let names: Vec<String> =
        v.points.iter().map(|p| p.name.clone()).chain([RANDOM.to_string(), PLAYBACK.to_string()]).collect();
    let points = names
        .iter()
        .enumerate()
        .map(|(pi, name)| {
            let p = v.points.get(pi);
            let s = p.map(|p| config.settings_of(p)).unwrap_or_else(|| config.stages.synthesis.clone());
            let mut measures = BTreeMap::new();
            // Per seed, over the tracks: the mean of each dance measure, and the pooled Div_k.
            let per_seed = |f: &dyn Fn(&[&DanceRow]) -> f64| -> Vec<f64> {
                v.seeds
                    .iter()
                    .filter_map(|&seed| {
                        let ds: Vec<&DanceRow> = dances.iter().filter(|d| &d.point == name && d.seed == seed).collect();
                        (!ds.is_empty()).then(|| f(&ds))
                    })
                    .collect()
            };
            let mean_of = |g: fn(&DanceRow) -> f64| {
                move |ds: &[&DanceRow]| {
                    crate::util::mean(&ds.iter().map(|d| g(d)).filter(|x| x.is_finite()).collect::<Vec<_>>())
                        .unwrap_or(f64::NAN)
                }
            };
            let seed = 0x5A11 ^ pi as u64;
            let iv = |vals: Vec<f64>| bootstrap_mean(&vals, v.bootstrap_draws, seed);
            measures.insert("mean_s_seg", iv(per_seed(&mean_of(|d| d.mean_s_seg))));
            measures.insert("successor_share", iv(per_seed(&mean_of(|d| d.playback.successor_share))));
            measures.insert("longest_replay_bars", iv(per_seed(&mean_of(|d| d.playback.longest_replay_bars as f64))));
            measures
                .insert("longest_take_run_bars", iv(per_seed(&mean_of(|d| d.playback.longest_take_run_bars as f64))));
            measures.insert(
                "distinct_segment_share",
                iv(per_seed(&mean_of(|d| d.playback.segments_used as f64 / (d.playback.junctions + 1) as f64))),
            );
            measures.insert("junction_jump_share", iv(per_seed(&mean_of(|d| d.junction_jump_share))));
            measures.insert("foot_skating_ratio", iv(per_seed(&mean_of(|d| d.foot_skating_ratio))));
            measures.insert("bas_music_to_motion", iv(per_seed(&mean_of(|d| d.bas_music_to_motion))));
            measures.insert("bas_motion_to_music", iv(per_seed(&mean_of(|d| d.bas_motion_to_music))));
            let pooled_div = |clips_of: fn(&DanceRow) -> &Vec<Vec<f32>>| {
                iv(per_seed(&|ds: &[&DanceRow]| {
                    let clips: Vec<Vec<f32>> = ds.iter().flat_map(|d| clips_of(d).iter().cloned()).collect();
                    if clips.len() < 2 { f64::NAN } else { crate::metrics::fid::diversity(&z(&clips)) }
                }))
            };
            measures.insert("div_k", pooled_div(|d| &d.kinetic_clips));
            measures.insert("div_k_own_tempo", pooled_div(|d| &d.kinetic_clips_own_tempo));
            PointRow {
                point: name.clone(),
                max_take_run: s.max_take_run,
                reuse_penalty: s.reuse_penalty,
                reuse_window: s.reuse_window,
                measures,
            }
        })
        .collect();
    Ok(VarietyResult { dances, points, database, tracks: tracks.into_iter().map(|t| t.0).collect(), skipped })
}

/// The database played back on the music, as a plan: from a random allowed segment, every bar
/// the next allowed segment in database order (a take's bars in turn, then the next take's),
/// the fixed bars kept (the playback goes on beneath them).
fn playback_plan(
    db: &crate::features::Database,
    music: &crate::music::MusicAnalysis,
    fixed: &synthesis::FixedBars,
    allowed: &[usize],
    seed: u64,
) -> synthesis::Plan {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x9_1A7_BAC);
    let start = rng.random_range(0..allowed.len());
    let seq: Vec<usize> = (0..music.bars.len())
        .map(|b| fixed.get(&b.into()).map_or(allowed[(start + b) % allowed.len()], |s| s.index()))
        .collect();
    sequence_plan(db, music, fixed, &seq)
}

/// A baseline's sequence as a plan (no search: no cost, no random baseline of its own).
fn sequence_plan(
    db: &crate::features::Database,
    music: &crate::music::MusicAnalysis,
    fixed: &synthesis::FixedBars,
    seq: &[usize],
) -> synthesis::Plan {
    let bars =
        (0..seq.len()).map(|k| synthesis::BarAssignment::new(db, db.features(), music, fixed, seq, k, 0.0)).collect();
    synthesis::Plan {
        bars,
        total_cost: f64::NAN,
        mean_s_seg: synthesis::mean_junction_s_seg(db.features(), seq),
        random_mean_s_seg: f64::NAN,
        random_sequences: 0,
        playback: Playback::of(db, seq),
        role: String::new(),
    }
}

/// A random sequence over the bars, the fixed bars kept, as a plan.
fn random_plan(
    db: &crate::features::Database,
    music: &crate::music::MusicAnalysis,
    fixed: &synthesis::FixedBars,
    allowed: &[usize],
    synth: &SynthesisSettings,
    seed: u64,
) -> synthesis::Plan {
    let slots: Vec<Slot> = (0..music.bars.len())
        .map(|b| match fixed.get(&b.into()) {
            Some(&s) => Slot::Fixed(s.index()),
            None => Slot::Free(allowed.to_vec()),
        })
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x0BAD_5EED);
    let seq = synthesis::random_sequence(&slots, synth.forbid_adjacent_repeat, &mut rng);
    sequence_plan(db, music, fixed, &seq)
}

impl VarietyResult {
    /// One row per dance.
    pub fn dances_table(&self) -> Table {
        let d = &self.dances;
        let f = |g: fn(&DanceRow) -> f64| Col::F64(d.iter().map(g).collect());
        Table::new()
            .col("point", Col::Str(d.iter().map(|r| r.point.clone()).collect()))
            .col("track", Col::Str(d.iter().map(|r| r.track.clone()).collect()))
            .col("seed", Col::I64(d.iter().map(|r| r.seed as i64).collect()))
            .col("mean_s_seg", f(|r| r.mean_s_seg))
            .col("successor_share", f(|r| r.playback.successor_share))
            .col("longest_replay_bars", Col::U32(d.iter().map(|r| r.playback.longest_replay_bars as u32).collect()))
            .col("longest_take_run_bars", Col::U32(d.iter().map(|r| r.playback.longest_take_run_bars as u32).collect()))
            .col("takes_used", Col::U32(d.iter().map(|r| r.playback.takes_used as u32).collect()))
            .col("segments_used", Col::U32(d.iter().map(|r| r.playback.segments_used as u32).collect()))
            .col("bars", Col::U32(d.iter().map(|r| r.playback.junctions as u32 + 1).collect()))
            .col("junction_jump_share", f(|r| r.junction_jump_share))
            .col("foot_skating_ratio", f(|r| r.foot_skating_ratio))
            .col("bas_music_to_motion", f(|r| r.bas_music_to_motion))
            .col("bas_motion_to_music", f(|r| r.bas_motion_to_music))
            .col("warp_min", f(|r| r.warp_min))
            .col("warp_median", f(|r| r.warp_median))
            .col("warp_max", f(|r| r.warp_max))
            .col("feature_clips", Col::U32(d.iter().map(|r| r.kinetic_clips.len() as u32).collect()))
    }

    /// One row per point: each measure's mean, interval and n.
    pub fn points_table(&self) -> Table {
        let p = &self.points;
        let mut t = Table::new()
            .col("point", Col::Str(p.iter().map(|r| r.point.clone()).collect()))
            .col("max_take_run", Col::U32(p.iter().map(|r| r.max_take_run as u32).collect()))
            .col("reuse_penalty", Col::F64(p.iter().map(|r| r.reuse_penalty).collect()))
            .col("reuse_window", Col::U32(p.iter().map(|r| r.reuse_window as u32).collect()));
        for (m, _) in MEASURES {
            let get = |r: &PointRow| {
                r.measures.get(m).copied().unwrap_or(Interval { mean: f64::NAN, lo: f64::NAN, hi: f64::NAN, n: 0 })
            };
            t = t
                .col(m, Col::F64(p.iter().map(|r| get(r).mean).collect()))
                .col(&format!("{m}_lo"), Col::F64(p.iter().map(|r| get(r).lo).collect()))
                .col(&format!("{m}_hi"), Col::F64(p.iter().map(|r| get(r).hi).collect()))
                .col(&format!("{m}_n"), Col::U32(p.iter().map(|r| get(r).n as u32).collect()));
        }
        t
    }

    /// The summary table (Markdown).
    pub fn markdown(&self) -> String {
        let mut md = String::from("| point | cap | penalty | window |");
        for (m, _) in MEASURES {
            md.push_str(&format!(" {m} |"));
        }
        md.push_str("\n|---|---|---|---|");
        md.push_str(&"---|".repeat(MEASURES.len()));
        md.push('\n');
        for p in &self.points {
            let controls = if [RANDOM, PLAYBACK].contains(&p.point.as_str()) {
                "– | – | –".to_string()
            } else {
                format!("{} | {} | {}", p.max_take_run, p.reuse_penalty, p.reuse_window)
            };
            md.push_str(&format!("| {} | {controls} |", p.point));
            for (m, _) in MEASURES {
                let i = p.measures[m];
                let d = if m.starts_with("longest") || m.starts_with("div_k") { 2 } else { 3 };
                md.push_str(&format!(" {:.d$} [{:.d$}, {:.d$}] |", i.mean, i.lo, i.hi, d = d));
            }
            md.push('\n');
        }
        let db = &self.database;
        md.push_str(&format!(
            "| database ({} takes, {} segments) | | | | | {:.2} ({} clips) | {:.2} | | | | | 1 % by \
                construction (p99 {:.1} rad/s over {} frames) | {:.3} | | |\n",
            db.takes,
            db.segments,
            db.div_k,
            db.div_k_clips,
            db.div_k,
            db.jump_p99,
            db.jump_frames,
            db.foot_skating_ratio
        ));
        md
    }

    /// Per track and point: the mean share of successor junctions over seeds and the median
    /// longest replay (bars), so that "on every track" can be read off.
    pub fn per_track_markdown(&self) -> String {
        let mut md = String::from(
            "Per track: share of successor junctions (mean over seeds) / longest replay in bars (median over seeds).\n\n| track |",
        );
        for p in &self.points {
            md.push_str(&format!(" {} |", p.point));
        }
        md.push_str("\n|---|");
        md.push_str(&"---|".repeat(self.points.len()));
        md.push('\n');
        for t in &self.tracks {
            md.push_str(&format!("| {t} |"));
            for p in &self.points {
                let ds: Vec<&DanceRow> = self.dances.iter().filter(|d| &d.track == t && d.point == p.point).collect();
                let share = crate::util::mean(&ds.iter().map(|d| d.playback.successor_share).collect::<Vec<_>>())
                    .unwrap_or(f64::NAN);
                let replay =
                    crate::util::median(&ds.iter().map(|d| d.playback.longest_replay_bars as f64).collect::<Vec<_>>())
                        .unwrap_or(f64::NAN);
                md.push_str(&format!(" {share:.2} / {replay} |"));
            }
            md.push('\n');
        }
        md.push('\n');
        md
    }

    /// Writes the tables, the figure and `index.md` under `out`.
    pub fn write(&self, out: &Path, config: &VarietyConfig) -> Result<Vec<PathBuf>> {
        crate::util::prepare_output_dir(out)?;
        let mut written = Vec::new();
        written.extend(self.dances_table().write(out, "variety")?);
        written.extend(self.points_table().write(out, "variety_points")?);
        let figures = out.join("figures");
        std::fs::create_dir_all(&figures).with_context(|| format!("creating {}", figures.display()))?;
        let png = figures.join("variety_pareto.png");
        crate::report::figures::save(&self.figure(), &png)
            .map_err(|e| anyhow::anyhow!("drawing {}: {e}", png.display()))?;
        written.push(png);
        let v = &config.variety;
        let mut md = format!(
            "# Variety against naturalness: `{}`\n\n{} dances: {} points (and two baselines: random sequences, \
            and the database played back on the music) x {} tracks x {} seeds, {} fixed bars per (track, seed) \
            drawn at random (the same at every point). \
             Each value is the mean over seeds of the per-seed value over the tracks, with a 95 % bootstrap interval over the {} seeds ({} draws). \
             The database (`{}`): Div_k of all its clips, its takes' mean foot skating, the p99 of its own \
             angular-velocity jump at {} fps (window ±{} s).\n\n{}\n![Pareto](figures/variety_pareto.png)\n\n",
            v.name,
            self.dances.len(),
            v.points.len(),
            self.tracks.len(),
            v.seeds.len(),
            v.fixed_bars,
            v.seeds.len(),
            v.bootstrap_draws,
            v.motion.display(),
            config.stages.metrics.jump_fps,
            config.stages.metrics.jump_window_s,
            self.markdown()
        );
        md.push_str(&self.per_track_markdown());
        md.push_str("Measures:\n");
        for (m, what) in MEASURES {
            md.push_str(&format!("- `{m}`: {what}\n"));
        }
        md.push_str(&format!(
            "\nTracks: {}.\n\nThe dances: [Parquet](variety.parquet), [CSV](variety.csv); the \
            points: [Parquet](variety_points.parquet), [CSV](variety_points.csv).\n",
            self.tracks.join(", ")
        ));
        for s in &self.skipped {
            md.push_str(&format!("\n- skipped: {s}"));
        }
        let index = out.join("index.md");
        crate::util::write_atomic(&index, md.as_bytes()).with_context(|| format!("writing {}", index.display()))?;
        written.push(index);
        Ok(written)
    }

    /// The Pareto figure: naturalness against Div_k, and against the share of successor
    /// junctions, each point with its intervals on both axes.
    pub fn figure(&self) -> crate::report::variety_figures::ParetoFigure {
        use crate::report::variety_figures::{ParetoFigure, ParetoPanel, ParetoPoint};
        let panel = |y: &str, y_desc: &str, reference: Option<(String, f64)>| ParetoPanel {
            x_desc: "mean junction S_seg (naturalness)".into(),
            y_desc: y_desc.into(),
            points: self
                .points
                .iter()
                .map(|p| ParetoPoint { label: p.point.clone(), x: p.measures["mean_s_seg"], y: p.measures[y] })
                .collect(),
            reference,
        };
        ParetoFigure {
            title: format!(
                "Variety against naturalness ({} tracks x {} seeds; 95 % intervals over seeds)",
                self.tracks.len(),
                self.points.first().map(|p| p.measures["mean_s_seg"].n).unwrap_or(0)
            ),
            panels: vec![
                panel(
                    "div_k",
                    "Div_k (pooled clips of a seed's dances)",
                    Some((format!("database {:.2}", self.database.div_k), self.database.div_k)),
                ),
                panel(
                    "div_k_own_tempo",
                    "Div_k at the database's own tempo (no time warp)",
                    Some((format!("database {:.2}", self.database.div_k), self.database.div_k)),
                ),
                panel("successor_share", "share of successor junctions (playback)", None),
            ],
        }
    }
}
