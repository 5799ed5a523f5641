//! The dataset manifest: facts about a folder of BVH files that the files themselves get wrong or
//! do not say (true frame rate, start-up frames to drop, units, up axis, labels, partners, tempo
//! hints, sidecar beat files).
//!
//! ```toml
//! [dataset]                      # applies to every file
//! name = "cmu-salsa"
//! frame_time_s = 0.0166666667   # override the file's `Frame Time:`
//! trim_start_frames = 12
//! height_m = 1.7                 # scale so the rest pose is this tall (or unit_scale = ...)
//! up_axis = "y"
//! tempo_hint_bpm = [100, 220]
//! labels = { style = "salsa" }
//!
//! [[file]]                       # overrides for files whose name matches (`*`, `?`)
//! match = "60_*"
//! labels = { role = "lead" }
//!
//! [[partners]]                   # a couple dancing to the same music, in one world frame
//! files = ["60_01_scaled.bvh", "61_01_scaled.bvh"]
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::skeleton::UpAxis;
use crate::util::toml_file::{ConfigError, InvalidSetting};

/// Settings that can be given for the whole dataset or for matching files. Every field is
/// optional; what is not set anywhere takes the default named on the field.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileSettings {
    /// `[dataset]` only: a name for reports. Default: the folder's name.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// `[[file]]` only: a glob (`*`, `?`) matched against the file's path relative to the
    /// motion folder and against its bare name.
    #[serde(rename = "match", skip_serializing_if = "Option::is_none")]
    pub pattern: Option<String>,
    /// Frame time in seconds, overriding the file's `Frame Time:`. Default: the file's value.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame_time_s: Option<f64>,
    /// Frames dropped at the start (start-up transients). Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trim_start_frames: Option<usize>,
    /// File units to metres. Default 1.0. Ignored when `height_m` is set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unit_scale: Option<f64>,
    /// Scale the skeleton so that its rest pose is this tall, metres. Default: unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub height_m: Option<f64>,
    /// The file's up axis, `"y"` or `"z"`. Default `"y"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub up_axis: Option<UpAxis>,
    /// Tempo band the motion's tempo lies in, `[lo, hi]` BPM. Default: the motion beat
    /// detector's own band (see `[motion.beats]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tempo_hint_bpm: Option<[f64; 2]>,
    /// A file of beat times (seconds, one a line, `#` comments) that replaces detection.
    /// Relative paths are taken from the BVH file's folder. Default: unset (detect).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub beats_file: Option<PathBuf>,
    /// Labels such as `style` and `role` (`lead`, `follow`). Merged: file labels win.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub labels: BTreeMap<String, String>,
}

impl FileSettings {
    /// `self` overridden by whatever `other` sets.
    fn merged_with(&self, other: &FileSettings) -> FileSettings {
        let mut labels = self.labels.clone();
        labels.extend(other.labels.iter().map(|(k, v)| (k.clone(), v.clone())));
        FileSettings {
            name: self.name.clone(),
            pattern: self.pattern.clone(),
            frame_time_s: other.frame_time_s.or(self.frame_time_s),
            trim_start_frames: other.trim_start_frames.or(self.trim_start_frames),
            unit_scale: other.unit_scale.or(self.unit_scale),
            height_m: other.height_m.or(self.height_m),
            up_axis: other.up_axis.or(self.up_axis),
            tempo_hint_bpm: other.tempo_hint_bpm.or(self.tempo_hint_bpm),
            beats_file: other.beats_file.clone().or_else(|| self.beats_file.clone()),
            labels,
        }
    }
}

/// One `[[partners]]` entry: files danced together (same music, same world frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartnerEntry {
    pub files: Vec<String>,
}

/// A whole manifest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Settings for every file.
    #[serde(default)]
    pub dataset: FileSettings,
    /// Overrides for matching files, applied in order.
    #[serde(default, rename = "file", skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<FileSettings>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub partners: Vec<PartnerEntry>,
    /// Which joint plays each part the measures name (feet, ankles, toes, wrists, hips...); it
    /// replaces `[metrics.joint_map]` for these files, and parts it leaves unset take the
    /// built-in candidate names.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_map: Option<crate::motion::JointMap>,
}

