//! The scaling experiment (`choreo scale CONFIG`): the time and peak heap of each stage against
//! the database size (the real segments replicated with perturbed features, up to 100,000) and
//! against the song length (the track looped, 30 s to 10 minutes), with the log-log slope of
//! each stage, so that what grows linearly, what grows quadratically and where the top-k form
//! of S_seg takes over can be read off one figure.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::features::{Connectivity, synthetic};
use crate::motion::database::{self, BuildInputs};
use crate::music::MusicAnalysis;
use crate::report::scaling_figures::{LogLogPanel, ScalingFigure, StageLine};
use crate::report::tables::{Col, Table};
use crate::util::alloc;
use crate::util::stats::log_log_slope;

/// `[scaling]`: what is measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScalingSection {
    /// Name: the output folder is `reports/<name>/` unless `--out` is given.
    pub name: String,
    /// Folder of BVH takes (the real database; replicated for the larger sizes).
    pub motion: PathBuf,
    /// Dataset manifest. Default: `manifest.toml` in the motion folder, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub manifest: Option<PathBuf>,
    /// The track, looped or cut to each song length.
    pub music: PathBuf,
    /// Database sizes, segments (the real size is always measured too). Default
    /// `[1000, 3000, 10000, 30000, 100000]`.
    #[serde(default = "default_segments")]
    pub segments: Vec<usize>,
    /// Song lengths, seconds. Default `[30, 60, 120, 300, 600]`.
    #[serde(default = "default_song_s")]
    pub song_s: Vec<f64>,
    /// Song length of the database-size runs, seconds. Default 60.
    #[serde(default = "default_song_for_segments")]
    pub song_for_segments_s: f64,
    /// Repeats per point (the median time and the largest peak are kept; a point whose runs
    /// have taken 20 s is not repeated further). Default 3.
    #[serde(default = "default_repeats")]
    pub repeats: usize,
    /// The dense S_seg table (n^2 values) is measured up to this many segments. Default 10000.
    #[serde(default = "default_dense_max")]
    pub dense_max_segments: usize,
    /// Seed of the replication. Default 0.
    #[serde(default)]
    pub seed: u64,
}

fn default_segments() -> Vec<usize> {
    vec![1000, 3000, 10000, 30000, 100000]
}
fn default_song_s() -> Vec<f64> {
    vec![30.0, 60.0, 120.0, 300.0, 600.0]
}
fn default_song_for_segments() -> f64 {
    60.0
}
fn default_repeats() -> usize {
    3
}
fn default_dense_max() -> usize {
    10000
}

/// A scaling config: `[scaling]` and the stage tables.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScalingConfig {
    /// The stage tables (the file's `[motion]`, `[features]`...).
    #[serde(flatten)]
    pub stages: crate::config::Config,
    pub scaling: ScalingSection,
}

crate::config::stages_and_one_table!(ScalingConfig, scaling, ScalingSection, "a scaling config");

impl crate::config::TomlFile for ScalingConfig {
    fn apply(&mut self, overrides: &crate::config::Overrides) {
        crate::config::TomlFile::apply(&mut self.stages, overrides);
    }

    fn resolve(self) -> Result<Self, crate::config::InvalidSetting> {
        use crate::util::toml_file::in_range;
        let s = &self.scaling;
        in_range("scaling.repeats", s.repeats, 1, 100)?;
        if s.segments.len() > 20 || s.song_s.len() > 20 {
            return Err("scaling.segments and scaling.song_s list at most 20 sizes each".into());
        }
        for (i, &n) in s.segments.iter().enumerate() {
            in_range(&format!("scaling.segments[{i}]"), n, 1, 1_000_000)?;
        }
        for (i, &t) in s.song_s.iter().enumerate() {
            in_range(&format!("scaling.song_s[{i}]"), t, 1.0, 3600.0)?;
        }
        in_range("scaling.song_for_segments_s", s.song_for_segments_s, 1.0, 3600.0)?;
        in_range("scaling.dense_max_segments", s.dense_max_segments, 0, 20_000)?;
        self.stages.validate()?;
        Ok(self)
    }
}

impl ScalingConfig {
    pub fn load(path: &Path) -> Result<ScalingConfig, crate::config::ConfigError> {
        crate::util::toml_file::load(path)
    }
}

/// One measured point.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Point {
    pub stage: String,
    /// "segments" or "song_s".
    pub axis: String,
    pub size: f64,
    /// Median wall time, seconds.
    pub seconds: f64,
    /// Largest peak of live heap above the stage's start, MB (NaN without the counting
    /// allocator).
    pub peak_mb: f64,
}

