//! The pipeline benchmark: every speed target of the issues, measured on the real data once
//! each (`cargo bench --bench pipeline`), printed as a table and written to
//! `target/bench-pipeline.json`. Uses `../shared/data` when present, else the bundled sample.
//! Run it on a quiet machine: numbers are wall times.
//!
//! `cargo bench --bench pipeline -- render` (or `db`, `music`, `features`, `search`, `synth`,
//! `serve`)
//! runs one group.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use choreo::features::{self, Connectivity, FeatureTables};
use choreo::motion::database;

struct Row {
    group: &'static str,
    what: String,
    value: f64,
    unit: &'static str,
    target: String,
}

mod common;
use common::{root, shared};

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let r = f();
    (r, t.elapsed().as_secs_f64())
}

fn one_thread<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool").install(f)
}

fn build(motion: &Path, manifest: Option<&Path>, db_path: &Path) -> (choreo::features::Database, bool) {
    let b = choreo::features::build_or_load(&common::build_inputs(motion, manifest), &Default::default(), db_path)
        .expect("build");
    (b.db, b.cache_hit)
}

fn bench_db(rows: &mut Vec<Row>, dir: &Path) -> choreo::features::Database {
    let (motion, manifest) = common::motion_dir();
    let files = database::list_bvh_files(&motion).expect("list");
    // Parse + forward kinematics of every file, one core.
    let ((), parse_fk) = time(|| {
        one_thread(|| {
            for (p, _) in &files {
                let b = choreo::motion::bvh::read_bvh(p).expect("bvh");
                let _ = choreo::motion::skeleton::forward_kinematics(
                    &b.skeleton,
                    &b.channels,
                    b.frames,
                    1.0,
                    Default::default(),
                );
            }
        })
    });
    let frames: usize =
        files.iter().map(|(p, _)| choreo::motion::bvh::read_bvh(p).map(|b| b.frames).unwrap_or(0)).sum();
    rows.push(Row {
        group: "db",
        what: format!("parse + FK, {} files, {frames} frames (1 core)", files.len()),
        value: parse_fk,
        unit: "s",
        target: "bvhio 3.4 s/file, numpy 0.08 s/file".into(),
    });
    let db_path = dir.join("bench.choreodb");
    let ((db, hit), full) = time(|| one_thread(|| build(&motion, manifest.as_deref(), &db_path)));
    assert!(!hit);
    let stages = &db.timings_s;
    let motion_part = stages.get("import_fk").copied().unwrap_or(0.0)
        + stages.get("intensity").copied().unwrap_or(0.0)
        + stages.get("beats").copied().unwrap_or(0.0)
        + stages.get("segments").copied().unwrap_or(0.0);
    rows.push(Row {
        group: "db",
        what: "database build: parse, FK, beats, segments (1 core)".into(),
        value: motion_part,
        unit: "s",
        target: "< 1 s".into(),
    });
    rows.push(Row {
        group: "db",
        what: "database build including features and caching (1 core)".into(),
        value: full,
        unit: "s",
        target: String::new(),
    });
    let cache = median((0..5).map(|_| time(|| build(&motion, manifest.as_deref(), &db_path)).1).collect());
    rows.push(Row {
        group: "db",
        what: "database cache hit".into(),
        value: cache * 1e3,
        unit: "ms",
        target: "< 50 ms".into(),
    });
    db
}

/// librosa's time for a shipped track, as its reference file records it (`librosa_seconds`
/// in `../shared/reference/librosa/`, a run on the machine that made the references).
fn librosa_seconds(track: &Path) -> Option<f64> {
    let music = shared()?.join("music");
    let name = track.strip_prefix(&music).ok()?.to_string_lossy().replace('/', "__");
    let file = music.parent()?.parent()?.join("reference/librosa").join(format!("{name}.json"));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(file).ok()?).ok()?;
    v["librosa_seconds"].as_f64()
}

