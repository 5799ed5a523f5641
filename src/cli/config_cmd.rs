//! `choreo config show [FILE]`: the resolved form of any TOML file the project reads.

use std::path::Path;

use crate::config::{Config, ConfigError};

/// Any TOML file the project reads, told apart by its top-level tables.
#[derive(Debug)]
pub enum AnyConfig {
    /// `[experiment]`: `choreo run`.
    Experiment(Box<crate::experiment::ExperimentConfig>),
    /// `[scaling]`: `choreo scale`.
    Scaling(Box<crate::experiment::scaling::ScalingConfig>),
    /// `[variety]`: `choreo variety`.
    Variety(Box<crate::experiment::variety::VarietyConfig>),
    /// A dataset manifest (`[dataset]`, `[defaults]`, `[[files]]`, `[joint_map]`...).
    Manifest(Box<crate::motion::manifest::Manifest>),
    /// Stage tables alone: `--config FILE`.
    Stages(Box<Config>),
}

impl AnyConfig {
    /// Reads `path` as whichever kind of file it is, resolved and validated.
    pub fn load(path: &Path) -> Result<AnyConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.to_owned(), source })?;
        let top: toml::Table =
            toml::from_str(&text).map_err(|e| ConfigError::Parse { path: path.to_owned(), message: e.to_string() })?;
        let has = |k: &str| top.contains_key(k);
        use crate::util::toml_file::parse;
        Ok(if has("experiment") {
            AnyConfig::Experiment(Box::new(parse(&text, path)?))
        } else if has("scaling") {
            AnyConfig::Scaling(Box::new(parse(&text, path)?))
        } else if has("variety") {
            AnyConfig::Variety(Box::new(parse(&text, path)?))
        } else if crate::motion::manifest::Manifest::TABLES.iter().any(|k| has(k)) {
            AnyConfig::Manifest(Box::new(parse(&text, path)?))
        } else {
            AnyConfig::Stages(Box::new(parse(&text, path)?))
        })
    }

    /// What kind of file it is.
    pub fn kind(&self) -> &'static str {
        match self {
            AnyConfig::Experiment(_) => "experiment config",
            AnyConfig::Scaling(_) => "scaling config",
            AnyConfig::Variety(_) => "variety config",
            AnyConfig::Manifest(_) => "dataset manifest",
            AnyConfig::Stages(_) => "stage config",
        }
    }

    /// The resolved file as TOML.
    pub fn to_toml(&self) -> String {
        match self {
            AnyConfig::Experiment(c) => crate::config::to_toml(c),
            AnyConfig::Scaling(c) => crate::config::to_toml(c),
            AnyConfig::Variety(c) => crate::config::to_toml(c),
            AnyConfig::Manifest(c) => crate::config::to_toml(c),
            AnyConfig::Stages(c) => crate::config::to_toml(c),
        }
    }
}
