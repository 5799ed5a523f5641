//! Tastes computed outside the project: a CSV of utilities per segment, made by anything (a
//! script over raw BVH positions, a person's ratings), for a user `kind = "table"`.
//!
//! ```csv
//! # comments and blank lines are skipped
//! file,start_frame,utility
//! 60_01_scaled.bvh,240,0.83
//! ```
//!
//! - `file`: the take's file name; matched on its last path component with `.gz` and `.bvh`
//!   taken off, so `takes/60_01_scaled.bvh.gz` and `60_01_scaled.bvh` are one take.
//! - `start_frame`: a frame of that file, 0-based, in the file's own numbering (before the
//!   manifest trims any frames).
//! - `utility`: any finite number, higher is better; the user z-scores it over the segments
//!   it may be shown.
//!
//! A segment takes the row of its file whose `start_frame` lies nearest its own first frame,
//! if that row lies within half a count (half the segment's first beat interval). Rows may
//! come at any spacing: a table with a row every few frames matches every segment. A table
//! that matches fewer than 90 % of the database's segments is an error that names the
//! unmatched; the unmatched rest get the median of the matched utilities.
//!
//! Tables are read once per file content and database (a process-wide cache), however many
//! sessions use them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use crate::motion::MotionDatabase;

/// The largest table read: 256 MiB, a row (about 30 bytes) for every frame of 40 hours at 60 fps.
pub const MAX_TABLE_BYTES: u64 = 256 << 20;

/// The least share of the database's segments a table must match.
pub const MIN_MATCHED: f64 = 0.9;

/// Why a table cannot be used; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum TasteFileError {
    #[error("{}: cannot read the utility table: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{}:{line}: {message}", path.display())]
    Line { path: PathBuf, line: usize, message: String },
    #[error(
        "{}: matches {matched} of {segments} segments ({:.1} %, at least {:.0} % needed); unmatched: {}",
        path.display(),
        100.0 * *matched as f64 / (*segments).max(1) as f64,
        100.0 * MIN_MATCHED,
        unmatched.join(", ")
    )]
    TooFewMatched { path: PathBuf, matched: usize, segments: usize, unmatched: Vec<String> },
}

/// A take's name as tables match it: the last path component without `.gz` and `.bvh`.
pub fn take_key(file: &str) -> String {
    let name = file.rsplit(['/', '\\']).next().unwrap_or(file);
    let name = name.strip_suffix(".gz").unwrap_or(name);
    let name = name.strip_suffix(".bvh").or_else(|| name.strip_suffix(".BVH")).unwrap_or(name);
    name.to_string()
}

/// The rows of a utility table's text by take key (`path` names it in messages): what the
/// fuzzer reads.
pub fn parse_table(path: &Path, text: &str) -> Result<BTreeMap<String, Vec<(i64, f64)>>, TasteFileError> {
    parse(path, text)
}

/// The rows of a table by take key: (start frame, utility), sorted by frame.
fn parse(path: &Path, text: &str) -> Result<BTreeMap<String, Vec<(i64, f64)>>, TasteFileError> {
    let err = |line: usize, message: String| TasteFileError::Line { path: path.to_owned(), line, message };
    let mut lines =
        text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((hl, header)) = lines.next() else {
        return Err(err(1, "empty: a header `file,start_frame,utility` is needed".into()));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let at = |name: &str| cols.iter().position(|c| *c == name);
    let (Some(cf), Some(cs), Some(cu)) = (at("file"), at("start_frame"), at("utility")) else {
        return Err(err(hl, format!("the header must name the columns file, start_frame and utility, got {header:?}")));
    };
    let mut rows: BTreeMap<String, Vec<(i64, f64)>> = BTreeMap::new();
    for (ln, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Err(err(ln, format!("{} fields, the header has {}", fields.len(), cols.len())));
        }
        let file = fields[cf];
        if file.is_empty() || file.chars().any(char::is_control) {
            return Err(err(ln, format!("file {file:?} must be a non-empty name without control characters")));
        }
        let start: i64 =
            fields[cs].parse().map_err(|_| err(ln, format!("start_frame {:?} is not a whole number", fields[cs])))?;
        if !(0..=100_000_000).contains(&start) {
            return Err(err(ln, format!("start_frame {start} must lie in 0..=100000000")));
        }
        let u: f64 = fields[cu].parse().map_err(|_| err(ln, format!("utility {:?} is not a number", fields[cu])))?;
        if !u.is_finite() {
            return Err(err(ln, format!("utility {u} must be finite")));
        }
        rows.entry(take_key(file)).or_default().push((start, u));
    }
    for v in rows.values_mut() {
        v.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    }
    Ok(rows)
}

