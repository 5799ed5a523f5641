//! Measuring a synthesized dance: beat alignment (against random sequences and the original
//! dances on their own beats), continuity at junctions, foot contact and skating, and feature
//! distributions against the database's own dances.

use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::{
    BeatAlignment, Body, Continuity, DanceMeasures, JointMap, MetricsSettings, body_beat_alignment, clip_features,
    continuity, fid, geometric::BodyScale,
};
use crate::motion::{MotionDatabase, Take};
use crate::music::MusicAnalysis;
use crate::synthesis::{self, Dance, Plan, SynthesisSettings, assemble};

/// Feature-distribution scores with their setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistributionScores {
    pub clip_s: f64,
    pub fps: f64,
    pub reference: String,
    pub upstream_quirks: bool,
    pub kinetic: Option<fid::FeatureScores>,
    pub geometric: Option<fid::FeatureScores>,
    /// The same at equal counts, beside the database's own clips at that count (`choreo
    /// metrics --reference`; None where not computed).
    #[serde(default)]
    pub equal: Option<EqualCounts>,
}

/// FID, KID and Div of a dance and of the database's own clips at one clip count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EqualCounts {
    pub clips: usize,
    pub kinetic: Option<fid::EqualCountScores>,
    pub geometric: Option<fid::EqualCountScores>,
    pub database_kinetic: Option<fid::EqualCountScores>,
    pub database_geometric: Option<fid::EqualCountScores>,
}

/// Everything measured about one synthesized dance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthesisEval {
    pub beat_alignment: BeatAlignment,
    /// The same for random segment sequences (mean over `metrics.random_baselines`): over the
    /// dance's bars with its fixed bars kept for one dance (`choreo synth`); in experiments, once
    /// per track over every bar, unconstrained (the baseline does not depend on the run).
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
    /// EDGE's PFC (x 10000, at `measures.pfc_fps` on `measures.pfc_clip_s` clips).
    pub physical_foot_contact: Option<f64>,
    pub foot_skating_ratio: Option<f64>,
    /// Every measure of the dance (None when the joint map does not fit its skeleton).
    pub measures: Option<DanceMeasures>,
    pub distributions: Option<DistributionScores>,
    /// The angular-velocity jump statistic at every junction (rad/s; see
    /// [`super::junctions`]), in junction order.
    pub junction_jumps: Vec<f64>,
    /// The database's own 99th percentile of that statistic, and what it was measured on.
    pub jump_reference: super::junctions::JumpReference,
    /// Share of the junctions above the database's 99th percentile (NaN without junctions).
    pub junction_jump_share: f64,
}

/// The mean of several alignments (counts averaged too).
pub fn mean_alignment(v: &[BeatAlignment]) -> Option<BeatAlignment> {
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
        motion_beats_bailando: v.iter().map(|b| b.motion_beats_bailando).sum::<usize>() / v.len(),
    })
}

/// The joint map the measures use for a database: its manifest's, else the settings'.
pub fn joint_map<'a>(db: &'a MotionDatabase, settings: &'a MetricsSettings) -> &'a JointMap {
    db.joint_map.as_ref().unwrap_or(&settings.joint_map)
}

/// A take as the measures read it.
pub fn take_body(db: &MotionDatabase, take: &Take, map: &JointMap) -> Result<Body, crate::motion::MotionError> {
    Body::from_channels(
        &db.skeletons[take.skeleton],
        &take.channels,
        take.frames,
        take.frame_time_s,
        take.unit_scale,
        take.up_axis,
        map,
    )
    .map_err(|e| crate::motion::MotionError::File { path: take.path.clone().into(), message: e.to_string() })
}

/// A synthesized dance as the measures read it.
pub fn dance_body(dance: &Dance, map: &JointMap) -> Result<Body, crate::motion::MotionError> {
    Body::from_channels(
        &dance.skeleton,
        &dance.channels,
        dance.frames,
        dance.frame_time_s,
        dance.unit_scale,
        dance.up_axis,
        map,
    )
}

