//! The experiment config: the stage tables of [`Config`] plus `[experiment]` (what to sweep),
//! `[[users]]` (the simulated choreographers) and `[check]` (regression tolerances). Raw TOML is
//! parsed with every unknown key rejected by name, then [`ExperimentConfig::resolve`] fills the
//! defaults that depend on other tables, and the resolved form is written beside the results.
//!
//! ```toml
//! [experiment]
//! name = "quickstart"
//! motion = "data/motion/cmu-salsa-sample"
//! music = ["data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"]
//! seeds = [0, 1, 2]
//! parts = [4, 9]
//! rounds = 6
//! rho = [0.3, 0.6]
//! users = ["seeker"]
//! fix = "last_liked"
//! render = "first"
//!
//! [[experiment.schedules]]
//! name = "exp"
//! tau = { kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }
//!
//! [[experiment.schedules]]
//! name = "const"
//! tau = { kind = "constant", value = 0.5 }
//!
//! [[users]]
//! name = "seeker"
//! kind = "target"
//! target = { kind = "random" }
//!
//! [check]
//! mean_s_seg = { max_drop = 0.05 }
//! ```
//!
//! Relative paths (motion, manifest, music, cache) are taken from the current folder, as
//! everywhere else in choreo.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{Config, ConfigError, InvalidSetting, WithStages};
use crate::report::check::CheckSettings;
use crate::search::{Schedule, UserSpec};

/// A whole experiment: the stage settings every run shares, the sweep, the users, the check.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExperimentConfig {
    /// The stage tables (`[motion]`, `[search]`...), at the top of the file as in a stage
    /// config; each run replaces `search`'s `tau`, `rho` and `rounds` by its grid point.
    #[serde(flatten)]
    pub stages: Config,
    pub experiment: ExperimentSection,
    /// The simulated users (see [`crate::search::users`]). At least one is needed.
    pub users: Vec<UserSpec>,
    /// Regression tolerances for `choreo check` (see [`CheckSettings`]).
    pub check: CheckSettings,
}

crate::config::impl_deserialize_with_stages!(ExperimentConfig);

/// The tables of an experiment config besides the stage tables, while they are read.
#[derive(Default)]
pub struct OwnTables {
    experiment: Option<ExperimentSection>,
    users: Vec<UserSpec>,
    check: CheckSettings,
}

impl WithStages for ExperimentConfig {
    const WHAT: &'static str = "an experiment config";
    const OWN: &'static [&'static str] = &["experiment", "users", "check"];
    type Own = OwnTables;
    fn read_own<'de, A: serde::de::MapAccess<'de>>(
        own: &mut OwnTables,
        key: &str,
        map: &mut A,
    ) -> Result<(), A::Error> {
        match key {
            "experiment" => own.experiment = Some(map.next_value()?),
            "users" => own.users = map.next_value()?,
            _ => own.check = map.next_value()?,
        }
        Ok(())
    }
    fn assemble<E: serde::de::Error>(stages: Config, own: OwnTables) -> Result<Self, E> {
        let experiment = own.experiment.ok_or_else(|| E::missing_field("experiment"))?;
        Ok(ExperimentConfig { stages, experiment, users: own.users, check: own.check })
    }
}

