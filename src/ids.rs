//! Ids as types: a segment of the database, a take of it and a bar of the song are different
//! numbers, and a function that takes `(BarIndex, SegmentId)` cannot be called the wrong way
//! round. The takes are indexed by their id (`db.takes[segment.take]`). Each is a
//! plain index underneath (the position in its table, from 0); JSON and the tables keep plain
//! numbers (`#[serde(transparent)]`). The conversions live here and nowhere
//! else: `SegmentId::from(usize)` where an index becomes an id, `id.index()` where an id indexes
//! a table.

use serde::{Deserialize, Serialize};

macro_rules! index_id {
    ($(#[$doc:meta])* $name:ident, $what:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $name(pub usize);

        impl $name {
            /// The position in its table.
            pub const fn index(self) -> usize {
                self.0
            }
        }

        impl From<usize> for $name {
            fn from(i: usize) -> Self {
                $name(i)
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                self.0.fmt(f)
            }
        }

        impl $name {
            /// What the id names, for messages ("segment", "bar", "take").
            pub const WHAT: &'static str = $what;
        }
    };
}

index_id!(
    /// A segment of the database: its position in `MotionDatabase::segments` (and in every
    /// feature table over segments).
    SegmentId,
    "segment"
);
index_id!(
    /// A bar of the song: its position in `MusicAnalysis::bars`, from 0.
    BarIndex,
    "bar"
);

index_id!(
    /// A take (one captured file) of the database: its position in `MotionDatabase::takes`.
    TakeId,
    "take"
);

impl std::ops::Index<TakeId> for [crate::motion::Take] {
    type Output = crate::motion::Take;
    fn index(&self, id: TakeId) -> &crate::motion::Take {
        &self[id.index()]
    }
}

impl std::ops::Index<TakeId> for Vec<crate::motion::Take> {
    type Output = crate::motion::Take;
    fn index(&self, id: TakeId) -> &crate::motion::Take {
        &self[id.index()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_plain_numbers_in_json_and_round_trip() {
        let s = SegmentId(17);
        assert_eq!(serde_json::to_string(&s).unwrap(), "17");
        assert_eq!(serde_json::from_str::<BarIndex>("4").unwrap(), BarIndex(4));
        assert_eq!(SegmentId::from(5).index(), 5);
        assert_eq!(format!("{} {}", BarIndex::WHAT, BarIndex(2)), "bar 2");
    }
}
