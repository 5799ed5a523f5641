//! `choreo metrics`: every measure of one dance (a BVH file), against the beats of its music
//! or, without music, its own detected beats.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;

use super::{GlobalArgs, load_config, print_json};
use crate::metrics::{self, Body, DanceMeasures, evaluate};
use crate::motion::{beats, bvh, manifest::Manifest};

#[derive(Debug, Args)]
pub struct MetricsArgs {
    /// The dance (BVH, or .bvh.gz).
    pub bvh: PathBuf,
    /// The music it dances to: its beats are the ones the scores use (else the dance's own,
    /// found by the motion beat detector).
    #[arg(long, value_name = "FILE")]
    pub music: Option<PathBuf>,
    /// A dataset manifest for the file (frame time, trim, scale, up axis, joint map); default:
    /// `manifest.toml` beside the file, if there is one.
    #[arg(long, value_name = "FILE")]
    pub manifest: Option<PathBuf>,
    /// A motion database (`choreo db build`) whose takes are the reference set of FID and Div.
    #[arg(long, value_name = "DB")]
    pub reference: Option<PathBuf>,
    /// Music time of the dance's first frame, seconds.
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub start: f64,
    /// Reproduce the common public code's two bugs (see `[metrics] upstream_quirks`).
    #[arg(long)]
    pub upstream_quirks: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// The dance read as the manifest says, as a body, and (when `own_beats`) its own beats, seconds
/// from frame 0.
fn load_dance(
    path: &Path,
    manifest: &Manifest,
    settings: &metrics::MetricsSettings,
    band_default: [f64; 2],
    own_beats: bool,
) -> Result<(Body, Option<Result<Vec<f64>, crate::motion::MotionError>>)> {
    let file = bvh::read_bvh(path)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let fs = manifest.settings_for(&name);
    let frame_time_s = fs.frame_time_s.unwrap_or(file.frame_time_s);
    crate::motion::check_frame_time(
        path,
        frame_time_s,
        if fs.frame_time_s.is_some() { "from the manifest" } else { "from the file" },
    )?;
    let trim = fs.trim_start_frames.unwrap_or(0);
    if trim + 3 > file.frames {
        bail!("{}: {} frames, too few to measure after trimming {trim}", path.display(), file.frames);
    }
    let up = fs.up_axis.unwrap_or_default();
    let unit_scale = crate::motion::database::unit_scale_of(&fs, &file.skeleton, path)?;
    let nc = file.skeleton.num_channels;
    let frames = file.frames - trim;
    let channels = &file.channels[trim * nc..];
    let map = manifest.joint_map.as_ref().unwrap_or(&settings.joint_map);
    let body = Body::from_channels(&file.skeleton, channels, frames, frame_time_s, unit_scale, up, map)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let own = own_beats.then(|| {
        // The motion beat detector reads every joint, not just the measures' parts.
        let joints = crate::motion::skeleton::forward_kinematics(&file.skeleton, channels, frames, unit_scale, up);
        let dancer = beats::Dancer { skeleton: &file.skeleton, positions: &joints, frames, intensity: &[] };
        beats::detect(&[dancer], frame_time_s, fs.tempo_hint_bpm.unwrap_or(band_default), &Default::default())
            .map(|r| r.beats_s)
    });
    Ok((body, own))
}

pub fn run(args: MetricsArgs, global: &GlobalArgs) -> Result<()> {
    let config = load_config(global)?;
    let mut settings = config.metrics.clone();
    settings.upstream_quirks |= args.upstream_quirks;
    let manifest_path =
        args.manifest.clone().or_else(|| args.bvh.parent().map(|d| d.join("manifest.toml")).filter(|p| p.is_file()));
    let manifest = match &manifest_path {
        Some(p) => Manifest::load(p)?,
        None => Manifest::default(),
    };
    let (body, own_beats) =
        load_dance(&args.bvh, &manifest, &settings, config.motion.beats.default_band_bpm, args.music.is_none())?;
    let (beats_s, source) = match &args.music {
        Some(m) => {
            let a = crate::music::cache::analyze_cached(m, &config.music, Some(&config.paths.cache_dir))
                .with_context(|| format!("analysing {}", m.display()))?;
            (a.beats_s, format!("music ({})", m.display()))
        }
        None => {
            let own = own_beats
                .unwrap_or_else(|| Err(crate::motion::MotionError::Beats("the beat detector did not run".into())))
                .map_err(|e| {
                    anyhow::anyhow!("{}: no music given and no beats found in the motion: {e}", args.bvh.display())
                })?;
            (own.iter().map(|t| t + args.start).collect(), "motion (its own detected beats)".to_string())
        }
    };
    let (mut m, k, g) = metrics::measure_with_clips(&body, args.start, &beats_s, &source, &settings);
    if let Some(db_path) = &args.reference {
        let db = crate::features::read_database(db_path)?;
        let reference = evaluate::Reference::of(&db, &settings);
        m.distributions = reference.score(&k, &g, m.fps, &settings);
        if let Some(d) = m.distributions.as_mut() {
            d.equal = Some(reference.score_equal(&k, &g, &settings, 0));
        }
    }
    if args.json {
        print_json(&m)
    } else {
        print!("{}", text_report(&args.bvh, &m));
        Ok(())
    }
}

/// The measures as a short table, each with what it was measured on.
pub fn text_report(path: &Path, m: &DanceMeasures) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let quirks = if m.upstream_quirks { "upstream quirks ON" } else { "upstream quirks off" };
    let _ = writeln!(
        s,
        "{}: {} frames at {:.2} fps ({:.1} s); beats: {}",
        path.display(),
        m.frames,
        m.fps,
        m.clip_s,
        m.beats_source
    );
    let _ = writeln!(
        s,
        "  BAS motion->music (FACT)     {:.4}   sigma {:.3} s, {} motion beats, {} beats to meet",
        m.bas_motion_to_music, m.bas_sigma_s, m.motion_beats_fact, m.music_beats
    );
    let _ = writeln!(
        s,
        "  BAS music->motion (Bailando) {:.4}   sigma {:.3} s, {} motion beats",
        m.bas_music_to_motion, m.bas_sigma_s, m.motion_beats_bailando
    );
    let _ = writeln!(
        s,
        "  PFC (EDGE, x10000)           {:.4}   at {} fps, {} clips of {} s",
        m.pfc, m.pfc_fps, m.pfc_clips, m.pfc_clip_s
    );
    let _ = writeln!(
        s,
        "  foot skating ratio           {:.4}   {} of {} contact frames slide (ankle <= {} m, toe <= {} m over ground {:.3} m; slide > {} m/s)",
        m.foot_skating_ratio,
        m.skating.sliding_frames,
        m.skating.contact_frames,
        m.skating_settings.ankle_height_m,
        m.skating_settings.toe_height_m,
        m.skating.ground_m,
        m.skating_settings.slide_speed_m_s
    );
    let norm = |v: &[f32]| v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    let _ = writeln!(
        s,
        "  kinetic features             {} values, |k| {:.3}; geometric {} values, mean {:.3} ({} clips of {} s, {quirks})",
        m.kinetic.len(),
        norm(&m.kinetic),
        m.geometric.len(),
        m.geometric.iter().map(|&x| x as f64).sum::<f64>() / m.geometric.len().max(1) as f64,
        m.feature_clips,
        m.feature_clip_s
    );
    if let Some(d) = &m.distributions {
        if let Some(k) = &d.kinetic {
            let _ = writeln!(
                s,
                "  FID_k {:.3}  Div_k {:.3} (reference {:.3})   vs {}",
                k.fid, k.div, k.div_reference, d.reference
            );
        }
        if let Some(g) = &d.geometric {
            let _ = writeln!(s, "  FID_g {:.3}  Div_g {:.3} (reference {:.3})", g.fid, g.div, g.div_reference);
        }
        if let Some(e) = &d.equal {
            let line = |s: &mut String, name: &str, x: &Option<crate::metrics::fid::EqualCountScores>| {
                if let Some(x) = x {
                    let _ = writeln!(
                        s,
                        "    {name:<18} FID {}  KID {}  Div {}   ({} of {} clips, {} draws)",
                        x.fid.show(2),
                        x.kid.show(3),
                        x.div.show(2),
                        x.clips,
                        x.group_clips,
                        x.subsamples
                    );
                }
            };
            let _ = writeln!(
                s,
                "  at equal counts ({} clips, mean [95 % range of the draws]; FID grows as counts shrink, KID does not):",
                e.clips
            );
            line(&mut s, "kinetic, dance", &e.kinetic);
            line(&mut s, "kinetic, database", &e.database_kinetic);
            line(&mut s, "geometric, dance", &e.geometric);
            line(&mut s, "geometric, database", &e.database_geometric);
        }
    }
    s
}
