//! The headless renderer on CPU (lavapipe here and in CI): a known pose against a stored
//! reference, the dancer framed on every frame of a whole take, the floor visible, and the
//! outputs (MP4 with audio in sync, GIF, PNG frames, the candidate grid) checked from outside.

mod common;

use std::path::Path;
use std::process::Command;

use choreo::render::{self, Clip, RenderSettings};

fn take_clip(frames: std::ops::Range<usize>) -> Clip<'static> {
    let db = common::sample_db();
    let t = &db.takes[0];
    let actor = render::take_actor(db, 0, frames.clone(), None);
    Clip {
        actors: vec![actor],
        start_s: 0.0,
        duration_s: frames.len() as f64 * t.frame_time_s,
        bars_s: vec![],
        beats_s: vec![],
        title: None,
    }
}

fn small() -> RenderSettings {
    RenderSettings { width: 320, height: 180, fps: 30.0, overlay: false, ..Default::default() }
}

fn luminance(px: &[u8]) -> f64 {
    0.299 * px[0] as f64 + 0.587 * px[1] as f64 + 0.114 * px[2] as f64
}

/// The content hash of `tests/fixtures/render_reference.png` as reviewed.
const REFERENCE_HASH: &str = "4ecf7d73e3c9d90174af59d71cff295df62642b3680589b392c58777ae06e85b";

fn reference_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/render_reference.png")
}

/// Rewrites the reference image, only when asked (`-- --ignored`); then update
/// [`REFERENCE_HASH`] with the hash it prints, in the same commit, after looking at the image.
#[test]
#[ignore = "writes the reference image; run on purpose"]
fn write_the_render_reference() {
    let s = small();
    let (img, adapter) = render::render_still(&take_clip(300..301), 0, &s).expect("render");
    let bytes = render::video::encode_png(&img, s.width, s.height).unwrap();
    std::fs::write(reference_path(), &bytes).unwrap();
    println!("wrote {} on {adapter}: hash {}", reference_path().display(), choreo::util::content_hash(&bytes));
}

#[test]
fn a_known_pose_matches_the_stored_reference() {
    let clip = take_clip(300..301);
    let s = small();
    let (img, adapter) = render::render_still(&clip, 0, &s).expect("render");
    let reference = reference_path();
    // The reference is what it was when reviewed: rewriting it (`cargo test --test render_real
    // -- --ignored`) changes this hash, which a reviewer then sees change in this file.
    let stored = choreo::util::content_hash(&std::fs::read(&reference).expect("reference image"));
    assert_eq!(stored, REFERENCE_HASH, "{} is not the reviewed reference", reference.display());
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&reference).expect("reference image")));
    let mut reader = decoder.read_info().unwrap();
    let mut want = vec![0u8; reader.output_buffer_size()];
    let info = reader.next_frame(&mut want).unwrap();
    assert_eq!((info.width, info.height), (s.width, s.height));
    // Tolerances, not bytes: adapters round and rasterize slightly differently.
    let diffs: Vec<u32> = img
        .iter()
        .zip(&want)
        .enumerate()
        .filter(|(i, _)| i % 4 != 3)
        .map(|(_, (a, b))| (*a as i32 - *b as i32).unsigned_abs())
        .collect();
    let mean = diffs.iter().sum::<u32>() as f64 / diffs.len() as f64;
    let mut sorted = diffs.clone();
    sorted.sort_unstable();
    let p99 = sorted[sorted.len() * 99 / 100];
    println!("rendered on {adapter}: mean channel difference {mean:.2}, 99th percentile {p99}");
    assert!(mean < 2.0 && p99 < 48, "the frame differs from the reference: mean {mean:.2}, p99 {p99}");
}

