//! Segment features on the real shipped takes: the eigen measure's axioms (Sim(a,a) = 1,
//! symmetry, ranges, D = sqrt(2 - 2 Sim)), S_seg's range, invariance of D and Sim to moving and
//! turning a dancer on the floor and to playing it at another tempo (built end to end through
//! BVH files and the database), and the rank of each segment's true successor.

mod common;

use std::path::Path;
use std::sync::OnceLock;

use choreo::features::body::BodyFrames;
use choreo::features::eigen::segment_matrix;
use choreo::features::inspect::inspect;
use choreo::motion::bvh::{bvh_text, read_bvh};
use choreo::motion::database::{BuildInputs, MotionSettings, resolve_manifest};
use choreo::motion::skeleton::{Channel, Pose, euler_angles_deg, local_transform};
use glam::{DQuat, DVec3};

fn build(dir: &Path, manifest: Option<&Path>, db_path: &Path) -> choreo::features::Database {
    let (manifest, manifest_path) = resolve_manifest(dir, manifest).unwrap();
    let inputs = BuildInputs {
        motion_dir: dir.to_owned(),
        manifest,
        manifest_path,
        settings: MotionSettings::default(),
        database: Default::default(),
        independent: false,
    };
    choreo::features::build_or_load(&inputs, &Default::default(), db_path).unwrap_or_else(|e| panic!("{e}")).db
}

/// The bundled sample's database, built once for every test in this file.
fn bundled() -> &'static choreo::features::Database {
    static DB: OnceLock<choreo::features::Database> = OnceLock::new();
    DB.get_or_init(|| {
        // Kept in memory; the file (and its folder) go when `tmp` drops.
        let tmp = tempfile::tempdir().unwrap();
        build(&common::repo("data/motion/cmu-salsa-sample"), None, &tmp.path().join("sample.choreodb"))
    })
}

#[test]
fn eigen_sim_and_d_obey_their_axioms_on_the_bundled_database() {
    let db = bundled();
    let t = db.features();
    let m = t.measure();
    let n = db.segments.len();
    assert!(n > 100, "{n} segments");
    assert_eq!(m.name(), "eigen");
    assert_eq!(m.dist_bound(), Some(std::f64::consts::SQRT_2));
    let w: f64 = t.eigen.weights.iter().sum();
    assert!((w - 1.0).abs() < 1e-9, "weights sum to {w}");
    let mut sims = Vec::new();
    for a in 0..n {
        assert_eq!(m.sim(a, a), 1.0);
        assert_eq!(m.dist(a, a), 0.0);
        // The table itself (not the a == b shortcut) gives 1 for a segment with itself.
        assert!((t.eigen.sim(a, a) - 1.0).abs() < 1e-5, "segment {a}: table Sim(a,a) = {}", t.eigen.sim(a, a));
        for b in 0..n {
            let s = m.sim(a, b);
            let d = m.dist(a, b);
            assert!((0.0..=1.0).contains(&s), "Sim({a},{b}) = {s}");
            assert_eq!(s, m.sim(b, a), "Sim({a},{b}) is not symmetric");
            assert_eq!(d, m.dist(b, a), "D({a},{b}) is not symmetric");
            assert!((d - (2.0 - 2.0 * s).max(0.0).sqrt()).abs() < 1e-12, "D({a},{b}) = {d}, Sim {s}");
            assert!((0.0..=std::f64::consts::SQRT_2 + 1e-12).contains(&d), "D({a},{b}) = {d}");
            if a < b {
                sims.push(s);
            }
        }
    }
    // The measure discriminates: Sim is spread out, not constant.
    let mean = sims.iter().sum::<f64>() / sims.len() as f64;
    let sd = (sims.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / sims.len() as f64).sqrt();
    let lo = sims.iter().cloned().fold(1.0, f64::min);
    eprintln!("Sim over {} pairs: mean {mean:.3}, sd {sd:.3}, min {lo:.3}", sims.len());
    assert!(sd > 0.02 && lo < 0.8, "Sim hardly varies: mean {mean}, sd {sd}, min {lo}");
}