/// What a dance is compared with, computed once per database: the takes' own beat alignment
/// and the clip features of every take (on the joint map's parts, so skeletons mix).
pub struct Reference {
    pub original_alignment: Option<BeatAlignment>,
    pub kinetic: Vec<Vec<f32>>,
    pub geometric: Vec<Vec<f32>>,
    pub takes: usize,
    pub name: String,
    /// Takes the joint map did not fit (left out of the reference), with the reason.
    pub skipped: Vec<String>,
    /// The database's own distribution of the angular-velocity jump (every frame of every take).
    pub jumps: super::junctions::JumpReference,
}

impl Reference {
    pub fn of(db: &MotionDatabase, settings: &MetricsSettings) -> Reference {
        let map = joint_map(db, settings);
        let (mut kinetic, mut geometric, mut aligned, mut skipped) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for t in &db.takes {
            match take_body(db, t, map) {
                Ok(body) => {
                    aligned.push(body_beat_alignment(&body, 0.0, &t.beats_s, settings));
                    let (k, g) = clip_features(&body, &BodyScale::of(&body), settings.clip_s, settings.upstream_quirks);
                    kinetic.extend(k);
                    geometric.extend(g);
                }
                Err(e) => skipped.push(e.to_string()),
            }
        }
        if !skipped.is_empty() {
            tracing::warn!("measures: {} takes left out of the reference: {}", skipped.len(), skipped.join("; "));
        }
        let jumps = super::junctions::JumpReference::of(db, settings.jump_setting());
        Reference {
            original_alignment: mean_alignment(&aligned),
            kinetic,
            geometric,
            takes: db.takes.len() - skipped.len(),
            name: db.name.clone(),
            skipped,
            jumps,
        }
    }

    /// FID and Div of feature clips against this reference.
    pub fn score(
        &self,
        kinetic: &[Vec<f32>],
        geometric: &[Vec<f32>],
        fps: f64,
        settings: &MetricsSettings,
    ) -> Option<DistributionScores> {
        // FID needs a covariance on both sides: at least two clips each.
        if kinetic.len() < 2 || self.kinetic.len() < 2 {
            return None;
        }
        Some(DistributionScores {
            clip_s: settings.clip_s,
            fps,
            reference: format!(
                "{} takes of {} ({} clips of {} s)",
                self.takes,
                self.name,
                self.kinetic.len(),
                settings.clip_s
            ),
            upstream_quirks: settings.upstream_quirks,
            kinetic: fid::score(kinetic, &self.kinetic),
            geometric: if geometric.is_empty() { None } else { fid::score(geometric, &self.geometric) },
            equal: None,
        })
    }

    /// The clips' FID, KID and Div at equal counts with the database's own (see
    /// [`equal_count`]), `settings.subsamples` draws each, seeded.
    pub fn score_equal(
        &self,
        kinetic: &[Vec<f32>],
        geometric: &[Vec<f32>],
        settings: &MetricsSettings,
        seed: u64,
    ) -> EqualCounts {
        let clips = equal_count(&[kinetic.len(), self.kinetic.len()], settings);
        let r = settings.subsamples;
        EqualCounts {
            clips,
            kinetic: fid::score_at(kinetic, &self.kinetic, clips, r, seed),
            geometric: fid::score_at(geometric, &self.geometric, clips, r, seed ^ 1),
            database_kinetic: fid::score_held_out(&self.kinetic, clips, r, seed ^ 2),
            database_geometric: fid::score_held_out(&self.geometric, clips, r, seed ^ 3),
        }
    }
}

/// Where a dance's random baseline comes from.
#[derive(Clone, Copy, Debug)]
pub enum RandomBaseline<'a> {
    /// Assemble `random_baselines` random sequences over the dance's bars, keeping its fixed
    /// bars (one dance alone).
    Assemble,
    /// Computed beforehand, once per track (sweeps: the baseline does not depend on the run).
    Given(Option<&'a BeatAlignment>),
}