/// `[experiment]`: what one sweep runs. The grid is schedules x rho x users x music x seeds,
/// in the order written here.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSection {
    /// Name of the experiment: the output folder is `reports/<name>/` unless `--out` is given.
    /// Required; letters, digits, `-`, `_` and `.` only.
    pub name: String,
    /// Folder of BVH takes (`.bvh` / `.bvh.gz`, searched recursively). Required.
    pub motion: PathBuf,
    /// Dataset manifest (TOML). Default: `manifest.toml` in the motion folder, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub manifest: Option<PathBuf>,
    /// Ignore partner declarations: every take's tempo is its own estimate. Default false.
    #[serde(default)]
    pub independent: bool,
    /// Music tracks. Required, at least one. A file that cannot be read or analysed is
    /// reported and its runs skipped; the others go on.
    pub music: Vec<PathBuf>,
    /// Seeds: one run per seed at every grid point. Default `[0]`.
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Music parts (bar indices, 0-based) the user searches, each in its own session. Required,
    /// at least one. A part past the end of a song is skipped for that song with a warning,
    /// and recorded in the runs table and the manifest.
    pub parts: Vec<usize>,
    /// Feedback rounds of every session. Default: `search.rounds` (8).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rounds: Option<usize>,
    /// tau schedules (each with an optional rho schedule of its own). Default: one schedule
    /// named `default` with `search.tau`.
    #[serde(default)]
    pub schedules: Vec<ScheduleSpec>,
    /// Grid of constant rho values, used by every schedule without its own rho. Default: empty,
    /// meaning `search.rho` alone.
    #[serde(default)]
    pub rho: Vec<f64>,
    /// Names of the `[[users]]` entries to run. Default: every entry, in order.
    #[serde(default)]
    pub users: Vec<String>,
    /// Which segments of the search are fixed before synthesis. Default `"last_liked"`.
    #[serde(default)]
    pub fix: FixRule,
    /// Which runs get a video. Default `"first"`.
    #[serde(default)]
    pub render: RenderSelection,
    /// Random segment sequences per track in the measures table (`measures.md`: the field's
    /// measures for the database's own dances, a synthesized dance per track and random
    /// sequences); 0 leaves the table out. Written by the shard that holds run 0. Default 1:
    /// as many random dances as synthesized ones, so that the groups compare at like counts.
    #[serde(default = "default_measures_random")]
    pub measures_random: usize,
    /// Baselines run beside the schedules on the same users, seeds, parts and targets:
    /// `random` (n uniformly random unseen segments a round), `music_fit` (rho = 1, no
    /// diversity, no feedback), `no_feedback` (each schedule and rho, likes and rejections
    /// ignored), `random_music` (for each schedule and rho, random segments whose music fit
    /// matches that schedule's candidates, round by round). They appear in the tables as
    /// schedules of those names. Default: `random`, `music_fit`, `no_feedback`.
    #[serde(default = "default_baselines")]
    pub baselines: Vec<Baseline>,
    /// What each schedule is compared with in the `comparisons` table (paired differences
    /// over (track, seed, part) sessions, 95 % bootstrap intervals): any of the baselines run.
    /// Default: those of `["random", "no_feedback"]` that are run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub references: Option<Vec<Baseline>>,
    /// The most runs the grid may hold (`--max-runs` sets it too). Default 1,000,000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_runs: Option<u64>,
    /// Bootstrap resamples of each interval. Default 2000.
    #[serde(default = "default_bootstrap_draws")]
    pub bootstrap_draws: usize,
    /// How the report's answer picks each user's best arm: `"all_seeds"` (picked and reported
    /// on the same sessions, as before) or `"even_seeds"` (picked on the even seeds, reported
    /// on the odd ones, so that the best of many arms is not flattered by its own noise).
    /// Default `"all_seeds"`.
    #[serde(default, skip_serializing_if = "is_all_seeds")]
    pub select_on: SelectOn,
}

/// Which seeds choose the best arm of the report's answer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelectOn {
    #[default]
    AllSeeds,
    EvenSeeds,
}

fn is_all_seeds(s: &SelectOn) -> bool {
    *s == SelectOn::AllSeeds
}

/// A baseline arm of the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Baseline {
    Random,
    MusicFit,
    NoFeedback,
    /// Each schedule's twin that shows random segments matched in music fit to the
    /// schedule's own candidates, round by round ([`crate::search::Arm::RandomMusic`]).
    RandomMusic,
}

impl Baseline {
    pub fn name(self) -> &'static str {
        self.arm().name()
    }
    pub fn arm(self) -> crate::search::Arm {
        match self {
            Baseline::Random => crate::search::Arm::Random,
            Baseline::MusicFit => crate::search::Arm::MusicFit,
            Baseline::NoFeedback => crate::search::Arm::NoFeedback,
            Baseline::RandomMusic => crate::search::Arm::RandomMusic,
        }
    }
}

