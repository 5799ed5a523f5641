//! `choreo check DIR --baseline DIR2`: compare an experiment's headline measures with a
//! baseline's, with the tolerances of DIR's `[check]`; exit code 1 when quality dropped.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use crate::experiment::load_folder_config;
use crate::report::{check, tables};

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The experiment folder to check.
    pub dir: PathBuf,
    /// The folder to compare against.
    #[arg(long, value_name = "DIR")]
    pub baseline: PathBuf,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

fn runs_table(dir: &std::path::Path) -> Result<polars::prelude::DataFrame> {
    let p = dir.join("runs.parquet");
    if !p.is_file() {
        anyhow::bail!(
            "{} has no runs table: is it an experiment folder with finished runs? (`choreo report {}` rebuilds it)",
            dir.display(),
            dir.display()
        );
    }
    tables::read_parquet(&p)
}

pub fn run(args: CheckArgs) -> Result<ExitCode> {
    let config = load_folder_config(&args.dir)
        .with_context(|| "the tolerances come from the checked folder's config.toml [check]".to_string())?;
    let current = runs_table(&args.dir)?;
    let baseline = runs_table(&args.baseline)?;
    let report = check::compare(&baseline, &current, &config.check);
    if args.json {
        super::print_json(&report)?;
    } else {
        print!(
            "{}",
            check::render_text(
                &report,
                &crate::util::display_path(&args.baseline),
                &crate::util::display_path(&args.dir)
            )
        );
    }
    Ok(if report.passed() { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
