//! From a segment per bar to a continuous dance (METHOD.md section 5):
//!
//! 1. Time warping: each segment's 5 source beat times map piecewise-linearly onto its bar's 5
//!    music beat times; output frames are sampled at the output rate, joint rotations by
//!    quaternion slerp between source frames, translations linearly.
//! 2. Root placement: each segment is moved and turned about the vertical so that its root
//!    starts where, and facing where, the previous segment's root is at the junction.
//! 3. Joining: around each junction, over a window (default 0.2 s), the outgoing segment (played
//!    on past its end) and the incoming one (started before its beginning) are cross-blended
//!    with the cubic Hermite weight `3u^2 - 2u^3`, which is C1: root translation linearly, joint
//!    rotations in the tangent (log) space of the junction pose.

use std::borrow::Cow;

use glam::{DQuat, DVec3, Vec3};

use crate::features::body::facing_yaw_of;
use crate::ids::TakeId;
use crate::motion::MotionDatabase;
use crate::motion::skeleton::{Pose, Skeleton};

/// A segment placed on a bar of music.
#[derive(Clone, Debug)]
pub struct Placement {
    pub segment: usize,
    /// The bar's beat times in music time, seconds (5 for 4 counts).
    pub bar_beats_s: Vec<f64>,
    /// Danced mirrored left-right ([`crate::motion::mirror`]).
    pub mirrored: bool,
}

/// A synthesized dance, in the source skeleton's units and channel layout.
#[derive(Clone, Debug)]
pub struct Dance {
    pub skeleton: Skeleton,
    pub frame_time_s: f64,
    /// Music time of frame 0, seconds.
    pub start_s: f64,
    pub frames: usize,
    /// `frames * num_channels`.
    pub channels: Vec<f32>,
    /// World joint positions (metres, Y up), `frames * joints`.
    pub positions: Vec<Vec3>,
    /// Output frame index of each junction (the first frame of bars 2..K).
    pub junction_frames: Vec<usize>,
    /// Output frame of each bar start.
    pub bar_frames: Vec<usize>,
    pub unit_scale: f64,
    pub up_axis: crate::motion::skeleton::UpAxis,
    /// How it is drawn (the database's joint map and hidden joints).
    pub figure: crate::motion::Figure,
}

/// Piecewise-linear map from music time to source time given matching beat lists; linear
/// extrapolation with the first and last pieces outside the span.
pub fn warp_time(music_beats: &[f64], source_beats: &[f64], t: f64) -> f64 {
    let n = music_beats.len().min(source_beats.len());
    if n < 2 {
        return source_beats.first().copied().unwrap_or(0.0) + (t - music_beats.first().copied().unwrap_or(0.0));
    }
    let piece =
        if t < music_beats[0] { 0 } else { (music_beats[..n].partition_point(|&b| b <= t)).clamp(1, n - 1) - 1 };
    let (m0, m1) = (music_beats[piece], music_beats[piece + 1]);
    let (s0, s1) = (source_beats[piece], source_beats[piece + 1]);
    let rate = if m1 > m0 { (s1 - s0) / (m1 - m0) } else { 1.0 };
    s0 + (t - m0) * rate
}

/// Samples a take's local pose at a source time (seconds from its first kept frame), clamped
/// to the take: slerp for rotations, linear for translations.
pub fn sample_pose(db: &MotionDatabase, take: TakeId, t_s: f64) -> Pose {
    sample_pose_with(db, take, t_s, &mut |f| {
        let t = &db.takes[take];
        let skel = &db.skeletons[t.skeleton];
        Cow::Owned(skel.pose_from_channels(t.frame_channels(f, skel.num_channels)))
    })
}

/// [`sample_pose`] with the source frames' poses from `frame` (a cache, in [`assemble`]).
/// Source frames come borrowed where they are held decoded, so that sampling copies nothing.
fn sample_pose_with<'a>(
    db: &MotionDatabase,
    take: TakeId,
    t_s: f64,
    frame: &mut dyn FnMut(usize) -> Cow<'a, Pose>,
) -> Pose {
    let t = &db.takes[take];
    let f = (t_s / t.frame_time_s).clamp(0.0, (t.frames - 1) as f64);
    let f0 = f.floor() as usize;
    let f1 = (f0 + 1).min(t.frames - 1);
    let u = f - f0 as f64;
    let a = frame(f0);
    if f1 == f0 || u < 1e-9 {
        return a.into_owned();
    }
    let b = frame(f1);
    Pose {
        translations: a.translations.iter().zip(&b.translations).map(|(x, y)| x.lerp(*y, u)).collect(),
        rotations: a.rotations.iter().zip(&b.rotations).map(|(x, y)| x.slerp(*y, u)).collect(),
    }
}