fn bench_music(rows: &mut Vec<Row>) {
    let tracks: Vec<PathBuf> = match shared() {
        Some(s) => {
            let mut v = Vec::new();
            for e in walk(&s.join("music")) {
                if matches!(e.extension().and_then(|x| x.to_str()), Some("ogg") | Some("mp3")) {
                    v.push(e);
                }
            }
            v.sort();
            v
        }
        None => vec![
            root().join("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"),
            root().join("data/music/hr-savino-caribbean.ogg"),
        ],
    };
    let mut times = Vec::new();
    let mut decode_times = Vec::new();
    let mut ratios = Vec::new();
    for t in &tracks {
        // Warm once (page cache), then the median of three, side by side: the whole analysis
        // (decoding on a second thread, overlapped with the rest on this one) and symphonia's
        // decoding with the mix to mono alone, the floor under the whole.
        let _ = choreo::music::analyze_file(t, &Default::default());
        let (mut s, mut d) = (Vec::new(), Vec::new());
        for _ in 0..3 {
            s.push(time(|| one_thread(|| choreo::music::analyze_file(t, &Default::default()).expect("analysis"))).1);
            d.push(time(|| one_thread(|| choreo::music::decode::decode_file(t).expect("decode"))).1);
        }
        let (s, d) = (median(s), median(d));
        let librosa = librosa_seconds(t).map_or(String::new(), |l| format!("; librosa {l:.3} s in the reference run"));
        rows.push(Row {
            group: "music",
            what: format!("analyze {} (decoding alone {:.3} s{librosa})", t.file_name().unwrap().to_string_lossy(), d),
            value: s,
            unit: "s",
            target: format!("whole / decode {:.2}", s / d),
        });
        times.push(s);
        decode_times.push(d);
        ratios.push(s / d);
    }
    rows.push(Row {
        group: "music",
        what: format!("median over {} tracks of whole analysis / decoding alone", tracks.len()),
        value: median(ratios),
        unit: "x",
        target: "<= 1.2".into(),
    });
    let m = median(times);
    rows.push(Row {
        group: "music",
        what: format!("median per track over {} tracks (decoding on a second thread)", tracks.len()),
        value: m,
        unit: "s",
        target: format!("<= 0.076 s (librosa 0.76 s warm): {:.1}x faster", 0.76 / m),
    });
    let d = median(decode_times);
    rows.push(Row {
        group: "music",
        what: "median per track, symphonia decoding alone (1 core)".into(),
        value: d,
        unit: "s",
        target: format!("{:.1}x librosa's whole analysis", 0.76 / d),
    });
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() { out.extend(walk(&p)) } else { out.push(p) }
        }
    }
    out
}

fn bench_features(rows: &mut Vec<Row>, db: &choreo::features::Database) -> FeatureTables {
    let t = db.features();
    let eps = t.settings.move_epsilon_m as f32;
    let (_, dense) = time(|| Connectivity::dense(&t.ends, &t.starts, eps));
    rows.push(Row {
        group: "features",
        what: format!("S_seg full table, {} segments ({} threads)", db.segments.len(), rayon::current_num_threads()),
        value: dense,
        unit: "s",
        target: "< 0.5 s on 2 cores".into(),
    });
    let (_, all) = time(|| features::compute_tables(db, &t.settings));
    rows.push(Row {
        group: "features",
        what: "all feature tables (eigen, kinetic, S_seg)".into(),
        value: all,
        unit: "s",
        target: String::new(),
    });
    let mut big = features::synthetic::synthetic_tables(t, 20_000, 1);
    let before = peak_rss_mb();
    let (c, sparse) = time(|| Connectivity::sparse(&big.ends, &big.starts, 64, eps));
    let after = peak_rss_mb();
    big.connectivity = c;
    rows.push(Row {
        group: "features",
        what: format!("S_seg top-64, 20,000 synthetic segments ({} threads)", rayon::current_num_threads()),
        value: sparse,
        unit: "s",
        target: "< 60 s".into(),
    });
    rows.push(Row {
        group: "features",
        what: "peak memory of the process during it".into(),
        value: after.max(before),
        unit: "MB",
        target: "< 2 GB".into(),
    });
    big
}

fn bench_search(rows: &mut Vec<Row>, db: &choreo::features::Database, big: &FeatureTables) {
    use choreo::search::{SearchSettings, Session};
    let settings = SearchSettings::default();
    for (name, tables) in [("salsa", db.features()), ("20,000 synthetic", big)] {
        let n = tables.intensity_percentile.len();
        let mut per_round = Vec::new();
        let mut per_record = Vec::new();
        let reps = if n > 5000 { 20 } else { 200 };
        for r in 0..reps {
            let mut s = Session::new(tables, &settings, (r as f64 * 0.13) % 1.0);
            // Round 3 of a session with likes (the full Eq. 1 + 3 with L non-empty).
            for _ in 0..3 {
                let c = s.propose();
                s.record(&c, &c[..1], &c[1..]);
            }
            let (c, dt) = time(|| s.propose());
            per_round.push(dt);
            // The feedback update that follows (Rocchio on the kernel: 6 new kernel rows).
            let (_, dt) = time(|| s.record(&c, &c[..1], &c[1..]));
            per_record.push(dt);
        }
        rows.push(Row {
            group: "search",
            what: format!("one round of 6, {name} ({n} segments)"),
            value: median(per_round) * 1e3,
            unit: "ms",
            target: if n > 5000 { "< 20 ms".into() } else { "< 1 ms".into() },
        });
        rows.push(Row {
            group: "search",
            what: format!("its feedback update, {name}"),
            value: median(per_record) * 1e3,
            unit: "ms",
            target: "".into(),
        });
    }
    // The learned feedback: one round (the model's update on a round's choices, then the next
    // 6 candidates) at round 3 of a session, beside Rocchio's above.
    let allowed = choreo::synthesis::allowed_segments(db, &Default::default(), Default::default()).expect("allowed");
    let bank = choreo::search::bank::bank_for(db, &allowed).expect("bank");
    let big_bank = std::sync::Arc::new(synthetic_bank(&bank, big.intensity_percentile.len(), 1));
    let settings = SearchSettings { feedback: choreo::search::FeedbackKind::Learned, ..Default::default() };
    for (name, tables, bank) in [("salsa", db.features(), bank.clone()), ("20,000 synthetic", big, big_bank)] {
        let n = tables.intensity_percentile.len();
        let reps = if n > 5000 { 20 } else { 100 };
        let mut per_round = Vec::new();
        for r in 0..reps {
            let mut s = Session::new(tables, &settings, (r as f64 * 0.13) % 1.0).with_learner(bank.clone());
            for _ in 0..3 {
                let c = s.propose();
                s.record(&c, &c[..1], &c[4..]);
            }
            let c = s.propose();
            let (_, dt) = time(|| {
                s.record(&c, &c[..1], &c[4..]);
                s.propose()
            });
            per_round.push(dt);
        }
        rows.push(Row {
            group: "search",
            what: format!("learned: update and next round of 6, {name} ({n} segments, bank of {})", bank.dim),
            value: median(per_round) * 1e3,
            unit: "ms",
            target: if n > 5000 { "< 50 ms".into() } else { "< 5 ms".into() },
        });
    }
}

