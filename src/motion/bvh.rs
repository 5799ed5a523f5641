//! BVH import and export: the only place that knows the file format.
//!
//! Reading goes through the `bvh_anim` crate, behind a validating pre-scan of our own: bvh_anim
//! panics on several malformed inputs (a byte-order mark, a stray brace, a misplaced keyword) and
//! trusts the `Frames:` count for its allocation, so every file is checked here first and each
//! problem becomes a [`BvhError`] that names the file and, where it applies, the line.
//! `.bvh.gz` files are decompressed transparently. Writing is done here directly.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::skeleton::{Axis, Channel, Joint, Skeleton};

/// A parsed BVH file: the hierarchy, the frame time the file claims, and the channel values.
#[derive(Clone, Debug)]
pub struct BvhFile {
    pub skeleton: Skeleton,
    /// The `Frame Time:` written in the file (seconds).
    pub frame_time_s: f64,
    pub frames: usize,
    /// `frames * skeleton.num_channels` values, frame-major, as written (degrees, file units).
    pub channels: Vec<f32>,
}

/// Why a BVH file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum BvhError {
    #[error("{}: cannot read: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: not a valid gzip file: {source}", path.display())]
    Gzip { path: PathBuf, source: std::io::Error },
    #[error("{}:{line}: {message}", path.display())]
    Syntax { path: PathBuf, line: usize, message: String },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

impl BvhError {
    pub fn path(&self) -> &Path {
        match self {
            BvhError::Io { path, .. }
            | BvhError::Gzip { path, .. }
            | BvhError::Syntax { path, .. }
            | BvhError::Invalid { path, .. } => path,
        }
    }
}

/// Reads a `.bvh` or `.bvh.gz` file.
pub fn read_bvh(path: &Path) -> Result<BvhFile, BvhError> {
    let raw = std::fs::read(path).map_err(|source| BvhError::Io { path: path.to_owned(), source })?;
    parse_bvh_bytes(&raw, path)
}

/// The most a gzipped BVH may decompress to (the largest motion capture takes are tens of MB;
/// more is a damaged file or a gzip bomb).
pub const MAX_DECOMPRESSED_BYTES: u64 = 512 << 20;

