//! The session log: one JSON object per line, one line per thing the person did or was shown,
//! in the harness's own round and junction fields, so that a real session is data beside the
//! simulated ones (`choreo report --sessions`) and can be replayed (`kind = "replay"`).
//!
//! The start line carries the format ([`LOG_FORMAT`]). Every line carries `seq` (0, 1, 2, ... in the file), `t_ms` (milliseconds since the session
//! started) and `event`:
//! - `start`: the database, the music and the settings the session ran under;
//! - `shown`: a round of candidates for a bar ([`crate::search::Round`]'s fields: round, tau,
//!   rho, candidates, diversity, mean_rel, phi; liked and rejected empty at showing);
//! - `judge`: a like, a reject or a cleared verdict on one candidate of a bar's open round;
//! - `more`: the bar's open round closed with its likes and rejections (relevance feedback),
//!   the next round is shown (a `shown` line follows);
//! - `fix` and `free`: a segment fixed on a bar, a bar given back to synthesis;
//! - `shortlist` (format 3): a segment kept on a bar's shortlist (`keep`), or taken off it;
//! - `repeat` (format 3): bars copied to another place, each target bar fixed with the segment
//!   its source bar had (`segments`, in order from `to`; format 4: `mirrored`, the target bars
//!   danced mirrored because their source bars were);
//! - `mirror` (format 4): a bar fixed with `segment`, danced mirrored left-right (`on`) or not;
//! - `undo`: the last step (judge, more, fix, free, shortlist, repeat or mirror) taken back; `undoes`
//!   is its `seq` (a redo is the step again, with lines of its own);
//! - `redo` (format 4): the step on the lines that follow is the last one undone, taken again
//!   (before format 4 a step equal to the last undone one was taken for its redo, which a new
//!   step that happens to be the same, a mirror pressed again, is not);
//! - `synthesis`: the dance after a change, per bar (the junctions table's fields) and its mean
//!   junction S_seg and server time;
//! - `export`: a BVH or MP4 taken away.
//!
//! A line is written, flushed and synced to disk before the request that caused it is
//! answered, so a killed server loses no line that was acknowledged.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::ids::{BarIndex, SegmentId};
use crate::search::Round;

/// A like or a reject, or neither (a verdict taken back by clicking again).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Like,
    Reject,
    None,
}

/// One bar of the dance as synthesis left it (the junctions table's fields).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JunctionLine {
    pub bar: BarIndex,
    pub segment: SegmentId,
    pub fixed: bool,
    pub s_seg: Option<f64>,
    pub cost: f64,
    /// Whether the segment is the true successor of the previous bar's (played back).
    pub successor: Option<bool>,
    pub warp: f64,
    /// Danced mirrored (format 4; absent when not).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

/// The log format this build writes: 2 since the start line carries it (a log without it is
/// format 1, the same lines); 3 adds `shortlist` and `repeat` lines; 4 adds `mirror` lines and
/// mirrored bars. A log of a newer format is refused by name.
pub const LOG_FORMAT: u32 = 4;

fn format_one() -> u32 {
    1
}

/// What the session ran on: enough to rebuild it, and to refuse a replay on other inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartLine {
    /// The log's format ([`LOG_FORMAT`]).
    #[serde(default = "format_one")]
    pub format: u32,
    pub session: String,
    pub db_name: String,
    pub db_key: String,
    pub segments: usize,
    pub music: String,
    pub music_hash: String,
    /// The beat grid as the person corrected it (none: as detected).
    #[serde(default, skip_serializing_if = "crate::music::grid::GridCorrection::is_identity")]
    pub grid: crate::music::grid::GridCorrection,
    pub bars: usize,
    pub search: crate::search::SearchSettings,
    pub synthesis: crate::synthesis::SynthesisSettings,
    pub version: String,
}

