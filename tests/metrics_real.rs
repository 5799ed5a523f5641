//! The dance measures on the real data: the CLI's JSON, the joint map (end sites as toes, a
//! clear error for a map that does not fit), the upstream-quirks switch, the originals against
//! their own beats and off-beats, and the measures table of an experiment's data.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use choreo::metrics::{self, JointMap, MetricsSettings, evaluate};
use choreo::motion::skeleton::{PointRef, forward_kinematics_points, forward_kinematics_with_end_sites};
use common::*;

/// The kinetic feature clips of `n` random dances of the sample over a track.
fn random_kinetic_clips(
    music: &choreo::music::MusicAnalysis,
    label: &str,
    n: usize,
    s: &MetricsSettings,
) -> Vec<Vec<f32>> {
    let db = sample_db();
    let map = evaluate::joint_map(db, s);
    let mut clips = Vec::new();
    for r in choreo::metrics::measures::random_dances(db, map, label, music, &Default::default(), n) {
        let (d, b) = r.expect("a random dance");
        clips.extend(metrics::measure_with_clips(&b, d.start_s, &music.beats_s, "music", s).1);
    }
    clips
}

fn choreo(cache: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_choreo"))
        .arg("--cache-dir")
        .arg(cache)
        .args(args)
        .output()
        .expect("the binary runs")
}