/// Parses a file's bytes as they are on disk: gzip (by its magic number, decompressed up to
/// [`MAX_DECOMPRESSED_BYTES`]) or plain text.
pub fn parse_bvh_bytes(raw: &[u8], path: &Path) -> Result<BvhFile, BvhError> {
    if !raw.starts_with(&[0x1f, 0x8b]) {
        return parse_bvh(raw, path);
    }
    let mut out = Vec::with_capacity((raw.len() * 4).min(64 << 20));
    flate2::read::MultiGzDecoder::new(raw)
        .take(MAX_DECOMPRESSED_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(|source| BvhError::Gzip { path: path.to_owned(), source })?;
    if out.len() as u64 > MAX_DECOMPRESSED_BYTES {
        return Err(BvhError::Gzip {
            path: path.to_owned(),
            source: std::io::Error::other(format!("decompresses to more than {} MiB", MAX_DECOMPRESSED_BYTES >> 20)),
        });
    }
    parse_bvh(&out, path)
}

/// Parses BVH text held in memory; `path` is used only in messages.
pub fn parse_bvh(bytes: &[u8], path: &Path) -> Result<BvhFile, BvhError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let syntax = |line: usize, message: String| BvhError::Syntax { path: path.to_owned(), line, message };
    let scan = prescan(bytes).map_err(|(line, message)| syntax(line, message))?;

    if scan.frames == 0 {
        return Err(BvhError::Invalid {
            path: path.to_owned(),
            message: "the file holds no frames (`Frames: 0`)".into(),
        });
    }
    // Count motion lines before handing over to bvh_anim, which allocates `Frames:` values.
    let motion = &bytes[scan.motion_start..];
    let lines: Vec<&[u8]> =
        motion.split(|&b| b == b'\n').filter(|l| l.iter().any(|b| !b.is_ascii_whitespace())).collect();
    for line in &lines {
        for token in line.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty()) {
            check_number(token)
                .map_err(|m| syntax(motion_line_number(bytes, scan.motion_start, line), m.to_string()))?;
        }
    }
    if lines.len() != scan.frames {
        let what = if lines.len() < scan.frames {
            "the motion section is truncated or the count is wrong"
        } else {
            "the count is wrong"
        };
        return Err(syntax(
            scan.frames_line,
            format!("`Frames: {}` but the motion section holds {} lines: {what}", scan.frames, lines.len()),
        ));
    }
    // A short or long line (a cut-off last frame, a stray value) is found here with its number.
    for (k, line) in lines.iter().enumerate() {
        let n = line.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty()).count();
        if n != scan.num_channels {
            let line_no = motion_line_number(bytes, scan.motion_start, line);
            return Err(syntax(
                line_no,
                format!("frame {} holds {n} values but the hierarchy declares {} channels", k + 1, scan.num_channels),
            ));
        }
    }

    let parsed = std::panic::catch_unwind(|| bvh_anim::from_bytes(bytes));
    let bvh = match parsed {
        Ok(Ok(bvh)) => bvh,
        Ok(Err(e)) => return Err(map_bvh_anim_error(e, path)),
        Err(_) => {
            return Err(BvhError::Invalid {
                path: path.to_owned(),
                message: "the BVH parser could not read this file".into(),
            });
        }
    };

    let skeleton = convert_skeleton(&bvh, path)?;
    if skeleton.joints.len() != scan.joint_names.len()
        || skeleton.joints.iter().zip(&scan.joint_names).any(|(j, n)| &j.name != n)
        || skeleton.num_channels != scan.num_channels
    {
        return Err(BvhError::Invalid {
            path: path.to_owned(),
            message: "the hierarchy could not be read consistently".into(),
        });
    }
    let mut channels = Vec::with_capacity(scan.frames * scan.num_channels);
    for frame in bvh.frames() {
        channels.extend_from_slice(frame.as_slice());
    }
    if channels.len() != scan.frames * scan.num_channels {
        return Err(BvhError::Invalid {
            path: path.to_owned(),
            message: format!("expected {} motion values, read {}", scan.frames * scan.num_channels, channels.len()),
        });
    }
    if let Some(i) = channels.iter().position(|v| !v.is_finite()) {
        let frame = i / scan.num_channels;
        let line_no = motion_line_number(bytes, scan.motion_start, lines[frame]);
        let joint = skeleton
            .joints
            .iter()
            .find(|j| (j.first_channel..j.first_channel + j.channels.len()).contains(&(i % scan.num_channels)))
            .map(|j| j.name.as_str())
            .unwrap_or("?");
        return Err(syntax(
            line_no,
            format!(
                "value {} of frame {} (joint {joint}) is not a finite number",
                i % scan.num_channels + 1,
                frame + 1
            ),
        ));
    }
    Ok(BvhFile { skeleton, frame_time_s: scan.frame_time_s, frames: scan.frames, channels })
}

/// The most significant digits a number in a BVH file may have. Real files write 6-17;
/// bvh_anim's float parser (lexical-core 0.4) overflows on longer mantissas (found by fuzzing),
/// so longer numbers are refused before it sees them.
pub const MAX_SIGNIFICANT_DIGITS: usize = 18;

/// A number token bvh_anim must not see.
#[derive(Debug, thiserror::Error)]
enum BadNumber {
    #[error("a number of {0} characters (at most 64, and {MAX_SIGNIFICANT_DIGITS} significant digits)")]
    TooLong(usize),
    #[error("`{token}` has {digits} significant digits (at most {MAX_SIGNIFICANT_DIGITS})")]
    TooManyDigits { token: String, digits: usize },
}

