//! Segment features: the numbers search and synthesis stand on (METHOD.md sections 3-5).
//!
//! 1. [`body`]: per frame, facing-normalised root-relative joint positions and link vectors.
//! 2. [`eigen`]: per segment, the top-k eigenpairs of the covariance of those positions; the
//!    eigen-based D and Sim (after Eros, Yang & Shahabi 2004, standing in for Wang et al. 2014).
//! 3. [`kinetic`]: kinetic features (Onuma et al. 2008), a second measure and feedback space.
//! 4. [`measure`]: the [`measure::SegmentMeasure`] trait that D and Sim sit behind.
//! 5. [`connectivity`]: S_seg = S_pose + S_move between the end of any segment and the start
//!    of any other (Shiratori et al. 2006), dense or sparse top-k.
//! 6. [`rel`]: music fit of a segment to a bar, by percentiles.
//!
//! [`compute_tables`] returns the tables; a [`Database`] holds them beside the motion database
//! they were computed from, and [`build_or_load`] caches both in one file.

pub mod body;
pub mod connectivity;
pub mod couple;
pub mod eigen;
pub mod inspect;
pub mod kinetic;
pub mod measure;
pub mod synthetic;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use std::path::Path;

use crate::motion::MotionDatabase;
use crate::motion::database::{self as motion_db, BuildInputs, DatabaseError};

pub use connectivity::{Connectivity, LinkStates};
pub use measure::{EigenMeasure, KineticMeasure, MeasureKind, SegmentMeasure};

/// Which feature space relevance feedback (Rocchio) works in.
///
/// Rocchio's query is a weighted sum of segment feature vectors, so every product the search
/// needs, `<query, f(m)>` and `|query|^2`, is a sum of kernel values `K(s, m) = <f(s), f(m)>`
/// over the segments judged so far; the query is kept as those weights
/// ([`crate::search::session`]) and f itself is never stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedbackSpace {
    /// Weighted eigen-subspace projectors ([`eigen::EigenTable::projector_kernel`]):
    /// sign-invariant like Sim, and its cos01 ranks segment pairs as Sim does (`choreo db
    /// inspect` prints the Spearman correlation).
    Eigen,
    /// The kinetic features, z-scored over the database.
    Kinetic,
}

impl FeedbackSpace {
    pub fn name(self) -> &'static str {
        match self {
            FeedbackSpace::Eigen => "eigen",
            FeedbackSpace::Kinetic => "kinetic",
        }
    }
}

/// Settings of the feature stage (`[features]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeatureSettings {
    /// Eigenpairs kept per segment (k). Default 8.
    pub eigen_k: usize,
    /// The measure behind D and Sim: `"eigen"` (default) or `"kinetic"`.
    pub measure: MeasureKind,
    /// The space of the feedback vectors: `"eigen"` (default) or `"kinetic"`.
    pub feedback_space: FeedbackSpace,
    /// Link weights beta by child joint name (normalised to sum 1). Links not listed get
    /// `default_link_weight`. Default: none listed.
    pub link_weights: BTreeMap<String, f64>,
    /// Weight of links not in `link_weights`. Default 1.0.
    pub default_link_weight: f64,
    /// Pose changes smaller than this (metres, per link) count as none in S_move. Default 1e-3.
    pub move_epsilon_m: f64,
    /// Databases with more segments than this keep only the top-k connectivity of each
    /// segment. Default 4000.
    pub dense_limit: usize,
    /// k of the sparse connectivity form. Default 64.
    pub sparse_k: usize,
}

impl Default for FeatureSettings {
    fn default() -> Self {
        Self {
            eigen_k: 8,
            measure: MeasureKind::Eigen,
            feedback_space: FeedbackSpace::Eigen,
            link_weights: BTreeMap::new(),
            default_link_weight: 1.0,
            move_epsilon_m: 1e-3,
            dense_limit: 4000,
            sparse_k: 64,
        }
    }
}

