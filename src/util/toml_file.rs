//! The one loader of every TOML file the project reads (the stage config, experiment and
//! scaling configs, dataset manifests): read, parse with unknown keys rejected by name and line,
//! then the type's own checks, every error naming the file.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A setting that parses but is not allowed (a range, a name, a reference between tables); the
/// message names the field.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct InvalidSetting(pub String);

impl InvalidSetting {
    pub fn new(message: impl Into<String>) -> Self {
        InvalidSetting(message.into())
    }
    /// The same problem, with `context` (the table or entry it is in) before it.
    pub fn within(self, context: &str) -> Self {
        InvalidSetting(format!("{context}: {}", self.0))
    }
}

impl From<String> for InvalidSetting {
    fn from(s: String) -> Self {
        InvalidSetting(s)
    }
}

impl From<&str> for InvalidSetting {
    fn from(s: &str) -> Self {
        InvalidSetting(s.to_string())
    }
}

/// `name` = `v` lies in `[lo, hi]` (NaN never does): else an error naming the field and the range.
pub fn in_range<T: PartialOrd + std::fmt::Display>(name: &str, v: T, lo: T, hi: T) -> Result<(), InvalidSetting> {
    if lo <= v && v <= hi {
        return Ok(());
    }
    Err(InvalidSetting(format!("{name} must lie in [{lo}, {hi}], got {v}")))
}

/// `name` = `v` lies in `(lo, hi]`: above `lo`, at most `hi` (NaN never does).
pub fn in_range_above(name: &str, v: f64, lo: f64, hi: f64) -> Result<(), InvalidSetting> {
    if lo < v && v <= hi {
        return Ok(());
    }
    Err(InvalidSetting(format!("{name} must lie in ({lo}, {hi}], got {v}")))
}

/// The first float in `value` that is not finite (TOML allows `inf` and `nan`), by its
/// dotted path: no setting anywhere takes one.
fn non_finite(value: &toml::Value, path: &str) -> Option<(String, f64)> {
    match value {
        toml::Value::Float(f) if !f.is_finite() => Some((path.to_string(), *f)),
        toml::Value::Array(a) => a.iter().enumerate().find_map(|(i, v)| non_finite(v, &format!("{path}[{i}]"))),
        toml::Value::Table(t) => {
            t.iter().find_map(|(k, v)| non_finite(v, &if path.is_empty() { k.clone() } else { format!("{path}.{k}") }))
        }
        _ => None,
    }
}

/// A TOML file that cannot be used, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: cannot read: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// Not TOML, an unknown key, a value of the wrong type (the message gives line and column).
    #[error("{}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    /// Parses, but a value is not allowed.
    #[error("{}: {source}", path.display())]
    Invalid { path: PathBuf, source: InvalidSetting },
}

/// What the command line sets over a file (ripgrep's low-level arguments): applied to what
/// the file says as parsed, before the whole is resolved and checked, once. Nothing changes a
/// config after it is resolved.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// `--cache-dir`: replaces `paths.cache_dir`.
    pub cache_dir: Option<PathBuf>,
    /// `--max-runs`: replaces an experiment's `experiment.max_runs`.
    pub max_runs: Option<u64>,
}

/// A type read from a TOML file: its checks beyond what serde can say.
pub trait TomlFile: DeserializeOwned {
    /// Applies the command line's overrides to the file as parsed (before [`TomlFile::resolve`]).
    /// Types the command line cannot override keep the default, which does nothing.
    fn apply(&mut self, _overrides: &Overrides) {}

    /// Checks (and, where a type fills defaults that depend on other tables, resolves) what was
    /// parsed.
    fn resolve(self) -> Result<Self, InvalidSetting> {
        Ok(self)
    }
}

/// Parses `text` as a `T`; `path` is only for messages.
pub fn parse<T: TomlFile>(text: &str, path: &Path) -> Result<T, ConfigError> {
    parse_with(text, path, &Overrides::default())
}

/// Parses `text` raw, applies `overrides`, then resolves and checks the whole once.
pub fn parse_with<T: TomlFile>(text: &str, path: &Path, overrides: &Overrides) -> Result<T, ConfigError> {
    let mut raw: T =
        toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.to_owned(), message: e.to_string() })?;
    if let Ok(table) = text.parse::<toml::Table>() {
        if let Some((field, v)) = non_finite(&toml::Value::Table(table), "") {
            return Err(ConfigError::Invalid {
                path: path.to_owned(),
                source: InvalidSetting(format!("{field} = {v}: every number in a config must be finite")),
            });
        }
    }
    raw.apply(overrides);
    raw.resolve().map_err(|source| ConfigError::Invalid { path: path.to_owned(), source })
}

/// Reads and parses a `T` from `path`.
pub fn load<T: TomlFile>(path: &Path) -> Result<T, ConfigError> {
    load_with(path, &Overrides::default())
}

/// Reads a `T` from `path` with the command line's `overrides` applied before it is resolved.
pub fn load_with<T: TomlFile>(path: &Path, overrides: &Overrides) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.to_owned(), source })?;
    parse_with(&text, path, overrides)
}
