//! D and Sim behind one trait, so that measures can be swapped and compared.

use serde::{Deserialize, Serialize};

use super::eigen::EigenTable;
use super::kinetic::KineticTable;

/// Which measure D and Sim come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeasureKind {
    /// The eigen-based measure (METHOD.md section 3).
    Eigen,
    /// Euclidean distance of z-scored kinetic features.
    Kinetic,
}

/// A dissimilarity D >= 0 and a similarity Sim in [0, 1] between segments.
pub trait SegmentMeasure: Send + Sync {
    fn name(&self) -> &'static str;
    /// Sim(a, b) in [0, 1], 1 for a == b, symmetric.
    fn sim(&self, a: usize, b: usize) -> f64;
    /// D(a, b) >= 0, 0 for a == b, symmetric.
    fn dist(&self, a: usize, b: usize) -> f64;
    /// The largest value D can take (for normalising to [0, 1]), if bounded.
    fn dist_bound(&self) -> Option<f64>;
}

pub struct EigenMeasure<'a> {
    table: &'a EigenTable,
}

impl<'a> EigenMeasure<'a> {
    pub fn new(table: &'a EigenTable) -> Self {
        Self { table }
    }
}

impl SegmentMeasure for EigenMeasure<'_> {
    fn name(&self) -> &'static str {
        "eigen"
    }
    fn sim(&self, a: usize, b: usize) -> f64 {
        if a == b { 1.0 } else { self.table.sim(a, b) }
    }
    fn dist(&self, a: usize, b: usize) -> f64 {
        if a == b { 0.0 } else { self.table.dist(a, b) }
    }
    fn dist_bound(&self) -> Option<f64> {
        Some(std::f64::consts::SQRT_2)
    }
}

/// D = Euclidean distance of z-scored kinetic features; Sim = exp(-(D / scale)^2 / 2) with the
/// database's median pairwise distance as the scale.
pub struct KineticMeasure<'a> {
    table: &'a KineticTable,
}

impl<'a> KineticMeasure<'a> {
    pub fn new(table: &'a KineticTable) -> Self {
        Self { table }
    }
}

impl SegmentMeasure for KineticMeasure<'_> {
    fn name(&self) -> &'static str {
        "kinetic"
    }
    fn sim(&self, a: usize, b: usize) -> f64 {
        let d = self.dist(a, b) / self.table.scale;
        (-0.5 * d * d).exp()
    }
    fn dist(&self, a: usize, b: usize) -> f64 {
        if a == b { 0.0 } else { self.table.euclidean(a, b) }
    }
    fn dist_bound(&self) -> Option<f64> {
        None
    }
}