/// The stored eigenpairs against an independent computation: the test builds each sampled
/// segment's covariance itself and finds its top-k subspace by subspace iteration (no nalgebra,
/// no `top_eigenpairs`); every stored pair must satisfy C v = lambda v, the vectors must be
/// orthonormal, the values sorted, and their sum must be the top-k sum the iteration finds
/// (so they are the top k, not any k).
#[test]
fn stored_eigenpairs_are_those_of_the_segment_covariances() {
    let db = bundled();
    let t = db.features();
    let body = BodyFrames::new(db, &t.settings);
    assert_eq!(body.joint_names, t.feature_joints);
    let dim = 3 * body.joint_names.len();
    assert_eq!(t.eigen.dim, dim);
    let k = t.eigen.k;
    for seg in (0..db.segments.len()).step_by(13) {
        let (x, rows) = segment_matrix(db, &body, seg);
        let s = &db.segments[seg];
        assert_eq!(rows, s.end_frame - s.start_frame);
        let c = covariance(&x, rows, dim);
        let apply =
            |v: &[f64]| -> Vec<f64> { (0..dim).map(|a| (0..dim).map(|b| c[a * dim + b] * v[b]).sum()).collect() };
        let values: Vec<f64> = (0..k).map(|i| t.eigen.values[seg * k + i] as f64).collect();
        let vectors: Vec<Vec<f64>> =
            (0..k).map(|i| t.eigen.vector(seg, i).iter().map(|&v| v as f64).collect()).collect();
        let scale = values[0];
        assert!(scale > 0.0, "segment {seg}: no variance");
        for i in 0..k {
            let cv = apply(&vectors[i]);
            let residual = cv.iter().zip(&vectors[i]).map(|(a, b)| (a - values[i] * b).powi(2)).sum::<f64>().sqrt();
            assert!(
                residual <= 2e-3 * scale,
                "segment {seg} pair {i}: |C v - lambda v| = {residual:.2e} (lambda_0 {scale:.2e})"
            );
            for j in 0..=i {
                let dot: f64 = vectors[i].iter().zip(&vectors[j]).map(|(a, b)| a * b).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-3, "segment {seg}: <v{i}, v{j}> = {dot}");
            }
            if i > 0 {
                assert!(values[i] <= values[i - 1], "segment {seg}: values not sorted");
            }
        }
        let top = top_k_sum(&apply, dim, k);
        let stored: f64 = values.iter().sum();
        assert!(
            (stored - top).abs() <= 1e-3 * top,
            "segment {seg}: stored top-{k} sum {stored:.6e}, subspace iteration {top:.6e}"
        );
    }
}

/// The sample covariance (rows - 1), row-major `dim x dim`.
fn covariance(x: &[f32], rows: usize, dim: usize) -> Vec<f64> {
    let mean: Vec<f64> =
        (0..dim).map(|d| (0..rows).map(|r| x[r * dim + d] as f64).sum::<f64>() / rows as f64).collect();
    let mut c = vec![0.0; dim * dim];
    for r in 0..rows {
        for a in 0..dim {
            let da = x[r * dim + a] as f64 - mean[a];
            for b in 0..dim {
                c[a * dim + b] += da * (x[r * dim + b] as f64 - mean[b]);
            }
        }
    }
    c.iter().map(|v| v / (rows - 1) as f64).collect()
}

/// The sum of the top `k` eigenvalues of a symmetric PSD operator, by orthogonal (subspace)
/// iteration with Gram-Schmidt: the trace of V^T C V once V spans the top-k subspace.
fn top_k_sum(apply: &dyn Fn(&[f64]) -> Vec<f64>, dim: usize, k: usize) -> f64 {
    let mut v: Vec<Vec<f64>> =
        (0..k).map(|i| (0..dim).map(|d| (((i + 1) * (d + 3)) as f64 * 0.7).sin()).collect()).collect();
    let mut trace = 0.0;
    for _ in 0..3000 {
        let mut w: Vec<Vec<f64>> = v.iter().map(|x| apply(x)).collect();
        for i in 0..k {
            for j in 0..i {
                let d: f64 = w[i].iter().zip(&w[j]).map(|(a, b)| a * b).sum();
                let wj = w[j].clone();
                w[i].iter_mut().zip(&wj).for_each(|(a, b)| *a -= d * b);
            }
            let n = w[i].iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-300);
            w[i].iter_mut().for_each(|a| *a /= n);
        }
        let next: f64 = w.iter().map(|x| apply(x).iter().zip(x).map(|(a, b)| a * b).sum::<f64>()).sum();
        v = w;
        if (next - trace).abs() <= 1e-12 * next.abs() {
            return next;
        }
        trace = next;
    }
    trace
}

