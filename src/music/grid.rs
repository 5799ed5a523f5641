//! A person's correction of a song's detected beat grid: the metrical level (half or double
//! the tempo), where the downbeat falls, a nudge of every beat, or a tapped steady tempo. The
//! corrected analysis has the same audio (and content hash) and new beats and bars, so that
//! search, synthesis and export all dance to the grid the person set.
//!
//! [`propose`] suggests the metrical level that suits a motion database: the factor (1/2, 1
//! or 2) that brings the song's tempo closest, as a ratio, to the median tempo of the
//! database's takes (a 120.7 BPM track read at that level stretches salsa moves recorded near
//! 180 BPM by 1.5; at double the tempo, 241 BPM, the stretch is 0.75: halfway in ratio, so the
//! nearer of the two is proposed, with the ratio said).

use serde::{Deserialize, Serialize};

use super::{MusicAnalysis, beat_grid_tempo, features, make_bars};

/// What a person changed in the detected grid (the default changes nothing).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridCorrection {
    /// The metrical level: 0.5 (every other beat), 1, or 2 (a beat between each two).
    pub tempo_factor: f64,
    /// Beats the first downbeat moves by (positive: later).
    pub downbeat_shift: i64,
    /// Seconds every beat moves by (positive: later), at most a second either way.
    pub offset_s: f64,
    /// A tapped tempo, BPM: the beats become a steady grid at this tempo from the first
    /// detected beat (the metrical level then applies to it).
    pub tap_bpm: Option<f64>,
}

impl Default for GridCorrection {
    fn default() -> Self {
        GridCorrection { tempo_factor: 1.0, downbeat_shift: 0, offset_s: 0.0, tap_bpm: None }
    }
}

impl GridCorrection {
    pub fn is_identity(&self) -> bool {
        *self == GridCorrection::default()
    }

    /// Refuses what no grid can be: a factor other than 1/2, 1, 2; a shift past 16 beats; a
    /// nudge past a second; a tapped tempo outside 30 to 300 BPM; anything not finite.
    pub fn validate(&self) -> Result<(), String> {
        if ![0.5, 1.0, 2.0].contains(&self.tempo_factor) {
            return Err(format!("tempo_factor must be 0.5, 1 or 2, not {}", self.tempo_factor));
        }
        if self.downbeat_shift.unsigned_abs() > 16 {
            return Err(format!("downbeat_shift must be within 16 beats, not {}", self.downbeat_shift));
        }
        if !(self.offset_s.is_finite() && self.offset_s.abs() <= 1.0) {
            return Err(format!("offset_s must be within a second, not {}", self.offset_s));
        }
        if let Some(b) = self.tap_bpm {
            if !(b.is_finite() && (30.0..=300.0).contains(&b)) {
                return Err(format!("tap_bpm must be 30 to 300, not {b}"));
            }
        }
        Ok(())
    }

    /// A short name for ids and file names: `t0.5-d1-o+0.020-b121.0`, empty for none.
    pub fn key(&self) -> String {
        if self.is_identity() {
            return String::new();
        }
        let tap = self.tap_bpm.map(|b| format!("-b{b:.2}")).unwrap_or_default();
        format!("t{}-d{}-o{:+.3}{tap}", self.tempo_factor, self.downbeat_shift, self.offset_s)
    }
}

/// The analysis on the corrected grid (`per_bar` beats to a bar): new beats, downbeat phase,
/// bars (with their RMS) and tempo; the audio's curves and hash as they were.
pub fn apply(a: &MusicAnalysis, c: &GridCorrection, per_bar: usize) -> MusicAnalysis {
    let per_bar = per_bar.max(1);
    let mut beats = a.beats_s.clone();
    let mut phase = a.downbeat_phase as i64;
    if let (Some(bpm), Some(&first)) = (c.tap_bpm, a.beats_s.first()) {
        let step = 60.0 / bpm;
        let n = ((a.duration_s - first) / step).floor().max(0.0) as usize;
        beats = (0..=n).map(|k| first + k as f64 * step).collect();
        phase = 0;
    }
    if c.tempo_factor == 0.5 {
        beats = beats.iter().copied().step_by(2).collect();
        phase /= 2;
    } else if c.tempo_factor == 2.0 {
        let mut twice = Vec::with_capacity(beats.len() * 2);
        for w in beats.windows(2) {
            twice.extend([w[0], 0.5 * (w[0] + w[1])]);
        }
        twice.extend(beats.last());
        beats = twice;
        phase *= 2;
    }
    let before = beats.len();
    beats = beats.into_iter().map(|t| t + c.offset_s).filter(|&t| t >= 0.0 && t <= a.duration_s).collect();
    // Beats dropped off the start move the phase with them.
    let dropped = (before - beats.len()) as i64 * i64::from(c.offset_s < 0.0);
    let phase = (phase - dropped + c.downbeat_shift).rem_euclid(per_bar as i64) as usize;
    let rate_hz = (a.frame_rate_hz * features::HOP as f64).round() as u32;
    let mut out = a.clone();
    out.bars = make_bars(&beats, phase, per_bar, &a.rms, rate_hz);
    out.tempo_bpm = beat_grid_tempo(&beats).unwrap_or(a.tempo_bpm * c.tempo_factor);
    out.beats_s = beats;
    out.downbeat_phase = phase;
    out
}