/// Everything computed per segment and per pair, stored with the database.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FeatureTables {
    /// Joint names whose root-relative positions enter the eigen features.
    pub feature_joints: Vec<String>,
    /// Links (parent name, child name) with their normalised weights beta.
    pub links: Vec<(String, String, f64)>,
    pub eigen: eigen::EigenTable,
    pub kinetic: kinetic::KineticTable,
    /// Percentile (0..1) of each segment's mean intensity among all segments.
    pub intensity_percentile: Vec<f64>,
    /// Link states at each segment's last frame (ends) and first frame (starts).
    pub ends: LinkStates,
    pub starts: LinkStates,
    /// S_seg(a -> b) for every pair, or the top k per segment.
    pub connectivity: Connectivity,
    pub measure: MeasureKind,
    pub settings: FeatureSettings,
    /// Every segment's successors ranked by S_seg, for searches that build many layers
    /// ([`FeatureTables::ranked_successors`]); not stored.
    #[serde(skip)]
    pub(crate) ranked: std::sync::OnceLock<Option<Vec<u32>>>,
    /// The couple's tables ([`couple::couple_tables`]), computed on first use; not stored.
    #[serde(skip)]
    pub(crate) couple: std::sync::OnceLock<Result<std::sync::Arc<FeatureTables>, String>>,
}

impl FeatureTables {
    /// These tables with S_seg replaced by the couple's connectivity over couple segments
    /// ([`couple::couple_tables`]; `db` is the database they were computed for), computed once.
    pub fn couple(&self, db: &MotionDatabase) -> Result<&FeatureTables, String> {
        self.couple
            .get_or_init(|| couple::couple_tables(db, self).map(std::sync::Arc::new))
            .as_deref()
            .map_err(Clone::clone)
    }

    /// On a dense table: for each segment `a`, every segment ordered by `S_seg(a, b)` as an
    /// f64, best first, ties by id (`n * n` ids, row-major), computed once on first call (as
    /// much memory again as the table). None on a sparse table.
    pub fn ranked_successors(&self) -> Option<&[u32]> {
        self.ranked
            .get_or_init(|| {
                use rayon::prelude::*;
                let Connectivity::Dense { n, values } = &self.connectivity else { return None };
                let n = *n;
                let mut ranked = vec![0u32; n * n];
                ranked.par_chunks_mut(n.max(1)).enumerate().for_each(|(a, row)| {
                    let v = &values[a * n..(a + 1) * n];
                    row.iter_mut().enumerate().for_each(|(b, r)| *r = b as u32);
                    row.sort_unstable_by(|x, y| {
                        (v[*y as usize] as f64).total_cmp(&(v[*x as usize] as f64)).then(x.cmp(y))
                    });
                });
                Some(ranked)
            })
            .as_deref()
    }

    /// The D/Sim measure the settings chose.
    pub fn measure(&self) -> Box<dyn SegmentMeasure + '_> {
        match self.measure {
            MeasureKind::Eigen => Box::new(EigenMeasure::new(&self.eigen)),
            MeasureKind::Kinetic => Box::new(KineticMeasure::new(&self.kinetic)),
        }
    }
    /// The feedback kernel `K(a, b) = <f(a), f(b)>` in the settings' feedback space.
    pub fn feedback_kernel(&self, a: usize, b: usize) -> f64 {
        self.feedback_kernel_in(self.settings.feedback_space, a, b)
    }

    /// The feedback kernel in a given space (a search may choose its own).
    pub fn feedback_kernel_in(&self, space: FeedbackSpace, a: usize, b: usize) -> f64 {
        match space {
            FeedbackSpace::Eigen => self.eigen.projector_kernel(a, b),
            FeedbackSpace::Kinetic => self.kinetic.dot(a, b),
        }
    }

    /// cos01 of two segments in the feedback space: `(1 + cos) / 2`, 0.5 when either is zero.
    pub fn feedback_cos01(&self, a: usize, b: usize) -> f64 {
        cos01_of(self.feedback_kernel(a, b), self.feedback_kernel(a, a), self.feedback_kernel(b, b))
    }
    /// S_seg(a -> b), from the table or computed on demand when the sparse form lacks it.
    pub fn s_seg(&self, a: usize, b: usize) -> f64 {
        match self.connectivity.get(a, b) {
            Some(v) => v as f64,
            None => {
                connectivity::s_seg_pair(&self.ends, a, &self.starts, b, self.settings.move_epsilon_m as f32) as f64
            }
        }
    }
}

/// `(1 + x.y / (|x| |y|)) / 2` from the products, clamped to [0, 1]; 0.5 when either norm is 0.
pub fn cos01_of(xy: f64, xx: f64, yy: f64) -> f64 {
    if xx <= 1e-30 || yy <= 1e-30 { 0.5 } else { (0.5 * (1.0 + xy / (xx.sqrt() * yy.sqrt()))).clamp(0.0, 1.0) }
}

