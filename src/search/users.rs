//! Simulated choreographers, written in the config, not in code.
//!
//! A user with a taste has a *utility* over every segment, z-scored over the segments it may
//! be shown, and judges each round by it: it likes its `likes` best candidates (softmax over
//! utility / `temperature` when that is above 0) and rejects the rest. Its success is scored in
//! that same utility ([`Scorer`]): `hit` (something in the top 1 % of the database by the
//! utility has been shown) and `regret` (the best utility in the database minus the best shown,
//! in z units), never in the system's own D alone.
//!
//! ```toml
//! [[users]]
//! name = "seeker"
//! kind = "target"                   # wants what is nearest a hidden target
//! target = { kind = "random" }      # or { kind = "segment", id = 12 } or { kind = "label", key = "role", value = "follow" }
//! space = "kinetic"                 # judges by distance in: "system" (D, the default), "kinetic", "geometric"
//! likes = 1
//!
//! [[users]]
//! name = "arms"
//! kind = "style"                    # a weighted sum of z-scored segment properties
//! weights = { arm_energy = 1.0, turn_rate = -0.5 }
//! temperature = 0.5                 # every user: softmax noise over its z-utility (0 = its best)
//! random_clicks = 0.1               # every user: a share of its likes given to a random candidate
//! change_taste_after = 5            # every user with a taste: a second taste from round 5 on
//! second_weights = { travel = 1.0 }
//!
//! [[users]]
//! name = "many-tastes"
//! kind = "style"
//! draw = 3                          # each seed draws its own taste: 3 properties, random signs
//! decider = "probit"                # or "softmax" (the default), "satisfice" (with accept = 0.05)
//! music_weight = 0.5                # every user: z(taste) + 0.5 z(music fit of the bar)
//!
//! [[users]]
//! name = "outside"
//! kind = "table"                    # utilities computed outside the project
//! utility = "data/tastes/hands-at-shoulders.csv"   # file,start_frame,utility
//!
//! [[users]]
//! name = "nobody"
//! kind = "noise"                    # a random utility per segment (fixed per seed): no taste
//!
//! [[users]]
//! name = "energetic"
//! kind = "intensity"                # likes the most energetic (mean W(f))
//!
//! [[users]]
//! name = "coin"
//! kind = "random"                   # likes each candidate with a probability; no utility
//! like_probability = 0.3
//!
//! [[users]]
//! name = "by-hand"
//! kind = "scripted"                 # positions within each round's candidates (0-based)
//! rounds = [{ like = [0], reject = [1, 2] }, { like = [3, 4] }]
//! ```
//!
//! Style properties are those of [`super::taste::PROPERTIES`]. A target seeker's utility is
//! minus its distance to the target in its space: D for `system`, Euclidean distance of the
//! z-scored kinetic features (Onuma et al.) for `kinetic`, of the z-scored geometric features
//! (Mueller et al.) for `geometric`. `random_clicks = p`: each like is, with probability p,
//! given to a uniformly random candidate instead of the user's choice (its rejections, the
//! rest, inherit the noise).
//!
//! How a user decides ([`DecisionRule`]): `softmax` (Luce 1959; Bradley-Terry, Plackett-Luce),
//! `probit` (Thurstone 1927: Gaussian noise on the utility), `satisfice` (Simon 1955: every
//! candidate good enough, possibly none). A learner judged only by users of its own likelihood
//! family flatters itself (METHOD.md section 7). The runs table records each user's taste in
//! words (`taste`), how it varies (`taste_unit`: `fixed`, `seed`, `session`; what the
//! comparisons cluster by) and its rule (`decider`).

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::taste::{PROPERTIES, TasteTable};
use crate::features::FeatureTables;
use crate::motion::MotionDatabase;

/// What a target seeker is looking for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetSpec {
    /// A random segment, drawn from the session's seed.
    Random,
    /// One segment.
    Segment { id: usize },
    /// Any segment whose take carries this label.
    Label { key: String, value: String },
}

/// The space a target seeker judges in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetSpace {
    /// The system's own D (the search's measure).
    #[default]
    System,
    /// Euclidean distance of z-scored kinetic features.
    Kinetic,
    /// Euclidean distance of z-scored geometric features.
    Geometric,
}

/// One scripted round: positions (0-based) of the candidates to like and to reject.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScriptedRound {
    pub like: Vec<usize>,
    pub reject: Vec<usize>,
}