#[test]
fn the_dancer_stays_in_frame_on_every_frame_of_a_whole_take() {
    let db = common::sample_db();
    for take in [0usize, 3] {
        let frames = db.takes[take].frames;
        let actor = render::take_actor(db, take, 0..frames, None);
        let ft = db.takes[take].frame_time_s;
        for (w, h) in [(640u32, 360u32), (360, 640)] {
            for camera in [render::CameraMode::Follow, render::CameraMode::Fixed] {
                let out_frames = (frames as f64 * ft * 30.0).round() as usize;
                let prepared = render::scene::prepare(std::slice::from_ref(&actor), 30.0, out_frames);
                let path = render::scene::camera_path(&prepared, w as f32 / h as f32, camera);
                let a = &prepared[0];
                let mut min_height = f32::INFINITY;
                for f in 0..out_frames {
                    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                    for j in (0..a.points).filter(|&j| !a.hidden[j]) {
                        let p = a.positions[f * a.points + j];
                        let (x, y) = render::scene::project(&path, f, p, [0, 0, w, h]).expect("in front of the camera");
                        assert!(
                            x >= 0.0 && x <= w as f32 && y >= 0.0 && y <= h as f32,
                            "take {take} {w}x{h} {camera:?}: point {j} at ({x:.0}, {y:.0}) leaves the frame at frame {f}"
                        );
                        lo = lo.min(y);
                        hi = hi.max(y);
                    }
                    min_height = min_height.min((hi - lo) / h as f32);
                }
                // Large, too: in follow mode the dancer spans a good part of the frame height.
                if camera == render::CameraMode::Follow && h < w {
                    assert!(
                        min_height > 0.35,
                        "take {take}: the dancer is small ({:.0}% of the height)",
                        100.0 * min_height
                    );
                }
            }
        }
    }
}

#[test]
fn the_floor_is_visible_below_the_dancer() {
    let clip = take_clip(100..101);
    let s = small();
    let (img, _) = render::render_still(&clip, 0, &s).expect("render");
    let (w, h) = (s.width as usize, s.height as usize);
    // Bottom tenth of the image: floor tones with grid lines (light, but not flat).
    let rows: Vec<f64> = (h * 9 / 10..h)
        .flat_map(|y| (0..w).map(move |x| (y, x)))
        .map(|(y, x)| luminance(&img[(y * w + x) * 4..]))
        .collect();
    let mean = rows.iter().sum::<f64>() / rows.len() as f64;
    let sd = (rows.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / rows.len() as f64).sqrt();
    println!("floor rows: mean luminance {mean:.1}, sd {sd:.1}");
    assert!(mean > 120.0 && mean < 240.0, "the floor is not where it should be (mean {mean:.1})");
    assert!(sd > 4.0, "no grid visible on the floor (sd {sd:.1})");
    // And the dancer is there: a blue-ish figure in the middle third.
    let blue = (0..h)
        .flat_map(|y| (w / 3..2 * w / 3).map(move |x| (y, x)))
        .filter(|&(y, x)| {
            let p = &img[(y * w + x) * 4..];
            p[2] as i32 > p[0] as i32 + 40
        })
        .count();
    assert!(blue > 200, "no dancer pixels found ({blue})");
}

