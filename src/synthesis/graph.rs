//! The layered segment graph and the search for the sequence of least total `1 / S_seg`.
//!
//! Layers: source -> slot 1 -> ... -> slot K -> sink. A fixed slot holds one node (the user's
//! segment); a free slot holds every allowed segment. An edge from segment a in slot k to
//! segment b in slot k+1 costs `1 / max(S_seg(a -> b), eps)` (plus `w (1 - rel(q_{k+1}, b))`
//! when music fit is weighted in). Edges leave each node towards its `graph_k` best successors
//! (by S_seg), and always towards fixed nodes, so the graph stays small on large databases;
//! `graph_k = 0` keeps every edge; on a sparse (top-k) connectivity table the stored successors
//! are used directly. Dijkstra (petgraph's A* with a zero heuristic, walking a graph view whose
//! edges are generated on demand, so nothing is materialised) finds the path; an exact dynamic programme over the same layers and edges is the test
//! oracle, and the two agree on cost. Graphs too large to materialise (over
//! [`MAX_DIJKSTRA_EDGES`]) are solved by that DP, which on a layered DAG is the same optimum.
//!
//! Forbidding the same segment in adjacent slots removes edges, which keeps the search exact. A
//! limit on how often one segment is used anywhere makes the problem path-dependent (a
//! resource-constrained shortest path); it is handled by repair: find the best path, and while
//! a segment is used too often, keep its cheapest uses and remove it from the other free slots,
//! then search again. That is a heuristic: the result obeys the limit but may not be optimal.

use serde::{Deserialize, Serialize};

use crate::features::FeatureTables;

/// Graphs with more edges than this are solved by the layer DP: petgraph's Dijkstra keeps a
/// hash map entry per reached node and a heap entry per relaxed edge, which for tens of millions
/// of edges is seconds; the DP over the same edges is exact and far faster there.
pub const MAX_DIJKSTRA_EDGES: usize = 20_000_000;

/// The successor lists of one layer: for each candidate of a slot, its successors in the next
/// slot (index there, S_seg part of the edge cost), shared between layers that are the same.
pub type LayerLists = std::sync::Arc<Vec<Vec<(u32, f64)>>>;

/// One slot of the dance (one music bar).
#[derive(Clone, Debug, PartialEq)]
pub enum Slot {
    /// The user fixed this segment here.
    Fixed(usize),
    /// Any of these segments may go here.
    Free(Vec<usize>),
}

/// Costs and constraints of the search.
#[derive(Clone, Debug)]
pub struct SearchProblem<'a> {
    pub tables: &'a FeatureTables,
    pub slots: Vec<Slot>,
    /// Per slot, per segment id: music fit rel in [0, 1] (only read when `rel_weight > 0`).
    pub rel: Option<Vec<Vec<f64>>>,
    pub rel_weight: f64,
    pub s_seg_floor: f64,
    pub forbid_adjacent_repeat: bool,
    /// Out-edges kept per node (0 = all).
    pub graph_k: usize,
    /// The variety controls (take-run cap, price of returning to a take), which move the
    /// search onto the expanded graph of [`super::variety`] ([`super::solve`] picks it); None = the
    /// plain graph.
    pub variety: Option<super::rules::VarietyRules>,
    /// The fixed slots danced mirrored, whose junctions S_seg scores from the mirrored motion
    /// ([`super::mirrored`]); empty: every junction from the table.
    pub mirrored: super::mirrored::MirroredSlots,
}

/// The chosen sequence and its cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Path {
    pub segments: Vec<usize>,
    pub cost: f64,
}