/// A bank of `n` segments: the real bank's rows, tiled, each with a little noise (as the
/// synthetic feature tables tile the real ones).
fn synthetic_bank(real: &choreo::search::bank::FeatureBank, n: usize, seed: u64) -> choreo::search::bank::FeatureBank {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let d = real.dim;
    let mut scores = Vec::with_capacity(n * d);
    for k in 0..n {
        for &v in real.row(k % real.segments) {
            scores.push(v + (rng.random::<f64>() - 0.5) * 0.2);
        }
    }
    let mut tile = |dim: usize, row: &dyn Fn(usize) -> Vec<f64>| {
        let mut out = Vec::with_capacity(n * dim);
        for k in 0..n {
            for v in row(k % real.segments) {
                out.push(v + (rng.random::<f64>() - 0.5) * 0.02);
            }
        }
        out
    };
    let (r, l) = (real.system_dim, real.local_dim);
    let system = tile(r, &|m| real.system_row(m).to_vec());
    let local = tile(l, &|m| real.local_row(m).to_vec());
    choreo::search::bank::FeatureBank {
        segments: n,
        dim: d,
        scores,
        sd: real.sd.clone(),
        columns: Vec::new(),
        z: Vec::new(),
        explained: real.explained,
        system,
        system_dim: r,
        system_explained: real.system_explained,
        local,
        local_dim: l,
        local_explained: real.local_explained,
        local_length: real.local_length,
    }
}

fn bench_synth(rows: &mut Vec<Row>, db: &choreo::features::Database, big: &FeatureTables, dir: &Path) {
    use choreo::synthesis::{self, SearchProblem, Slot, SynthesisSettings};
    let track = match shared() {
        Some(s) => s.join("music/fretsonfire-songs-sectoid/war_of_freedom/song.ogg"),
        None => root().join("data/music/hr-savino-caribbean.ogg"),
    };
    let music = choreo::music::analyze_file(&track, &Default::default()).expect("music");
    let settings = SynthesisSettings::default();
    let fixed = BTreeMap::new();
    let secs = music.bars.last().map(|b| b.end_s - music.bars[0].start_s).unwrap_or(0.0);
    let search =
        median((0..5).map(|_| time(|| synthesis::plan(db, &music, &fixed, &settings).expect("plan")).1).collect());
    rows.push(Row {
        group: "synth",
        what: format!(
            "search, {:.0} s song ({} bars), salsa database, take runs capped at {}",
            secs,
            music.bars.len(),
            settings.max_take_run
        ),
        value: search * 1e3,
        unit: "ms",
        target: "< 50 ms (fairmotion: 127 s for 3 min)".into(),
    });
    let plain = SynthesisSettings { max_take_run: 0, ..settings.clone() };
    let search_plain =
        median((0..5).map(|_| time(|| synthesis::plan(db, &music, &fixed, &plain).expect("plan")).1).collect());
    rows.push(Row {
        group: "synth",
        what: "the same search without the cap (the paper's plain graph)".into(),
        value: search_plain * 1e3,
        unit: "ms",
        target: String::new(),
    });
    let whole = median(
        (0..3)
            .map(|_| {
                time(|| {
                    let (_, d) = synthesis::synthesize(db, &music, &fixed, &settings).expect("synth");
                    choreo::motion::bvh::write_bvh(&dir.join("bench.bvh"), &d.skeleton, d.frame_time_s, &d.channels)
                        .expect("bvh");
                })
                .1
            })
            .collect(),
    );
    rows.push(Row {
        group: "synth",
        what: "search + warping + blending + BVH writing".into(),
        value: whole,
        unit: "s",
        target: "< 0.5 s".into(),
    });
    let n = big.intensity_percentile.len();
    let slots: Vec<Slot> = (0..music.bars.len()).map(|_| Slot::Free((0..n).collect())).collect();
    let problem = SearchProblem {
        tables: big,
        slots,
        rel: None,
        rel_weight: 0.0,
        s_seg_floor: settings.s_seg_floor,
        forbid_adjacent_repeat: true,
        graph_k: settings.graph_k,
        variety: None,
        mirrored: Default::default(),
    };
    let (p, t20k) = time(|| problem.shortest_path().expect("path"));
    rows.push(Row {
        group: "synth",
        what: format!(
            "search, {} bars, 20,000 synthetic segments (top-k), {} edges",
            music.bars.len(),
            problem.edge_estimate()
        ),
        value: t20k,
        unit: "s",
        target: "< 2 s".into(),
    });
    let _ = p;
}

