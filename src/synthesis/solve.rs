//! Which graph a synthesis search is solved on: the plain layered graph ([`super::graph`]), or,
//! where variety controls constrain or price anything, the expanded graph of
//! [`super::variety`]; and the repair loop of the use limit.

use super::graph::{MAX_DIJKSTRA_EDGES, Path, SearchProblem, Slot};
use super::variety::ExpandedGraph;

impl SearchProblem<'_> {
    /// Dijkstra over the graph the problem's rules imply (plain or expanded).
    pub fn dijkstra(&self) -> Option<Path> {
        match self.active_variety() {
            Some(rules) => ExpandedGraph::new(self, rules).dijkstra(),
            None => self.plain_dijkstra(),
        }
    }

    /// The exact dynamic programme over the graph the problem's rules imply (the oracle).
    pub fn dynamic_programme(&self) -> Option<Path> {
        match self.active_variety() {
            Some(rules) => ExpandedGraph::new(self, rules).dynamic_programme(),
            None => self.plain_dynamic_programme(),
        }
    }

    /// Dijkstra where the graph fits comfortably in memory; beyond `MAX_DIJKSTRA_EDGES` the
    /// exact layer DP over the same graph (on a layered DAG both find the same optimum, which
    /// the tests check).
    pub fn shortest_path(&self) -> Option<Path> {
        if self.active_variety().is_some() {
            // The expanded graph is searched lazily; its full DP would enumerate every history.
            return self.dijkstra();
        }
        if self.edge_estimate() <= MAX_DIJKSTRA_EDGES { self.dijkstra() } else { self.dynamic_programme() }
    }
}

/// Searches, then repairs the path until no segment is used more than `max_uses` times
/// (0 = no limit). See the module doc: exact without the limit, a heuristic with it.
pub fn solve(problem: &SearchProblem, max_uses: usize) -> Option<Path> {
    if max_uses > 0 {
        // The repair searches again with other slots each time: rank successors once.
        problem.tables.ranked_successors();
    }
    let mut p = problem.clone();
    loop {
        let path = p.shortest_path()?;
        if max_uses == 0 {
            return Some(path);
        }
        let mut counts = std::collections::BTreeMap::<usize, Vec<usize>>::new();
        for (k, &s) in path.segments.iter().enumerate() {
            counts.entry(s).or_default().push(k);
        }
        let Some((&seg, slots)) = counts.iter().find(|(_, v)| v.len() > max_uses) else {
            return Some(path);
        };
        // Keep the uses whose incoming edge is cheapest (fixed uses always stay).
        let mut uses: Vec<(bool, f64, usize)> = slots
            .iter()
            .map(|&k| {
                let fixed = matches!(p.slots[k], Slot::Fixed(_));
                let prev = if k == 0 { None } else { Some(path.segments[k - 1]) };
                (!fixed, p.edge_cost(prev, k, seg), k)
            })
            .collect();
        uses.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut removed = false;
        for &(free, _, k) in uses.iter().skip(max_uses) {
            if free {
                if let Slot::Free(v) = &mut p.slots[k] {
                    v.retain(|&s| s != seg);
                    removed = true;
                }
            }
        }
        if !removed {
            // Only fixed uses exceed the limit: the user asked for them.
            return Some(path);
        }
    }
}
