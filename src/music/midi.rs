//! Tempo of a MIDI chart (the Frets-on-Fire `notes.mid` files): a ground truth for tempo tests.

use std::path::{Path, PathBuf};

/// A MIDI file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum MidiError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: not a MIDI file: {message}", path.display())]
    NotMidi { path: PathBuf, message: String },
}

/// The tempo map of a MIDI file: (tick, microseconds per quarter note), sorted by tick.
pub fn tempo_map(path: &Path) -> Result<Vec<(u64, u32)>, MidiError> {
    let bytes = std::fs::read(path).map_err(|source| MidiError::Io { path: path.to_owned(), source })?;
    tempo_map_of(&bytes, path)
}

/// [`tempo_map`] of a file held in memory; `path` is only for messages.
pub fn tempo_map_of(bytes: &[u8], path: &Path) -> Result<Vec<(u64, u32)>, MidiError> {
    // midly 0.5 negates the SMPTE frame-rate byte as an i8, which overflows on 0x80 (found by
    // fuzzing); no real rate is -128, so a header chunk with it, wherever midly may find one,
    // is refused here.
    if bytes.windows(13).any(|w| &w[..4] == b"MThd" && w[12] == 0x80) {
        return Err(MidiError::NotMidi {
            path: path.to_owned(),
            message: "a header's SMPTE frame rate is -128".into(),
        });
    }
    let smf =
        midly::Smf::parse(bytes).map_err(|e| MidiError::NotMidi { path: path.to_owned(), message: e.to_string() })?;
    let mut tempos = Vec::new();
    for track in &smf.tracks {
        let mut tick = 0u64;
        for ev in track {
            tick += ev.delta.as_int() as u64;
            // A tempo of 0 microseconds per quarter note has no BPM; such an event is ignored.
            if let midly::TrackEventKind::Meta(midly::MetaMessage::Tempo(us)) = ev.kind
                && us.as_int() > 0
            {
                tempos.push((tick, us.as_int()));
            }
        }
    }
    tempos.sort_by_key(|t| t.0);
    if tempos.is_empty() {
        tempos.push((0, 500_000));
    }
    Ok(tempos)
}

/// The tempo in BPM that holds for the longest span of ticks.
pub fn dominant_bpm(path: &Path) -> Result<f64, MidiError> {
    let map = tempo_map(path)?;
    let mut best = (0u64, map[0].1);
    for (i, &(tick, us)) in map.iter().enumerate() {
        let next = map.get(i + 1).map(|t| t.0).unwrap_or(tick + 1);
        let span = next.saturating_sub(tick);
        if span > best.0 {
            best = (span, us);
        }
    }
    Ok(60e6 / best.1 as f64)
}