impl SearchProblem<'_> {
    /// The variety controls, where they constrain or price anything.
    pub(crate) fn active_variety(&self) -> Option<&super::rules::VarietyRules> {
        self.variety.as_ref().filter(|r| r.is_active())
    }

    pub(crate) fn candidates(&self, k: usize) -> &[usize] {
        match &self.slots[k] {
            Slot::Fixed(s) => std::slice::from_ref(s),
            Slot::Free(v) => v,
        }
    }

    /// S_seg of the junction into slot `k` from segment `a` (slot `k - 1`) to `b`: the
    /// table's, or the mirrored motion's where either slot is mirrored.
    pub fn junction_s_seg(&self, k: usize, a: usize, b: usize) -> f64 {
        if self.mirrored.is_empty() { self.tables.s_seg(a, b) } else { self.mirrored.s_seg(self.tables, k, a, b) }
    }

    /// Mean S_seg over the junctions of a sequence on these slots (0 for fewer than two).
    pub fn mean_junction_s_seg(&self, segments: &[usize]) -> f64 {
        let v: Vec<f64> =
            segments.windows(2).enumerate().map(|(j, w)| self.junction_s_seg(j + 1, w[0], w[1])).collect();
        crate::util::mean(&v).unwrap_or(0.0)
    }

    /// Cost of entering segment `b` in slot `k` from `a` (None for the source).
    pub fn edge_cost(&self, a: Option<usize>, k: usize, b: usize) -> f64 {
        let mut c = match a {
            Some(a) => 1.0 / self.junction_s_seg(k, a, b).max(self.s_seg_floor),
            None => 0.0,
        };
        if self.rel_weight > 0.0 {
            if let Some(rel) = &self.rel {
                c += self.rel_weight * (1.0 - rel[k][b]);
            }
        }
        c
    }

    /// For each candidate of `from` (slot `k`), its successors among `to` (slot `k + 1`) with
    /// the S_seg part of the edge cost, `1 / max(S_seg, eps)`, sorted by index in `to` (CSR
    /// order): every successor, or the `graph_k` best by S_seg (the stored top-k when the table
    /// is sparse; from a mirrored slot, its own row).
    fn successor_lists(&self, k: usize, from: &[usize], to: &[usize], to_fixed: bool) -> Vec<Vec<(u32, f64)>> {
        use rayon::prelude::*;
        let n_all = self.tables.connectivity.len();
        // Segment id -> index in the next slot (u32::MAX when absent).
        let mut pos = vec![u32::MAX; n_all];
        for (j, &b) in to.iter().enumerate() {
            pos[b] = j as u32;
        }
        // A mirrored slot's row is not in the table: it is scored pair by pair.
        let own_row = self.mirrored.contains(k);
        let sparse = !own_row && !self.tables.connectivity.is_dense();
        let keep_all = self.graph_k == 0 || to_fixed || to.len() <= self.graph_k;
        // Where the search builds many layers (the use limit's repair), every successor ranked
        // once ([`FeatureTables::ranked_successors`]): walking a row until k of the next slot's
        // segments are found is the same selection as below when the slot lists its segments
        // in id order (the same total order: S_seg, then id).
        let ranked = self
            .tables
            .ranked
            .get()
            .and_then(|r| r.as_deref())
            .filter(|_| !own_row && to.windows(2).all(|w| w[0] < w[1]));
        // Each worker keeps one scratch row of the whole next slot (dense tables), so a list
        // holds only its k kept entries.
        from.par_iter()
            .map_init(Vec::new, |scratch: &mut Vec<(u32, f64)>, &a| {
                let mut row: Vec<(u32, f64)> = Vec::new();
                if keep_all {
                    row.extend(to.iter().enumerate().map(|(j, &b)| (j as u32, self.junction_s_seg(k + 1, a, b))));
                } else if sparse {
                    // The stored top-k successors, best first: keep those allowed in the next slot.
                    for (b, v) in self.tables.connectivity.row(a) {
                        if pos[b] != u32::MAX && !(self.forbid_adjacent_repeat && a == b) {
                            row.push((pos[b], v as f64));
                            if row.len() == self.graph_k {
                                break;
                            }
                        }
                    }
                } else if let Some(ranked) = ranked {
                    for &b in &ranked[a * n_all..(a + 1) * n_all] {
                        let b = b as usize;
                        if pos[b] != u32::MAX && !(self.forbid_adjacent_repeat && a == b) {
                            row.push((pos[b], self.tables.s_seg(a, b)));
                            if row.len() == self.graph_k {
                                break;
                            }
                        }
                    }
                } else {
                    scratch.clear();
                    scratch.extend(
                        to.iter()
                            .enumerate()
                            .filter(|(_, b)| !(self.forbid_adjacent_repeat && a == **b))
                            .map(|(j, &b)| (j as u32, self.junction_s_seg(k + 1, a, b))),
                    );
                    let kk = self.graph_k.min(scratch.len());
                    if kk > 0 {
                        let cmp = |x: &(u32, f64), y: &(u32, f64)| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0));
                        scratch.select_nth_unstable_by(kk - 1, cmp);
                        row.extend_from_slice(&scratch[..kk]);
                    }
                }
                row.retain(|&(j, _)| !(self.forbid_adjacent_repeat && a == to[j as usize]));
                row.sort_by_key(|e| e.0);
                for e in row.iter_mut() {
                    e.1 = 1.0 / e.1.max(self.s_seg_floor);
                }
                row
            })
            .collect()
    }

    /// The music-fit part of entering segment `b` in slot `k`.
    pub(crate) fn rel_cost(&self, k: usize, b: usize) -> Option<f64> {
        if self.rel_weight > 0.0 { self.rel.as_ref().map(|rel| self.rel_weight * (1.0 - rel[k][b])) } else { None }
    }

    /// Calls `f(k, lists)` for each layer k -> k+1 with the successor lists of slot k, one layer
    /// at a time. A layer between two free bars reuses the lists of the last such layer when
    /// both slots hold the same sets (every one, unless a use limit took segments out of some
    /// slots): the lists depend only on the two sets, and the fixed bars between, whose layers
    /// are their own, do not make them new.
    fn for_each_layer(&self, mut f: impl FnMut(usize, &LayerLists)) {
        let mut free: Option<(usize, LayerLists)> = None;
        for k in 0..self.slots.len().saturating_sub(1) {
            let (from, to) = (self.candidates(k), self.candidates(k + 1));
            let both_free = matches!(self.slots[k], Slot::Free(_)) && matches!(self.slots[k + 1], Slot::Free(_));
            let known = free
                .as_ref()
                .filter(|(pk, _)| both_free && self.candidates(*pk) == from && self.candidates(*pk + 1) == to)
                .map(|(_, l)| l.clone());
            let lists = known.unwrap_or_else(|| {
                LayerLists::new(self.successor_lists(k, from, to, matches!(self.slots[k + 1], Slot::Fixed(_))))
            });
            if both_free {
                free = Some((k, lists.clone()));
            }
            f(k, &lists);
        }
    }

    /// Node numbering: 0 = source, then each slot's candidates, then the sink.
    fn offsets(&self) -> Vec<usize> {
        let mut off = Vec::with_capacity(self.slots.len() + 1);
        let mut o = 1;
        for k in 0..self.slots.len() {
            off.push(o);
            o += self.candidates(k).len();
        }
        off.push(o);
        off
    }

    /// Number of edges the graph would have (for choosing a solver).
    pub fn edge_estimate(&self) -> usize {
        (0..self.slots.len().saturating_sub(1))
            .map(|k| {
                let (a, b) = (self.candidates(k).len(), self.candidates(k + 1).len());
                a * if self.graph_k == 0 { b } else { b.min(self.graph_k) }
            })
            .sum()
    }

    /// The successor lists of every layer ([`SearchProblem::for_each_layer`]'s, kept).
    pub fn layer_lists(&self) -> Vec<LayerLists> {
        let mut out = Vec::with_capacity(self.slots.len().saturating_sub(1));
        self.for_each_layer(|_, lists| out.push(lists.clone()));
        out
    }

    /// Dijkstra over the plain layered graph (petgraph's A* with a zero heuristic), the
    /// variety controls left out. The graph is not materialised: petgraph walks a
    /// [`LayeredGraph`] view whose edges come from the shared successor lists.
    pub fn plain_dijkstra(&self) -> Option<Path> {
        let k_slots = self.slots.len();
        if k_slots == 0 {
            return Some(Path { segments: vec![], cost: 0.0 });
        }
        let off = self.offsets();
        let sink = off[k_slots] as u32;
        let graph = LayeredGraph { problem: self, layers: self.layer_lists(), off };
        let (cost, nodes) = petgraph::algo::astar(&graph, 0u32, |n| n == sink, |e| e.w, |_| 0.0)?;
        let mut segments = Vec::with_capacity(k_slots);
        for &n in &nodes[1..nodes.len() - 1] {
            let (k, i) = graph.locate(n);
            segments.push(self.candidates(k)[i]);
        }
        Some(Path { segments, cost })
    }

    /// The exact dynamic programme over the same layers and edges (the oracle), one layer at a
    /// time (memory: one back-pointer per node), the variety controls left out.
    pub fn plain_dynamic_programme(&self) -> Option<Path> {
        let k_slots = self.slots.len();
        if k_slots == 0 {
            return Some(Path { segments: vec![], cost: 0.0 });
        }
        let mut best: Vec<f64> = self.candidates(0).iter().map(|&b| self.edge_cost(None, 0, b)).collect();
        let mut back: Vec<Vec<u32>> = Vec::with_capacity(k_slots);
        back.push(vec![u32::MAX; best.len()]);
        self.for_each_layer(|k, lists| {
            let to = self.candidates(k + 1);
            let mut next = vec![f64::INFINITY; to.len()];
            let mut bk = vec![u32::MAX; to.len()];
            for (i, list) in lists.iter().enumerate() {
                let bi = best[i];
                if !bi.is_finite() {
                    continue;
                }
                for &(j, c) in list {
                    let c = match self.rel_cost(k + 1, to[j as usize]) {
                        Some(r) => c + r,
                        None => c,
                    };
                    let v = bi + c;
                    let j = j as usize;
                    if v < next[j] || (v == next[j] && (i as u32) < bk[j]) {
                        next[j] = v;
                        bk[j] = i as u32;
                    }
                }
            }
            best = next;
            back.push(bk);
        });
        let (mut j, cost) = best
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .min_by(|a, b| a.1.total_cmp(b.1).then(a.0.cmp(&b.0)))
            .map(|(j, &v)| (j, v))?;
        let mut idx = vec![0usize; k_slots];
        for k in (0..k_slots).rev() {
            idx[k] = j;
            if k > 0 {
                let b = back[k][j];
                if b == u32::MAX {
                    return None;
                }
                j = b as usize;
            }
        }
        let segments = idx.iter().enumerate().map(|(k, &i)| self.candidates(k)[i]).collect();
        Some(Path { segments, cost })
    }

    /// The cost of a given sequence under this problem's edge costs and variety controls
    /// (infinite where the take-run cap forbids it).
    pub fn path_cost(&self, segments: &[usize]) -> f64 {
        let mut c = 0.0;
        let rules = self.active_variety();
        let mut hist = None;
        for (k, &b) in segments.iter().enumerate() {
            c += self.edge_cost(if k == 0 { None } else { Some(segments[k - 1]) }, k, b);
            if let Some(r) = rules {
                hist = match hist {
                    None => Some(r.start(b)),
                    Some(h) => {
                        let both_fixed =
                            matches!(self.slots[k - 1], Slot::Fixed(_)) && matches!(self.slots[k], Slot::Fixed(_));
                        match r.step(&h, b, both_fixed) {
                            Some((extra, next)) => {
                                c += extra;
                                Some(next)
                            }
                            None => return f64::INFINITY,
                        }
                    }
                };
            }
        }
        c
    }
}

