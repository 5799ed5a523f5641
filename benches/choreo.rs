//! The criterion harness: one module per stage of the pipeline (music analysis, database
//! build, the S_seg table, a search round, synthesis, rendering, the measures), on the real
//! data (`../shared/data` when present, else the bundled sample), with seeded inputs.
//!
//!   cargo bench --bench choreo                 # everything
//!   cargo bench --bench choreo -- metrics/     # one stage
//!
//! The issues' whole-pipeline targets, each with its peer, are in `benches/pipeline.rs`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use choreo::motion::database::BuildInputs;
use choreo::music::MusicAnalysis;
use criterion::{Criterion, criterion_group, criterion_main};

mod common;
use common::{root, shared};

/// The motion folder and its manifest: the full salsa set when present, else the sample.
fn motion_inputs() -> BuildInputs {
    let (motion, manifest) = common::motion_dir();
    common::build_inputs(&motion, manifest.as_deref())
}

fn db() -> &'static choreo::features::Database {
    static DB: OnceLock<choreo::features::Database> = OnceLock::new();
    DB.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        choreo::features::build_or_load(&motion_inputs(), &Default::default(), &dir.path().join("bench.choreodb"))
            .expect("database")
            .db
    })
}

/// A 3-minute song: war_of_freedom when `../shared` is there, else the bundled Caribbean track.
fn song_path() -> PathBuf {
    match shared() {
        Some(s) => s.join("music/fretsonfire-songs-sectoid/war_of_freedom/song.ogg"),
        None => root().join("data/music/hr-savino-caribbean.ogg"),
    }
}

fn song() -> &'static MusicAnalysis {
    static SONG: OnceLock<MusicAnalysis> = OnceLock::new();
    SONG.get_or_init(|| choreo::music::analyze_file(&song_path(), &Default::default()).expect("music"))
}

mod music {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let mut g = c.benchmark_group("music");
        g.sample_size(10);
        let path = root().join("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg");
        g.bench_function("decode_resample_vibe_ace", |b| {
            b.iter(|| choreo::music::decode::load_mono(&path).expect("decode"))
        });
        let audio = choreo::music::decode::load_mono(&path).expect("decode");
        g.bench_function("analysis_vibe_ace_decoded", |b| {
            b.iter(|| {
                choreo::music::analyze_samples(&audio, &path, String::new(), &Default::default()).expect("analysis")
            })
        });
        g.bench_function("analyze_file_vibe_ace", |b| {
            b.iter(|| choreo::music::analyze_file(&path, &Default::default()).expect("analysis"))
        });
        g.finish();
    }
}

mod database_build {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let mut g = c.benchmark_group("database");
        g.sample_size(10);
        let inputs = motion_inputs();
        g.bench_function("build_no_cache", |b| {
            b.iter(|| {
                let dir = tempfile::tempdir().expect("tempdir");
                choreo::features::build_or_load(&inputs, &Default::default(), &dir.path().join("b.choreodb"))
                    .expect("build")
                    .db
                    .segments
                    .len()
            })
        });
        let one = inputs
            .motion_dir
            .read_dir()
            .expect("motion dir")
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .find(|p| p.to_string_lossy().contains(".bvh"))
            .expect("a BVH file");
        g.bench_function("read_bvh+fk_one_take", |b| {
            b.iter(|| {
                let f = choreo::motion::bvh::read_bvh(&one).expect("bvh");
                choreo::motion::skeleton::forward_kinematics(
                    &f.skeleton,
                    &f.channels,
                    f.frames,
                    1.0,
                    Default::default(),
                )
                .len()
            })
        });
        g.finish();
    }
}

mod s_seg {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let t = db().features();
        let mut g = c.benchmark_group("s_seg");
        g.sample_size(20);
        g.bench_function(format!("dense_{}_segments", db().segments.len()), |b| {
            b.iter(|| choreo::features::Connectivity::dense(&t.ends, &t.starts, 1e-3))
        });
        g.bench_function(format!("top64_{}_segments", db().segments.len()), |b| {
            b.iter(|| choreo::features::Connectivity::sparse(&t.ends, &t.starts, 64, 1e-3))
        });
        let big = choreo::features::synthetic::synthetic_tables(t, 5000, 7);
        g.sample_size(10);
        g.bench_function("top64_5000_synthetic", |b| {
            b.iter(|| choreo::features::Connectivity::sparse(&big.ends, &big.starts, 64, 1e-3))
        });
        g.finish();
    }
}