/// The growth a stage's algorithm allows (log-log slope), and why.
pub fn expected_slope(stage: &str) -> (f64, &'static str) {
    match stage {
        "s_seg_dense" => (2.0, "every pair of segments, n^2 values kept"),
        "s_seg_topk" => (2.0, "every pair compared, n k values kept"),
        "search_round" => (1.0, "one pass over the segments per candidate"),
        "synthesis_search" => (1.0, "bars x n x k edges"),
        "music_analysis" => (1.0, "frames x a fixed window"),
        "synthesis" => (1.0, "search and assembly per output frame"),
        "metrics" => (1.0, "per frame, fixed windows"),
        _ => (1.0, ""),
    }
}

/// A point whose runs have taken this long is not repeated further, seconds.
const REPEAT_BUDGET_S: f64 = 20.0;

/// Runs `f` up to `repeats` times (fewer once the runs so far took [`REPEAT_BUDGET_S`]): the
/// median time and the largest heap peak above its start.
fn measure<T>(repeats: usize, mut f: impl FnMut() -> T) -> (T, f64, f64) {
    let mut times: Vec<f64> = Vec::with_capacity(repeats);
    let mut peak = 0usize;
    let mut last = None;
    for _ in 0..repeats {
        if times.iter().sum::<f64>() > REPEAT_BUDGET_S {
            break;
        }
        drop(last.take());
        let base = alloc::reset_peak();
        let t = Instant::now();
        let v = f();
        times.push(t.elapsed().as_secs_f64());
        peak = peak.max(alloc::peak_bytes().saturating_sub(base));
        last = Some(v);
    }
    times.sort_by(f64::total_cmp);
    let mb = if alloc::installed() { peak as f64 / 1e6 } else { f64::NAN };
    (last.expect("at least one repeat"), times[times.len() / 2], mb)
}

/// The track's samples looped (or cut) to `seconds`.
fn song_of(audio: &crate::music::decode::MonoAudio, seconds: f64) -> crate::music::decode::MonoAudio {
    let n = (seconds * audio.sample_rate_hz as f64).round() as usize;
    let samples = audio.samples.iter().copied().cycle().take(n).collect();
    crate::music::decode::MonoAudio { samples, ..audio.clone() }
}

/// Everything measured, in order.
pub struct ScalingResult {
    pub points: Vec<Point>,
    pub real_segments: usize,
    pub threads: usize,
}

