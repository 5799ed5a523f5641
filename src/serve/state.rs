//! One person's authoring session, without the web: the paper's Fig. 1 loop over the harness's
//! own search sessions ([`crate::search::Session`], the code the simulated users drive) and
//! synthesis ([`crate::synthesis::synthesize`]).
//!
//! The state is a list of steps (judge, more, fix, free) over a song; undo takes back the last
//! step by rebuilding the state from the steps before it, which the search's determinism makes
//! exact: the same steps show the same rounds.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::log::{Event, JunctionLine, Verdict};
use super::poses::Poses;
use crate::features::Database;
use crate::music::MusicAnalysis;
use crate::search::{Round, SearchSettings, Session};
use crate::synthesis::{Dance, Plan, SynthesisSettings};

/// What every session of one server shares: the database, the song, the settings.
pub struct Song {
    pub db: Database,
    pub music: MusicAnalysis,
    pub search: SearchSettings,
    pub synthesis: SynthesisSettings,
    /// Segments the search may show and synthesis may use (one skeleton).
    pub allowed: Vec<bool>,
    /// Each bar's RMS percentile among the song's bars (the music fit's query).
    pub percentile: Vec<f64>,
    /// The dance with nothing fixed, where every session starts (synthesized once).
    initial: (Plan, Arc<Poses>),
    /// The database's source frames decoded once for every assembly of every session.
    pub decoded: crate::synthesis::assemble::DecodedTakes,
}

/// At most this much memory for [`Song::decoded`] (the full CMU salsa set takes about 100 MB;
/// takes past the budget are decoded at each assembly, as without the cache).
pub const DECODED_BUDGET_BYTES: usize = 512 << 20;

impl Song {
    pub fn new(
        db: Database,
        music: MusicAnalysis,
        search: SearchSettings,
        synthesis: SynthesisSettings,
    ) -> Result<Song, crate::synthesis::SynthesisError> {
        let allowed = crate::synthesis::allowed_segments(&db, &BTreeMap::new())?;
        let rms: Vec<f64> = music.bars.iter().map(|b| b.rms_mean).collect();
        let percentile = crate::features::percentiles(&rms);
        let decoded = crate::synthesis::assemble::DecodedTakes::new(&db, DECODED_BUDGET_BYTES);
        decoded.warm(&db);
        tracing::info!(
            "{}: source frames decoded once for every assembly: {:.0} MB",
            db.name,
            decoded.used_bytes() as f64 / 1e6
        );
        let (plan, poses) = page_dance(&db, &music, &synthesis, &BTreeMap::new(), &decoded)?;
        Ok(Song { db, music, search, synthesis, allowed, percentile, initial: (plan, Arc::new(poses)), decoded })
    }

    /// The dance the page shows for the fixed bars ([`page_dance`]).
    pub fn synthesize(
        &self,
        fixed: &BTreeMap<usize, usize>,
    ) -> Result<(Plan, Poses), crate::synthesis::SynthesisError> {
        page_dance(&self.db, &self.music, &self.synthesis, fixed, &self.decoded)
    }

    /// A plan's dance at the output frame rate (`synthesis.output_fps`), for export.
    pub fn full_rate(&self, plan: &Plan) -> Result<Dance, crate::synthesis::SynthesisError> {
        crate::synthesis::assemble::assemble_with(
            &self.db,
            &crate::synthesis::placements(plan, &self.music),
            self.synthesis.output_fps,
            self.synthesis.blend_window_s,
            Some(&self.decoded),
        )
    }
}

/// The plan for the fixed bars and the poses the page draws, assembled at the page's frame
/// rate ([`super::poses::PAGE_FPS`], or the output rate where that is lower) straight to points
/// ([`crate::synthesis::assemble::assemble_points`]): the motion the export assembles from the
/// same plan at the output rate ([`Song::full_rate`]), in a fraction of the time.
fn page_dance(
    db: &Database,
    music: &MusicAnalysis,
    settings: &SynthesisSettings,
    fixed: &BTreeMap<usize, usize>,
    decoded: &crate::synthesis::assemble::DecodedTakes,
) -> Result<(Plan, Poses), crate::synthesis::SynthesisError> {
    let plan = crate::synthesis::plan(db, music, fixed, settings)?;
    let points = crate::synthesis::assemble::assemble_points(
        db,
        &crate::synthesis::placements(&plan, music),
        settings.output_fps.min(super::poses::PAGE_FPS),
        settings.blend_window_s,
        Some(decoded),
    )?;
    Ok((plan, super::poses::of_points(&points)))
}

