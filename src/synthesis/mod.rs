//! Automatic synthesis of a whole dance (paper section 1.2; METHOD.md section 5).
//!
//! 1. [`plan`]: every bar of the music gets a segment; fixed bars keep the user's; the rest
//!    minimise the sum of `1 / S_seg` over junctions ([`graph`]: Dijkstra, DP oracle; the
//!    variety controls of [`rules`] on the expanded graph of [`variety`]; [`solve`] picks).
//! 2. [`assemble::assemble`]: time-warp each segment onto its bar's beats, place the roots,
//!    blend the junctions.
//!
//! A fixed bar may be danced mirrored left-right ([`plan_mirrored`]; [`mirrored`] scores its
//! junctions from the mirrored motion).
//!
//! The paper's Fig. 1 loop (fix, change, re-synthesize) is an authoring session's
//! ([`crate::session::Authoring`]).

pub mod assemble;
pub mod graph;
pub mod mirrored;
pub mod role;
pub mod rules;
pub mod solve;
pub mod variety;

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::ids::{BarIndex, SegmentId};
use crate::motion::MotionDatabase;
use crate::music::MusicAnalysis;
pub use assemble::Dance;

/// The bars a person fixed, with the segment on each (a bar cannot be given where a segment
/// is wanted).
pub type FixedBars = BTreeMap<BarIndex, SegmentId>;

/// Fixed bars from plain (bar, segment) pairs.
pub fn fixed_bars(pairs: impl IntoIterator<Item = (usize, usize)>) -> FixedBars {
    pairs.into_iter().map(|(b, s)| (BarIndex(b), SegmentId(s))).collect()
}

/// The fixed bars danced mirrored left-right ([`crate::motion::mirror`]).
pub type MirroredBars = std::collections::BTreeSet<BarIndex>;
pub use graph::{Path, SearchProblem, Slot};

/// Settings of synthesis (`[synthesis]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SynthesisSettings {
    /// Frame rate of the synthesized dance, frames per second. Default 60.
    pub output_fps: f64,
    /// Length of the cubic blend window around each junction, seconds. Default 0.2.
    pub blend_window_s: f64,
    /// Never put the same segment in two adjacent bars. Default true.
    pub forbid_adjacent_repeat: bool,
    /// Use one segment at most this many times in a dance (0 = no limit). Default 0.
    pub max_uses: usize,
    /// Weight of music fit in the edge cost: `1/S_seg + w * (1 - rel)`. Default 0 (the paper's).
    pub rel_weight: f64,
    /// Floor of S_seg in the edge cost `1 / max(S_seg, eps)`. Default 1e-3.
    pub s_seg_floor: f64,
    /// Random sequences drawn for the random baseline. Default 200.
    pub random_baseline: usize,
    /// Out-edges kept per node of the layered graph: each segment's best successors by S_seg
    /// (0 keeps every edge). Default 48.
    pub graph_k: usize,
    /// Seed of the random baseline. Default 0.
    pub seed: u64,
    /// At most this many consecutive bars from one take (0 = no cap; at most
    /// [`variety::MAX_BARS`]). Fixed bars keep their segments; a run of fixed bars alone may
    /// be longer. See [`variety`] (why 3). Default 3.
    pub max_take_run: usize,
    /// Added edge cost of returning to the take most recently left when its last bar lies
    /// within `reuse_window` bars (0 = free). Default 0.
    pub reuse_penalty: f64,
    /// Bars the reuse penalty looks back over (at most [`variety::MAX_BARS`]). Default 8.
    pub reuse_window: usize,
    /// The share of the allowed segments a free bar may take, in (0, 1]: those whose motion
    /// intensity percentile lies nearest the bar's loudness percentile (Eq. 1's `rel`), so
    /// that the dance's intensity follows the music's (1 = every segment, the paper's).
    /// See [`variety`]. Default 1.
    pub music_band: f64,
    /// Which dancer the dance is made of: `auto` (the first fixed segment's role, else
    /// `lead`), `lead`, `follow`, `any` (roles mixed) or `couple` (both partners). See
    /// [`role`]. Default `auto`.
    pub role: role::RoleSetting,
}

