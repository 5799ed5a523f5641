//! The editing loop of the paper's Fig. 1: (1) assign a preferred segment to a bar, (2) the rest
//! is synthesized, (3) choose bars to fix or change, (4) change a bar to another segment, (5) the
//! free bars are synthesized again. Fixed bars never move.

use std::collections::BTreeMap;

use super::{Plan, SynthesisError, SynthesisSettings, plan};
use crate::music::MusicAnalysis;

pub struct EditSession<'a> {
    db: &'a crate::features::Database,
    music: &'a MusicAnalysis,
    settings: SynthesisSettings,
    fixed: BTreeMap<usize, usize>,
    current: Option<Plan>,
}

impl<'a> EditSession<'a> {
    pub fn new(db: &'a crate::features::Database, music: &'a MusicAnalysis, settings: SynthesisSettings) -> Self {
        Self { db, music, settings, fixed: BTreeMap::new(), current: None }
    }

    fn check_bar(&self, bar: usize) -> Result<(), SynthesisError> {
        let bars = self.music.bars.len();
        if bar >= bars { Err(SynthesisError::NoSuchBar { bar, bars }) } else { Ok(()) }
    }

    /// Steps 1 and 4: put `segment` on `bar` and keep it there.
    pub fn assign(&mut self, bar: usize, segment: usize) -> Result<(), SynthesisError> {
        self.check_bar(bar)?;
        if segment >= self.db.segments.len() {
            return Err(SynthesisError::NoSuchSegment { segment, segments: self.db.segments.len() });
        }
        self.fixed.insert(bar, segment);
        Ok(())
    }

    /// Step 3: keep the segment the last synthesis put on `bar`.
    pub fn fix(&mut self, bar: usize) -> Result<(), SynthesisError> {
        self.check_bar(bar)?;
        let seg = self.current.as_ref().map(|p| p.bars[bar].segment).ok_or(SynthesisError::NoPath)?;
        self.fixed.insert(bar, seg);
        Ok(())
    }

    /// Step 3: let `bar` be chosen by synthesis again.
    pub fn unfix(&mut self, bar: usize) -> Result<(), SynthesisError> {
        self.check_bar(bar)?;
        self.fixed.remove(&bar);
        Ok(())
    }

    /// Step 4: replace the segment on `bar` (and keep it).
    pub fn change(&mut self, bar: usize, segment: usize) -> Result<(), SynthesisError> {
        self.assign(bar, segment)
    }

    pub fn fixed(&self) -> &BTreeMap<usize, usize> {
        &self.fixed
    }

    /// Steps 2 and 5: synthesize the free bars.
    pub fn resynthesize(&mut self) -> Result<&Plan, SynthesisError> {
        let p = plan(self.db, self.music, &self.fixed, &self.settings)?;
        self.current = Some(p);
        Ok(self.current.as_ref().expect("just set"))
    }

    pub fn current(&self) -> Option<&Plan> {
        self.current.as_ref()
    }
}
