//! Synthetic databases for scaling measurements: the real segments replicated, with small
//! perturbations of their features, up to any size. The motion is the real one (replica `k`
//! of segment `s` plays segment `s`'s frames), so synthesis and measures run unchanged; only the
//! features differ, enough that no two replicas tie.

use glam::Vec3;
use rand::{Rng, SeedableRng};

use super::{Connectivity, FeatureTables, LinkStates};
use crate::motion::MotionDatabase;

/// A synthetic database of `n` segments: the real ones replicated with small perturbations.
pub fn synthetic_tables(t: &FeatureTables, n: usize, seed: u64) -> FeatureTables {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let real = t.ends.n;
    let links = t.ends.links();
    let mut noise = |s: f32| (rng.random::<f32>() - 0.5) * 2.0 * s;
    let mut ends = LinkStates::new(n, t.ends.beta.clone());
    let mut starts = LinkStates::new(n, t.starts.beta.clone());
    for k in 0..n {
        let src = k % real;
        for (from, to) in [(&t.ends, &mut ends), (&t.starts, &mut starts)] {
            let (v, w): (Vec<Vec3>, Vec<Vec3>) = (0..links)
                .map(|l| {
                    let (v, w) = from.get(src, l);
                    (
                        v + Vec3::new(noise(0.01), noise(0.01), noise(0.01)),
                        w + Vec3::new(noise(0.05), noise(0.05), noise(0.05)),
                    )
                })
                .unzip();
            to.set(k, &v, &w);
        }
    }
    let k = t.eigen.k;
    let dim = t.eigen.dim;
    let mut pairs = Vec::with_capacity(n);
    for s in 0..n {
        let src = s % real;
        let values: Vec<f64> = (0..k).map(|i| t.eigen.values[src * k + i] as f64).collect();
        let vectors: Vec<Vec<f64>> = (0..k)
            .map(|i| {
                let mut v: Vec<f64> = t.eigen.vector(src, i).iter().map(|&x| x as f64 + noise(0.02) as f64).collect();
                let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
                v.iter_mut().for_each(|a| *a /= norm);
                v
            })
            .collect();
        let total = values.iter().sum::<f64>() / t.eigen.explained.max(1e-9);
        pairs.push((values, vectors, total));
    }
    let eigen = super::eigen::EigenTable::from_pairs(pairs, k, dim);
    let kin_raw: Vec<f32> = (0..n)
        .flat_map(|s| t.kinetic.raw[(s % real) * t.kinetic.dim..(s % real + 1) * t.kinetic.dim].to_vec())
        .collect();
    let kinetic = super::kinetic::KineticTable::from_raw(kin_raw, t.kinetic.dim);
    let intensity: Vec<f64> = (0..n).map(|s| t.intensity_percentile[s % real] + noise(0.01) as f64).collect();
    FeatureTables {
        feature_joints: t.feature_joints.clone(),
        links: t.links.clone(),
        eigen,
        kinetic,
        intensity_percentile: super::percentiles(&intensity),
        connectivity: Connectivity::Dense { n: 0, values: Vec::new().into() },
        ends,
        starts,
        measure: t.measure,
        settings: t.settings.clone(),
        ranked: Default::default(),
        couple: Default::default(),
    }
}

/// The database with `n` segments: segment `k` is a copy of real segment `k % real` with the
/// features of [`synthetic_tables`]; the connectivity is left empty (compute it with
/// [`Connectivity::sparse`] or [`Connectivity::dense`]).
pub fn synthetic_database(db: &super::Database, n: usize, seed: u64) -> super::Database {
    let real = db.segments.len();
    let features = synthetic_tables(db.features(), n, seed);
    let segments = (0..n).map(|k| crate::motion::Segment { id: k, ..db.segments[k % real].clone() }).collect();
    let motion = MotionDatabase {
        segments,
        name: format!("{} x{:.1} (synthetic)", db.name, n as f64 / real.max(1) as f64),
        ..db.motion.clone()
    };
    super::Database { motion, features }
}