/// Percentile ranks in [0, 1]: the average rank of each value (ties share it) over n - 1.
pub fn percentiles(values: &[f64]) -> Vec<f64> {
    let n = values.len();
    if n == 1 {
        return vec![0.5];
    }
    crate::util::stats::ranks(values).into_iter().map(|r| (r - 1.0) / (n - 1) as f64).collect()
}

/// `rel(q, m) = 1 - |P_music(q) - P_motion(m)|` (METHOD.md section 4), in [0, 1].
pub fn rel(music_percentile: f64, motion_percentile: f64) -> f64 {
    1.0 - (music_percentile - motion_percentile).abs()
}

/// A motion database and the feature tables computed from it, side by side. It reads as the
/// motion database (`Deref`), so a stage that needs only the motion takes `&MotionDatabase`
/// and is given `&Database` unchanged.
#[derive(Clone, Debug)]
pub struct Database {
    pub motion: MotionDatabase,
    pub features: FeatureTables,
}

impl std::ops::Deref for Database {
    type Target = MotionDatabase;
    fn deref(&self) -> &MotionDatabase {
        &self.motion
    }
}

impl Database {
    /// Computes the tables of `motion`.
    pub fn compute(motion: MotionDatabase, settings: &FeatureSettings) -> Database {
        let features = compute_tables(&motion, settings);
        Database { motion, features }
    }
    pub fn features(&self) -> &FeatureTables {
        &self.features
    }
}

/// Outcome of [`build_or_load`].
pub struct Built {
    pub db: Database,
    pub cache_hit: bool,
}

/// Loads the database at `db_path` with its feature tables if both are current for `inputs`
/// and `settings`, else builds and stores them ([`motion_db::build_or_load_with`]).
pub fn build_or_load(inputs: &BuildInputs, settings: &FeatureSettings, db_path: &Path) -> Result<Built, DatabaseError> {
    let derive = |db: &MotionDatabase| compute_tables(db, settings);
    let derived = motion_db::Derived {
        name: "features",
        settings_key: serde_json::to_string(settings).unwrap_or_default(),
        derive: &derive,
    };
    let b = motion_db::build_or_load_with(inputs, db_path, &derived)?;
    Ok(Built { db: Database { motion: b.db, features: b.derived }, cache_hit: b.cache_hit })
}

/// A database file's bytes with its feature tables, decoded (`path` names it in messages).
pub fn decode_database(bytes: &[u8], path: &Path) -> Result<Database, DatabaseError> {
    let (motion, features) = motion_db::decode_db(bytes, path)?;
    Ok(Database { motion, features })
}

/// Reads a database file with its feature tables.
pub fn read_database(path: &Path) -> Result<Database, DatabaseError> {
    let (motion, features) = motion_db::read_db(path)?;
    Ok(Database { motion, features })
}

/// Computes every feature table of a database.
pub fn compute_tables(db: &MotionDatabase, settings: &FeatureSettings) -> FeatureTables {
    let frames = body::BodyFrames::new(db, settings);
    let eigen = eigen::EigenTable::compute(db, &frames, settings.eigen_k);
    let kinetic = kinetic::KineticTable::compute(db, &frames);
    let intensity: Vec<f64> = db.segments.iter().map(|s| s.mean_intensity).collect();
    let (ends, starts) = frames.link_states(db);
    let eps = settings.move_epsilon_m as f32;
    let connectivity = if db.segments.len() > settings.dense_limit {
        Connectivity::sparse(&ends, &starts, settings.sparse_k, eps)
    } else {
        Connectivity::dense(&ends, &starts, eps)
    };
    FeatureTables {
        feature_joints: frames.joint_names.clone(),
        links: frames.links.iter().map(|l| (l.parent_name.clone(), l.child_name.clone(), l.beta)).collect(),
        eigen,
        kinetic,
        intensity_percentile: percentiles(&intensity),
        ends,
        starts,
        connectivity,
        measure: settings.measure,
        settings: settings.clone(),
        ranked: Default::default(),
        couple: Default::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_with_ties() {
        let p = percentiles(&[3.0, 1.0, 2.0, 2.0, 5.0]);
        assert_eq!(p, vec![0.75, 0.0, 0.375, 0.375, 1.0]);
        assert_eq!(rel(0.2, 0.7), 0.5);
    }
}
