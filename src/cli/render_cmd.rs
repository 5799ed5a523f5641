//! `choreo render` and `choreo render-candidates`.

use crate::util::toml_file::InvalidSetting;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;

use super::{GlobalArgs, load_config};
use crate::motion::bvh;
use crate::render::{self, Clip, RenderSettings};

/// Size and rate options shared by both render commands.
#[derive(Debug, Args)]
pub struct VideoArgs {
    /// Frame size, e.g. 1280x720 (default: the config's render size).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Frames per second (default: the config's render fps).
    #[arg(long, value_name = "N")]
    pub fps: Option<f64>,
    /// Camera: follow (default) or fixed.
    #[arg(long, value_name = "MODE")]
    pub camera: Option<String>,
    /// Leave out the bar/beat counter and labels.
    #[arg(long)]
    pub no_overlay: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32), InvalidSetting> {
    let (w, h) =
        s.split_once(['x', 'X']).ok_or_else(|| InvalidSetting(format!("`{s}`: expected WxH, e.g. 640x360")))?;
    Ok((
        w.trim().parse().map_err(|_| InvalidSetting(format!("`{w}` is not a width")))?,
        h.trim().parse().map_err(|_| InvalidSetting(format!("`{h}` is not a height")))?,
    ))
}

impl VideoArgs {
    fn apply(&self, mut s: RenderSettings) -> Result<RenderSettings> {
        if let Some((w, h)) = self.size {
            s.width = w;
            s.height = h;
        }
        if let Some(f) = self.fps {
            s.fps = f;
        }
        if let Some(c) = &self.camera {
            s.camera = match c.as_str() {
                "follow" => render::CameraMode::Follow,
                "fixed" => render::CameraMode::Fixed,
                other => bail!("unknown camera mode {other:?}: use follow or fixed"),
            };
        }
        if self.no_overlay {
            s.overlay = false;
        }
        s.validate().map_err(anyhow::Error::msg)?;
        Ok(s)
    }
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The dance (BVH), e.g. from `choreo synth --out-bvh`.
    pub bvh: PathBuf,
    /// A second dancer (the partner, e.g. `couple.follow.bvh` beside `couple.lead.bvh`), drawn
    /// in another colour in the same world, at the first dancer's scale (so that the pair
    /// keeps its distances).
    #[arg(long, value_name = "BVH")]
    pub partner: Option<PathBuf>,
    /// The music to play under the dance.
    #[arg(long, value_name = "FILE")]
    pub music: Option<PathBuf>,
    /// Output: FILE.mp4, FILE.gif, or a folder for PNG frames.
    #[arg(long, value_name = "OUT")]
    pub out: PathBuf,
    /// Where in the music the dance starts, seconds (`start_s` of `choreo synth --json`).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub start: f64,
    /// Override the BVH's frame time, seconds (the CMU salsa files need 0.0166667).
    #[arg(long, value_name = "S")]
    pub frame_time: Option<f64>,
    /// Drop this many frames at the start of the BVH.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub trim: usize,
    /// Render only this many seconds (default: the whole dance).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Scale the skeleton to this height in metres (default 1.70; 0 keeps file units).
    #[arg(long, value_name = "M", default_value_t = 1.70)]
    pub height_m: f64,
    #[command(flatten)]
    pub video: VideoArgs,
}