impl Default for SynthesisSettings {
    fn default() -> Self {
        Self {
            output_fps: 60.0,
            blend_window_s: 0.2,
            forbid_adjacent_repeat: true,
            max_uses: 0,
            rel_weight: 0.0,
            s_seg_floor: 1e-3,
            random_baseline: 200,
            graph_k: 48,
            seed: 0,
            max_take_run: 3,
            reuse_penalty: 0.0,
            reuse_window: 8,
            music_band: 1.0,
            role: role::RoleSetting::Auto,
        }
    }
}

impl SynthesisSettings {
    pub fn validate(&self) -> Result<(), crate::util::toml_file::InvalidSetting> {
        if !(self.output_fps > 0.0 && self.output_fps <= 1000.0) {
            return Err(format!("synthesis.output_fps must lie in (0, 1000], got {}", self.output_fps).into());
        }
        if !(self.blend_window_s >= 0.0) {
            return Err("synthesis.blend_window_s must not be negative".into());
        }
        if !(self.s_seg_floor > 0.0) {
            return Err("synthesis.s_seg_floor must be positive".into());
        }
        use crate::util::toml_file::in_range;
        in_range("synthesis.blend_window_s", self.blend_window_s, 0.0, 2.0)?;
        in_range("synthesis.s_seg_floor", self.s_seg_floor, 1e-9, 1.0)?;
        in_range("synthesis.max_uses", self.max_uses, 0, 10_000)?;
        in_range("synthesis.rel_weight", self.rel_weight, 0.0, 100.0)?;
        in_range("synthesis.random_baseline", self.random_baseline, 1, 10_000)?;
        in_range("synthesis.graph_k", self.graph_k, 0, 4096)?;
        in_range("synthesis.reuse_penalty", self.reuse_penalty, 0.0, 1e6)?;
        if self.max_take_run > variety::MAX_BARS {
            return Err(format!(
                "synthesis.max_take_run must be at most {} (0 = no cap), got {}",
                variety::MAX_BARS,
                self.max_take_run
            )
            .into());
        }
        if !(self.reuse_penalty >= 0.0 && self.reuse_penalty.is_finite()) {
            return Err(
                format!("synthesis.reuse_penalty must be a finite number >= 0, got {}", self.reuse_penalty).into()
            );
        }
        if !(self.music_band > 0.0 && self.music_band <= 1.0) {
            return Err(format!(
                "synthesis.music_band must lie in (0, 1] (a share of the segments), got {}",
                self.music_band
            )
            .into());
        }
        if self.reuse_window > variety::MAX_BARS {
            return Err(format!(
                "synthesis.reuse_window must be at most {} bars, got {}",
                variety::MAX_BARS,
                self.reuse_window
            )
            .into());
        }
        Ok(())
    }
}

