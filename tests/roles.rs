//! Roles and couples (issue 33): a dance keeps one role; a couple dance moves both partners of
//! a pair together; the couple measures on planted cases.

mod common;

use std::collections::BTreeMap;

use choreo::metrics::couple;
use choreo::synthesis::role::RoleSetting;
use choreo::synthesis::{self, SynthesisError, SynthesisSettings};

fn settings(role: RoleSetting) -> SynthesisSettings {
    SynthesisSettings { role, ..Default::default() }
}

fn shipped_tracks() -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(common::repo("data/music"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| matches!(p.extension().and_then(|x| x.to_str()), Some("ogg") | Some("mp3")))
        .collect();
    v.sort();
    assert!(v.len() >= 2, "the shipped tracks: {v:?}");
    v
}

fn roles_of(db: &choreo::features::Database, plan: &synthesis::Plan) -> Vec<String> {
    plan.bars.iter().map(|b| db.segment_take(b.segment).role().unwrap_or("none").to_string()).collect()
}

/// Regression: a dance mixed the leader's and the follower's steps (e.g. 129 follow bars and
/// 6 lead bars). By default it keeps one role, `lead` where nothing is fixed; `any` mixes.
#[test]
fn a_dance_keeps_one_role_on_every_shipped_track() {
    let db = common::sample_db();
    for track in shipped_tracks() {
        let music = common::analysis(&track);
        let name = track.display();
        for (setting, want) in
            [(RoleSetting::Auto, "lead"), (RoleSetting::Lead, "lead"), (RoleSetting::Follow, "follow")]
        {
            let plan = synthesis::plan(db, &music, &BTreeMap::new(), &settings(setting)).unwrap();
            let roles = roles_of(db, &plan);
            assert!(roles.iter().all(|r| r == want), "{name}, {setting:?}: {roles:?}");
            assert_eq!(plan.role, want);
            assert_eq!(plan.playback.role_switches, 0, "{name}");
        }
        // `any` draws on both (the sample's leader and follower takes both serve).
        let any = synthesis::plan(db, &music, &BTreeMap::new(), &settings(RoleSetting::Any)).unwrap();
        assert_eq!(any.role, "any");
        let allowed = synthesis::allowed_segments(db, &BTreeMap::new(), RoleSetting::Any).unwrap();
        let follow = (0..db.segments.len()).filter(|&s| allowed[s] && db.segment_take(s).role() == Some("follow"));
        assert!(follow.count() > 0);
    }
}

#[test]
fn the_first_fixed_segment_sets_the_role_and_a_fixed_segment_of_another_is_refused() {
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    let follow = (0..db.segments.len()).find(|&s| db.segment_take(s).role() == Some("follow")).unwrap();
    let lead = (0..db.segments.len()).find(|&s| db.segment_take(s).role() == Some("lead")).unwrap();
    // Auto: a follower's segment fixed on bar 3 makes the whole dance the follower's.
    let fixed = synthesis::fixed_bars([(3, follow)]);
    let plan = synthesis::plan(db, &music, &fixed, &settings(RoleSetting::Auto)).unwrap();
    assert_eq!(plan.role, "follow");
    assert!(roles_of(db, &plan).iter().all(|r| r == "follow"));
    // The candidates follow the same setting.
    let allowed = synthesis::allowed_segments(db, &fixed, RoleSetting::Auto).unwrap();
    assert!(!allowed[lead] && allowed[follow]);
    // A leader's segment on another bar of that dance is refused, naming the bar.
    let both = synthesis::fixed_bars([(3, follow), (5, lead)]);
    let err = synthesis::plan(db, &music, &both, &settings(RoleSetting::Auto)).unwrap_err();
    assert!(matches!(err, SynthesisError::RoleMismatch { bar: 5, .. }), "{err}");
    assert!(err.to_string().contains("bar 5") && err.to_string().contains("\"any\""), "{err}");
    // Explicit lead refuses the follower's segment; any takes both.
    assert!(synthesis::plan(db, &music, &fixed, &settings(RoleSetting::Lead)).is_err());
    let mixed = synthesis::plan(db, &music, &both, &settings(RoleSetting::Any)).unwrap();
    assert!(mixed.playback.role_switches > 0, "a follower's bar and a leader's bar in one dance");
}

