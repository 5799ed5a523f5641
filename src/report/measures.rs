//! The field's measures over the real data, in three groups: the database's own dances (each
//! take against its own detected beats), a synthesized dance for every track (no bar fixed),
//! and random segment sequences over the same bars (assembled the same way). One row per
//! dance (Parquet, CSV), and a summary (Markdown) with fps, clip length, clip counts, sigma and
//! the quirks setting beside every number.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rand::SeedableRng;

use super::tables::{Col, Table};
use crate::metrics::{self, evaluate, DanceMeasures};
use crate::motion::MotionDatabase;
use crate::music::MusicAnalysis;
use crate::synthesis::{self, assemble};

/// One measured dance.
#[derive(Clone, Debug)]
pub struct Row {
    /// "database", "synthesized" or "random".
    pub group: String,
    /// The take's path, or the track's label (and the random sequence's number).
    pub source: String,
    pub track: String,
    pub measures: DanceMeasures,
}

/// Set-level scores of a group (FID and Div need many clips).
#[derive(Clone, Debug)]
pub struct GroupScores {
    pub group: String,
    pub distributions: Option<evaluate::DistributionScores>,
}

pub struct MeasuresTable {
    pub rows: Vec<Row>,
    pub groups: Vec<GroupScores>,
    pub random_per_track: usize,
    pub skipped: Vec<String>,
}

/// Measures every take, a synthesized dance per track and `random_per_track` random sequences
/// per track. Deterministic for a config and seed; failures of one item are listed, not fatal.
pub fn compute(db: &crate::features::Database, reference: &evaluate::Reference, music: &BTreeMap<PathBuf, (String, MusicAnalysis)>, synth: &synthesis::SynthesisSettings, settings: &metrics::MetricsSettings, random_per_track: usize) -> MeasuresTable {
    let map = evaluate::joint_map(db, settings);
    let mut rows = Vec::new();
    let mut skipped = reference.skipped.clone();
    let mut clips: BTreeMap<&str, (Vec<Vec<f32>>, Vec<Vec<f32>>)> = BTreeMap::new();
    let mut add = |rows: &mut Vec<Row>, group: &'static str, source: String, track: String, body: &metrics::Body, start_s: f64, beats: &[f64], beats_source: &str| {
        let (m, k, g) = metrics::measure_with_clips(body, start_s, beats, beats_source, settings);
        let e = clips.entry(group).or_default();
        e.0.extend(k);
        e.1.extend(g);
        rows.push(Row { group: group.into(), source, track, measures: m });
    };
    for t in &db.takes {
        match evaluate::take_body(db, t, map) {
            Ok(b) => add(&mut rows, "database", t.path.clone(), String::new(), &b, 0.0, &t.beats_s, "motion (the take's own beats)"),
            Err(e) => skipped.push(e),
        }
    }
    for (label, a) in music.values() {
        match synthesis::synthesize(db, a, &BTreeMap::new(), synth).map_err(|e| e.to_string()).and_then(|(_, d)| evaluate::dance_body(&d, map).map(|b| (d, b))) {
            Ok((d, b)) => add(&mut rows, "synthesized", label.clone(), label.clone(), &b, d.start_s, &a.beats_s, "music"),
            Err(e) => skipped.push(format!("synthesis for {label}: {e}")),
        }
        for (k, r) in random_dances(db, map, label, a, synth, random_per_track).into_iter().enumerate() {
            match r {
                Ok((d, b)) => add(&mut rows, "random", format!("{label} #{k}"), label.clone(), &b, d.start_s, &a.beats_s, "music"),
                Err(e) => skipped.push(format!("random sequence {k} for {label}: {e}")),
            }
        }
    }
    let groups = ["database", "synthesized", "random"]
        .iter()
        .filter_map(|&g| {
            let (k, geo) = clips.get(g)?;
            let fps = rows.iter().find(|r| r.group == g).map(|r| r.measures.fps).unwrap_or(f64::NAN);
            Some(GroupScores { group: g.into(), distributions: reference.score(k, geo, fps, settings) })
        })
        .collect();
    MeasuresTable { rows, groups, random_per_track, skipped }
}