/// Checks a numeric token's length and significant digits (see [`MAX_SIGNIFICANT_DIGITS`]).
fn check_number(token: &[u8]) -> Result<(), BadNumber> {
    if token.len() > 64 {
        return Err(BadNumber::TooLong(token.len()));
    }
    let mantissa = token.split(|&b| b == b'e' || b == b'E').next().unwrap_or(token);
    let digits: Vec<u8> = mantissa.iter().copied().filter(u8::is_ascii_digit).skip_while(|&d| d == b'0').collect();
    if digits.len() > MAX_SIGNIFICANT_DIGITS {
        return Err(BadNumber::TooManyDigits {
            token: String::from_utf8_lossy(token).into_owned(),
            digits: digits.len(),
        });
    }
    Ok(())
}

/// 1-based line number of a slice that lies inside `bytes` after `motion_start`.
fn motion_line_number(bytes: &[u8], motion_start: usize, line: &[u8]) -> usize {
    let offset = line.as_ptr() as usize - bytes.as_ptr() as usize;
    let _ = motion_start;
    bytes[..offset].iter().filter(|&&b| b == b'\n').count() + 1
}

fn map_bvh_anim_error(e: bvh_anim::errors::LoadError, path: &Path) -> BvhError {
    use bvh_anim::errors::{LoadErrorKind, LoadJointsError, LoadMotionError};
    let syntax = |line: usize, message: String| BvhError::Syntax { path: path.to_owned(), line: line + 1, message };
    match e.kind() {
        LoadErrorKind::Joints(LoadJointsError::ParseChannelError { line, .. }) => {
            syntax(*line, "unknown channel name".into())
        }
        LoadErrorKind::Joints(j) => BvhError::Invalid { path: path.to_owned(), message: format!("hierarchy: {j}") },
        LoadErrorKind::Motion(LoadMotionError::ParseMotionSection { channel_index, line, .. }) => {
            syntax(*line, format!("value {} is not a number", channel_index + 1))
        }
        LoadErrorKind::Motion(m) => BvhError::Invalid { path: path.to_owned(), message: format!("motion: {m}") },
    }
}

fn convert_skeleton(bvh: &bvh_anim::Bvh, path: &Path) -> Result<Skeleton, BvhError> {
    let mut joints = Vec::new();
    let mut num_channels = 0;
    for j in bvh.joints() {
        let data = j.data();
        let name = String::from_utf8_lossy(data.name().as_ref()).into_owned();
        let parent = data.parent_index();
        if let Some(p) = parent {
            if p >= joints.len() {
                return Err(BvhError::Invalid {
                    path: path.to_owned(),
                    message: format!("joint {name} comes before its parent"),
                });
            }
        }
        let mut channels = Vec::new();
        let mut first_channel = None;
        for c in data.channels() {
            use bvh_anim::ChannelType as T;
            first_channel.get_or_insert(c.motion_index());
            channels.push(match c.channel_type() {
                T::RotationX => Channel::Rotation(Axis::X),
                T::RotationY => Channel::Rotation(Axis::Y),
                T::RotationZ => Channel::Rotation(Axis::Z),
                T::PositionX => Channel::Position(Axis::X),
                T::PositionY => Channel::Position(Axis::Y),
                T::PositionZ => Channel::Position(Axis::Z),
            });
        }
        let first_channel = first_channel.unwrap_or(num_channels);
        if first_channel != num_channels {
            return Err(BvhError::Invalid {
                path: path.to_owned(),
                message: format!("joint {name}: channels out of order"),
            });
        }
        num_channels += channels.len();
        let o = data.offset();
        joints.push(Joint {
            name,
            parent: if joints.is_empty() { None } else { parent },
            offset: [o.x as f64, o.y as f64, o.z as f64],
            channels,
            first_channel,
            end_site: data.end_site().map(|e| [e.x as f64, e.y as f64, e.z as f64]),
        });
    }
    if joints.is_empty() {
        return Err(BvhError::Invalid { path: path.to_owned(), message: "no joints".into() });
    }
    Ok(Skeleton { joints, num_channels })
}

