//! Sweeps on a Slurm cluster: a job array whose tasks are the grid's shards, and a report job
//! that merges them once they are done (`choreo slurm CONFIG`).
//!
//! 1. [`shard_from_env`]: inside an array task, `SLURM_ARRAY_TASK_ID`, `SLURM_ARRAY_TASK_MIN`
//!    and `SLURM_ARRAY_TASK_COUNT` name the task's slice of the grid (`choreo run --shard slurm`,
//!    or no `--shard` at all under an array).
//! 2. [`scripts`]: the array's sbatch script (one task per slice, each `choreo run --shard slurm
//!    --no-report`, so resumable: finished runs are skipped) and the report job's
//!    (`choreo report DIR`, which lists the runs still missing).
//! 3. [`submit`]: both written under `DIR/slurm/` and submitted with `sbatch --parsable`, the
//!    report with `--dependency=afterany:<array>` so that it runs even when a task failed or
//!    was cancelled. Submitting again reruns what is missing.
//!
//! On shared storage (NFS and the like) every file is written by one task only: each run's
//! folder by the task that holds the run, the measures table by the task holding run 0, the
//! invocation records under names that carry the shard, host time and pid, `config.toml` by
//! `choreo slurm` before any task starts (a task rewrites it only if it differs), and the merged
//! tables, figures and index by the report job alone. Every write is atomic (a temporary beside
//! the file, then a rename), caches included, and no lock file is ever taken, so a killed task
//! leaves nothing that blocks the next. Under Slurm a task does not sweep temporaries left by
//! killed runs: it cannot tell whether a process on another node is alive.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::ExperimentConfig;
use crate::report::layout::Shard;
use crate::util::toml_file::InvalidSetting;

/// Whether this process runs inside a Slurm job.
pub fn in_slurm_job() -> bool {
    std::env::var_os("SLURM_JOB_ID").is_some()
}

/// The shard of an array task, from Slurm's environment; None outside an array.
pub fn shard_from_env() -> Result<Option<Shard>, InvalidSetting> {
    shard_from(|k| std::env::var(k).ok())
}

/// [`shard_from_env`] over any lookup (for tests).
pub fn shard_from(var: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, InvalidSetting> {
    let (Some(id), Some(count)) = (var("SLURM_ARRAY_TASK_ID"), var("SLURM_ARRAY_TASK_COUNT")) else { return Ok(None) };
    let num = |name: &str, v: &str| {
        v.trim().parse::<usize>().map_err(|_| InvalidSetting(format!("{name}={v:?} is not a task number")))
    };
    let id = num("SLURM_ARRAY_TASK_ID", &id)?;
    let count = num("SLURM_ARRAY_TASK_COUNT", &count)?;
    let min = match var("SLURM_ARRAY_TASK_MIN") {
        Some(m) => num("SLURM_ARRAY_TASK_MIN", &m)?,
        None => 0,
    };
    let index = id
        .checked_sub(min)
        .ok_or_else(|| InvalidSetting(format!("SLURM_ARRAY_TASK_ID {id} lies below SLURM_ARRAY_TASK_MIN {min}")))?;
    if count == 0 || index >= count {
        return Err(InvalidSetting(format!(
            "array task {id} (from {min}) is not one of {count} tasks: submit the array as --array=0-{}",
            count.saturating_sub(1)
        )));
    }
    Ok(Some(Shard { index, count }))
}

/// What `choreo slurm` submits.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    /// Array tasks (grid slices). Default: 8, or the grid's size when smaller.
    pub tasks: usize,
    pub partition: Option<String>,
    /// Time limit of each task (`--time`, Slurm's format: `MM`, `HH:MM:SS`, `D-HH`...).
    pub time: Option<String>,
    /// CPUs of each task; also its `--threads`. Default 2.
    pub cpus_per_task: usize,
    /// The `choreo` binary the tasks run (this one, by default).
    pub choreo: PathBuf,
    /// The experiment config, the output folder and the cache folder, absolute.
    pub config: PathBuf,
    pub out: PathBuf,
    pub cache_dir: PathBuf,
    /// The folder the jobs start in (relative paths in the config are taken from it).
    pub workdir: PathBuf,
}

/// The two sbatch scripts.
#[derive(Clone, Debug, PartialEq)]
pub struct Scripts {
    pub array: String,
    pub report: String,
}

/// Single-quoted for the shell.
fn quote(p: &Path) -> String {
    quote_str(&p.display().to_string())
}

