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
    /// Write the dance as BVH (source skeleton, output frame rate). A couple dance
    /// (`--role couple`) writes one file per partner beside it: `couple.bvh` gives
    /// `couple.lead.bvh` and `couple.follow.bvh`, with the same frames.
    #[arg(long, value_name = "FILE")]
    pub out_bvh: Option<PathBuf>,
    /// The dance's role (`auto`, `lead`, `follow`, `any`, `couple`; default: the config's
    /// `[synthesis] role`).
    #[arg(long, value_name = "ROLE", value_parser = parse_role)]
    pub role: Option<synthesis::role::RoleSetting>,
    /// Write the table of what went where (CSV and Parquet beside it).
    #[arg(long, value_name = "FILE")]
    pub out_table: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_role(s: &str) -> Result<synthesis::role::RoleSetting, InvalidSetting> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| InvalidSetting(format!("`{s}` is not a role: use auto, lead, follow, any or couple")))
}

/// The two files of a couple written for `path`: `x.bvh` gives `x.lead.bvh` and `x.follow.bvh`.
pub fn couple_paths(path: &std::path::Path) -> (PathBuf, PathBuf) {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "dance".into());
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_else(|| "bvh".into());
    (path.with_file_name(format!("{stem}.lead.{ext}")), path.with_file_name(format!("{stem}.follow.{ext}")))
}

fn parse_fix(s: &str) -> Result<(usize, usize), InvalidSetting> {
    let (b, g) = s.split_once('=').ok_or_else(|| InvalidSetting(format!("`{s}`: expected BAR=SEGMENT")))?;
    let bar = b.trim().parse().map_err(|_| InvalidSetting(format!("`{b}` is not a bar number")))?;
    let seg = g.trim().parse().map_err(|_| InvalidSetting(format!("`{g}` is not a segment id")))?;
    Ok((bar, seg))
}

pub fn run(args: SynthArgs, global: &GlobalArgs) -> Result<()> {
    let mut config = load_config(global)?;
    if let Some(r) = args.role {
        config.synthesis.role = r;
    }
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
    let couple = (plan.role == "couple")
        .then(|| {
            crate::metrics::evaluate::couple_report(&db, &music, &plan, &config.synthesis, &config.metrics)
                .map_err(|e| anyhow::anyhow!("measuring the couple: {e}"))
        })
        .transpose()?;
    let mut written = Vec::new();
    if let Some(p) = &args.out_bvh {
        let files = match &couple {
            Some((_, lead, follow)) => {
                let (a, b) = couple_paths(p);
                vec![(a, lead), (b, follow)]
            }
            None => vec![(p.clone(), &dance)],
        };
        for (path, d) in files {
            crate::motion::bvh::write_bvh(&path, &d.skeleton, d.frame_time_s, &d.channels)
                .with_context(|| format!("writing {}", path.display()))?;
            written.push(path);
        }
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
    let mut out = crate::metrics::evaluate::SynthJson::new(&plan, &dance, &eval);
    out.couple = couple.as_ref().map(|c| &c.0);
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
        println!("role: {} ({} role switches)", plan.role, plan.playback.role_switches);
        if let Some((c, _, _)) = &couple {
            print_couple(c);
        }
        let ba = &eval.beat_alignment;
        println!(
            "beat align (sigma {:.3} s): music->motion {:.3}, motion->music {:.3}",
            ba.sigma_s, ba.music_to_motion, ba.motion_to_music
        );
        for p in &written {
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}

/// The couple measures in words, beside a random couple sequence and the captured couples.
fn print_couple(c: &crate::metrics::couple::CoupleReport) {
    let (d, r, cap) = (&c.dance, &c.random, &c.captured);
    println!("couple measures (this dance | a random couple sequence | the {} captured couples):", cap.pairs);
    println!(
        "  partners' distance, median m: {:.2} | {:.2} | {:.2}; outside the captured 1-99 %: {:.1} % | {:.1} %",
        d.distance_p50_m,
        r.distance_p50_m,
        cap.distance_p50_m,
        100.0 * d.distance_outside_share,
        100.0 * r.distance_outside_share
    );
    println!(
        "  frames with the bodies overlapping: {:.1} % | {:.1} % | {:.1} %",
        100.0 * d.interpenetration_share,
        100.0 * r.interpenetration_share,
        100.0 * cap.interpenetration_share
    );
    let pct = |x: Option<f64>| x.map(|v| format!("{:.0} %", 100.0 * v)).unwrap_or_else(|| "-".into());
    println!(
        "  relative pose's jump at junctions above the captured p99 ({:.2} m): {} | {}",
        cap.window_change_p99_m,
        pct(d.junction_rel_jump_share),
        pct(r.junction_rel_jump_share)
    );
    println!(
        "  beat align motion->music, leader / follower: {:.3} / {:.3} | {:.3} / {:.3}",
        d.lead_beat_alignment.motion_to_music,
        d.follow_beat_alignment.motion_to_music,
        r.lead_beat_alignment.motion_to_music,
        r.follow_beat_alignment.motion_to_music
    );
}