/// A problem with the request (bad bar, unknown segment, unusable music).
#[derive(Debug, thiserror::Error)]
pub enum SynthesisError {
    #[error("the music has no full bar of beats to dance to")]
    NoBars,
    #[error("bar {bar} does not exist: the music has {bars} bars (0-based)")]
    NoSuchBar { bar: usize, bars: usize },
    #[error("segment {segment} does not exist: the database has {segments}")]
    NoSuchSegment { segment: usize, segments: usize },
    #[error("segments have {segment_counts} counts but bars have {bar_beats} beats")]
    CountMismatch { segment_counts: usize, bar_beats: usize },
    #[error("fixed segments {a} and {b} come from different skeletons: a dance needs one")]
    MixedSkeletons { a: usize, b: usize },
    #[error("the database has no segment of role {role:?} (synthesis.role names a take's role label)")]
    NoSuchRole { role: String },
    #[error(
        "bar {bar} holds segment {segment}, of role {its:?}, but the dance is {role:?} (synthesis.role = \"{setting}\"); \
         fix a {role} segment there, or set synthesis.role = \"any\" to mix roles"
    )]
    RoleMismatch { bar: usize, segment: usize, its: String, role: String, setting: &'static str },
    #[error("bar {bar} holds segment {segment}, which does not lead a couple segment (synthesis.role = \"couple\")")]
    NotACouple { bar: usize, segment: usize },
    #[error("no sequence satisfies the constraints (is every free bar left with a candidate?)")]
    NoPath,
    #[error("{0}")]
    Assemble(String),
    /// The couple's junction table cannot be built.
    #[error("{0}")]
    Couples(String),
    /// A mirror that cannot be danced (a bar not fixed, a couple, a skeleton without sides).
    #[error("{0}")]
    Mirror(String),
}

/// What went where.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BarAssignment {
    pub bar: usize,
    pub segment: usize,
    pub fixed: bool,
    pub source_file: String,
    pub start_s: f64,
    pub end_s: f64,
    /// S_seg from the previous bar's segment into this one (None for the first bar).
    pub s_seg: Option<f64>,
    /// The edge cost into this bar.
    pub cost: f64,
    /// Time warp of the placed segment: the bar's length in the music over the segment's own
    /// four counts (above 1: played slower than danced).
    #[serde(default)]
    pub warp: f64,
    /// Danced mirrored left-right (a fixed bar the person mirrored).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

impl BarAssignment {
    /// Bar `k` of `segments` on the music (its S_seg from the bar before, its warp), with the
    /// given edge cost.
    pub fn new(
        db: &MotionDatabase,
        tables: &crate::features::FeatureTables,
        music: &MusicAnalysis,
        fixed: &FixedBars,
        segments: &[usize],
        k: usize,
        cost: f64,
    ) -> BarAssignment {
        let s = segments[k];
        let beats = &db.segments[s].beats_s;
        let bar = &music.bars[k];
        BarAssignment {
            bar: k,
            segment: s,
            fixed: fixed.contains_key(&BarIndex(k)),
            source_file: db.segment_take(s).path.clone(),
            start_s: bar.start_s,
            end_s: bar.end_s,
            s_seg: k.checked_sub(1).map(|j| tables.s_seg(segments[j], s)),
            cost,
            warp: (bar.end_s - bar.start_s) / (beats[beats.len() - 1] - beats[0]),
            mirrored: false,
        }
    }
}

/// A synthesis plan: the sequence, before motion is assembled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub bars: Vec<BarAssignment>,
    pub total_cost: f64,
    /// Mean S_seg over the junctions.
    pub mean_s_seg: f64,
    /// Mean junction S_seg of random sequences over the same bars (same fixed bars).
    pub random_mean_s_seg: f64,
    pub random_sequences: usize,
    /// How much of the sequence is the database played back.
    #[serde(default)]
    pub playback: variety::Playback,
    /// The role the dance keeps (`lead`, `follow`, `any`, `couple`; [`role`]).
    #[serde(default)]
    pub role: String,
}

/// Segments a dance may use: those of the dance's role ([`role::dance_role`]), with the fixed
/// segments' skeleton (or the most common one), and the right number of counts.
pub fn allowed_segments(
    db: &MotionDatabase,
    fixed: &FixedBars,
    role: role::RoleSetting,
) -> Result<Vec<bool>, SynthesisError> {
    Ok(allowed_for(db, fixed, role)?.0)
}

