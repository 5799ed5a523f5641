//! Synthesis on real data: Dijkstra against the exact dynamic programme, whole dances on the
//! bundled (and, when present, all shipped) tracks, beat sync, continuity, BVH round trip, the
//! editing loop.

mod common;

use std::collections::BTreeMap;

use choreo::synthesis::{self, SearchProblem, Slot, SynthesisSettings};
use rand::{Rng, SeedableRng};

#[test]
fn dijkstra_and_the_dynamic_programme_agree() {
    let db = common::sample_db();
    let t = db.features();
    let n = db.segments.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for case in 0..30 {
        let k = rng.random_range(1..12);
        let slots: Vec<Slot> = (0..k)
            .map(|_| {
                if rng.random_bool(0.2) {
                    Slot::Fixed(rng.random_range(0..n))
                } else {
                    let m = rng.random_range(1..n.min(40));
                    let mut c: Vec<usize> = (0..m).map(|_| rng.random_range(0..n)).collect();
                    c.sort_unstable();
                    c.dedup();
                    Slot::Free(c)
                }
            })
            .collect();
        let rel = Some((0..k).map(|_| (0..n).map(|_| rng.random::<f64>()).collect()).collect());
        let problem = SearchProblem {
            tables: t,
            slots,
            rel,
            rel_weight: if case % 3 == 0 { 0.5 } else { 0.0 },
            s_seg_floor: 1e-3,
            forbid_adjacent_repeat: case % 2 == 0,
            graph_k: [0, 4, 48][case % 3],
            variety: None,
            mirrored: Default::default(),
        };
        let a = problem.dijkstra();
        let b = problem.dynamic_programme();
        match (a, b) {
            (Some(a), Some(b)) => {
                assert!(
                    (a.cost - b.cost).abs() < 1e-9 * b.cost.max(1.0),
                    "case {case}: Dijkstra {} vs DP {}",
                    a.cost,
                    b.cost
                );
                assert!((problem.path_cost(&a.segments) - a.cost).abs() < 1e-9 * a.cost.max(1.0));
                assert!((problem.path_cost(&b.segments) - b.cost).abs() < 1e-9 * b.cost.max(1.0));
            }
            (None, None) => {}
            (a, b) => panic!("case {case}: one solver found a path and the other did not: {a:?} {b:?}"),
        }
    }
}

/// Returns to the take most recently left whose last bar lies within `w` bars, counted
/// directly: the bar before the current run began holds that take.
fn returns(db: &choreo::features::Database, s: &[usize], w: usize) -> usize {
    let take = |i: usize| db.segments[s[i]].take;
    (1..s.len())
        .filter(|&i| {
            if take(i) == take(i - 1) {
                return false;
            }
            let run_start = (0..i).rev().take_while(|&j| take(j) == take(i - 1)).last().unwrap_or(i - 1);
            run_start > 0 && take(run_start - 1) == take(i) && i - (run_start - 1) <= w
        })
        .count()
}