/// What the pre-scan learned about the file.
struct Prescan {
    joint_names: Vec<String>,
    num_channels: usize,
    frames: usize,
    frames_line: usize,
    frame_time_s: f64,
    /// Byte offset where the motion values begin.
    motion_start: usize,
}

/// Checks the hierarchy and the motion header against the grammar bvh_anim expects, so that it
/// never panics, and returns the facts needed to check the motion section. Errors carry 1-based
/// line numbers.
fn prescan(bytes: &[u8]) -> Result<Prescan, (usize, String)> {
    #[derive(PartialEq)]
    enum Expect {
        Hierarchy,
        Root,
        Brace,
        Body,
        Motion,
        Frames,
        FrameTime,
    }
    let mut expect = Expect::Hierarchy;
    let mut depth: usize = 0;
    let mut in_end_site = false;
    let mut joint_names = Vec::new();
    let mut num_channels = 0usize;
    let mut frames = 0usize;
    let mut frames_line = 0usize;
    let mut pos = 0usize;
    let mut line_no = 0usize;
    while pos < bytes.len() {
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map(|e| pos + e + 1).unwrap_or(bytes.len());
        let raw = &bytes[pos..end];
        pos = end;
        line_no += 1;
        let text = std::str::from_utf8(raw).map_err(|_| (line_no, "the hierarchy is not valid text".to_string()))?;
        let tokens: Vec<&str> = text.split(|c: char| c.is_ascii_whitespace()).filter(|t| !t.is_empty()).collect();
        let Some(&first) = tokens.first() else { continue };
        match expect {
            Expect::Hierarchy => {
                if first != "HIERARCHY" || tokens.len() != 1 {
                    return Err((line_no, format!("expected `HIERARCHY`, found `{}`", text.trim())));
                }
                expect = Expect::Root;
            }
            Expect::Root => {
                if first != "ROOT" {
                    return Err((line_no, format!("expected `ROOT name`, found `{}`", text.trim())));
                }
                let name = tokens.get(1).ok_or((line_no, "the root joint has no name".to_string()))?;
                joint_names.push(name.to_string());
                expect = Expect::Brace;
            }
            Expect::Brace => {
                if first != "{" || tokens.len() != 1 {
                    return Err((line_no, format!("expected `{{`, found `{}`", text.trim())));
                }
                depth += 1;
                expect = Expect::Body;
            }
            Expect::Body => match first {
                "OFFSET" => {
                    if tokens.len() != 4 {
                        return Err((line_no, "OFFSET needs three numbers".into()));
                    }
                    for t in &tokens[1..] {
                        check_number(t.as_bytes()).map_err(|m| (line_no, format!("OFFSET: {m}")))?;
                        let v: f64 = t.parse().map_err(|_| (line_no, format!("OFFSET value `{t}` is not a number")))?;
                        if !v.is_finite() {
                            return Err((line_no, format!("OFFSET value `{t}` is not finite")));
                        }
                    }
                }
                "CHANNELS" => {
                    if in_end_site {
                        return Err((line_no, "an End Site cannot have CHANNELS".into()));
                    }
                    let n: usize = tokens
                        .get(1)
                        .and_then(|t| t.parse().ok())
                        .ok_or((line_no, "CHANNELS needs a count".to_string()))?;
                    let names = &tokens[2..];
                    if names.len() != n {
                        return Err((line_no, format!("CHANNELS says {n} but lists {}", names.len())));
                    }
                    for name in names {
                        if !matches!(
                            *name,
                            "Xposition" | "Yposition" | "Zposition" | "Xrotation" | "Yrotation" | "Zrotation"
                        ) {
                            return Err((line_no, format!("unknown channel name `{name}`")));
                        }
                    }
                    num_channels += n;
                }
                "JOINT" => {
                    if in_end_site {
                        return Err((line_no, "a JOINT cannot sit inside an End Site".into()));
                    }
                    let name = tokens.get(1).ok_or((line_no, "JOINT has no name".to_string()))?;
                    joint_names.push(name.to_string());
                    expect = Expect::Brace;
                }
                "End" => {
                    if tokens.get(1) != Some(&"Site") {
                        return Err((line_no, format!("expected `End Site`, found `{}`", text.trim())));
                    }
                    if in_end_site {
                        return Err((line_no, "nested End Site".into()));
                    }
                    in_end_site = true;
                    expect = Expect::Brace;
                }
                "}" => {
                    depth -= 1;
                    in_end_site = false;
                    if depth == 0 {
                        expect = Expect::Motion;
                    }
                }
                "{" => return Err((line_no, "unexpected `{`".into())),
                other => return Err((line_no, format!("unexpected `{other}` in the hierarchy"))),
            },
            Expect::Motion => {
                if first == "}" {
                    return Err((line_no, "unbalanced `}`".into()));
                }
                if first != "MOTION" || tokens.len() != 1 {
                    return Err((line_no, format!("expected `MOTION`, found `{}`", text.trim())));
                }
                expect = Expect::Frames;
            }
            Expect::Frames => {
                let rest = text.trim();
                let value = rest.strip_prefix("Frames:").map(str::trim).filter(|_| tokens.len() == 2 || rest.len() > 7);
                let value = value.ok_or((line_no, format!("expected `Frames: N`, found `{rest}`")))?;
                frames =
                    value.parse().map_err(|_| (line_no, format!("`Frames:` count `{value}` is not a whole number")))?;
                frames_line = line_no;
                expect = Expect::FrameTime;
            }
            Expect::FrameTime => {
                if tokens.len() != 3 || tokens[0] != "Frame" || tokens[1] != "Time:" {
                    return Err((line_no, format!("expected `Frame Time: seconds`, found `{}`", text.trim())));
                }
                check_number(tokens[2].as_bytes()).map_err(|m| (line_no, format!("frame time: {m}")))?;
                let t: f64 =
                    tokens[2].parse().map_err(|_| (line_no, format!("frame time `{}` is not a number", tokens[2])))?;
                if !(t.is_finite() && t > 0.0) {
                    return Err((line_no, format!("frame time {t} must be a positive number of seconds")));
                }
                if joint_names.len() > 100_000 || num_channels == 0 {
                    return Err((line_no, "the hierarchy declares no channels".into()));
                }
                return Ok(Prescan {
                    joint_names,
                    num_channels,
                    frames,
                    frames_line,
                    frame_time_s: t,
                    motion_start: pos,
                });
            }
        }
    }
    let what = match expect {
        Expect::Hierarchy => "the file is empty: no `HIERARCHY`",
        Expect::Root | Expect::Brace | Expect::Body => "the file ends inside the hierarchy",
        Expect::Motion => "no `MOTION` section",
        Expect::Frames => "no `Frames:` line",
        Expect::FrameTime => "no `Frame Time:` line",
    };
    Err((line_no.max(1), what.to_string()))
}