/// A rigid motion about the vertical applied to a root (in the file's axes).
#[derive(Clone, Copy, Debug)]
struct Align {
    /// World (Y-up) yaw applied, radians.
    yaw: f64,
    /// World translation applied after the yaw (horizontal only).
    shift: DVec3,
    /// File -> world rotation (the up-axis change).
    base: DQuat,
}

impl Align {
    fn apply(&self, pose: &mut Pose) {
        let r = DQuat::from_rotation_y(self.yaw);
        let world_t = self.base * pose.translations[0];
        let world_r = self.base * pose.rotations[0];
        let t = r * world_t + self.shift;
        let q = r * world_r;
        pose.translations[0] = self.base.inverse() * t;
        pose.rotations[0] = (self.base.inverse() * q).normalize();
    }
}

fn root_world(base: DQuat, pose: &Pose) -> (DVec3, f64) {
    (base * pose.translations[0], facing_yaw_of(base * pose.rotations[0]))
}

/// Smoothstep, the cubic Hermite weight `3u^2 - 2u^3` (C1, zero slope at both ends).
pub fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

use crate::motion::skeleton::rotation_vector as log_q;

fn exp_q(v: DVec3) -> DQuat {
    let a = v.length();
    if a < 1e-12 {
        return DQuat::from_xyzw(v.x * 0.5, v.y * 0.5, v.z * 0.5, 1.0).normalize();
    }
    DQuat::from_axis_angle(v / a, a)
}

/// Blends two poses with weight `w` of `b`: translations linearly, rotations in the tangent
/// space of `reference` (the junction pose).
fn blend_pose(a: &Pose, b: &Pose, w: f64, reference: &[DQuat]) -> Pose {
    Pose {
        translations: a.translations.iter().zip(&b.translations).map(|(x, y)| x.lerp(*y, w)).collect(),
        rotations: a
            .rotations
            .iter()
            .zip(&b.rotations)
            .zip(reference)
            .map(|((qa, qb), qr)| {
                let inv = qr.inverse();
                let va = log_q(inv * *qa);
                let vb = log_q(inv * *qb);
                (*qr * exp_q(va.lerp(vb, w))).normalize()
            })
            .collect(),
    }
}

/// Every take's source frames decoded (Euler channels to joint rotations) once, for a caller
/// that assembles many dances from one database (the authoring server re-synthesizes at every
/// fix, and decoding is about a third of an assembly). A take is decoded whole the first time
/// one of its frames is asked for, while the decoded takes stay within the budget; past it,
/// frames are decoded on the spot as without the cache. The poses are the ones decoding on the
/// spot gives (the same function on the same channels), so a dance is the same bit for bit.
pub struct DecodedTakes {
    takes: Vec<std::sync::OnceLock<Option<Vec<Pose>>>>,
    budget_bytes: usize,
    used_bytes: std::sync::atomic::AtomicUsize,
}

impl DecodedTakes {
    /// An empty cache for `db`'s takes that holds at most `budget_bytes` of decoded poses.
    pub fn new(db: &MotionDatabase, budget_bytes: usize) -> DecodedTakes {
        DecodedTakes {
            takes: (0..db.takes.len()).map(|_| std::sync::OnceLock::new()).collect(),
            budget_bytes,
            used_bytes: Default::default(),
        }
    }

    /// Decodes every take now, in parallel, so that no assembly waits for a first decoding:
    /// what a server does before it takes requests. Near the budget, which takes fit depends on
    /// the order they finish in; what a dance is never does.
    pub fn warm(&self, db: &MotionDatabase) {
        use rayon::prelude::*;
        (0..self.takes.len()).into_par_iter().for_each(|take| {
            self.frames(db, TakeId(take));
        });
    }