/// [`allowed_segments`] and the role it resolved.
pub fn allowed_for(
    db: &MotionDatabase,
    fixed: &FixedBars,
    role: role::RoleSetting,
) -> Result<(Vec<bool>, role::DanceRole), SynthesisError> {
    let n = db.segments.len();
    for s in fixed.values().map(|s| s.index()) {
        if s >= n {
            return Err(SynthesisError::NoSuchSegment { segment: s, segments: n });
        }
    }
    let dance_role = role::dance_role(db, fixed, role)?;
    let of_role = role::role_mask(db, &dance_role);
    let skel_of = |s: usize| db.takes[db.segments[s].take].skeleton;
    let mut fixed_iter = fixed.values().map(|s| s.index());
    let skeleton = match fixed_iter.next() {
        Some(first) => {
            for other in fixed_iter {
                if skel_of(other) != skel_of(first) {
                    return Err(SynthesisError::MixedSkeletons { a: first, b: other });
                }
            }
            skel_of(first)
        }
        None => {
            let mut counts = vec![0usize; db.skeletons.len()];
            for s in (0..n).filter(|&s| of_role[s]) {
                counts[skel_of(s)] += 1;
            }
            counts.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).map(|(i, _)| i).unwrap_or(0)
        }
    };
    // Segments flagged for capture glitches stay out (fixed bars keep what they hold).
    // A couple segment is out when either piece is.
    let excluded = db.excluded_mask();
    let partner = matches!(dance_role, role::DanceRole::Couple).then(|| db.couple_partners());
    let out = |s: usize| excluded[s] || partner.as_ref().and_then(|p| p[s]).is_some_and(|q| excluded[q]);
    Ok(((0..n).map(|s| of_role[s] && skel_of(s) == skeleton && !out(s)).collect(), dance_role))
}

/// Chooses a segment for every bar: fixed bars keep theirs, the rest minimise the sum of
/// `1 / S_seg` (plus the optional music-fit term).
pub fn plan(
    db: &crate::features::Database,
    music: &MusicAnalysis,
    fixed: &FixedBars,
    settings: &SynthesisSettings,
) -> Result<Plan, SynthesisError> {
    plan_mirrored(db, music, fixed, &MirroredBars::new(), settings)
}

