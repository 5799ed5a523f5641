//! The configuration: one TOML file, one table per stage. Raw (what the user wrote) is parsed
//! with every unknown key rejected by name; missing keys take the defaults documented on each
//! settings struct (the single place defaults are written down). `choreo config show FILE`
//! prints the resolved form of any file the project reads; `choreo config show` prints the
//! defaults.
//!
//! [`Config`] is the one struct of stage tables: the experiment and scaling configs hold it
//! (flattened: the tables stay at the top of their files) beside tables of their own
//! ([`WithStages`]), and every file is read by the one loader of [`crate::util::toml_file`].

use std::path::{Path, PathBuf};

use serde::de::{self, DeserializeSeed, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};

pub use crate::util::toml_file::{ConfigError, InvalidSetting, Overrides, TomlFile};

use crate::features::FeatureSettings;
use crate::motion::MotionSettings;
use crate::music::MusicSettings;

/// Where the project keeps caches.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PathSettings {
    /// Folder for cached databases and music analyses. Default `.cache` (relative to the
    /// current folder), or `$CHOREO_CACHE_DIR` when set.
    pub cache_dir: PathBuf,
}

impl Default for PathSettings {
    fn default() -> Self {
        Self {
            cache_dir: std::env::var_os("CHOREO_CACHE_DIR")
                .map(PathBuf::from)
                .unwrap_or_else(|| PathBuf::from(".cache")),
        }
    }
}

/// The whole configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub paths: PathSettings,
    pub motion: MotionSettings,
    /// `[database]`: capture-quality flags ([`crate::motion::quality`]).
    pub database: crate::motion::quality::DatabaseSettings,
    pub music: MusicSettings,
    pub features: FeatureSettings,
    pub search: crate::search::SearchSettings,
    pub synthesis: crate::synthesis::SynthesisSettings,
    pub render: crate::render::RenderSettings,
    pub metrics: crate::metrics::MetricsSettings,
}

impl TomlFile for Config {
    fn apply(&mut self, overrides: &Overrides) {
        if let Some(dir) = &overrides.cache_dir {
            self.paths.cache_dir = dir.clone();
        }
    }

    fn resolve(self) -> Result<Config, InvalidSetting> {
        self.validate()?;
        Ok(self)
    }
}

impl Config {
    /// The stage tables, in file order.
    pub const TABLES: [&'static str; 9] =
        ["paths", "motion", "database", "music", "features", "search", "synthesis", "render", "metrics"];

    /// Reads a config file. Unknown keys are errors that name the key and its line.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        crate::util::toml_file::load(path)
    }

    /// Reads a config file with the command line's overrides applied before it is resolved.
    pub fn load_with(path: &Path, overrides: &Overrides) -> Result<Config, ConfigError> {
        crate::util::toml_file::load_with(path, overrides)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
        crate::util::toml_file::parse(text, path)
    }

