//! The field's measures over a set of dances, in three groups: the database's own dances (each
//! take against its own detected beats), a synthesized dance for every track (no bar fixed),
//! and random segment sequences over the same bars (assembled the same way). One row per dance
//! and the set-level scores of each group; `report::measures` writes them as tables.

use std::collections::BTreeMap;
use std::path::PathBuf;

use rand::SeedableRng;

use crate::util::fnv1a;

use super::{DanceMeasures, evaluate};
use crate::features::Database;
use crate::metrics;
use crate::motion::MotionDatabase;
use crate::music::MusicAnalysis;
use crate::synthesis::{self, assemble};

/// Why one dance of a group could not be measured.
#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    #[error(transparent)]
    Synthesis(#[from] synthesis::SynthesisError),
    #[error(transparent)]
    Body(#[from] crate::motion::MotionError),
}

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
    /// FID, KID and Div at the count every group shares ([`MeasuresTable::equal_clips`]).
    pub kinetic_equal: Option<metrics::fid::EqualCountScores>,
    pub geometric_equal: Option<metrics::fid::EqualCountScores>,
}

pub struct MeasuresTable {
    pub rows: Vec<Row>,
    /// Per track, a couple dance (`role = "couple"`, no bar fixed) beside a random couple
    /// sequence and the captured couples ([`super::couple::CoupleReport`]); empty where the
    /// database has no couple segments.
    pub couples: Vec<(String, super::couple::CoupleReport)>,
    pub groups: Vec<GroupScores>,
    pub random_per_track: usize,
    pub skipped: Vec<String>,
    /// Clips per subsample at equal counts (see [`evaluate::equal_count`]).
    pub equal_clips: usize,
}

/// Measures every take, a synthesized dance per track and `random_per_track` random sequences
/// per track. Deterministic for a config and seed; failures of one item are listed, not fatal.
pub fn compute(
    db: &Database,
    reference: &evaluate::Reference,
    music: &BTreeMap<PathBuf, (String, MusicAnalysis)>,
    synth: &synthesis::SynthesisSettings,
    settings: &metrics::MetricsSettings,
    random_per_track: usize,
) -> MeasuresTable {
    let map = evaluate::joint_map(db, settings);
    let mut rows = Vec::new();
    let mut skipped = reference.skipped.clone();
    let mut clips: BTreeMap<&str, (Vec<Vec<f32>>, Vec<Vec<f32>>)> = BTreeMap::new();
    let mut add = |rows: &mut Vec<Row>,
                   group: &'static str,
                   source: String,
                   track: String,
                   body: &metrics::Body,
                   start_s: f64,
                   beats: &[f64],
                   beats_source: &str| {
        let (m, k, g) = metrics::measure_with_clips(body, start_s, beats, beats_source, settings);
        let e = clips.entry(group).or_default();
        e.0.extend(k);
        e.1.extend(g);
        rows.push(Row { group: group.into(), source, track, measures: m });
    };
    for t in &db.takes {
        match evaluate::take_body(db, t, map) {
            Ok(b) => add(
                &mut rows,
                "database",
                t.path.clone(),
                String::new(),
                &b,
                0.0,
                &t.beats_s,
                "motion (the take's own beats)",
            ),
            Err(e) => skipped.push(e.to_string()),
        }
    }
    for (label, a) in music.values() {
        match synthesis::synthesize(db, a, &BTreeMap::new(), synth)
            .map_err(MeasureError::from)
            .and_then(|(_, d)| Ok(evaluate::dance_body(&d, map).map(|b| (d, b))?))
        {
            Ok((d, b)) => {
                add(&mut rows, "synthesized", label.clone(), label.clone(), &b, d.start_s, &a.beats_s, "music")
            }
            Err(e) => skipped.push(format!("synthesis for {label}: {e}")),
        }
        for (k, r) in random_dances(db, map, label, a, synth, random_per_track).into_iter().enumerate() {
            match r {
                Ok((d, b)) => {
                    add(&mut rows, "random", format!("{label} #{k}"), label.clone(), &b, d.start_s, &a.beats_s, "music")
                }
                Err(e) => skipped.push(format!("random sequence {k} for {label}: {e}")),
            }
        }
    }
    // The couple measures, where the database has couples: each track's couple dance.
    let mut couples = Vec::new();
    if db.couple_partners().iter().any(|p| p.is_some()) {
        let couple = synthesis::SynthesisSettings { role: synthesis::role::RoleSetting::Couple, ..synth.clone() };
        for (label, a) in music.values() {
            let report = synthesis::plan(db, a, &BTreeMap::new(), &couple)
                .map_err(|e| e.to_string())
                .and_then(|plan| evaluate::couple_report(db, a, &plan, &couple, settings));
            match report {
                Ok((r, _, _)) => couples.push((label.clone(), r)),
                Err(e) => skipped.push(format!("couple dance for {label}: {e}")),
            }
        }
    }
    let counts: Vec<usize> = clips.values().map(|c| c.0.len()).collect();
    let equal_clips = evaluate::equal_count(&counts, settings);
    let groups = ["database", "synthesized", "random"]
        .iter()
        .filter_map(|&g| {
            let (k, geo) = clips.get(g)?;
            let fps = rows.iter().find(|r| r.group == g).map(|r| r.measures.fps).unwrap_or(f64::NAN);
            let seed = synth.seed ^ fnv1a(g);
            Some(GroupScores {
                group: g.into(),
                distributions: reference.score(k, geo, fps, settings),
                // The database against its own held-out clips: no clip compared with itself.
                kinetic_equal: if g == "database" {
                    metrics::fid::score_held_out(&reference.kinetic, equal_clips, settings.subsamples, seed)
                } else {
                    metrics::fid::score_at(k, &reference.kinetic, equal_clips, settings.subsamples, seed)
                },
                geometric_equal: if g == "database" {
                    metrics::fid::score_held_out(&reference.geometric, equal_clips, settings.subsamples, seed ^ 1)
                } else {
                    metrics::fid::score_at(geo, &reference.geometric, equal_clips, settings.subsamples, seed ^ 1)
                },
            })
        })
        .collect();
    MeasuresTable { rows, couples, groups, random_per_track, skipped, equal_clips }
}

