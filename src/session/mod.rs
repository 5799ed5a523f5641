//! One authoring session: the state of one person (or simulated user) authoring one dance to
//! one song, the paper's Fig. 1 loop. The server ([`crate::serve`]) holds one per browser, the
//! experiment's simulated users run theirs through [`simulate`], and the report reads the logs
//! both leave ([`log`]).
//!
//! How it works:
//!
//! 1. A [`Song`] is what every session on one song shares: the database, the analysed music,
//!    the settings, and the dance with nothing fixed (synthesized once).
//! 2. An [`Authoring`] is one person's session on it: the bars whose search is open, each bar's
//!    rounds ([`BarSearch`]: the rounds closed with their likes and rejections, the open one with
//!    its verdicts), the fixed segments, the synthesized plan and its poses.
//! 3. A bar's search ([`bar`]) is shown, judged and closed round by round in one place: a
//!    person's `Judge` and `More` steps close it with their verdicts, a simulated user
//!    ([`simulate`]) with its decider's, so that the same verdicts show the same rounds.
//! 4. Every change goes through one function, [`Authoring::step`]: an [`Action`] in, an
//!    [`Outcome`] out, its log lines written and synced before it returns (all or nothing: a
//!    step whose lines cannot all be written is not taken).
//! 5. Undo takes back the last step by rebuilding the state from the steps before it (the
//!    search's determinism makes this exact: the same steps show the same rounds); redo takes
//!    the step again, as a new step with lines of its own.
//! 6. The log ([`log`]: JSON lines, versioned) is the session as data: the report reads its
//!    rounds, a replay user ([`replay`]) plays its verdicts back, and `--resume` rebuilds the
//!    session from it ([`Authoring::resume`]).

pub mod bar;
pub mod log;
pub mod replay;
pub mod simulate;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use crate::features::Database;
use crate::ids::{BarIndex, SegmentId};
use crate::music::MusicAnalysis;
use crate::render::poses::{self, Poses};
use crate::search::{Round, SearchSettings, Session};
use crate::synthesis::{Dance, Plan, SynthesisSettings};
use bar::{BarSearch, Exhausted, Proposal};
use log::{Event, JunctionLine, LogWriter, Verdict};

/// What every song of one server shares: the database, the settings, the segments a dance may
/// use, the decoded source frames and the learned feedback's feature bank. Built once; a server
/// with a folder of songs (or uploads) makes each [`Song`] on the one library.
pub struct Library {
    pub db: Database,
    pub search: SearchSettings,
    pub synthesis: SynthesisSettings,
    /// Segments the search may show and synthesis may use (one skeleton, the dance's role).
    pub allowed: Vec<bool>,
    /// The database's source frames decoded once for every assembly of every session.
    pub decoded: crate::synthesis::assemble::DecodedTakes,
    /// The feature bank the learned feedback learns over (`search.feedback = "learned"`).
    pub bank: Option<Arc<crate::search::bank::FeatureBank>>,
}

/// What every session of one song shares: the library, the analysed music, and the dance with
/// nothing fixed (synthesized once).
pub struct Song {
    pub library: Arc<Library>,
    /// The analysis the dance is made on: the detected grid, or as `grid` corrects it.
    pub music: MusicAnalysis,
    /// The person's correction of the detected beat grid (none by default).
    pub grid: crate::music::grid::GridCorrection,
    /// Each bar's RMS percentile among the song's bars (the music fit's query).
    pub percentile: Vec<f64>,
    /// The dance with nothing fixed, where every session starts (synthesized once).
    initial: (Plan, Arc<Vec<Poses>>),
    /// Candidate previews (a segment on a bar's beats, each dancer), built once for every
    /// session ([`Song::preview`]).
    previews: std::sync::Mutex<std::collections::HashMap<(SegmentId, BarIndex), Arc<Vec<Poses>>>>,
}

/// Previews a song keeps at most (past it the cache starts again: a few MB).
const PREVIEWS_KEPT: usize = 2048;

