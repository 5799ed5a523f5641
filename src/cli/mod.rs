//! The command line: one `Cli` struct, one enum of subcommands, each documented. Each command
//! is a thin layer over the library: parse, call the stage, print.

mod check_cmd;
mod config_cmd;
mod db;
mod metrics_cmd;
mod music_cmd;
mod render_cmd;
mod report_cmd;
mod run_cmd;
mod scale_cmd;
mod search_cmd;
mod serve_cmd;
mod slurm_cmd;
mod study;
mod synth_cmd;
mod variety_cmd;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use crate::config::Config;

/// choreo: choreographic authoring of character dance animation from a motion database.
///
/// Build a segment database from BVH dances, analyse music, search candidates with relevance
/// feedback, synthesize whole dances, render them with their music, and run config-driven
/// experiments with simulated users.
#[derive(Debug, Parser)]
#[command(name = "choreo", version, about, long_about, after_help = EXIT_CODES)]
pub struct Cli {
    #[command(flatten)]
    pub global: GlobalArgs,
    #[command(subcommand)]
    pub command: Command,
}

/// Options every command takes.
#[derive(Debug, Args)]
pub struct GlobalArgs {
    /// More log output (-v info, -vv debug). `RUST_LOG` overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// A configuration file (TOML); unset keys take their defaults.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Folder for caches (overrides the config's `paths.cache_dir`).
    #[arg(long, global = true, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
    /// The most runs an experiment's grid may hold (overrides `experiment.max_runs`; default
    /// 1,000,000): a larger grid is refused before anything runs, with its size and memory.
    #[arg(long, global = true, value_name = "N")]
    pub max_runs: Option<u64>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Show configurations: the resolved form of a file, or the defaults.
    #[command(subcommand)]
    Config(ConfigCommand),
    /// Build, inspect and export motion databases.
    #[command(subcommand)]
    Db(db::DbCommand),
    /// Analyse music: beats, bars and the RMS of every bar.
    #[command(subcommand)]
    Music(music_cmd::MusicCommand),
    /// Run one candidate search session (rounds of 6 with relevance feedback) for one music
    /// part, with a simulated user.
    Search(search_cmd::SearchArgs),
    /// Synthesize a whole dance for a track: fixed bars keep their segment, the rest join most
    /// naturally (Dijkstra over the segment graph), time-warped onto the beats and blended.
    Synth(synth_cmd::SynthArgs),
    /// Every dance measure of the field for one dance (BVH): Beat Align Scores both ways, PFC,
    /// foot skating, kinetic and geometric features (and FID/Div with `--reference`).
    Metrics(metrics_cmd::MetricsArgs),
    /// Render a dance (BVH) to a video with its music (MP4), a GIF, or PNG frames, headless
    /// (wgpu on whatever adapter exists: a GPU, or Mesa's lavapipe on a CPU).
    Render(render_cmd::RenderArgs),
    /// Render up to 6 candidates of a search round side by side (2 x 3) over the same bar of
    /// music, labelled: the preview of the paper's Fig. 2.
    RenderCandidates(render_cmd::CandidatesArgs),
    /// Run (or resume) an experiment: every point of the config's grid of schedules, rho values,
    /// users, tracks and seeds, in parallel; then merge the tables, draw the figures and write
    /// `index.md` and `manifest.json` under `reports/<name>/` (or `--out`).
    Run(run_cmd::RunArgs),
    /// Merge the finished runs of an experiment folder (every shard), redraw its figures and
    /// rewrite its index and manifest.
    Report(report_cmd::ReportArgs),
    /// The scaling experiment: time and peak memory of each stage against the database size
    /// (replicated up to 100,000 segments) and the song length (30 s to 10 minutes), with the
    /// log-log slope of each, under `reports/<name>/`.
    Scale(study::StudyArgs),
    /// The variety experiment: synthesized dances over settings of the variety controls
    /// (take-run cap, reuse penalty) on every track and seed, with naturalness (junction S_seg)
    /// against variety (Div_k, successor junctions) as a Pareto figure under `reports/<name>/`.
    Variety(study::StudyArgs),
    /// The authoring page: a local web application where a person builds a dance for a song
    /// (timeline, 6 candidates per bar with likes and rejections, fix and free, undo, export
    /// as BVH and MP4), each session logged as data for `choreo report --sessions`.
    Serve(serve_cmd::ServeArgs),
    /// Run an experiment on a Slurm cluster: write and submit a job array (one task per slice
    /// of the grid, each resumable) and a report job that merges them when the array ends.
    Slurm(slurm_cmd::SlurmArgs),
    /// Compare an experiment folder's headline measures with a baseline folder's; exit code 1,
    /// with a table naming each measure that dropped past its `[check]` tolerance.
    Check(check_cmd::CheckArgs),
}