/// A simulated user's kind and taste.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Policy {
    /// Wants what is nearest a hidden target in its space.
    Target {
        target: TargetSpec,
        #[serde(default)]
        space: TargetSpace,
        #[serde(default = "one")]
        likes: usize,
        #[serde(default = "yes")]
        reject_rest: bool,
        /// The target from `change_taste_after` on. Default: a new random target.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        second_target: Option<TargetSpec>,
    },
    /// Wants a weighted sum of z-scored segment properties: the `weights` given, or with
    /// `draw = K` a taste of its own for every seed (K properties drawn without replacement,
    /// each with a random sign and a weight drawn uniformly from [0.5, 1.5]; the same for
    /// every track and part of that seed, so a seed is one taste).
    Style {
        #[serde(default)]
        weights: BTreeMap<String, f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        draw: Option<usize>,
        /// The weights from `change_taste_after` on (required with it).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        second_weights: Option<BTreeMap<String, f64>>,
        #[serde(default = "one")]
        likes: usize,
        #[serde(default = "yes")]
        reject_rest: bool,
    },
    /// A utility of pure noise: a new standard normal value per segment, fixed per seed (and
    /// redrawn at `change_taste_after`). The negative control: no real taste.
    Noise {
        #[serde(default = "one")]
        likes: usize,
        #[serde(default = "yes")]
        reject_rest: bool,
    },
    /// A utility per segment computed outside the project (a script, a person's ratings):
    /// a CSV with the columns `file,start_frame,utility` (see [`super::taste_file`]).
    Table {
        utility: std::path::PathBuf,
        #[serde(default = "one")]
        likes: usize,
        #[serde(default = "yes")]
        reject_rest: bool,
    },
    /// Wants the most energetic segments (highest mean intensity).
    Intensity {
        #[serde(default = "one")]
        likes: usize,
        #[serde(default = "yes")]
        reject_rest: bool,
    },
    /// Likes each candidate with a probability, rejects the others; its own seed. No utility.
    Random {
        #[serde(default = "third")]
        like_probability: f64,
        #[serde(default)]
        seed: u64,
    },
    /// A fixed list of decisions per round; rounds past the list judge nothing. No utility.
    Scripted { rounds: Vec<ScriptedRound> },
    /// A real person's decisions, read from a `choreo serve` session log: on bar k, round r,
    /// the segments they liked and rejected in their round r of bar k (by segment id, so a
    /// replay on the same database and settings shows the same rounds). Rounds and bars the
    /// log lacks judge nothing; a logged segment that is not among the candidates shown is
    /// skipped with a warning. No utility.
    Replay { log: std::path::PathBuf },
}

fn default_name() -> String {
    "user".into()
}
fn one() -> usize {
    1
}
fn yes() -> bool {
    true
}
fn third() -> f64 {
    1.0 / 3.0
}

/// A named user as the config writes it: its kind and taste, and how it clicks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UserSpec {
    /// Name in configs, run ids and tables. Default `user` (for a lone `--policy-file`).
    #[serde(default = "default_name")]
    pub name: String,
    /// Softmax temperature over the user's z-scored utility; 0 always takes its best. Default 0.
    #[serde(default)]
    pub temperature: f64,
    /// Share (0..1) of likes given to a uniformly random candidate. Default 0.
    #[serde(default)]
    pub random_clicks: f64,
    /// From this round (0-based) on, the user wants its second taste. Default: never.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub change_taste_after: Option<usize>,
    /// How the user turns utilities into likes. Default `softmax`.
    #[serde(default, skip_serializing_if = "is_default")]
    pub decider: DecisionRule,
    /// `decider = "satisfice"`: the share of the database (by utility) the user accepts.
    /// Default 0.05.
    #[serde(default = "default_accept", skip_serializing_if = "is_default_accept")]
    pub accept: f64,
    /// Mixes the z-scored music fit of the bar into the utility: `z(taste) + w z(rel)`, then
    /// z-scored again. Default 0 (the taste alone).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub music_weight: f64,
    #[serde(flatten)]
    pub policy: Policy,
}

/// How a user with a utility decides each round (every rule also takes `random_clicks`).
///
/// - `softmax`: Luce's choice axiom, the Bradley-Terry / Plackett-Luce model: its `likes`
///   picks are drawn one after another with probability proportional to
///   `exp(utility / temperature)` (0: its best). The search's own likelihood family.
/// - `probit`: Thurstone's (1927) case V random utility: each candidate's utility plus
///   Gaussian noise of sd `temperature`, and it likes its `likes` best by the noisy values.
/// - `satisfice`: Simon's (1955) satisficing: it likes every candidate whose utility lies in
///   the top `accept` share of the database (none, when nothing shown is good enough; `likes`
///   does not apply) and rejects the rest.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecisionRule {
    #[default]
    Softmax,
    Probit,
    Satisfice,
}