/// Why a song's shared state cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum SongError {
    #[error(transparent)]
    Synthesis(#[from] crate::synthesis::SynthesisError),
    /// The learned feedback's feature bank.
    #[error("the feature bank: {0}")]
    Bank(#[from] crate::search::SearchError),
}

/// At most this much memory for [`Library::decoded`] (the full CMU salsa set takes about 100 MB;
/// takes past the budget are decoded at each assembly, as without the cache).
pub const DECODED_BUDGET_BYTES: usize = 512 << 20;

impl Library {
    pub fn new(db: Database, search: SearchSettings, synthesis: SynthesisSettings) -> Result<Library, SongError> {
        let allowed = crate::synthesis::allowed_segments(&db, &BTreeMap::new(), synthesis.role)?;
        let decoded = crate::synthesis::assemble::DecodedTakes::new(&db, DECODED_BUDGET_BYTES);
        decoded.warm(&db);
        tracing::info!(
            "{}: source frames decoded once for every assembly: {:.0} MB",
            db.name,
            decoded.used_bytes() as f64 / 1e6
        );
        let bank = match search.feedback {
            crate::search::FeedbackKind::Learned => Some(crate::search::bank::bank_for(&db, &allowed)?),
            crate::search::FeedbackKind::Rocchio => None,
        };
        Ok(Library { db, search, synthesis, allowed, decoded, bank })
    }
}

impl Song {
    /// A song on a library: its bars' percentiles and its dance with nothing fixed.
    pub fn new(library: Arc<Library>, music: MusicAnalysis) -> Result<Song, SongError> {
        let rms: Vec<f64> = music.bars.iter().map(|b| b.rms_mean).collect();
        let percentile = crate::features::percentiles(&rms);
        let l = &library;
        let (plan, poses) = page_dance(&l.db, &music, &l.synthesis, &BTreeMap::new(), &Default::default(), &l.decoded)?;
        let initial = (plan, Arc::new(poses));
        Ok(Song { library, music, grid: Default::default(), percentile, initial, previews: Default::default() })
    }

    /// The song on a corrected beat grid ([`crate::music::grid::apply`]): its own bars and its
    /// own dance with nothing fixed, the same audio.
    pub fn with_grid(
        library: Arc<Library>,
        detected: &MusicAnalysis,
        grid: crate::music::grid::GridCorrection,
        beats_per_bar: usize,
    ) -> Result<Song, SongError> {
        let music = crate::music::grid::apply(detected, &grid, beats_per_bar);
        let mut song = Song::new(library, music)?;
        song.grid = grid;
        Ok(song)
    }

    /// A song on a library of its own (one song, as `choreo serve --music FILE` and the tests).
    pub fn standalone(
        db: Database,
        music: MusicAnalysis,
        search: SearchSettings,
        synthesis: SynthesisSettings,
    ) -> Result<Song, SongError> {
        Song::new(Arc::new(Library::new(db, search, synthesis)?), music)
    }

    /// A candidate's preview: the segment alone on the bar's beats at the page's rate, as the
    /// page's dance is drawn (both partners of a couple segment in a couple dance). Kept for
    /// every session of the song.
    pub fn preview(
        &self,
        bar: BarIndex,
        segment: SegmentId,
    ) -> Result<Arc<Vec<Poses>>, crate::synthesis::SynthesisError> {
        let key = (segment, bar);
        if let Some(p) = self.previews.lock().unwrap_or_else(|p| p.into_inner()).get(&key) {
            return Ok(p.clone());
        }
        let l = &self.library;
        let placements = [crate::synthesis::assemble::Placement {
            segment: segment.index(),
            bar_beats_s: self.music.bars[bar.index()].beats_s.clone(),
            mirrored: false,
        }];
        let fps = l.synthesis.output_fps.min(poses::PAGE_FPS);
        let dancers = if l.synthesis.role == crate::synthesis::role::RoleSetting::Couple {
            let (a, b) = crate::synthesis::assemble::assemble_points_couple(
                &l.db,
                &placements,
                &l.db.couple_partners(),
                fps,
                l.synthesis.blend_window_s,
                Some(&l.decoded),
            )?;
            poses::of_couple(&a, &b)
        } else {
            let d = crate::synthesis::assemble::assemble_points(
                &l.db,
                &placements,
                fps,
                l.synthesis.blend_window_s,
                Some(&l.decoded),
            )?;
            vec![poses::of_points(&d)]
        };
        let dancers = Arc::new(dancers);
        let mut kept = self.previews.lock().unwrap_or_else(|p| p.into_inner());
        if kept.len() >= PREVIEWS_KEPT {
            kept.clear();
        }
        kept.insert(key, dancers.clone());
        Ok(dancers)
    }

    /// The dance the page shows for the fixed bars, some mirrored ([`page_dance`]).
    pub fn synthesize(
        &self,
        fixed: &BTreeMap<BarIndex, SegmentId>,
        mirrored: &crate::synthesis::MirroredBars,
    ) -> Result<(Plan, Vec<Poses>), crate::synthesis::SynthesisError> {
        page_dance(&self.library.db, &self.music, &self.library.synthesis, fixed, mirrored, &self.library.decoded)
    }

    /// A plan's dance at the output frame rate (`synthesis.output_fps`), for export.
    pub fn full_rate(&self, plan: &Plan) -> Result<Dance, crate::synthesis::SynthesisError> {
        crate::synthesis::assemble::assemble_with(
            &self.library.db,
            &crate::synthesis::placements(plan, &self.music),
            self.library.synthesis.output_fps,
            self.library.synthesis.blend_window_s,
            Some(&self.library.decoded),
        )
    }

    /// A plan's dancers at the output frame rate, for export: the dance, or for a couple plan
    /// (`role = "couple"`) the leader and the follower, with the same frames.
    pub fn full_rate_dancers(&self, plan: &Plan) -> Result<Vec<Dance>, crate::synthesis::SynthesisError> {
        if plan.role != crate::synthesis::role::DanceRole::Couple.name() {
            return Ok(vec![self.full_rate(plan)?]);
        }
        let l = &self.library;
        let (lead, follow) = crate::synthesis::assemble::assemble_couple(
            &l.db,
            &crate::synthesis::placements(plan, &self.music),
            &l.db.couple_partners(),
            l.synthesis.output_fps,
            l.synthesis.blend_window_s,
            Some(&l.decoded),
        )?;
        Ok(vec![lead, follow])
    }

    /// A new bar search on this song ([`BarSearch`]: round 0 not yet shown).
    fn bar_session(&'static self, bar: BarIndex) -> Session<'static> {
        let mut session = Session::new(self.library.db.features(), &self.library.search, self.percentile[bar.index()]);
        if let Some(bank) = &self.library.bank {
            session = session.with_learner(bank.clone());
        }
        session.restrict(&self.library.allowed);
        session
    }
}

/// The plan for the fixed bars and the poses the page draws (one dancer, or a couple's two),
/// assembled at the page's frame rate ([`poses::PAGE_FPS`], or the output rate where that is
/// lower) straight to points ([`crate::synthesis::assemble::assemble_points`]): the motion the
/// export assembles from the same plan at the output rate ([`Song::full_rate_dancers`]), in a
/// fraction of the time.
fn page_dance(
    db: &Database,
    music: &MusicAnalysis,
    settings: &SynthesisSettings,
    fixed: &crate::synthesis::FixedBars,
    mirrored: &crate::synthesis::MirroredBars,
    decoded: &crate::synthesis::assemble::DecodedTakes,
) -> Result<(Plan, Vec<Poses>), crate::synthesis::SynthesisError> {
    let plan = crate::synthesis::plan_mirrored(db, music, fixed, mirrored, settings)?;
    let placements = crate::synthesis::placements(&plan, music);
    let fps = settings.output_fps.min(poses::PAGE_FPS);
    if plan.role == crate::synthesis::role::DanceRole::Couple.name() {
        let (a, b) = crate::synthesis::assemble::assemble_points_couple(
            db,
            &placements,
            &db.couple_partners(),
            fps,
            settings.blend_window_s,
            Some(decoded),
        )?;
        return Ok((plan, poses::of_couple(&a, &b)));
    }
    let points =
        crate::synthesis::assemble::assemble_points(db, &placements, fps, settings.blend_window_s, Some(decoded))?;
    Ok((plan, vec![poses::of_points(&points)]))
}

/// A step that cannot be carried out, in words a person can act on (the server answers 4xx),
/// or a log that cannot be written (the machine's failure: 500).
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error("bar {bar} does not exist (the song has {bars} bars, 0 to {})", bars.saturating_sub(1))]
    NoSuchBar { bar: BarIndex, bars: usize },
    #[error("segment {segment} does not exist (the database has {segments} segments, 0 to {})", segments.saturating_sub(1))]
    NoSuchSegment { segment: SegmentId, segments: usize },
    #[error("segment {segment} cannot be used in this dance (another skeleton or count)")]
    NotAllowed { segment: SegmentId },
    #[error("bar {bar} has no search open: ask for its candidates first")]
    NotOpen { bar: BarIndex },
    #[error("segment {segment} is not one of bar {bar}'s candidates in round {round}")]
    NotACandidate { bar: BarIndex, round: usize, segment: SegmentId },
    #[error("bar {bar} is not fixed")]
    NotFixed { bar: BarIndex },
    #[error("cannot repeat {bars} bars from bar {from} at bar {to}: the song has {of} bars")]
    BadRepeat { from: BarIndex, to: BarIndex, bars: usize, of: usize },
    #[error("segment {segment} is already {} bar {bar}'s shortlist", if *keep { "on" } else { "off" })]
    Shortlisted { bar: BarIndex, segment: SegmentId, keep: bool },
    #[error("bar {bar}: every segment has been shown; no more candidates")]
    Exhausted { bar: BarIndex },
    #[error("nothing to undo")]
    NothingToUndo,
    #[error("nothing to redo")]
    NothingToRedo,
    #[error("synthesis failed: {0}")]
    Synthesis(String),
    /// The step's log lines could not be written: the step was not taken (and, where
    /// `not_put_back` says why, the session could not be rebuilt as it was either).
    #[error("the session log {} cannot be written: {source}{}", path.display(),
        not_put_back.as_ref().map(|r| format!("; and the session could not be put back as it was: {r}")).unwrap_or_default())]
    Log {
        path: PathBuf,
        #[source]
        source: std::io::Error,
        not_put_back: Option<String>,
    },
}