fn default_baselines() -> Vec<Baseline> {
    vec![Baseline::Random, Baseline::MusicFit, Baseline::NoFeedback]
}

fn default_bootstrap_draws() -> usize {
    2000
}

fn default_measures_random() -> usize {
    1
}

fn default_seeds() -> Vec<u64> {
    vec![0]
}

/// One tau schedule of the sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleSpec {
    /// Name in run ids, tables and legends (letters, digits, `-`, `_`, `.`).
    pub name: String,
    /// tau by round.
    pub tau: Schedule,
    /// rho by round for this schedule; when given, the `rho` grid does not apply to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho: Option<Schedule>,
    /// `search.normalize_sim` for this schedule. Default: `search.normalize_sim`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalize_sim: Option<bool>,
    /// The space of this schedule's relevance feedback (`"eigen"`, `"kinetic"`). Default:
    /// `search.feedback_space`, else `features.feedback_space`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback_space: Option<crate::features::FeedbackSpace>,
    /// How this schedule's feedback moves the search (`"rocchio"`, `"learned"`). Default:
    /// `search.feedback`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback: Option<crate::search::FeedbackKind>,
}

/// What is fixed on the searched bars before the rest of the dance is synthesized.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixRule {
    /// For each searched part, the user's latest like: its first choice in the last round in
    /// which it liked anything. Parts with no like stay free.
    #[default]
    LastLiked,
    /// For each searched part, the liked segment with the highest utility for the user (in
    /// the taste it holds at the end of the session); users without a utility fall back to
    /// `last_liked`.
    BestLiked,
    /// Nothing is fixed: the whole dance is synthesized (a baseline).
    None,
}

impl FixRule {
    pub fn name(self) -> &'static str {
        match self {
            FixRule::LastLiked => "last_liked",
            FixRule::BestLiked => "best_liked",
            FixRule::None => "none",
        }
    }
}

/// Which runs are rendered to video.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum RenderSelection {
    /// Exactly one video: the first run of the grid (index 0), in whichever shard holds it.
    #[default]
    First,
    /// No video.
    None,
    /// These runs, by id (`0003-exp-rho0.5-seeker-vibe_ace-s3`, or the same without the
    /// index prefix).
    Runs(Vec<String>),
}

impl Serialize for RenderSelection {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RenderSelection::First => s.serialize_str("first"),
            RenderSelection::None => s.serialize_str("none"),
            RenderSelection::Runs(ids) => ids.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for RenderSelection {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = RenderSelection;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("\"first\", \"none\" or a list of run ids")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<RenderSelection, E> {
                match v {
                    "first" => Ok(RenderSelection::First),
                    "none" => Ok(RenderSelection::None),
                    other => Err(E::custom(format!(
                        "render must be \"first\", \"none\" or a list of run ids, got {other:?}"
                    ))),
                }
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<RenderSelection, A::Error> {
                let mut ids = Vec::new();
                while let Some(id) = seq.next_element::<String>()? {
                    ids.push(id);
                }
                Ok(RenderSelection::Runs(ids))
            }
        }
        d.deserialize_any(V)
    }
}

/// A name usable in file names and run ids.
fn check_name(what: &str, name: &str) -> Result<(), InvalidSetting> {
    if name.is_empty()
        || !name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        || name.starts_with('.')
    {
        return Err(format!(
            "{what} {name:?} must be non-empty and use only letters, digits, '-', '_' and '.' (not first)"
        )
        .into());
    }
    Ok(())
}

impl ExperimentConfig {
    /// Reads an experiment config. Unknown keys are errors that name the key and its line.
    pub fn load(path: &Path) -> Result<ExperimentConfig, ConfigError> {
        crate::util::toml_file::load(path)
    }

    /// Parses, resolves and validates; `path` is only for messages.
    pub fn parse(text: &str, path: &Path) -> Result<ExperimentConfig, ConfigError> {
        crate::util::toml_file::parse(text, path)
    }