/// `n` random segment sequences over every bar of a track (no segment repeated on adjacent
/// bars when the synthesis forbids it), assembled like a synthesized dance; seeded by the
/// synthesis seed and the track's label.
pub fn random_dances(db: &MotionDatabase, map: &metrics::JointMap, label: &str, music: &MusicAnalysis, synth: &synthesis::SynthesisSettings, n: usize) -> Vec<Result<(synthesis::Dance, metrics::Body), String>> {
    let allowed = match synthesis::allowed_segments(db, &BTreeMap::new()) {
        Ok(a) => a,
        Err(e) => return vec![Err(e.to_string())],
    };
    let free: Vec<usize> = (0..db.segments.len()).filter(|&s| allowed[s]).collect();
    let slots: Vec<synthesis::Slot> = music.bars.iter().map(|_| synthesis::Slot::Free(free.clone())).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(synth.seed ^ fnv1a(label));
    (0..n)
        .map(|_| {
            let seq = synthesis::random_sequence(&slots, synth.forbid_adjacent_repeat, &mut rng);
            let pl: Vec<assemble::Placement> = seq.iter().enumerate().map(|(i, &s)| assemble::Placement { segment: s, bar_beats_s: music.bars[i].beats_s.clone() }).collect();
            let d = assemble::assemble(db, &pl, synth.output_fps, synth.blend_window_s).map_err(|e| e.to_string())?;
            let b = evaluate::dance_body(&d, map)?;
            Ok((d, b))
        })
        .collect()
}

/// The mean Beat Align Scores of a track's random dances (the runs' random baseline).
pub fn random_alignment(db: &MotionDatabase, label: &str, music: &MusicAnalysis, synth: &synthesis::SynthesisSettings, settings: &metrics::MetricsSettings) -> Option<metrics::BeatAlignment> {
    let map = evaluate::joint_map(db, settings);
    let v: Vec<metrics::BeatAlignment> = random_dances(db, map, label, music, synth, settings.random_baselines)
        .into_iter()
        .filter_map(Result::ok)
        .map(|(d, b)| metrics::body_beat_alignment(&b, d.start_s, &music.beats_s, settings))
        .collect();
    evaluate::mean_alignment(&v)
}

/// A stable 64-bit hash of a label (a per-track seed that does not depend on the track order).
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

fn mean_sd(v: &[f64]) -> String {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return "–".into();
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let sd = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt() } else { 0.0 };
    format!("{m:.3} ± {sd:.3}")
}

impl MeasuresTable {
    /// One row per dance.
    pub fn table(&self) -> Table {
        let r = &self.rows;
        let f = |g: fn(&DanceMeasures) -> f64| Col::F64(r.iter().map(|x| g(&x.measures)).collect());
        let u = |g: fn(&DanceMeasures) -> usize| Col::U32(r.iter().map(|x| g(&x.measures) as u32).collect());
        Table::new()
            .col("group", Col::Str(r.iter().map(|x| x.group.clone()).collect()))
            .col("source", Col::Str(r.iter().map(|x| x.source.clone()).collect()))
            .col("track", Col::Str(r.iter().map(|x| x.track.clone()).collect()))
            .col("beats_source", Col::Str(r.iter().map(|x| x.measures.beats_source.clone()).collect()))
            .col("fps", f(|m| m.fps))
            .col("clip_s", f(|m| m.clip_s))
            .col("bas_motion_to_music", f(|m| m.bas_motion_to_music))
            .col("bas_music_to_motion", f(|m| m.bas_music_to_motion))
            .col("bas_sigma_s", f(|m| m.bas_sigma_s))
            .col("music_beats", u(|m| m.music_beats))
            .col("motion_beats_fact", u(|m| m.motion_beats_fact))
            .col("motion_beats_bailando", u(|m| m.motion_beats_bailando))
            .col("pfc", f(|m| m.pfc))
            .col("pfc_fps", f(|m| m.pfc_fps))
            .col("pfc_clip_s", f(|m| m.pfc_clip_s))
            .col("pfc_clips", u(|m| m.pfc_clips))
            .col("foot_skating_ratio", f(|m| m.foot_skating_ratio))
            .col("feature_clips", u(|m| m.feature_clips))
            .col("kinetic", Col::ListF64(r.iter().map(|x| x.measures.kinetic.iter().map(|&v| v as f64).collect()).collect()))
            .col("geometric", Col::ListF64(r.iter().map(|x| x.measures.geometric.iter().map(|&v| v as f64).collect()).collect()))
            .col("upstream_quirks", Col::Bool(r.iter().map(|x| x.measures.upstream_quirks).collect()))
    }

