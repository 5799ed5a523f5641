//! `choreo scale CONFIG`: the scaling experiment (time and peak memory of each stage against
//! the database size and the song length, with log-log slopes).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::GlobalArgs;
use crate::experiment::scaling::{self, ScalingConfig};

#[derive(Debug, Args)]
pub struct ScaleArgs {
    /// The scaling config (`[scaling]` and the pipeline's sections), e.g. experiments/scaling.toml.
    pub config: PathBuf,
    /// Output folder. Default: `reports/<scaling.name>/`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads. Default: every core.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

pub fn run(args: ScaleArgs, global: &GlobalArgs) -> Result<()> {
    let mut config = ScalingConfig::load(&args.config)?;
    if let Some(d) = &global.cache_dir {
        config.stages.paths.cache_dir = d.clone();
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("reports").join(&config.scaling.name));
    let threads =
        args.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let result = pool.install(|| scaling::run(&config))?;
    result.write(&out, &config)?;
    print!("{}", result.markdown());
    println!("report: {}", crate::util::display_path(&out.join("index.md")));
    Ok(())
}
