//! Variety in synthesis: a dance that is new, not the database played back.
//!
//! Left alone, the least-cost path over `1 / S_seg` mostly replays the database: a segment's
//! true successor in its own take has the highest S_seg of all (median rank 1 on the salsa
//! set), so Dijkstra strings successors together (on `experiments/variety.toml`, 88 % of the
//! junctions, and 21 bars in a row from one take in the median dance). Two controls change what
//! a path may be and what it costs, inside the same exact search:
//!
//! - **`max_take_run = N`**: at most N consecutive bars from one take. A run made only of
//!   fixed bars may be longer (the user asked for it), but no free bar may extend it.
//! - **`reuse_penalty = p`, `reuse_window = W`**: entering the take most recently left, when
//!   its last bar lies within the previous W bars (A A B A), costs p more. Staying in a take is
//!   what the cap governs; coming straight back to it is what the penalty prices. Only the most
//!   recent take is remembered, which keeps the state small; a cycle through three takes or more
//!   (A B C A) is not priced.
//!
//! Both depend on the bars before, so the search runs over an expanded graph whose nodes are
//! (slot, segment, run length, take left, bars since). A node of the plain graph becomes at most
//! `N * (1 + T * (W - 1))` nodes (T takes), each keeping the plain node's out-edges less those
//! the cap forbids; the penalty only adds cost. Nothing is materialised: Dijkstra (petgraph)
//! walks the expanded graph on demand, with the exact cost-to-go under the cap alone as its
//! potential (A*; that potential is a lower bound, because the penalty only adds cost, and
//! consistent, because every expanded edge costs at least its capped edge; so this is Dijkstra
//! on the reduced costs: it finds the exact optimum and, the cap being in the potential,
//! touches few states, 35 to 2,000 on a 34-bar song over the salsa set). The oracle is an exact
//! dynamic programme over every reachable expanded state, layer by layer; the tests check that
//! the two agree on cost on random problems, fixed bars included.
//!
//! **The default** (`max_take_run = 3`, no penalty) is read off the Pareto figure of
//! `experiments/variety.toml` (8 tracks x 10 seeds, 5 random fixed bars each; the README's
//! table): the cap is the one control that moves the dance off playback, and 3 is the
//! loosest cap that takes the share of successor junctions from 88 % to 63 % and the longest
//! replay from 21 bars to 3, at 7 % less mean junction S_seg (within the 10 % the issue
//! allows; cap 2 costs 11 %). The penalty changes nothing there (the capped optimum never
//! comes straight back to the take it left), so it stays off.
//!
//! **Div_k compares like with like at the database's own tempo.** A dance on the music is
//! danced slower than the salsa was (median warp 1.2 to 2.0 on the 8 tracks), which lowers
//! every kinetic feature: the database itself played back on the same music (the experiment's
//! `playback` baseline) scores Div_k 6.4 against its own 9.5. The experiment therefore also
//! measures each dance's segment sequence at its own tempo ([`super::own_tempo_placements`]:
//! no warp), which a take played back that way reproduces (its mean kinetic features within 5 % on
//! the sample, a test). There cap 3 scores 8.1, 0.85 of the database's, and the playback baseline 9.0.
//! Two more levers were measured and left off by default: a use limit of 2 per segment
//! (`max_uses`; 8.7 at no measurable cost in S_seg, but a repair heuristic outside the exact
//! search that re-solves once per over-used segment: about 5.7 s more for a 95-bar song,
//! against the page's 300 ms for a re-synthesis) and the music band
//! (`music_band`; the intensity follows the loudness, at 7 % less S_seg than cap 3 alone).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::graph::{Path, SearchProblem, Slot};
use crate::motion::MotionDatabase;

use super::rules::NONE;
pub use super::rules::{History, MAX_BARS, VarietyRules};

const EMPTY: History = History { take: NONE, run: 0, left: NONE, age: 0 };

/// A node of the expanded graph: slot `k` (`0` = source, `1..=K` the slots, `K + 1` the sink),
/// candidate `i` of that slot, the takes of the last bars.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct State {
    pub k: u32,
    pub i: u32,
    pub hist: History,
}

/// An edge of the expanded graph.
#[derive(Clone, Copy, Debug)]
pub struct StateEdge {
    pub s: State,
    pub t: State,
    pub w: f64,
}