/// A BVH file as an actor, scaled to `height_m` (or by `scale`, where given: a partner drawn at
/// its leader's scale); returns the scale used too.
fn load_actor(
    path: &Path,
    frame_time: Option<f64>,
    trim: usize,
    height_m: f64,
    scale: Option<f64>,
    figure: &crate::motion::Figure,
    label: Option<String>,
) -> Result<(render::Actor<'static>, f64)> {
    let b = bvh::read_bvh(path)?;
    if trim >= b.frames {
        bail!("{}: trimming {trim} frames leaves none of its {}", path.display(), b.frames);
    }
    if !(height_m.is_finite() && height_m >= 0.0) {
        bail!("--height-m must be a finite number of metres >= 0 (0 keeps the file's units), got {height_m}");
    }
    let up = crate::motion::skeleton::UpAxis::Y;
    let scale = if let Some(s) = scale {
        s
    } else if height_m > 0.0 {
        let h = b.skeleton.rest_height(up);
        if h > 0.0 { height_m / h } else { 1.0 }
    } else {
        1.0
    };
    let nc = b.skeleton.num_channels;
    let frames = b.frames - trim;
    let ft = frame_time.unwrap_or(b.frame_time_s);
    crate::motion::check_frame_time(
        path,
        ft,
        if frame_time.is_some() { "from --frame-time" } else { "from the file" },
    )?;
    Ok((render::channels_actor(&b.skeleton, &b.channels[trim * nc..], frames, ft, scale, up, figure, label), scale))
}

pub fn run_render(args: RenderArgs, global: &GlobalArgs) -> Result<()> {
    let config = load_config(global)?;
    let settings = args.video.apply(config.render.clone())?;
    // A lone BVH has no database: it is drawn by the config's joint map and hidden joints.
    let figure = crate::motion::Figure {
        joint_map: config.metrics.joint_map.clone(),
        hidden_joints: config.motion.intensity.zero_weight_joints.clone(),
    };
    let (first, scale) = load_actor(&args.bvh, args.frame_time, args.trim, args.height_m, None, &figure, None)?;
    let mut actors = vec![first];
    if let Some(p) = &args.partner {
        actors.push(load_actor(p, args.frame_time, args.trim, args.height_m, Some(scale), &figure, None)?.0);
    }
    let mut duration_s =
        actors.iter().map(|a| (a.positions.len() / a.joints) as f64 * a.frame_time_s).fold(f64::INFINITY, f64::min);
    if let Some(d) = args.duration {
        if !(d > 0.0) {
            bail!("--duration must be positive");
        }
        duration_s = duration_s.min(d);
    }
    let (bars_s, beats_s) = match &args.music {
        Some(m) => {
            let a = crate::music::cache::analyze_cached(m, &config.music, Some(&config.paths.cache_dir))
                .with_context(|| format!("analysing {}", m.display()))?;
            (a.bars.iter().map(|b| b.start_s).collect(), a.beats_s.clone())
        }
        None => (vec![], vec![]),
    };
    let title = args.bvh.file_name().map(|n| n.to_string_lossy().into_owned());
    let clip = Clip { actors, start_s: args.start, duration_s, bars_s, beats_s, title };
    let report = render::render_clip(&clip, args.music.as_deref(), &args.out, &settings)?;
    println!(
        "rendered {} frames ({}x{} at {} fps) on {} in {:.2} s: {}",
        report.frames,
        report.width,
        report.height,
        report.fps,
        report.adapter,
        report.wall_s,
        report.path.display()
    );
    Ok(())
}

#[derive(Debug, Args)]
pub struct CandidatesArgs {
    /// The motion database.
    #[arg(long, value_name = "DB")]
    pub db: PathBuf,
    /// The music track.
    #[arg(long, value_name = "FILE")]
    pub music: PathBuf,
    /// The music part (bar, 0-based) the candidates are shown on.
    #[arg(long, value_name = "K")]
    pub part: usize,
    /// The candidates (up to 6 segment ids, comma-separated).
    #[arg(long, value_name = "IDS", value_delimiter = ',', conflicts_with = "policy")]
    pub segments: Vec<usize>,
    /// Or: run a search session with this built-in user and show a round's candidates.
    #[arg(long, value_name = "NAME")]
    pub policy: Option<String>,
    /// The round to show (0-based) when searching.
    #[arg(long, value_name = "R", default_value_t = 0)]
    pub round: usize,
    /// Seed of the search session.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// Output: FILE.mp4, FILE.gif, or a folder for PNG frames.
    #[arg(long, value_name = "OUT")]
    pub out: PathBuf,
    #[command(flatten)]
    pub video: VideoArgs,
}

