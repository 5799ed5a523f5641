//! The variety controls of a synthesis search (a take-run cap, a price on returning to a take;
//! [`super::variety`] explains both and the graph they are searched on), and the history of
//! takes a path carries through them.

use crate::motion::MotionDatabase;

/// The largest cap and window: run lengths and ages are counted in a byte.
pub const MAX_BARS: usize = 64;

/// No take (a history that tracks nothing).
pub(crate) const NONE: u16 = u16::MAX;

/// The variety controls of a search, with the take of every segment.
#[derive(Clone, Debug, PartialEq)]
pub struct VarietyRules {
    /// At most this many consecutive bars from one take (0 = no cap).
    pub max_take_run: usize,
    /// Added cost of returning to the take most recently left within `reuse_window` bars.
    pub reuse_penalty: f64,
    pub reuse_window: usize,
    /// The take of every segment id.
    pub take_of: Vec<u16>,
}

/// What a state remembers of the bars before: the current take and how many bars it has
/// lasted, the take most recently left and how many bars ago its last bar was (`NONE` once
/// that is more than the window, or when nothing is tracked).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct History {
    pub take: u16,
    pub run: u8,
    pub left: u16,
    pub age: u8,
}

impl VarietyRules {
    /// The rules of the settings for a database, or None when they change nothing.
    pub fn of(
        db: &MotionDatabase,
        max_take_run: usize,
        reuse_penalty: f64,
        reuse_window: usize,
    ) -> Option<VarietyRules> {
        let r = VarietyRules {
            max_take_run,
            reuse_penalty,
            reuse_window,
            take_of: db.segments.iter().map(|s| s.take.index().min(NONE as usize - 1) as u16).collect(),
        };
        r.is_active().then_some(r)
    }

    /// Whether the rules constrain or price anything.
    pub fn is_active(&self) -> bool {
        self.max_take_run > 0 || self.prices_returns()
    }

    fn prices_returns(&self) -> bool {
        self.reuse_penalty > 0.0 && self.reuse_window > 0
    }

    /// Run lengths are told apart up to this (beyond the cap nothing differs).
    fn run_limit(&self) -> usize {
        self.max_take_run.clamp(1, MAX_BARS)
    }

    /// The history after the first bar holds `segment`.
    pub fn start(&self, segment: usize) -> History {
        History { take: self.take_of[segment], run: 1, left: NONE, age: 0 }
    }

    /// Entering `segment` after a bar whose history is `h`: the added cost and the new history,
    /// or None where the cap forbids it. `both_fixed`: the previous bar and this one are fixed.
    pub fn step(&self, h: &History, segment: usize, both_fixed: bool) -> Option<(f64, History)> {
        let t = self.take_of[segment];
        let window = if self.prices_returns() { self.reuse_window.min(MAX_BARS) } else { 0 };
        if t == h.take {
            if self.max_take_run > 0 && h.run as usize + 1 > self.max_take_run && !both_fixed {
                return None;
            }
            let age = h.age as usize + 1;
            let (left, age) = if h.left != NONE && age < window { (h.left, age as u8) } else { (NONE, 0) };
            return Some((0.0, History { take: t, run: (h.run as usize + 1).min(self.run_limit()) as u8, left, age }));
        }
        // The take just left was last danced one bar before the entered one; the one left
        // before it, `age + 1` bars before.
        let cost = if window > 0 && t == h.left && (h.age as usize) < window { self.reuse_penalty } else { 0.0 };
        let left = if window > 1 { h.take } else { NONE };
        Some((cost, History { take: t, run: 1, left, age: if left == NONE { 0 } else { 1 } }))
    }
}