impl DecisionRule {
    pub fn name(self) -> &'static str {
        match self {
            DecisionRule::Softmax => "softmax",
            DecisionRule::Probit => "probit",
            DecisionRule::Satisfice => "satisfice",
        }
    }
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}
fn default_accept() -> f64 {
    0.05
}
fn is_default_accept(v: &f64) -> bool {
    *v == default_accept()
}
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// How a user's taste varies between sessions: what makes sessions independent units in the
/// comparisons (sessions that share a taste and a track are one cluster).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TasteUnit {
    /// One taste in every session (given weights, a given target, a table).
    Fixed,
    /// A taste drawn per seed (`draw = K`): the same for every track and part of the seed.
    Seed,
    /// A taste drawn per session (a random target, noise), or no taste at all.
    Session,
}

impl TasteUnit {
    pub fn name(self) -> &'static str {
        match self {
            TasteUnit::Fixed => "fixed",
            TasteUnit::Seed => "seed",
            TasteUnit::Session => "session",
        }
    }
}

impl UserSpec {
    /// A user with default clicking habits.
    pub fn new(name: &str, policy: Policy) -> UserSpec {
        UserSpec {
            name: name.to_string(),
            temperature: 0.0,
            random_clicks: 0.0,
            change_taste_after: None,
            decider: DecisionRule::Softmax,
            accept: default_accept(),
            music_weight: 0.0,
            policy,
        }
    }

    /// The built-in users `target`, `intensity`, `random`, `noise`.
    pub fn builtin(name: &str) -> Option<UserSpec> {
        let policy = match name {
            "target" => Policy::Target {
                target: TargetSpec::Random,
                space: TargetSpace::System,
                likes: 1,
                reject_rest: true,
                second_target: None,
            },
            "intensity" => Policy::Intensity { likes: 1, reject_rest: true },
            "random" => Policy::Random { like_probability: 1.0 / 3.0, seed: 0 },
            "noise" => Policy::Noise { likes: 1, reject_rest: true },
            _ => return None,
        };
        Some(UserSpec::new(name, policy))
    }

    /// Checks what serde cannot; messages name the field and the rule.
    pub fn validate(&self) -> Result<(), crate::util::toml_file::InvalidSetting> {
        if !(self.temperature >= 0.0 && self.temperature.is_finite()) {
            return Err(format!("temperature must be a finite number >= 0, got {}", self.temperature).into());
        }
        if !(0.0..=1.0).contains(&self.random_clicks) {
            return Err(format!("random_clicks must lie in [0, 1], got {}", self.random_clicks).into());
        }
        let check_weights = |field: &str,
                             w: &BTreeMap<String, f64>|
         -> Result<(), crate::util::toml_file::InvalidSetting> {
            if w.is_empty() {
                return Err(
                    format!("{field} must name at least one property (known: {})", PROPERTIES.join(", ")).into()
                );
            }
            for (k, v) in w {
                if TasteTable::property(k).is_none() {
                    return Err(format!("{field}: unknown property {k:?} (known: {})", PROPERTIES.join(", ")).into());
                }
                if !v.is_finite() {
                    return Err(format!("{field}.{k} must be a finite number, got {v}").into());
                }
            }
            Ok(())
        };
        if !(self.accept > 0.0 && self.accept <= 1.0) {
            return Err(format!("accept must lie in (0, 1], got {}", self.accept).into());
        }
        if !(self.music_weight.is_finite() && self.music_weight.abs() <= 100.0) {
            return Err(
                format!("music_weight must be a finite number in [-100, 100], got {}", self.music_weight).into()
            );
        }
        match &self.policy {
            Policy::Random { like_probability, .. } if !(0.0..=1.0).contains(like_probability) => {
                return Err(format!("like_probability must lie in [0, 1], got {like_probability}").into());
            }
            Policy::Style { weights, draw: Some(k), .. } => {
                if !weights.is_empty() {
                    return Err("a style user takes either weights or draw, not both".into());
                }
                if *k == 0 || *k > PROPERTIES.len() {
                    return Err(format!(
                        "draw must lie in 1..={} (the properties there are: {}), got {k}",
                        PROPERTIES.len(),
                        PROPERTIES.join(", ")
                    )
                    .into());
                }
                if self.change_taste_after.is_some() {
                    return Err("change_taste_after is not supported with draw (a drawn taste is one per seed)".into());
                }
            }
            Policy::Style { weights, second_weights, .. } => {
                check_weights("weights", weights)?;
                if let Some(w) = second_weights {
                    check_weights("second_weights", w)?;
                }
                if self.change_taste_after.is_some() && second_weights.is_none() {
                    return Err("change_taste_after needs second_weights on a style user".into());
                }
            }
            _ => {}
        }
        if let Some(r) = self.change_taste_after {
            if r == 0 {
                return Err("change_taste_after must be at least 1 (round 0 is the first shown)".into());
            }
            if matches!(
                self.policy,
                Policy::Intensity { .. }
                    | Policy::Table { .. }
                    | Policy::Random { .. }
                    | Policy::Scripted { .. }
                    | Policy::Replay { .. }
            ) {
                return Err(
                    "change_taste_after needs a user with a second taste: kind = \"target\", \"style\" or \"noise\""
                        .into(),
                );
            }
        }
        Ok(())
    }