/// The variety controls on random problems over the real sample: Dijkstra over the expanded
/// graph (with the capped cost-to-go as potential) and the exact DP over every reachable state
/// agree on cost; the path obeys the cap wherever a free bar is involved; the penalty is counted.
#[test]
fn with_variety_controls_dijkstra_and_the_dynamic_programme_agree() {
    use choreo::synthesis::variety::{Playback, VarietyRules};
    let db = common::sample_db();
    let t = db.features();
    let n = db.segments.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(19);
    let mut constrained = 0;
    let (mut returns_priced, mut returns_free, mut priced_cases) = (0, 0, 0);
    for case in 0..40 {
        let k = rng.random_range(2..9);
        let fixed_at: Vec<bool> = (0..k).map(|_| rng.random_bool(0.2)).collect();
        let slots: Vec<Slot> = (0..k)
            .map(|i| {
                if fixed_at[i] {
                    Slot::Fixed(rng.random_range(0..n))
                } else {
                    // Whole takes' worth of segments, so that successors and returns are on offer.
                    let start = rng.random_range(0..n - 30);
                    let mut c: Vec<usize> =
                        (start..start + 30).chain((0..10).map(|_| rng.random_range(0..n))).collect();
                    c.sort_unstable();
                    c.dedup();
                    Slot::Free(c)
                }
            })
            .collect();
        let rules =
            VarietyRules::of(&db.motion, [0, 1, 2, 3][case % 4], [0.0, 0.3, 1.0][case % 3], [2, 4, 8][case % 3])
                .filter(|r| r.is_active());
        let Some(rules) = rules else { continue };
        let problem = SearchProblem {
            tables: t,
            slots: slots.clone(),
            rel: None,
            rel_weight: 0.0,
            s_seg_floor: 1e-3,
            forbid_adjacent_repeat: case % 2 == 0,
            graph_k: [0, 8][case % 2],
            variety: Some(rules.clone()),
            mirrored: Default::default(),
        };
        match (problem.dijkstra(), problem.dynamic_programme()) {
            (Some(a), Some(b)) => {
                assert!(
                    (a.cost - b.cost).abs() < 1e-9 * b.cost.max(1.0),
                    "case {case}: Dijkstra {} vs DP {}",
                    a.cost,
                    b.cost
                );
                assert!(
                    (problem.path_cost(&a.segments) - a.cost).abs() < 1e-9 * a.cost.max(1.0),
                    "case {case}: path cost"
                );
                for (i, s) in slots.iter().enumerate() {
                    if let Slot::Fixed(f) = s {
                        assert_eq!(a.segments[i], *f, "case {case}: fixed bar {i} moved");
                    }
                }
                if rules.max_take_run > 0 {
                    constrained += 1;
                    // No run longer than the cap, except one made of fixed bars alone.
                    let mut run = 1;
                    for i in 1..k {
                        run = if db.segments[a.segments[i]].take == db.segments[a.segments[i - 1]].take {
                            run + 1
                        } else {
                            1
                        };
                        if run > rules.max_take_run {
                            assert!(
                                fixed_at[i] && fixed_at[i - 1],
                                "case {case}: a run of {run} > {} ends at free bar {i}",
                                rules.max_take_run
                            );
                        }
                    }
                    let _ = Playback::of(&db.motion, &a.segments);
                }
                // The controls only remove edges or add cost: never cheaper than the plain optimum.
                let plain = SearchProblem { variety: None, ..problem.clone() }
                    .dynamic_programme()
                    .expect("the plain graph has every edge of the expanded one");
                assert!(a.cost >= plain.cost - 1e-9, "case {case}: {} below the plain optimum {}", a.cost, plain.cost);
                // The penalty is counted as documented, and it lowers the returns it prices.
                if rules.reuse_penalty > 0.0 {
                    let free_rules = choreo::synthesis::variety::VarietyRules { reuse_penalty: 0.0, ..rules.clone() };
                    let free = SearchProblem { variety: Some(free_rules).filter(|r| r.is_active()), ..problem.clone() }
                        .dynamic_programme()
                        .expect("fewer costs, same edges");
                    let (rp, rf) =
                        (returns(db, &a.segments, rules.reuse_window), returns(db, &free.segments, rules.reuse_window));
                    let base = problem.path_cost(&a.segments) - rules.reuse_penalty * rp as f64;
                    let unpriced = SearchProblem {
                        variety: Some(choreo::synthesis::variety::VarietyRules { reuse_penalty: 0.0, ..rules.clone() })
                            .filter(|r| r.is_active()),
                        ..problem.clone()
                    };
                    assert!(
                        (unpriced.path_cost(&a.segments) - base).abs() < 1e-9,
                        "case {case}: the penalty counted is not {} x {rp} returns",
                        rules.reuse_penalty
                    );
                    returns_priced += rp;
                    returns_free += rf;
                    priced_cases += 1;
                }
            }
            (None, None) => {}
            (a, b) => panic!("case {case}: one solver found a path and the other did not: {a:?} {b:?}"),
        }
    }
    assert!(constrained >= 10, "only {constrained} capped cases were solved");
    assert!(
        priced_cases >= 10 && returns_free > 0 && returns_priced < returns_free,
        "returns: {returns_priced} priced vs {returns_free} free over {priced_cases} cases"
    );
}