#[test]
fn connectivity_lies_in_its_range_and_favours_true_successors() {
    let db = bundled();
    let t = db.features();
    let n = db.segments.len();
    assert!(t.connectivity.is_dense());
    let mut all = Vec::with_capacity(n * n);
    for a in 0..n {
        let row = t.connectivity.row(a);
        assert_eq!(row.len(), n);
        for (b, v) in row {
            assert!(v.is_finite() && (-1.0..=2.0).contains(&v), "S_seg({a},{b}) = {v}");
            assert_eq!(t.s_seg(a, b), v as f64);
            all.push(v as f64);
        }
    }
    all.sort_by(f64::total_cmp);
    let median = all[all.len() / 2];
    let succ: Vec<f64> = (0..n).filter_map(|a| db.true_successor(a).map(|b| t.s_seg(a, b))).collect();
    assert!(succ.len() > 100);
    let succ_mean = succ.iter().sum::<f64>() / succ.len() as f64;
    eprintln!(
        "S_seg: min {:.3}, median {median:.3}, max {:.3}; true successors mean {succ_mean:.3}",
        all[0],
        all[all.len() - 1]
    );
    assert!(all[all.len() - 1] - all[0] > 0.5, "S_seg hardly varies");
    assert!(succ_mean > median, "true successors ({succ_mean}) should join better than the median pair ({median})");
}

#[test]
fn true_successors_rank_high_on_the_bundled_database() {
    let r = inspect(bundled());
    println!(
        "bundled: successor median rank {:.1} over {} segments ({:.0}% in the top 5)",
        r.successor_median_rank,
        r.successors,
        100.0 * r.successor_top5
    );
    assert_eq!(r.segments, bundled().segments.len());
    assert!(r.successors > 100);
    assert!(r.successor_median_rank <= 5.0, "median rank {}", r.successor_median_rank);
}