#[test]
fn a_couple_segment_is_both_partners_on_the_same_frames() {
    let db = common::sample_db();
    let partners = db.couple_partners();
    let couples: Vec<(usize, usize)> = partners.iter().enumerate().filter_map(|(s, p)| p.map(|q| (s, q))).collect();
    // Every lead segment of the sample has its follower (4 pairs of takes on shared beats).
    let leads = (0..db.segments.len()).filter(|&s| db.segment_take(s).role() == Some("lead")).count();
    assert!(couples.len() * 10 >= leads * 9, "{} couple segments of {leads} lead segments", couples.len());
    assert_eq!(db.couple_segments(), couples.len());
    for (s, q) in couples {
        let (a, b) = (&db.segments[s], &db.segments[q]);
        assert_eq!((a.start_frame, a.end_frame), (b.start_frame, b.end_frame), "segment {s} and its partner {q}");
        assert_eq!(a.beats_s, b.beats_s);
        assert_eq!(db.takes[a.take].role(), Some("lead"));
        assert_eq!(db.takes[b.take].role(), Some("follow"));
        assert_eq!(db.takes[a.take].partners, vec![b.take]);
    }
    // A couple dance is made of couple segments, none of them a follower's.
    let music = common::analysis(&common::vibe_ace());
    let plan = synthesis::plan(db, &music, &BTreeMap::new(), &settings(RoleSetting::Couple)).unwrap();
    assert_eq!(plan.role, "couple");
    assert!(plan.bars.iter().all(|b| partners[b.segment].is_some()));
    // A follower's segment cannot be fixed in a couple dance: it leads no couple segment.
    let follow = (0..db.segments.len()).find(|&s| db.segment_take(s).role() == Some("follow")).unwrap();
    let err =
        synthesis::plan(db, &music, &synthesis::fixed_bars([(2, follow)]), &settings(RoleSetting::Couple)).unwrap_err();
    assert!(matches!(err, SynthesisError::NotACouple { bar: 2, .. }), "{err}");
}

/// The follower's root in the leader's frame (position, heading) of a couple dance played back
/// from one take on its own beats equals the capture's: root placement moves both partners
/// alike.
#[test]
fn a_couple_played_back_from_one_take_keeps_the_captured_relative_transform() {
    let db = common::sample_db();
    let partners = db.couple_partners();
    // Four successive couple segments of one take, placed on their own beats at the take's rate.
    let first = (0..db.segments.len())
        .find(|&s| {
            let mut x = s;
            (0..4).all(|_| {
                let ok = partners[x].is_some();
                x = db.true_successor(x).unwrap_or(x);
                ok
            }) && db.segments[s].start_frame > 60
        })
        .unwrap();
    let mut seq = vec![first];
    while seq.len() < 4 {
        seq.push(db.true_successor(*seq.last().unwrap()).unwrap());
    }
    let take = &db.takes[db.segments[first].take];
    let follow_take = partners[first].map(|q| db.segments[q].take).unwrap();
    let fps = 1.0 / take.frame_time_s;
    let placements = synthesis::own_tempo_placements(db, &seq, db.segments[first].beats_s[0]);
    let (lead, follow) = synthesis::assemble::assemble_couple(db, &placements, &partners, fps, 0.2, None).unwrap();
    assert_eq!(lead.frames, follow.frames);
    let joints = lead.skeleton.num_joints();
    let follow_joints = follow.skeleton.num_joints();
    let state =
        |positions: &[glam::Vec3], channels: &[f32], skel: &choreo::motion::skeleton::Skeleton, f: usize, nj: usize| {
            let pose = skel.pose_from_channels(&channels[f * skel.num_channels..(f + 1) * skel.num_channels]);
            let p = positions[f * nj];
            let yaw = choreo::features::body::facing_yaw_of(take.up_axis.to_y_up() * pose.rotations[0]);
            (glam::DVec3::new(p.x as f64, p.y as f64, p.z as f64), yaw)
        };
    let mut worst: (f64, f64) = (0.0, 0.0);
    for n in (0..lead.frames).step_by(7) {
        let synth = choreo::features::couple::relative(
            state(&lead.positions, &lead.channels, &lead.skeleton, n, joints),
            state(&follow.positions, &follow.channels, &follow.skeleton, n, follow_joints),
        );
        // The source frame under output frame n (same rate, from the first segment's first beat).
        let f = ((db.segments[first].beats_s[0] / take.frame_time_s) + n as f64).round() as usize;
        let f = f.min(take.frames - 1);
        let cap = choreo::features::couple::relative(
            choreo::features::couple::root_state(db, db.segments[first].take, f),
            choreo::features::couple::root_state(db, follow_take, f),
        );
        let dp = (synth.x - cap.x).hypot(synth.z - cap.z);
        let dh = choreo::features::couple::wrap(synth.heading - cap.heading).abs();
        worst = (worst.0.max(dp), worst.1.max(dh));
    }
    // Within half a frame of motion (the output samples between source frames).
    assert!(
        worst.0 < 0.03 && worst.1 < 0.05,
        "relative position off by {:.4} m, heading by {:.4} rad",
        worst.0,
        worst.1
    );
}