fn bench_render(rows: &mut Vec<Row>, db: &choreo::features::Database, dir: &Path) {
    use choreo::render::{self, RenderSettings};
    let music_path = root().join("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg");
    let music = choreo::music::analyze_file(&music_path, &Default::default()).expect("music");
    let (_, dance) = choreo::synthesis::synthesize(db, &music, &BTreeMap::new(), &Default::default()).expect("synth");
    let mut clip = render::dance_clip(&dance, &music, Some("bench".into()));
    clip.duration_s = 10.0;
    let mut adapter = String::new();
    for (w, h) in [(640u32, 360u32), (1280, 720)] {
        let s = RenderSettings { width: w, height: h, ..Default::default() };
        let r = render::render_clip(&clip, None, Path::new("/dev/null"), &s).expect("render");
        adapter = r.adapter.clone();
        rows.push(Row {
            group: "render",
            what: format!("render + readback {w}x{h}, {} frames", r.frames),
            value: r.frames as f64 / r.wall_s,
            unit: "fps",
            target: String::new(),
        });
        let out = dir.join(format!("bench_{w}x{h}.mp4"));
        let r = render::render_clip(&clip, Some(&music_path), &out, &s).expect("mp4");
        let matplotlib = if h == 360 { 11.0 } else { 25.0 };
        rows.push(Row {
            group: "render",
            what: format!("whole MP4 export {w}x{h}, 10 s, 300 frames"),
            value: r.wall_s,
            unit: "s",
            target: format!("matplotlib {matplotlib} s: {:.1}x faster (target 5x)", matplotlib / r.wall_s),
        });
        for (aa, name) in [
            (render::Antialias::None, "no anti-aliasing"),
            (render::Antialias::Fxaa, "FXAA"),
            (render::Antialias::Msaa4, "4x MSAA"),
        ] {
            let s2 = RenderSettings { antialias: aa, ..s.clone() };
            let r = render::render_clip(&clip, Some(&music_path), &out, &s2).expect("mp4");
            rows.push(Row {
                group: "render",
                what: format!("whole MP4 export {w}x{h} with {name}"),
                value: r.wall_s,
                unit: "s",
                target: format!("{:.1}x", matplotlib / r.wall_s),
            });
        }
    }
    rows.push(Row {
        group: "render",
        what: format!("adapter: {adapter}"),
        value: f64::NAN,
        unit: "",
        target: String::new(),
    });
}

/// The q-quantile of values (the project's own, interpolated, NaN left out).
fn quantile(v: Vec<f64>, q: f64) -> f64 {
    choreo::util::stats::quantile(&v, q)
}