/// What happened, one per line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    Start(Box<StartLine>),
    Shown {
        bar: BarIndex,
        #[serde(flatten)]
        round: Round,
    },
    Judge {
        bar: BarIndex,
        round: usize,
        segment: SegmentId,
        verdict: Verdict,
    },
    More {
        bar: BarIndex,
        round: usize,
        liked: Vec<usize>,
        rejected: Vec<usize>,
    },
    Fix {
        bar: BarIndex,
        segment: SegmentId,
    },
    Free {
        bar: BarIndex,
    },
    Shortlist {
        bar: BarIndex,
        segment: SegmentId,
        keep: bool,
    },
    Repeat {
        from: BarIndex,
        to: BarIndex,
        segments: Vec<SegmentId>,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        mirrored: Vec<BarIndex>,
    },
    Mirror {
        bar: BarIndex,
        segment: SegmentId,
        on: bool,
    },
    Undo {
        undoes: u64,
    },
    Redo,
    /// `fixed`: (bar, segment) pairs.
    Synthesis {
        fixed: Vec<(BarIndex, SegmentId)>,
        mean_s_seg: f64,
        server_ms: f64,
        junctions: Vec<JunctionLine>,
    },
    Export {
        format: String,
    },
}

/// A line as written: its place in the file, its time, and the event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Line {
    pub seq: u64,
    pub t_ms: f64,
    #[serde(flatten)]
    pub event: Event,
}

/// Appends lines to one session's log, each synced before `append` returns.
pub struct LogWriter {
    path: PathBuf,
    file: std::fs::File,
    next_seq: u64,
    /// Bytes written and synced so far (where the next line starts).
    len: u64,
    started: std::time::Instant,
}

/// Where a log stood: [`LogWriter::rollback`] returns it there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mark {
    len: u64,
    seq: u64,
}

impl LogWriter {
    /// Creates the log (it must not exist: a session id names one log).
    pub fn create(path: &Path) -> std::io::Result<LogWriter> {
        let file = std::fs::OpenOptions::new().write(true).create_new(true).open(path)?;
        Ok(LogWriter::on_file(path, file))
    }

    /// A log written to an open file from its start: `create`'s, or a device (a test writes to
    /// `/dev/full`, whose every write fails as on a full disk).
    pub fn on_file(path: &Path, file: std::fs::File) -> LogWriter {
        LogWriter { path: path.to_path_buf(), file, next_seq: 0, len: 0, started: std::time::Instant::now() }
    }

    /// Opens an existing log to go on writing it (a resumed session): the next line gets
    /// `next_seq`, and its time runs on from `last_t_ms`. The file is cut back to `len`, the
    /// end of its last whole line (a torn line was never acknowledged).
    pub fn reopen(path: &Path, next_seq: u64, len: u64, last_t_ms: f64) -> std::io::Result<LogWriter> {
        use std::io::Read;
        use std::io::Seek;
        let mut file = std::fs::OpenOptions::new().read(true).write(true).open(path)?;
        file.set_len(len)?;
        let mut len = len;
        if len > 0 {
            // A last line that parsed but was never ended (a hand-edited log) is ended.
            let mut last = [0u8];
            file.seek(std::io::SeekFrom::Start(len - 1))?;
            file.read_exact(&mut last)?;
            if last[0] != b'\n' {
                file.seek(std::io::SeekFrom::Start(len))?;
                file.write_all(b"\n")?;
                len += 1;
            }
        }
        file.seek(std::io::SeekFrom::Start(len))?;
        file.sync_data()?;
        let back = std::time::Duration::from_secs_f64((last_t_ms / 1e3).max(0.0));
        let started = std::time::Instant::now().checked_sub(back).unwrap_or_else(std::time::Instant::now);
        Ok(LogWriter { path: path.to_path_buf(), file, next_seq, len, started })
    }

    /// Where the log stands now.
    pub fn mark(&self) -> Mark {
        Mark { len: self.len, seq: self.next_seq }
    }

    /// Takes the lines written since `mark` back out of the file (synced), so that a step whose
    /// lines could not all be written leaves none.
    pub fn rollback(&mut self, mark: Mark) -> std::io::Result<()> {
        self.next_seq = mark.seq;
        self.len = mark.len;
        self.truncate()
    }

