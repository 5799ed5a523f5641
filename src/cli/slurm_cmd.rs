//! `choreo slurm CONFIG`: submit an experiment to a Slurm cluster as a job array (one task per
//! grid slice) and a report job that merges them (see `experiment::slurm`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use super::GlobalArgs;
use crate::experiment::{self, ExperimentConfig, slurm};

#[derive(Debug, Args)]
pub struct SlurmArgs {
    /// The experiment config (TOML).
    #[arg(value_name = "CONFIG")]
    pub experiment: PathBuf,
    /// Output folder (on storage every node sees). Default: `reports/<experiment name>/`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Array tasks: grid slices run side by side. Default: 8 (at most one per run).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub tasks: Option<u16>,
    /// Slurm partition of both jobs. Default: the cluster's default.
    #[arg(long, value_name = "P")]
    pub partition: Option<String>,
    /// Time limit of each task, in Slurm's format (`30`, `2:00:00`, `1-0`). A task that runs
    /// out is rerun by submitting again: its finished runs are kept.
    #[arg(long, value_name = "T")]
    pub time: Option<String>,
    /// CPUs of each task (also its worker threads). Default 2.
    #[arg(long, value_name = "C", value_parser = clap::value_parser!(u16).range(1..))]
    pub cpus_per_task: Option<u16>,
    /// Print the two sbatch scripts and submit nothing.
    #[arg(long)]
    pub dry_run: bool,
}

fn absolute(p: &Path) -> Result<PathBuf> {
    Ok(if p.is_absolute() { p.to_owned() } else { std::env::current_dir().context("the current folder")?.join(p) })
}

pub fn run(args: SlurmArgs, global: &GlobalArgs) -> Result<()> {
    if let Some(c) = &global.config {
        anyhow::bail!(
            "`choreo slurm` takes the experiment config as its argument; --config {} does not apply",
            c.display()
        );
    }
    let config: ExperimentConfig = crate::util::toml_file::load_with(&args.experiment, &global.overrides())?;
    let mut runs = 0usize;
    experiment::grid::for_each_run(&config, |_| runs += 1);
    let tasks = args.tasks.map(usize::from).unwrap_or(8).min(runs).max(1);
    let out = absolute(&args.out.clone().unwrap_or_else(|| experiment::default_out(&config)))?;
    let options = slurm::SlurmOptions {
        tasks,
        partition: args.partition,
        time: args.time,
        cpus_per_task: args.cpus_per_task.map(usize::from).unwrap_or(2),
        choreo: std::env::current_exe().context("finding the choreo binary")?,
        config: absolute(&args.experiment)?,
        out: out.clone(),
        cache_dir: absolute(&config.stages.paths.cache_dir)?,
        workdir: std::env::current_dir().context("the current folder")?,
    };
    let scripts = slurm::scripts(&config, &options)?;
    if args.dry_run {
        print!(
            "# {}\n{}\n# {}\n{}\n# submitted with (the report job waits for the array):\n{}",
            out.join("slurm/array.sbatch").display(),
            scripts.array,
            out.join("slurm/report.sbatch").display(),
            scripts.report,
            slurm::sbatch_lines(&out)
        );
        return Ok(());
    }
    // The folder and its config.toml before any task starts: the tasks then only read it.
    experiment::prepare_folder(&config, &out)?;
    let s = slurm::submit(&out, &scripts)?;
    println!(
        "{}: {runs} runs in {tasks} array tasks, job {} (scripts and logs in {})",
        config.experiment.name,
        s.array_job,
        crate::util::display_path(&s.scripts_dir)
    );
    println!("report job {} (after the array, `choreo report {}`)", s.report_job, crate::util::display_path(&out));
    println!("array_job={} report_job={}", s.array_job, s.report_job);
    Ok(())
}