/// A request that cannot be carried out, in words a person can act on (the server answers 4xx).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StepError {
    #[error("bar {bar} does not exist (the song has {bars} bars, 0 to {})", bars.saturating_sub(1))]
    NoSuchBar { bar: usize, bars: usize },
    #[error("segment {segment} does not exist (the database has {segments} segments, 0 to {})", segments.saturating_sub(1))]
    NoSuchSegment { segment: usize, segments: usize },
    #[error("segment {segment} cannot be used in this dance (another skeleton or count)")]
    NotAllowed { segment: usize },
    #[error("bar {bar} has no search open: ask for its candidates first")]
    NotOpen { bar: usize },
    #[error("segment {segment} is not one of bar {bar}'s candidates in round {round}")]
    NotACandidate { bar: usize, round: usize, segment: usize },
    #[error("bar {bar} is not fixed")]
    NotFixed { bar: usize },
    #[error("bar {bar}: every segment has been shown; no more candidates")]
    Exhausted { bar: usize },
    #[error("nothing to undo")]
    NothingToUndo,
    #[error("synthesis failed: {0}")]
    Synthesis(String),
}

/// A step a person took (what undo takes back).
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    Judge { bar: usize, segment: usize, verdict: Verdict },
    More { bar: usize },
    Fix { bar: usize, segment: usize },
    Free { bar: usize },
}

/// The search on one bar: the rounds closed so far and the open one.
pub struct BarSearch {
    session: Session<'static>,
    pub closed: Vec<Round>,
    /// The round on screen (liked and rejected empty: its verdicts are below).
    pub open: Round,
    /// Verdicts on the open round's candidates, by segment.
    pub verdicts: BTreeMap<usize, Verdict>,
}

/// One person's session.
pub struct Authoring {
    song: &'static Song,
    /// Bars whose search has been opened, in order (opening is not a step: it stays).
    opened: Vec<usize>,
    pub bars: BTreeMap<usize, BarSearch>,
    pub fixed: BTreeMap<usize, usize>,
    pub plan: Plan,
    /// The plan's dance as the page draws it.
    pub poses: Arc<Poses>,
    /// The steps taken (with the seq of the log line that recorded each).
    steps: Vec<(Step, u64)>,
    /// Bumped at every change of the dance.
    pub version: u64,
}

impl Authoring {
    /// A session on the song: the whole dance synthesized with nothing fixed (Fig. 1 step 2;
    /// the same for every session, so synthesized once per server).
    pub fn new(song: &'static Song) -> Authoring {
        let (plan, poses) = song.initial.clone();
        Authoring {
            song,
            opened: Vec::new(),
            bars: BTreeMap::new(),
            fixed: BTreeMap::new(),
            plan,
            poses,
            steps: Vec::new(),
            version: 0,
        }
    }