/// [`plan`] with some fixed bars danced mirrored: their junctions are scored from the mirrored
/// motion ([`mirrored`]), so the free bars around them are those that join it best. A couple
/// dance is not mirrored (the partners' hold would change hands).
pub fn plan_mirrored(
    db: &crate::features::Database,
    music: &MusicAnalysis,
    fixed: &FixedBars,
    mirrored: &MirroredBars,
    settings: &SynthesisSettings,
) -> Result<Plan, SynthesisError> {
    let bars = music.bars.len();
    if bars == 0 {
        return Err(SynthesisError::NoBars);
    }
    if let Some((&bar, _)) = fixed.iter().find(|(b, _)| b.index() >= bars) {
        return Err(SynthesisError::NoSuchBar { bar: bar.index(), bars });
    }
    let counts = db.segments.first().map(|s| s.beats_s.len() - 1).unwrap_or(0);
    let bar_beats = music.bars[0].beats_s.len() - 1;
    if counts != bar_beats {
        return Err(SynthesisError::CountMismatch { segment_counts: counts, bar_beats });
    }
    if let Some(bar) = mirrored.iter().find(|b| !fixed.contains_key(b)) {
        return Err(SynthesisError::Mirror(format!("bar {} is mirrored but not fixed", bar.index())));
    }
    let (allowed, dance_role) = allowed_for(db, fixed, settings.role)?;
    if !mirrored.is_empty() && matches!(dance_role, role::DanceRole::Couple) {
        return Err(SynthesisError::Mirror(
            "a couple dance cannot be mirrored (the partners' hold would change hands)".into(),
        ));
    }
    let free: Vec<usize> = (0..db.segments.len()).filter(|&s| allowed[s]).collect();
    let tables = junction_tables(db, &dance_role)?;
    // Each bar's loudness percentile, where music fit (band or cost) reads it.
    let loudness = (settings.music_band < 1.0 || settings.rel_weight > 0.0)
        .then(|| crate::features::percentiles(&music.bars.iter().map(|b| b.rms_mean).collect::<Vec<f64>>()));
    let slots: Vec<Slot> = (0..bars)
        .map(|b| match (fixed.get(&BarIndex(b)), &loudness) {
            (Some(&s), _) => Slot::Fixed(s.index()),
            (None, Some(q)) if settings.music_band < 1.0 => {
                Slot::Free(music_band(tables, &free, q[b], settings.music_band))
            }
            (None, _) => Slot::Free(free.clone()),
        })
        .collect();
    let rel = loudness.as_ref().filter(|_| settings.rel_weight > 0.0).map(|pm| {
        pm.iter().map(|&q| tables.intensity_percentile.iter().map(|&p| crate::features::rel(q, p)).collect()).collect()
    });
    let problem = SearchProblem {
        tables,
        slots,
        rel,
        rel_weight: settings.rel_weight,
        s_seg_floor: settings.s_seg_floor,
        forbid_adjacent_repeat: settings.forbid_adjacent_repeat,
        graph_k: settings.graph_k,
        variety: variety::VarietyRules::of(db, settings.max_take_run, settings.reuse_penalty, settings.reuse_window),
        mirrored: match mirrored.is_empty() {
            true => Default::default(),
            false => mirrored::MirroredSlots::of(db, mirrored.iter().map(|b| (b.index(), fixed[b].index())))?,
        },
    };
    let path = solve::solve(&problem, settings.max_uses).ok_or(SynthesisError::NoPath)?;
    let assignments: Vec<BarAssignment> = path
        .segments
        .iter()
        .enumerate()
        .map(|(k, &s)| {
            let mut a = BarAssignment::new(
                db,
                tables,
                music,
                fixed,
                &path.segments,
                k,
                problem.edge_cost(k.checked_sub(1).map(|j| path.segments[j]), k, s),
            );
            a.s_seg = k.checked_sub(1).map(|j| problem.junction_s_seg(k, path.segments[j], s));
            a.mirrored = mirrored.contains(&BarIndex(k));
            a
        })
        .collect();
    let mean_s_seg = problem.mean_junction_s_seg(&path.segments);
    let (random_mean_s_seg, random_sequences) = random_baseline(&problem, settings);
    let sides: Vec<bool> = (0..bars).map(|k| mirrored.contains(&BarIndex(k))).collect();
    let playback = variety::Playback::of_mirrored(db, &path.segments, &sides);
    Ok(Plan {
        bars: assignments,
        total_cost: path.cost,
        mean_s_seg,
        random_mean_s_seg,
        random_sequences,
        playback,
        role: dance_role.name().to_string(),
    })
}

/// The segments of `free` (ascending ids) a bar of loudness percentile `q` may take under
/// `music_band = share`: the `ceil(share * n)` whose intensity percentile lies nearest `q`
/// (ties to the lower id), in ascending id order.
pub fn music_band(tables: &crate::features::FeatureTables, free: &[usize], q: f64, share: f64) -> Vec<usize> {
    let keep = ((share * free.len() as f64).ceil() as usize).clamp(1.min(free.len()), free.len());
    let mut by_fit: Vec<(f64, usize)> = free.iter().map(|&s| ((tables.intensity_percentile[s] - q).abs(), s)).collect();
    by_fit.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut band: Vec<usize> = by_fit[..keep].iter().map(|&(_, s)| s).collect();
    band.sort_unstable();
    band
}

/// The tables whose S_seg prices a dance's junctions: the database's, or for a couple dance
/// the couple's ([`crate::features::couple`]).
pub fn junction_tables<'a>(
    db: &'a crate::features::Database,
    role: &role::DanceRole,
) -> Result<&'a crate::features::FeatureTables, SynthesisError> {
    match role {
        role::DanceRole::Couple => db.features().couple(db).map_err(SynthesisError::Couples),
        _ => Ok(db.features()),
    }
}