    fn truncate(&mut self) -> std::io::Result<()> {
        use std::io::Seek;
        self.file.set_len(self.len)?;
        self.file.seek(std::io::SeekFrom::Start(self.len))?;
        self.file.sync_data()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The seq the next line will get.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// Writes one line and syncs it to disk; returns its seq.
    pub fn append(&mut self, event: Event) -> std::io::Result<u64> {
        let seq = self.next_seq;
        let line = Line { seq, t_ms: self.started.elapsed().as_secs_f64() * 1e3, event };
        let mut text = serde_json::to_string(&line).map_err(std::io::Error::other)?;
        text.push('\n');
        if let Err(e) = self.file.write_all(text.as_bytes()).and_then(|()| self.file.sync_data()) {
            // A line cut short by a full disk would tear the log for the lines after it.
            if let Err(t) = self.truncate() {
                tracing::error!("{}: cannot take a failed line back out: {t}", self.path.display());
            }
            return Err(e);
        }
        self.len += text.len() as u64;
        self.next_seq += 1;
        Ok(seq)
    }
}

/// Why a log cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: line {line}: {message}", path.display())]
    Line { path: PathBuf, line: usize, message: String },
    #[error("{}: the log has no start line", path.display())]
    NoStart { path: PathBuf },
    #[error("{}: the log is of format {format}, newer than this choreo reads ({}): use a newer choreo", path.display(), LOG_FORMAT)]
    Newer { path: PathBuf, format: u32 },
}

/// A whole session log, read back.
#[derive(Clone, Debug)]
pub struct SessionLog {
    pub path: PathBuf,
    pub start: StartLine,
    pub lines: Vec<Line>,
    /// Bytes of the whole lines (where a resumed session goes on writing).
    pub whole_len: u64,
}

/// Reads a session log. A torn last line (a server killed mid-write, never acknowledged) is
/// dropped with a warning; any other bad line is an error naming the file and line.
pub fn read_log(path: &Path) -> Result<SessionLog, LogError> {
    let text = std::fs::read_to_string(path).map_err(|source| LogError::Io { path: path.to_path_buf(), source })?;
    parse_log(&text, path)
}

/// [`read_log`] of a log's text (`path` only names it in messages).
pub fn parse_log(text: &str, path: &Path) -> Result<SessionLog, LogError> {
    let mut lines = Vec::new();
    let mut whole_len = 0u64;
    let mut rest = text;
    let mut number = 0;
    while !rest.is_empty() {
        number += 1;
        let (l, torn) = match rest.find('\n') {
            Some(i) => (&rest[..i], false),
            None => (rest, true),
        };
        rest = if torn { "" } else { &rest[l.len() + 1..] };
        if l.trim().is_empty() {
            whole_len += if torn { 0 } else { l.len() as u64 + 1 };
            continue;
        }
        match serde_json::from_str::<Line>(l) {
            Ok(line) => {
                lines.push(line);
                whole_len += l.len() as u64 + u64::from(!torn);
            }
            Err(e) if torn => {
                tracing::warn!("{}: line {number}: an unfinished last line is dropped ({e})", path.display())
            }
            Err(e) => {
                return Err(LogError::Line { path: path.to_path_buf(), line: number, message: e.to_string() });
            }
        }
    }
    let start = match lines.first().map(|l| &l.event) {
        Some(Event::Start(s)) => (**s).clone(),
        _ => return Err(LogError::NoStart { path: path.to_path_buf() }),
    };
    if start.format > LOG_FORMAT {
        return Err(LogError::Newer { path: path.to_path_buf(), format: start.format });
    }
    Ok(SessionLog { path: path.to_path_buf(), start, lines, whole_len })
}

/// One round of a real session as it finally stood (undone steps taken out): what was shown,
/// what was liked and rejected, and how long the person looked at it.
#[derive(Clone, Debug, PartialEq)]
pub struct LoggedRound {
    pub bar: BarIndex,
    pub round: Round,
    /// From the round's showing to its closing (`more`, a `fix` on its bar, or the last line).
    pub seconds: f64,
    /// Whether feedback closed it (`more`), rather than a fix or the end of the session.
    pub closed_by_more: bool,
}