impl petgraph::visit::EdgeRef for StateEdge {
    type NodeId = State;
    type EdgeId = (State, State);
    type Weight = f64;
    fn source(&self) -> State {
        self.s
    }
    fn target(&self) -> State {
        self.t
    }
    fn weight(&self) -> &f64 {
        &self.w
    }
    fn id(&self) -> (State, State) {
        (self.s, self.t)
    }
}

/// The expanded graph as petgraph sees it; edges are generated on demand from the plain
/// graph's successor lists.
pub struct ExpandedGraph<'p> {
    problem: &'p SearchProblem<'p>,
    rules: &'p VarietyRules,
    layers: Vec<super::graph::LayerLists>,
    /// Nodes whose edges were generated (the search's work).
    expanded: std::cell::Cell<usize>,
}

impl<'p> ExpandedGraph<'p> {
    pub fn new(problem: &'p SearchProblem<'p>, rules: &'p VarietyRules) -> Self {
        ExpandedGraph { problem, rules, layers: problem.layer_lists(), expanded: std::cell::Cell::new(0) }
    }

    /// Nodes expanded so far.
    pub fn expanded(&self) -> usize {
        self.expanded.get()
    }

    fn slots(&self) -> u32 {
        self.problem.slots.len() as u32
    }

    fn sink(&self) -> State {
        State { k: self.slots() + 1, i: 0, hist: EMPTY }
    }

    fn source() -> State {
        State { k: 0, i: 0, hist: EMPTY }
    }

    fn is_fixed(&self, slot: usize) -> bool {
        matches!(self.problem.slots[slot], Slot::Fixed(_))
    }

    /// Every edge out of `n`, in a fixed order.
    pub fn out_edges(&self, n: State) -> Vec<StateEdge> {
        self.expanded.set(self.expanded.get() + 1);
        let p = self.problem;
        let k_slots = self.slots();
        if n.k == 0 {
            return p
                .candidates(0)
                .iter()
                .enumerate()
                .map(|(j, &b)| StateEdge {
                    s: n,
                    t: State { k: 1, i: j as u32, hist: self.rules.start(b) },
                    w: p.edge_cost(None, 0, b),
                })
                .collect();
        }
        if n.k > k_slots {
            return Vec::new();
        }
        if n.k == k_slots {
            return vec![StateEdge { s: n, t: self.sink(), w: 0.0 }];
        }
        let slot = (n.k - 1) as usize;
        let to = p.candidates(slot + 1);
        let both_fixed = self.is_fixed(slot) && self.is_fixed(slot + 1);
        self.layers[slot][n.i as usize]
            .iter()
            .filter_map(|&(j, c)| {
                let b = to[j as usize];
                let (extra, hist) = self.rules.step(&n.hist, b, both_fixed)?;
                let w = c + p.rel_cost(slot + 1, b).unwrap_or(0.0) + extra;
                Some(StateEdge { s: n, t: State { k: n.k + 1, i: j, hist }, w })
            })
            .collect()
    }

    /// The exact cost-to-go of every (slot, candidate, run length) under the cap alone, no
    /// penalty (infinite where no path reaches the end): the potential of the search. Run
    /// lengths are counted up to the cap (1 without one), beyond which nothing differs; slot
    /// `k`'s values are `g[k][i * runs + run - 1]`.
    ///
    /// An edge into another take starts a run of 1 whatever the run so far, so its value is
    /// the same for every run length and is taken once per node; only the edges that stay in
    /// the take are looked at per run length.
    pub fn capped_cost_to_go(&self) -> Vec<Vec<f64>> {
        let p = self.problem;
        let rules = self.rules;
        let runs = rules.max_take_run.max(1);
        let k_slots = p.slots.len();
        let mut g: Vec<Vec<f64>> = (0..k_slots).map(|k| vec![f64::INFINITY; runs * p.candidates(k).len()]).collect();
        if k_slots == 0 {
            return g;
        }
        g[k_slots - 1].iter_mut().for_each(|v| *v = 0.0);
        let mut same: Vec<(f64, u32)> = Vec::new();
        for k in (0..k_slots - 1).rev() {
            let (from, to) = (p.candidates(k), p.candidates(k + 1));
            let both_fixed = self.is_fixed(k) && self.is_fixed(k + 1);
            let (head, tail) = g.split_at_mut(k + 1);
            let next = &tail[0];
            for (i, list) in self.layers[k].iter().enumerate() {
                let ta = rules.take_of[from[i]];
                // Into another take: a run of 1 next, whatever the run now.
                let mut other = f64::INFINITY;
                same.clear();
                for &(j, c) in list {
                    let b = to[j as usize];
                    let entry = c + p.rel_cost(k + 1, b).unwrap_or(0.0);
                    if rules.take_of[b] == ta {
                        same.push((entry, j));
                    } else {
                        other = other.min(entry + next[j as usize * runs]);
                    }
                }
                for r in 1..=runs {
                    let mut best = other;
                    if !(rules.max_take_run > 0 && r + 1 > rules.max_take_run && !both_fixed) {
                        let r_next = (r + 1).min(runs);
                        for &(entry, j) in &same {
                            best = best.min(entry + next[j as usize * runs + r_next - 1]);
                        }
                    }
                    head[k][i * runs + r - 1] = best;
                }
            }
        }
        g
    }