pub fn run_candidates(args: CandidatesArgs, global: &GlobalArgs) -> Result<()> {
    let config = load_config(global)?;
    let mut settings = args.video.apply(config.render.clone())?;
    if args.video.size.is_none() {
        settings.width = 1280;
        settings.height = 720;
    }
    let db = crate::features::read_database(&args.db)?;
    let music = crate::music::cache::analyze_cached(&args.music, &config.music, Some(&config.paths.cache_dir))?;
    let bars = music.bars.len();
    if args.part >= bars {
        bail!("part {} does not exist: {} has {bars} bars (0-based)", args.part, args.music.display());
    }
    let segments: Vec<usize> = match &args.policy {
        Some(name) => {
            let policy = crate::search::UserSpec::builtin(name).with_context(|| format!("unknown policy {name:?}"))?;
            let mut s = config.search.clone();
            s.rounds = args.round + 1;
            let rms: Vec<f64> = music.bars.iter().map(|b| b.rms_mean).collect();
            let pct = crate::features::percentiles(&rms)[args.part];
            let allowed = crate::synthesis::allowed_segments(&db, &Default::default(), config.synthesis.role)?;
            let rounds = crate::session::simulate::run_session(&db, &s, pct, &policy, args.seed, Some(&allowed))?;
            rounds
                .get(args.round)
                .map(|r| r.candidates.clone())
                .with_context(|| format!("the session ended before round {}", args.round))?
        }
        None => args.segments.clone(),
    };
    if segments.is_empty() || segments.len() > 6 {
        bail!("give 1 to 6 candidates (--segments a,b,c or --policy NAME), got {}", segments.len());
    }
    let bar = &music.bars[args.part];
    // With `role = "couple"` each cell draws both partners of the couple segment.
    let couple = config.synthesis.role == crate::synthesis::role::RoleSetting::Couple;
    let partners = if couple { db.couple_partners() } else { Vec::new() };
    let mut dances = Vec::new();
    for &s in &segments {
        if s >= db.segments.len() {
            bail!("segment {s} does not exist: the database has {}", db.segments.len());
        }
        let placement =
            [crate::synthesis::assemble::Placement { segment: s, bar_beats_s: bar.beats_s.clone(), mirrored: false }];
        let fps = config.synthesis.output_fps;
        dances.push(if couple {
            let (a, b) = crate::synthesis::assemble::assemble_couple(&db, &placement, &partners, fps, 0.0, None)?;
            vec![a, b]
        } else {
            vec![crate::synthesis::assemble::assemble(&db, &placement, fps, 0.0)?]
        });
    }
    let clips: Vec<(Clip, String)> = dances
        .iter()
        .zip(&segments)
        .enumerate()
        .map(|(i, (d, &s))| {
            let take = db.segment_take(s);
            let label = format!(
                "{} | seg {s} | {} {}",
                i + 1,
                take.name().trim_end_matches(".gz").trim_end_matches(".bvh"),
                if couple { "couple" } else { take.role().unwrap_or("") }
            );
            (
                render::dancers_clip(
                    &d.iter().collect::<Vec<_>>(),
                    &music,
                    Some(format!(
                        "bar {} of {}",
                        args.part + 1,
                        args.music.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
                    )),
                ),
                label,
            )
        })
        .collect();
    let report = render::render_grid(&clips, Some(&args.music), &args.out, &settings)?;
    println!(
        "rendered {} candidates, {} frames ({}x{} at {} fps) on {} in {:.2} s: {}",
        segments.len(),
        report.frames,
        report.width,
        report.height,
        report.fps,
        report.adapter,
        report.wall_s,
        report.path.display()
    );
    Ok(())
}