/// `choreo synth --role couple --out-bvh couple.bvh` writes one BVH per partner with the same
/// frames; both read back by the BVH reader and by `choreo metrics`.
#[test]
fn a_couple_dance_writes_one_bvh_per_partner() {
    let tmp = tempfile::tempdir().unwrap();
    let db = common::server::sample_db_file();
    let out = tmp.path().join("couple.bvh");
    let cache = tmp.path().join("cache");
    let o = common::choreo_cli(
        &cache,
        &[
            "synth",
            "--db",
            db.to_str().unwrap(),
            "--music",
            common::vibe_ace().to_str().unwrap(),
            "--role",
            "couple",
            "--out-bvh",
            out.to_str().unwrap(),
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(json["role"], "couple");
    assert_eq!(json["role_switches"], 0);
    let c = &json["couple"];
    assert!(c["dance"]["distance_p50_m"].as_f64().unwrap() > 0.0, "{c}");
    assert!(c["captured"]["pairs"].as_u64().unwrap() >= 1, "{c}");
    assert!(!out.exists(), "a couple writes its two files, not one");
    let (lead, follow) = (tmp.path().join("couple.lead.bvh"), tmp.path().join("couple.follow.bvh"));
    let a = choreo::motion::bvh::read_bvh(&lead).unwrap();
    let b = choreo::motion::bvh::read_bvh(&follow).unwrap();
    assert_eq!(a.frames, b.frames);
    assert!(a.frames > 100);
    for p in [&lead, &follow] {
        let o = common::choreo_cli(
            &cache,
            &[
                "metrics",
                p.to_str().unwrap(),
                "--manifest",
                common::repo_str("data/motion/cmu-salsa-sample/manifest.toml").as_str(),
                "--json",
            ],
        );
        assert!(o.status.success(), "{}: {}", p.display(), String::from_utf8_lossy(&o.stderr));
    }
    // A lone role writes the one file.
    let one = tmp.path().join("lead.bvh");
    let o = common::choreo_cli(
        &cache,
        &[
            "synth",
            "--db",
            db.to_str().unwrap(),
            "--music",
            common::vibe_ace().to_str().unwrap(),
            "--out-bvh",
            one.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(one.exists());
    assert!(String::from_utf8_lossy(&o.stdout).contains("role: lead (0 role switches)"));
}

/// A still body: one frame of a take held for 300 frames.
fn still_body() -> choreo::metrics::Body {
    let db = common::sample_db();
    let settings = choreo::metrics::MetricsSettings::default();
    let map = choreo::metrics::evaluate::joint_map(db, &settings);
    let mut b = choreo::metrics::evaluate::take_body(db, &db.takes[0], map).unwrap();
    let frame = b.points[100 * b.stride..101 * b.stride].to_vec();
    b.points = (0..300).flat_map(|_| frame.clone()).collect();
    b.frames = 300;
    b
}

fn shifted(b: &choreo::metrics::Body, by: glam::Vec3) -> choreo::metrics::Body {
    let mut c = b.clone();
    for p in &mut c.points {
        *p += by;
    }
    c
}

#[test]
fn the_couple_measures_on_planted_cases() {
    let body = still_body();
    // The same body twice: overlapping in every frame, no distance.
    let same = couple::overlapping_frames(&body, &body);
    assert!(same.iter().all(|&x| x));
    assert!(couple::partner_distance(&body, &body).iter().all(|&d| d < 1e-9));
    // Five metres apart: no overlap, a distance of five metres.
    let far = shifted(&body, glam::Vec3::new(3.0, 0.0, 4.0));
    assert!(couple::overlapping_frames(&body, &far).iter().all(|&x| !x));
    assert!(couple::partner_distance(&body, &far).iter().all(|&d| (d - 5.0).abs() < 1e-4));
    // Just over two capsule radii apart sideways: no overlap; just under: overlap.
    let r = couple::CAPSULE_RADIUS_M;
    let seg = |d: f32| {
        couple::segment_distance(
            glam::Vec3::ZERO,
            glam::Vec3::Y,
            glam::Vec3::new(d, 0.5, 0.0),
            glam::Vec3::new(d, 2.0, 0.0),
        )
    };
    assert!((seg(2.0 * r) - 2.0 * r).abs() < 1e-6);
    assert!(
        (couple::segment_distance(
            glam::Vec3::ZERO,
            glam::Vec3::X,
            glam::Vec3::new(2.0, 1.0, 0.0),
            glam::Vec3::new(3.0, 1.0, 0.0)
        ) - 2f32.sqrt())
        .abs()
            < 1e-6
    );
    // Measures against a reference of the body with its copy far off: a partner at the same
    // place lies outside the captured range in every frame; one at the captured distance, in
    // none.
    let reference = couple::couple_reference(&[(body.clone(), far.clone())]);
    assert!((reference.distance_p50_m - 5.0).abs() < 1e-3, "{reference:?}");
    assert_eq!(reference.interpenetration_share, 0.0);
    let settings = Default::default();
    let m = couple::couple_measures(&body, &body, &[], 0.0, &[], &reference, &settings);
    assert_eq!(m.distance_outside_share, 1.0);
    assert_eq!(m.interpenetration_share, 1.0);
    assert!(m.junction_rel_jump_share.is_none());
    let ok = couple::couple_measures(&body, &far, &[], 0.0, &[], &reference, &settings);
    assert_eq!(ok.distance_outside_share, 0.0, "{ok:?}");
    assert_eq!(ok.interpenetration_share, 0.0);
    // A follower who jumps a metre sideways at a junction (frame 200): the relative pose's
    // jump there is a metre, above the reference's p99 (a still pair: 0).
    let mut jumpy = far.clone();
    for f in 200..jumpy.frames {
        for p in &mut jumpy.points[f * jumpy.stride..(f + 1) * jumpy.stride] {
            p.x += 1.0;
        }
    }
    let j = couple::couple_measures(&body, &jumpy, &[200], 0.0, &[], &reference, &settings);
    assert!((j.junction_rel_jump_mean_m.unwrap() - 1.0).abs() < 0.05, "{j:?}");
    assert_eq!(j.junction_rel_jump_share, Some(1.0));
    let steady = couple::couple_measures(&body, &far, &[200], 0.0, &[], &reference, &settings);
    assert!(steady.junction_rel_jump_mean_m.unwrap() < 1e-3, "{steady:?}");
}
