//! Criterion benchmarks of the pipeline's inner steps, one module per stage, on the bundled
//! data (seeded, deterministic inputs). The whole-pipeline targets are in `benches/pipeline.rs`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sample_db() -> choreo::motion::MotionDatabase {
    let motion = root().join("data/motion/cmu-salsa-sample");
    let (m, mp) = choreo::motion::database::resolve_manifest(&motion, None).unwrap();
    let inputs = choreo::motion::database::BuildInputs { motion_dir: motion, manifest: m, manifest_path: mp, settings: Default::default(), features: Default::default(), independent: false };
    let dir = tempfile::tempdir().unwrap();
    choreo::motion::database::build_or_load(&inputs, &dir.path().join("b.choreodb")).unwrap().db
}

mod motion {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let path = root().join("data/motion/cmu-salsa-sample/60_01_scaled.bvh.gz");
        c.bench_function("motion/read_bvh_gz+fk", |b| {
            b.iter(|| {
                let f = choreo::motion::bvh::read_bvh(&path).unwrap();
                choreo::motion::skeleton::forward_kinematics(&f.skeleton, &f.channels, f.frames, 1.0, Default::default())
            })
        });
    }
}

mod music {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let path = root().join("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg");
        let mut g = c.benchmark_group("music");
        g.sample_size(10);
        g.bench_function("analyze_vibe_ace", |b| b.iter(|| choreo::music::analyze_file(&path, &Default::default()).unwrap()));
        g.finish();
    }
}

mod features {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let db = sample_db();
        let t = db.features();
        c.bench_function("features/s_seg_dense_sample", |b| b.iter(|| choreo::features::Connectivity::dense(&t.ends, &t.starts, 1e-3)));
    }
}

mod search {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let db = sample_db();
        let settings = choreo::search::SearchSettings::default();
        c.bench_function("search/one_round_sample", |b| {
            b.iter(|| {
                let s = choreo::search::Session::new(db.features(), &settings, 0.4);
                s.propose()
            })
        });
    }
}

mod synthesis {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let db = sample_db();
        let music = choreo::music::analyze_file(&root().join("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"), &Default::default()).unwrap();
        let settings = choreo::synthesis::SynthesisSettings::default();
        let mut g = c.benchmark_group("synthesis");
        g.sample_size(20);
        g.bench_function("plan_vibe_ace", |b| b.iter(|| choreo::synthesis::plan(&db, &music, &BTreeMap::new(), &settings).unwrap()));
        g.bench_function("synthesize_vibe_ace", |b| b.iter(|| choreo::synthesis::synthesize(&db, &music, &BTreeMap::new(), &settings).unwrap()));
        g.finish();
    }
}

criterion_group!(benches, motion::bench, music::bench, features::bench, search::bench, synthesis::bench);
criterion_main!(benches);
