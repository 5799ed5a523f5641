//! The motion stage on the real shipped takes: database build, cache, tempi, partners, segments,
//! forward kinematics against an independent matrix computation, and bad input of every kind
//! (each a clear error naming the file, or skipped and reported, never a panic).

mod common;

use std::io::Read;
use std::path::{Path, PathBuf};

use choreo::motion::bvh::{BvhFile, read_bvh};
use choreo::motion::database::{BuildInputs, DatabaseError, MotionSettings, resolve_manifest};
use choreo::motion::skeleton::{Axis, Channel, Skeleton, UpAxis, forward_kinematics};

fn sample_dir() -> PathBuf {
    common::repo("data/motion/cmu-salsa-sample")
}

/// The full data set, or `None` (with a note) when `../shared` is not there.
fn full_salsa() -> Option<(PathBuf, PathBuf)> {
    let dir = common::repo("../shared/data/motion/cmu-salsa");
    if !dir.is_dir() {
        eprintln!("note: {} is missing: skipping the full-salsa check", dir.display());
        return None;
    }
    Some((dir, common::repo("configs/datasets/cmu-salsa.toml")))
}

fn inputs(motion_dir: &Path, manifest: Option<&Path>, independent: bool) -> BuildInputs {
    let (manifest, manifest_path) = resolve_manifest(motion_dir, manifest).expect("the manifest loads");
    BuildInputs {
        motion_dir: motion_dir.to_owned(),
        manifest,
        manifest_path,
        settings: MotionSettings::default(),
        database: Default::default(),
        independent,
    }
}

/// The text of a bundled take, decompressed with flate2.
fn bundled_text(name: &str) -> String {
    let raw = std::fs::read(sample_dir().join(name)).unwrap();
    let mut out = String::new();
    flate2::read::GzDecoder::new(&raw[..]).read_to_string(&mut out).unwrap();
    out
}