/// `n` random segment sequences over every bar of a track (no segment repeated on adjacent
/// bars when the synthesis forbids it), assembled like a synthesized dance; seeded by the
/// synthesis seed and the track's label.
pub fn random_dances(
    db: &MotionDatabase,
    map: &metrics::JointMap,
    label: &str,
    music: &MusicAnalysis,
    synth: &synthesis::SynthesisSettings,
    n: usize,
) -> Vec<Result<(synthesis::Dance, metrics::Body), MeasureError>> {
    let allowed = match synthesis::allowed_segments(db, &BTreeMap::new(), synth.role) {
        Ok(a) => a,
        Err(e) => return vec![Err(e.into())],
    };
    let free: Vec<usize> = (0..db.segments.len()).filter(|&s| allowed[s]).collect();
    let slots: Vec<synthesis::Slot> = music.bars.iter().map(|_| synthesis::Slot::Free(free.clone())).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(synth.seed ^ fnv1a(label));
    (0..n)
        .map(|_| {
            let seq = synthesis::random_sequence(&slots, synth.forbid_adjacent_repeat, &mut rng);
            let pl: Vec<assemble::Placement> = seq
                .iter()
                .enumerate()
                .map(|(i, &s)| assemble::Placement {
                    segment: s,
                    bar_beats_s: music.bars[i].beats_s.clone(),
                    mirrored: false,
                })
                .collect();
            let d = assemble::assemble(db, &pl, synth.output_fps, synth.blend_window_s)?;
            let b = evaluate::dance_body(&d, map)?;
            Ok((d, b))
        })
        .collect()
}

/// The mean Beat Align Scores of a track's random dances (the runs' random baseline).
pub fn random_alignment(
    db: &MotionDatabase,
    label: &str,
    music: &MusicAnalysis,
    synth: &synthesis::SynthesisSettings,
    settings: &metrics::MetricsSettings,
) -> Option<metrics::BeatAlignment> {
    let map = evaluate::joint_map(db, settings);
    let v: Vec<metrics::BeatAlignment> = random_dances(db, map, label, music, synth, settings.random_baselines)
        .into_iter()
        .filter_map(Result::ok)
        .map(|(d, b)| metrics::body_beat_alignment(&b, d.start_s, &music.beats_s, settings))
        .collect();
    evaluate::mean_alignment(&v)
}
