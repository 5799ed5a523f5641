//! `choreo synth`: a whole dance for a track, with some bars fixed.

use crate::util::toml_file::InvalidSetting;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::{GlobalArgs, load_config, print_json};
use crate::synthesis;

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The motion database.
    #[arg(long, value_name = "DB")]
    pub db: PathBuf,
    /// The music track.
    #[arg(long, value_name = "FILE")]
    pub music: PathBuf,
    /// Fix a segment on a bar (0-based): `--fix 3=120`. Repeatable.
    #[arg(long, value_name = "BAR=SEGMENT", value_parser = parse_fix)]
    pub fix: Vec<(usize, usize)>,
    /// Write the dance as BVH (source skeleton, output frame rate).
    #[arg(long, value_name = "FILE")]
    pub out_bvh: Option<PathBuf>,
    /// Write the table of what went where (CSV and Parquet beside it).
    #[arg(long, value_name = "FILE")]
    pub out_table: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_fix(s: &str) -> Result<(usize, usize), InvalidSetting> {
    let (b, g) = s.split_once('=').ok_or_else(|| InvalidSetting(format!("`{s}`: expected BAR=SEGMENT")))?;
    let bar = b.trim().parse().map_err(|_| InvalidSetting(format!("`{b}` is not a bar number")))?;
    let seg = g.trim().parse().map_err(|_| InvalidSetting(format!("`{g}` is not a segment id")))?;
    Ok((bar, seg))
}

pub fn run(args: SynthArgs, global: &GlobalArgs) -> Result<()> {
    let config = load_config(global)?;
    let db = crate::features::read_database(&args.db)?;
    let music = crate::music::cache::analyze_cached(&args.music, &config.music, Some(&config.paths.cache_dir))?;
    let mut fixed = synthesis::FixedBars::new();
    for &(bar, seg) in &args.fix {
        if let Some(prev) = fixed.insert(bar.into(), seg.into()) {
            anyhow::bail!("bar {bar} is fixed twice ({prev} and {seg})");
        }
    }
    let (plan, dance) = synthesis::synthesize(&db, &music, &fixed, &config.synthesis)
        .with_context(|| format!("synthesizing a dance for {}", args.music.display()))?;
    let eval =
        crate::metrics::evaluate::evaluate_synthesis(&db, &music, &plan, &dance, &config.synthesis, &config.metrics);
    if let Some(p) = &args.out_bvh {
        crate::motion::bvh::write_bvh(p, &dance.skeleton, dance.frame_time_s, &dance.channels)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &args.out_table {
        let t = crate::report::runs::plan_table(&plan, &db);
        let dir = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .map(|d| d.to_path_buf())
            .unwrap_or_else(|| PathBuf::from("."));
        let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "dance".into());
        t.write(&dir, &stem)?;
    }
    let out = crate::metrics::evaluate::SynthJson::new(&plan, &dance, &eval);
    if args.json {
        print_json(&out)?;
    } else {
        println!(
            "{} bars, {} frames at {:.1} fps ({:.2} s, from {:.3} s in the music)",
            plan.bars.len(),
            dance.frames,
            1.0 / dance.frame_time_s,
            dance.frames as f64 * dance.frame_time_s,
            dance.start_s
        );
        println!("{:>4} {:>6} {:>5} {:>8}  source", "bar", "segment", "fixed", "S_seg");
        for b in &plan.bars {
            println!(
                "{:>4} {:>6} {:>5} {:>8}  {}",
                b.bar,
                b.segment,
                if b.fixed { "yes" } else { "" },
                b.s_seg.map(|s| format!("{s:.3}")).unwrap_or_default(),
                b.source_file
            );
        }
        println!(
            "total cost {:.3}; mean junction S_seg {:.3} (random sequences: {:.3} over {})",
            plan.total_cost, plan.mean_s_seg, plan.random_mean_s_seg, plan.random_sequences
        );
        let ba = &eval.beat_alignment;
        println!(
            "beat align (sigma {:.3} s): music->motion {:.3}, motion->music {:.3}",
            ba.sigma_s, ba.music_to_motion, ba.motion_to_music
        );
        if let Some(p) = &args.out_bvh {
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}