/// 1-based number of the first line that starts with `prefix` (after indentation).
fn line_of(text: &str, prefix: &str) -> usize {
    text.lines()
        .position(|l| l.trim_start().starts_with(prefix))
        .map(|i| i + 1)
        .unwrap_or_else(|| panic!("no line starting with {prefix:?}"))
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn read_err(path: &Path) -> String {
    match read_bvh(path) {
        Ok(b) => panic!("{} should not load, but gave {} frames", path.display(), b.frames),
        Err(e) => {
            let msg = e.to_string();
            assert_eq!(e.path(), path, "the error is about the file: {msg}");
            assert!(msg.contains(&path.display().to_string()), "the message names the file: {msg}");
            msg
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The bundled sample
// ---------------------------------------------------------------------------------------------

#[test]
fn bundled_sample_builds_with_banded_tempi_shared_partner_beats_and_sound_segments() {
    let tmp = tempfile::tempdir().unwrap();
    let built = choreo::features::build_or_load(
        &inputs(&sample_dir(), None, false),
        &Default::default(),
        &tmp.path().join("sample.choreodb"),
    )
    .expect("the sample builds");
    assert!(!built.cache_hit, "a fresh path cannot be a cache hit");
    let db = built.db;

    // All 8 files load.
    assert!(db.skipped.is_empty(), "skipped: {:?}", db.skipped);
    assert_eq!(db.takes.len(), 8, "{:?}", db.takes.iter().map(|t| &t.path).collect::<Vec<_>>());
    let mut names: Vec<&str> = db.takes.iter().map(|t| t.name()).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "60_01_scaled.bvh.gz",
            "60_02_scaled.bvh.gz",
            "60_03_scaled.bvh.gz",
            "60_04_scaled.bvh.gz",
            "61_01_scaled.bvh.gz",
            "61_02_scaled.bvh.gz",
            "61_03_scaled.bvh.gz",
            "61_04_scaled.bvh.gz"
        ]
    );

    for t in &db.takes {
        // The manifest's facts are applied: 60 fps, 12 frames trimmed, 1.7 m tall.
        assert!((t.frame_time_s - 1.0 / 60.0).abs() < 1e-9, "{}: frame time {}", t.path, t.frame_time_s);
        assert!((t.file_frame_time_s - 0.008333).abs() < 1e-9, "{}", t.path);
        assert_eq!(t.trimmed_frames, 12, "{}", t.path);
        assert!(t.frames > 1800, "{}: {} frames", t.path, t.frames);
        assert_eq!(t.positions.len(), t.frames * db.skeleton_of(0).num_joints());
        // Every tempo inside the manifest's hint band.
        assert_eq!(t.tempo_band_bpm, [100.0, 220.0], "{}", t.path);
        assert!((100.0..=220.0).contains(&t.tempo_bpm), "{}: tempo {} outside [100, 220]", t.path, t.tempo_bpm);
        // The beats agree with the tempo (median gap) and stay inside the take.
        let gaps: Vec<f64> = t.beats_s.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(gaps.iter().all(|&g| g > 0.0), "{}: beats do not increase", t.path);
        let median = choreo::util::median(&gaps).unwrap();
        assert!(
            (60.0 / median - t.tempo_bpm).abs() / t.tempo_bpm < 0.1,
            "{}: median beat gap {median} s vs tempo {}",
            t.path,
            t.tempo_bpm
        );
        let duration = t.frames as f64 * t.frame_time_s;
        assert!(
            t.beats_s[0] >= 0.0 && *t.beats_s.last().unwrap() <= duration,
            "{}: beats outside [0, {duration}]",
            t.path
        );
        assert!(
            t.beats_s.len() as f64 > 0.7 * duration * t.tempo_bpm / 60.0,
            "{}: only {} beats in {duration} s",
            t.path,
            t.beats_s.len()
        );
        let role = t.role().unwrap_or_else(|| panic!("{} has no role", t.path));
        assert_eq!(role, if t.name().starts_with("60_") { "lead" } else { "follow" }, "{}", t.path);
    }

    // Lead and follow of a take share one beat grid.
    for (i, t) in db.takes.iter().enumerate() {
        assert_eq!(t.partners.len(), 1, "{}: partners {:?}", t.path, t.partners);
        let p = &db.takes[t.partners[0]];
        assert_eq!(p.partners, vec![choreo::ids::TakeId(i)], "partnership is mutual");
        assert_eq!(&t.name()[2..], &p.name()[2..], "{} is partnered with {}", t.path, p.path);
        assert_ne!(t.role(), p.role());
        assert_eq!(t.beat_source, choreo::motion::beats::BeatSource::Partners, "{}", t.path);
        assert_eq!(t.beats_s, p.beats_s, "{} and {} must share beats", t.path, p.path);
        assert_eq!(t.tempo_bpm, p.tempo_bpm);
    }

    // Segments: some in every take, 5 beat times each, frames inside the take.
    assert!(!db.segments.is_empty());
    for (k, s) in db.segments.iter().enumerate() {
        assert_eq!(s.id, k);
        let t = &db.takes[s.take];
        assert_eq!(s.beats_s.len(), 5, "segment {k}");
        assert_eq!(s.beats_s[..], t.beats_s[s.first_beat..s.first_beat + 5], "segment {k}: its beats are the take's");
        assert!(
            s.start_frame < s.end_frame && s.end_frame <= t.frames,
            "segment {k}: frames {}..{} of {}",
            s.start_frame,
            s.end_frame,
            t.frames
        );
        assert_eq!(s.start_frame, (s.beats_s[0] / t.frame_time_s).round() as usize, "segment {k}");
        let span_s = (s.end_frame - s.start_frame) as f64 * t.frame_time_s;
        assert!(
            (span_s - (s.beats_s[4] - s.beats_s[0])).abs() <= 2.0 * t.frame_time_s,
            "segment {k}: {span_s} s of frames for 4 counts"
        );
        assert!(s.mean_intensity.is_finite() && s.mean_intensity >= 0.0);
    }
    for (i, t) in db.takes.iter().enumerate() {
        let segs: Vec<_> = db.segments.iter().filter(|s| s.take.index() == i).collect();
        assert!(segs.len() >= 10, "{}: {} segments", t.path, segs.len());
        // Non-overlapping, 4 counts apart (the default hop).
        for w in segs.windows(2) {
            assert_eq!(w[1].first_beat, w[0].first_beat + 4, "{}", t.path);
            assert_eq!(w[1].start_frame, w[0].end_frame, "{}", t.path);
        }
    }
}

#[test]
fn bundled_sample_second_build_is_a_cache_hit_and_a_changed_setting_rebuilds() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("db").join("sample.choreodb");
    let mut inp = inputs(&sample_dir(), None, false);
    let first = choreo::features::build_or_load(&inp, &Default::default(), &path).unwrap();
    assert!(!first.cache_hit);
    assert!(path.is_file());

    let second = choreo::features::build_or_load(&inp, &Default::default(), &path).unwrap();
    assert!(second.cache_hit, "same inputs and settings must load from the cache");
    assert_eq!(second.db.key, first.db.key);
    assert_eq!(second.db.segments, first.db.segments);

    // A different hop: a rebuild, with overlapping segments two counts apart.
    inp.settings.segment.hop_counts = 2;
    let third = choreo::features::build_or_load(&inp, &Default::default(), &path).unwrap();
    assert!(!third.cache_hit, "a changed motion.segment.hop_counts must rebuild");
    assert_ne!(third.db.key, first.db.key);
    let (n1, n3) = (first.db.segments.len(), third.db.segments.len());
    assert!(n3 as f64 > 1.8 * n1 as f64, "hop 2 gives about twice the segments: {n1} -> {n3}");
    for w in third.db.segments.windows(2).filter(|w| w[0].take == w[1].take) {
        assert_eq!(w[1].first_beat, w[0].first_beat + 2);
    }
    let fourth = choreo::features::build_or_load(&inp, &Default::default(), &path).unwrap();
    assert!(fourth.cache_hit, "the rebuilt database is cached in turn");

    // The stored file round-trips.
    let back = choreo::features::read_database(&path).expect("read_db reads what build_or_load wrote");
    let db = &third.db;
    assert_eq!(back.key, db.key);
    assert_eq!(back.format_version, db.format_version);
    assert_eq!(back.segments, db.segments);
    assert_eq!(back.skipped, db.skipped);
    assert_eq!(back.skeletons, db.skeletons);
    assert_eq!(back.alpha, db.alpha);
    assert_eq!(back.takes.len(), db.takes.len());
    for (a, b) in back.takes.iter().zip(&db.takes) {
        assert_eq!(a.path, b.path);
        assert_eq!(a.tempo_bpm, b.tempo_bpm);
        assert_eq!(a.beats_s, b.beats_s);
        assert_eq!(a.channels[..], b.channels[..]);
        assert_eq!(a.positions[..], b.positions[..]);
        assert_eq!(a.intensity[..], b.intensity[..]);
    }
    let (fa, fb) = (back.features(), db.features());
    assert_eq!(fa.eigen.vectors[..], fb.eigen.vectors[..]);
    for a in (0..db.segments.len()).step_by(7) {
        for b in (0..db.segments.len()).step_by(11) {
            assert_eq!(fa.s_seg(a, b), fb.s_seg(a, b));
        }
    }

    // A damaged file is an error naming it, not a panic.
    let bytes = std::fs::read(&path).unwrap();
    let damaged = tmp.path().join("damaged.choreodb");
    std::fs::write(&damaged, &bytes[..bytes.len() / 2]).unwrap();
    let err = choreo::features::read_database(&damaged).unwrap_err().to_string();
    assert!(err.contains(&damaged.display().to_string()), "{err}");
}

// ---------------------------------------------------------------------------------------------
// The full data set
// ---------------------------------------------------------------------------------------------

#[test]
fn full_salsa_independent_tempi_in_band_and_partners_mostly_agree() {
    let Some((dir, manifest)) = full_salsa() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let db = choreo::features::build_or_load(
        &inputs(&dir, Some(&manifest), true),
        &Default::default(),
        &tmp.path().join("full.choreodb"),
    )
    .expect("the full set builds")
    .db;
    assert!(db.skipped.is_empty(), "skipped: {:?}", db.skipped);
    assert_eq!(db.takes.len(), 22);
    for t in &db.takes {
        assert!(t.partners.is_empty(), "independent: no partners");
        assert_eq!(t.beat_source, choreo::motion::beats::BeatSource::Detected);
        assert!((100.0..=220.0).contains(&t.tempo_bpm), "{}: tempo {} outside [100, 220]", t.path, t.tempo_bpm);
    }
    let tempo =
        |name: String| db.takes.iter().find(|t| t.name() == name).unwrap_or_else(|| panic!("{name} missing")).tempo_bpm;
    let takes = ["01", "02", "03", "04", "05", "06", "07", "09", "10", "11", "12"];
    let mut agree = 0;
    println!("take   lead BPM  follow BPM  disagreement %");
    for n in takes {
        let (a, b) = (tempo(format!("60_{n}_scaled.bvh")), tempo(format!("61_{n}_scaled.bvh")));
        let d = (a - b).abs() / (0.5 * (a + b));
        if d <= 0.04 {
            agree += 1;
        }
        println!("{n:>4}  {a:>9.2}  {b:>10.2}  {:>14.1}", 100.0 * d);
    }
    println!("lead and follow within 4%: {agree} of {}", takes.len());
    assert!(agree >= 8, "only {agree} of 11 takes have lead and follow within 4%");
}

// ---------------------------------------------------------------------------------------------
// Forward kinematics against a naive matrix computation
// ---------------------------------------------------------------------------------------------

type M3 = [[f64; 3]; 3];

fn rot(axis: Axis, deg: f64) -> M3 {
    let (s, c) = deg.to_radians().sin_cos();
    match axis {
        Axis::X => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        Axis::Y => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        Axis::Z => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

fn mul(a: &M3, b: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

fn apply(a: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

/// World joint positions of one frame: `R_j` is the product of the joint's rotation channels in
/// the order listed; `p_j = p_parent + W_parent (offset + position channels)`, `W_j = W_parent R_j`.
fn naive_fk(skel: &Skeleton, frame: &[f32]) -> Vec<[f64; 3]> {
    const I: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut pos: Vec<[f64; 3]> = Vec::new();
    let mut world: Vec<M3> = Vec::new();
    for joint in &skel.joints {
        let mut t = joint.offset;
        let mut r = I;
        for (k, c) in joint.channels.iter().enumerate() {
            let v = frame[joint.first_channel + k] as f64;
            match c {
                Channel::Position(Axis::X) => t[0] += v,
                Channel::Position(Axis::Y) => t[1] += v,
                Channel::Position(Axis::Z) => t[2] += v,
                Channel::Rotation(a) => r = mul(&r, &rot(*a, v)),
            }
        }
        match joint.parent {
            None => {
                pos.push(t);
                world.push(r);
            }
            Some(p) => {
                let d = apply(&world[p], t);
                pos.push([pos[p][0] + d[0], pos[p][1] + d[1], pos[p][2] + d[2]]);
                world.push(mul(&world[p], &r));
            }
        }
    }
    pos
}

#[test]
fn forward_kinematics_matches_a_naive_matrix_computation() {
    let file: BvhFile = read_bvh(&sample_dir().join("60_01_scaled.bvh.gz")).unwrap();
    let skel = &file.skeleton;
    let nc = skel.num_channels;
    let nj = skel.num_joints();
    assert_eq!(nj, 43);
    // The file really turns joints (not a rest pose everywhere).
    assert!(skel.joints.iter().filter(|j| !j.channels.is_empty()).count() > 20);
    let fk = forward_kinematics(skel, &file.channels, file.frames, 1.0, UpAxis::Y);
    assert_eq!(fk.len(), file.frames * nj);
    let mut worst = 0.0f64;
    for f in [0usize, 100, 500] {
        let frame = &file.channels[f * nc..(f + 1) * nc];
        let want = naive_fk(skel, frame);
        // The frame must be a real, non-trivial pose: joints spread over > 0.5 units.
        let spread =
            want.iter().map(|p| p[1]).fold(f64::MIN, f64::max) - want.iter().map(|p| p[1]).fold(f64::MAX, f64::min);
        assert!(spread > 0.5, "frame {f}: vertical spread {spread}");
        for (j, w) in want.iter().enumerate() {
            let got = fk[f * nj + j];
            for k in 0..3 {
                let e = (got[k] as f64 - w[k]).abs();
                worst = worst.max(e);
                assert!(
                    e < 1e-5,
                    "frame {f} joint {} ({}) axis {k}: fk {} vs naive {}",
                    j,
                    skel.joints[j].name,
                    got[k],
                    w[k]
                );
            }
        }
        // Single-frame FK gives the same as the frame inside the whole take.
        let one = forward_kinematics(skel, frame, 1, 1.0, UpAxis::Y);
        assert_eq!(one[..], fk[f * nj..(f + 1) * nj]);
    }
    eprintln!("forward kinematics vs naive matrices: worst difference {worst:.2e} units");
}

// ---------------------------------------------------------------------------------------------
// Bad input
// ---------------------------------------------------------------------------------------------

#[test]
fn byte_order_mark_and_crlf_files_load_like_the_original() {
    let tmp = tempfile::tempdir().unwrap();
    let text = bundled_text("60_01_scaled.bvh.gz");
    let orig = read_bvh(&write(tmp.path(), "orig.bvh", &text)).unwrap();
    let bom = read_bvh(&write(tmp.path(), "bom.bvh", &format!("\u{feff}{text}"))).expect("a byte-order mark must load");
    let crlf_text = text.replace('\n', "\r\n");
    assert!(crlf_text.contains("\r\n"));
    let crlf = read_bvh(&write(tmp.path(), "crlf.bvh", &crlf_text)).expect("CRLF line endings must load");
    let both = read_bvh(&write(tmp.path(), "both.bvh", &format!("\u{feff}{crlf_text}"))).expect("BOM + CRLF must load");
    assert_eq!(orig.frames, 2242);
    for b in [&bom, &crlf, &both] {
        assert_eq!(b.frames, orig.frames);
        assert_eq!(b.skeleton, orig.skeleton);
        assert_eq!(b.channels, orig.channels);
        assert_eq!(b.frame_time_s, orig.frame_time_s);
    }
    assert_eq!(orig.skeleton.joints[0].name, "hip");
}

#[test]
fn truncated_motion_section_names_the_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let text = bundled_text("60_01_scaled.bvh.gz");
    let frames_line = line_of(&text, "Frames:");
    // Cut in the middle of a line, 60% of the way through.
    let mut cut = text.len() * 6 / 10;
    while !text.is_char_boundary(cut) {
        cut += 1;
    }
    let p = write(tmp.path(), "cut.bvh", &text[..cut]);
    let err = read_err(&p);
    assert!(err.contains(&format!(":{frames_line}:")) && err.contains("truncated"), "{err}");
    // Cut after a whole line: the same diagnosis.
    let at_line = text[..cut].rfind('\n').unwrap() + 1;
    let p = write(tmp.path(), "cut_line.bvh", &text[..at_line]);
    let err = read_err(&p);
    assert!(err.contains(&format!(":{frames_line}:")) && err.contains("truncated"), "{err}");
    // Only the last frame cut short: that line is named.
    let trimmed = text.trim_end();
    let (head, _) = trimmed.rsplit_once(char::is_whitespace).unwrap();
    let last_line = head.lines().count();
    let p = write(tmp.path(), "short_last.bvh", head);
    let err = read_err(&p);
    assert!(err.contains(&format!(":{last_line}:")) && err.contains("frame 2242"), "{err}");
}

#[test]
fn wrong_frames_count_names_the_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let text = bundled_text("60_01_scaled.bvh.gz");
    let frames_line = line_of(&text, "Frames:");
    assert!(text.contains("Frames: 2242\n"));
    for (count, says) in
        [(2300, "truncated or the count is wrong"), (2000, "the count is wrong"), (99_999_999_999usize, "")]
    {
        let p = write(
            tmp.path(),
            &format!("frames_{count}.bvh"),
            &text.replace("Frames: 2242\n", &format!("Frames: {count}\n")),
        );
        let err = read_err(&p);
        assert!(
            err.contains(&format!(":{frames_line}:"))
                && err.contains(&format!("Frames: {count}"))
                && err.contains(says),
            "{err}"
        );
    }
    let p = write(tmp.path(), "frames_word.bvh", &text.replace("Frames: 2242\n", "Frames: many\n"));
    let err = read_err(&p);
    assert!(err.contains(&format!(":{frames_line}:")) && err.contains("many"), "{err}");
}

#[test]
fn nan_values_name_the_file_line_and_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let text = bundled_text("60_01_scaled.bvh.gz");
    let first_motion_line = line_of(&text, "Frame Time:") + 1;
    for (frame, value) in [(101usize, "nan"), (7, "NaN"), (2242, "inf")] {
        let line = first_motion_line + frame - 1;
        let lines: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(i, l)| {
                if i + 1 == line {
                    let mut v: Vec<&str> = l.split_whitespace().collect();
                    v[7] = value;
                    v.join(" ")
                } else {
                    l.to_string()
                }
            })
            .collect();
        let p = write(tmp.path(), &format!("bad_{frame}.bvh"), &(lines.join("\n") + "\n"));
        let err = read_err(&p);
        assert!(
            err.contains(&format!(":{line}:")) && err.contains(&format!("frame {frame}")),
            "{value} in frame {frame}: {err}"
        );
    }
}

#[test]
fn unknown_channel_name_names_the_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let text = bundled_text("60_01_scaled.bvh.gz");
    let target = "\t\tCHANNELS 3 Zrotation Xrotation Yrotation";
    let line = text.lines().position(|l| l == target).unwrap() + 1;
    let bad = text.replacen(target, "\t\tCHANNELS 3 Zrotation Wrotation Yrotation", 1);
    let err = read_err(&write(tmp.path(), "chan.bvh", &bad));
    assert!(err.contains(&format!(":{line}:")) && err.contains("Wrotation"), "{err}");
}