/// Writes a BVH file (atomically): the hierarchy of `skeleton`, then one line per frame.
pub fn write_bvh(path: &Path, skeleton: &Skeleton, frame_time_s: f64, channels: &[f32]) -> std::io::Result<()> {
    let text = bvh_text(skeleton, frame_time_s, channels);
    crate::util::write_atomic(path, text.as_bytes())
}

/// The text of a BVH file for a skeleton and its channel values.
pub fn bvh_text(skeleton: &Skeleton, frame_time_s: f64, channels: &[f32]) -> String {
    use std::fmt::Write;
    let nc = skeleton.num_channels.max(1);
    let frames = channels.len() / nc;
    let mut s = String::with_capacity(4096 + channels.len() * 10);
    s.push_str("HIERARCHY\n");
    let children: Vec<Vec<usize>> = (0..skeleton.joints.len())
        .map(|j| (0..skeleton.joints.len()).filter(|&c| skeleton.joints[c].parent == Some(j)).collect())
        .collect();
    fn write_joint(s: &mut String, sk: &Skeleton, children: &[Vec<usize>], j: usize, depth: usize) {
        let ind = "\t".repeat(depth);
        let joint = &sk.joints[j];
        let kw = if joint.parent.is_none() { "ROOT" } else { "JOINT" };
        let _ = writeln!(s, "{ind}{kw} {}", joint.name);
        let _ = writeln!(s, "{ind}{{");
        let o = joint.offset;
        let _ = writeln!(s, "{ind}\tOFFSET {:.6} {:.6} {:.6}", o[0], o[1], o[2]);
        if !joint.channels.is_empty() {
            let names: Vec<String> = joint.channels.iter().map(|c| c.bvh_name()).collect();
            let _ = writeln!(s, "{ind}\tCHANNELS {} {}", joint.channels.len(), names.join(" "));
        }
        for &c in &children[j] {
            write_joint(s, sk, children, c, depth + 1);
        }
        if let Some(e) = joint.end_site {
            let _ = writeln!(s, "{ind}\tEnd Site");
            let _ = writeln!(s, "{ind}\t{{");
            let _ = writeln!(s, "{ind}\t\tOFFSET {:.6} {:.6} {:.6}", e[0], e[1], e[2]);
            let _ = writeln!(s, "{ind}\t}}");
        }
        let _ = writeln!(s, "{ind}}}");
    }
    write_joint(&mut s, skeleton, &children, 0, 0);
    let _ = writeln!(s, "MOTION\nFrames: {frames}\nFrame Time: {frame_time_s:.9}");
    for f in 0..frames {
        let row = &channels[f * nc..(f + 1) * nc];
        for (k, v) in row.iter().enumerate() {
            if k > 0 {
                s.push(' ');
            }
            let _ = write!(s, "{v:.6}");
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "HIERARCHY\nROOT hip\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition \
        Zrotation Xrotation Yrotation\n\tJOINT knee\n\t{\n\t\tOFFSET 0 -1 0\n\t\tCHANNELS 3 Zrotation Xrotation \
        Yrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 -1 0\n\t\t}\n\t}\n}\nMOTION\nFrames: 2\nFrame Time: \
        0.0333333\n0 1 0 0 0 0 10 0 0\n0 1 0 0 0 0 20 0 0\n";

    fn parse(text: &str) -> Result<BvhFile, BvhError> {
        parse_bvh(text.as_bytes(), Path::new("test.bvh"))
    }

    #[test]
    fn parses_small_file() {
        let b = parse(SMALL).unwrap();
        assert_eq!(b.frames, 2);
        assert_eq!(b.skeleton.joints.len(), 2);
        assert_eq!(b.skeleton.joints[1].parent, Some(0));
        assert_eq!(b.skeleton.joints[1].end_site, Some([0.0, -1.0, 0.0]));
        assert_eq!(b.skeleton.num_channels, 9);
        assert!((b.frame_time_s - 0.0333333).abs() < 1e-12);
        assert_eq!(b.channels[6], 10.0);
    }

    #[test]
    fn byte_order_mark_and_crlf_are_accepted() {
        let text = format!("\u{feff}{}", SMALL.replace('\n', "\r\n"));
        let b = parse(&text).unwrap();
        assert_eq!(b.frames, 2);
        assert_eq!(b.channels[15], 20.0);
    }

    #[test]
    fn truncated_motion_names_the_line() {
        let text = SMALL.trim_end().rsplit_once(' ').unwrap().0.to_string();
        let err = parse(&text).unwrap_err().to_string();
        assert!(err.contains("test.bvh:20"), "{err}");
        assert!(err.contains("holds 8 values"), "{err}");
    }

    #[test]
    fn wrong_frames_count() {
        let err = parse(&SMALL.replace("Frames: 2", "Frames: 5")).unwrap_err().to_string();
        assert!(err.contains("test.bvh:17") && err.contains("Frames: 5"), "{err}");
        let err = parse(&SMALL.replace("Frames: 2", "Frames: 1")).unwrap_err().to_string();
        assert!(err.contains("count is wrong"), "{err}");
        // A huge count must not allocate before the check.
        let err = parse(&SMALL.replace("Frames: 2", "Frames: 99999999999999")).unwrap_err().to_string();
        assert!(err.contains("Frames"), "{err}");
    }

    #[test]
    fn nan_values_are_rejected_with_line() {
        let err = parse(&SMALL.replace("0 1 0 0 0 0 20 0 0", "0 1 0 0 nan 0 20 0 0")).unwrap_err().to_string();
        assert!(err.contains("test.bvh:20") && err.contains("frame 2"), "{err}");
    }

    #[test]
    fn unknown_channel_is_rejected_with_line() {
        let err =
            parse(&SMALL.replace("Zrotation Xrotation Yrotation\n\t\tEnd", "Zrotation Wrotation Yrotation\n\t\tEnd"))
                .unwrap_err()
                .to_string();
        assert!(err.contains("test.bvh:9") && err.contains("Wrotation"), "{err}");
    }

    #[test]
    fn zero_frames_is_an_error() {
        let text = SMALL.replace("Frames: 2", "Frames: 0");
        let text = text.split("Frame Time: 0.0333333\n").next().unwrap().to_string() + "Frame Time: 0.0333333\n";
        let err = parse(&text).unwrap_err().to_string();
        assert!(err.contains("no frames"), "{err}");
    }

    #[test]
    fn malformed_hierarchies_do_not_panic() {
        for bad in [
            "",
            "garbage",
            "HIERARCHY\nHIERARCHY\n",
            "HIERARCHY\nROOT\n",
            "HIERARCHY\nROOT a\n{\n}\n}\nMOTION\n",
            "HIERARCHY\nROOT a\n{\n\tOFFSET 0 0\n}\n",
            "HIERARCHY\nROOT a\n{\n\tEnd Stuff\n}\n",
            "HIERARCHY\nROOT a\n{\n\tCHANNELS 2 Xposition\n}\n",
            "HIERARCHY\nROOT a\n{\n\tOFFSET 0 0 0\n\tCHANNELS 1 Xposition\n}\nMOTION\nFrames: 1\nFrame Time: -1\n0\n",
            "HIERARCHY\nROOT a\n{\n\tOFFSET 0 0 0\n\tCHANNELS 1 Xposition\n}\nMOTION\nFrames: x\n",
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn write_then_read_round_trips() {
        let b = parse(SMALL).unwrap();
        let text = bvh_text(&b.skeleton, 1.0 / 60.0, &b.channels);
        let c = parse(&text).unwrap();
        assert_eq!(c.skeleton, b.skeleton);
        assert_eq!(c.channels, b.channels);
        assert!((c.frame_time_s - 1.0 / 60.0).abs() < 1e-9);
    }

    #[test]
    fn gzip_is_read_transparently() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.bvh.gz");
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        enc.write_all(SMALL.as_bytes()).unwrap();
        std::fs::write(&path, enc.finish().unwrap()).unwrap();
        assert_eq!(read_bvh(&path).unwrap().frames, 2);
        std::fs::write(&path, [0x1f, 0x8b, 0, 1, 2]).unwrap();
        assert!(matches!(read_bvh(&path), Err(BvhError::Gzip { .. })));
        assert!(matches!(read_bvh(&dir.path().join("missing.bvh")), Err(BvhError::Io { .. })));
    }
}