#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Print the resolved configuration of FILE (every default filled in) as TOML: a stage config, an
    /// experiment or scaling config, or a dataset manifest, told apart by their tables.
    /// Without FILE, print the defaults (with `--config`, that file's stage tables).
    Show {
        /// The configuration file.
        file: Option<PathBuf>,
    },
}

impl GlobalArgs {
    /// What the command line sets over any config file it reads (applied before it resolves).
    pub fn overrides(&self) -> crate::config::Overrides {
        crate::config::Overrides { cache_dir: self.cache_dir.clone(), max_runs: self.max_runs }
    }
}

/// Loads the configuration named by `--config` (or the defaults), the global overrides applied
/// before it is resolved.
pub fn load_config(global: &GlobalArgs) -> Result<Config> {
    use crate::config::TomlFile;
    Ok(match &global.config {
        Some(p) => Config::load_with(p, &global.overrides())?,
        None => {
            let mut config = Config::default();
            config.apply(&global.overrides());
            config.resolve()?
        }
    })
}

/// Headless runs have no display: point the Wayland client at an empty runtime folder so that
/// Mesa's window-system probe fails quietly instead of printing "XDG_RUNTIME_DIR is invalid".
fn quiet_display_probes() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        let dir = std::env::temp_dir().join("choreo-xdg-runtime");
        if std::fs::create_dir_all(&dir).is_ok() {
            // SAFETY: called first thing in main, before any other thread exists.
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
    }
}

fn init_logging(verbose: u8) {
    use tracing_subscriber::EnvFilter;
    let default = match verbose {
        0 => "warn",
        1 => "info,choreo=info",
        _ => "debug,choreo=debug",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    let _ =
        tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).try_init();
}

/// The exit codes, for `--help` and the README.
pub const EXIT_CODES: &str = "Exit codes:\n  0  success\n  1  the command ran, and its verdict is a failure: \
    `check` found a measure past its tolerance, or `run` finished with failed runs (the next `run` retries \
    them)\n  2  an error: a bad command line, config, input file or path (the message names it); nothing was \
    judged";

/// The exit code of an error (see [`EXIT_CODES`]).
pub const ERROR_EXIT: u8 = 2;

/// Runs the command line; the binary's whole `main`.
pub fn main() -> ExitCode {
    quiet_display_probes();
    let cli = Cli::parse();
    init_logging(cli.global.verbose);
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::from(ERROR_EXIT)
        }
    }
}

/// Dispatches a parsed command line. Returns the exit code for commands that report failure
/// without an error (a regression check that finds a drop).
pub fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Config(ConfigCommand::Show { file }) => {
            let text = match file {
                Some(p) => {
                    let c = config_cmd::AnyConfig::load(&p)?;
                    format!("# {}, resolved\n{}", c.kind(), c.to_toml())
                }
                None => load_config(&cli.global)?.to_toml(),
            };
            print!("{text}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Db(cmd) => db::run(cmd, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Music(cmd) => music_cmd::run(cmd, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Search(args) => search_cmd::run(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Synth(args) => synth_cmd::run(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Metrics(args) => metrics_cmd::run(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Render(args) => render_cmd::run_render(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::RenderCandidates(args) => render_cmd::run_candidates(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Run(args) => run_cmd::run(args, &cli.global),
        Command::Report(args) => report_cmd::run(args).map(|_| ExitCode::SUCCESS),
        Command::Scale(args) => scale_cmd::run(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Variety(args) => variety_cmd::run(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Serve(args) => serve_cmd::run(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Slurm(args) => slurm_cmd::run(args, &cli.global).map(|_| ExitCode::SUCCESS),
        Command::Check(args) => check_cmd::run(args),
    }
}

/// Prints a value as pretty JSON on stdout.
pub(crate) fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).context("cannot format JSON")?;
    println!("{text}");
    Ok(())
}
