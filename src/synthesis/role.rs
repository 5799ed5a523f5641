//! Which dancer a dance is made of (`[synthesis] role`).
//!
//! The salsa database is a couple's: every take is one partner's part (its `role` label, from
//! the manifest: `lead` or `follow`), and partners of one take dance together
//! (`[[partners]]`). A dance that mixes the two switches between a leader's and a follower's
//! steps, which no dancer does, so a dance keeps one role:
//!
//! - `auto` (the default): the role of the first fixed segment (by bar), else `lead`; on a
//!   database without role labels, every segment.
//! - `lead`, `follow`: that role's segments only.
//! - `any`: every role mixed (the behaviour before roles were kept; on request only).
//! - `couple`: a unit is a couple segment : the leader's segment stands for the
//!   pair, and the follower's piece of the same counts goes with it
//!   ([`MotionDatabase::couple_partners`]).
//!
//! The search shows the same segments synthesis may use ([`super::allowed_segments`]), so the
//! candidates are the dance's role too. Fixed segments of another role are refused with the
//! bar that holds them.

use serde::{Deserialize, Serialize};

use crate::motion::MotionDatabase;

use super::{FixedBars, SynthesisError};

/// The `[synthesis] role` setting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RoleSetting {
    /// The first fixed segment's role, else `lead` (every segment where no take has a role).
    #[default]
    Auto,
    Lead,
    Follow,
    /// Every role mixed.
    Any,
    /// Couple segments: both partners of a pair on the same counts.
    Couple,
}

impl RoleSetting {
    pub fn name(self) -> &'static str {
        match self {
            RoleSetting::Auto => "auto",
            RoleSetting::Lead => "lead",
            RoleSetting::Follow => "follow",
            RoleSetting::Any => "any",
            RoleSetting::Couple => "couple",
        }
    }
}

use crate::motion::database::LEAD;

/// What a dance is made of, once the setting is resolved against the database and the fixed
/// bars.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DanceRole {
    /// Segments whose take carries this `role` label.
    One(String),
    /// Every segment (`any`, or a database without role labels).
    Every,
    /// Couple segments, each named by its leader's segment.
    Couple,
}

impl DanceRole {
    /// The name the plan and the tables show (`lead`, `follow`, `any`, `couple`).
    pub fn name(&self) -> &str {
        match self {
            DanceRole::One(r) => r,
            DanceRole::Every => "any",
            DanceRole::Couple => "couple",
        }
    }
}

/// Resolves the setting: `auto` takes the first fixed segment's role (by bar), else `lead`; a
/// named role must exist in the database; every fixed segment must be of the role the dance
/// keeps (or, for couples, be the leader's piece of a couple segment).
pub fn dance_role(db: &MotionDatabase, fixed: &FixedBars, setting: RoleSetting) -> Result<DanceRole, SynthesisError> {
    let role_of = |s: usize| db.segment_take(s).role();
    let has_role = |r: &str| db.takes.iter().any(|t| t.role() == Some(r));
    let role = match setting {
        RoleSetting::Any => return Ok(DanceRole::Every),
        RoleSetting::Couple => {
            let partners = db.couple_partners();
            if let Some((&bar, &s)) = fixed.iter().find(|(_, s)| partners[s.index()].is_none()) {
                return Err(SynthesisError::NotACouple { bar: bar.index(), segment: s.index() });
            }
            return Ok(DanceRole::Couple);
        }
        RoleSetting::Lead | RoleSetting::Follow => {
            let r = setting.name();
            if !has_role(r) {
                return Err(SynthesisError::NoSuchRole { role: r.to_string() });
            }
            r.to_string()
        }
        RoleSetting::Auto => match fixed.values().find_map(|s| role_of(s.index())) {
            Some(r) => r.to_string(),
            None if has_role(LEAD) => LEAD.to_string(),
            None => return Ok(DanceRole::Every),
        },
    };
    if let Some((&bar, &s)) = fixed.iter().find(|(_, s)| role_of(s.index()) != Some(role.as_str())) {
        return Err(SynthesisError::RoleMismatch {
            bar: bar.index(),
            segment: s.index(),
            its: role_of(s.index()).unwrap_or("none").to_string(),
            role,
            setting: setting.name(),
        });
    }
    Ok(DanceRole::One(role))
}

/// Whether each segment may stand in a dance of `role` (before skeletons and glitches).
pub fn role_mask(db: &MotionDatabase, role: &DanceRole) -> Vec<bool> {
    match role {
        DanceRole::Every => vec![true; db.segments.len()],
        DanceRole::One(r) => (0..db.segments.len()).map(|s| db.segment_take(s).role() == Some(r.as_str())).collect(),
        DanceRole::Couple => db.couple_partners().iter().map(Option::is_some).collect(),
    }
}

/// Times a sequence changes role between adjacent bars (0 for a dance that keeps one; a
/// segment without a role label counts as a role of its own).
pub fn role_switches(db: &MotionDatabase, segments: &[usize]) -> usize {
    segments.windows(2).filter(|w| db.segment_take(w[0]).role() != db.segment_take(w[1]).role()).count()
}