    /// The summary: mean ± sd per group (and per track), with what each was measured on.
    pub fn markdown(&self, settings: &metrics::MetricsSettings) -> String {
        let mut md = String::new();
        md.push_str("| group | dances | fps | clip (s) | BAS motion→music (FACT) | BAS music→motion (Bailando) | PFC ×10⁴ | PFC clips | foot skating |\n|---|---|---|---|---|---|---|---|---|\n");
        // Each group's row, then (for more than one track) one row per track.
        let mut keys: Vec<(String, String)> = Vec::new();
        for g in ["database", "synthesized", "random"] {
            let mut tracks: Vec<String> = self.rows.iter().filter(|r| r.group == g && !r.track.is_empty()).map(|r| r.track.clone()).collect();
            tracks.dedup();
            if self.rows.iter().any(|r| r.group == g) {
                keys.push((g.to_string(), String::new()));
            }
            if tracks.len() > 1 {
                keys.extend(tracks.into_iter().map(|t| (g.to_string(), t)));
            }
        }
        for (g, t) in &keys {
            let rows: Vec<&Row> = self.rows.iter().filter(|r| &r.group == g && (t.is_empty() || &r.track == t)).collect();
            let pick = |f: fn(&DanceMeasures) -> f64| rows.iter().map(|r| f(&r.measures)).collect::<Vec<f64>>();
            let name = if t.is_empty() { format!("**{g}**") } else { format!("{g}: {t}") };
            md.push_str(&format!(
                "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                rows.len(),
                mean_sd(&pick(|m| m.fps)).split(' ').next().unwrap_or(""),
                mean_sd(&pick(|m| m.clip_s)),
                mean_sd(&pick(|m| m.bas_motion_to_music)),
                mean_sd(&pick(|m| m.bas_music_to_motion)),
                mean_sd(&pick(|m| m.pfc)),
                rows.iter().map(|r| r.measures.pfc_clips).sum::<usize>(),
                mean_sd(&pick(|m| m.foot_skating_ratio)),
            ));
        }
        md.push_str("\n| group | FID_k | FID_g | Div_k | Div_g | clips | reference |\n|---|---|---|---|---|---|---|\n");
        for g in &self.groups {
            let Some(d) = &g.distributions else { continue };
            let fid = |s: &Option<crate::metrics::fid::FeatureScores>| s.as_ref().map(|x| format!("{:.3}", x.fid)).unwrap_or_else(|| "–".into());
            let div = |s: &Option<crate::metrics::fid::FeatureScores>| s.as_ref().map(|x| format!("{:.3} (ref {:.3})", x.div, x.div_reference)).unwrap_or_else(|| "–".into());
            let clips = d.kinetic.as_ref().map(|k| k.clips).unwrap_or(0);
            let (fk, fg) = if g.group == "database" { ("0 (the reference itself)".to_string(), "0 (the reference itself)".to_string()) } else { (fid(&d.kinetic), fid(&d.geometric)) };
            md.push_str(&format!("| {} | {fk} | {fg} | {} | {} | {clips} | {} |\n", g.group, div(&d.kinetic), div(&d.geometric), d.reference));
        }
        md.push_str(&format!(
            "\nBAS: sigma {} s; FACT's motion beats are minima over ±{:.3} s of the summed speed of the joint map's 19 parts, Bailando's the local minima of their mean speed smoothed over {:.3} s. \
             The database's takes are scored against their own detected beats, the other dances against the music's. PFC: EDGE's score ×10⁴ at {} fps on {} s clips. \
             Foot skating: contact when the ankle is within {} m and the toe within {} m of the ground, sliding above {} m/s. \
             FID/Div: {} s clips, kinetic (57) and geometric (32) features z-scored by the reference's statistics. Upstream quirks {}. \
             Random: {} sequences per track over every bar, assembled like the synthesized dance.\n",
            settings.bas_sigma_s,
            settings.fact_extrema_order_s,
            settings.bailando_smoothing_s,
            settings.pfc_fps,
            settings.pfc_clip_s,
            settings.skating.ankle_height_m,
            settings.skating.toe_height_m,
            settings.skating.slide_speed_m_s,
            settings.clip_s,
            if settings.upstream_quirks { "ON (public-code bugs reproduced)" } else { "off" },
            self.random_per_track,
        ));
        for s in &self.skipped {
            md.push_str(&format!("\n- skipped: {s}"));
        }
        md
    }

    /// Writes `measures.parquet`, `measures.csv` and `measures.md` into `dir`, atomically.
    pub fn write(&self, dir: &Path, settings: &metrics::MetricsSettings) -> Result<()> {
        self.table().write(dir, "measures")?;
        let p = dir.join("measures.md");
        crate::util::write_atomic(&p, self.markdown(settings).as_bytes()).with_context(|| format!("writing {}", p.display()))
    }
}