/// On a whole song, the cap holds and the penalty lowers the share of returns.
#[test]
fn the_take_run_cap_and_the_reuse_penalty_change_the_dance_as_documented() {
    use choreo::synthesis::variety::Playback;
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    let plain =
        synthesis::plan(db, &music, &BTreeMap::new(), &SynthesisSettings { max_take_run: 0, ..Default::default() })
            .unwrap();
    let seq = |p: &synthesis::Plan| p.bars.iter().map(|b| b.segment).collect::<Vec<_>>();
    let before = Playback::of(&db.motion, &seq(&plain));
    assert!(before.longest_take_run_bars > 2, "the plain optimum replays: {before:?}");
    let capped =
        synthesis::plan(db, &music, &BTreeMap::new(), &SynthesisSettings { max_take_run: 2, ..Default::default() })
            .unwrap();
    let after = Playback::of(&db.motion, &seq(&capped));
    assert!(after.longest_take_run_bars <= 2, "{after:?}");
    assert!(after.successor_share < before.successor_share, "{after:?} vs {before:?}");
    assert!(capped.total_cost >= plain.total_cost);
}

#[test]
fn the_pruned_graph_finds_the_full_graph_optimum_on_real_music() {
    // The graph keeps each segment's 48 best successors; on the salsa sample the optimum is the
    // same as with every edge kept.
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    let pruned = synthesis::plan(db, &music, &BTreeMap::new(), &SynthesisSettings::default()).unwrap();
    let full =
        synthesis::plan(db, &music, &BTreeMap::new(), &SynthesisSettings { graph_k: 0, ..Default::default() }).unwrap();
    assert!(
        (pruned.total_cost - full.total_cost).abs() < 1e-9,
        "pruned {} vs full {}",
        pruned.total_cost,
        full.total_cost
    );
}

fn check_dance(db: &choreo::features::Database, music: &choreo::music::MusicAnalysis, name: &str) {
    let n = db.segments.len();
    let bars = music.bars.len();
    // Fix three bars to arbitrary segments of the dance's role.
    let settings = SynthesisSettings::default();
    let pool: Vec<usize> = {
        let allowed = synthesis::allowed_segments(db, &Default::default(), settings.role).unwrap();
        (0..n).filter(|&s| allowed[s]).collect()
    };
    let fixed: BTreeMap<usize, usize> = [0, bars / 2, bars - 1]
        .into_iter()
        .enumerate()
        .map(|(i, bar)| (bar, pool[(17 + 31 * i) % pool.len()]))
        .collect();
    let (plan, dance) = synthesis::synthesize(db, music, &synthesis::fixed_bars(fixed.clone()), &settings).unwrap();
    assert_eq!(plan.bars.len(), bars);
    for (&bar, &seg) in &fixed {
        assert_eq!(plan.bars[bar].segment, seg, "{name}: bar {bar} must hold segment {seg}");
        assert!(plan.bars[bar].fixed);
    }
    // As long as the music's beat span (first bar start to last bar end), to the frame.
    let span = music.bars.last().unwrap().end_s - music.bars[0].start_s;
    assert_eq!(dance.frames, (span * settings.output_fps).round() as usize, "{name}");
    assert!((dance.start_s - music.bars[0].start_s).abs() < 1e-9);
    for b in &plan.bars[1..] {
        let s = b.s_seg.expect("every junction reports its S_seg");
        assert!((-1.0..=2.0 + 1e-6).contains(&s));
    }
    assert!(
        plan.mean_s_seg > plan.random_mean_s_seg,
        "{name}: synthesized {:.3} vs random {:.3}",
        plan.mean_s_seg,
        plan.random_mean_s_seg
    );
    println!("{name:50} bars {bars:3}  mean S_seg {:.3}  random {:.3}", plan.mean_s_seg, plan.random_mean_s_seg);
}