    pub fn song(&self) -> &'static Song {
        self.song
    }

    pub fn can_undo(&self) -> bool {
        !self.steps.is_empty()
    }

    fn check_bar(&self, bar: usize) -> Result<(), StepError> {
        let bars = self.song.music.bars.len();
        if bar >= bars { Err(StepError::NoSuchBar { bar, bars }) } else { Ok(()) }
    }

    fn check_segment(&self, segment: usize) -> Result<(), StepError> {
        let segments = self.song.db.segments.len();
        if segment >= segments {
            return Err(StepError::NoSuchSegment { segment, segments });
        }
        if !self.song.allowed[segment] {
            return Err(StepError::NotAllowed { segment });
        }
        Ok(())
    }

    /// Proposes a bar's next round with the harness's session and fills its shown fields.
    fn propose(session: &mut Session<'static>, settings: &SearchSettings, bar: usize) -> Result<Round, StepError> {
        let r = session.round();
        let (candidates, phi) = session.propose_with_spread();
        if candidates.is_empty() {
            return Err(StepError::Exhausted { bar });
        }
        let diversity = session.diversity(&candidates);
        let mean_rel = candidates.iter().map(|&c| session.rel()[c]).sum::<f64>() / candidates.len() as f64;
        Ok(Round {
            round: r,
            tau: settings.tau.at(r),
            rho: session.rho(),
            candidates,
            liked: vec![],
            rejected: vec![],
            diversity,
            mean_rel,
            best_target_d: None,
            target_found: None,
            hit: None,
            regret: None,
            regret_pct: None,
            phi,
        })
    }

    /// Opens the search on a bar (round 0 shown) if it is not open; returns the bar's search
    /// and the round newly shown, if any (for the log).
    pub fn open(&mut self, bar: usize) -> Result<Option<Round>, StepError> {
        self.check_bar(bar)?;
        if self.bars.contains_key(&bar) {
            return Ok(None);
        }
        let song = self.song;
        let mut session = Session::new(song.db.features(), &song.search, song.percentile[bar]);
        session.restrict(&song.allowed);
        let open = Self::propose(&mut session, &song.search, bar)?;
        self.bars.insert(bar, BarSearch { session, closed: Vec::new(), open: open.clone(), verdicts: BTreeMap::new() });
        self.opened.push(bar);
        Ok(Some(open))
    }

    fn bar_search(&mut self, bar: usize) -> Result<&mut BarSearch, StepError> {
        self.check_bar(bar)?;
        self.bars.get_mut(&bar).ok_or(StepError::NotOpen { bar })
    }

    /// A like, reject or cleared verdict on a candidate of the bar's open round. Returns the
    /// round it applies to.
    pub fn judge(&mut self, bar: usize, segment: usize, verdict: Verdict) -> Result<usize, StepError> {
        let segments = self.song.db.segments.len();
        if segment >= segments {
            return Err(StepError::NoSuchSegment { segment, segments });
        }
        let b = self.bar_search(bar)?;
        if !b.open.candidates.contains(&segment) {
            return Err(StepError::NotACandidate { bar, round: b.open.round, segment });
        }
        match verdict {
            Verdict::None => b.verdicts.remove(&segment),
            v => b.verdicts.insert(segment, v),
        };
        Ok(b.open.round)
    }

    /// Closes the bar's open round with its verdicts (relevance feedback) and shows the next;
    /// returns the closed round (with its likes and rejections) and the new one.
    pub fn more(&mut self, bar: usize) -> Result<(Round, Round), StepError> {
        let song = self.song;
        let settings = &song.search;
        let b = self.bar_search(bar)?;
        let mut closed = b.open.clone();
        closed.liked =
            closed.candidates.iter().copied().filter(|c| b.verdicts.get(c) == Some(&Verdict::Like)).collect();
        closed.rejected =
            closed.candidates.iter().copied().filter(|c| b.verdicts.get(c) == Some(&Verdict::Reject)).collect();
        b.session.record(&closed.candidates, &closed.liked, &closed.rejected);
        let next = match Self::propose(&mut b.session, settings, bar) {
            Ok(n) => n,
            Err(e) => {
                // Undo the record by rebuilding this bar's session from its closed rounds.
                let mut s = Session::new(song.db.features(), settings, song.percentile[bar]);
                s.restrict(&song.allowed);
                for r in &b.closed {
                    s.record(&r.candidates, &r.liked, &r.rejected);
                }
                b.session = s;
                return Err(e);
            }
        };
        b.closed.push(closed.clone());
        b.open = next.clone();
        b.verdicts.clear();
        Ok((closed, next))
    }

    /// Fixes a segment on a bar and synthesizes the free bars again (Fig. 1 steps 1, 4, 5).
    pub fn fix(&mut self, bar: usize, segment: usize) -> Result<(), StepError> {
        self.check_bar(bar)?;
        self.check_segment(segment)?;
        let before = self.fixed.insert(bar, segment);
        if let Err(e) = self.resynthesize() {
            match before {
                Some(s) => self.fixed.insert(bar, s),
                None => self.fixed.remove(&bar),
            };
            return Err(e);
        }
        Ok(())
    }

    /// Gives a fixed bar back to synthesis and synthesizes again.
    pub fn free(&mut self, bar: usize) -> Result<(), StepError> {
        self.check_bar(bar)?;
        let Some(seg) = self.fixed.remove(&bar) else { return Err(StepError::NotFixed { bar }) };
        if let Err(e) = self.resynthesize() {
            self.fixed.insert(bar, seg);
            return Err(e);
        }
        Ok(())
    }

    /// Synthesizes the free bars around the fixed ones.
    pub fn resynthesize(&mut self) -> Result<(), StepError> {
        let song = self.song;
        let (plan, poses) = song.synthesize(&self.fixed).map_err(|e| StepError::Synthesis(e.to_string()))?;
        self.plan = plan;
        self.poses = Arc::new(poses);
        self.version += 1;
        Ok(())
    }

    /// Applies a step (already checked by the caller or taken from a valid history).
    pub fn apply(&mut self, step: &Step) -> Result<Vec<Event>, StepError> {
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
                self.fix(bar, segment)?;
                events.push(Event::Fix { bar, segment });
            }
            Step::Free { bar } => {
                self.free(bar)?;
                events.push(Event::Free { bar });
            }
        }
        Ok(events)
    }

    /// Records a step that was applied, with the seq of the log line that recorded it.
    pub fn push_step(&mut self, step: Step, seq: u64) {
        self.steps.push((step, seq));
    }

    /// Takes back the last step: the state is rebuilt from the steps before it (one synthesis
    /// at the end). Returns the seq of the step's log line.
    pub fn undo(&mut self) -> Result<u64, StepError> {
        let Some((last, seq)) = self.steps.pop() else { return Err(StepError::NothingToUndo) };
        self.rebuild(matches!(last, Step::Fix { .. } | Step::Free { .. }))?;
        Ok(seq)
    }

    /// The last step kept, with the seq of its log line.
    pub fn last_step(&self) -> Option<&(Step, u64)> {
        self.steps.last()
    }

    /// Forgets a bar that [`Authoring::open`] has just opened, whose showing could not be
    /// logged: the session is as if it had never been opened (no step can concern a bar not
    /// yet open, and a fix lives in `fixed`, not in the bar's search).
    pub fn forget_open(&mut self, bar: usize) {
        self.bars.remove(&bar);
        self.opened.retain(|&b| b != bar);
    }

    /// Rebuilds the state from the steps kept: every opened bar's first round, then every
    /// step in order, and one synthesis at the end if `synthesize` (the search's determinism
    /// makes this exact). What undo does, and what takes back a step its log could not record.
    pub fn rebuild(&mut self, synthesize: bool) -> Result<(), StepError> {
        let song = self.song;
        let mut bars = BTreeMap::new();
        for &bar in &self.opened {
            let mut session = Session::new(song.db.features(), &song.search, song.percentile[bar]);
            session.restrict(&song.allowed);
            let open = Self::propose(&mut session, &song.search, bar)?;
            bars.insert(bar, BarSearch { session, closed: Vec::new(), open, verdicts: BTreeMap::new() });
        }
        self.bars = bars;
        self.fixed.clear();
        let steps = std::mem::take(&mut self.steps);
        for (step, _) in &steps {
            match *step {
                Step::Fix { bar, segment } => {
                    self.fixed.insert(bar, segment);
                }
                Step::Free { bar } => {
                    self.fixed.remove(&bar);
                }
                ref s => {
                    self.apply(s)?;
                }
            }
        }
        self.steps = steps;
        if synthesize {
            self.resynthesize()?;
        }
        Ok(())
    }

    /// The dance per bar, in the junctions table's fields.
    pub fn junctions(&self) -> Vec<JunctionLine> {
        let db = &self.song.db;
        self.plan
            .bars
            .iter()
            .enumerate()
            .map(|(k, b)| JunctionLine {
                bar: b.bar,
                segment: b.segment,
                fixed: b.fixed,
                s_seg: b.s_seg,
                cost: b.cost,
                successor: (k > 0).then(|| db.true_successor(self.plan.bars[k - 1].segment) == Some(b.segment)),
                warp: b.warp,
            })
            .collect()
    }
}