/// Measures a synthesized dance.
pub fn evaluate_synthesis(
    db: &MotionDatabase,
    music: &MusicAnalysis,
    plan: &Plan,
    dance: &Dance,
    synth: &SynthesisSettings,
    settings: &MetricsSettings,
) -> SynthesisEval {
    evaluate_synthesis_with(
        db,
        &Reference::of(db, settings),
        music,
        plan,
        dance,
        synth,
        settings,
        RandomBaseline::Assemble,
    )
}

/// [`evaluate_synthesis`] with the database's reference computed beforehand (for sweeps).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_synthesis_with(
    db: &MotionDatabase,
    reference: &Reference,
    music: &MusicAnalysis,
    plan: &Plan,
    dance: &Dance,
    synth: &SynthesisSettings,
    settings: &MetricsSettings,
    random: RandomBaseline,
) -> SynthesisEval {
    let map = joint_map(db, settings);
    let body = dance_body(dance, map).map_err(|e| tracing::warn!("measures: {e}")).ok();
    let measures = body.as_ref().map(|b| {
        let (mut m, k, g) = super::measure_with_clips(b, dance.start_s, &music.beats_s, "music", settings);
        m.distributions = reference.score(&k, &g, 1.0 / dance.frame_time_s, settings);
        m
    });
    let align =
        |d: &Dance, beats: &[f64]| dance_body(d, map).ok().map(|b| body_beat_alignment(&b, d.start_s, beats, settings));
    let empty = BeatAlignment {
        music_to_motion: 0.0,
        motion_to_music: 0.0,
        sigma_s: settings.bas_sigma_s,
        music_beats: 0,
        motion_beats: 0,
        motion_beats_bailando: 0,
    };
    let ba = measures.as_ref().map(DanceMeasures::beat_alignment).unwrap_or_else(|| empty.clone());
    let off = offbeats(&music.beats_s);
    let offbeat_ba = body.as_ref().map(|b| body_beat_alignment(b, dance.start_s, &off, settings)).unwrap_or(empty);
    let random_ba = match random {
        RandomBaseline::Given(b) => b.cloned(),
        RandomBaseline::Assemble => {
            // Random sequences over the same bars (fixed bars kept), assembled the same way.
            let fixed = synthesis::fixed_bars(plan.bars.iter().filter(|b| b.fixed).map(|b| (b.bar, b.segment)));
            synthesis::allowed_segments(db, &fixed, synth.role).ok().and_then(|allowed| {
                let free: Vec<usize> = (0..db.segments.len()).filter(|&s| allowed[s]).collect();
                let slots: Vec<synthesis::Slot> = (0..plan.bars.len())
                    .map(|b| match fixed.get(&crate::ids::BarIndex(b)) {
                        Some(&s) => synthesis::Slot::Fixed(s.index()),
                        None => synthesis::Slot::Free(free.clone()),
                    })
                    .collect();
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(synth.seed ^ 0xBA5);
                let v: Vec<BeatAlignment> = (0..settings.random_baselines)
                    .filter_map(|_| {
                        let seq = synthesis::random_sequence(&slots, synth.forbid_adjacent_repeat, &mut rng);
                        let pl: Vec<assemble::Placement> = seq
                            .iter()
                            .enumerate()
                            .map(|(k, &s)| assemble::Placement {
                                segment: s,
                                bar_beats_s: music.bars[plan.bars[k].bar].beats_s.clone(),
                                mirrored: plan.bars[k].mirrored,
                            })
                            .collect();
                        let d = assemble::assemble(db, &pl, synth.output_fps, synth.blend_window_s).ok()?;
                        align(&d, &music.beats_s)
                    })
                    .collect();
                mean_alignment(&v)
            })
        }
    };
    let window = ((0.5 * synth.blend_window_s / dance.frame_time_s).ceil() as usize).max(1) + 1;
    let (count_beat_f, count_beat_f_offbeat, count_beats) = count_beats_vs_music(dance, music);
    let junction_jumps = super::junctions::dance_junction_jumps(dance, settings.jump_setting());
    SynthesisEval {
        count_beat_f,
        count_beat_f_offbeat,
        count_beats,
        offbeat_beat_alignment: offbeat_ba,
        beat_alignment: ba,
        random_beat_alignment: random_ba,
        original_beat_alignment: reference.original_alignment.clone(),
        continuity: continuity(
            &dance.positions,
            dance.skeleton.num_joints(),
            dance.frame_time_s,
            &dance.junction_frames,
            window,
        ),
        physical_foot_contact: measures.as_ref().map(|m| m.pfc),
        foot_skating_ratio: measures.as_ref().map(|m| m.foot_skating_ratio),
        distributions: measures.as_ref().and_then(|m| m.distributions.clone()),
        measures,
        junction_jump_share: if junction_jumps.is_empty() {
            f64::NAN
        } else {
            junction_jumps.iter().filter(|&&j| j > reference.jumps.p99).count() as f64 / junction_jumps.len() as f64
        },
        junction_jumps,
        jump_reference: reference.jumps.clone(),
    }
}

