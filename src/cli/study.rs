//! What the study commands (`choreo scale`, `choreo variety`) share: the config, output folder
//! and thread arguments, the worker pool, and the report printed at the end.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;

use super::GlobalArgs;
use crate::config::TomlFile;

/// A study's arguments.
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// The study's config (its own table and the pipeline's sections), e.g.
    /// experiments/scaling.toml or experiments/variety.toml.
    pub config: PathBuf,
    /// Output folder. Default: `reports/<the study's name>/`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads. Default: every core.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

/// What one study computes and writes.
pub struct Study<C, R> {
    /// The study's name (the default output folder under `reports/`).
    pub name: fn(&C) -> &str,
    pub compute: fn(&C) -> Result<R>,
    pub write: fn(&R, &Path, &C) -> Result<()>,
    /// The report as markdown, and what was skipped.
    pub report: fn(&R) -> (String, Vec<String>),
}

/// Reads the config (the command line's overrides applied before it resolves), computes the
/// study on a pool of `--threads` workers, writes it and prints its report.
pub fn run<C: TomlFile + Sync, R: Send>(args: StudyArgs, global: &GlobalArgs, study: Study<C, R>) -> Result<()> {
    let config: C = crate::util::toml_file::load_with(&args.config, &global.overrides())?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("reports").join((study.name)(&config)));
    let threads =
        args.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let result = pool.install(|| (study.compute)(&config))?;
    (study.write)(&result, &out, &config)?;
    let (markdown, skipped) = (study.report)(&result);
    print!("{markdown}");
    for s in &skipped {
        eprintln!("skipped: {s}");
    }
    println!("report: {}", crate::util::display_path(&out.join("index.md")));
    Ok(())
}
