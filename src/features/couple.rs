//! How naturally one couple segment joins the next ([`couple_tables`]).
//!
//! A couple segment ([`crate::motion::MotionDatabase::couple_partners`]) is named by its
//! leader's segment `a`, with the follower's piece `a'` of the same counts. A junction
//! `a -> b` of a couple dance joins both partners, and the pair's relative pose too: where
//! the follower stands and faces in the leader's frame. Its connectivity is the mean of three
//! terms on S_seg's scale [-1, 2]:
//!
//! `S_couple(a -> b) = (S_seg(a -> b) + S_seg(a' -> b') + (3 S_rel(a -> b) - 1)) / 3`
//!
//! - `S_seg` is the paper's (Eq. 4 and 5) for each partner's own junction;
//! - `S_rel = exp(-(|dp|^2 / s_p^2 + dtheta^2 / s_theta^2) / 2)` in (0, 1], with `dp` the jump of
//!   the follower's root position in the leader's root frame (horizontal, metres) and `dtheta`
//!   the jump of the follower's heading relative to the leader's, from the last frame of `a` to
//!   the first of `b`; `s_p` and `s_theta` are the spread of those relative states over the
//!   database's own couple segments (RMS distance from their mean, circular standard
//!   deviation), so a jump is measured against how much the captured couples move about each
//!   other: no constant is tuned.
//!
//! A dance that keeps the pair's relative pose at every junction scores as its two partners'
//! junctions do; one that teleports the follower around the leader loses up to 1.

use glam::{DQuat, DVec3};

use super::{Connectivity, FeatureTables};
use crate::motion::MotionDatabase;
use crate::util::pod::PodVec;

/// The follower's root in its leader's root frame at one frame of a couple segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relative {
    /// Horizontal position (x, z) in the leader's facing frame, metres.
    pub x: f64,
    pub z: f64,
    /// Heading relative to the leader's, radians in (-pi, pi].
    pub heading: f64,
}

/// Angle wrapped to (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI { w + t } else { w }
}

/// A root's world position (metres, Y up) and facing yaw at frame `f` of take `take`.
pub fn root_state(db: &MotionDatabase, take: crate::ids::TakeId, f: usize) -> (DVec3, f64) {
    let t = &db.takes[take];
    let skel = &db.skeletons[t.skeleton];
    let pose = skel.pose_from_channels(t.frame_channels(f, skel.num_channels));
    let base: DQuat = t.up_axis.to_y_up();
    let p = t.frame_positions(f)[0];
    (DVec3::new(p.x as f64, p.y as f64, p.z as f64), super::body::facing_yaw_of(base * pose.rotations[0]))
}

/// The relative state of two roots given as (world position, yaw).
pub fn relative(lead: (DVec3, f64), follow: (DVec3, f64)) -> Relative {
    let d = DQuat::from_rotation_y(-lead.1) * (follow.0 - lead.0);
    Relative { x: d.x, z: d.z, heading: wrap(follow.1 - lead.1) }
}

/// Each couple segment's relative state at its first frame and at its last (None for a
/// segment that leads none).
pub fn relative_states(db: &MotionDatabase, partners: &[Option<usize>]) -> Vec<Option<(Relative, Relative)>> {
    partners
        .iter()
        .enumerate()
        .map(|(s, p)| {
            let q = (*p)?;
            let (a, b) = (&db.segments[s], &db.segments[q]);
            let at = |f: usize| relative(root_state(db, a.take, f), root_state(db, b.take, f));
            Some((at(a.start_frame), at(a.end_frame.saturating_sub(1).max(a.start_frame))))
        })
        .collect()
}

/// The spread of the relative states over the couple segments: RMS distance of the position
/// from its mean, and the circular standard deviation of the heading (each at least 1 mm and
/// 0.01 rad, so that a database of one still couple is usable).
pub fn spread(states: &[Relative]) -> (f64, f64) {
    if states.is_empty() {
        return (1.0, 1.0);
    }
    let n = states.len() as f64;
    let (mx, mz) = (states.iter().map(|r| r.x).sum::<f64>() / n, states.iter().map(|r| r.z).sum::<f64>() / n);
    let sp = (states.iter().map(|r| (r.x - mx).powi(2) + (r.z - mz).powi(2)).sum::<f64>() / n).sqrt();
    let (c, s) = (
        states.iter().map(|r| r.heading.cos()).sum::<f64>() / n,
        states.iter().map(|r| r.heading.sin()).sum::<f64>() / n,
    );
    let r = (c * c + s * s).sqrt().clamp(1e-12, 1.0);
    let st = (-2.0 * r.ln()).sqrt();
    (sp.max(1e-3), st.max(1e-2))
}

/// `S_rel` between an outgoing relative state and an incoming one (module docs).
pub fn s_rel(from: &Relative, to: &Relative, spread: (f64, f64)) -> f64 {
    let dp2 = (to.x - from.x).powi(2) + (to.z - from.z).powi(2);
    let dt = wrap(to.heading - from.heading);
    (-0.5 * (dp2 / (spread.0 * spread.0) + dt * dt / (spread.1 * spread.1))).exp()
}

/// The couple's tables: `tables` with its connectivity replaced by `S_couple` (dense, rows and
/// columns of segments that lead no couple segment at -1, S_seg's floor). Error when the
/// database is above the dense table's limit (`features.dense_limit`).
pub fn couple_tables(db: &MotionDatabase, tables: &FeatureTables) -> Result<FeatureTables, String> {
    let n = db.segments.len();
    if n > tables.settings.dense_limit {
        return Err(format!(
            "couple synthesis keeps a dense table of its junctions: the database has {n} segments, above \
             features.dense_limit = {}",
            tables.settings.dense_limit
        ));
    }
    let partners = db.couple_partners();
    let states = relative_states(db, &partners);
    let all: Vec<Relative> = states.iter().flatten().flat_map(|&(a, b)| [a, b]).collect();
    let sd = spread(&all);
    use rayon::prelude::*;
    let mut values = vec![-1.0f32; n * n];
    values.par_chunks_mut(n.max(1)).enumerate().for_each(|(a, row)| {
        let (Some(fa), Some((_, end_a))) = (partners[a], states[a]) else { return };
        for (b, v) in row.iter_mut().enumerate() {
            let (Some(fb), Some((start_b, _))) = (partners[b], states[b]) else { continue };
            let lead = tables.s_seg(a, b);
            let follow = tables.s_seg(fa, fb);
            *v = ((lead + follow + (3.0 * s_rel(&end_a, &start_b, sd) - 1.0)) / 3.0) as f32;
        }
    });
    Ok(FeatureTables {
        connectivity: Connectivity::Dense { n, values: PodVec(values) },
        ranked: Default::default(),
        couple: Default::default(),
        ..tables.clone()
    })
}