fn quote_str(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// A value that goes into a script: no control characters (a newline would start a line of
/// its own), and not empty.
fn check_text(what: &str, value: &str) -> Result<(), InvalidSetting> {
    if value.is_empty() {
        return Err(InvalidSetting(format!("{what} is empty")));
    }
    if let Some(c) = value.chars().find(|c| c.is_control()) {
        return Err(InvalidSetting(format!(
            "{what} {value:?} holds the control character {c:?}: not allowed in a script"
        )));
    }
    Ok(())
}

/// A path written on an `#SBATCH` line, which sbatch splits at white space and quotes: none
/// of those, nor control characters.
fn check_directive_path(what: &str, p: &Path) -> Result<(), InvalidSetting> {
    let s = p.display().to_string();
    check_text(what, &s)?;
    if let Some(c) = s.chars().find(|c| c.is_whitespace() || matches!(c, '"' | '\'' | '\\')) {
        return Err(InvalidSetting(format!(
            "{what} {s:?} holds {c:?}, which an #SBATCH line cannot carry: choose a folder without white space or quotes"
        )));
    }
    Ok(())
}

/// Slurm's partition names: one or more, comma-separated, of letters, digits, '_', '-', '.'.
pub fn check_partition(p: &str) -> Result<(), InvalidSetting> {
    check_text("--partition", p)?;
    let ok = p.len() <= 256
        && p.split(',')
            .all(|n| !n.is_empty() && n.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')));
    if !ok {
        return Err(InvalidSetting(format!(
            "--partition {p:?} is not a Slurm partition list (names of letters, digits, '_', '-' and '.', separated by commas)"
        )));
    }
    Ok(())
}

/// Slurm's time formats: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S`, or `INFINITE` /
/// `UNLIMITED`.
pub fn check_time(t: &str) -> Result<(), InvalidSetting> {
    check_text("--time", t)?;
    let num = |s: &str| !s.is_empty() && s.len() <= 6 && s.chars().all(|c| c.is_ascii_digit());
    let ok = matches!(t, "INFINITE" | "UNLIMITED" | "infinite" | "unlimited")
        || match t.split_once('-') {
            Some((days, rest)) => num(days) && rest.split(':').count() <= 3 && rest.split(':').all(num),
            None => t.split(':').count() <= 3 && t.split(':').all(num),
        };
    if !ok {
        return Err(InvalidSetting(format!(
            "--time {t:?} is not a Slurm time limit (minutes, M:S, H:M:S, D-H, D-H:M, D-H:M:S or UNLIMITED)"
        )));
    }
    Ok(())
}

impl SlurmOptions {
    /// Every value the scripts carry, checked before a script is written.
    pub fn check(&self) -> Result<(), InvalidSetting> {
        if let Some(p) = &self.partition {
            check_partition(p)?;
        }
        if let Some(t) = &self.time {
            check_time(t)?;
        }
        check_directive_path("the output folder", &self.out)?;
        check_directive_path("the working folder", &self.workdir)?;
        check_text("the choreo binary", &self.choreo.display().to_string())?;
        check_text("the experiment config", &self.config.display().to_string())?;
        check_text("the cache folder", &self.cache_dir.display().to_string())?;
        Ok(())
    }
}

/// The `sbatch` arguments of the array job and of the report job (which waits for the array:
/// `array_job` is its id, or a placeholder in a dry run).
pub fn sbatch_args(out: &Path, array_job: &str) -> [Vec<String>; 2] {
    let dir = out.join("slurm");
    let script = |n: &str| dir.join(n).display().to_string();
    [
        vec!["--parsable".into(), script("array.sbatch")],
        vec!["--parsable".into(), format!("--dependency=afterany:{array_job}"), script("report.sbatch")],
    ]
}

/// The two `sbatch` command lines as a shell would take them (what a dry run prints).
pub fn sbatch_lines(out: &Path) -> String {
    sbatch_args(out, "$ARRAY_JOB")
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let line = a.iter().map(|x| if x.starts_with("--") { x.clone() } else { quote_str(x) }).collect::<Vec<_>>();
            let line = format!("sbatch {}", line.join(" "));
            if i == 0 { format!("ARRAY_JOB=$({line})\n") } else { format!("{line}\n") }
        })
        .collect()
}

fn job_name(config: &ExperimentConfig) -> String {
    format!("choreo-{}", config.experiment.name)
}