#[test]
fn zero_frames_is_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let text = bundled_text("60_01_scaled.bvh.gz");
    let head = &text[..text.find("Frames:").unwrap()];
    let err = read_err(&write(tmp.path(), "empty_motion.bvh", &format!("{head}Frames: 0\nFrame Time: 0.008333\n")));
    assert!(err.contains("no frames"), "{err}");
    // MOTION but no `Frames:` line.
    let err = read_err(&write(tmp.path(), "no_frames_line.bvh", head));
    assert!(err.contains("no `Frames:` line"), "{err}");
    // The hierarchy only, no MOTION at all.
    let hierarchy = &text[..text.find("MOTION").unwrap()];
    let err = read_err(&write(tmp.path(), "no_motion.bvh", hierarchy));
    assert!(err.contains("no `MOTION` section"), "{err}");
    // An empty file.
    let err = read_err(&write(tmp.path(), "nothing.bvh", ""));
    assert!(err.contains("empty"), "{err}");
}

#[test]
fn missing_file_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("no_such_take.bvh");
    let err = read_err(&p);
    assert!(err.contains("cannot read"), "{err}");
    // A missing motion folder, for the database.
    let missing_dir = tmp.path().join("no_such_folder");
    let inp = BuildInputs {
        motion_dir: missing_dir.clone(),
        manifest: Default::default(),
        manifest_path: None,
        settings: MotionSettings::default(),
        database: Default::default(),
        independent: false,
    };
    let err = choreo::features::build_or_load(&inp, &Default::default(), &tmp.path().join("x.choreodb"))
        .err()
        .expect("a missing folder is an error");
    assert!(matches!(err, DatabaseError::ListFolder { .. }), "{err}");
    assert!(err.to_string().contains(&missing_dir.display().to_string()), "{err}");
}