#[test]
fn true_successors_rank_high_on_the_full_salsa_database() {
    let dir = common::repo("../shared/data/motion/cmu-salsa");
    if !dir.is_dir() {
        eprintln!("note: {} is missing: skipping", dir.display());
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let db = build(&dir, Some(&common::repo("configs/datasets/cmu-salsa.toml")), &tmp.path().join("full.choreodb"));
    assert_eq!(db.takes.len(), 22);
    let r = inspect(&db);
    println!(
        "full salsa: successor median rank {:.1} over {} segments of {} ({:.0}% in the top 5)",
        r.successor_median_rank,
        r.successors,
        r.segments,
        100.0 * r.successor_top5
    );
    assert!(r.successors > 300);
    assert!(r.successor_median_rank <= 5.0, "median rank {}", r.successor_median_rank);
    assert_feedback_agrees_with_sim(&r, "full salsa");
}

/// METHOD.md section 4: cos01 in the feedback space must rank segment pairs as Sim does.
fn assert_feedback_agrees_with_sim(r: &choreo::features::inspect::InspectReport, what: &str) {
    println!(
        "{what}: Spearman(cos01, Sim) over {} pairs: {:?}",
        r.feedback_sim_pairs, r.feedback_sim_spearman_by_space
    );
    assert_eq!(r.feedback_space, "eigen");
    assert!(r.feedback_sim_spearman >= 0.8, "{what}: {}", r.feedback_sim_spearman);
    // The signed, z-scored vectors used before did not (kept only as this comparison).
    let old = r.feedback_sim_spearman_by_space["eigen_signed_zscored"];
    assert!(old < 0.5, "{what}: the old vectors agree with Sim ({old})?");
    assert_eq!(r.feedback_sim_pairs, r.segments * (r.segments - 1) / 2);
}

#[test]
fn the_feedback_space_ranks_pairs_as_sim_on_the_bundled_database() {
    let r = inspect(bundled());
    assert_feedback_agrees_with_sim(&r, "bundled sample");
    // And independently of inspect: a hand computation of cos01 for a few pairs matches the
    // kernel's explicit feature map (weighted projectors, sign-free).
    let t = bundled().features();
    let e = &t.eigen;
    for (a, b) in [(0, 1), (3, 40), (10, 77)] {
        let f = |m: usize| -> Vec<f64> {
            (0..e.k)
                .flat_map(|i| {
                    let u = e.vector(m, i).to_vec();
                    let w = e.weights[i].sqrt();
                    (0..e.dim).flat_map(move |x| {
                        let u = u.clone();
                        (0..u.len()).map(move |y| w * u[x] as f64 * u[y] as f64)
                    })
                })
                .collect()
        };
        let (fa, fb) = (f(a), f(b));
        let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
        let cos = 0.5 * (1.0 + dot(&fa, &fb) / (dot(&fa, &fa) * dot(&fb, &fb)).sqrt());
        // Exact where the segments have no tied eigenvalues; close otherwise.
        assert!((t.feedback_cos01(a, b) - cos).abs() < 0.05, "pair ({a}, {b}): {} vs {cos}", t.feedback_cos01(a, b));
    }
}

// ---------------------------------------------------------------------------------------------
// Invariance, end to end
// ---------------------------------------------------------------------------------------------

const YAW_DEG: f64 = 40.0;
const SHIFT: [f64; 3] = [1.5, 0.0, -0.8];
const SLOW: f64 = 1.25;

/// The root's channels with its world transform moved: `T' = Ry T + shift`, `R' = Ry R`.
fn move_and_turn(skel: &choreo::motion::skeleton::Skeleton, channels: &[f32]) -> Vec<f32> {
    let nc = skel.num_channels;
    let root = &skel.joints[0];
    let ry = DQuat::from_rotation_y(YAW_DEG.to_radians());
    let rot_axes: Vec<_> =
        root.channels.iter().filter_map(|c| if let Channel::Rotation(a) = c { Some(*a) } else { None }).collect();
    assert_eq!(rot_axes.len(), 3);
    let offset = DVec3::from_array(root.offset);
    let mut out = channels.to_vec();
    for f in 0..channels.len() / nc {
        let frame = &channels[f * nc..(f + 1) * nc];
        let (t, r) = local_transform(root, frame);
        let t2 = ry * t + DVec3::from_array(SHIFT) - offset;
        let angles = euler_angles_deg(ry * r, &rot_axes);
        let mut k = 0;
        for (i, c) in root.channels.iter().enumerate() {
            out[f * nc + root.first_channel + i] = match c {
                Channel::Position(a) => t2.dot(a.unit()) as f32,
                Channel::Rotation(_) => {
                    k += 1;
                    angles[k - 1] as f32
                }
            };
        }
    }
    out
}

/// The take played `SLOW` times slower: frame i' samples source frame i' / SLOW, rotations by
/// slerp, translations linearly.
fn time_stretch(skel: &choreo::motion::skeleton::Skeleton, channels: &[f32]) -> Vec<f32> {
    let nc = skel.num_channels;
    let n = channels.len() / nc;
    let m = ((n - 1) as f64 * SLOW).floor() as usize + 1;
    let pose = |f: usize| skel.pose_from_channels(&channels[f * nc..(f + 1) * nc]);
    let mut out = Vec::with_capacity(m * nc);
    for i in 0..m {
        let s = i as f64 / SLOW;
        let f0 = (s.floor() as usize).min(n - 2);
        let u = s - f0 as f64;
        let (a, b) = (pose(f0), pose(f0 + 1));
        let p = Pose {
            translations: a.translations.iter().zip(&b.translations).map(|(x, y)| x.lerp(*y, u)).collect(),
            rotations: a.rotations.iter().zip(&b.rotations).map(|(x, y)| x.slerp(*y, u).normalize()).collect(),
        };
        skel.channels_from_pose(&p, &mut out);
    }
    out
}

fn write_beats(path: &Path, beats: &[f64]) {
    let text: String = beats.iter().map(|b| format!("{b:.6}\n")).collect();
    std::fs::write(path, format!("# beats, seconds from frame 0\n{text}")).unwrap();
}

#[test]
fn d_and_sim_ignore_where_and_how_fast_a_segment_is_danced() {
    let sample = bundled();
    let source = sample.takes.iter().find(|t| t.name() == "60_01_scaled.bvh.gz").unwrap();
    let file = read_bvh(&common::repo("data/motion/cmu-salsa-sample/60_01_scaled.bvh.gz")).unwrap();
    let skel = &file.skeleton;
    let nc = skel.num_channels;
    // Drop the start-up frames here, as the sample's manifest does, so that the bundled take's
    // detected beats (seconds from its first kept frame) hold for the copies' frame 0.
    let trim = source.trimmed_frames;
    let base = file.channels[trim * nc..].to_vec();
    assert_eq!(base.len() / nc, source.frames);
    assert_eq!(base[..], source.channels[..]);
    let ft = source.frame_time_s;
    let beats = source.beats_s.clone();

    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("motion");
    std::fs::create_dir(&dir).unwrap();
    let moved = move_and_turn(skel, &base);
    let slow = time_stretch(skel, &base);
    for (name, ch) in [("orig", &base), ("moved", &moved), ("slow", &slow)] {
        std::fs::write(dir.join(format!("{name}.bvh")), bvh_text(skel, ft, ch)).unwrap();
    }
    write_beats(&dir.join("orig.beats.txt"), &beats);
    write_beats(&dir.join("moved.beats.txt"), &beats);
    write_beats(&dir.join("slow.beats.txt"), &beats.iter().map(|b| b * SLOW).collect::<Vec<_>>());
    std::fs::write(
        dir.join("manifest.toml"),
        "[dataset]\nname = \"invariance\"\nheight_m = 1.70\ntrim_start_frames = 0\ntempo_hint_bpm = [100.0, 220.0]\n\
         [[file]]\nmatch = \"orig.bvh\"\nbeats_file = \"orig.beats.txt\"\n\
         [[file]]\nmatch = \"moved.bvh\"\nbeats_file = \"moved.beats.txt\"\n\
         [[file]]\nmatch = \"slow.bvh\"\nbeats_file = \"slow.beats.txt\"\n",
    )
    .unwrap();

    let db = build(&dir, None, &tmp.path().join("inv.choreodb"));
    assert!(db.skipped.is_empty(), "{:?}", db.skipped);
    let take = |name: &str| db.takes.iter().position(|t| t.path == name).unwrap();
    let (o, mv, sl) = (take("orig.bvh"), take("moved.bvh"), take("slow.bvh"));
    for i in [o, mv, sl] {
        assert_eq!(db.takes[i].beat_source, choreo::motion::beats::BeatSource::Sidecar);
    }
    // The copies really differ: the moved root is elsewhere, the slow one longer and slower.
    let nj = db.takes[o].joints();
    let root_o = db.takes[o].frame_positions(0)[0];
    let root_m = db.takes[mv].frame_positions(0)[0];
    assert!((root_o - root_m).length() > 1.0, "the moved copy's root is at {root_m}, the original's at {root_o}");
    assert_eq!(db.takes[o].positions.len(), source.positions.len());
    assert_eq!(db.takes[sl].frames, ((source.frames - 1) as f64 * SLOW).floor() as usize + 1);
    assert!(
        (db.takes[sl].tempo_bpm * SLOW - db.takes[o].tempo_bpm).abs() < 0.5,
        "slow {} vs {}",
        db.takes[sl].tempo_bpm,
        db.takes[o].tempo_bpm
    );
    // The moved copy is the original, rigidly moved: every joint, every frame (f32 text precision).
    let ry = glam::Quat::from_rotation_y(YAW_DEG.to_radians() as f32);
    let scale = db.takes[mv].unit_scale as f32;
    let shift = glam::Vec3::new(SHIFT[0] as f32, SHIFT[1] as f32, SHIFT[2] as f32) * scale;
    let mut worst = 0.0f32;
    for f in (0..db.takes[o].frames).step_by(97) {
        for j in 0..nj {
            let want = ry * db.takes[o].frame_positions(f)[j] + shift;
            worst = worst.max((db.takes[mv].frame_positions(f)[j] - want).length());
        }
    }
    assert!(worst < 1e-3, "moved copy off a rigid motion by {worst} m");
    // The slowed copy is the original on a 1.25x timeline: frame 5m is source frame 4m exactly
    // (no interpolation there), and halfway frames lie between their neighbours.
    let mut worst = 0.0f32;
    for m4 in (0..db.takes[o].frames).step_by(4 * 23) {
        for j in 0..nj {
            worst =
                worst.max((db.takes[sl].frame_positions(m4 / 4 * 5)[j] - db.takes[o].frame_positions(m4)[j]).length());
        }
    }
    assert!(worst < 1e-3, "slowed copy off the original by {worst} m at shared instants");

    let segs_of = |take: usize| -> Vec<&choreo::motion::Segment> {
        db.segments.iter().filter(|s| s.take.index() == take).collect()
    };
    let (so, sm, ss) = (segs_of(o), segs_of(mv), segs_of(sl));
    assert!(so.len() >= 15, "{} segments", so.len());
    assert_eq!(so.len(), sm.len());
    assert_eq!(so.len(), ss.len());
    let m = db.features().measure();
    let mut worst_sim: f64 = 1.0;
    let mut worst_d: f64 = 0.0;
    let mut other_d = Vec::new();
    println!("segment  Sim(moved)  D(moved)  Sim(slow)  D(slow)");
    for k in 0..so.len() {
        let (a, b, c) = (so[k], sm[k], ss[k]);
        assert_eq!(a.first_beat, b.first_beat);
        assert_eq!(a.first_beat, c.first_beat);
        assert_eq!((a.start_frame, a.end_frame), (b.start_frame, b.end_frame));
        let len_ratio = (c.end_frame - c.start_frame) as f64 / (a.end_frame - a.start_frame) as f64;
        assert!((len_ratio - SLOW).abs() < 0.05, "segment {k}: slow copy has {len_ratio}x the frames");
        let (s1, d1, s2, d2) = (m.sim(a.id, b.id), m.dist(a.id, b.id), m.sim(a.id, c.id), m.dist(a.id, c.id));
        println!("{k:>7}  {s1:>10.5}  {d1:>8.5}  {s2:>9.5}  {d2:>7.5}");
        worst_sim = worst_sim.min(s1).min(s2);
        worst_d = worst_d.max(d1).max(d2);
        for j in [k + 1, k + 3] {
            if j < so.len() {
                other_d.push(m.dist(a.id, so[j].id));
            }
        }
    }
    // Where a copy fell short, show why: each eigenvector of the original against the copy's.
    let e = &db.features().eigen;
    let k = (0..so.len()).max_by(|&x, &y| m.dist(so[x].id, ss[x].id).total_cmp(&m.dist(so[y].id, ss[y].id))).unwrap();
    let (a, c) = (so[k].id, ss[k].id);
    let show = |seg: usize| (0..e.k).map(|i| format!("{:.4}", e.values[seg * e.k + i])).collect::<Vec<_>>().join(" ");
    let dots = (0..e.k)
        .map(|i| format!("{:.3}", e.vector(a, i).iter().zip(e.vector(c, i)).map(|(x, y)| x * y).sum::<f32>()))
        .collect::<Vec<_>>()
        .join(" ");
    println!(
        "worst slowed segment {k}: eigenvalues {} (original) vs {} (slowed); <u_i, u_i'> {dots}; weights {:?}",
        show(a),
        show(c),
        e.weights.iter().map(|w| (w * 1000.0).round() / 1000.0).collect::<Vec<_>>()
    );
    let other_mean = other_d.iter().sum::<f64>() / other_d.len() as f64;
    println!(
        "worst Sim {worst_sim:.5}, worst D {worst_d:.5}; D between different segments of the take: mean {other_mean:.3}"
    );
    assert!(worst_sim > 0.99, "Sim of a segment and its moved or slowed copy fell to {worst_sim}");
    assert!(worst_d < 0.1, "D of a segment and its moved or slowed copy rose to {worst_d}");
    // And the measure still tells different segments apart.
    assert!(
        other_mean > 3.0 * worst_d,
        "D between different segments ({other_mean}) is not well above copies' ({worst_d})"
    );
}
