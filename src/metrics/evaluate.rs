//! Measuring a synthesized dance: beat alignment (against random sequences and the original
//! dances on their own beats), continuity at junctions, foot contact and skating, and feature
//! distributions against the database's own dances.

use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::{beat_alignment, continuity, fid, foot_skating_ratio, physical_foot_contact, BeatAlignment, BodyRoles, Continuity, MetricsSettings};
use crate::features::kinetic::kinetic_features;
use crate::motion::MotionDatabase;
use crate::music::MusicAnalysis;
use crate::synthesis::{self, assemble, Dance, Plan, SynthesisSettings};

/// Feature-distribution scores with their setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistributionScores {
    pub clip_s: f64,
    pub fps: f64,
    pub reference: String,
    pub kinetic: Option<fid::FeatureScores>,
    pub geometric: Option<fid::FeatureScores>,
}

/// Everything measured about one synthesized dance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthesisEval {
    pub beat_alignment: BeatAlignment,
    /// The same for random sequences over the same bars (mean over a few).
    pub random_beat_alignment: Option<BeatAlignment>,
    /// The database's takes against their own beats (mean over takes).
    pub original_beat_alignment: Option<BeatAlignment>,
    /// The dance's counts found again by the motion beat detector (in a one-octave band around
    /// the music's tempo), against the music's beats: F-measure with a 70 ms window.
    pub count_beat_f: f64,
    /// The same against the music's off-beats (each beat moved half a beat later): what a dance
    /// that ignores the beat would score.
    pub count_beat_f_offbeat: f64,
    pub count_beats: usize,
    /// Beat Align Score against the off-beats (the same control).
    pub offbeat_beat_alignment: BeatAlignment,
    pub continuity: Continuity,
    pub physical_foot_contact: Option<f64>,
    pub foot_skating_ratio: Option<f64>,
    pub distributions: Option<DistributionScores>,
}

fn mean_alignment(v: &[BeatAlignment]) -> Option<BeatAlignment> {
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    Some(BeatAlignment {
        music_to_motion: v.iter().map(|b| b.music_to_motion).sum::<f64>() / n,
        motion_to_music: v.iter().map(|b| b.motion_to_music).sum::<f64>() / n,
        sigma_s: v[0].sigma_s,
        music_beats: v.iter().map(|b| b.music_beats).sum::<usize>() / v.len(),
        motion_beats: v.iter().map(|b| b.motion_beats).sum::<usize>() / v.len(),
    })
}

/// Beat alignment of every take against its own beats, averaged.
pub fn original_alignment(db: &MotionDatabase, settings: &MetricsSettings) -> Option<BeatAlignment> {
    let v: Vec<BeatAlignment> = db.takes.iter().map(|t| beat_alignment(&t.positions, t.joints(), t.frame_time_s, 0.0, &t.beats_s, settings)).collect();
    mean_alignment(&v)
}

/// Features of clips of `clip_s` seconds cut from a motion (non-overlapping).
pub fn clip_features(positions: &[glam::Vec3], joints: usize, frame_time_s: f64, clip_s: f64, roles: &BodyRoles) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let frames = positions.len() / joints.max(1);
    let len = ((clip_s / frame_time_s).round() as usize).max(3);
    let mut kin = Vec::new();
    let mut geo = Vec::new();
    let mut start = 0;
    while start + len <= frames {
        let clip = &positions[start * joints..(start + len) * joints];
        kin.push(kinetic_features(clip, joints, frame_time_s));
        if let Some(g) = super::body::geometric_features(clip, joints, frame_time_s, roles) {
            geo.push(g);
        }
        start += len;
    }
    (kin, geo)
}

/// What a dance is compared with, computed once per database: the takes' own beat alignment
/// and the clip features of the takes of each skeleton.
pub struct Reference {
    pub original_alignment: Option<BeatAlignment>,
    /// Per skeleton: kinetic and geometric features of the takes' clips.
    pub clips: Vec<(Vec<Vec<f32>>, Vec<Vec<f32>>)>,
    pub takes: usize,
    pub name: String,
}