    /// Bytes of decoded poses held.
    pub fn used_bytes(&self) -> usize {
        self.used_bytes.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The take's decoded frames, or None when they would pass the budget.
    fn frames(&self, db: &MotionDatabase, take: TakeId) -> Option<&[Pose]> {
        use std::sync::atomic::Ordering::Relaxed;
        self.takes
            .get(take.index())?
            .get_or_init(|| {
                let t = &db.takes[take];
                let skel = &db.skeletons[t.skeleton];
                let per_frame = std::mem::size_of::<Pose>()
                    + skel.num_joints() * (std::mem::size_of::<DVec3>() + std::mem::size_of::<DQuat>());
                let bytes = t.frames * per_frame;
                if self.used_bytes.fetch_add(bytes, Relaxed) + bytes > self.budget_bytes {
                    self.used_bytes.fetch_sub(bytes, Relaxed);
                    return None;
                }
                Some((0..t.frames).map(|f| skel.pose_from_channels(t.frame_channels(f, skel.num_channels))).collect())
            })
            .as_deref()
    }
}

/// Builds the dance for a sequence of placements. All segments must share one skeleton.
pub fn assemble(
    db: &MotionDatabase,
    placements: &[Placement],
    fps: f64,
    blend_window_s: f64,
) -> Result<Dance, super::SynthesisError> {
    assemble_with(db, placements, fps, blend_window_s, None)
}

/// [`assemble`], reading source frames from `decoded` where it holds them (the same dance).
pub fn assemble_with(
    db: &MotionDatabase,
    placements: &[Placement],
    fps: f64,
    blend_window_s: f64,
    decoded_takes: Option<&DecodedTakes>,
) -> Result<Dance, super::SynthesisError> {
    Ok(dance_with(db, placements, fps, blend_window_s, decoded_takes, None)?.0)
}

/// A couple's dance: the leader's from `placements`, the follower's from each placement's
/// partner segment (`partner[segment]`, [`super::role::couples::leaders`]) on the same bar
/// beats. Both are time-warped alike (a couple segment's pieces share their beats), and the
/// follower's segments are moved and turned by the leader's root placement, so that within
/// each bar the pair keeps its relative transform from the capture; the follower's junctions
/// are blended like the leader's. Returns (leader, follower), with the same frames.
pub fn assemble_couple(
    db: &MotionDatabase,
    placements: &[Placement],
    partner: &[Option<usize>],
    fps: f64,
    blend_window_s: f64,
    decoded_takes: Option<&DecodedTakes>,
) -> Result<(Dance, Dance), super::SynthesisError> {
    let follow = follower_placements(placements, partner)?;
    let (lead, aligns) = dance_with(db, placements, fps, blend_window_s, decoded_takes, None)?;
    let (follow, _) = dance_with(db, &follow, fps, blend_window_s, decoded_takes, Some(&aligns))?;
    Ok((lead, follow))
}

/// The follower's placements of a couple dance: each placement's partner segment on the same
/// bar beats.
pub fn follower_placements(
    placements: &[Placement],
    partner: &[Option<usize>],
) -> Result<Vec<Placement>, super::SynthesisError> {
    placements
        .iter()
        .map(|p| match partner.get(p.segment).copied().flatten() {
            Some(q) => Ok(Placement { segment: q, bar_beats_s: p.bar_beats_s.clone(), mirrored: p.mirrored }),
            None => Err(super::SynthesisError::Assemble(format!(
                "segment {} does not lead a couple segment: no partner to dance with",
                p.segment
            ))),
        })
        .collect()
}

/// [`assemble_with`] with its root placements, or with those `aligns` gives (a follower's).
fn dance_with(
    db: &MotionDatabase,
    placements: &[Placement],
    fps: f64,
    blend_window_s: f64,
    decoded_takes: Option<&DecodedTakes>,
    aligns: Option<&[Align]>,
) -> Result<(Dance, Vec<Align>), super::SynthesisError> {
    let mut channels = Vec::new();
    let a = assemble_frames(db, placements, fps, blend_window_s, decoded_takes, aligns, |skel, frames, pose| {
        if channels.is_empty() {
            channels.reserve(frames * skel.num_channels);
        }
        skel.channels_from_pose(pose, &mut channels)
    })?;
    let positions =
        crate::motion::skeleton::forward_kinematics(&a.skeleton, &channels, a.frames, a.unit_scale, a.up_axis);
    let dance = Dance {
        skeleton: a.skeleton,
        frame_time_s: a.frame_time_s,
        start_s: a.start_s,
        frames: a.frames,
        channels,
        positions,
        junction_frames: a.bar_frames[1..].to_vec(),
        bar_frames: a.bar_frames,
        unit_scale: a.unit_scale,
        up_axis: a.up_axis,
        figure: db.figure(),
    };
    Ok((dance, a.aligns))
}

/// A dance's points for drawing: every joint and then every end site per frame (metres, Y
/// up), without channel values ([`assemble_points`]).
#[derive(Clone, Debug)]
pub struct DancePoints {
    pub skeleton: Skeleton,
    pub frame_time_s: f64,
    /// Music time of frame 0, seconds.
    pub start_s: f64,
    pub frames: usize,
    /// `frames * parents.len()` points, frame-major.
    pub positions: Vec<Vec3>,
    /// Parent of each point (joints, then end sites).
    pub parents: Vec<Option<usize>>,
    pub figure: crate::motion::Figure,
}

/// The points of the dance [`assemble_with`] builds from the same placements, placed straight
/// from the blended joint rotations ([`crate::motion::skeleton::PoseKinematics`]) rather than
/// through channel values and back: what a viewer draws, in about half the time. The points
/// are those of the dance's channels to within their rounding (angles held as f32 degrees):
/// micrometres.
pub fn assemble_points(
    db: &MotionDatabase,
    placements: &[Placement],
    fps: f64,
    blend_window_s: f64,
    decoded_takes: Option<&DecodedTakes>,
) -> Result<DancePoints, super::SynthesisError> {
    Ok(points_with(db, placements, fps, blend_window_s, decoded_takes, None)?.0)
}

/// A couple's points ([`assemble_couple`]'s dancers, drawn as [`assemble_points`] draws one):
/// (leader, follower), with the same frames.
pub fn assemble_points_couple(
    db: &MotionDatabase,
    placements: &[Placement],
    partner: &[Option<usize>],
    fps: f64,
    blend_window_s: f64,
    decoded_takes: Option<&DecodedTakes>,
) -> Result<(DancePoints, DancePoints), super::SynthesisError> {
    let follow = follower_placements(placements, partner)?;
    let (lead, aligns) = points_with(db, placements, fps, blend_window_s, decoded_takes, None)?;
    let (follow, _) = points_with(db, &follow, fps, blend_window_s, decoded_takes, Some(&aligns))?;
    Ok((lead, follow))
}

/// [`assemble_points`] with its root placements, or with those `aligns` gives (a follower's).
fn points_with(
    db: &MotionDatabase,
    placements: &[Placement],
    fps: f64,
    blend_window_s: f64,
    decoded_takes: Option<&DecodedTakes>,
    aligns: Option<&[Align]>,
) -> Result<(DancePoints, Vec<Align>), super::SynthesisError> {
    let mut positions = Vec::new();
    // The skeleton every placement shares (assemble_frames checks that they do).
    let first = placements.first().map(|p| &db.takes[db.segments[p.segment].take]);
    let mut kin =
        first.map(|t| crate::motion::skeleton::PoseKinematics::new(&db.skeletons[t.skeleton], t.unit_scale, t.up_axis));
    let a = assemble_frames(db, placements, fps, blend_window_s, decoded_takes, aligns, |_, frames, pose| {
        if let Some(k) = kin.as_mut() {
            if positions.is_empty() {
                positions.reserve(frames * k.points());
            }
            k.push_points(pose, &mut positions)
        }
    })?;
    let parents = crate::motion::skeleton::point_parents(&a.skeleton);
    let points = DancePoints {
        skeleton: a.skeleton,
        frame_time_s: a.frame_time_s,
        start_s: a.start_s,
        frames: a.frames,
        positions,
        parents,
        figure: db.figure(),
    };
    Ok((points, a.aligns))
}

/// What an assembly is, besides its frames.
struct Assembled {
    skeleton: Skeleton,
    frame_time_s: f64,
    start_s: f64,
    frames: usize,
    bar_frames: Vec<usize>,
    unit_scale: f64,
    up_axis: crate::motion::skeleton::UpAxis,
    /// Each placement's root placement.
    aligns: Vec<Align>,
}

/// Steps 1 to 3 of the module docs: calls `emit(skeleton, frames, pose)` with every output
/// frame's local pose, in order. `given` replaces step 2's root placements (one per
/// placement: a follower moves as its leader).
fn assemble_frames(
    db: &MotionDatabase,
    placements: &[Placement],
    fps: f64,
    blend_window_s: f64,
    decoded_takes: Option<&DecodedTakes>,
    given: Option<&[Align]>,
    mut emit: impl FnMut(&Skeleton, usize, &Pose),
) -> Result<Assembled, super::SynthesisError> {
    if given.is_some_and(|g| g.len() != placements.len()) {
        return Err(super::SynthesisError::Assemble("one root placement per bar is needed".into()));
    }
    if placements.is_empty() {
        return Err(super::SynthesisError::Assemble("nothing to assemble: no bars".into()));
    }
    let take0 = db.segments[placements[0].segment].take;
    let skel_index = db.takes[take0].skeleton;
    if placements.iter().any(|p| db.takes[db.segments[p.segment].take].skeleton != skel_index) {
        return Err(super::SynthesisError::Assemble("the chosen segments do not share one skeleton".into()));
    }
    let skel = db.skeletons[skel_index].clone();
    let base = db.takes[take0].up_axis.to_y_up();
    let unit_scale = db.takes[take0].unit_scale;
    let start_s = placements[0].bar_beats_s[0];
    let end_s = *placements
        .last()
        .and_then(|p| p.bar_beats_s.last())
        .ok_or_else(|| super::SynthesisError::Assemble("a bar has no beats".into()))?;
    let frame_time_s = 1.0 / fps;
    let frames = ((end_s - start_s) * fps).round().max(1.0) as usize;

    // Source time of music time t for placement k.
    let src_time = |k: usize, t: f64| {
        let p = &placements[k];
        warp_time(&p.bar_beats_s, &db.segments[p.segment].beats_s, t)
    };
    let take_of = |k: usize| db.segments[placements[k].segment].take;
    let mirror = match placements.iter().any(|p| p.mirrored) {
        true => Some(
            crate::motion::mirror::Mirror::of(&skel, &db.figure().joint_map)
                .map_err(|e| super::SynthesisError::Assemble(e.to_string()))?,
        ),
        false => None,
    };
    // Consecutive output frames read the same source frames (and a blend reads two takes): the
    // last few decoded frames are kept, which halves the Euler-to-quaternion work.
    let decoded: std::cell::RefCell<std::collections::VecDeque<((TakeId, usize), Pose)>> = Default::default();
    let raw_pose = |k: usize, t: f64| {
        let take = take_of(k);
        let whole = decoded_takes.and_then(|c| c.frames(db, take));
        let pose = sample_pose_with(db, take, src_time(k, t), &mut |f| {
            if let Some(frames) = whole {
                return Cow::Borrowed(&frames[f]);
            }
            let mut cache = decoded.borrow_mut();
            if let Some((_, p)) = cache.iter().find(|(key, _)| *key == (take, f)) {
                return Cow::Owned(p.clone());
            }
            let tk = &db.takes[take];
            let p = skel.pose_from_channels(tk.frame_channels(f, skel.num_channels));
            if cache.len() == 8 {
                cache.pop_front();
            }
            cache.push_back(((take, f), p.clone()));
            Cow::Owned(p)
        });
        match &mirror {
            Some(m) if placements[k].mirrored => m.pose(&skel, &pose),
            _ => pose,
        }
    };

    // Alignment of each placement: start where (and facing where) the previous one is at the
    // junction. The first starts at the origin, facing as in its source.
    let mut aligns: Vec<Align> = given.map(<[Align]>::to_vec).unwrap_or_default();
    for k in aligns.len()..placements.len() {
        let t_j = placements[k].bar_beats_s[0];
        let (p_src, yaw_src) = root_world(base, &raw_pose(k, t_j));
        let (target, target_yaw) = if k == 0 {
            (DVec3::new(0.0, 0.0, 0.0), yaw_src)
        } else {
            let mut prev = raw_pose(k - 1, t_j);
            aligns[k - 1].apply(&mut prev);
            root_world(base, &prev)
        };
        let yaw = target_yaw - yaw_src;
        let r = DQuat::from_rotation_y(yaw);
        let rotated = r * p_src;
        let shift = DVec3::new(target.x - rotated.x, 0.0, target.z - rotated.z);
        aligns.push(Align { yaw, shift, base });
    }
    let placed_pose = |k: usize, t: f64| {
        let mut p = raw_pose(k, t);
        aligns[k].apply(&mut p);
        p
    };

    // Half-window of each junction, kept inside both bars.
    let bar_len = |k: usize| placements[k].bar_beats_s.last().copied().unwrap_or(0.0) - placements[k].bar_beats_s[0];
    let half: Vec<f64> = (0..placements.len())
        .map(|k| {
            if k == 0 { 0.0 } else { (0.5 * blend_window_s).min(0.45 * bar_len(k - 1)).min(0.45 * bar_len(k)).max(0.0) }
        })
        .collect();
    // Junction reference poses (the slerp midpoint of both sides at the junction).
    let refs: Vec<Vec<DQuat>> = (0..placements.len())
        .map(|k| {
            if k == 0 {
                return vec![];
            }
            let t_j = placements[k].bar_beats_s[0];
            let a = placed_pose(k - 1, t_j);
            let b = placed_pose(k, t_j);
            a.rotations.iter().zip(&b.rotations).map(|(x, y)| x.slerp(*y, 0.5)).collect()
        })
        .collect();
    let bar_starts: Vec<f64> = placements.iter().map(|p| p.bar_beats_s[0]).collect();

    for n in 0..frames {
        let t = start_s + n as f64 * frame_time_s;
        let k = (bar_starts.partition_point(|&s| s <= t + 1e-12)).saturating_sub(1).min(placements.len() - 1);
        let pose = if k > 0 && t < bar_starts[k] + half[k] {
            // Just after junction k.
            let w = smoothstep((t - (bar_starts[k] - half[k])) / (2.0 * half[k]).max(1e-12));
            blend_pose(&placed_pose(k - 1, t), &placed_pose(k, t), w, &refs[k])
        } else if k + 1 < placements.len() && t >= bar_starts[k + 1] - half[k + 1] {
            // Just before junction k + 1.
            let j = k + 1;
            let w = smoothstep((t - (bar_starts[j] - half[j])) / (2.0 * half[j]).max(1e-12));
            blend_pose(&placed_pose(k, t), &placed_pose(j, t), w, &refs[j])
        } else {
            placed_pose(k, t)
        };
        emit(&skel, frames, &pose);
    }
    let to_frame = |t: f64| (((t - start_s) * fps).round().max(0.0) as usize).min(frames.saturating_sub(1));
    let bar_frames: Vec<usize> = bar_starts.iter().map(|&t| to_frame(t)).collect();
    Ok(Assembled {
        skeleton: skel,
        frame_time_s,
        start_s,
        frames,
        bar_frames,
        unit_scale,
        up_axis: db.takes[take0].up_axis,
        aligns,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warp_maps_beats_onto_beats() {
        let music = [10.0, 10.5, 11.0, 11.5, 12.0];
        let source = [1.0, 1.4, 1.9, 2.3, 2.8];
        for (m, s) in music.iter().zip(&source) {
            assert!((warp_time(&music, &source, *m) - s).abs() < 1e-12);
        }
        assert!((warp_time(&music, &source, 10.25) - 1.2).abs() < 1e-12);
        // Extrapolation continues the end pieces.
        assert!((warp_time(&music, &source, 12.5) - 3.3).abs() < 1e-12);
        assert!((warp_time(&music, &source, 9.5) - 0.6).abs() < 1e-12);
    }

    #[test]
    fn smoothstep_is_c1() {
        assert_eq!(smoothstep(0.0), 0.0);
        assert_eq!(smoothstep(1.0), 1.0);
        let d = |u: f64| (smoothstep(u + 1e-6) - smoothstep(u - 1e-6)) / 2e-6;
        assert!(d(1e-5).abs() < 1e-3 && d(1.0 - 1e-5).abs() < 1e-3);
    }

    #[test]
    fn log_exp_round_trip() {
        let q = DQuat::from_euler(glam::EulerRot::ZXY, 0.3, -1.1, 2.0);
        let back = exp_q(log_q(q));
        assert!(q.dot(back).abs() > 1.0 - 1e-12);
    }
}