#[test]
fn metrics_json_has_every_measure_with_fps_and_clip_length() {
    let cache = tempfile::tempdir().unwrap();
    let bvh = sample_motion().join("60_01_scaled.bvh.gz");
    let out =
        choreo(cache.path(), &["metrics", bvh.to_str().unwrap(), "--music", vibe_ace().to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for key in [
        "bas_motion_to_music",
        "bas_music_to_motion",
        "pfc",
        "foot_skating_ratio",
        "fps",
        "clip_s",
        "bas_sigma_s",
        "pfc_fps",
        "pfc_clip_s",
        "upstream_quirks",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    // The manifest beside the file applies: 60 fps (the file says 120), 12 frames trimmed.
    assert_eq!(v["fps"].as_f64(), Some(60.0));
    let frames = v["frames"].as_f64().unwrap();
    assert!((v["clip_s"].as_f64().unwrap() - frames / 60.0).abs() < 1e-9);
    assert!(v["music_beats"].as_u64().unwrap() > 50, "{}", v["music_beats"]);
    for key in ["bas_motion_to_music", "bas_music_to_motion", "foot_skating_ratio"] {
        let x = v[key].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&x), "{key} = {x}");
    }
    assert!(v["pfc"].as_f64().unwrap() > 0.0 && v["pfc_fps"].as_f64() == Some(30.0));
    assert_eq!(v["kinetic"].as_array().unwrap().len(), 57);
    assert_eq!(v["geometric"].as_array().unwrap().len(), 32);
    assert_eq!(v["beats_source"].as_str().map(|s| s.starts_with("music")), Some(true));
    // The text form prints sigma and the PFC's fps beside the numbers.
    let out = choreo(cache.path(), &["metrics", bvh.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("sigma 0.050 s") && text.contains("at 30 fps") && text.contains("its own detected beats"),
        "{text}"
    );
}

#[test]
fn quirks_switch_changes_the_kinetic_acceleration_and_says_so() {
    let cache = tempfile::tempdir().unwrap();
    let bvh = sample_motion().join("61_02_scaled.bvh.gz");
    let run = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["metrics", bvh.to_str().unwrap(), "--json"];
        args.extend_from_slice(extra);
        let out = choreo(cache.path(), &args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let (plain, quirks) = (run(&[]), run(&["--upstream-quirks"]));
    assert_eq!((plain["upstream_quirks"].as_bool(), quirks["upstream_quirks"].as_bool()), (Some(false), Some(true)));
    let k = |v: &serde_json::Value, i: usize| v["kinetic"][i].as_f64().unwrap();
    // Energies agree; the head's acceleration term (part 4: index 14) differs by orders.
    assert!((k(&plain, 12) - k(&quirks, 12)).abs() < 1e-3 * k(&plain, 12).abs().max(1e-6));
    assert!(k(&quirks, 14) > 10.0 * k(&plain, 14), "{} vs {}", k(&quirks, 14), k(&plain, 14));
    // Beat scores do not depend on the switch.
    assert_eq!(plain["bas_motion_to_music"], quirks["bas_motion_to_music"]);
}

#[test]
fn a_joint_map_that_does_not_fit_names_the_part() {
    let cache = tempfile::tempdir().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let manifest = dir.path().join("m.toml");
    std::fs::write(&manifest, "[joint_map]\nl_toe = [\"LeftToeBase\"]\n").unwrap();
    let bvh = sample_motion().join("60_01_scaled.bvh.gz");
    let out = choreo(cache.path(), &["metrics", bvh.to_str().unwrap(), "--manifest", manifest.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("60_01_scaled.bvh.gz") && err.contains("l_toe (tried LeftToeBase)") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn toes_are_end_sites_placed_like_the_full_forward_kinematics() {
    let db = sample_db();
    let t = &db.takes[0];
    let skel = &db.skeletons[t.skeleton];
    let parts = JointMap::default().resolve(skel).expect("the salsa skeleton fits the default map");
    let nj = skel.num_joints();
    assert!(parts.l_toe >= nj && parts.r_toe >= nj, "the salsa toes are end sites");
    let (all, parents) = forward_kinematics_with_end_sites(skel, &t.channels, t.frames, t.unit_scale, t.up_axis);
    let ends: Vec<usize> = (0..nj).filter(|&j| skel.joints[j].end_site.is_some()).collect();
    let refs = [PointRef::Joint(parts.l_ankle), PointRef::EndSite(ends[parts.l_toe - nj])];
    let few = forward_kinematics_points(skel, &t.channels, t.frames, t.unit_scale, t.up_axis, &refs);
    let stride = parents.len();
    for f in (0..t.frames).step_by(97) {
        assert!((few[2 * f] - all[f * stride + parts.l_ankle]).length() < 1e-5);
        assert!((few[2 * f + 1] - all[f * stride + parts.l_toe]).length() < 1e-5);
    }
    // The toe is in front of and below the ankle in a standing frame, about a foot's length.
    let d = all[parts.l_toe] - all[parts.l_ankle];
    assert!((0.08..0.3).contains(&d.length()), "{d:?}");
}

#[test]
fn original_takes_align_with_their_own_beats_better_than_with_the_offbeats() {
    let db = sample_db();
    let s = MetricsSettings::default();
    let map = evaluate::joint_map(db, &s);
    let (mut on, mut off) = (0.0, 0.0);
    for t in &db.takes {
        let b = evaluate::take_body(db, t, map).expect("body");
        on += metrics::body_beat_alignment(&b, 0.0, &t.beats_s, &s).motion_to_music;
        off += metrics::body_beat_alignment(&b, 0.0, &evaluate::offbeats(&t.beats_s), &s).motion_to_music;
    }
    let n = db.takes.len() as f64;
    assert!(on / n > off / n, "own beats {:.3} vs off-beats {:.3}", on / n, off / n);
}

#[test]
fn measures_table_covers_the_database_the_synthesized_and_random_dances() {
    let db = sample_db();
    let s = MetricsSettings::default();
    let reference = evaluate::Reference::of(db, &s);
    let mut music = BTreeMap::new();
    music.insert(vibe_ace(), ("vibe_ace".to_string(), analysis(&vibe_ace())));
    let table = choreo::metrics::measures::compute(db, &reference, &music, &Default::default(), &s, 2);
    assert!(table.skipped.is_empty(), "{:?}", table.skipped);
    let count = |g: &str| table.rows.iter().filter(|r| r.group == g).count();
    assert_eq!((count("database"), count("synthesized"), count("random")), (db.takes.len(), 1, 2));
    for r in &table.rows {
        let m = &r.measures;
        assert!(m.pfc.is_finite() && m.pfc >= 0.0 && (0.0..=1.0).contains(&m.foot_skating_ratio), "{r:?}");
        assert!(m.music_beats > 0 && m.pfc_clips > 0 && m.feature_clips > 0, "{r:?}");
    }
    // Set-level scores for every group, on the same reference; the database scored against
    // itself has the reference's own diversity.
    for g in ["database", "synthesized", "random"] {
        let d = table
            .groups
            .iter()
            .find(|x| x.group == g)
            .and_then(|x| x.distributions.as_ref())
            .unwrap_or_else(|| panic!("no scores for {g}"));
        let (k, geo) = (d.kinetic.as_ref().unwrap(), d.geometric.as_ref().unwrap());
        assert!(k.fid.is_finite() && k.fid >= 0.0 && geo.fid.is_finite() && k.div > 0.0 && geo.div > 0.0, "{g}: {d:?}");
        if g == "database" {
            assert!(k.fid < 1e-6 && (k.div - k.div_reference).abs() < 1e-9, "{d:?}");
        }
    }
    let dir = tempfile::tempdir().unwrap();
    choreo::report::measures::write(&table, dir.path(), &s).unwrap();
    let md = std::fs::read_to_string(dir.path().join("measures.md")).unwrap();
    assert!(
        md.contains("**database**") && md.contains("sigma 0.05 s") && md.contains("at 30 fps on 5 s clips"),
        "{md}"
    );
    assert!(dir.path().join("measures.parquet").is_file());
    // The sample's takes come in couples: a couple dance per track, measured beside a random
    // couple sequence and the captured couples, in the table and in measures.md.
    assert_eq!(table.couples.len(), 1, "one couple dance for the one track");
    let (track, c) = &table.couples[0];
    assert_eq!(track, "vibe_ace");
    assert!(c.dance.frames > 1000 && c.random.frames == c.dance.frames, "{c:?}");
    assert!(c.dance.distance_p50_m > 0.2 && c.dance.distance_p50_m < 3.0, "{c:?}");
    assert!(c.captured.pairs > 0, "{c:?}");
    assert!(md.contains("### Couples") && md.contains("| vibe_ace |"), "{md}");
    let couples = std::fs::read_to_string(dir.path().join("couples.csv")).unwrap();
    assert!(couples.lines().count() == 3 && couples.contains("interpenetration_share"), "{couples}");
}

/// FID on real clips (random dances of the sample against the database's own clips) agrees
/// with an independent implementation written here: z-scores by the reference set, then
/// `|mu_a - mu_b|^2 + tr S_a + tr S_b - 2 sum_i sqrt(lambda_i(S_a S_b))` with the eigenvalues
/// of the (non-symmetric) product from a general Schur decomposition, where the library takes
/// symmetric square roots. Div is checked the same way, and both sets differ (FID > 0).
#[test]
fn fid_and_div_on_real_clips_agree_with_an_independent_implementation() {
    let db = sample_db();
    let s = MetricsSettings::default();
    let reference = evaluate::Reference::of(db, &s);
    let eval = random_kinetic_clips(&analysis(&vibe_ace()), "fid-test", 4, &s);
    assert!(eval.len() >= 10 && reference.kinetic.len() >= 10, "{} and {} clips", eval.len(), reference.kinetic.len());
    let lib = choreo::metrics::fid::score(&eval, &reference.kinetic).expect("scores");

    // Independent: z-score by the reference's mean and population deviation.
    let dim = reference.kinetic[0].len();
    let n_ref = reference.kinetic.len() as f64;
    let mu: Vec<f64> = (0..dim).map(|k| reference.kinetic.iter().map(|r| r[k] as f64).sum::<f64>() / n_ref).collect();
    let sd: Vec<f64> = (0..dim)
        .map(|k| (reference.kinetic.iter().map(|r| (r[k] as f64 - mu[k]).powi(2)).sum::<f64>() / n_ref).sqrt())
        .collect();
    let z = |rows: &[Vec<f32>]| -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(rows.len(), dim, |i, k| {
            if sd[k] > 1e-6 { (rows[i][k] as f64 - mu[k]) / sd[k] } else { 0.0 }
        })
    };
    let (a, b) = (z(&eval), z(&reference.kinetic));
    let stats = |m: &nalgebra::DMatrix<f64>| {
        let mean = m.row_mean();
        let centred = nalgebra::DMatrix::from_fn(m.nrows(), m.ncols(), |i, k| m[(i, k)] - mean[k]);
        let cov = centred.transpose() * &centred / (m.nrows() - 1) as f64;
        (mean, cov)
    };
    let ((ma, ca), (mb, cb)) = (stats(&a), stats(&b));
    let product = &ca * &cb;
    let cross: f64 = product.complex_eigenvalues().iter().map(|l| l.re.max(0.0).sqrt()).sum();
    let fid = ((&ma - &mb).norm_squared() + ca.trace() + cb.trace() - 2.0 * cross).max(0.0);
    println!(
        "FID_k of {} random-dance clips against {} database clips: library {:.6}, independent {fid:.6}",
        eval.len(),
        reference.kinetic.len(),
        lib.fid
    );
    assert!(fid > 1.0, "random dances are not the database: FID {fid}");
    assert!((lib.fid - fid).abs() <= 1e-6 * fid.max(1.0) + 1e-6, "library FID {} vs independent {fid}", lib.fid);
    let div = |m: &nalgebra::DMatrix<f64>| {
        let mut sum = 0.0;
        let mut pairs = 0.0;
        for i in 0..m.nrows() {
            for j in i + 1..m.nrows() {
                sum += (m.row(i) - m.row(j)).norm();
                pairs += 1.0;
            }
        }
        sum / pairs
    };
    assert!(
        (lib.div - div(&a)).abs() < 1e-9 * div(&a) && (lib.div_reference - div(&b)).abs() < 1e-9 * div(&b),
        "Div {} / {} vs {} / {}",
        lib.div,
        lib.div_reference,
        div(&a),
        div(&b)
    );
}

/// At equal counts the estimate does not drift with the group's size: the same random dances'
/// clips, as a group of all of them and as a group of a third of them, scored at one count,
/// give FID, KID and Div intervals that overlap; and FID itself does drift with the count (why
/// the counts must be equal), while KID at two counts still overlaps.
#[test]
fn scores_at_equal_counts_do_not_drift_with_the_group_size() {
    let db = sample_db();
    let s = MetricsSettings::default();
    let reference = evaluate::Reference::of(db, &s);
    let clips = random_kinetic_clips(&analysis(&vibe_ace()), "equal-count", 9, &s);
    assert!(clips.len() >= 60, "{} clips", clips.len());
    let small = &clips[..clips.len() / 3];
    let n = small.len() / 2;
    let big = choreo::metrics::fid::score_at(&clips, &reference.kinetic, n, 300, 1).unwrap();
    let sub = choreo::metrics::fid::score_at(small, &reference.kinetic, n, 300, 2).unwrap();
    assert_eq!((big.clips, sub.clips), (n, n));
    assert!(big.fid.overlaps(&sub.fid), "FID {:?} vs {:?}", big.fid, sub.fid);
    assert!(big.kid.overlaps(&sub.kid), "KID {:?} vs {:?}", big.kid, sub.kid);
    assert!(big.div.overlaps(&sub.div), "Div {:?} vs {:?}", big.div, sub.div);
    // KID is unbiased: at a quarter of the clips its draws' range still holds its value on all.
    let few = choreo::metrics::fid::score_at(&clips, &reference.kinetic, clips.len() / 4, 300, 3).unwrap();
    let all = choreo::metrics::fid::score_at(&clips, &reference.kinetic, clips.len(), 1, 4).unwrap();
    assert!(
        few.kid.lo <= all.kid.mean && all.kid.mean <= few.kid.hi,
        "KID at {} clips {:?} vs at {} {:.4}",
        few.clips,
        few.kid,
        all.clips,
        all.kid.mean
    );
}

/// The measures table's groups are all scored at one clip count, with FID, KID and Div
/// intervals, and the count is printed.
#[test]
fn the_measures_table_scores_every_group_at_one_count() {
    let db = sample_db();
    let s = MetricsSettings { subsamples: 50, ..Default::default() };
    let reference = evaluate::Reference::of(db, &s);
    let mut music = BTreeMap::new();
    music.insert(vibe_ace(), ("vibe_ace".to_string(), analysis(&vibe_ace())));
    let table = choreo::metrics::measures::compute(db, &reference, &music, &Default::default(), &s, 1);
    let counts: Vec<usize> =
        table.groups.iter().map(|g| g.kinetic_equal.as_ref().map(|e| e.clips).unwrap_or(0)).collect();
    assert!(
        counts.len() == 3 && counts.iter().all(|&c| c == table.equal_clips && c >= 2),
        "{counts:?} vs {}",
        table.equal_clips
    );
    let smallest = table.groups.iter().filter_map(|g| g.kinetic_equal.as_ref()).map(|e| e.group_clips).min().unwrap();
    assert_eq!(table.equal_clips, (smallest / 2).max(2));
    for g in &table.groups {
        let e = g.kinetic_equal.as_ref().unwrap();
        assert!(
            e.fid.lo <= e.fid.mean && e.fid.mean <= e.fid.hi && e.kid.mean.is_finite() && e.div.mean > 0.0,
            "{}: {e:?}",
            g.group
        );
    }
    let md = choreo::report::measures::markdown(&table, &s);
    assert!(md.contains(&format!("{} of ", table.equal_clips)) && md.contains("KID_k"), "{md}");
}

/// The junction measure sees what the blend removes: on real music, a dance assembled without a
/// blend has more junctions above the database's own p99 angular-velocity jump than the same
/// sequence blended; one statistic per junction; the database's p99 lies above its median.
#[test]
fn junction_jumps_against_the_database_see_an_unblended_junction() {
    use choreo::synthesis::{self, assemble};
    let db = sample_db();
    let s = MetricsSettings::default();
    let reference = choreo::metrics::junctions::JumpReference::of(db, s.jump_setting());
    assert!(reference.frames > 1000 && reference.p50 > 0.0 && reference.p99 > reference.p50, "{reference:?}");
    let music = analysis(&vibe_ace());
    let (plan, blended) = synthesis::synthesize(db, &music, &BTreeMap::new(), &Default::default()).unwrap();
    let placements = synthesis::placements(&plan, &music);
    let raw = assemble::assemble(db, &placements, 60.0, 0.0).unwrap();
    let above = |d: &synthesis::Dance| {
        let j = choreo::metrics::junctions::dance_junction_jumps(d, s.jump_setting());
        assert_eq!(j.len(), plan.bars.len() - 1);
        assert!(j.iter().all(|x| x.is_finite() && *x >= 0.0));
        j.iter().filter(|&&x| x > reference.p99).count()
    };
    let (b, r) = (above(&blended), above(&raw));
    assert!(
        r > b && r >= 3,
        "junctions above the p99 ({:.2} rad/s): blended {b}, unblended {r} of {}",
        reference.p99,
        plan.bars.len() - 1
    );
}