    /// Fills the defaults that depend on other tables: `rounds` from `search.rounds`, one
    /// `default` schedule from `search.tau`, every user when none is named. Idempotent.
    pub fn resolve(mut self) -> ExperimentConfig {
        let rounds = self.experiment.rounds.unwrap_or(self.stages.search.rounds);
        self.experiment.rounds = Some(rounds);
        self.stages.search.rounds = rounds;
        if self.experiment.schedules.is_empty() {
            self.experiment.schedules.push(ScheduleSpec {
                name: "default".into(),
                tau: self.stages.search.tau.clone(),
                rho: None,
                normalize_sim: None,
                feedback_space: None,
                feedback: None,
            });
        }
        if self.experiment.users.is_empty() {
            self.experiment.users = self.users.iter().map(|u| u.name.clone()).collect();
        }
        if self.experiment.references.is_none() {
            let run = &self.experiment.baselines;
            self.experiment.references =
                Some([Baseline::Random, Baseline::NoFeedback].into_iter().filter(|b| run.contains(b)).collect());
        }
        self
    }

    /// Checks what serde cannot: names, ranges, references between tables.
    /// The checks of the config on its own (the grid's are [`super::grid::check`]'s).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        // Before the stage tables: `rounds` is copied into `search.rounds` when resolved.
        if let Some(r) = self.experiment.rounds {
            crate::util::toml_file::in_range("experiment.rounds", r, 1, 1000)?;
        }
        self.stages.validate()?;
        let e = &self.experiment;
        check_name("experiment.name", &e.name)?;
        if e.music.is_empty() {
            return Err("experiment.music must list at least one track".into());
        }
        if e.seeds.is_empty() {
            return Err("experiment.seeds must list at least one seed".into());
        }
        if e.parts.is_empty() {
            return Err("experiment.parts must list at least one bar index".into());
        }
        if e.rounds == Some(0) {
            return Err("experiment.rounds must be at least 1".into());
        }
        let mut names = BTreeSet::new();
        for s in &e.schedules {
            check_name("experiment.schedules: name", &s.name)?;
            if !names.insert(s.name.as_str()) {
                return Err(format!("experiment.schedules: the name {:?} is used twice", s.name).into());
            }
            s.tau.validate(&format!("experiment.schedules {:?}: tau", s.name))?;
            if let Some(r) = &s.rho {
                r.validate(&format!("experiment.schedules {:?}: rho", s.name))?;
            }
        }
        for &r in &e.rho {
            if !(0.0..=1.0).contains(&r) {
                return Err(format!("experiment.rho: {r} does not lie in [0, 1]").into());
            }
        }
        let mut user_names = BTreeSet::new();
        for u in &self.users {
            check_name("users: name", &u.name)?;
            if !user_names.insert(u.name.as_str()) {
                return Err(format!("users: the name {:?} is used twice", u.name).into());
            }
            u.validate().map_err(|m| format!("users {:?}: {m}", u.name))?;
        }
        if self.users.is_empty() {
            return Err("no simulated user: add at least one [[users]] entry".into());
        }
        for n in &e.users {
            if !user_names.contains(n.as_str()) {
                let have: Vec<&str> = user_names.iter().copied().collect();
                return Err(
                    format!("experiment.users: no [[users]] entry is named {n:?} (have: {})", have.join(", ")).into()
                );
            }
        }
        for s in &e.schedules {
            if ["random", "music_fit", "no_feedback", "random_music"].contains(&s.name.as_str()) {
                return Err(format!(
                    "experiment.schedules: {:?} is the name of a baseline; name the schedule otherwise",
                    s.name
                )
                .into());
            }
        }
        for r in e.references.iter().flatten() {
            if !e.baselines.contains(r) {
                return Err(format!(
                    "experiment.references: {:?} is not among experiment.baselines ({:?})",
                    r.name(),
                    e.baselines.iter().map(|b| b.name()).collect::<Vec<_>>()
                )
                .into());
            }
        }
        use crate::util::toml_file::in_range;
        in_range("experiment.bootstrap_draws", e.bootstrap_draws, 100, 100_000)?;
        in_range("experiment.measures_random", e.measures_random, 0, 100)?;
        if e.parts.len() > 1000 {
            return Err(format!("experiment.parts lists {} bars: at most 1000", e.parts.len()).into());
        }
        for (i, &p) in e.parts.iter().enumerate() {
            in_range(&format!("experiment.parts[{i}]"), p, 0, 9999)?;
        }
        Ok(())
    }

    /// The references of the comparisons (resolved).
    pub fn references(&self) -> Vec<Baseline> {
        self.experiment.references.clone().unwrap_or_default()
    }

    /// The rounds of every session (resolved).
    pub fn rounds(&self) -> usize {
        self.experiment.rounds.unwrap_or(self.stages.search.rounds)
    }

    /// The resolved configuration as TOML.
    pub fn to_toml(&self) -> String {
        crate::config::to_toml(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[experiment]
name = "t"
motion = "data/motion/cmu-salsa-sample"
music = ["a.ogg"]
parts = [1]

[[users]]
name = "seeker"
kind = "target"
target = { kind = "random" }
"#;

    #[test]
    fn minimal_config_resolves_defaults() {
        let c = ExperimentConfig::parse(MINIMAL, Path::new("e.toml")).unwrap();
        assert_eq!(c.experiment.schedules.len(), 1);
        assert_eq!(c.experiment.users, vec!["seeker".to_string()]);
        assert_eq!(c.rounds(), crate::search::SearchSettings::default().rounds);
        assert_eq!(c.experiment.render, RenderSelection::First);
        assert_eq!(c.experiment.fix, FixRule::LastLiked);
    }

    #[test]
    fn resolved_config_round_trips() {
        let c = ExperimentConfig::parse(MINIMAL, Path::new("e.toml")).unwrap();
        let back = ExperimentConfig::parse(&c.to_toml(), Path::new("resolved.toml")).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn render_selection_parses() {
        for (text, want) in [("\"none\"", RenderSelection::None), ("\"first\"", RenderSelection::First)] {
            let c = ExperimentConfig::parse(
                &MINIMAL.replace("parts = [1]", &format!("parts = [1]\nrender = {text}")),
                Path::new("e.toml"),
            )
            .unwrap();
            assert_eq!(c.experiment.render, want);
        }
        let err = ExperimentConfig::parse(
            &MINIMAL.replace("parts = [1]", "parts = [1]\nrender = \"all\""),
            Path::new("e.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("render must be"), "{err}");
        let err = ExperimentConfig::parse(
            &MINIMAL.replace("parts = [1]", "parts = [1]\nrender = [\"nope\"]"),
            Path::new("e.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("nope"), "{err}");
    }

    /// A fuzzed config could ask for a grid too large to enumerate: counted, and refused.
    #[test]
    fn an_absurd_grid_is_refused_without_being_built() {
        let seeds: Vec<String> = (0..100_000).map(|s| s.to_string()).collect();
        let rho: Vec<String> = (0..101).map(|r| format!("{}", r as f64 / 100.0)).collect();
        let text = MINIMAL.replace(
            "parts = [1]",
            &format!("parts = [1]\nseeds = [{}]\nrho = [{}]\nbaselines = []", seeds.join(", "), rho.join(", ")),
        );
        let err = ExperimentConfig::parse(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(err.contains("10100000 runs") && err.contains("more than the 1000000 allowed"), "{err}");
        assert!(err.contains("GB of run specs"), "{err}");
    }

    #[test]
    fn bad_references_are_named() {
        let err = ExperimentConfig::parse(
            &MINIMAL.replace("parts = [1]", "parts = [1]\nusers = [\"ghost\"]"),
            Path::new("e.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("ghost") && err.contains("seeker"), "{err}");
        let err =
            ExperimentConfig::parse(&MINIMAL.replace("parts = [1]", "parts = [1]\nrho = [1.5]"), Path::new("e.toml"))
                .unwrap_err()
                .to_string();
        assert!(err.contains("1.5"), "{err}");
    }
}