/// The layered graph as petgraph sees it: node 0 is the source, then each slot's candidates,
/// then the sink; edges are generated on demand from the successor lists.
pub struct LayeredGraph<'p> {
    problem: &'p SearchProblem<'p>,
    layers: Vec<LayerLists>,
    off: Vec<usize>,
}

/// An edge of the layered graph (source, target, cost).
#[derive(Clone, Copy, Debug)]
pub struct LayeredEdge {
    pub s: u32,
    pub t: u32,
    pub w: f64,
}

impl petgraph::visit::EdgeRef for LayeredEdge {
    type NodeId = u32;
    type EdgeId = (u32, u32);
    type Weight = f64;
    fn source(&self) -> u32 {
        self.s
    }
    fn target(&self) -> u32 {
        self.t
    }
    fn weight(&self) -> &f64 {
        &self.w
    }
    fn id(&self) -> (u32, u32) {
        (self.s, self.t)
    }
}

impl LayeredGraph<'_> {
    fn slots(&self) -> usize {
        self.off.len() - 1
    }

    /// (slot, index in the slot) of a candidate node.
    fn locate(&self, n: u32) -> (usize, usize) {
        let n = n as usize;
        let k = self.off.partition_point(|&o| o <= n) - 1;
        (k, n - self.off[k])
    }

    fn out_edges(&self, n: u32) -> Vec<LayeredEdge> {
        let p = self.problem;
        let k_slots = self.slots();
        let sink = self.off[k_slots] as u32;
        if n == 0 {
            return p
                .candidates(0)
                .iter()
                .enumerate()
                .map(|(j, &b)| LayeredEdge { s: 0, t: (self.off[0] + j) as u32, w: p.edge_cost(None, 0, b) })
                .collect();
        }
        if n >= sink {
            return Vec::new();
        }
        let (k, i) = self.locate(n);
        if k + 1 == k_slots {
            return vec![LayeredEdge { s: n, t: sink, w: 0.0 }];
        }
        let to = p.candidates(k + 1);
        self.layers[k][i]
            .iter()
            .map(|&(j, c)| {
                let w = match p.rel_cost(k + 1, to[j as usize]) {
                    Some(r) => c + r,
                    None => c,
                };
                LayeredEdge { s: n, t: (self.off[k + 1] + j as usize) as u32, w }
            })
            .collect()
    }
}