/// Every segment's utility from the table's text (see the module docs).
pub fn match_segments(path: &Path, text: &str, db: &MotionDatabase) -> Result<Vec<f64>, TasteFileError> {
    let rows = parse(path, text)?;
    let mut out: Vec<Option<f64>> = Vec::with_capacity(db.segments.len());
    for seg in &db.segments {
        let take = &db.takes[seg.take];
        let start = (seg.start_frame + take.trimmed_frames) as i64;
        let count_frames =
            seg.beats_s.get(1).zip(seg.beats_s.first()).map_or(0.0, |(b, a)| (b - a) / take.frame_time_s.max(1e-9));
        let half = 0.5 * count_frames;
        let found = rows.get(&take_key(&take.path)).and_then(|r| {
            let i = r.partition_point(|(f, _)| *f < start);
            let near = [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|k| r.get(k))
                .min_by_key(|(f, _)| (f - start).abs());
            near.filter(|(f, _)| ((f - start).abs() as f64) <= half).map(|(_, u)| *u)
        });
        out.push(found);
    }
    let matched: Vec<f64> = out.iter().flatten().copied().collect();
    let n = db.segments.len();
    if (matched.len() as f64) < MIN_MATCHED * n as f64 {
        let unmatched: Vec<String> = out
            .iter()
            .enumerate()
            .filter(|(_, u)| u.is_none())
            .map(|(s, _)| {
                let seg = &db.segments[s];
                let take = &db.takes[seg.take];
                format!("{} frame {}", take.path, seg.start_frame + take.trimmed_frames)
            })
            .collect();
        let shown: Vec<String> = if unmatched.len() > 12 {
            let mut v = unmatched[..12].to_vec();
            v.push(format!("and {} more", unmatched.len() - 12));
            v
        } else {
            unmatched
        };
        return Err(TasteFileError::TooFewMatched {
            path: path.to_owned(),
            matched: matched.len(),
            segments: n,
            unmatched: shown,
        });
    }
    let median = crate::util::median(&matched).unwrap_or(0.0);
    Ok(out.into_iter().map(|u| u.unwrap_or(median)).collect())
}

type Cache = Mutex<BTreeMap<(PathBuf, String, String), Arc<Vec<f64>>>>;

/// Every segment's utility from the table at `path`, read once per content and database.
pub fn utilities(path: &Path, db: &MotionDatabase) -> Result<Arc<Vec<f64>>, TasteFileError> {
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let size = std::fs::metadata(path).map_err(|source| TasteFileError::Read { path: path.to_owned(), source })?.len();
    if size > MAX_TABLE_BYTES {
        return Err(TasteFileError::Line {
            path: path.to_owned(),
            line: 1,
            message: format!("{size} bytes: a utility table may hold at most {MAX_TABLE_BYTES} bytes"),
        });
    }
    let bytes = std::fs::read(path).map_err(|source| TasteFileError::Read { path: path.to_owned(), source })?;
    let key = (path.to_owned(), crate::util::content_hash(&bytes), db.key.clone());
    let cache = CACHE.get_or_init(Default::default);
    if let Some(u) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
        return Ok(u.clone());
    }
    let text = String::from_utf8(bytes).map_err(|_| TasteFileError::Line {
        path: path.to_owned(),
        line: 1,
        message: "not UTF-8 text".into(),
    })?;
    let u = Arc::new(match_segments(path, &text, db)?);
    cache.lock().unwrap_or_else(|e| e.into_inner()).insert(key, u.clone());
    Ok(u)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn take_names_match_with_or_without_folders_and_extensions() {
        assert_eq!(take_key("takes/60_01_scaled.bvh.gz"), "60_01_scaled");
        assert_eq!(take_key("60_01_scaled.bvh"), "60_01_scaled");
        assert_eq!(take_key("60_01_scaled"), "60_01_scaled");
    }

    #[test]
    fn bad_lines_are_named() {
        let p = Path::new("t.csv");
        let e = parse(p, "file,start_frame,utility\na.bvh,12,x\n").unwrap_err().to_string();
        assert!(e.contains("t.csv:2") && e.contains("utility"), "{e}");
        let e = parse(p, "file,frame,utility\n").unwrap_err().to_string();
        assert!(e.contains("t.csv:1") && e.contains("start_frame"), "{e}");
        let e = parse(p, "file,start_frame,utility\na.bvh,-3,1\n").unwrap_err().to_string();
        assert!(e.contains("start_frame -3"), "{e}");
        let e = parse(p, "file,start_frame,utility\na.bvh,3,inf\n").unwrap_err().to_string();
        assert!(e.contains("finite"), "{e}");
        let ok = parse(p, "# c\nutility,file,start_frame\n\n1.5,x/a.bvh.gz,30\n-1,a.bvh,10\n").unwrap();
        assert_eq!(ok["a"], vec![(10, -1.0), (30, 1.5)]);
    }
}