impl StepError {
    /// Whether the request was at fault (4xx) rather than the machine (a log, 500).
    pub fn is_request_error(&self) -> bool {
        !matches!(self, StepError::Log { .. })
    }
}

/// Why a session cannot be resumed from its log.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error(transparent)]
    Log(#[from] log::LogError),
    #[error("{}: cannot reopen the log to go on: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: cannot resume this session here: {what}", path.display())]
    Other { path: PathBuf, what: String },
}

/// What a person can do to a session: every change goes through [`Authoring::step`].
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Open a bar's search (round 0 shown); opening is not a step undo takes back.
    Open { bar: BarIndex },
    /// Like, reject or clear a verdict on a candidate of the bar's open round.
    Judge { bar: BarIndex, segment: SegmentId, verdict: Verdict },
    /// Close the bar's open round with its verdicts (relevance feedback) and show the next.
    More { bar: BarIndex },
    /// Fix a segment on a bar and synthesize the free bars again.
    Fix { bar: BarIndex, segment: SegmentId },
    /// Give a fixed bar back to synthesis.
    Free { bar: BarIndex },
    /// Keep a segment on a bar's shortlist (`keep`), or take it off: the bar keeps it across
    /// rounds, and a person fixes from it.
    Shortlist { bar: BarIndex, segment: SegmentId, keep: bool },
    /// Copy `bars` bars from `from` onto `to` (a phrase danced again): each target bar is fixed
    /// with the segment its source bar has now (mirrored where it is), and the free bars are
    /// synthesized again.
    Repeat { from: BarIndex, to: BarIndex, bars: usize },
    /// Mirror the bar's segment left-right, or take the mirror off a mirrored bar: the bar is
    /// fixed with the segment it has now, and the free bars are synthesized again around the
    /// mirrored motion ([`crate::synthesis::mirrored`]).
    Mirror { bar: BarIndex },
    /// Take back the last step.
    Undo,
    /// Take the last step undone again.
    Redo,
}