#[test]
fn whole_dances_on_the_bundled_tracks() {
    let db = common::sample_db();
    for path in [common::vibe_ace(), common::caribbean()] {
        let music = common::analysis(&path);
        check_dance(db, &music, &path.file_name().unwrap().to_string_lossy());
    }
}

#[test]
fn whole_dances_on_every_shipped_track_with_the_salsa_database() {
    let Some(shared) = common::shared() else {
        eprintln!("../shared is absent: skipping the full-data check");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let db = common::build_db(
        &shared.join("motion/cmu-salsa"),
        Some(&common::root().join("configs/datasets/cmu-salsa.toml")),
        dir.path(),
        false,
    );
    let tracks = common::music_tracks_under(&shared);
    assert_eq!(tracks.len(), 8);
    for t in tracks {
        let music = common::analysis(&t);
        check_dance(&db, &music, &t.strip_prefix(&shared).unwrap().display().to_string());
    }
}

#[test]
fn beats_land_on_the_music_and_junctions_do_not_jump() {
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    // Both roles' segments, the pool this test's margins were set on (the lead's dance alone:
    // on-beat F 0.458 against 0.258 off the beats).
    let settings = SynthesisSettings { role: synthesis::role::RoleSetting::Any, ..Default::default() };
    let metrics = choreo::metrics::MetricsSettings::default();
    let (plan, dance) = synthesis::synthesize(db, &music, &BTreeMap::new(), &settings).unwrap();
    let eval = choreo::metrics::evaluate::evaluate_synthesis(db, &music, &plan, &dance, &settings, &metrics);
    let ba = &eval.beat_alignment;
    let rnd = eval.random_beat_alignment.as_ref().unwrap();
    let org = eval.original_beat_alignment.as_ref().unwrap();
    println!(
        "BAS (sigma {} s) music->motion / motion->music: synthesized {:.3} / {:.3}, random {:.3} / {:.3}, originals {:.3} / {:.3}",
        ba.sigma_s,
        ba.music_to_motion,
        ba.motion_to_music,
        rnd.music_to_motion,
        rnd.motion_to_music,
        org.music_to_motion,
        org.motion_to_music
    );
    let off = &eval.offbeat_beat_alignment;
    println!("BAS against the off-beats (control): {:.3} / {:.3}", off.music_to_motion, off.motion_to_music);
    println!(
        "count beats found again in the dance: F = {:.3} on the music's beats, {:.3} on its off-beats ({} beats)",
        eval.count_beat_f, eval.count_beat_f_offbeat, eval.count_beats
    );
    // The dance's own counts, found again by the motion beat detector, fall on the music's beats
    // rather than between them.
    assert!(
        eval.count_beat_f > eval.count_beat_f_offbeat + 0.2,
        "on-beat F {} vs off-beat F {}",
        eval.count_beat_f,
        eval.count_beat_f_offbeat
    );
    let c = &eval.continuity;
    println!(
        "continuity: p99 accel around junctions {:.1} m/s^2 vs inside {:.1}; max speed {:.2} vs {:.2} m/s",
        c.junction_p99_accel_m_s2, c.inside_p99_accel_m_s2, c.junction_max_speed_m_s, c.inside_max_speed_m_s
    );
    assert!(c.junction_max_speed_m_s <= 1.25 * c.inside_max_speed_m_s, "a speed spike at a junction");
    assert!(c.junction_p99_accel_m_s2 <= 2.0 * c.inside_p99_accel_m_s2, "an acceleration spike at junctions");
}

#[test]
fn the_exported_bvh_reads_back_to_the_same_dance() {
    let db = common::sample_db();
    let music = common::analysis(&common::caribbean());
    let (_, dance) = synthesis::synthesize(db, &music, &BTreeMap::new(), &SynthesisSettings::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dance.bvh");
    choreo::motion::bvh::write_bvh(&path, &dance.skeleton, dance.frame_time_s, &dance.channels).unwrap();
    let back = choreo::motion::bvh::read_bvh(&path).unwrap();
    assert_eq!(back.frames, dance.frames);
    assert!((back.frame_time_s - dance.frame_time_s).abs() < 1e-9);
    assert_eq!(back.skeleton.joints.len(), dance.skeleton.joints.len());
    let p = choreo::motion::skeleton::forward_kinematics(
        &back.skeleton,
        &back.channels,
        back.frames,
        dance.unit_scale,
        dance.up_axis,
    );
    let worst = p.iter().zip(&dance.positions).map(|(a, b)| (*a - *b).length()).fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "largest joint difference after the round trip: {worst} m");
}

#[test]
fn a_use_limit_is_respected() {
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    let settings = SynthesisSettings { max_uses: 1, ..Default::default() };
    let plan = synthesis::plan(db, &music, &BTreeMap::new(), &settings).unwrap();
    let mut counts = BTreeMap::new();
    for b in &plan.bars {
        *counts.entry(b.segment).or_insert(0) += 1;
    }
    assert!(counts.values().all(|&c| c <= 1), "{counts:?}");
}

/// The server's cache of decoded source frames changes nothing: a whole dance, blends and all,
/// and single-bar previews are the same bit for bit with the cache, with a budget too small for
/// any take (every frame decoded on the spot), and without it; and the cache holds what it was
/// allowed to.
#[test]
fn decoded_takes_give_the_same_dance_bit_for_bit() {
    use choreo::synthesis::assemble::{DecodedTakes, assemble, assemble_with};
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    let settings = choreo::synthesis::SynthesisSettings::default();
    let fixed = choreo::synthesis::fixed_bars([(3usize, 0usize)]);
    let plan = choreo::synthesis::plan(db, &music, &fixed, &settings).unwrap();
    let placements = choreo::synthesis::placements(&plan, &music);
    assert!(
        plan.bars.windows(2).any(|w| db.segments[w[0].segment].take != db.segments[w[1].segment].take),
        "the dance joins takes"
    );
    let bits = |d: &choreo::synthesis::assemble::Dance| {
        (
            d.channels.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            d.positions.iter().flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]).collect::<Vec<_>>(),
            d.frames,
        )
    };
    let all = DecodedTakes::new(db, usize::MAX);
    let none = DecodedTakes::new(db, 0);
    for fps in [30.0, 60.0] {
        let plain = bits(&assemble(db, &placements, fps, settings.blend_window_s).unwrap());
        assert_eq!(
            bits(&assemble_with(db, &placements, fps, settings.blend_window_s, Some(&all)).unwrap()),
            plain,
            "{fps} fps, cached"
        );
        assert_eq!(
            bits(&assemble_with(db, &placements, fps, settings.blend_window_s, Some(&none)).unwrap()),
            plain,
            "{fps} fps, over the budget"
        );
        for p in placements.iter().take(5) {
            let one = std::slice::from_ref(p);
            assert_eq!(
                bits(&assemble_with(db, one, fps, 0.0, Some(&all)).unwrap()),
                bits(&assemble(db, one, fps, 0.0).unwrap()),
                "a preview of segment {}",
                p.segment
            );
        }
    }
    assert!(all.used_bytes() > 0 && none.used_bytes() == 0, "{} / {}", all.used_bytes(), none.used_bytes());
}