impl crate::util::toml_file::TomlFile for Manifest {
    fn resolve(self) -> Result<Manifest, InvalidSetting> {
        self.validate()?;
        Ok(self)
    }
}

impl Manifest {
    /// Reads a manifest file; unknown keys are errors that name the key.
    pub fn load(path: &Path) -> Result<Manifest, ConfigError> {
        crate::util::toml_file::load(path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Manifest, ConfigError> {
        crate::util::toml_file::parse(text, path)
    }

    /// The top-level tables a manifest may have (how `choreo config show` tells one apart).
    pub const TABLES: [&'static str; 4] = ["dataset", "file", "partners", "joint_map"];

    fn validate(&self) -> Result<(), InvalidSetting> {
        let check = |s: &FileSettings, whom: &str| -> Result<(), InvalidSetting> {
            if let Some(t) = s.frame_time_s {
                if !(t.is_finite() && t > 0.0) {
                    return Err(format!("{whom}: frame_time_s must be positive, got {t}").into());
                }
            }
            for (key, v) in [("unit_scale", s.unit_scale), ("height_m", s.height_m)] {
                if let Some(v) = v {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(format!("{whom}: {key} must be positive, got {v}").into());
                    }
                }
            }
            if let Some([lo, hi]) = s.tempo_hint_bpm {
                if !(lo > 0.0 && hi > lo && hi.is_finite()) {
                    return Err(
                        format!("{whom}: tempo_hint_bpm must be [lo, hi] with 0 < lo < hi, got [{lo}, {hi}]").into()
                    );
                }
            }
            Ok(())
        };
        check(&self.dataset, "[dataset]")?;
        if self.dataset.pattern.is_some() {
            return Err("[dataset] cannot have `match` (put it in a [[file]] entry)".into());
        }
        for (i, f) in self.files.iter().enumerate() {
            let Some(pattern) = &f.pattern else {
                return Err(format!("[[file]] entry {} has no `match` pattern", i + 1).into());
            };
            if f.name.is_some() {
                return Err(format!("[[file]] match = {pattern:?}: `name` belongs in [dataset]").into());
            }
            check(f, &format!("[[file]] match = {pattern:?}"))?;
        }
        for p in &self.partners {
            if p.files.len() < 2 {
                return Err(format!("[[partners]] needs at least two files, got {:?}", p.files).into());
            }
        }
        Ok(())
    }

    /// The settings for one file, given its path relative to the motion folder.
    pub fn settings_for(&self, rel_path: &str) -> FileSettings {
        let name = rel_path.rsplit('/').next().unwrap_or(rel_path);
        let mut s = self.dataset.clone();
        for entry in &self.files {
            let pattern = entry.pattern.as_deref().unwrap_or("");
            if glob_match(pattern, rel_path) || glob_match(pattern, name) {
                s = s.merged_with(entry);
            }
        }
        s
    }

    /// Groups of partner files, as indices into `rel_paths`. Entries that name files not present
    /// are reported in the second value.
    pub fn partner_groups(&self, rel_paths: &[String]) -> (Vec<Vec<usize>>, Vec<String>) {
        let mut groups = Vec::new();
        let mut missing = Vec::new();
        for p in &self.partners {
            let mut g = Vec::new();
            for f in &p.files {
                let found = rel_paths
                    .iter()
                    .position(|r| r == f || r.rsplit('/').next() == Some(f.as_str()) || strip_bvh_ext(r) == f.as_str());
                match found {
                    Some(i) => g.push(i),
                    None => missing.push(f.clone()),
                }
            }
            g.sort_unstable();
            g.dedup();
            if g.len() >= 2 {
                groups.push(g);
            }
        }
        (groups, missing)
    }
}

fn strip_bvh_ext(p: &str) -> &str {
    let name = p.rsplit('/').next().unwrap_or(p);
    name.strip_suffix(".bvh.gz").or_else(|| name.strip_suffix(".bvh")).unwrap_or(name)
}

/// Glob matching with `*` (any run, also empty) and `?` (one character).
pub fn glob_match(pattern: &str, text: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let t: Vec<char> = text.chars().collect();
    let (mut pi, mut ti) = (0usize, 0usize);
    let (mut star, mut mark) = (None, 0usize);
    while ti < t.len() {
        if pi < p.len() && (p[pi] == '?' || p[pi] == t[ti]) {
            pi += 1;
            ti += 1;
        } else if pi < p.len() && p[pi] == '*' {
            star = Some(pi);
            mark = ti;
            pi += 1;
        } else if let Some(s) = star {
            pi = s + 1;
            mark += 1;
            ti = mark;
        } else {
            return false;
        }
    }
    while pi < p.len() && p[pi] == '*' {
        pi += 1;
    }
    pi == p.len()
}

/// Reads a sidecar beats file: one time in seconds a line, `#` starts a comment.
pub fn read_beats_file(path: &Path) -> Result<Vec<f64>, super::MotionError> {
    let bad = |line: usize, message: String| super::MotionError::FileLine { path: path.to_owned(), line, message };
    let text = std::fs::read_to_string(path).map_err(|e| super::MotionError::File {
        path: path.to_owned(),
        message: format!("cannot read beats file: {e}"),
    })?;
    let mut beats = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let content = line.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let t: f64 = content.parse().map_err(|_| bad(i + 1, format!("`{content}` is not a time in seconds")))?;
        if !t.is_finite() || t < 0.0 {
            return Err(bad(i + 1, format!("beat time {t} must be a non-negative number")));
        }
        if beats.last().is_some_and(|&last| t <= last) {
            return Err(bad(i + 1, "beat times must increase".into()));
        }
        beats.push(t);
    }
    Ok(beats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs() {
        assert!(glob_match("60_*", "60_01_scaled.bvh"));
        assert!(!glob_match("60_*", "61_01_scaled.bvh"));
        assert!(glob_match("6?_01*", "61_01_scaled.bvh"));
        assert!(glob_match("*", ""));
        assert!(glob_match("*Mid?", "lMid1"));
        assert!(!glob_match("*Mid?", "lMid12"));
    }

    #[test]
    fn file_entries_override_dataset() {
        let m = Manifest::parse(
            r#"
            [dataset]
            frame_time_s = 0.02
            trim_start_frames = 3
            labels = { style = "salsa" }
            [[file]]
            match = "60_*"
            trim_start_frames = 5
            labels = { role = "lead" }
            [[partners]]
            files = ["60_01.bvh", "61_01"]
            "#,
            Path::new("m.toml"),
        )
        .unwrap();
        let s = m.settings_for("sub/60_01.bvh");
        assert_eq!(s.frame_time_s, Some(0.02));
        assert_eq!(s.trim_start_frames, Some(5));
        assert_eq!(s.labels.get("role").map(String::as_str), Some("lead"));
        assert_eq!(s.labels.get("style").map(String::as_str), Some("salsa"));
        let (groups, missing) = m.partner_groups(&["sub/60_01.bvh".into(), "sub/61_01.bvh.gz".into()]);
        assert_eq!(groups, vec![vec![0, 1]]);
        assert!(missing.is_empty());
    }

    #[test]
    fn unknown_keys_are_named() {
        let err = Manifest::parse("[dataset]\nframe_tme_s = 1\n", Path::new("m.toml")).unwrap_err().to_string();
        assert!(err.contains("frame_tme_s") && err.contains("m.toml"), "{err}");
        let err =
            Manifest::parse("[dataset]\ntempo_hint_bpm = [200, 100]\n", Path::new("m.toml")).unwrap_err().to_string();
        assert!(err.contains("tempo_hint_bpm"), "{err}");
    }

    #[test]
    fn beats_file_parsing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.txt");
        std::fs::write(&p, "# beats\n0.5\n1.0 # second\n\n1.5\n").unwrap();
        assert_eq!(read_beats_file(&p).unwrap(), vec![0.5, 1.0, 1.5]);
        std::fs::write(&p, "0.5\nx\n").unwrap();
        assert!(read_beats_file(&p).unwrap_err().to_string().contains(":2:"));
    }
}
