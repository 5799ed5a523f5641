//! `choreo variety CONFIG`: the variety experiment (naturalness against variety over settings
//! of the synthesis's variety controls, with a Pareto figure).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::GlobalArgs;
use crate::experiment::variety::{self, VarietyConfig};

#[derive(Debug, Args)]
pub struct VarietyArgs {
    /// The variety config (`[variety]` and the pipeline's sections), e.g. experiments/variety.toml.
    pub config: PathBuf,
    /// Output folder. Default: `reports/<variety.name>/`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads. Default: every core.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

pub fn run(args: VarietyArgs, global: &GlobalArgs) -> Result<()> {
    let mut config = VarietyConfig::load(&args.config)?;
    if let Some(d) = &global.cache_dir {
        config.stages.paths.cache_dir = d.clone();
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("reports").join(&config.variety.name));
    let threads =
        args.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let result = pool.install(|| variety::run(&config))?;
    result.write(&out, &config)?;
    print!("{}", result.markdown());
    for s in &result.skipped {
        eprintln!("skipped: {s}");
    }
    println!("report: {}", crate::util::display_path(&out.join("index.md")));
    Ok(())
}