fn ffprobe(path: &Path, args: &[&str]) -> String {
    let out =
        Command::new("ffprobe").args(["-v", "error"]).args(args).arg(path).output().expect("ffprobe (install ffmpeg)");
    assert!(out.status.success(), "ffprobe failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

#[test]
fn the_mp4_is_in_sync_with_its_music() {
    mp4_in_sync_with(common::vibe_ace());
}

/// ffmpeg 5.1's demuxer rejects this track's Ogg header; the video still gets its music
/// (decoded by symphonia), cut at the same place and in sync.
#[test]
fn music_that_ffmpeg_cannot_read_still_reaches_the_video() {
    mp4_in_sync_with(common::caribbean());
}

fn mp4_in_sync_with(music_path: std::path::PathBuf) {
    let db = common::sample_db();
    let music = common::analysis(&music_path);
    // Two bars of a dance starting at bar 3 of the song (not at 0: the audio must be cut there).
    let seg = 5;
    let placements: Vec<_> = (3..5)
        .map(|b| choreo::synthesis::assemble::Placement {
            segment: seg + b,
            bar_beats_s: music.bars[b].beats_s.clone(),
            mirrored: false,
        })
        .collect();
    let dance = choreo::synthesis::assemble::assemble(db, &placements, 60.0, 0.2).unwrap();
    let clip = render::dance_clip(&dance, &music, Some("sync test".into()));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("clip.mp4");
    let s = RenderSettings { fps: 25.0, ..small() };
    let report = render::render_clip(&clip, Some(&music_path), &out, &s).expect("render");
    let length = dance.frames as f64 * dance.frame_time_s;
    assert_eq!(report.frames, (length * 25.0).round() as usize);
    let v = ffprobe(
        &out,
        &[
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=codec_name,pix_fmt,r_frame_rate,nb_frames,duration",
            "-of",
            "default=nw=1",
        ],
    );
    let a = ffprobe(
        &out,
        &["-select_streams", "a:0", "-show_entries", "stream=codec_name,duration", "-of", "default=nw=1"],
    );
    println!("video: {v}\naudio: {a}");
    let field = |s: &str, k: &str| {
        s.lines().find_map(|l| l.strip_prefix(&format!("{k}="))).unwrap_or_else(|| panic!("no {k} in {s}")).to_string()
    };
    assert_eq!(field(&v, "codec_name"), "h264");
    assert_eq!(field(&v, "pix_fmt"), "yuv420p");
    assert_eq!(field(&v, "r_frame_rate"), "25/1");
    assert_eq!(field(&v, "nb_frames").parse::<usize>().unwrap(), report.frames);
    let vd: f64 = field(&v, "duration").parse().unwrap();
    assert!((vd - length).abs() <= 1.0 / 25.0 + 1e-6, "video {vd} s vs dance {length} s");
    assert_eq!(field(&a, "codec_name"), "aac");
    let ad: f64 = field(&a, "duration").parse().unwrap();
    assert!((ad - vd).abs() <= 1.0 / 25.0 + 0.03, "audio {ad} s vs video {vd} s");
}

/// The video of a real render carries its colour tags and decodes back to the rendered frame,
/// up to H.264 and chroma subsampling (thin limbs lose some saturation at their edges).
#[test]
fn the_mp4_keeps_the_rendered_colours() {
    let clip = take_clip(300..330);
    let s = small();
    let (want, _) = render::render_still(&clip, 0, &s).expect("render");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("colours.mp4");
    render::render_clip(&clip, None, &out, &s).expect("mp4");
    let v = ffprobe(
        &out,
        &[
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=color_space,color_primaries,color_transfer,color_range",
            "-of",
            "default=nw=1",
        ],
    );
    for tag in ["color_space=bt709", "color_primaries=bt709", "color_transfer=bt709", "color_range=tv"] {
        assert!(v.lines().any(|l| l == tag), "{tag} missing in {v}");
    }
    let decoded = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&out)
        .args([
            "-frames:v",
            "1",
            "-vf",
            "scale=in_color_matrix=bt709:in_range=tv:out_range=pc",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-",
        ])
        .output()
        .expect("ffmpeg");
    assert!(decoded.status.success(), "{}", String::from_utf8_lossy(&decoded.stderr));
    let got = decoded.stdout;
    assert_eq!(got.len(), (s.width * s.height * 3) as usize);
    let mut sum = [0f64; 3];
    let mut abs = 0f64;
    for (g, w) in got.chunks(3).zip(want.chunks(4)) {
        for k in 0..3 {
            let d = g[k] as f64 - w[k] as f64;
            sum[k] += d;
            abs += d.abs();
        }
    }
    let n = (s.width * s.height) as f64;
    let bias = sum.map(|v| v / n);
    let mean_abs = abs / (3.0 * n);
    println!("decoded vs rendered: mean |difference| {mean_abs:.2}, bias per channel {bias:.2?}");
    assert!(bias.iter().all(|b| b.abs() < 1.5), "a colour shift: bias {bias:?}");
    assert!(mean_abs < 3.0, "mean difference {mean_abs:.2}");
}

/// Flat, saturated colour patches through the MP4 sink come back within a few levels when the
/// decoder converts by the stream's own tags: converting with one matrix and tagging another
/// (or tagging none, which decoders read as BT.601 at this size) moves them by about 20 levels.
#[test]
fn flat_colours_survive_the_mp4_sink_by_its_own_tags() {
    use choreo::render::video::{FfmpegSink, FrameSink};
    let (w, h) = (128usize, 64usize);
    let patches: [[u8; 3]; 8] = [
        [230, 40, 40],
        [40, 200, 60],
        [40, 60, 230],
        [240, 200, 40],
        [60, 110, 220],
        [200, 60, 200],
        [128, 128, 128],
        [20, 20, 20],
    ];
    // 8 patches of 32 x 32 in 2 rows of 4; alpha 255 (a finished frame).
    let patch_of = |x: usize, y: usize| (y / 32) * 4 + x / 32;
    let frame: Vec<u8> = (0..h)
        .flat_map(|y| {
            (0..w).flat_map(move |x| {
                let [r, g, b] = patches[patch_of(x, y)];
                [r, g, b, 255]
            })
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("patches.mp4");
    let s = RenderSettings { width: w as u32, height: h as u32, ..small() };
    let mut sink: Box<dyn FrameSink> =
        Box::new(FfmpegSink::start(&out, w as u32, h as u32, 30.0, 10, None, &s).expect("ffmpeg"));
    for _ in 0..10 {
        sink.push(&frame).unwrap();
    }
    sink.finish().unwrap();
    // No colour options: ffmpeg converts by the tags in the stream.
    let decoded = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&out)
        .args(["-frames:v", "1", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .expect("ffmpeg");
    assert!(decoded.status.success(), "{}", String::from_utf8_lossy(&decoded.stderr));
    assert_eq!(decoded.stdout.len(), w * h * 3);
    for (i, want) in patches.iter().enumerate() {
        // The patch's centre, away from chroma bleeding at its borders.
        let (cx, cy) = ((i % 4) * 32 + 16, (i / 4) * 32 + 16);
        let p = &decoded.stdout[(cy * w + cx) * 3..(cy * w + cx) * 3 + 3];
        let worst = (0..3).map(|k| (p[k] as i32 - want[k] as i32).abs()).max().unwrap();
        assert!(worst <= 4, "patch {i}: rendered {want:?}, decoded {p:?}");
    }
}

#[test]
fn gif_and_png_outputs() {
    let clip = take_clip(0..60);
    let s = RenderSettings { fps: 15.0, ..small() };
    let dir = tempfile::tempdir().unwrap();
    let gif_path = dir.path().join("take.gif");
    let r = render::render_clip(&clip, None, &gif_path, &s).unwrap();
    assert_eq!(r.frames, 15);
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts.read_info(std::fs::File::open(&gif_path).unwrap()).unwrap();
    let mut n = 0;
    let mut cs = 0u32;
    while let Some(f) = d.read_next_frame().unwrap() {
        n += 1;
        cs += f.delay as u32;
    }
    assert_eq!(n, 15);
    assert_eq!(cs, 100, "15 frames at 15 fps last one second");
    let png_dir = dir.path().join("frames");
    let r = render::render_clip(&clip, None, &png_dir, &s).unwrap();
    let files = std::fs::read_dir(&png_dir)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "png"))
        .count();
    assert_eq!(files, r.frames);
}

/// One PNG frame of a 2 x 3 grid of the six clips, with these labels and title (overlay on).
fn grid_frame(
    clips: &[choreo::synthesis::Dance],
    music: &choreo::music::MusicAnalysis,
    labels: &[String],
    title: Option<&str>,
    s: &RenderSettings,
) -> Vec<u8> {
    let cells: Vec<(Clip, String)> = clips
        .iter()
        .zip(labels)
        .map(|(d, l)| (render::dance_clip(d, music, title.map(String::from)), l.clone()))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    render::render_grid(&cells, None, dir.path(), s).unwrap();
    let f = std::fs::File::open(dir.path().join("frame_00002.png")).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(f)).read_info().unwrap();
    let mut img = vec![0u8; reader.output_buffer_size()];
    reader.next_frame(&mut img).unwrap();
    img
}

/// The pixels where two frames differ.
fn changed(a: &[u8], b: &[u8]) -> Vec<bool> {
    a.chunks(4).zip(b.chunks(4)).map(|(p, q)| p[..3] != q[..3]).collect()
}

/// Every cell of the candidate grid carries its own label, inside the cell, and the music
/// label (the title) overlaps none of them (it did overlap candidate 6's).
#[test]
fn the_grid_labels_each_cell_and_the_title_covers_none() {
    let db = common::sample_db();
    let music = common::analysis(&common::vibe_ace());
    let bar = &music.bars[6];
    let dances: Vec<_> = (0..6)
        .map(|i| {
            choreo::synthesis::assemble::assemble(
                db,
                &[choreo::synthesis::assemble::Placement {
                    segment: 3 + 11 * i,
                    bar_beats_s: bar.beats_s.clone(),
                    mirrored: false,
                }],
                60.0,
                0.0,
            )
            .unwrap()
        })
        .collect();
    let (w, h) = (480usize, 270usize);
    let s = RenderSettings { width: w as u32, height: h as u32, fps: 4.0, overlay: true, ..small() };
    let blank = vec![String::new(); 6];
    let labels: Vec<String> = (1..=6).map(|i| format!("{i} | seg {} | 60_0{i}_scaled follow", 3 + 11 * i)).collect();
    let title = "bar 7 of Kevin_MacLeod_-_Vibe_Ace.hq.ogg";
    let base = grid_frame(&dances, &music, &blank, None, &s);
    let with_labels = changed(&base, &grid_frame(&dances, &music, &labels, None, &s));
    let with_title = changed(&base, &grid_frame(&dances, &music, &blank, Some(title), &s));
    let (cw, ch) = (w / 3, h / 2);
    for cell in 0..6 {
        let (x0, y0) = (cell % 3 * cw, cell / 3 * ch);
        let inside =
            (y0..y0 + ch).flat_map(|y| (x0..x0 + cw).map(move |x| y * w + x)).filter(|&i| with_labels[i]).count();
        assert!(inside > 100, "cell {} shows no label ({inside} pixels)", cell + 1);
    }
    assert!(with_title.iter().filter(|&&c| c).count() > 100, "the title is not drawn");
    let both = with_labels.iter().zip(&with_title).filter(|(a, b)| **a && **b).count();
    assert_eq!(both, 0, "the title covers {both} pixels of the cell labels");
}

#[test]
fn the_candidate_grid_shows_a_dancer_in_each_cell() {
    let db = common::sample_db();
    let music_path = common::vibe_ace();
    let music = common::analysis(&music_path);
    let bar = &music.bars[6];
    let dances: Vec<_> = (0..6)
        .map(|i| {
            choreo::synthesis::assemble::assemble(
                db,
                &[choreo::synthesis::assemble::Placement {
                    segment: 3 + 11 * i,
                    bar_beats_s: bar.beats_s.clone(),
                    mirrored: false,
                }],
                60.0,
                0.0,
            )
            .unwrap()
        })
        .collect();
    let clips: Vec<(Clip, String)> = dances
        .iter()
        .enumerate()
        .map(|(i, d)| (render::dance_clip(d, &music, None), format!("candidate {}", i + 1)))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grid.mp4");
    let s = RenderSettings { width: 480, height: 270, ..small() };
    let r = render::render_grid(&clips, Some(&music_path), &out, &s).unwrap();
    assert_eq!(r.frames, ((bar.end_s - bar.start_s) * 30.0).round() as usize);
    let v = ffprobe(&out, &["-select_streams", "v:0", "-show_entries", "stream=width,height", "-of", "csv=p=0"]);
    assert_eq!(v, "480,270");
    // Each cell shows a dancer: render one frame of the grid to PNG and look for figure pixels.
    let frames_dir = dir.path().join("grid_frames");
    render::render_grid(&clips, None, &frames_dir, &s).unwrap();
    let f = std::fs::File::open(frames_dir.join("frame_00010.png")).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(f)).read_info().unwrap();
    let mut img = vec![0u8; reader.output_buffer_size()];
    reader.next_frame(&mut img).unwrap();
    for cell in 0..6u32 {
        let (cx, cy) = (cell % 3 * 160, cell / 3 * 135);
        let blue = (cy..cy + 135)
            .flat_map(|y| (cx..cx + 160).map(move |x| (y, x)))
            .filter(|&(y, x)| {
                let p = &img[((y * 480 + x) * 4) as usize..];
                p[2] as i32 > p[0] as i32 + 40
            })
            .count();
        assert!(blue > 50, "cell {cell} shows no dancer ({blue} pixels)");
    }
}