/// Runs the scaling experiment.
pub fn run(config: &ScalingConfig) -> Result<ScalingResult> {
    let s = &config.scaling;
    let (manifest, manifest_path) = database::resolve_manifest(&s.motion, s.manifest.as_deref())?;
    let inputs = BuildInputs {
        motion_dir: s.motion.clone(),
        manifest,
        manifest_path,
        settings: config.stages.motion.clone(),
        database: config.stages.database.clone(),
        independent: false,
    };
    let db_file = database::default_db_path(&config.stages.paths.cache_dir, &s.motion, false);
    let db = crate::features::build_or_load(&inputs, &config.stages.features, &db_file)
        .with_context(|| format!("building the motion database from {}", s.motion.display()))?
        .db;
    let audio = crate::music::decode::load_mono(&s.music)?;
    let hash = crate::util::content_hash(s.music.display().to_string().as_bytes());
    let analyse = |seconds: f64| {
        crate::music::analyze_samples(&song_of(&audio, seconds), &s.music, hash.clone(), &config.stages.music)
    };
    let mut points = Vec::new();
    let mut push = |stage: &str, axis: &str, size: f64, seconds: f64, peak_mb: f64| {
        tracing::info!("{stage} at {axis} = {size}: {seconds:.4} s, peak {peak_mb:.1} MB");
        points.push(Point { stage: stage.into(), axis: axis.into(), size, seconds, peak_mb });
    };
    let r = s.repeats;

    // Against the song length, on the real database.
    let mut songs: BTreeMap<u64, MusicAnalysis> = BTreeMap::new();
    for &len in &s.song_s {
        let (music, t, m) = measure(r, || analyse(len));
        let music = music?;
        push("music_analysis", "song_s", len, t, m);
        let (dance, t, m) =
            measure(r, || crate::synthesis::synthesize(&db, &music, &BTreeMap::new(), &config.stages.synthesis));
        let (_, dance) = dance.with_context(|| format!("synthesizing {len} s"))?;
        push("synthesis", "song_s", len, t, m);
        let map = crate::metrics::evaluate::joint_map(&db, &config.stages.metrics);
        let (measured, t, m) = measure(r, || {
            crate::metrics::evaluate::dance_body(&dance, map)
                .map(|b| crate::metrics::measure(&b, dance.start_s, &music.beats_s, "music", &config.stages.metrics))
        });
        measured.map_err(|e| anyhow::anyhow!("measuring the {len} s dance: {e}"))?;
        push("metrics", "song_s", len, t, m);
        songs.insert(len.to_bits(), music);
    }

    // Against the database size, for one song length.
    let music = match songs.get(&s.song_for_segments_s.to_bits()) {
        Some(m) => m.clone(),
        None => analyse(s.song_for_segments_s)?,
    };
    let real = db.segments.len();
    let mut sizes: Vec<usize> = std::iter::once(real).chain(s.segments.iter().copied()).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let eps = config.stages.features.move_epsilon_m as f32;
    let k = config.stages.features.sparse_k.max(1);
    for &n in &sizes {
        let mut big = if n == real { db.clone() } else { synthetic::synthetic_database(&db, n, s.seed) };
        let tables = &big.features;
        let mut dense = None;
        if n <= s.dense_max_segments {
            let (c, t, m) = measure(r, || Connectivity::dense(&tables.ends, &tables.starts, eps));
            push("s_seg_dense", "segments", n as f64, t, m);
            dense = Some(c);
        }
        let (sparse, t, m) = measure(r, || Connectivity::sparse(&tables.ends, &tables.starts, k, eps));
        push("s_seg_topk", "segments", n as f64, t, m);
        // As the pipeline does: the dense table up to `features.dense_limit`, top-k beyond.
        big.features.connectivity = match dense {
            Some(d) if n <= config.stages.features.dense_limit => d,
            _ => sparse,
        };
        let tables = &big.features;
        let mut round_times = Vec::new();
        let (_, _, m) = measure(r.max(5), || {
            // Round 3 of a session with likes (Eq. 1 and 3 with a non-empty L).
            let mut session = crate::search::Session::new(tables, &config.stages.search, 0.5);
            for _ in 0..2 {
                let c = session.propose();
                if !c.is_empty() {
                    session.record(&c, &c[..1], &c[1..]);
                }
            }
            let t = Instant::now();
            let c = session.propose();
            round_times.push(t.elapsed().as_secs_f64());
            c
        });
        push("search_round", "segments", n as f64, crate::util::median(&round_times).unwrap_or(f64::NAN), m);
        let (_, t, m) = measure(r, || crate::synthesis::plan(&big, &music, &BTreeMap::new(), &config.stages.synthesis));
        push("synthesis_search", "segments", n as f64, t, m);
    }
    Ok(ScalingResult { points, real_segments: real, threads: rayon::current_num_threads() })
}

impl ScalingResult {
    pub fn table(&self) -> Table {
        let p = &self.points;
        Table::new()
            .col("stage", Col::Str(p.iter().map(|x| x.stage.clone()).collect()))
            .col("axis", Col::Str(p.iter().map(|x| x.axis.clone()).collect()))
            .col("size", Col::F64(p.iter().map(|x| x.size).collect()))
            .col("seconds", Col::F64(p.iter().map(|x| x.seconds).collect()))
            .col("peak_mb", Col::F64(p.iter().map(|x| x.peak_mb).collect()))
    }

    /// Per (axis, stage): the points, in the order measured.
    pub fn series(&self) -> BTreeMap<(String, String), Vec<&Point>> {
        let mut m: BTreeMap<(String, String), Vec<&Point>> = BTreeMap::new();
        for p in &self.points {
            m.entry((p.axis.clone(), p.stage.clone())).or_default().push(p);
        }
        m
    }

    /// The scaling figure of the time (or, with `memory`, the peak heap) of every stage.
    pub fn figure(&self, memory: bool) -> ScalingFigure {
        let mut panels = Vec::new();
        for (axis, x_desc) in [("segments", "database size (segments)"), ("song_s", "song length (s)")] {
            let lines: Vec<StageLine> = self
                .series()
                .into_iter()
                .filter(|((a, _), _)| a == axis)
                .map(|((_, stage), pts)| {
                    let points: Vec<(f64, f64)> = pts
                        .iter()
                        .map(|p| (p.size, if memory { p.peak_mb } else { p.seconds }))
                        .filter(|(_, y)| y.is_finite() && *y > 0.0)
                        .collect();
                    StageLine { slope: log_log_slope(&points), stage, points }
                })
                .filter(|l| !l.points.is_empty())
                .collect();
            panels.push(LogLogPanel {
                title: format!("against the {}", if axis == "segments" { "database size" } else { "song length" }),
                x_desc: x_desc.into(),
                y_desc: if memory { "peak heap (MB)".into() } else { "time (s)".into() },
                lines,
            });
        }
        ScalingFigure {
            title: if memory {
                "Peak memory of each stage".into()
            } else {
                "Time of each stage (log-log; slope in the legend)".into()
            },
            panels,
        }
    }

