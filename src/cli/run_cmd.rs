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
    /// Run one slice of the grid: the runs whose index % N == i (for a batch array job).
    /// Merge the shards afterwards with `choreo report DIR`.
    #[arg(long, value_name = "i/N")]
    pub shard: Option<Shard>,
}

pub fn run(args: RunArgs, global: &GlobalArgs) -> Result<ExitCode> {
    if let Some(c) = &global.config {
        anyhow::bail!("`choreo run` takes the experiment config as its argument; --config {} does not apply (put stage settings into the experiment config)", c.display());
    }
    let mut config = ExperimentConfig::load(&args.experiment)?;
    if let Some(dir) = &global.cache_dir {
        config.stages.paths.cache_dir = dir.clone();
    }
    let options = RunOptions { out: args.out, threads: args.threads.map(usize::from), shard: args.shard.unwrap_or_default(), command: std::env::args().collect() };
    let s = experiment::run_experiment(&config, &options)?;
    let out = crate::util::display_path(&s.out);
    println!(
        "{}: {} runs in the grid, {} in shard {}: {} run now, {} already done, {} skipped (music)",
        config.experiment.name, s.runs_in_grid, s.runs_in_shard, options.shard, s.executed, s.skipped_done, s.skipped_music
    );
    println!("{} of {} runs have results; report in {out}/index.md", s.report.runs_done, s.report.runs_in_grid);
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