    /// Reads the stage table `key` of a file being deserialized into `self`; false when `key`
    /// names no stage table.
    pub fn read_table<'de, A: MapAccess<'de>>(&mut self, key: &str, map: &mut A) -> Result<bool, A::Error> {
        match key {
            "paths" => self.paths = map.next_value()?,
            "motion" => self.motion = map.next_value()?,
            "database" => self.database = map.next_value()?,
            "music" => self.music = map.next_value()?,
            "features" => self.features = map.next_value()?,
            "search" => self.search = map.next_value()?,
            "synthesis" => self.synthesis = map.next_value()?,
            "render" => self.render = map.next_value()?,
            "metrics" => self.metrics = map.next_value()?,
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Checks values serde cannot (ranges, consistency).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let b = self.motion.beats.default_band_bpm;
        if !(b[0] > 0.0 && b[1] > b[0]) {
            return Err(format!("motion.beats.default_band_bpm must be [lo, hi] with 0 < lo < hi, got {b:?}").into());
        }
        if self.motion.segment.counts == 0 || self.motion.segment.hop_counts == 0 {
            return Err("motion.segment.counts and hop_counts must be at least 1".into());
        }
        if self.music.beats_per_bar == 0 {
            return Err("music.beats_per_bar must be at least 1".into());
        }
        if self.features.eigen_k == 0 {
            return Err("features.eigen_k must be at least 1".into());
        }
        if self.features.sparse_k == 0 {
            return Err("features.sparse_k must be at least 1".into());
        }
        self.check_ranges()?;
        self.database.validate()?;
        self.search.validate()?;
        self.synthesis.validate()?;
        self.render.validate()?;
        self.metrics.validate()?;
        Ok(())
    }

    /// The numeric settings no stage checks itself, each against the range a user could mean:
    /// what lies outside would allocate without bound, never end or give garbage silently.
    fn check_ranges(&self) -> Result<(), InvalidSetting> {
        use crate::util::toml_file::{in_range, in_range_above};
        let m = &self.motion;
        for (k, w) in &m.intensity.joint_weights {
            in_range(&format!("motion.intensity.joint_weights.{k}"), *w, 0.0, 100.0)?;
        }
        in_range("motion.intensity.moving_joint_weight", m.intensity.moving_joint_weight, 0.0, 100.0)?;
        let b = m.beats.default_band_bpm;
        in_range("motion.beats.default_band_bpm[0]", b[0], 20.0, 400.0)?;
        in_range("motion.beats.default_band_bpm[1]", b[1], 20.0, 400.0)?;
        in_range("motion.beats.smoothing_s", m.beats.smoothing_s, 0.0, 0.5)?;
        in_range_above("motion.beats.baseline_s", m.beats.baseline_s, 0.0, 10.0)?;
        in_range("motion.beats.novelty_rate_hz", m.beats.novelty_rate_hz, 10.0, 1000.0)?;
        m.beats.tempo.check("motion.beats.tempo")?;
        m.beats.tracker.check("motion.beats.tracker")?;
        in_range("motion.segment.counts", m.segment.counts, 1, 64)?;
        in_range("motion.segment.hop_counts", m.segment.hop_counts, 1, 64)?;
        self.music.tempo.check("music.tempo")?;
        self.music.beats.check("music.beats")?;
        in_range("music.beats_per_bar", self.music.beats_per_bar, 1, 16)?;
        let f = &self.features;
        in_range("features.eigen_k", f.eigen_k, 1, 64)?;
        for (k, w) in &f.link_weights {
            in_range(&format!("features.link_weights.{k}"), *w, 0.0, 100.0)?;
        }
        in_range("features.default_link_weight", f.default_link_weight, 0.0, 100.0)?;
        in_range("features.move_epsilon_m", f.move_epsilon_m, 0.0, 0.1)?;
        in_range("features.dense_limit", f.dense_limit, 0, 20_000)?;
        in_range("features.sparse_k", f.sparse_k, 1, 1024)?;
        Ok(())
    }

    /// The resolved configuration as TOML.
    pub fn to_toml(&self) -> String {
        to_toml(self)
    }
}

/// Any value as pretty TOML (a comment where it cannot be printed).
pub fn to_toml<T: Serialize>(value: &T) -> String {
    toml::to_string_pretty(value).unwrap_or_else(|e| format!("# cannot print the configuration: {e}\n"))
}

/// A config file made of the stage tables ([`Config`]) and top-level tables of its own, read
/// with every key checked by name where it stands (so a misspelt table is reported with its
/// line).
pub trait WithStages: Sized {
    /// What the file is, for messages ("an experiment config").
    const WHAT: &'static str;
    /// Its own top-level keys.
    const OWN: &'static [&'static str];
    /// Its own tables while they are read.
    type Own: Default;
    /// Reads its own key `key` (one of [`Self::OWN`]).
    fn read_own<'de, A: MapAccess<'de>>(own: &mut Self::Own, key: &str, map: &mut A) -> Result<(), A::Error>;
    /// The whole, once every key is read (a missing required table is an error here).
    fn assemble<E: de::Error>(stages: Config, own: Self::Own) -> Result<Self, E>;
}