impl petgraph::visit::GraphBase for LayeredGraph<'_> {
    type NodeId = u32;
    type EdgeId = (u32, u32);
}

impl petgraph::visit::Data for LayeredGraph<'_> {
    type NodeWeight = ();
    type EdgeWeight = f64;
}

impl<'a, 'p> petgraph::visit::IntoNeighbors for &'a LayeredGraph<'p> {
    type Neighbors = std::vec::IntoIter<u32>;
    fn neighbors(self, n: u32) -> Self::Neighbors {
        self.out_edges(n).into_iter().map(|e| e.t).collect::<Vec<_>>().into_iter()
    }
}

impl<'a, 'p> petgraph::visit::IntoEdgeReferences for &'a LayeredGraph<'p> {
    type EdgeRef = LayeredEdge;
    type EdgeReferences = std::vec::IntoIter<LayeredEdge>;
    fn edge_references(self) -> Self::EdgeReferences {
        let last = self.off[self.slots()] as u32;
        (0..last).flat_map(|n| self.out_edges(n)).collect::<Vec<_>>().into_iter()
    }
}

impl<'a, 'p> petgraph::visit::IntoEdges for &'a LayeredGraph<'p> {
    type Edges = std::vec::IntoIter<LayeredEdge>;
    fn edges(self, n: u32) -> Self::Edges {
        self.out_edges(n).into_iter()
    }
}

impl petgraph::visit::Visitable for LayeredGraph<'_> {
    type Map = std::collections::HashSet<u32>;
    fn visit_map(&self) -> Self::Map {
        std::collections::HashSet::new()
    }
    fn reset_map(&self, map: &mut Self::Map) {
        map.clear();
    }
}
