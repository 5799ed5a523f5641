//! Fixed bars danced mirrored ([`crate::motion::mirror`]), and the S_seg of their junctions.
//!
//! A mirrored segment is a motion the database does not hold, so its junctions cannot be read
//! from the S_seg table. Its boundary link states are computed from the mirrored poses
//! themselves ([`crate::features::body::BodyFrames::mirrored_link_states`]) and every junction
//! into or out of a mirrored bar is scored with the same S_seg as the table's
//! ([`crate::features::connectivity::s_seg_pair`]); the search around it then finds the
//! segments that join the mirrored motion best, not the original. Only fixed bars are
//! mirrored: a person mirrors a segment they chose.

use std::collections::BTreeMap;

use crate::features::FeatureTables;
use crate::features::connectivity::{LinkStates, s_seg_pair};

/// The mirrored fixed slots of a search, each with its segment's mirrored boundary (end,
/// start). Empty: no bar mirrored, and every junction from the table.
#[derive(Clone, Debug, Default)]
pub struct MirroredSlots {
    states: BTreeMap<usize, (LinkStates, LinkStates)>,
}

impl MirroredSlots {
    /// The mirrored boundaries of `segment` on each slot of `slots` (slot, segment).
    pub fn of(
        db: &crate::features::Database,
        slots: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<MirroredSlots, super::SynthesisError> {
        let frames = crate::features::body::BodyFrames::new(db, &db.features().settings);
        let tables = db.features();
        let same = frames.links.len() == tables.links.len()
            && frames.links.iter().zip(&tables.links).all(|(l, (p, c, _))| l.parent_name == *p && l.child_name == *c);
        if !same {
            return Err(super::SynthesisError::Mirror(
                "the database's feature tables name other links than its skeleton has: rebuild the database".into(),
            ));
        }
        let mut mirrors: BTreeMap<usize, crate::motion::mirror::Mirror> = BTreeMap::new();
        let mut states = BTreeMap::new();
        for (slot, segment) in slots {
            let skeleton = db.takes[db.segments[segment].take].skeleton;
            let mirror = match mirrors.entry(skeleton) {
                std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::btree_map::Entry::Vacant(e) => e.insert(
                    crate::motion::mirror::Mirror::of(&db.skeletons[skeleton], &db.figure().joint_map)
                        .map_err(|e| super::SynthesisError::Mirror(e.to_string()))?,
                ),
            };
            states.insert(slot, frames.mirrored_link_states(db, segment, mirror));
        }
        Ok(MirroredSlots { states })
    }

    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    pub fn contains(&self, slot: usize) -> bool {
        self.states.contains_key(&slot)
    }

    /// S_seg of the junction into slot `k` (`k >= 1`) from segment `a` in slot `k - 1` to `b`
    /// in slot `k`, each side mirrored where its slot is.
    pub fn s_seg(&self, tables: &FeatureTables, k: usize, a: usize, b: usize) -> f64 {
        let from = k.checked_sub(1).and_then(|j| self.states.get(&j));
        let into = self.states.get(&k);
        let eps = tables.settings.move_epsilon_m as f32;
        match (from, into) {
            (None, None) => tables.s_seg(a, b),
            (Some((end, _)), None) => s_seg_pair(end, 0, &tables.starts, b, eps) as f64,
            (None, Some((_, start))) => s_seg_pair(&tables.ends, a, start, 0, eps) as f64,
            (Some((end, _)), Some((_, start))) => s_seg_pair(end, 0, start, 0, eps) as f64,
        }
    }
}
