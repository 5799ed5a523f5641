//! The configuration: one TOML file, one table per stage. Raw (what the user wrote) is parsed
//! with every unknown key rejected by name; missing keys take the defaults documented on each
//! settings struct (the single place defaults are written down). `choreo config show FILE`
//! prints the resolved configuration; `choreo config show` prints the defaults.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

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
        Self { cache_dir: std::env::var_os("CHOREO_CACHE_DIR").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(".cache")) }
    }
}

/// The whole configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub paths: PathSettings,
    pub motion: MotionSettings,
    pub music: MusicSettings,
    pub features: FeatureSettings,
    pub search: crate::search::SearchSettings,
    pub synthesis: crate::synthesis::SynthesisSettings,
    pub render: crate::render::RenderSettings,
    pub metrics: crate::metrics::MetricsSettings,
}

/// A configuration problem, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: cannot read: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
}

impl Config {
    /// Reads a config file. Unknown keys are errors that name the key and its line.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.to_owned(), source })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.to_owned(), message: e.to_string() })?;
        config.validate().map_err(|message| ConfigError::Parse { path: path.to_owned(), message })?;
        Ok(config)
    }

    /// Checks values serde cannot (ranges, consistency).
    pub fn validate(&self) -> Result<(), String> {
        let b = self.motion.beats.default_band_bpm;
        if !(b[0] > 0.0 && b[1] > b[0]) {
            return Err(format!("motion.beats.default_band_bpm must be [lo, hi] with 0 < lo < hi, got {b:?}"));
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
        self.search.validate()?;
        self.synthesis.validate()?;
        self.render.validate()?;
        self.metrics.validate()?;
        Ok(())
    }

    /// The resolved configuration as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot print the configuration: {e}\n"))
    }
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
