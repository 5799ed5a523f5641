//! `choreo report DIR`: merge the runs of an experiment folder (all shards), redraw the
//! figures, rewrite the index and the manifest.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The experiment folder (the output of `choreo run`).
    pub dir: PathBuf,
}

pub fn run(args: ReportArgs) -> Result<()> {
    let config = crate::experiment::load_folder_config(&args.dir)?;
    let s = crate::report::experiment::build(&args.dir, &crate::experiment::report_plan(&config))?;
    println!("{} of {} runs merged; {} tables, {} figures; {}", s.runs_done, s.runs_in_grid, s.tables.len(), s.figures.len(), crate::util::display_path(&s.index));
    if !s.missing.is_empty() {
        println!("{} runs have no results yet (run the config again to do them):", s.missing.len());
        for id in &s.missing {
            println!("  missing: {id}");
        }
    }
    Ok(())
}