/// The renderer draws a take (and every dance assembled from it) by its database's figure: the
/// manifest's joint map picks the feet and the build's `zero_weight_joints` the hidden joints,
/// not the built-in defaults.
#[test]
fn takes_and_dances_are_drawn_by_the_databases_joint_map_and_hidden_joints() {
    let mut db = common::sample_db().clone();
    let skel = db.skeletons[db.takes[0].skeleton].clone();
    let index =
        |name: &str| skel.joints.iter().position(|j| j.name == name).unwrap_or_else(|| panic!("no joint {name}"));
    let default_feet = render::take_actor(&db, 0, 0..2, None).feet;
    assert!(default_feet.contains(&index("lFoot")) && !default_feet.contains(&index("lShin")), "{default_feet:?}");
    let mut map = db.joint_map.clone().unwrap_or_default();
    map.l_ankle = vec!["lShin".into()];
    map.r_ankle = vec!["rShin".into()];
    db.motion.joint_map = Some(map);
    db.motion.hidden_joints = vec!["*Shldr".into()];
    let a = render::take_actor(&db, 0, 0..2, None);
    assert!(
        a.feet.contains(&index("lShin")) && a.feet.contains(&index("rShin")),
        "the manifest's ankles are the feet: {:?}",
        a.feet
    );
    assert!(
        a.hidden[index("lShldr")] && a.hidden[index("rShldr")] && !a.hidden[index("lHand")],
        "the database's hidden joints"
    );
    // A dance carries the figure of the database it was assembled from.
    let music = common::analysis(&common::vibe_ace());
    let dance = choreo::synthesis::assemble::assemble(
        &db,
        &[choreo::synthesis::assemble::Placement {
            segment: 3,
            bar_beats_s: music.bars[2].beats_s.clone(),
            mirrored: false,
        }],
        30.0,
        0.0,
    )
    .unwrap();
    let d = render::dance_actor(&dance, None);
    assert_eq!((d.feet, d.hidden), (a.feet, a.hidden));
}

