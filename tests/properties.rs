//! Property tests (proptest) for what fuzzing cannot judge: BVH write-then-read round trips
//! keep every channel value, and every schedule stays inside its documented range and moves the
//! way its kind says, and Dijkstra over the layered segment graph finds the exact DP's
//! optimum on random problems (slots, fixed bars, candidate sets, pruning, music-fit weight).

mod common;

use choreo::motion::bvh::{bvh_text, parse_bvh};
use choreo::search::Schedule;
use proptest::prelude::*;

fn skeleton() -> &'static choreo::motion::skeleton::Skeleton {
    &common::sample_db().skeletons[0]
}

/// One slot of a random problem: fixed to a segment, or free over a set of segments.
fn slot() -> impl Strategy<Value = (bool, usize, Vec<usize>)> {
    (any::<bool>(), 0usize..10_000, prop::collection::vec(0usize..10_000, 1..30))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn dijkstra_finds_the_dp_optimum(
        slots in prop::collection::vec(slot(), 1..10),
        graph_k in prop::sample::select(vec![0usize, 3, 48]),
        forbid in any::<bool>(),
        weighted in any::<bool>(),
        rel_seed in any::<u64>(),
    ) {
        use choreo::synthesis::{SearchProblem, Slot};
        use rand::{Rng, SeedableRng};
        let db = common::sample_db();
        let t = db.features();
        let n = db.segments.len();
        let slots: Vec<Slot> = slots
            .into_iter()
            .map(|(fixed, s, mut free)| {
                if fixed && free.len() % 4 == 0 {
                    Slot::Fixed(s % n)
                } else {
                    free.iter_mut().for_each(|x| *x %= n);
                    free.sort_unstable();
                    free.dedup();
                    Slot::Free(free)
                }
            })
            .collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(rel_seed);
        let rel = Some((0..slots.len()).map(|_| (0..n).map(|_| rng.random::<f64>()).collect()).collect());
        let problem = SearchProblem {
            tables: t,
            slots,
            rel,
            rel_weight: if weighted { 0.5 } else { 0.0 },
            s_seg_floor: 1e-3,
            forbid_adjacent_repeat: forbid,
            graph_k,
            variety: None,
            mirrored: Default::default(),
        };
        match (problem.dijkstra(), problem.dynamic_programme()) {
            (Some(a), Some(b)) => {
                prop_assert!((a.cost - b.cost).abs() <= 1e-9 * b.cost.max(1.0), "Dijkstra {} vs DP {}", a.cost, b.cost);
                prop_assert!((problem.path_cost(&a.segments) - a.cost).abs() <= 1e-9 * a.cost.max(1.0));
            }
            (None, None) => {}
            (a, b) => prop_assert!(false, "one solver found a path and the other did not: {:?} {:?}", a, b),
        }
    }

    /// Any channel values and frame time written by `bvh_text` read back the same, within the
    /// text's printed precision.
    #[test]
    fn bvh_round_trips(frames in 1usize..6, seed in any::<u64>(), frame_time_s in 0.002f64..0.5) {
        use rand::{Rng, SeedableRng};
        let skel = skeleton();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let channels: Vec<f32> = (0..frames * skel.num_channels).map(|_| rng.random_range(-720.0f32..720.0)).collect();
        let text = bvh_text(skel, frame_time_s, &channels);
        let back = parse_bvh(text.as_bytes(), std::path::Path::new("p.bvh")).expect("what we write, we read");
        prop_assert_eq!(back.frames, frames);
        prop_assert_eq!(back.skeleton.num_channels, skel.num_channels);
        prop_assert!((back.frame_time_s - frame_time_s).abs() <= 1e-6 * frame_time_s.max(1e-3) + 1e-7);
        for (a, b) in channels.iter().zip(&back.channels) {
            prop_assert!((a - b).abs() <= 1e-3 * a.abs().max(1.0), "{} vs {}", a, b);
        }
        prop_assert_eq!(back.skeleton.joints.len(), skel.joints.len());
    }

    /// Every valid schedule gives values in [0, 1] at every round; linear and exponential ones
    /// never rise when they start above where they end.
    #[test]
    fn schedules_stay_in_range(
        start in 0.0f64..=1.0,
        end in 0.0f64..=1.0,
        gamma in 0.01f64..=1.0,
        rounds in 0usize..20,
        values in prop::collection::vec(0.0f64..=1.0, 1..6),
        every in 1usize..5,
    ) {
        let all = [
            Schedule::Constant { value: start },
            Schedule::Linear { start, end, rounds },
            Schedule::Exponential { start, gamma, min: end },
            Schedule::Step { values: values.clone(), every },
        ];
        for s in &all {
            prop_assert!(s.validate("tau").is_ok(), "{:?}", s);
            for r in 0..40 {
                let v = s.at(r);
                prop_assert!((0.0..=1.0).contains(&v), "{:?} at {}: {}", s, r, v);
            }
        }
        for r in 1..40 {
            if start >= end {
                prop_assert!(all[1].at(r) <= all[1].at(r - 1) + 1e-12);
            }
            prop_assert!(all[2].at(r) <= all[2].at(r - 1) + 1e-12 || all[2].at(r) == end.min(1.0));
        }
    }
}