    fn path_of(&self, states: &[State]) -> Vec<usize> {
        states
            .iter()
            .filter(|s| s.k >= 1 && s.k <= self.slots())
            .map(|s| self.problem.candidates((s.k - 1) as usize)[s.i as usize])
            .collect()
    }

    /// Dijkstra over the expanded graph, on costs reduced by the capped cost-to-go (petgraph's
    /// A* with that potential).
    pub fn dijkstra(&self) -> Option<Path> {
        if self.problem.slots.is_empty() {
            return Some(Path { segments: vec![], cost: 0.0 });
        }
        let g = self.capped_cost_to_go();
        let sink = self.sink();
        let k_slots = self.slots();
        let runs = self.rules.max_take_run.max(1);
        let potential = |n: State| {
            if n.k >= 1 && n.k <= k_slots {
                g[(n.k - 1) as usize][n.i as usize * runs + (n.hist.run as usize).min(runs) - 1]
            } else {
                0.0
            }
        };
        let found = petgraph::algo::astar(self, Self::source(), |n| n == sink, |e| e.w, potential);
        tracing::debug!(expanded = self.expanded(), slots = k_slots, "variety search");
        let (cost, nodes) = found?;
        Some(Path { segments: self.path_of(&nodes), cost })
    }

    /// The exact dynamic programme over every reachable expanded state (the oracle). Ties go
    /// to the smaller state, so the result does not depend on any hash order.
    pub fn dynamic_programme(&self) -> Option<Path> {
        let k_slots = self.slots();
        if k_slots == 0 {
            return Some(Path { segments: vec![], cost: 0.0 });
        }
        let mut layers: Vec<BTreeMap<State, (f64, State)>> = Vec::with_capacity(k_slots as usize);
        let mut current: BTreeMap<State, (f64, State)> = BTreeMap::new();
        for e in self.out_edges(Self::source()) {
            relax(&mut current, e.t, e.w, e.s);
        }
        for _ in 1..k_slots {
            let mut next: BTreeMap<State, (f64, State)> = BTreeMap::new();
            for (&s, &(c, _)) in &current {
                for e in self.out_edges(s) {
                    relax(&mut next, e.t, c + e.w, s);
                }
            }
            layers.push(std::mem::replace(&mut current, next));
        }
        let (&end, &(cost, _)) = current.iter().min_by(|a, b| a.1.0.total_cmp(&b.1.0).then(a.0.cmp(b.0)))?;
        layers.push(current);
        let mut states = vec![end];
        while let Some(&s) = states.last().filter(|s| s.k > 1) {
            states.push(layers[(s.k - 1) as usize][&s].1);
        }
        states.reverse();
        Some(Path { segments: self.path_of(&states), cost })
    }
}

fn relax(map: &mut BTreeMap<State, (f64, State)>, t: State, cost: f64, from: State) {
    match map.get_mut(&t) {
        Some(v) if cost < v.0 || (cost == v.0 && from < v.1) => *v = (cost, from),
        Some(_) => {}
        None => {
            map.insert(t, (cost, from));
        }
    }
}

impl petgraph::visit::GraphBase for ExpandedGraph<'_> {
    type NodeId = State;
    type EdgeId = (State, State);
}

impl petgraph::visit::Data for ExpandedGraph<'_> {
    type NodeWeight = ();
    type EdgeWeight = f64;
}

