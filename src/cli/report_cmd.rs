//! `choreo report DIR`: merge the runs of an experiment folder (all shards), redraw the
//! figures, rewrite the index and the manifest.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The experiment folder (the output of `choreo run`).
    pub dir: PathBuf,
    /// Session logs of `choreo serve` (JSON lines) to show beside the simulated runs: their
    /// rounds table, Fig. 4 of the real sessions, rounds per fixed bar, time per round.
    #[arg(long, value_name = "LOG", num_args = 1..)]
    pub sessions: Vec<PathBuf>,
}

pub fn run(args: ReportArgs) -> Result<()> {
    let config = crate::experiment::load_folder_config(&args.dir)?;
    let s = crate::report::experiment::build(&args.dir, &crate::experiment::report_plan(&config))?;
    println!(
        "{} of {} runs merged; {} tables, {} figures; {}",
        s.runs_done,
        s.runs_in_grid,
        s.tables.len(),
        s.figures.len(),
        crate::util::display_path(&s.index)
    );
    if !s.missing.is_empty() {
        println!("{} runs have no results yet (run the config again to do them):", s.missing.len());
        for id in &s.missing {
            println!("  missing: {id}");
        }
    }
    if !args.sessions.is_empty() {
        let made_on = crate::report::sessions::MadeOn::of_folder(&args.dir)?;
        let r = crate::report::sessions::write(&args.dir, &args.sessions, &made_on)?;
        let mut index = std::fs::read_to_string(&s.index).with_context(|| format!("reading {}", s.index.display()))?;
        index.push_str(&r.markdown);
        crate::util::write_atomic(&s.index, index.as_bytes())
            .with_context(|| format!("writing {}", s.index.display()))?;
        println!(
            "{} real sessions ({} rounds) beside the simulated runs; {} files",
            r.sessions,
            r.rounds,
            r.files.len()
        );
        for (p, e) in &r.skipped {
            println!("  skipped {}: {e}", p.display());
        }
        if r.sessions == 0 {
            anyhow::bail!(
                "none of the {} session logs could be read or was made on this experiment's database and songs",
                args.sessions.len()
            );
        }
    }
    Ok(())
}