impl Reference {
    pub fn of(db: &MotionDatabase, settings: &MetricsSettings) -> Reference {
        let clips = (0..db.skeletons.len())
            .map(|k| {
                let roles = BodyRoles::find(&db.skeletons[k], &settings.roles);
                let mut rk = Vec::new();
                let mut rg = Vec::new();
                for t in db.takes.iter().filter(|t| t.skeleton == k) {
                    let (kf, gf) = clip_features(&t.positions, t.joints(), t.frame_time_s, settings.clip_s, &roles);
                    rk.extend(kf);
                    rg.extend(gf);
                }
                (rk, rg)
            })
            .collect();
        Reference { original_alignment: original_alignment(db, settings), clips, takes: db.takes.len(), name: db.name.clone() }
    }
}

/// FID and Div of a dance's clips against the reference clips of its skeleton.
pub fn distributions(db: &MotionDatabase, reference: &Reference, dance: &Dance, settings: &MetricsSettings) -> Option<DistributionScores> {
    let skel = db.skeletons.iter().position(|s| *s == dance.skeleton)?;
    let roles = BodyRoles::find(&dance.skeleton, &settings.roles);
    let joints = dance.skeleton.num_joints();
    let (kin, geo) = clip_features(&dance.positions, joints, dance.frame_time_s, settings.clip_s, &roles);
    let (rk, rg) = &reference.clips[skel];
    if kin.is_empty() || rk.len() < 2 {
        return None;
    }
    Some(DistributionScores {
        clip_s: settings.clip_s,
        fps: 1.0 / dance.frame_time_s,
        reference: format!("{} takes of {} ({} clips)", reference.takes, reference.name, rk.len()),
        kinetic: fid::score(&kin, rk),
        geometric: if geo.is_empty() { None } else { fid::score(&geo, rg) },
    })
}

/// Measures a synthesized dance.
pub fn evaluate_synthesis(db: &MotionDatabase, music: &MusicAnalysis, plan: &Plan, dance: &Dance, synth: &SynthesisSettings, settings: &MetricsSettings) -> SynthesisEval {
    evaluate_synthesis_with(db, &Reference::of(db, settings), music, plan, dance, synth, settings)
}

/// [`evaluate_synthesis`] with the database's reference computed beforehand (for sweeps).
pub fn evaluate_synthesis_with(db: &MotionDatabase, reference: &Reference, music: &MusicAnalysis, plan: &Plan, dance: &Dance, synth: &SynthesisSettings, settings: &MetricsSettings) -> SynthesisEval {
    let joints = dance.skeleton.num_joints();
    let ba = beat_alignment(&dance.positions, joints, dance.frame_time_s, dance.start_s, &music.beats_s, settings);
    // Random sequences over the same bars, assembled the same way.
    let fixed: std::collections::BTreeMap<usize, usize> = plan.bars.iter().filter(|b| b.fixed).map(|b| (b.bar, b.segment)).collect();
    let random_ba = synthesis::allowed_segments(db, &fixed).ok().and_then(|allowed| {
        let free: Vec<usize> = (0..db.segments.len()).filter(|&s| allowed[s]).collect();
        let slots: Vec<synthesis::Slot> = (0..plan.bars.len()).map(|b| match fixed.get(&b) { Some(&s) => synthesis::Slot::Fixed(s), None => synthesis::Slot::Free(free.clone()) }).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(synth.seed ^ 0xBA5);
        let v: Vec<BeatAlignment> = (0..3)
            .filter_map(|_| {
                let seq = synthesis::random_sequence(&slots, synth.forbid_adjacent_repeat, &mut rng);
                let pl: Vec<assemble::Placement> = seq.iter().enumerate().map(|(k, &s)| assemble::Placement { segment: s, bar_beats_s: music.bars[plan.bars[k].bar].beats_s.clone() }).collect();
                let d = assemble::assemble(db, &pl, synth.output_fps, synth.blend_window_s).ok()?;
                Some(beat_alignment(&d.positions, joints, d.frame_time_s, d.start_s, &music.beats_s, settings))
            })
            .collect();
        mean_alignment(&v)
    });
    let roles = BodyRoles::find(&dance.skeleton, &settings.roles);
    let window = ((0.5 * synth.blend_window_s / dance.frame_time_s).ceil() as usize).max(1) + 1;
    let (count_beat_f, count_beat_f_offbeat, count_beats) = count_beats_vs_music(dance, music);
    let off = offbeats(&music.beats_s);
    SynthesisEval {
        count_beat_f,
        count_beat_f_offbeat,
        count_beats,
        offbeat_beat_alignment: beat_alignment(&dance.positions, joints, dance.frame_time_s, dance.start_s, &off, settings),
        beat_alignment: ba,
        random_beat_alignment: random_ba,
        original_beat_alignment: reference.original_alignment.clone(),
        continuity: continuity(&dance.positions, joints, dance.frame_time_s, &dance.junction_frames, window),
        physical_foot_contact: physical_foot_contact(&dance.positions, joints, dance.frame_time_s, &roles),
        foot_skating_ratio: foot_skating_ratio(&dance.positions, joints, dance.frame_time_s, &roles, settings),
        distributions: distributions(db, reference, dance, settings),
    }
}