/// A step a person took (what undo takes back and redo takes again).
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    Judge {
        bar: BarIndex,
        segment: SegmentId,
        verdict: Verdict,
    },
    More {
        bar: BarIndex,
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
    /// The segments as they stood at the source bars when the step was taken (so that taking
    /// it again, or rebuilding it, fixes the same), and the target bars that are mirrored
    /// because their source bars were.
    Repeat {
        from: BarIndex,
        to: BarIndex,
        segments: Vec<SegmentId>,
        mirrored: Vec<BarIndex>,
    },
    /// The segment as it stood on the bar, mirrored (`on`) or not.
    Mirror {
        bar: BarIndex,
        segment: SegmentId,
        on: bool,
    },
}

impl Step {
    /// Whether the step changes the fixed bars (and so the dance).
    fn synthesizes(&self) -> bool {
        matches!(self, Step::Fix { .. } | Step::Free { .. } | Step::Repeat { .. } | Step::Mirror { .. })
    }
}

/// What a step did: the seqs of the log lines it wrote, and whether the dance changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Outcome {
    pub lines: Vec<u64>,
    pub dance_changed: bool,
}

/// A bar's search on this song with round 0 shown (the song's session for the bar).
fn bar_search_on(song: &'static Song, bar: BarIndex) -> Result<BarSearch<'static>, StepError> {
    BarSearch::start(song.bar_session(bar), &song.library.search, Proposal::Own)
        .map_err(|Exhausted| StepError::Exhausted { bar })
}

/// One person's session.
pub struct Authoring {
    song: &'static Song,
    /// Bars whose search has been opened, in order (opening is not a step: it stays).
    opened: Vec<BarIndex>,
    pub bars: BTreeMap<BarIndex, BarSearch<'static>>,
    pub fixed: BTreeMap<BarIndex, SegmentId>,
    /// The fixed bars danced mirrored left-right.
    pub mirrored: crate::synthesis::MirroredBars,
    /// Each bar's shortlist, in the order its segments were kept.
    pub shortlist: BTreeMap<BarIndex, Vec<SegmentId>>,
    pub plan: Plan,
    /// The plan's dancers as the page draws them (one, or a couple's two).
    pub poses: Arc<Vec<Poses>>,
    /// The steps taken (with the seq of the log line that recorded each).
    steps: Vec<(Step, u64)>,
    /// The steps undone since the last new step, latest last (what redo takes again).
    undone: Vec<Step>,
    /// Bumped at every change of the dance.
    pub version: u64,
}

impl Authoring {
    /// A session on the song: the whole dance synthesized with nothing fixed (Fig. 1 step 2;
    /// the same for every session, so synthesized once per song).
    pub fn new(song: &'static Song) -> Authoring {
        let (plan, poses) = song.initial.clone();
        Authoring {
            song,
            opened: Vec::new(),
            bars: BTreeMap::new(),
            fixed: BTreeMap::new(),
            mirrored: Default::default(),
            shortlist: BTreeMap::new(),
            plan,
            poses,
            steps: Vec::new(),
            undone: Vec::new(),
            version: 0,
        }
    }

    /// A new session whose log starts at `log`: its start line (what it runs on: the
    /// database's and the song's content hashes, the settings) and the first dance's line.
    pub fn begin(song: &'static Song, id: &str, music: &str, log: &mut LogWriter) -> Result<Authoring, StepError> {
        let t0 = std::time::Instant::now();
        let auth = Authoring::new(song);
        let start = log::StartLine {
            format: log::LOG_FORMAT,
            session: id.to_string(),
            db_name: song.library.db.name.clone(),
            db_key: song.library.db.key.clone(),
            segments: song.library.db.segments.len(),
            music: music.to_string(),
            music_hash: song.music.content_hash.clone(),
            grid: song.grid.clone(),
            bars: song.music.bars.len(),
            search: song.library.search.clone(),
            synthesis: song.library.synthesis.clone(),
            version: env!("CARGO_PKG_VERSION").to_string(),
        };
        let path = log.path().to_path_buf();
        let failed = |source| StepError::Log { path, source, not_put_back: None };
        let synthesis = auth.synthesis_event(t0);
        log.append(Event::Start(Box::new(start))).and_then(|_| log.append(synthesis)).map_err(failed)?;
        Ok(auth)
    }

    /// The session a log records, rebuilt exactly as it stood (every step and undo in the
    /// log's order; the search's determinism shows the same rounds), with its log reopened to
    /// go on. A log of another database, song or settings is refused (its ids and rounds would
    /// mean something else), as is one whose rounds this song does not show again.
    pub fn resume(song: &'static Song, path: &std::path::Path) -> Result<(Authoring, LogWriter), ResumeError> {
        let read = log::read_log(path)?;
        let st = &read.start;
        let refuse = |what: String| ResumeError::Other { path: path.to_path_buf(), what };
        if st.db_key != song.library.db.key || st.segments != song.library.db.segments.len() {
            return Err(refuse(format!(
                "the session ran on another database ({}, key {}; this server has {}, key {})",
                st.db_name, st.db_key, song.library.db.name, song.library.db.key
            )));
        }
        if st.music_hash != song.music.content_hash {
            return Err(refuse(format!(
                "the session ran on another song ({}, content hash {}; this server's is {})",
                st.music, st.music_hash, song.music.content_hash
            )));
        }
        if st.grid != song.grid {
            return Err(refuse(format!(
                "the session ran on another beat grid ({:?}; this song's is {:?})",
                st.grid.key(),
                song.grid.key()
            )));
        }
        if st.search != song.library.search || st.synthesis != song.library.synthesis {
            return Err(refuse("the session ran under other search or synthesis settings".into()));
        }
        let mut auth = Authoring::new(song);
        // Format 4 says which step is a redo (a `redo` line before it); older logs are read as
        // they were written: a step equal to the last one undone is its redo.
        let marks_redos = st.format >= 4;
        let mut redo_next = false;
        for line in &read.lines {
            let at = |e: StepError| refuse(format!("line {} (seq {}): {e}", line.seq + 1, line.seq));
            let step = match &line.event {
                Event::Shown { bar, round } if !auth.bars.contains_key(bar) => {
                    auth.open(*bar).map_err(at)?;
                    if auth.bars[bar].open.candidates != round.candidates {
                        return Err(refuse(format!("bar {bar}: the log's round 0 is not what this session shows")));
                    }
                    continue;
                }
                Event::Judge { bar, segment, verdict, .. } => {
                    Step::Judge { bar: *bar, segment: *segment, verdict: *verdict }
                }
                Event::More { bar, .. } => Step::More { bar: *bar },
                Event::Fix { bar, segment } => Step::Fix { bar: *bar, segment: *segment },
                Event::Free { bar } => Step::Free { bar: *bar },
                Event::Shortlist { bar, segment, keep } => {
                    Step::Shortlist { bar: *bar, segment: *segment, keep: *keep }
                }
                Event::Repeat { from, to, segments, mirrored } => {
                    Step::Repeat { from: *from, to: *to, segments: segments.clone(), mirrored: mirrored.clone() }
                }
                Event::Mirror { bar, segment, on } => Step::Mirror { bar: *bar, segment: *segment, on: *on },
                Event::Undo { undoes } => {
                    let Some((last, seq)) = auth.steps.pop() else {
                        return Err(at(StepError::NothingToUndo));
                    };
                    if seq != *undoes {
                        return Err(refuse(format!(
                            "seq {}: undoes seq {undoes}, but the last step is seq {seq}",
                            line.seq
                        )));
                    }
                    auth.undone.push(last);
                    auth.rebuild(false).map_err(at)?;
                    continue;
                }
                Event::Redo => {
                    redo_next = true;
                    continue;
                }
                _ => continue,
            };
            let redo = match marks_redos {
                true => std::mem::take(&mut redo_next),
                false => auth.undone.last() == Some(&step),
            };
            if redo && auth.undone.last() != Some(&step) {
                return Err(refuse(format!("seq {}: a redo of a step that was not the last undone", line.seq)));
            }
            // The dance is synthesized once, at the end.
            if step.synthesizes() {
                auth.place(&step).map_err(at)?;
            } else {
                auth.apply(&step).map_err(at)?;
            }
            auth.steps.push((step, line.seq));
            if redo {
                auth.undone.pop();
            } else {
                auth.undone.clear();
            }
        }
        if !auth.fixed.is_empty() {
            auth.resynthesize().map_err(|e| refuse(e.to_string()))?;
        }
        let (next_seq, last_t_ms) = read.lines.last().map_or((0, 0.0), |l| (l.seq + 1, l.t_ms));
        let writer = LogWriter::reopen(path, next_seq, read.whole_len, last_t_ms)
            .map_err(|source| ResumeError::Io { path: path.to_path_buf(), source })?;
        Ok((auth, writer))
    }

    pub fn song(&self) -> &'static Song {
        self.song
    }

    pub fn can_undo(&self) -> bool {
        !self.steps.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.undone.is_empty()
    }

    /// The one way a session changes: carries out `action`, writes its log lines (each synced)
    /// and returns what it did, all or nothing. If a line cannot be written, the lines already
    /// written are taken back out of the log and the step out of the session (rebuilt from the
    /// steps before it), so the session stays what its log says.
    pub fn step(&mut self, log: &mut LogWriter, action: Action) -> Result<Outcome, StepError> {
        match action {
            Action::Open { bar } => self.logged_open(log, bar),
            Action::Judge { bar, segment, verdict } => {
                self.logged_step(log, Step::Judge { bar, segment, verdict }, true)
            }
            Action::More { bar } => self.logged_step(log, Step::More { bar }, true),
            Action::Fix { bar, segment } => self.logged_step(log, Step::Fix { bar, segment }, true),
            Action::Free { bar } => self.logged_step(log, Step::Free { bar }, true),
            Action::Shortlist { bar, segment, keep } => {
                self.logged_step(log, Step::Shortlist { bar, segment, keep }, true)
            }
            Action::Repeat { from, to, bars } => {
                self.check_repeat(from, to, bars)?;
                let source = &self.plan.bars[from.index()..from.index() + bars];
                let segments = source.iter().map(|b| SegmentId(b.segment)).collect::<Vec<_>>();
                let mirrored = (0..bars).filter(|&k| source[k].mirrored).map(|k| BarIndex(to.index() + k)).collect();
                self.logged_step(log, Step::Repeat { from, to, segments, mirrored }, true)
            }
            Action::Mirror { bar } => {
                self.check_bar(bar)?;
                let segment = SegmentId(self.plan.bars[bar.index()].segment);
                let on = !self.mirrored.contains(&bar);
                self.logged_step(log, Step::Mirror { bar, segment, on }, true)
            }
            Action::Undo => self.logged_undo(log),
            Action::Redo => {
                let step = self.undone.last().cloned().ok_or(StepError::NothingToRedo)?;
                // A `redo` line, then the step's own: all or nothing.
                let mark = log.mark();
                let seq = log.append(Event::Redo).map_err(|source| {
                    tracing::error!("{}: {source}", log.path().display());
                    StepError::Log { path: log.path().to_path_buf(), source, not_put_back: None }
                })?;
                match self.logged_step(log, step, false) {
                    Ok(mut outcome) => {
                        outcome.lines.insert(0, seq);
                        self.undone.pop();
                        Ok(outcome)
                    }
                    Err(e) => {
                        take_back(log, mark);
                        Err(e)
                    }
                }
            }
        }
    }

    /// Whether `bars` bars from `from` fit, and fit again at `to`.
    fn check_repeat(&self, from: BarIndex, to: BarIndex, bars: usize) -> Result<(), StepError> {
        let of = self.song.music.bars.len();
        let fits = |b: BarIndex| b.index().checked_add(bars).is_some_and(|end| end <= of);
        if bars == 0 || !fits(from) || !fits(to) {
            return Err(StepError::BadRepeat { from, to, bars, of });
        }
        Ok(())
    }

    fn check_bar(&self, bar: BarIndex) -> Result<(), StepError> {
        let bars = self.song.music.bars.len();
        if bar.index() >= bars { Err(StepError::NoSuchBar { bar, bars }) } else { Ok(()) }
    }

    fn check_segment(&self, segment: SegmentId) -> Result<(), StepError> {
        let segments = self.song.library.db.segments.len();
        if segment.index() >= segments {
            return Err(StepError::NoSuchSegment { segment, segments });
        }
        if !self.song.library.allowed[segment.index()] {
            return Err(StepError::NotAllowed { segment });
        }
        Ok(())
    }

    /// Opens the search on a bar (round 0 shown) if it is not open; returns the round newly
    /// shown, if any (for the log).
    fn open(&mut self, bar: BarIndex) -> Result<Option<Round>, StepError> {
        self.check_bar(bar)?;
        if self.bars.contains_key(&bar) {
            return Ok(None);
        }
        let search = bar_search_on(self.song, bar)?;
        let open = search.open.clone();
        self.bars.insert(bar, search);
        self.opened.push(bar);
        Ok(Some(open))
    }

    fn bar_search(&mut self, bar: BarIndex) -> Result<&mut BarSearch<'static>, StepError> {
        self.check_bar(bar)?;
        self.bars.get_mut(&bar).ok_or(StepError::NotOpen { bar })
    }

    /// A like, reject or cleared verdict on a candidate of the bar's open round. Returns the
    /// round it applies to.
    fn judge(&mut self, bar: BarIndex, segment: SegmentId, verdict: Verdict) -> Result<usize, StepError> {
        let segments = self.song.library.db.segments.len();
        if segment.index() >= segments {
            return Err(StepError::NoSuchSegment { segment, segments });
        }
        let b = self.bar_search(bar)?;
        match b.judge(segment, verdict) {
            true => Ok(b.open.round),
            false => Err(StepError::NotACandidate { bar, round: b.open.round, segment }),
        }
    }

    /// Closes the bar's open round with its verdicts (relevance feedback) and shows the next;
    /// returns the closed round (with its likes and rejections) and the new one.
    fn more(&mut self, bar: BarIndex) -> Result<(Round, Round), StepError> {
        let settings = &self.song.library.search;
        let b = self.bar_search(bar)?;
        let (liked, rejected) = (b.with_verdict(Verdict::Like), b.with_verdict(Verdict::Reject));
        let closed =
            b.close(settings, liked, rejected, Proposal::Own).map_err(|Exhausted| StepError::Exhausted { bar })?;
        Ok((closed.clone(), b.open.clone()))
    }

    /// Changes the fixed bars as a step that synthesizes says (fix, free, repeat, mirror),
    /// checked, without synthesizing: what a step does to the bars, whether it is taken now,
    /// again, or rebuilt from a log. A fixed bar's new segment is not mirrored unless the step
    /// says so; a freed bar is not mirrored.
    fn place(&mut self, step: &Step) -> Result<(), StepError> {
        match *step {
            Step::Fix { bar, segment } => {
                self.check_bar(bar)?;
                self.check_segment(segment)?;
                self.fixed.insert(bar, segment);
                self.mirrored.remove(&bar);
            }
            Step::Free { bar } => {
                self.check_bar(bar)?;
                self.fixed.remove(&bar).ok_or(StepError::NotFixed { bar })?;
                self.mirrored.remove(&bar);
            }
            Step::Repeat { from, to, ref segments, ref mirrored } => {
                let bars = segments.len();
                self.check_repeat(from, to, bars)?;
                if mirrored.iter().any(|b| b.index() < to.index() || b.index() >= to.index() + bars) {
                    return Err(StepError::BadRepeat { from, to, bars, of: self.song.music.bars.len() });
                }
                for &s in segments {
                    self.check_segment(s)?;
                }
                for (k, &s) in segments.iter().enumerate() {
                    let bar = BarIndex(to.index() + k);
                    self.fixed.insert(bar, s);
                    match mirrored.contains(&bar) {
                        true => self.mirrored.insert(bar),
                        false => self.mirrored.remove(&bar),
                    };
                }
            }
            Step::Mirror { bar, segment, on } => {
                self.check_bar(bar)?;
                self.check_segment(segment)?;
                self.fixed.insert(bar, segment);
                match on {
                    true => self.mirrored.insert(bar),
                    false => self.mirrored.remove(&bar),
                };
            }
            Step::Judge { .. } | Step::More { .. } | Step::Shortlist { .. } => {}
        }
        Ok(())
    }

    /// [`Authoring::place`], then the free bars synthesized again (Fig. 1 steps 1, 4, 5): all
    /// or nothing.
    fn placed(&mut self, step: &Step) -> Result<(), StepError> {
        let before = (self.fixed.clone(), self.mirrored.clone());
        let done = self.place(step).and_then(|()| self.resynthesize());
        if done.is_err() {
            (self.fixed, self.mirrored) = before;
        }
        done
    }

    /// Keeps a segment on a bar's shortlist, or takes it off.
    fn keep(&mut self, bar: BarIndex, segment: SegmentId, keep: bool) -> Result<(), StepError> {
        self.check_bar(bar)?;
        self.check_segment(segment)?;
        let list = self.shortlist.entry(bar).or_default();
        let at = list.iter().position(|&s| s == segment);
        match (keep, at) {
            (true, None) => list.push(segment),
            (false, Some(i)) => {
                list.remove(i);
            }
            _ => return Err(StepError::Shortlisted { bar, segment, keep }),
        }
        if list.is_empty() {
            self.shortlist.remove(&bar);
        }
        Ok(())
    }

    /// Synthesizes the free bars around the fixed ones.
    fn resynthesize(&mut self) -> Result<(), StepError> {
        let song = self.song;
        let (plan, poses) =
            song.synthesize(&self.fixed, &self.mirrored).map_err(|e| StepError::Synthesis(e.to_string()))?;
        self.plan = plan;
        self.poses = Arc::new(poses);
        self.version += 1;
        Ok(())
    }

    /// Applies a step (already checked, or taken from a valid history); returns its events.
    fn apply(&mut self, step: &Step) -> Result<Vec<Event>, StepError> {
        let mut events = Vec::new();
        match *step {
            Step::Judge { bar, segment, verdict } => {
                let round = self.judge(bar, segment, verdict)?;
                events.push(Event::Judge { bar, round, segment, verdict });
            }
            Step::More { bar } => {
                let (closed, next) = self.more(bar)?;
                events.push(Event::More { bar, round: closed.round, liked: closed.liked, rejected: closed.rejected });
                events.push(Event::Shown { bar, round: next });
            }
            Step::Fix { bar, segment } => {
                self.placed(step)?;
                events.push(Event::Fix { bar, segment });
            }
            Step::Free { bar } => {
                self.placed(step)?;
                events.push(Event::Free { bar });
            }
            Step::Shortlist { bar, segment, keep } => {
                self.keep(bar, segment, keep)?;
                events.push(Event::Shortlist { bar, segment, keep });
            }
            Step::Repeat { from, to, ref segments, ref mirrored } => {
                self.placed(step)?;
                events.push(Event::Repeat { from, to, segments: segments.clone(), mirrored: mirrored.clone() });
            }
            Step::Mirror { bar, segment, on } => {
                self.placed(step)?;
                events.push(Event::Mirror { bar, segment, on });
            }
        }
        Ok(events)
    }

    /// The `synthesis` line after a change of the dance.
    fn synthesis_event(&self, t0: std::time::Instant) -> Event {
        Event::Synthesis {
            fixed: self.fixed.iter().map(|(b, s)| (*b, *s)).collect(),
            mean_s_seg: self.plan.mean_s_seg,
            server_ms: t0.elapsed().as_secs_f64() * 1e3,
            junctions: self.junctions(),
        }
    }

    /// Applies a step, logs what it did (synced), and remembers it for undo: all or nothing.
    /// A new step (`fresh`) forgets what redo could take again.
    fn logged_step(&mut self, log: &mut LogWriter, step: Step, fresh: bool) -> Result<Outcome, StepError> {
        let t0 = std::time::Instant::now();
        let mark = log.mark();
        let events = self.apply(&step)?;
        let synthesized = step.synthesizes();
        let mut lines = Vec::new();
        let written = events.into_iter().try_for_each(|e| log.append(e).map(|seq| lines.push(seq)));
        let written = written.and_then(|()| {
            if synthesized { log.append(self.synthesis_event(t0)).map(|seq| lines.push(seq)) } else { Ok(()) }
        });
        match written {
            Ok(()) => {
                self.steps.push((step, lines[0]));
                if fresh {
                    self.undone.clear();
                }
                Ok(Outcome { lines, dance_changed: synthesized })
            }
            Err(e) => {
                take_back(log, mark);
                Err(self.log_failed(log, e, synthesized))
            }
        }
    }

    /// The error for a step its log could not record, once the session is rebuilt without it.
    fn log_failed(&mut self, log: &LogWriter, source: std::io::Error, synthesize: bool) -> StepError {
        tracing::error!("{}: {source}", log.path().display());
        let not_put_back = self.rebuild(synthesize).err().map(|r| r.to_string());
        StepError::Log { path: log.path().to_path_buf(), source, not_put_back }
    }

    /// Opens a bar's search and logs the round shown; a round that cannot be logged is not kept.
    fn logged_open(&mut self, log: &mut LogWriter, bar: BarIndex) -> Result<Outcome, StepError> {
        let Some(round) = self.open(bar)? else { return Ok(Outcome::default()) };
        match log.append(Event::Shown { bar, round }) {
            Ok(seq) => Ok(Outcome { lines: vec![seq], dance_changed: false }),
            Err(source) => {
                // No step can concern a bar not yet open, and a fix lives in `fixed`, not in
                // the bar's search: forgetting the bar puts the session back as it was.
                self.bars.remove(&bar);
                self.opened.retain(|&b| b != bar);
                tracing::error!("{}: {source}", log.path().display());
                Err(StepError::Log { path: log.path().to_path_buf(), source, not_put_back: None })
            }
        }
    }

    /// Undoes the last step and logs it, all or nothing: if the log cannot say so, the step is
    /// put back (and the log as it was).
    fn logged_undo(&mut self, log: &mut LogWriter) -> Result<Outcome, StepError> {
        let t0 = std::time::Instant::now();
        let version = self.version;
        let mark = log.mark();
        let Some((last, seq)) = self.steps.pop() else { return Err(StepError::NothingToUndo) };
        if let Err(e) = self.rebuild(last.synthesizes()) {
            self.steps.push((last, seq));
            return Err(e);
        }
        let mut lines = Vec::new();
        let written = log.append(Event::Undo { undoes: seq }).map(|s| lines.push(s)).and_then(|()| {
            if self.version != version { log.append(self.synthesis_event(t0)).map(|s| lines.push(s)) } else { Ok(()) }
        });
        if let Err(e) = written {
            take_back(log, mark);
            let synthesize = last.synthesizes();
            self.steps.push((last, seq));
            return Err(self.log_failed(log, e, synthesize));
        }
        self.undone.push(last);
        Ok(Outcome { lines, dance_changed: self.version != version })
    }

    /// Rebuilds the state from the steps kept: every opened bar's first round, then every
    /// step in order, and one synthesis at the end if `synthesize` (the search's determinism
    /// makes this exact). What undo does, and what takes back a step its log could not record.
    fn rebuild(&mut self, synthesize: bool) -> Result<(), StepError> {
        let song = self.song;
        let mut bars = BTreeMap::new();
        for &bar in &self.opened {
            bars.insert(bar, bar_search_on(song, bar)?);
        }
        self.bars = bars;
        self.fixed.clear();
        self.mirrored.clear();
        self.shortlist.clear();
        let steps = std::mem::take(&mut self.steps);
        let replayed = steps.iter().try_for_each(|(step, _)| match step.synthesizes() {
            true => self.place(step),
            false => self.apply(step).map(drop),
        });
        // The history stays whatever the replay met.
        self.steps = steps;
        replayed?;
        if synthesize {
            self.resynthesize()?;
        }
        Ok(())
    }

    /// The dance per bar, in the junctions table's fields.
    pub fn junctions(&self) -> Vec<JunctionLine> {
        let db = &self.song.library.db;
        self.plan
            .bars
            .iter()
            .enumerate()
            .map(|(k, b)| JunctionLine {
                bar: BarIndex(b.bar),
                segment: SegmentId(b.segment),
                fixed: b.fixed,
                s_seg: b.s_seg,
                cost: b.cost,
                // Played back: the previous bar's true successor, on the same side.
                successor: (k > 0).then(|| {
                    let a = &self.plan.bars[k - 1];
                    db.true_successor(a.segment) == Some(b.segment) && a.mirrored == b.mirrored
                }),
                warp: b.warp,
                mirrored: b.mirrored,
            })
            .collect()
    }
}

/// Takes a failed step's lines back out of its log (what cannot be is said in the server's log).
fn take_back(log: &mut LogWriter, mark: log::Mark) {
    if let Err(t) = log.rollback(mark) {
        tracing::error!("{}: cannot take a failed step's lines back out: {t}", log.path().display());
    }
}
