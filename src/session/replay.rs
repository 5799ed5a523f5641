//! A logged session played back: its rounds as the replay user (`kind = "replay"`) reads them,
//! with what the session ran on, so that the user can refuse another database or song.

use std::path::Path;

use crate::search::{ReplayRounds, SearchError};

/// The rounds of the log at `path`, as they finally stood (undone steps taken out).
pub fn rounds_of(path: &Path) -> Result<ReplayRounds, SearchError> {
    let read = super::log::read_log(path).map_err(|e| SearchError::Replay(e.to_string()))?;
    let rounds = read
        .rounds()
        .into_iter()
        .map(|r| ((r.bar.index(), r.round.round), (r.round.candidates, r.round.liked, r.round.rejected)))
        .collect();
    Ok(ReplayRounds {
        log: path.to_path_buf(),
        db_name: read.start.db_name,
        db_key: read.start.db_key,
        segments: read.start.segments,
        music: read.start.music,
        music_hash: read.start.music_hash,
        rounds,
    })
}