/// Beats moved half a beat later (the off-beats).
pub fn offbeats(beats: &[f64]) -> Vec<f64> {
    beats.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
}

/// Runs the motion beat detector on a dance and compares its beats with the music's beats and
/// off-beats: (F on the beats, F on the off-beats, beats found).
pub fn count_beats_vs_music(dance: &Dance, music: &MusicAnalysis) -> (f64, f64, usize) {
    if !(music.tempo_bpm > 0.0) {
        return (0.0, 0.0, 0);
    }
    let band = [music.tempo_bpm / std::f64::consts::SQRT_2, music.tempo_bpm * std::f64::consts::SQRT_2];
    let dancer = crate::motion::beats::Dancer { skeleton: &dance.skeleton, positions: &dance.positions, frames: dance.frames, intensity: &[] };
    match crate::motion::beats::detect(&[dancer], dance.frame_time_s, band, &Default::default()) {
        Ok(r) => {
            let est: Vec<f64> = r.beats_s.iter().map(|t| t + dance.start_s).collect();
            let end = dance.start_s + dance.frames as f64 * dance.frame_time_s;
            let inside = |v: &[f64]| v.iter().copied().filter(|&t| t >= dance.start_s && t < end).collect::<Vec<_>>();
            let on = inside(&music.beats_s);
            let off = inside(&offbeats(&music.beats_s));
            (crate::rhythm::beat_f_measure(&on, &est, 0.07, 0.0), crate::rhythm::beat_f_measure(&off, &est, 0.07, 0.0), est.len())
        }
        Err(_) => (0.0, 0.0, 0),
    }
}

/// One junction as `synth --json` reports it.
#[derive(Clone, Debug, Serialize)]
pub struct JunctionJson {
    pub bar: usize,
    pub segment: usize,
    pub s_seg: f64,
}

/// The `choreo synth --json` document.
#[derive(Clone, Debug, Serialize)]
pub struct SynthJson<'a> {
    pub bars: usize,
    pub frames: usize,
    pub frame_time_s: f64,
    pub start_s: f64,
    pub duration_s: f64,
    pub junctions: Vec<JunctionJson>,
    pub mean_s_seg: f64,
    pub random_mean_s_seg: f64,
    pub random_sequences: usize,
    pub total_cost: f64,
    pub assignments: &'a [synthesis::BarAssignment],
    pub eval: &'a SynthesisEval,
}

impl<'a> SynthJson<'a> {
    pub fn new(plan: &'a Plan, dance: &Dance, eval: &'a SynthesisEval) -> Self {
        SynthJson {
            bars: plan.bars.len(),
            frames: dance.frames,
            frame_time_s: dance.frame_time_s,
            start_s: dance.start_s,
            duration_s: dance.frames as f64 * dance.frame_time_s,
            junctions: plan.bars.iter().filter_map(|b| b.s_seg.map(|s| JunctionJson { bar: b.bar, segment: b.segment, s_seg: s })).collect(),
            mean_s_seg: plan.mean_s_seg,
            random_mean_s_seg: plan.random_mean_s_seg,
            random_sequences: plan.random_sequences,
            total_cost: plan.total_cost,
            assignments: &plan.bars,
            eval,
        }
    }
}