/// The metrical level proposed for a song against a database's take tempi (BPM): the factor
/// of 1/2, 1 and 2 whose tempo is nearest the takes' median as a ratio; with that median and
/// the ratio left. None where there are no tempi.
pub fn propose(song_bpm: f64, take_bpm: &[f64]) -> Option<Proposal> {
    let mut t: Vec<f64> = take_bpm.iter().copied().filter(|b| b.is_finite() && *b > 0.0).collect();
    if t.is_empty() || !(song_bpm.is_finite() && song_bpm > 0.0) {
        return None;
    }
    t.sort_by(f64::total_cmp);
    let median = t[t.len() / 2];
    let (lo, hi) = (t[0], t[t.len() - 1]);
    let off = |f: f64| (song_bpm * f / median).log2().abs();
    let factor = [1.0, 0.5, 2.0].into_iter().min_by(|a, b| off(*a).total_cmp(&off(*b))).expect("three levels");
    Some(Proposal {
        tempo_factor: factor,
        median_bpm: median,
        low_bpm: lo,
        high_bpm: hi,
        stretch: median / (song_bpm * factor),
    })
}

/// [`propose`]'s answer.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Proposal {
    pub tempo_factor: f64,
    /// The takes' median tempo and range, BPM.
    pub median_bpm: f64,
    pub low_bpm: f64,
    pub high_bpm: f64,
    /// How much a move at the median tempo is stretched in time on the proposed grid (1: not
    /// at all; above 1: slowed).
    pub stretch: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn song() -> MusicAnalysis {
        let beats: Vec<f64> = (0..41).map(|k| 1.0 + 0.5 * k as f64).collect();
        MusicAnalysis {
            path: "x".into(),
            content_hash: "h".into(),
            duration_s: 22.0,
            source_rate_hz: 22050,
            source_channels: 1,
            truncated: false,
            tempo_bpm: 120.0,
            tempo_lag_bpm: 120.0,
            bars: make_bars(&beats, 1, 4, &[], 22050),
            beats_s: beats,
            downbeat_phase: 1,
            frame_rate_hz: 22050.0 / features::HOP as f64,
            onset: vec![],
            rms: vec![],
            waveform_min: vec![],
            waveform_max: vec![],
        }
    }

    #[test]
    fn levels_shifts_and_nudges_move_the_grid() {
        let a = song();
        assert_eq!(apply(&a, &GridCorrection::default(), 4), a);
        let half = apply(&a, &GridCorrection { tempo_factor: 0.5, ..Default::default() }, 4);
        assert!((half.tempo_bpm - 60.0).abs() < 1e-9);
        assert_eq!(half.bars[0].end_s - half.bars[0].start_s, 4.0, "a bar of 4 beats at 60 BPM");
        let double = apply(&a, &GridCorrection { tempo_factor: 2.0, ..Default::default() }, 4);
        assert!((double.tempo_bpm - 240.0).abs() < 1e-9);
        assert_eq!(double.beats_s.len(), 81);
        let shifted = apply(&a, &GridCorrection { downbeat_shift: 1, ..Default::default() }, 4);
        assert_eq!(shifted.bars[0].start_s, a.bars[0].start_s + 0.5, "the downbeat a beat later");
        let nudged = apply(&a, &GridCorrection { offset_s: 0.02, ..Default::default() }, 4);
        assert!((nudged.bars[0].start_s - a.bars[0].start_s - 0.02).abs() < 1e-12);
        let tapped = apply(&a, &GridCorrection { tap_bpm: Some(100.0), ..Default::default() }, 4);
        assert!((tapped.tempo_bpm - 100.0).abs() < 1e-9);
        assert_eq!(tapped.bars[0].start_s, 1.0);
        assert!(GridCorrection { tempo_factor: 3.0, ..Default::default() }.validate().is_err());
        assert!(GridCorrection { offset_s: f64::NAN, ..Default::default() }.validate().is_err());
        assert!(GridCorrection { tap_bpm: Some(1000.0), ..Default::default() }.validate().is_err());
    }

    #[test]
    fn the_proposal_is_the_level_nearest_the_database() {
        // Salsa near 180 BPM: a 120.7 BPM song is read at double tempo (241: 0.75 stretch)
        // rather than as it is (1.49).
        let p = propose(120.7, &[170.0, 180.0, 190.0]).unwrap();
        assert_eq!(p.tempo_factor, 2.0);
        assert!((p.stretch - 180.0 / 241.4).abs() < 1e-9);
        assert_eq!(propose(178.0, &[170.0, 180.0, 190.0]).unwrap().tempo_factor, 1.0);
        assert_eq!(propose(360.0, &[170.0, 180.0, 190.0]).unwrap().tempo_factor, 0.5);
        assert!(propose(120.0, &[]).is_none());
    }
}