/// The page's dance, placed straight from the blended rotations, is the dance of the channel
/// path drawn: the same frames, bars and limbs, every point within a millimetre (the page's
/// unit) and nearly all exactly equal once rounded to it, blends across takes included.
#[test]
fn the_pages_points_are_the_channel_dances_points() {
    use choreo::render::poses;
    use choreo::synthesis::assemble::{DecodedTakes, assemble_points, assemble_with};
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    let settings = choreo::synthesis::SynthesisSettings::default();
    let plan = choreo::synthesis::plan(db, &music, &choreo::synthesis::fixed_bars([(3, 0)]), &settings).unwrap();
    let placements = choreo::synthesis::placements(&plan, &music);
    let decoded = DecodedTakes::new(db, usize::MAX);
    for fps in [30.0, 24.0] {
        let dance = assemble_with(db, &placements, fps, settings.blend_window_s, Some(&decoded)).unwrap();
        let points = assemble_points(db, &placements, fps, settings.blend_window_s, Some(&decoded)).unwrap();
        assert_eq!(
            (points.frames, points.frame_time_s, points.start_s),
            (dance.frames, dance.frame_time_s, dance.start_s)
        );
        // The joints of the channel path's own positions, to within rounding.
        let nj = dance.skeleton.num_joints();
        let np = points.parents.len();
        let worst = (0..dance.frames)
            .flat_map(|f| (0..nj).map(move |j| (f, j)))
            .map(|(f, j)| (points.positions[f * np + j] - dance.positions[f * nj + j]).length())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{fps} fps: joints differ by up to {worst} m");
        let (a, b) = (poses::of_dance(&dance), poses::of_points(&points));
        assert_eq!(
            (a.frames, a.points, &a.parents, &a.hidden, &a.feet, a.head),
            (b.frames, b.points, &b.parents, &b.hidden, &b.feet, b.head)
        );
        // Limb radii come from the first frame's limb lengths: equal to within rounding.
        for (x, y) in a.radius.iter().chain(&a.joint_radius).zip(b.radius.iter().chain(&b.joint_radius)) {
            assert!((x - y).abs() < 1e-6, "{fps} fps: radius {x} vs {y}");
        }
        assert_eq!(a.positions.len(), b.positions.len());
        let off = a.positions.iter().zip(&b.positions).filter(|(x, y)| x != y).count();
        assert!(
            a.positions.iter().zip(&b.positions).all(|(x, y)| (x - y).abs() <= 1),
            "{fps} fps: a point moved by more than 1 mm"
        );
        assert!(off * 1000 < a.positions.len(), "{fps} fps: {off} of {} coordinates differ", a.positions.len());
    }
}