/// The array and report scripts of an experiment; every value in them checked first
/// ([`SlurmOptions::check`]) and every path shell-quoted.
pub fn scripts(config: &ExperimentConfig, o: &SlurmOptions) -> Result<Scripts, InvalidSetting> {
    o.check()?;
    let logs = o.out.join("slurm");
    let head = |name: &str, array: bool| {
        let mut s = String::from("#!/bin/bash\n");
        s.push_str(&format!("#SBATCH --job-name={name}\n"));
        if array {
            s.push_str(&format!("#SBATCH --array=0-{}\n", o.tasks.saturating_sub(1)));
            s.push_str(&format!("#SBATCH --cpus-per-task={}\n", o.cpus_per_task));
            s.push_str(&format!("#SBATCH --output={}\n", logs.join("task-%a.log").display()));
        } else {
            s.push_str("#SBATCH --cpus-per-task=1\n");
            s.push_str(&format!("#SBATCH --output={}\n", logs.join("report.log").display()));
        }
        if let Some(p) = &o.partition {
            s.push_str(&format!("#SBATCH --partition={p}\n"));
        }
        if let Some(t) = &o.time {
            s.push_str(&format!("#SBATCH --time={t}\n"));
        }
        s.push_str(&format!("#SBATCH --chdir={}\n", o.workdir.display()));
        s.push_str("set -euo pipefail\n");
        s
    };
    let mut array = head(&job_name(config), true);
    array.push_str(&format!(
        "# Task $SLURM_ARRAY_TASK_ID runs the grid's runs whose index % {} == $SLURM_ARRAY_TASK_ID; finished \
            runs are skipped.\nexec {} run {} --out {} --cache-dir {} --threads {} --shard slurm --no-report\n",
        o.tasks,
        quote(&o.choreo),
        quote(&o.config),
        quote(&o.out),
        quote(&o.cache_dir),
        o.cpus_per_task
    ));
    let mut report = head(&format!("{}-report", job_name(config)), false);
    report.push_str(&format!(
        "# Merges every finished run and lists the runs still missing.\nexec {} report {}\n",
        quote(&o.choreo),
        quote(&o.out)
    ));
    Ok(Scripts { array, report })
}

/// Why a submission failed.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error("{}: cannot write: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error("cannot run sbatch ({source}): is Slurm installed and `sbatch` on the PATH?")]
    NoSbatch { source: std::io::Error },
    #[error("sbatch {script} failed: {message}")]
    Sbatch { script: String, message: String },
}

/// The job ids of a submission.
#[derive(Clone, Debug, PartialEq)]
pub struct Submitted {
    pub array_job: String,
    pub report_job: String,
    pub scripts_dir: PathBuf,
}

/// Writes the scripts under `out/slurm/` and submits the array, then the report job after it.
pub fn submit(out: &Path, scripts: &Scripts) -> Result<Submitted, SlurmError> {
    let dir = out.join("slurm");
    let write = |name: &str, text: &str| -> Result<PathBuf, SlurmError> {
        let p = dir.join(name);
        crate::util::write_atomic(&p, text.as_bytes())
            .map_err(|source| SlurmError::Write { path: p.clone(), source })?;
        Ok(p)
    };
    let array = write("array.sbatch", &scripts.array)?;
    let report = write("report.sbatch", &scripts.report)?;
    let sbatch = |args: &[String], script: &Path| -> Result<String, SlurmError> {
        let o = Command::new("sbatch").args(args).output().map_err(|source| SlurmError::NoSbatch { source })?;
        let stdout = String::from_utf8_lossy(&o.stdout).trim().to_string();
        if !o.status.success() || stdout.is_empty() {
            return Err(SlurmError::Sbatch {
                script: script.display().to_string(),
                message: format!("{} {}", o.status, String::from_utf8_lossy(&o.stderr).trim()),
            });
        }
        // `--parsable` prints `id` or `id;cluster`.
        Ok(stdout.split(';').next().unwrap_or(&stdout).to_string())
    };
    let [array_args, _] = sbatch_args(out, "");
    let array_job = sbatch(&array_args, &array)?;
    let [_, report_args] = sbatch_args(out, &array_job);
    let report_job = sbatch(&report_args, &report)?;
    Ok(Submitted { array_job, report_job, scripts_dir: dir })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &'static [(&'static str, &'static str)]) -> impl Fn(&str) -> Option<String> {
        move |k| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
    }

    #[test]
    fn the_array_task_is_the_shard() {
        assert_eq!(shard_from(env(&[])).unwrap(), None);
        assert_eq!(
            shard_from(env(&[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "4")])).unwrap(),
            Some(Shard { index: 2, count: 4 })
        );
        // An array submitted as --array=1-4: task 1 is the first slice.
        assert_eq!(
            shard_from(env(&[
                ("SLURM_ARRAY_TASK_ID", "1"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_COUNT", "4")
            ]))
            .unwrap(),
            Some(Shard { index: 0, count: 4 })
        );
        let err =
            shard_from(env(&[("SLURM_ARRAY_TASK_ID", "7"), ("SLURM_ARRAY_TASK_COUNT", "4")])).unwrap_err().to_string();
        assert!(err.contains("not one of 4"), "{err}");
        assert!(shard_from(env(&[("SLURM_ARRAY_TASK_ID", "x"), ("SLURM_ARRAY_TASK_COUNT", "4")])).is_err());
    }
}