/// Mean S_seg (from `tables`) over the junctions of a sequence (0 for fewer than two bars).
pub fn mean_junction_s_seg(tables: &crate::features::FeatureTables, segments: &[usize]) -> f64 {
    let v: Vec<f64> = segments.windows(2).map(|w| tables.s_seg(w[0], w[1])).collect();
    crate::util::mean(&v).unwrap_or(0.0)
}

/// Mean junction S_seg of random sequences over the problem's slots (fixed bars kept, mirrored
/// ones mirrored, no segment twice in a row when that is forbidden), with the settings' seed.
pub fn random_baseline(problem: &SearchProblem, settings: &SynthesisSettings) -> (f64, usize) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(settings.seed ^ 0x005E_ED0F_BA5E);
    let n = settings.random_baseline.max(1);
    let mut means = Vec::with_capacity(n);
    for _ in 0..n {
        let seq = random_sequence(&problem.slots, settings.forbid_adjacent_repeat, &mut rng);
        means.push(problem.mean_junction_s_seg(&seq));
    }
    (crate::util::mean(&means).unwrap_or(0.0), n)
}

/// One random sequence over the slots.
pub fn random_sequence(slots: &[Slot], forbid_adjacent_repeat: bool, rng: &mut impl Rng) -> Vec<usize> {
    let mut seq: Vec<usize> = Vec::with_capacity(slots.len());
    for slot in slots {
        let s = match slot {
            Slot::Fixed(s) => *s,
            Slot::Free(c) => {
                let mut s = c[rng.random_range(0..c.len())];
                if forbid_adjacent_repeat && c.len() > 1 {
                    while Some(&s) == seq.last() {
                        s = c[rng.random_range(0..c.len())];
                    }
                }
                s
            }
        };
        seq.push(s);
    }
    seq
}

/// The placements of a plan on its music.
pub fn placements(plan: &Plan, music: &MusicAnalysis) -> Vec<assemble::Placement> {
    plan.bars
        .iter()
        .map(|b| assemble::Placement {
            segment: b.segment,
            bar_beats_s: music.bars[b.bar].beats_s.clone(),
            mirrored: b.mirrored,
        })
        .collect()
}

/// The placements of a segment sequence at the database's own tempo: every segment on its own
/// count times, one after the other from `start_s`. The same choice of segments as a dance on
/// the music, without the music's time warp (for measures that compare with the database's
/// own clips).
pub fn own_tempo_placements(db: &MotionDatabase, segments: &[usize], start_s: f64) -> Vec<assemble::Placement> {
    let mut t = start_s;
    segments
        .iter()
        .map(|&s| {
            let beats = &db.segments[s].beats_s;
            let bar_beats_s: Vec<f64> = beats.iter().map(|b| t + (b - beats[0])).collect();
            t = bar_beats_s[bar_beats_s.len() - 1];
            assemble::Placement { segment: s, bar_beats_s, mirrored: false }
        })
        .collect()
}

/// A couple plan's two dances, leader's and follower's, on the same frames
/// ([`assemble::assemble_couple`]).
pub fn couple_dances(
    db: &MotionDatabase,
    music: &MusicAnalysis,
    plan: &Plan,
    settings: &SynthesisSettings,
) -> Result<(Dance, Dance), SynthesisError> {
    assemble::assemble_couple(
        db,
        &placements(plan, music),
        &db.couple_partners(),
        settings.output_fps,
        settings.blend_window_s,
        None,
    )
}

/// Plans and assembles a whole dance.
pub fn synthesize(
    db: &crate::features::Database,
    music: &MusicAnalysis,
    fixed: &FixedBars,
    settings: &SynthesisSettings,
) -> Result<(Plan, Dance), SynthesisError> {
    let p = plan(db, music, fixed, settings)?;
    let dance = assemble::assemble(db, &placements(&p, music), settings.output_fps, settings.blend_window_s)?;
    Ok((p, dance))
}