#[test]
fn empty_folder_is_a_database_error() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("empty");
    std::fs::create_dir(&dir).unwrap();
    // A stray non-BVH file does not count.
    std::fs::write(dir.join("notes.txt"), "no motion here").unwrap();
    let err = choreo::features::build_or_load(
        &inputs(&dir, None, false),
        &Default::default(),
        &tmp.path().join("x.choreodb"),
    )
    .err()
    .expect("an empty folder is an error");
    let msg = err.to_string();
    assert!(matches!(err, DatabaseError::NoFiles { .. }), "{msg}");
    assert!(msg.contains(&dir.display().to_string()) && msg.contains("no BVH files"), "{msg}");
    assert!(!tmp.path().join("x.choreodb").exists());
}

#[test]
fn one_broken_file_among_good_ones_is_skipped_and_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("motion");
    std::fs::create_dir(&dir).unwrap();
    for f in ["60_01_scaled.bvh.gz", "61_01_scaled.bvh.gz", "manifest.toml"] {
        std::fs::copy(sample_dir().join(f), dir.join(f)).unwrap();
    }
    let text = bundled_text("60_02_scaled.bvh.gz");
    let frames_line = line_of(&text, "Frames:");
    let broken = write(&dir, "60_02_broken.bvh", &text[..text.len() / 2]);
    // Also a file that is all garbage, and one with a bad gzip stream.
    let garbage = write(&dir, "60_03_garbage.bvh", "this is not a BVH file\n");
    let bad_gz = dir.join("60_04_badgz.bvh.gz");
    std::fs::write(&bad_gz, [0x1f, 0x8b, 8, 0, 1, 2, 3, 4, 5]).unwrap();

    let built = choreo::features::build_or_load(
        &inputs(&dir, None, false),
        &Default::default(),
        &tmp.path().join("x.choreodb"),
    )
    .expect("good files build despite a broken one");
    let db = built.db;
    let mut good: Vec<&str> = db.takes.iter().map(|t| t.path.as_str()).collect();
    good.sort();
    assert_eq!(good, ["60_01_scaled.bvh.gz", "61_01_scaled.bvh.gz"]);
    assert!(db.segments.len() >= 20);
    // The two good ones are still partners.
    assert_eq!(db.takes[0].partners.len(), 1);
    assert_eq!(db.takes[0].beats_s, db.takes[1].beats_s);

    let skipped: Vec<&str> = db.skipped.iter().map(|s| s.path.as_str()).collect();
    assert_eq!(skipped, ["60_02_broken.bvh", "60_03_garbage.bvh", "60_04_badgz.bvh.gz"], "{:?}", db.skipped);
    let e = &db.skipped[0].error;
    assert!(
        e.contains(&broken.display().to_string()) && e.contains(&format!(":{frames_line}:")) && e.contains("truncated"),
        "{e}"
    );
    let e = &db.skipped[1].error;
    assert!(e.contains(&garbage.display().to_string()) && e.contains(":1:") && e.contains("HIERARCHY"), "{e}");
    let e = &db.skipped[2].error;
    assert!(e.contains(&bad_gz.display().to_string()) && e.contains("gzip"), "{e}");

    // The stored database keeps the report.
    let back = choreo::features::read_database(&tmp.path().join("x.choreodb")).unwrap();
    assert_eq!(back.skipped, db.skipped);
}