/// Beats moved half a beat later (the off-beats).
pub fn offbeats(beats: &[f64]) -> Vec<f64> {
    beats.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
}

/// Runs the motion beat detector on a dance, at the music's tempo (the dance is warped onto
/// it, so only the phase is the dance's own), and compares its beats with the music's beats
/// and off-beats: (F on the beats, F on the off-beats, beats found).
pub fn count_beats_vs_music(dance: &Dance, music: &MusicAnalysis) -> (f64, f64, usize) {
    if !(music.tempo_bpm > 0.0) {
        return (0.0, 0.0, 0);
    }
    let dancer = crate::motion::beats::Dancer {
        skeleton: &dance.skeleton,
        positions: &dance.positions,
        frames: dance.frames,
        intensity: &[],
    };
    match crate::motion::beats::detect_at_tempo(&[dancer], dance.frame_time_s, music.tempo_bpm, &Default::default()) {
        Ok(r) => {
            let est: Vec<f64> = r.beats_s.iter().map(|t| t + dance.start_s).collect();
            let end = dance.start_s + dance.frames as f64 * dance.frame_time_s;
            let inside = |v: &[f64]| v.iter().copied().filter(|&t| t >= dance.start_s && t < end).collect::<Vec<_>>();
            let on = inside(&music.beats_s);
            let off = inside(&offbeats(&music.beats_s));
            (
                crate::rhythm::beat_f_measure(&on, &est, 0.07, 0.0),
                crate::rhythm::beat_f_measure(&off, &est, 0.07, 0.0),
                est.len(),
            )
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
    /// The role the dance kept and its role switches ([`synthesis::role`]).
    pub role: &'a str,
    pub role_switches: usize,
    pub assignments: &'a [synthesis::BarAssignment],
    pub eval: &'a SynthesisEval,
    /// A couple dance's couple measures ([`super::couple`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub couple: Option<&'a super::couple::CoupleReport>,
}

impl<'a> SynthJson<'a> {
    pub fn new(plan: &'a Plan, dance: &Dance, eval: &'a SynthesisEval) -> Self {
        SynthJson {
            bars: plan.bars.len(),
            frames: dance.frames,
            frame_time_s: dance.frame_time_s,
            start_s: dance.start_s,
            duration_s: dance.frames as f64 * dance.frame_time_s,
            junctions: plan
                .bars
                .iter()
                .filter_map(|b| b.s_seg.map(|s| JunctionJson { bar: b.bar, segment: b.segment, s_seg: s }))
                .collect(),
            mean_s_seg: plan.mean_s_seg,
            random_mean_s_seg: plan.random_mean_s_seg,
            random_sequences: plan.random_sequences,
            total_cost: plan.total_cost,
            role: &plan.role,
            role_switches: plan.playback.role_switches,
            assignments: &plan.bars,
            eval,
            couple: None,
        }
    }
}

/// The clips per subsample when groups of these clip counts are compared: the setting, or
/// half the smallest group's (so that the smallest group too is drawn in many ways), at least 2.
pub fn equal_count(group_clips: &[usize], settings: &super::MetricsSettings) -> usize {
    let smallest = group_clips.iter().copied().min().unwrap_or(0);
    if settings.equal_clips > 0 { settings.equal_clips.min(smallest) } else { (smallest / 2).max(2) }
}

/// The database's captured couples as bodies: for each pair of partner takes (leader first,
/// [`crate::motion::MotionDatabase::couple_partners`]), both whole takes.
pub fn captured_couples(db: &MotionDatabase, map: &JointMap) -> Result<Vec<(Body, Body)>, crate::motion::MotionError> {
    let partners = db.couple_partners();
    let mut pairs: Vec<(crate::ids::TakeId, crate::ids::TakeId)> = partners
        .iter()
        .enumerate()
        .filter_map(|(s, p)| p.map(|q| (db.segments[s].take, db.segments[q].take)))
        .collect();
    pairs.dedup();
    pairs.into_iter().map(|(a, b)| Ok((take_body(db, &db.takes[a], map)?, take_body(db, &db.takes[b], map)?))).collect()
}

/// The couple report of a couple plan on its music: both partners' dances assembled
/// ([`crate::synthesis::couple_dances`]) and measured, beside a random couple sequence and
/// the captured couples. Also returns the two dances (leader, follower).
pub fn couple_report(
    db: &crate::features::Database,
    music: &crate::music::MusicAnalysis,
    plan: &crate::synthesis::Plan,
    synth: &crate::synthesis::SynthesisSettings,
    settings: &MetricsSettings,
) -> Result<(super::couple::CoupleReport, crate::synthesis::Dance, crate::synthesis::Dance), String> {
    let map = joint_map(db, settings);
    let body = |d: &crate::synthesis::Dance| dance_body(d, map).map_err(|e| e.to_string());
    let captured = super::couple::couple_reference(&captured_couples(db, map).map_err(|e| e.to_string())?);
    let measure = |plan: &crate::synthesis::Plan| {
        let (lead, follow) = crate::synthesis::couple_dances(db, music, plan, synth).map_err(|e| e.to_string())?;
        let m = super::couple::couple_measures(
            &body(&lead)?,
            &body(&follow)?,
            &lead.junction_frames,
            lead.start_s,
            &music.beats_s,
            &captured,
            settings,
        );
        Ok::<_, String>((m, lead, follow))
    };
    let (dance, lead, follow) = measure(plan)?;
    // A random couple sequence over the same bars, fixed bars kept.
    let fixed = crate::synthesis::fixed_bars(plan.bars.iter().filter(|b| b.fixed).map(|b| (b.bar, b.segment)));
    let allowed = crate::synthesis::allowed_segments(db, &fixed, synth.role).map_err(|e| e.to_string())?;
    let free: Vec<usize> = (0..db.segments.len()).filter(|&s| allowed[s]).collect();
    let slots: Vec<crate::synthesis::Slot> = plan
        .bars
        .iter()
        .map(|b| {
            if b.fixed { crate::synthesis::Slot::Fixed(b.segment) } else { crate::synthesis::Slot::Free(free.clone()) }
        })
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(synth.seed ^ 0xC0_0F1E);
    let seq = crate::synthesis::random_sequence(&slots, synth.forbid_adjacent_repeat, &mut rng);
    let mut random_plan = plan.clone();
    for (b, &s) in random_plan.bars.iter_mut().zip(&seq) {
        b.segment = s;
    }
    let (random, _, _) = measure(&random_plan)?;
    Ok((super::couple::CoupleReport { dance, random, captured }, lead, follow))
}