    /// The summary table: per stage, its time at each size, the slope and the allowed slope.
    pub fn markdown(&self) -> String {
        let mut md = String::from(
            "| stage | against | sizes | seconds | peak MB | time slope | algorithm allows | memory slope |\n|---|---|---|---|---|---|---|---|\n",
        );
        for ((axis, stage), pts) in self.series() {
            let slope = log_log_slope(&pts.iter().map(|p| (p.size, p.seconds)).collect::<Vec<_>>());
            let mem = log_log_slope(&pts.iter().map(|p| (p.size, p.peak_mb)).collect::<Vec<_>>());
            let (allowed, why) = expected_slope(&stage);
            let flag = match slope {
                Some(v) if v > allowed + 0.25 => " **(faster than allowed)**",
                _ => "",
            };
            let f = |v: Option<f64>| v.map(|x| format!("{x:.2}")).unwrap_or_else(|| "–".into());
            md.push_str(&format!(
                "| {stage} | {axis} | {} | {} | {} | {}{flag} | {allowed:.0} ({why}) | {} |\n",
                pts.iter().map(|p| format!("{}", p.size)).collect::<Vec<_>>().join(", "),
                pts.iter().map(|p| format!("{:.4}", p.seconds)).collect::<Vec<_>>().join(", "),
                pts.iter().map(|p| format!("{:.1}", p.peak_mb)).collect::<Vec<_>>().join(", "),
                f(slope),
                f(mem),
            ));
        }
        md
    }

    /// Writes the table, the figures and `index.md` into `out`.
    pub fn write(&self, out: &Path, config: &ScalingConfig) -> Result<Vec<PathBuf>> {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let mut written = self.table().write(out, "scaling")?.to_vec();
        let figs = out.join("figures");
        for (what, memory) in [("time", false), ("memory", true)] {
            let fig = self.figure(memory);
            let png = figs.join(format!("scaling_{what}.png"));
            crate::report::figures::save(&fig, &png).map_err(|e| anyhow::anyhow!("drawing {}: {e}", png.display()))?;
            written.push(png);
        }
        let md = format!(
            "# Scaling `{}`\n\nTime (median of {} repeats) and peak heap above the stage's start, against the \
                database size (the {} real segments of `{}`, replicated with perturbed features) and the song \
                length (`{}` looped), on {} threads. Slopes are least-squares fits on log-log axes; a stage \
                flagged grows faster than its algorithm \
                allows.\n\n{}\n![time](figures/scaling_time.png)\n\n![memory](figures/scaling_memory.png)\n\nThe \
                points: [Parquet](scaling.parquet), [CSV](scaling.csv). Music analysis is timed on decoded \
                samples (decoding is linear and apart); synthesis includes the search and the assembly; the \
                synthesis search is Dijkstra up to 20 million edges and the exact layered DP beyond (both give \
                the optimum; the DP is the cheaper, which shows as a drop in that curve); the database-size \
                runs use a {} s song, the dense S_seg table up to {} segments and the top-{} form beyond (as \
                the pipeline does), and a synthesis graph of {} out-edges per node.\n",
            config.scaling.name,
            config.scaling.repeats,
            self.real_segments,
            config.scaling.motion.display(),
            config.scaling.music.display(),
            self.threads,
            self.markdown(),
            config.scaling.song_for_segments_s,
            config.stages.features.dense_limit,
            config.stages.features.sparse_k,
            config.stages.synthesis.graph_k,
        );
        let index = out.join("index.md");
        crate::util::write_atomic(&index, md.as_bytes()).with_context(|| format!("writing {}", index.display()))?;
        written.push(index);
        Ok(written)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slopes_of_power_laws() {
        let lin: Vec<(f64, f64)> = [1.0, 10.0, 100.0].iter().map(|&x| (x, 3.0 * x)).collect();
        assert!((log_log_slope(&lin).unwrap() - 1.0).abs() < 1e-9);
        let quad: Vec<(f64, f64)> = [2.0, 4.0, 8.0, 16.0].iter().map(|&x| (x, 0.5 * x * x)).collect();
        assert!((log_log_slope(&quad).unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(log_log_slope(&[(1.0, 1.0)]), None);
    }
}