/// The states of this process's ffmpeg children (`/proc/PID/stat`: R, S, T for stopped, ...).
fn ffmpeg_children_states() -> Vec<char> {
    let me = std::process::id().to_string();
    let mut states = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
        // pid (comm) state ppid ...
        let Some((head, rest)) = stat.rsplit_once(") ") else { continue };
        let mut fields = rest.split_whitespace();
        let (state, ppid) = (fields.next().and_then(|s| s.chars().next()), fields.next());
        if head.ends_with("(ffmpeg") && ppid == Some(me.as_str()) {
            states.extend(state);
        }
    }
    states
}

#[test]
#[cfg(target_os = "linux")]
fn a_render_gives_way_while_told_and_then_finishes_whole() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, Mutex};
    let clip = take_clip(300..390);
    let s = small();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gives-way.mp4");
    let busy = Arc::new(AtomicBool::new(false));
    let flag = busy.clone();
    let give_way = render::GiveWay {
        busy: Arc::new(move || flag.load(Ordering::SeqCst)),
        max_wait: std::time::Duration::from_secs(30),
    };
    // At the 20th frame the render is told to give way for 400 ms: a thread looks at ffmpeg
    // meanwhile, then lets the render go on.
    let drawn = Mutex::new(Vec::<(f64, std::time::Instant)>::new());
    let seen = Arc::new(Mutex::new(Vec::new()));
    let (to_watch, watch) = std::sync::mpsc::channel::<()>();
    let watcher = {
        let (busy, seen) = (busy.clone(), seen.clone());
        std::thread::spawn(move || {
            if watch.recv().is_ok() {
                std::thread::sleep(std::time::Duration::from_millis(250));
                *seen.lock().unwrap() = ffmpeg_children_states();
                std::thread::sleep(std::time::Duration::from_millis(150));
                busy.store(false, Ordering::SeqCst);
            }
        })
    };
    let progress = |p: f64| {
        let mut d = drawn.lock().unwrap();
        d.push((p, std::time::Instant::now()));
        if d.len() == 20 {
            busy.store(true, Ordering::SeqCst);
            to_watch.send(()).unwrap();
        }
    };
    let report = render::render_clip_with_progress(&clip, None, &out, &s, &progress, Some(give_way)).expect("mp4");
    watcher.join().unwrap();
    let d = drawn.lock().unwrap();
    assert_eq!(d.len(), report.frames);
    // No frame was drawn while the render was told to give way.
    let gap = d[20].1.duration_since(d[19].1);
    assert!(gap >= std::time::Duration::from_millis(350), "the render went on while told to give way: {gap:?}");
    // Its encoder was stopped meanwhile (SIGSTOP), and the video is whole.
    let seen = seen.lock().unwrap();
    assert!(seen.contains(&'T'), "no stopped ffmpeg while the render gave way: states {seen:?}");
    let frames = ffprobe(
        &out,
        &["-count_frames", "-select_streams", "v:0", "-show_entries", "stream=nb_read_frames", "-of", "csv=p=0"],
    );
    assert_eq!(frames, report.frames.to_string());
}