/// Under a use limit the search takes each layer's k best successors by walking rows ranked
/// once per database; the layers are the ones the whole-slot selection gives, on slots that a
/// repair has thinned (segments taken out here and there), with and without the ban on a
/// segment following itself, at several k.
#[test]
fn ranked_successors_give_the_layers_the_slot_selection_gives() {
    use choreo::features::FeatureTables;
    use choreo::synthesis::graph::{SearchProblem, Slot};
    let db = common::sample_db();
    // Fresh tables (nothing ranked yet): one left so, one ranked.
    let fresh = || -> FeatureTables { postcard::from_bytes(&postcard::to_allocvec(db.features()).unwrap()).unwrap() };
    let (plain, ranked) = (fresh(), fresh());
    let n = ranked.ranked_successors().expect("the sample's table is dense").len();
    assert_eq!(n, db.segments.len() * db.segments.len());
    let all: Vec<usize> = (0..db.segments.len()).collect();
    let slots: Vec<Slot> = (0..12)
        .map(|k| match k {
            4 => Slot::Fixed(7),
            _ => Slot::Free(all.iter().copied().filter(|s| (s * 7 + k) % 5 != 0 || k % 3 == 0).collect()),
        })
        .collect();
    for graph_k in [1, 3, 48] {
        for forbid in [false, true] {
            let problem = |tables| SearchProblem {
                tables,
                slots: slots.clone(),
                rel: None,
                rel_weight: 0.0,
                s_seg_floor: 1e-3,
                forbid_adjacent_repeat: forbid,
                graph_k,
                variety: None,
                mirrored: Default::default(),
            };
            let (a, b) = (problem(&plain).layer_lists(), problem(&ranked).layer_lists());
            assert_eq!(a.len(), b.len());
            for (k, (x, y)) in a.iter().zip(&b).enumerate() {
                assert_eq!(x, y, "layer {k}, k = {graph_k}, forbid = {forbid}");
            }
            assert_eq!(problem(&plain).dijkstra(), problem(&ranked).dijkstra());
        }
    }
}