    /// Whether the user needs the [`TasteTable`] (style properties or geometric features).
    pub fn needs_taste_table(&self) -> bool {
        matches!(self.policy, Policy::Style { .. } | Policy::Target { space: TargetSpace::Geometric, .. })
    }

    /// How its taste varies between sessions.
    pub fn taste_unit(&self) -> TasteUnit {
        match &self.policy {
            Policy::Style { draw: Some(_), .. } => TasteUnit::Seed,
            Policy::Style { .. } | Policy::Intensity { .. } | Policy::Table { .. } => TasteUnit::Fixed,
            Policy::Target {
                target: TargetSpec::Segment { .. } | TargetSpec::Label { .. },
                second_target: None,
                ..
            } => TasteUnit::Fixed,
            _ => TasteUnit::Session,
        }
    }

    /// The weights of a style user with `draw = k` for a seed's taste seed.
    pub fn drawn_weights(k: usize, taste_seed: u64) -> BTreeMap<String, f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(taste_seed ^ 0x7461_7374_6564_7261);
        let mut names: Vec<&str> = PROPERTIES.to_vec();
        let mut w = BTreeMap::new();
        for _ in 0..k.min(names.len()) {
            let name = names.remove(rng.random_range(0..names.len()));
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            let magnitude = 0.5 + rng.random::<f64>();
            // Two decimals: what the runs table prints is what was used.
            w.insert(name.to_string(), (sign * magnitude * 100.0).round() / 100.0);
        }
        w
    }

    /// A readable account of the taste of a session with this taste seed, for the runs
    /// table's `taste` column.
    pub fn describe_taste(&self, taste_seed: u64) -> String {
        let weights =
            |w: &BTreeMap<String, f64>| w.iter().map(|(k, v)| format!("{k} {v:+.2}")).collect::<Vec<_>>().join(", ");
        let mut d = match &self.policy {
            Policy::Style { draw: Some(k), .. } => {
                format!("style {} (drawn for this seed)", weights(&Self::drawn_weights(*k, taste_seed)))
            }
            Policy::Style { weights: w, .. } => format!("style {}", weights(w)),
            Policy::Target { target: TargetSpec::Random, space, .. } => {
                format!("a random target per session, judged by {}", space_name(*space))
            }
            Policy::Target { target: TargetSpec::Segment { id }, space, .. } => {
                format!("target segment {id}, judged by {}", space_name(*space))
            }
            Policy::Target { target: TargetSpec::Label { key, value }, space, .. } => {
                format!("targets labelled {key} = {value}, judged by {}", space_name(*space))
            }
            Policy::Noise { .. } => "noise: a random utility per session".to_string(),
            Policy::Intensity { .. } => "intensity".to_string(),
            Policy::Table { utility, .. } => format!("table {}", utility.display()),
            Policy::Random { like_probability, .. } => {
                format!("no taste: likes each candidate with p {like_probability}")
            }
            Policy::Scripted { .. } => "no taste: scripted".to_string(),
            Policy::Replay { log } => format!("no taste: replay of {}", log.display()),
        };
        if self.music_weight != 0.0 {
            d.push_str(&format!(" + music fit x {}", self.music_weight));
        }
        if self.change_taste_after.is_some() {
            d.push_str(" (changes mid-session)");
        }
        d
    }
}

fn space_name(space: TargetSpace) -> &'static str {
    match space {
        TargetSpace::System => "the system's D",
        TargetSpace::Kinetic => "kinetic features",
        TargetSpace::Geometric => "geometric features",
    }
}

/// The target a seeker has, resolved against a database.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Segments that count as the target.
    pub segments: Vec<usize>,
    pub space: TargetSpace,
}

