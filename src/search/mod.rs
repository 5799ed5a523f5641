//! Candidate search with relevance feedback (paper section 1.1, Eq. 1 and 3; METHOD.md section 4).

pub mod bank;
pub mod learned;
pub mod schedule;
pub mod session;
pub mod taste;
pub mod taste_file;
pub mod users;

use serde::{Deserialize, Serialize};

pub use schedule::Schedule;
pub use session::{Arm, PhiSpread, Round, Session};
pub use taste::TasteTable;
pub use users::{
    Decider, DecisionRule, Policy, ReplayRounds, TargetSpace, TargetSpec, TasteUnit, UserContext, UserSpec,
};

/// Rocchio weights: `q' = a q + b mean(liked) - c mean(rejected)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RocchioSettings {
    /// Weight of the previous query. Default 1.0.
    pub a: f64,
    /// Weight of the liked centroid. Default 0.75.
    pub b: f64,
    /// Weight of the rejected centroid. Default 0.15.
    pub c: f64,
    /// Turn feedback off (the query never moves; rel stays the music fit alone). Default false.
    pub disabled: bool,
}

impl Default for RocchioSettings {
    fn default() -> Self {
        Self { a: 1.0, b: 0.75, c: 0.15, disabled: false }
    }
}

/// Settings of a search session (`[search]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchSettings {
    /// Candidates shown per round (n). Default 6.
    pub candidates: usize,
    /// Feedback rounds of a session. Default 8.
    pub rounds: usize,
    /// rho of Eq. 1 (relevance against diversity/preference), by round. Default constant 0.5.
    pub rho: Schedule,
    /// tau of Eq. 3 (diversity against preference), by round. Default exponential from 0.9,
    /// gamma 0.7, floor 0.05: it falls as the rounds go on, as in the paper.
    pub tau: Schedule,
    /// Leave out candidates shown in earlier rounds of the session. Default true.
    pub exclude_shown: bool,
    /// Once feedback exists, `rel' = lambda rel + (1 - lambda) cos01(query, f(m))`. Default 0.5.
    pub feedback_lambda: f64,
    pub rocchio: RocchioSettings,
    /// A shown segment within this D of the target counts as finding it (target seekers in
    /// the system's space). Default 0.15.
    pub target_radius_d: f64,
    /// Under `terms = "scaled"`: stretch max Sim over L onto [0, 1] over the pool (by its
    /// minimum and maximum), as D~ is, so that tau weighs two terms on one scale. Default true
    /// (see [`session`] for the measurement behind it). Ranks ignore it.
    pub normalize_sim: bool,
    /// How each term of Eq. 1 and 3 (rel', D~ and the preference term) is put on [0, 1] over
    /// the pool: `"rank"` (each by its rank over the pool, D~ at each greedy step over the
    /// members still to choose from, so that every term spreads alike and rho and tau mean
    /// what they say; METHOD 4) or
    /// `"scaled"` (rel' as it is, D~ divided by its largest value, S~ stretched by its least
    /// and largest when `normalize_sim`: the numbers measured before). Default `"rank"`.
    pub terms: TermScale,
    /// The space the Rocchio query lives in for this search: `"eigen"` or `"kinetic"`.
    /// Default: `features.feedback_space`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_space: Option<crate::features::FeedbackSpace>,
    /// How likes and rejections move the search: `"rocchio"` (the paper's query and Sim to the
    /// liked segments) or `"learned"` (a Gaussian-process preference model over the feature
    /// bank, [`learned`]). Default `"rocchio"`.
    #[serde(skip_serializing_if = "FeedbackKind::is_rocchio")]
    pub feedback: FeedbackKind,
}

/// How the search puts the terms of Eq. 1 and 3 on one scale (`search.terms`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TermScale {
    /// Each term by its rank over the pool, onto [0, 1].
    #[default]
    Rank,
    /// rel' raw, D~ over its pool maximum, S~ stretched by its pool extremes (`normalize_sim`).
    Scaled,
}

/// How feedback moves the search (`search.feedback`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedbackKind {
    /// The paper's: Rocchio's query blended into rel, max Sim to the liked segments in Phi.
    #[default]
    Rocchio,
    /// A preference model learned from the choices ([`learned`]).
    Learned,
}

impl FeedbackKind {
    pub fn name(self) -> &'static str {
        match self {
            FeedbackKind::Rocchio => "rocchio",
            FeedbackKind::Learned => "learned",
        }
    }

    fn is_rocchio(&self) -> bool {
        *self == FeedbackKind::Rocchio
    }
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self {
            candidates: 6,
            rounds: 8,
            rho: Schedule::Constant { value: 0.5 },
            tau: Schedule::Exponential { start: 0.9, gamma: 0.7, min: 0.05 },
            exclude_shown: true,
            feedback_lambda: 0.5,
            rocchio: RocchioSettings::default(),
            target_radius_d: 0.15,
            normalize_sim: true,
            terms: TermScale::Rank,
            feedback_space: None,
            feedback: FeedbackKind::Rocchio,
        }
    }
}

impl SearchSettings {
    pub fn validate(&self) -> Result<(), crate::util::toml_file::InvalidSetting> {
        if self.candidates == 0 {
            return Err("search.candidates must be at least 1".into());
        }
        if self.rounds == 0 {
            return Err("search.rounds must be at least 1 (a session shows at least one round)".into());
        }
        if !(0.0..=1.0).contains(&self.feedback_lambda) {
            return Err(format!("search.feedback_lambda must lie in [0, 1], got {}", self.feedback_lambda).into());
        }
        use crate::util::toml_file::in_range;
        in_range("search.candidates", self.candidates, 1, 100)?;
        in_range("search.rounds", self.rounds, 1, 1000)?;
        in_range("search.rocchio.a", self.rocchio.a, 0.0, 10.0)?;
        in_range("search.rocchio.b", self.rocchio.b, 0.0, 10.0)?;
        in_range("search.rocchio.c", self.rocchio.c, 0.0, 10.0)?;
        in_range("search.target_radius_d", self.target_radius_d, 0.0, 10.0)?;
        self.rho.validate("search.rho")?;
        self.tau.validate("search.tau")?;
        Ok(())
    }
}

/// Why a session cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SearchError {
    /// The user's spec is not allowed (named field).
    #[error(transparent)]
    User(#[from] crate::util::toml_file::InvalidSetting),
    #[error("user {user:?} needs the segment properties (no taste table was given)")]
    NeedsTaste { user: String },
    /// A hidden target that names nothing the session may show.
    #[error("{0}")]
    Target(String),
    /// A replayed session log that cannot be used.
    #[error("replay: {0}")]
    Replay(String),
    /// A utility table (`kind = "table"`) that cannot be used.
    #[error("{0}")]
    Table(String),
    /// The bodies the taste table reads.
    #[error(transparent)]
    Motion(#[from] crate::motion::MotionError),
}