impl<'a, 'p> petgraph::visit::IntoNeighbors for &'a ExpandedGraph<'p> {
    type Neighbors = std::vec::IntoIter<State>;
    fn neighbors(self, n: State) -> Self::Neighbors {
        self.out_edges(n).into_iter().map(|e| e.t).collect::<Vec<_>>().into_iter()
    }
}

impl<'a, 'p> petgraph::visit::IntoEdgeReferences for &'a ExpandedGraph<'p> {
    type EdgeRef = StateEdge;
    type EdgeReferences = std::vec::IntoIter<StateEdge>;
    fn edge_references(self) -> Self::EdgeReferences {
        // The expanded graph is never enumerated whole; the search asks for edges node by node.
        Vec::new().into_iter()
    }
}

impl<'a, 'p> petgraph::visit::IntoEdges for &'a ExpandedGraph<'p> {
    type Edges = std::vec::IntoIter<StateEdge>;
    fn edges(self, n: State) -> Self::Edges {
        self.out_edges(n).into_iter()
    }
}

impl petgraph::visit::Visitable for ExpandedGraph<'_> {
    type Map = std::collections::HashSet<State>;
    fn visit_map(&self) -> Self::Map {
        std::collections::HashSet::new()
    }
    fn reset_map(&self, map: &mut Self::Map) {
        map.clear();
    }
}

/// How much of a sequence is the database played back.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Playback {
    /// Junctions (adjacent bars) in the sequence.
    pub junctions: usize,
    /// Junctions where the next bar holds the previous segment's true successor in its take.
    pub successor_junctions: usize,
    /// `successor_junctions / junctions` (NaN without junctions).
    pub successor_share: f64,
    /// The longest stretch of bars replayed unchanged from one take (successor chains), bars.
    pub longest_replay_bars: usize,
    /// The longest run of consecutive bars from one take, bars.
    pub longest_take_run_bars: usize,
    /// Distinct takes used.
    pub takes_used: usize,
    /// Distinct segments used (a dance that loops over a few transitions uses few).
    #[serde(default)]
    pub segments_used: usize,
    /// Times the sequence changes role between adjacent bars ([`super::role::role_switches`]:
    /// 0 for a dance that keeps one role).
    #[serde(default)]
    pub role_switches: usize,
}

impl Playback {
    pub fn of(db: &MotionDatabase, segments: &[usize]) -> Playback {
        Playback::of_mirrored(db, segments, &[])
    }

    /// [`Playback::of`] with the bars danced mirrored marked (`mirrored[k]`; missing: not): a
    /// junction plays the take back, and a run stays in its take, only where both bars are
    /// mirrored or neither is (a mirrored bar is another motion than its take's).
    pub fn of_mirrored(db: &MotionDatabase, segments: &[usize], mirrored: &[bool]) -> Playback {
        let take = |s: usize| db.segments[s].take;
        let same_side =
            |k: usize| mirrored.get(k).copied().unwrap_or(false) == mirrored.get(k + 1).copied().unwrap_or(false);
        let mut p = Playback {
            junctions: segments.len().saturating_sub(1),
            longest_replay_bars: segments.len().min(1),
            longest_take_run_bars: segments.len().min(1),
            ..Default::default()
        };
        let (mut replay, mut run) = (1usize, 1usize);
        for (k, w) in segments.windows(2).enumerate() {
            if db.true_successor(w[0]) == Some(w[1]) && same_side(k) {
                p.successor_junctions += 1;
                replay += 1;
            } else {
                replay = 1;
            }
            run = if take(w[0]) == take(w[1]) && same_side(k) { run + 1 } else { 1 };
            p.longest_replay_bars = p.longest_replay_bars.max(replay);
            p.longest_take_run_bars = p.longest_take_run_bars.max(run);
        }
        p.successor_share = if p.junctions == 0 { f64::NAN } else { p.successor_junctions as f64 / p.junctions as f64 };
        let mut takes: Vec<crate::ids::TakeId> = segments.iter().map(|&s| take(s)).collect();
        takes.sort_unstable();
        takes.dedup();
        p.takes_used = takes.len();
        let mut segs = segments.to_vec();
        segs.sort_unstable();
        segs.dedup();
        p.segments_used = segs.len();
        p.role_switches = super::role::role_switches(db, segments);
        p
    }
}