impl Target {
    /// Smallest distance from `m` to any target segment, in the target's space.
    pub fn distance(&self, tables: &FeatureTables, taste: Option<&TasteTable>, m: usize) -> f64 {
        let euclid = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt();
        match self.space {
            TargetSpace::System => {
                let measure = tables.measure();
                self.segments.iter().map(|&t| measure.dist(m, t)).fold(f64::INFINITY, f64::min)
            }
            TargetSpace::Kinetic => self
                .segments
                .iter()
                .map(|&t| euclid(tables.kinetic.row(m), tables.kinetic.row(t)))
                .fold(f64::INFINITY, f64::min),
            TargetSpace::Geometric => {
                let Some(taste) = taste else { return f64::NAN };
                self.segments
                    .iter()
                    .map(|&t| euclid(taste.geometric_row(m), taste.geometric_row(t)))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }
}

/// One taste in force: the utility of every segment, z-scored over the allowed segments.
#[derive(Clone, Debug)]
pub struct Taste {
    /// First round it holds for.
    pub from_round: usize,
    /// The utility per segment as the user defines it (for a seeker, minus its distance to
    /// the target), before any music fit is mixed in.
    pub raw: Vec<f64>,
    /// z-scored utility per segment (NaN for segments not allowed), music fit mixed in.
    pub z: Vec<f64>,
    /// The best z over the allowed segments.
    pub best: f64,
    /// The z of the last segment inside the top 1 % (at least one segment).
    pub top_threshold: f64,
    /// The target, for seekers.
    pub target: Option<Target>,
    /// The allowed segments' z, best first (for shares of the database).
    sorted: Vec<f64>,
}

/// Z-scores the allowed entries of `v` (NaN elsewhere; a constant utility becomes 0).
fn z_allowed(v: &[f64], allowed: &[bool]) -> Vec<f64> {
    let vals: Vec<f64> = v.iter().zip(allowed).filter(|(_, a)| **a).map(|(v, _)| *v).collect();
    let n = vals.len().max(1) as f64;
    let m = vals.iter().sum::<f64>() / n;
    let sd = (vals.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt();
    v.iter()
        .zip(allowed)
        .map(|(v, a)| {
            if !*a {
                f64::NAN
            } else if sd > 1e-12 {
                (v - m) / sd
            } else {
                0.0
            }
        })
        .collect()
}

impl Taste {
    fn new(from_round: usize, raw: Vec<f64>, allowed: &[bool], target: Option<Target>) -> Taste {
        let z = z_allowed(&raw, allowed);
        Taste::from_z(from_round, raw, z, target)
    }

    fn from_z(from_round: usize, raw: Vec<f64>, z: Vec<f64>, target: Option<Target>) -> Taste {
        let mut sorted: Vec<f64> = z.iter().copied().filter(|x| !x.is_nan()).collect();
        sorted.sort_by(|a, b| b.total_cmp(a));
        let best = sorted.first().copied().unwrap_or(f64::NAN);
        let mut taste = Taste { from_round, raw, z, best, top_threshold: f64::NAN, target, sorted };
        taste.top_threshold = taste.quantile_from_top(0.01);
        taste
    }

    /// The taste with the bar's music fit mixed in: `z(taste) + w z(rel)`, z-scored again.
    fn with_music(self, weight: f64, rel: &[f64], allowed: &[bool]) -> Taste {
        let zr = z_allowed(rel, allowed);
        let mixed: Vec<f64> = self.z.iter().zip(&zr).map(|(a, b)| a + weight * b).collect();
        let z = z_allowed(&mixed, allowed);
        Taste::from_z(self.from_round, self.raw, z, self.target)
    }

    /// The share of the allowed segments whose utility is above `z` (0 when `z` is the best).
    pub fn share_above(&self, z: f64) -> f64 {
        if self.sorted.is_empty() {
            return f64::NAN;
        }
        let above = self.sorted.partition_point(|v| *v > z);
        above as f64 / self.sorted.len() as f64
    }

    /// The utility that the top `share` of the allowed segments reach (at least one segment).
    pub fn quantile_from_top(&self, share: f64) -> f64 {
        let k = ((self.sorted.len() as f64 * share).ceil() as usize).clamp(1, self.sorted.len().max(1));
        self.sorted.get(k - 1).copied().unwrap_or(f64::NAN)
    }
}

/// What a session's user needs besides its spec and the database.
#[derive(Clone, Copy)]
pub struct UserContext<'a> {
    /// Segment properties (for [`UserSpec::needs_taste_table`]).
    pub taste: Option<&'a TasteTable>,
    /// The session's seed: random targets, noise utilities, click noise.
    pub seed: u64,
    /// The seed of a taste drawn per seed (`draw = K`); None: the session's seed.
    pub taste_seed: Option<u64>,
    /// Segments the user may be shown (its utility is z-scored over them).
    pub allowed: &'a [bool],
    /// rel of every segment to the bar searched, for `music_weight`.
    pub music_rel: Option<&'a [f64]>,
    /// A replay user's logged rounds (the session module reads them from the log); None for
    /// every other user.
    pub replay: Option<&'a ReplayRounds>,
}

/// A logged session's rounds as a replay user plays them back, with what the session ran on
/// (a replay is by segment id and bar: it needs the same database and song).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayRounds {
    /// The log it came from (for messages).
    pub log: std::path::PathBuf,
    pub db_name: String,
    pub db_key: String,
    pub segments: usize,
    pub music: String,
    pub music_hash: String,
    /// (bar, round) -> (shown, liked, rejected).
    pub rounds: BTreeMap<(usize, usize), (Vec<usize>, Vec<usize>, Vec<usize>)>,
}

/// A user in action: decides likes and rejections for each round, by its taste in force.
pub struct Decider {
    user: UserSpec,
    rng: ChaCha8Rng,
    /// The bar the session searches (what a replay looks its rounds up by).
    part: Option<usize>,
    /// A replay's rounds: (bar, round) -> (shown, liked, rejected).
    replay: BTreeMap<(usize, usize), (Vec<usize>, Vec<usize>, Vec<usize>)>,
    /// The tastes, in order of `from_round` (empty for users without a utility).
    pub tastes: Vec<Taste>,
    /// A replayed log's song: its file and content hash.
    song: Option<(String, String)>,
}

impl Decider {
    /// Resolves the user for one session. `seed` drives random targets, noise utilities and
    /// softmax and click noise; a random user's own seed is mixed in. `taste` is needed when
    /// [`UserSpec::needs_taste_table`] says so.
    pub fn new(
        user: &UserSpec,
        db: &crate::features::Database,
        taste: Option<&TasteTable>,
        seed: u64,
        allowed: &[bool],
    ) -> Result<Decider, super::SearchError> {
        Decider::in_context(
            user,
            db,
            &UserContext { taste, seed, taste_seed: None, allowed, music_rel: None, replay: None },
        )
    }