/// Whether each joint hangs from bones that all mirror their counterparts' (offset X negated).
fn mirror_symmetric(skel: &choreo::motion::skeleton::Skeleton, mirror: &choreo::motion::mirror::Mirror) -> Vec<bool> {
    let own = |j: usize| {
        let (a, b) = (skel.joints[j].offset, skel.joints[mirror.counterpart[j]].offset);
        (a[0] + b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6 && (a[2] - b[2]).abs() < 1e-6
    };
    (0..skel.num_joints())
        .map(|j| {
            let mut p = Some(j);
            while let Some(q) = p {
                if !own(q) {
                    return false;
                }
                p = skel.joints[q].parent;
            }
            true
        })
        .collect()
}

/// The mirrored boundary computed from the mirrored poses is the original boundary of each
/// link's counterpart, reflected in the facing frame's X (on the symmetric salsa skeleton: what
/// a mirror must be), and two mirrored segments join about as the originals do.
#[test]
fn mirrored_boundaries_are_the_counterparts_reflected() {
    use choreo::features::connectivity::s_seg_pair;
    let db = common::sample_db();
    let tables = db.features();
    let frames = choreo::features::body::BodyFrames::new(db, &tables.settings);
    let skel = &db.skeletons[0];
    let mirror = choreo::motion::mirror::Mirror::of(skel, &db.figure().joint_map).unwrap();
    // Each link's counterpart link, by the names of its ends.
    let cp_name = |n: &str| skel.joints[mirror.counterpart[skel.joint_index(n).unwrap()]].name.clone();
    let even = mirror_symmetric(skel, &mirror);
    assert!(even.iter().filter(|e| !**e).count() <= 3, "only the head and the eyes are off the mirror");
    let pair: Vec<usize> = tables
        .links
        .iter()
        .map(|(p, c, _)| {
            let (p, c) = (cp_name(p), cp_name(c));
            tables.links.iter().position(|(q, d, _)| *q == p && *d == c).expect("counterpart link")
        })
        .collect();
    assert!(pair.iter().enumerate().filter(|(l, m)| l != *m).count() >= 8, "the limbs' links pair across");
    let eps = tables.settings.move_epsilon_m as f32;
    let mut junctions = 0;
    for (a, b) in [(3, 17), (20, 5), (40, 41)] {
        let (end_a, start_a) = frames.mirrored_link_states(db, a, &mirror);
        let (_, start_b) = frames.mirrored_link_states(db, b, &mirror);
        for (l, &m) in pair.iter().enumerate() {
            for (got, want) in
                [(end_a.get(0, l).0, tables.ends.get(a, m).0), (start_a.get(0, l).0, tables.starts.get(a, m).0)]
            {
                let want = glam::Vec3::new(-want.x, want.y, want.z);
                // Exact where the bones are the mirror of their counterparts; the head's
                // offset is 1.9 mm off the middle line, which moves its link by millimetres.
                let tol = if even[skel.joint_index(&tables.links[l].1).unwrap()] { 1e-4 } else { 1e-2 };
                assert!((got - want).length() < tol, "segment {a}, link {l}: {got:?} against {want:?}");
            }
        }
        let mirrored = s_seg_pair(&end_a, 0, &start_b, 0, eps);
        let plain = tables.s_seg(a, b) as f32;
        assert!((mirrored - plain).abs() < 0.05, "S_seg {mirrored} mirrored against {plain}");
        // One side mirrored is another junction.
        if (s_seg_pair(&end_a, 0, &tables.starts, b, eps) - plain).abs() > 0.05 {
            junctions += 1;
        }
    }
    assert!(junctions >= 2, "mirroring one side changed no junction");
}

/// A mirrored fixed bar: its junctions scored from the mirrored motion, the free bars the best
/// joins to it, and the bar danced as the mirror image of the plain one.
#[test]
fn a_mirrored_bar_is_danced_mirrored_and_joined_to_its_mirror() {
    use choreo::synthesis::mirrored::MirroredSlots;
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    let settings = SynthesisSettings::default();
    let seg = db.segments.len() / 3;
    let fixed = synthesis::fixed_bars([(2, seg)]);
    let mirrored: synthesis::MirroredBars = [choreo::ids::BarIndex(2)].into_iter().collect();
    let p0 = synthesis::plan(db, &music, &fixed, &settings).unwrap();
    let p1 = synthesis::plan_mirrored(db, &music, &fixed, &mirrored, &settings).unwrap();
    assert!(p1.bars[2].mirrored && !p0.bars[2].mirrored && p1.bars.iter().filter(|b| b.mirrored).count() == 1);
    // Optimal under the mirrored junctions, which its costs are.
    let m = MirroredSlots::of(db, [(2, seg)]).unwrap();
    let t = db.features();
    let cost = |p: &synthesis::Plan| -> f64 {
        let seq: Vec<usize> = p.bars.iter().map(|b| b.segment).collect();
        seq.windows(2).enumerate().map(|(j, w)| 1.0 / m.s_seg(t, j + 1, w[0], w[1]).max(settings.s_seg_floor)).sum()
    };
    assert!((p1.total_cost - cost(&p1)).abs() < 1e-6, "{} against {}", p1.total_cost, cost(&p1));
    assert!(cost(&p1) <= cost(&p0) + 1e-9, "the plain plan joins the mirror better: {} < {}", cost(&p0), cost(&p1));
    let s_in = m.s_seg(t, 2, p1.bars[1].segment, seg);
    assert_eq!(p1.bars[2].s_seg, Some(s_in));
    assert_ne!(Some(t.s_seg(p1.bars[1].segment, seg)), p1.bars[2].s_seg, "scored from the table");

    // Mid-bar, away from the blends: each joint-to-joint distance is that of the counterparts in
    // the plain dance (a reflection keeps distances; the swap moves them across).
    let dance = |p: &synthesis::Plan| {
        synthesis::assemble::assemble(db, &synthesis::placements(p, &music), settings.output_fps, 0.0).unwrap()
    };
    let (d0, d1) = (dance(&p0), dance(&p1));
    let skel = &d0.skeleton;
    let mirror = choreo::motion::mirror::Mirror::of(skel, &db.figure().joint_map).unwrap();
    let j = skel.num_joints();
    let f = (d0.bar_frames[2] + d0.bar_frames[3]) / 2;
    let at = |d: &synthesis::Dance, i: usize| d.positions[f * j + i];
    let (mut worst, mut asym) = (0.0f32, 0.0f32);
    // The joints whose bones mirror their counterparts' (all but the head and the eyes).
    let even = mirror_symmetric(skel, &mirror);
    for a in (0..j).filter(|&a| even[a]) {
        for b in (0..j).filter(|&b| even[b]) {
            let (ca, cb) = (mirror.counterpart[a], mirror.counterpart[b]);
            let got = (at(&d1, a) - at(&d1, b)).length();
            worst = worst.max((got - (at(&d0, ca) - at(&d0, cb)).length()).abs());
            asym = asym.max((got - (at(&d0, a) - at(&d0, b)).length()).abs());
        }
    }
    assert!(worst < 1e-3, "the mirrored bar is not the plain bar's mirror image: {worst} m off");
    assert!(asym > 0.05, "the pose is symmetric, the test shows nothing: {asym} m");
    // A mirrored bar and its take's next segment unmirrored is not the take played back; both
    // mirrored is (its mirror image).
    let next = db.true_successor(seg).expect("a successor in the take");
    let playback = |m: &[bool]| synthesis::variety::Playback::of_mirrored(db, &[seg, next], m).successor_junctions;
    assert_eq!((playback(&[]), playback(&[true, false]), playback(&[true, true])), (1, 0, 1));
    // A couple is refused with a reason, as is a mirrored bar that is not fixed.
    let free: synthesis::MirroredBars = [choreo::ids::BarIndex(3)].into_iter().collect();
    assert!(synthesis::plan_mirrored(db, &music, &fixed, &free, &settings).is_err());
}