mod search {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let settings = choreo::search::SearchSettings::default();
        let t = db().features();
        // Round 3 of a seeded session with likes (Eq. 1 and 3 with a non-empty L).
        let session = || {
            let mut s = choreo::search::Session::new(t, &settings, 0.4);
            for _ in 0..2 {
                let c = s.propose();
                s.record(&c, &c[..1], &c[1..]);
            }
            s
        };
        let mut s = session();
        c.bench_function("search/round3_salsa", |b| b.iter(|| s.propose()));
        // The feedback update after a round: Rocchio on the kernel (6 new kernel rows).
        c.bench_function("search/record_salsa", |b| {
            b.iter_batched(
                || {
                    let mut s = session();
                    let c = s.propose();
                    (s, c)
                },
                |(mut s, c)| s.record(&c, &c[..1], &c[1..]),
                criterion::BatchSize::LargeInput,
            )
        });
        let big = choreo::features::synthetic::synthetic_tables(t, 20_000, 3);
        let mut s = choreo::search::Session::new(&big, &settings, 0.4);
        for _ in 0..2 {
            let c = s.propose();
            s.record(&c, &c[..1], &c[1..]);
        }
        c.bench_function("search/round3_20000_synthetic", |b| b.iter(|| s.propose()));
    }
}

mod synthesis {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let settings = choreo::synthesis::SynthesisSettings::default();
        let mut g = c.benchmark_group("synthesis");
        g.sample_size(10);
        g.bench_function("plan_3min", |b| {
            b.iter(|| choreo::synthesis::plan(db(), song(), &BTreeMap::new(), &settings).expect("plan"))
        });
        g.bench_function("synthesize_3min", |b| {
            b.iter(|| choreo::synthesis::synthesize(db(), song(), &BTreeMap::new(), &settings).expect("synthesize"))
        });
        g.finish();
    }
}

mod render {
    use super::*;
    pub fn bench(c: &mut Criterion) {
        let (_, dance) =
            choreo::synthesis::synthesize(db(), song(), &BTreeMap::new(), &Default::default()).expect("synthesize");
        let mut clip = choreo::render::dance_clip(&dance, song(), Some("bench".into()));
        clip.duration_s = 2.0;
        let settings = choreo::render::RenderSettings { width: 640, height: 360, ..Default::default() };
        let mut g = c.benchmark_group("render");
        g.sample_size(10);
        g.bench_function("60_frames_640x360_discarded", |b| {
            b.iter(|| {
                choreo::render::render_clip(&clip, None, Path::new("/dev/null"), &settings).expect("render").frames
            })
        });
        // The CPU stages after readback, on a raw 720p frame (alpha = geometry mask).
        use choreo::render::{gpu, post, scene};
        let (w, h) = (1280usize, 720usize);
        let actors = scene::prepare(&clip.actors, 30.0, 60);
        let path = scene::camera_path(&actors, w as f32 / h as f32, choreo::render::CameraMode::Follow);
        let mut renderer =
            gpu::SceneRenderer::new(gpu::Gpu::new().expect("adapter"), w as u32, h as u32, 1).expect("renderer");
        let ticket = renderer
            .submit(&[scene::build_view(&actors, &path, 30, [0, 0, w as u32, h as u32], true)])
            .expect("submit");
        let mut raw = Vec::new();
        renderer.read(ticket, &mut raw).expect("read");
        let (mut out, mut scratch, mut yuv) = (Vec::new(), post::FxaaScratch::default(), Vec::new());
        g.sample_size(50);
        g.bench_function("fxaa_1280x720", |b| b.iter(|| post::fxaa(&raw, w, h, &mut out, &mut scratch)));
        g.bench_function("yuv420p_1280x720", |b| b.iter(|| post::rgba_to_yuv420p(&raw, w, h, &mut yuv)));
        g.finish();
    }
}

mod metrics {
    use super::*;
    use choreo::metrics::{self, evaluate};
    pub fn bench(c: &mut Criterion) {
        let settings = metrics::MetricsSettings::default();
        let (_, dance) =
            choreo::synthesis::synthesize(db(), song(), &BTreeMap::new(), &Default::default()).expect("synthesize");
        let reference = evaluate::Reference::of(db(), &settings);
        let map = evaluate::joint_map(db(), &settings);
        let mut g = c.benchmark_group("metrics");
        g.sample_size(20);
        // Every measure of a 3-minute dance: its body by FK, both Beat Align Scores, PFC, foot
        // skating, kinetic and geometric features, FID and Div against the database.
        g.bench_function("all_measures_3min_dance", |b| {
            b.iter(|| {
                let body = evaluate::dance_body(&dance, map).expect("body");
                let (mut m, k, geo) =
                    metrics::measure_with_clips(&body, dance.start_s, &song().beats_s, "music", &settings);
                m.distributions = reference.score(&k, &geo, m.fps, &settings);
                m
            })
        });
        g.finish();
    }
}

criterion_group!(
    benches,
    music::bench,
    database_build::bench,
    s_seg::bench,
    search::bench,
    synthesis::bench,
    render::bench,
    metrics::bench
);
criterion_main!(benches);
