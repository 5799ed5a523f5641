//! `choreo run CONFIG`: run (or resume) an experiment sweep and write its report.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::GlobalArgs;
use crate::experiment::{self, ExperimentConfig, RunOptions, Shard};

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The experiment config (TOML, see `configs/quickstart.toml`).
    // Not named `config`: that id belongs to the global `--config`, and clap would merge them.
    #[arg(value_name = "CONFIG")]
    pub experiment: PathBuf,
    /// Output folder. Default: `reports/<experiment name>/`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads for the runs. Default: every core.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: Option<u16>,
    /// Run one slice of the grid: the runs whose index % N == i (for a batch array job), or
    /// `slurm`: the slice of this Slurm array task (`SLURM_ARRAY_TASK_ID` of
    /// `SLURM_ARRAY_TASK_COUNT`; also what an array task runs without `--shard`). Merge the
    /// shards afterwards with `choreo report DIR` (`choreo slurm` submits that too).
    #[arg(long, value_name = "i/N|slurm")]
    pub shard: Option<ShardArg>,
    /// Do not merge the report at the end (the tasks of an array leave it to one report job).
    #[arg(long)]
    pub no_report: bool,
}

/// `--shard`: a slice, or the Slurm array task's.
#[derive(Clone, Debug)]
pub enum ShardArg {
    Slice(Shard),
    Slurm,
}

impl std::str::FromStr for ShardArg {
    type Err = crate::util::toml_file::InvalidSetting;
    fn from_str(s: &str) -> Result<ShardArg, Self::Err> {
        if s == "slurm" { Ok(ShardArg::Slurm) } else { s.parse().map(ShardArg::Slice) }
    }
}

/// The shard to run: `--shard`, else the Slurm array task's when inside one, else all.
fn resolve_shard(arg: Option<ShardArg>) -> Result<Shard> {
    match arg {
        Some(ShardArg::Slice(s)) => Ok(s),
        Some(ShardArg::Slurm) => experiment::slurm::shard_from_env()?.ok_or_else(|| {
            anyhow::anyhow!(
                "--shard slurm: not \
            inside a Slurm array task (SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT are not set)"
            )
        }),
        None => Ok(experiment::slurm::shard_from_env()?.unwrap_or_default()),
    }
}

pub fn run(args: RunArgs, global: &GlobalArgs) -> Result<ExitCode> {
    if let Some(c) = &global.config {
        anyhow::bail!(
            "`choreo run` takes the experiment config as its argument; --config {} does not apply (put stage settings into the experiment config)",
            c.display()
        );
    }
    let config: ExperimentConfig = crate::util::toml_file::load_with(&args.experiment, &global.overrides())?;
    let options = RunOptions {
        out: args.out,
        threads: args.threads.map(usize::from),
        shard: resolve_shard(args.shard)?,
        command: std::env::args().collect(),
        skip_report: args.no_report,
    };
    let s = experiment::run_experiment(&config, &options)?;
    let out = crate::util::display_path(&s.out);
    println!(
        "{}: {} runs in the grid, {} in shard {}: {} run now, {} already done, {} skipped (music)",
        config.experiment.name,
        s.runs_in_grid,
        s.runs_in_shard,
        options.shard,
        s.executed,
        s.skipped_done,
        s.skipped_music
    );
    if options.skip_report {
        println!("report not merged (--no-report): `choreo report {out}` merges every shard");
    } else {
        println!("{} of {} runs have results; report in {out}/index.md", s.report.runs_done, s.report.runs_in_grid);
    }
    for v in &s.report.videos {
        println!("video: {out}/{v}");
    }
    for (id, e) in &s.report.render_errors {
        println!("warning: run {id} was not rendered: {e}");
    }
    for f in &s.failed {
        eprintln!("error: run {} failed: {}", f.id, f.error);
    }
    Ok(if s.failed.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