/// `choreo serve` in this process on a free loopback port, on a ~3-minute song: the time to a
/// bar's 6 candidates, to a re-synthesis, and 50 concurrent clients of 100 requests each.
fn bench_serve(rows: &mut Vec<Row>, db: &choreo::features::Database, dir: &Path) {
    use serde_json::{Value, json};
    let track = match shared() {
        Some(s) => s.join("music/fretsonfire-songs-sectoid/war_of_freedom/song.ogg"),
        None => root().join("data/music/hr-savino-caribbean.ogg"),
    };
    let music = choreo::music::analyze_file(&track, &Default::default()).expect("music");
    let bars = music.bars.len();
    let secs = music.bars.last().map(|b| b.end_s - music.bars[0].start_s).unwrap_or(0.0);
    // The parts of a re-synthesis: the exact search, and the assembly at the page's rate.
    {
        let settings = choreo::synthesis::SynthesisSettings::default();
        let fixed = choreo::synthesis::fixed_bars([(bars / 3, 5usize)]);
        let t_plan = median(
            (0..5).map(|_| time(|| choreo::synthesis::plan(db, &music, &fixed, &settings).expect("plan")).1).collect(),
        );
        let p = choreo::synthesis::plan(db, &music, &fixed, &settings).expect("plan");
        // As the server does it: source frames decoded once; the page's dance straight to points.
        let decoded = choreo::synthesis::assemble::DecodedTakes::new(db, choreo::session::DECODED_BUDGET_BYTES);
        decoded.warm(db);
        let placements = choreo::synthesis::placements(&p, &music);
        let page_fps = choreo::render::poses::PAGE_FPS;
        let points = median(
            (0..5)
                .map(|_| {
                    time(|| {
                        choreo::synthesis::assemble::assemble_points(
                            db,
                            &placements,
                            page_fps,
                            settings.blend_window_s,
                            Some(&decoded),
                        )
                        .expect("assemble")
                    })
                    .1
                })
                .collect(),
        );
        let d = choreo::synthesis::assemble::assemble_points(
            db,
            &placements,
            page_fps,
            settings.blend_window_s,
            Some(&decoded),
        )
        .expect("assemble");
        let poses = median((0..5).map(|_| time(|| choreo::render::poses::of_points(&d)).1).collect());
        let json = median(
            (0..5)
                .map(|_| time(|| serde_json::to_vec(&choreo::render::poses::of_points(&d)).expect("json")).1)
                .collect(),
        ) - poses;
        let full = median(
            (0..5)
                .map(|_| {
                    time(|| {
                        choreo::synthesis::assemble::assemble_with(
                            db,
                            &placements,
                            settings.output_fps,
                            settings.blend_window_s,
                            Some(&decoded),
                        )
                        .expect("assemble")
                    })
                    .1
                })
                .collect(),
        );
        rows.push(Row {
            group: "serve",
            what: format!(
                "its parts: search {:.1} ms, the page's dance at \
            {page_fps} fps {:.1} ms, its poses {:.1} ms and their JSON {:.1} ms (the export's dance at {} fps \
            with channels {:.1} \
            ms)",
                t_plan * 1e3,
                points * 1e3,
                poses * 1e3,
                json * 1e3,
                settings.output_fps,
                full * 1e3
            ),
            value: f64::NAN,
            unit: "",
            target: String::new(),
        });
    }
    // A server in this process on a free port: `workers` requests computed at once (0: one per
    // core, the rest queued first come, first served; many: all at once, shared by the OS).
    let start = |workers: usize, name: &str| -> String {
        let library =
            choreo::session::Library::new(db.clone(), Default::default(), Default::default()).expect("library");
        let songs = choreo::serve::songs::Songs::open(
            std::sync::Arc::new(library),
            &track,
            Default::default(),
            None,
            dir.join("serve-songs").join(name),
            0,
        )
        .expect("songs");
        let options = choreo::serve::ServeOptions {
            host: "127.0.0.1".into(),
            port: 0,
            log_dir: dir.join("serve-logs").join(name),
            max_sessions: 4096,
            workers,
            evict_idle_s: 600.0,
            allow_hosts: Vec::new(),
            export_queue: 4,
            export_workers: 1,
            render: Default::default(),
        };
        let app = choreo::serve::App::new(songs, options).expect("app");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
            rt.block_on(choreo::serve::serve(app, move |a| tx.send(a).expect("send"))).expect("serve");
        });
        format!("http://{}", rx.recv().expect("bound"))
    };
    let url = start(0, "queued");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let one_url = start(cores, "queued-1");
    let shared_url = start(4096, "shared");
    let agent: ureq::Agent = ureq::Agent::config_builder().http_status_as_error(false).build().into();
    // (status, client ms, body)
    let call = |agent: &ureq::Agent, url: &str, method: &str, path: &str, body: Option<Value>| -> (u16, f64, Value) {
        let t0 = Instant::now();
        let r = match (method, body) {
            ("GET", _) => agent.get(&format!("{url}{path}")).call(),
            (_, Some(b)) => agent.post(&format!("{url}{path}")).send_json(b),
            (_, None) => agent.post(&format!("{url}{path}")).send_empty(),
        };
        match r {
            Ok(r) => {
                let status = r.status().as_u16();
                // Read every byte; decode only what a client needs next (not the dance's poses:
                // the load generator shares the server's cores and should cost it little).
                let bytes = r.into_body().with_config().limit(256 << 20).read_to_vec().unwrap_or_default();
                let v: Value = if path.ends_with("/dance") {
                    Value::Null
                } else if path.ends_with("/open") || path.ends_with("/more") {
                    // Only the candidates' ids (the poses skipped, not built).
                    #[derive(serde::Deserialize)]
                    struct Round {
                        candidates: Vec<Candidate>,
                        server_ms: f64,
                    }
                    #[derive(serde::Deserialize)]
                    struct Candidate {
                        segment: u64,
                    }
                    serde_json::from_slice::<Round>(&bytes).map_or(Value::Null, |r| {
                        let candidates: Vec<Value> =
                            r.candidates.iter().map(|c| json!({ "segment": c.segment })).collect();
                        json!({ "server_ms": r.server_ms, "candidates": candidates })
                    })
                } else {
                    serde_json::from_slice(&bytes).unwrap_or(Value::Null)
                };
                (status, t0.elapsed().as_secs_f64() * 1e3, v)
            }
            Err(_) => (0, t0.elapsed().as_secs_f64() * 1e3, Value::Null),
        }
    };
    let segs = |r: &Value| -> Vec<u64> {
        r["candidates"].as_array().map(|a| a.iter().filter_map(|c| c["segment"].as_u64()).collect()).unwrap_or_default()
    };
    // A bar's candidates: the first round of 40 bars, then a feedback round on each.
    let (_, _, st) = call(&agent, &url, "POST", "/api/sessions", None);
    let id = st["session"].as_str().expect("session").to_string();
    let (mut server, mut client) = (Vec::new(), Vec::new());
    let picks: Vec<usize> = (0..40).map(|i| i * bars / 40).collect();
    let mut shown = Vec::new();
    for &b in &picks {
        let (code, ms, r) = call(&agent, &url, "POST", &format!("/api/sessions/{id}/open"), Some(json!({ "bar": b })));
        assert_eq!(code, 200, "open {b}: {r}");
        server.push(r["server_ms"].as_f64().unwrap_or(f64::NAN));
        client.push(ms);
        shown.push((b, segs(&r)));
    }
    for (b, c) in &shown {
        call(
            &agent,
            &url,
            "POST",
            &format!("/api/sessions/{id}/judge"),
            Some(json!({"bar": b, "segment": c[0], "verdict": "like"})),
        );
        let (code, ms, r) = call(&agent, &url, "POST", &format!("/api/sessions/{id}/more"), Some(json!({ "bar": b })));
        assert_eq!(code, 200, "more {b}: {r}");
        server.push(r["server_ms"].as_f64().unwrap_or(f64::NAN));
        client.push(ms);
    }
    let n = server.len();
    rows.push(Row {
        group: "serve",
        what: format!(
            "a bar's 6 candidates with previews, server time p95 (p50 {:.1} ms), {n} clicks, {secs:.0} s song",
            quantile(server.clone(), 0.5)
        ),
        value: quantile(server, 0.95),
        unit: "ms",
        target: "< 150 ms".into(),
    });
    rows.push(Row {
        group: "serve",
        what: format!(
            "the same, at the client (loopback, read and its ids decoded) p95 (p50 {:.1} ms)",
            quantile(client.clone(), 0.5)
        ),
        value: quantile(client, 0.95),
        unit: "ms",
        target: String::new(),
    });
    // Re-synthesis: fix a candidate on each of 20 bars, one after another (more fixed each time).
    let (mut server, mut dance) = (Vec::new(), Vec::new());
    for (b, c) in shown.iter().step_by(2) {
        let (code, _, r) =
            call(&agent, &url, "POST", &format!("/api/sessions/{id}/fix"), Some(json!({"bar": b, "segment": c[1]})));
        assert_eq!(code, 200, "fix {b}: {r}");
        server.push(r["server_ms"].as_f64().unwrap_or(f64::NAN));
        let (_, ms, _) = call(&agent, &url, "GET", &format!("/api/sessions/{id}/dance"), None);
        dance.push(ms);
    }
    let n = server.len();
    rows.push(Row {
        group: "serve",
        what: format!(
            "re-synthesis after a fix, {secs:.0} s song ({bars} bars), server time p95 (p50 {:.1} ms), {n} fixes",
            quantile(server.clone(), 0.5)
        ),
        value: quantile(server, 0.95),
        unit: "ms",
        target: "< 300 ms".into(),
    });
    rows.push(Row {
        group: "serve",
        what: format!(
            "the whole dance's poses to the client (read, not decoded) p95 (p50 {:.1} ms)",
            quantile(dance.clone(), 0.5)
        ),
        value: quantile(dance, 0.95),
        unit: "ms",
        target: String::new(),
    });
    // Exports apart from the interactive path: a bar's candidates and a fix, one after another
    // on a fresh session, idle and then while four MP4 exports (the queue's default capacity)
    // wait and render; p99 at the client of each, against its idle p99 (target: within 2x).
    let cycle = |agent: &ureq::Agent, sid: &str, k: usize| -> (f64, f64) {
        let b = picks[k % picks.len()];
        let (code, open_ms, r) =
            call(agent, &url, "POST", &format!("/api/sessions/{sid}/open"), Some(json!({ "bar": b })));
        assert_eq!(code, 200, "open {b}: {r}");
        let c = segs(&r);
        let (code, fix_ms, r) = call(
            agent,
            &url,
            "POST",
            &format!("/api/sessions/{sid}/fix"),
            Some(json!({"bar": b, "segment": c[k % c.len()]})),
        );
        assert_eq!(code, 200, "fix {b}: {r}");
        (open_ms, fix_ms)
    };
    let fresh =
        || call(&agent, &url, "POST", "/api/sessions", None).2["session"].as_str().expect("session").to_string();
    let idle_sid = fresh();
    // As many idle cycles as loaded ones (a p99 over 60 samples is nearly their maximum, over
    // 200 the second largest: the two quantiles are only comparable over equal counts).
    const CYCLES: usize = 200;
    let idle: Vec<(f64, f64)> = (0..CYCLES).map(|k| cycle(&agent, &idle_sid, k)).collect();
    let exporting: Vec<String> = (0..4).map(|_| fresh()).collect();
    let jobs: Vec<(String, String)> = exporting
        .iter()
        .map(|sid| {
            let (code, _, v) = call(&agent, &url, "POST", &format!("/api/sessions/{sid}/export.mp4"), None);
            assert_eq!(code, 202, "export: {v}");
            (sid.clone(), v["job"].as_str().expect("job").to_string())
        })
        .collect();
    let busy_sid = fresh();
    let mut busy = Vec::new();
    let t_exports = Instant::now();
    let all_done = |agent: &ureq::Agent| {
        jobs.iter().all(|(sid, job)| {
            let (_, _, v) = call(agent, &url, "GET", &format!("/api/sessions/{sid}/exports/{job}"), None);
            v["state"] == "done" || v["state"] == "failed"
        })
    };
    let mut k = 0;
    while !all_done(&agent) {
        if busy.len() < CYCLES {
            busy.push(cycle(&agent, &busy_sid, k));
            k += 1;
        } else {
            std::thread::sleep(std::time::Duration::from_millis(200));
        }
    }
    let exports_s = t_exports.elapsed().as_secs_f64();
    for (name, pick) in [("a bar's candidates", 0usize), ("a fix", 1)] {
        let of = |v: &[(f64, f64)]| v.iter().map(|p| if pick == 0 { p.0 } else { p.1 }).collect::<Vec<f64>>();
        let (idle_p99, busy_p99) = (quantile(of(&idle), 0.99), quantile(of(&busy), 0.99));
        rows.push(Row {
            group: "serve",
            what: format!(
                "{name} while 4 MP4 exports wait and render (their {exports_s:.0} s), client p99 over {} (idle p99 {idle_p99:.1} ms over {}: {:.2}x)",
                busy.len(),
                idle.len(),
                busy_p99 / idle_p99
            ),
            value: busy_p99,
            unit: "ms",
            target: format!("< {:.0} ms (2x idle)", 2.0 * idle_p99),
        });
    }
    // Load: 50 clients at once, 100 requests each, as a page makes them: a session, then per bar
    // its candidates, two verdicts and the timeline, a feedback round every 3rd bar; in the
    // second mix also a fix and the new dance every 8th bar. The clients start together (all
    // make the same kind of request at the same moment: the worst case), or one every 20 ms
    // over the first second (a ramp, as load tests start); against the server that queues
    // requests for the cores and against one that runs them all at once.
    for (server_name, url) in [
        (format!("queued, {} at once (two per core, the default)", 2 * cores), url.clone()),
        (format!("queued, {cores} at once"), one_url.clone()),
        ("all at once".to_string(), shared_url.clone()),
    ] {
        for ramp in [false, true] {
            for fix_every in [None, Some(8usize)] {
                if !server_name.contains("default") && ramp {
                    continue;
                }
                let clients = 50;
                let t0 = Instant::now();
                let results: Vec<(Vec<f64>, usize, Vec<(&'static str, f64, f64)>)> = std::thread::scope(|scope| {
                    let handles: Vec<_> = (0..clients)
                        .map(|c| {
                            let call = &call;
                            let segs = &segs;
                            let url = url.clone();
                            scope.spawn(move || {
                                if ramp {
                                    std::thread::sleep(std::time::Duration::from_millis(20 * c as u64));
                                }
                                let agent: ureq::Agent =
                                    ureq::Agent::config_builder().http_status_as_error(false).build().into();
                                let mut lat = Vec::new();
                                let mut errors = 0;
                                // (request, when it started in s from the load's start, ms)
                                let mut by = Vec::new();
                                let mut note = |kind: &'static str, code: u16, ms: f64, lat: &mut Vec<f64>| {
                                    lat.push(ms);
                                    by.push((kind, t0.elapsed().as_secs_f64() - ms / 1e3, ms));
                                    if code != 200 {
                                        errors += 1;
                                    }
                                };
                                let (code, ms, st) = call(&agent, &url, "POST", "/api/sessions", None);
                                note("session", code, ms, &mut lat);
                                let id = st["session"].as_str().unwrap_or("none").to_string();
                                let mut k = 0usize;
                                while lat.len() < 100 {
                                    let b = (c * 7 + k * 3) % bars;
                                    let (code, ms, r) = call(
                                        &agent,
                                        &url,
                                        "POST",
                                        &format!("/api/sessions/{id}/open"),
                                        Some(json!({ "bar": b })),
                                    );
                                    note("open", code, ms, &mut lat);
                                    let cs = segs(&r);
                                    for (i, v) in ["like", "reject"].iter().enumerate() {
                                        if lat.len() < 100 && cs.len() > i {
                                            let (code, ms, _) = call(
                                                &agent,
                                                &url,
                                                "POST",
                                                &format!("/api/sessions/{id}/judge"),
                                                Some(json!({"bar": b, "segment": cs[i], "verdict": v})),
                                            );
                                            note("judge", code, ms, &mut lat);
                                        }
                                    }
                                    if lat.len() < 100 {
                                        let (code, ms, _) =
                                            call(&agent, &url, "GET", &format!("/api/sessions/{id}"), None);
                                        note("timeline", code, ms, &mut lat);
                                    }
                                    if k % 3 == 2 && lat.len() < 100 {
                                        let (code, ms, _) = call(
                                            &agent,
                                            &url,
                                            "POST",
                                            &format!("/api/sessions/{id}/more"),
                                            Some(json!({ "bar": b })),
                                        );
                                        note("more", code, ms, &mut lat);
                                    }
                                    if fix_every.is_some_and(|f| k % f == f - 1) && lat.len() < 99 && !cs.is_empty() {
                                        let (code, ms, _) = call(
                                            &agent,
                                            &url,
                                            "POST",
                                            &format!("/api/sessions/{id}/fix"),
                                            Some(json!({"bar": b, "segment": cs[0]})),
                                        );
                                        note("fix", code, ms, &mut lat);
                                        let (code, ms, _) =
                                            call(&agent, &url, "GET", &format!("/api/sessions/{id}/dance"), None);
                                        note("dance", code, ms, &mut lat);
                                    }
                                    k += 1;
                                }
                                (lat, errors, by)
                            })
                        })
                        .collect();
                    handles.into_iter().map(|h| h.join().expect("client")).collect()
                });
                let wall = t0.elapsed().as_secs_f64();
                let all: Vec<f64> = results.iter().flat_map(|(l, _, _)| l.iter().copied()).collect();
                let errors: usize = results.iter().map(|(_, e, _)| e).sum();
                // Which requests make the tail, and when.
                let by: Vec<(&str, f64, f64)> = results.iter().flat_map(|(_, _, b)| b.iter().copied()).collect();
                let mut kinds: Vec<&str> = by.iter().map(|b| b.0).collect();
                kinds.sort();
                kinds.dedup();
                let per: Vec<String> = kinds
                    .iter()
                    .map(|k| {
                        let v: Vec<f64> = by.iter().filter(|b| b.0 == *k).map(|b| b.2).collect();
                        format!("{k} p99 {:.0} ms (n {})", quantile(v.clone(), 0.99), v.len())
                    })
                    .collect();
                let mut slow = by.clone();
                slow.sort_by(|a, b| b.2.total_cmp(&a.2));
                let slow: Vec<String> =
                    slow.iter().take(8).map(|(k, at, ms)| format!("{k} at {at:.2} s: {ms:.0} ms")).collect();
                rows.push(Row {
                    group: "serve",
                    what: format!("  by request: {}; slowest: {}", per.join(", "), slow.join(", ")),
                    value: f64::NAN,
                    unit: "",
                    target: String::new(),
                });
                let total = all.len();
                rows.push(Row {
                    group: "serve",
                    what: format!(
                        "{clients} clients x 100 requests, {}, {}, server \
                    {server_name}: p99 latency (p50 {:.1} ms, max {:.0} ms; {total} requests in {wall:.1} s, \
                    {errors} errors)",
                        if ramp { "started over 1 s" } else { "started together" },
                        if fix_every.is_some() {
                            "with a fix and its dance every 8th bar"
                        } else {
                            "candidates, verdicts, rounds, timeline"
                        },
                        quantile(all.clone(), 0.5),
                        quantile(all.clone(), 1.0)
                    ),
                    value: quantile(all, 0.99),
                    unit: "ms",
                    target: "< 200 ms, no error".into(),
                });
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let want = |g: &str| args.is_empty() || args.iter().any(|a| a == g);
    let dir = tempfile::tempdir().expect("tempdir");
    let mut rows = Vec::new();
    let db = if want("db") {
        bench_db(&mut rows, dir.path())
    } else {
        let (motion, manifest) = common::motion_dir();
        build(&motion, manifest.as_deref(), &dir.path().join("bench.choreodb")).0
    };
    if want("music") {
        bench_music(&mut rows);
    }
    let big =
        if want("features") || want("search") || want("synth") { Some(bench_features(&mut rows, &db)) } else { None };
    if let Some(big) = &big {
        if want("search") {
            bench_search(&mut rows, &db, big);
        }
        if want("synth") {
            bench_synth(&mut rows, &db, big, dir.path());
        }
    }
    if want("render") {
        bench_render(&mut rows, &db, dir.path());
    }
    if want("serve") {
        bench_serve(&mut rows, &db, dir.path());
    }
    println!("\n| group | measurement | value | target |\n|---|---|---|---|");
    for r in &rows {
        let v = if r.value.is_nan() {
            String::new()
        } else if r.value >= 100.0 {
            format!("{:.0} {}", r.value, r.unit)
        } else {
            format!("{:.3} {}", r.value, r.unit)
        };
        println!("| {} | {} | {} | {} |", r.group, r.what, v, r.target);
    }
    let json: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| serde_json::json!({"group": r.group, "what": r.what, "value": r.value, "unit": r.unit, "target": r.target}))
        .collect();
    let host = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default();
    let data = if shared().is_some() { "../shared" } else { "bundled" };
    let doc = serde_json::json!({"cpu": host, "threads": rayon::current_num_threads(), "data": data, "rows": json});
    let out = root().join("target/bench-pipeline.json");
    let _ = choreo::util::write_atomic(&out, serde_json::to_string_pretty(&doc).unwrap_or_default().as_bytes());
    println!("\nwritten to {}", out.display());
}