impl SessionLog {
    /// The lines that still count: every `undo` takes back the latest step (judge, more, fix,
    /// free) not already taken back, that is the step's own lines and nothing else: its line,
    /// and the `shown` line a `more` brought or the `synthesis` line a `fix` or `free` brought
    /// (a step's lines are written together, under the session's lock). A bar opened after
    /// the step stays open, as it does on the server.
    pub fn effective(&self) -> Vec<&Line> {
        let mut kept: Vec<&Line> = Vec::new();
        for (i, line) in self.lines.iter().enumerate() {
            if let Event::Undo { undoes } = line.event {
                if let Some(pos) = kept.iter().rposition(|l| l.seq == undoes) {
                    let step = kept.remove(pos);
                    // The line right after the step in the log, if it is the step's own.
                    let at = self.lines[..i].iter().position(|l| l.seq == step.seq).map(|j| j + 1);
                    let brought = at.and_then(|j| self.lines.get(j)).filter(|next| match (&step.event, &next.event) {
                        (Event::More { bar, .. }, Event::Shown { bar: b, .. }) => bar == b,
                        (
                            Event::Fix { .. } | Event::Free { .. } | Event::Repeat { .. } | Event::Mirror { .. },
                            Event::Synthesis { .. },
                        ) => true,
                        _ => false,
                    });
                    if let Some(b) = brought {
                        kept.retain(|l| l.seq != b.seq);
                    }
                }
                continue;
            }
            kept.push(line);
        }
        kept
    }

    /// Every round of the session, per bar in the order shown, with its final verdicts.
    pub fn rounds(&self) -> Vec<LoggedRound> {
        let lines = self.effective();
        let end_ms = self.lines.last().map_or(0.0, |l| l.t_ms);
        // Per bar: the open round, its verdicts in click order, when it was shown.
        let mut open: BTreeMap<BarIndex, (Round, BTreeMap<usize, Verdict>, f64)> = BTreeMap::new();
        let mut out = Vec::new();
        let close = |bar: BarIndex,
                     (mut round, verdicts, shown): (Round, BTreeMap<usize, Verdict>, f64),
                     at: f64,
                     by_more: bool,
                     out: &mut Vec<LoggedRound>| {
            round.liked =
                round.candidates.iter().copied().filter(|c| verdicts.get(c) == Some(&Verdict::Like)).collect();
            round.rejected =
                round.candidates.iter().copied().filter(|c| verdicts.get(c) == Some(&Verdict::Reject)).collect();
            out.push(LoggedRound { bar, round, seconds: (at - shown) / 1e3, closed_by_more: by_more });
        };
        for line in lines {
            match &line.event {
                Event::Shown { bar, round } => {
                    open.insert(*bar, (round.clone(), BTreeMap::new(), line.t_ms));
                }
                Event::Judge { bar, segment, verdict, .. } => {
                    if let Some((_, v, _)) = open.get_mut(bar) {
                        v.insert(segment.index(), *verdict);
                    }
                }
                Event::More { bar, .. } => {
                    if let Some(o) = open.remove(bar) {
                        close(*bar, o, line.t_ms, true, &mut out);
                    }
                }
                _ => {}
            }
        }
        for (bar, o) in open {
            close(bar, o, end_ms, false, &mut out);
        }
        out.sort_by_key(|r| (r.bar, r.round.round));
        out
    }

    /// The bars fixed at the end, and for each the rounds it took (of its bar's search; 0 when
    /// fixed without a search).
    pub fn fixed_bars(&self) -> BTreeMap<BarIndex, (SegmentId, usize)> {
        let mut fixed = BTreeMap::new();
        for line in self.effective() {
            match line.event {
                Event::Fix { bar, segment } | Event::Mirror { bar, segment, .. } => {
                    fixed.insert(bar, segment);
                }
                Event::Free { bar } => {
                    fixed.remove(&bar);
                }
                Event::Repeat { to, ref segments, .. } => {
                    for (k, &s) in segments.iter().enumerate() {
                        fixed.insert(BarIndex(to.index() + k), s);
                    }
                }
                _ => {}
            }
        }
        let rounds = self.rounds();
        fixed.into_iter().map(|(bar, seg)| (bar, (seg, rounds.iter().filter(|r| r.bar == bar).count()))).collect()
    }
}
