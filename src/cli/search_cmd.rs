//! `choreo search`: one search session for one music part with a simulated user.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::Serialize;

use super::{GlobalArgs, load_config, print_json};
use crate::search::{Round, UserSpec};

#[derive(Debug, Args)]
pub struct SearchArgs {
    /// The motion database (from `choreo db build`).
    #[arg(long, value_name = "DB")]
    pub db: PathBuf,
    /// The music track.
    #[arg(long, value_name = "FILE")]
    pub music: PathBuf,
    /// The music part (bar index, 0-based).
    #[arg(long, value_name = "K")]
    pub part: usize,
    /// A built-in simulated user: `target`, `intensity` or `random`.
    #[arg(long, value_name = "NAME", conflicts_with = "policy_file")]
    pub policy: Option<String>,
    /// A simulated user written in TOML (one `[[users]]`-style table, without the name).
    #[arg(long, value_name = "F")]
    pub policy_file: Option<PathBuf>,
    /// Rounds of feedback (default: the config's `search.rounds`).
    #[arg(long, value_name = "R")]
    pub rounds: Option<usize>,
    /// Seed of the session (targets, noise).
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct SearchJson<'a> {
    part: usize,
    music_percentile: f64,
    policy: &'a UserSpec,
    seed: u64,
    rounds: &'a [Round],
}

pub fn run(args: SearchArgs, global: &GlobalArgs) -> Result<()> {
    let config = load_config(global)?;
    let mut settings = config.search.clone();
    if let Some(r) = args.rounds {
        settings.rounds = r;
    }
    settings.validate().map_err(|e| anyhow::anyhow!("--rounds: {e}"))?;
    let policy = match (&args.policy, &args.policy_file) {
        (Some(name), _) => UserSpec::builtin(name).with_context(|| {
            format!("unknown policy {name:?}: use target, intensity, random or noise, or --policy-file")
        })?,
        (None, Some(f)) => {
            let text = std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
            {
                let u = toml::from_str::<UserSpec>(&text).map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
                u.validate().map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
                u
            }
        }
        (None, None) => bail!("give --policy NAME or --policy-file F"),
    };
    let db = crate::features::read_database(&args.db)?;
    let music = crate::music::cache::analyze_cached(&args.music, &config.music, Some(&config.paths.cache_dir))?;
    let bars = music.bars.len();
    if args.part >= bars {
        bail!("part {} does not exist: {} has {bars} bars (0-based)", args.part, args.music.display());
    }
    let rms: Vec<f64> = music.bars.iter().map(|b| b.rms_mean).collect();
    let pct = crate::features::percentiles(&rms)[args.part];
    let allowed = crate::synthesis::allowed_segments(&db, &Default::default(), config.synthesis.role)?;
    let rounds = crate::session::simulate::run_session(&db, &settings, pct, &policy, args.seed, Some(&allowed))?;
    if args.json {
        print_json(&SearchJson {
            part: args.part,
            music_percentile: pct,
            policy: &policy,
            seed: args.seed,
            rounds: &rounds,
        })?;
    } else {
        println!("part {} of {} (RMS percentile {:.2}), {} rounds", args.part, args.music.display(), pct, rounds.len());
        println!(
            "{:>5} {:>5} {:>5} {:>9} {:>8} {:>4} {:>6}  {:<40} {:<16} target",
            "round", "tau", "rho", "diversity", "mean rel", "hit", "regret", "candidates", "liked"
        );
        for r in &rounds {
            let c: Vec<String> = r.candidates.iter().map(|c| c.to_string()).collect();
            let l: Vec<String> = r.liked.iter().map(|c| c.to_string()).collect();
            let t = match (r.target_found, r.best_target_d) {
                (Some(f), Some(d)) => format!("{} (best D {d:.3})", if f { "found" } else { "-" }),
                _ => String::new(),
            };
            let hit = r.hit.map(|h| if h { "yes" } else { "no" }).unwrap_or("");
            let regret = r.regret.map(|g| format!("{g:.3}")).unwrap_or_default();
            println!(
                "{:>5} {:>5.2} {:>5.2} {:>9.3} {:>8.3} {:>4} {:>6}  {:<40} {:<16} {}",
                r.round,
                r.tau,
                r.rho,
                r.diversity,
                r.mean_rel,
                hit,
                regret,
                c.join(" "),
                l.join(" "),
                t
            );
        }
    }
    Ok(())
}
