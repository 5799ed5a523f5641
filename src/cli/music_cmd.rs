//! `choreo music ...`: analyse a track.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Subcommand;
use serde::Serialize;

use super::{GlobalArgs, load_config, print_json};
use crate::music::{self, Bar};

#[derive(Debug, Subcommand)]
pub enum MusicCommand {
    /// Decode a track, track its beats, group them into bars of 4 and compute each bar's mean
    /// RMS (the paper's music feature).
    Analyze {
        /// The audio file (Ogg Vorbis, MP3, FLAC, WAV, AAC/M4A).
        file: PathBuf,
        /// Print JSON (duration_s, tempo_bpm, beats_s, bars) instead of a summary.
        #[arg(long)]
        json: bool,
        /// Draw waveform/RMS, onset envelope, beats and bar lines to this PNG (an SVG beside it).
        #[arg(long, value_name = "PNG")]
        plot: Option<PathBuf>,
        /// Do not read or write the analysis cache.
        #[arg(long)]
        no_cache: bool,
    },
}

#[derive(Serialize)]
struct AnalysisJson<'a> {
    file: &'a str,
    duration_s: f64,
    tempo_bpm: f64,
    tempo_lag_bpm: f64,
    beats_s: &'a [f64],
    downbeat_phase: usize,
    bars: &'a [Bar],
    source_rate_hz: u32,
    source_channels: usize,
    truncated: bool,
}

pub fn run(cmd: MusicCommand, global: &GlobalArgs) -> Result<()> {
    let config = load_config(global)?;
    match cmd {
        MusicCommand::Analyze { file, json, plot, no_cache } => {
            let cache = (!no_cache).then(|| config.paths.cache_dir.clone());
            let a = music::cache::analyze_cached(&file, &config.music, cache.as_deref())
                .with_context(|| format!("analysing {}", file.display()))?;
            if a.bars.is_empty() {
                tracing::warn!(
                    "{}: fewer than {} beats were found: no full bar",
                    file.display(),
                    config.music.beats_per_bar + 1
                );
            }
            if let Some(png) = &plot {
                crate::report::figures::music_plot(&a, png).with_context(|| format!("drawing {}", png.display()))?;
            }
            if json {
                print_json(&AnalysisJson {
                    file: &a.path,
                    duration_s: a.duration_s,
                    tempo_bpm: a.tempo_bpm,
                    tempo_lag_bpm: a.tempo_lag_bpm,
                    beats_s: &a.beats_s,
                    downbeat_phase: a.downbeat_phase,
                    bars: &a.bars,
                    source_rate_hz: a.source_rate_hz,
                    source_channels: a.source_channels,
                    truncated: a.truncated,
                })?;
            } else {
                println!("{}", a.path);
                println!(
                    "  duration   {:.2} s ({} Hz, {} channels{})",
                    a.duration_s,
                    a.source_rate_hz,
                    a.source_channels,
                    if a.truncated { ", truncated" } else { "" }
                );
                println!("  tempo      {:.2} BPM", a.tempo_bpm);
                println!(
                    "  beats      {} (first at {:.3} s)",
                    a.beats_s.len(),
                    a.beats_s.first().copied().unwrap_or(0.0)
                );
                println!(
                    "  bars       {} of {} beats, downbeat phase {}",
                    a.bars.len(),
                    config.music.beats_per_bar,
                    a.downbeat_phase
                );
                if let (Some(lo), Some(hi)) = (
                    a.bars.iter().map(|b| b.rms_mean).reduce(f64::min),
                    a.bars.iter().map(|b| b.rms_mean).reduce(f64::max),
                ) {
                    println!("  bar RMS    {lo:.4} .. {hi:.4}");
                }
                if let Some(png) = plot {
                    println!("  plot       {}", png.display());
                }
            }
            Ok(())
        }
    }
}