    /// Resolves the user for one session in its context ([`UserContext`]).
    pub fn in_context(
        user: &UserSpec,
        db: &crate::features::Database,
        cx: &UserContext,
    ) -> Result<Decider, super::SearchError> {
        let (taste, seed, allowed) = (cx.taste, cx.seed, cx.allowed);
        user.validate()?;
        if user.needs_taste_table() && taste.is_none() {
            return Err(super::SearchError::NeedsTaste { user: user.name.clone() });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let tables = db.features();
        let n = db.segments.len();
        let second = user.change_taste_after;
        let mut tastes = Vec::new();
        match &user.policy {
            Policy::Target { target, space, second_target, .. } => {
                let t = resolve_target(target, db, &mut rng, allowed, *space)?;
                let raw = (0..n).map(|m| -t.distance(tables, taste, m)).collect();
                tastes.push(Taste::new(0, raw, allowed, Some(t)));
                if let Some(r) = second {
                    let t = resolve_target(
                        second_target.as_ref().unwrap_or(&TargetSpec::Random),
                        db,
                        &mut rng,
                        allowed,
                        *space,
                    )?;
                    let raw = (0..n).map(|m| -t.distance(tables, taste, m)).collect();
                    tastes.push(Taste::new(r, raw, allowed, Some(t)));
                }
            }
            Policy::Style { weights, draw, second_weights, .. } => {
                let table = taste.ok_or_else(|| super::SearchError::NeedsTaste { user: user.name.clone() })?;
                let utility = |w: &BTreeMap<String, f64>| -> Vec<f64> {
                    (0..n)
                        .map(|m| {
                            w.iter().map(|(k, v)| TasteTable::property(k).map_or(0.0, |p| v * table.z[p][m])).sum()
                        })
                        .collect()
                };
                let drawn = draw.map(|k| UserSpec::drawn_weights(k, cx.taste_seed.unwrap_or(seed)));
                tastes.push(Taste::new(0, utility(drawn.as_ref().unwrap_or(weights)), allowed, None));
                if let (Some(r), Some(w)) = (second, second_weights) {
                    tastes.push(Taste::new(r, utility(w), allowed, None));
                }
            }
            Policy::Noise { .. } => {
                let mut noise = ChaCha8Rng::seed_from_u64(seed ^ 0x6E6F_6973_6575_7469);
                let mut draw = || (0..n).map(|_| standard_normal(&mut noise)).collect::<Vec<f64>>();
                tastes.push(Taste::new(0, draw(), allowed, None));
                if let Some(r) = second {
                    tastes.push(Taste::new(r, draw(), allowed, None));
                }
            }
            Policy::Intensity { .. } => {
                tastes.push(Taste::new(0, db.segments.iter().map(|s| s.mean_intensity).collect(), allowed, None))
            }
            Policy::Table { utility, .. } => {
                let u =
                    super::taste_file::utilities(utility, db).map_err(|e| super::SearchError::Table(e.to_string()))?;
                tastes.push(Taste::new(0, u.to_vec(), allowed, None));
            }
            Policy::Random { seed: own, .. } => {
                rng = ChaCha8Rng::seed_from_u64(seed ^ own.wrapping_mul(0x9E37_79B9_7F4A_7C15))
            }
            Policy::Scripted { .. } => {}
            Policy::Replay { log } => {
                let read = cx.replay.ok_or_else(|| {
                    super::SearchError::Replay(format!("{}: the log's rounds were not read", log.display()))
                })?;
                if read.segments != n {
                    return Err(super::SearchError::Replay(format!(
                        "{}: the session ran on a database of {} segments ({}), this one has {n}",
                        log.display(),
                        read.segments,
                        read.db_name
                    )));
                }
                // A replay is by segment id: on another database (even one of the same size) the
                // ids name other motion.
                if read.db_key != db.key {
                    return Err(super::SearchError::Replay(format!(
                        "{}: the session ran on another database ({}, key {}; this one is {}, key {}): a replay needs the same one",
                        log.display(),
                        read.db_name,
                        read.db_key,
                        db.name,
                        db.key
                    )));
                }
                let replay = read.rounds.clone();
                return Ok(Decider {
                    user: user.clone(),
                    rng,
                    part: None,
                    replay,
                    tastes,
                    song: Some((read.music.clone(), read.music_hash.clone())),
                });
            }
        }
        if let (Some(rel), true) = (cx.music_rel, user.music_weight != 0.0) {
            tastes = tastes.into_iter().map(|t| t.with_music(user.music_weight, rel, allowed)).collect();
        }
        Ok(Decider { user: user.clone(), rng, part: None, replay: BTreeMap::new(), tastes, song: None })
    }

    /// The bar this session searches (a replay needs it).
    pub fn with_part(mut self, part: Option<usize>) -> Decider {
        self.part = part;
        self
    }

    /// Checks that a replayed log comes from a session on the song with this content hash
    /// (None: not checked): another song has other bars, and so other candidates.
    pub fn on_song(self, music_hash: Option<&str>) -> Result<Decider, super::SearchError> {
        if let (Some(hash), Some((music, logged)), Policy::Replay { log }) = (music_hash, &self.song, &self.user.policy)
        {
            if logged != hash {
                return Err(super::SearchError::Replay(format!(
                    "{}: the session ran on another song ({music}, content hash {logged}; this one's is {hash}): a replay needs the same one",
                    log.display()
                )));
            }
        }
        Ok(self)
    }

    /// The taste in force at `round`, if the user has one.
    pub fn taste_at(&self, round: usize) -> Option<&Taste> {
        self.tastes.iter().rev().find(|t| t.from_round <= round)
    }

    /// Likes and rejections (segment ids) for one round's candidates.
    pub fn decide(&mut self, round: usize, candidates: &[usize]) -> (Vec<usize>, Vec<usize>) {
        let (likes, reject_rest) = match &self.user.policy {
            Policy::Target { likes, reject_rest, .. }
            | Policy::Style { likes, reject_rest, .. }
            | Policy::Noise { likes, reject_rest }
            | Policy::Intensity { likes, reject_rest }
            | Policy::Table { likes, reject_rest, .. } => (*likes, *reject_rest),
            Policy::Random { like_probability, .. } => {
                let p = *like_probability;
                let chosen: Vec<usize> = (0..candidates.len()).filter(|_| self.rng.random::<f64>() < p).collect();
                return split(candidates, &chosen, true);
            }
            Policy::Replay { log } => {
                let Some((shown, liked, rejected)) = self.part.and_then(|p| self.replay.get(&(p, round))) else {
                    return (vec![], vec![]);
                };
                if shown.as_slice() != candidates {
                    tracing::warn!(
                        "{}: bar {:?} round {round}: the candidates differ from the session's ({candidates:?} \
                            against {shown:?}); only the logged segments shown again are judged",
                        log.display(),
                        self.part
                    );
                }
                let keep = |v: &[usize]| v.iter().copied().filter(|s| candidates.contains(s)).collect::<Vec<_>>();
                return (keep(liked), keep(rejected));
            }
            Policy::Scripted { rounds } => {
                let Some(r) = rounds.get(round) else { return (vec![], vec![]) };
                let pick = |pos: &[usize]| pos.iter().filter_map(|&p| candidates.get(p).copied()).collect::<Vec<_>>();
                return (pick(&r.like), pick(&r.reject));
            }
        };
        let Some(taste) = self.tastes.iter().rev().find(|t| t.from_round <= round) else { return (vec![], vec![]) };
        let mut u: Vec<f64> = candidates.iter().map(|&c| taste.z[c]).collect();
        let (temperature, clicks) = (self.user.temperature, self.user.random_clicks);
        let mut left: Vec<usize> = (0..candidates.len()).collect();
        let mut chosen = Vec::new();
        let rule = self.user.decider;
        if rule == DecisionRule::Satisfice {
            // Every candidate good enough; each like given, with probability `random_clicks`,
            // to a random candidate instead.
            let bar = taste.quantile_from_top(self.user.accept);
            let good: Vec<usize> = (0..candidates.len()).filter(|&i| u[i] >= bar).collect();
            for g in good {
                let at_random = clicks > 0.0 && self.rng.random::<f64>() < clicks;
                let pick = if at_random { left[self.rng.random_range(0..left.len())] } else { g };
                // A good candidate already taken by an earlier random click is not liked twice.
                if let Some(j) = left.iter().position(|&x| x == pick) {
                    chosen.push(left.remove(j));
                }
            }
            return split(candidates, &chosen, reject_rest);
        }
        if rule == DecisionRule::Probit && temperature > 0.0 {
            for x in u.iter_mut() {
                *x += temperature * standard_normal(&mut self.rng);
            }
        }
        while chosen.len() < likes && !left.is_empty() {
            let at_random = clicks > 0.0 && self.rng.random::<f64>() < clicks;
            let j = if at_random {
                self.rng.random_range(0..left.len())
            } else if temperature <= 0.0 || rule == DecisionRule::Probit {
                // The best utility; ties to the lower segment id.
                let mut best = 0;
                for j in 1..left.len() {
                    let (a, b) = (left[j], left[best]);
                    if u[a] > u[b] || (u[a] == u[b] && candidates[a] < candidates[b]) {
                        best = j;
                    }
                }
                best
            } else {
                softmax_pick(&left.iter().map(|&i| u[i]).collect::<Vec<_>>(), temperature, &mut self.rng)
            };
            chosen.push(left.remove(j));
        }
        split(candidates, &chosen, reject_rest)
    }
}

/// A standard normal draw (Box-Muller), from the crate's seeded generator.
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = rng.random::<f64>().max(1e-300);
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// One position drawn with probability proportional to exp(u / T).
fn softmax_pick(u: &[f64], temperature: f64, rng: &mut ChaCha8Rng) -> usize {
    let hi = u.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = u.iter().map(|&x| ((x - hi) / temperature).exp()).collect();
    let total: f64 = w.iter().sum();
    let mut x = rng.random::<f64>() * total;
    for (j, wj) in w.iter().enumerate() {
        if x < *wj {
            return j;
        }
        x -= wj;
    }
    u.len() - 1
}

fn split(candidates: &[usize], chosen: &[usize], reject_rest: bool) -> (Vec<usize>, Vec<usize>) {
    let liked: Vec<usize> = chosen.iter().map(|&i| candidates[i]).collect();
    let rejected =
        if reject_rest { candidates.iter().copied().filter(|c| !liked.contains(c)).collect() } else { vec![] };
    (liked, rejected)
}

fn resolve_target(
    spec: &TargetSpec,
    db: &MotionDatabase,
    rng: &mut ChaCha8Rng,
    allowed: &[bool],
    space: TargetSpace,
) -> Result<Target, super::SearchError> {
    match spec {
        TargetSpec::Random => {
            let pool: Vec<usize> =
                (0..db.segments.len()).filter(|&s| allowed.get(s).copied().unwrap_or(true)).collect();
            if pool.is_empty() {
                return Err(super::SearchError::Target("no segment to draw a target from".into()));
            }
            Ok(Target { segments: vec![pool[rng.random_range(0..pool.len())]], space })
        }
        TargetSpec::Segment { id } => {
            if *id >= db.segments.len() {
                return Err(super::SearchError::Target(format!(
                    "target segment {id} does not exist (the database has {})",
                    db.segments.len()
                )));
            }
            Ok(Target { segments: vec![*id], space })
        }
        TargetSpec::Label { key, value } => {
            let segments: Vec<usize> =
                db.segments.iter().filter(|s| db.takes[s.take].labels.get(key) == Some(value)).map(|s| s.id).collect();
            if segments.is_empty() {
                return Err(super::SearchError::Target(format!("no segment carries the label {key} = {value:?}")));
            }
            Ok(Target { segments, space })
        }
    }
}