/// `impl Deserialize` for a [`WithStages`] file: read through [`deserialize_with_stages`].
macro_rules! impl_deserialize_with_stages {
    ($config:ty) => {
        impl<'de> serde::Deserialize<'de> for $config {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                $crate::config::deserialize_with_stages(d)
            }
        }
    };
}
pub(crate) use impl_deserialize_with_stages;

/// A config file of the stage tables and one table of its own, `[$field]` (required), kept in
/// the field `$field` of type `$section` beside `stages`: its `Deserialize` and [`WithStages`].
macro_rules! stages_and_one_table {
    ($config:ident, $field:ident, $section:ty, $what:literal) => {
        $crate::config::impl_deserialize_with_stages!($config);
        impl $crate::config::WithStages for $config {
            const WHAT: &'static str = $what;
            const OWN: &'static [&'static str] = &[stringify!($field)];
            type Own = Option<$section>;
            fn read_own<'de, A: serde::de::MapAccess<'de>>(
                own: &mut Option<$section>,
                _key: &str,
                map: &mut A,
            ) -> Result<(), A::Error> {
                *own = Some(map.next_value()?);
                Ok(())
            }
            fn assemble<E: serde::de::Error>(stages: $crate::config::Config, own: Option<$section>) -> Result<Self, E> {
                Ok($config { stages, $field: own.ok_or_else(|| E::missing_field(stringify!($field)))? })
            }
        }
    };
}
pub(crate) use stages_and_one_table;

/// Deserializes a [`WithStages`] file.
pub fn deserialize_with_stages<'de, D: Deserializer<'de>, T: WithStages>(d: D) -> Result<T, D::Error> {
    struct Key<T>(std::marker::PhantomData<T>);
    impl<'de, T: WithStages> DeserializeSeed<'de> for Key<T> {
        type Value = String;
        fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<String, D::Error> {
            let key = String::deserialize(d)?;
            if Config::TABLES.contains(&key.as_str()) || T::OWN.contains(&key.as_str()) {
                Ok(key)
            } else {
                let mut expected: Vec<&str> = T::OWN.to_vec();
                expected.extend(Config::TABLES);
                Err(de::Error::custom(format!(
                    "unknown field `{key}`, expected one of {}",
                    expected.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ")
                )))
            }
        }
    }
    struct V<T>(std::marker::PhantomData<T>);
    impl<'de, T: WithStages> Visitor<'de> for V<T> {
        type Value = T;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "{}", T::WHAT)
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<T, A::Error> {
            let mut stages = Config::default();
            let mut own = T::Own::default();
            while let Some(key) = map.next_key_seed(Key::<T>(std::marker::PhantomData))? {
                if !stages.read_table(&key, &mut map)? {
                    T::read_own(&mut own, &key, &mut map)?;
                }
            }
            T::assemble(stages, own)
        }
    }
    d.deserialize_map(V::<T>(std::marker::PhantomData))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_are_rejected_by_name() {
        let err = Config::parse("[motion.beats]\nsmoothing = 0.1\n", Path::new("c.toml")).unwrap_err().to_string();
        assert!(err.contains("smoothing") && err.contains("c.toml"), "{err}");
        let err = Config::parse("[nonsense]\n", Path::new("c.toml")).unwrap_err().to_string();
        assert!(err.contains("nonsense"), "{err}");
    }

    #[test]
    fn defaults_round_trip_through_toml() {
        let c = Config::default();
        let text = c.to_toml();
        let back = Config::parse(&text, Path::new("defaults.toml")).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn partial_config_keeps_other_defaults() {
        let c = Config::parse("[features]\neigen_k = 5\n", Path::new("c.toml")).unwrap();
        assert_eq!(c.features.eigen_k, 5);
        assert_eq!(c.features.sparse_k, FeatureSettings::default().sparse_k);
    }
}
