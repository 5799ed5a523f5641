//! The songs a server offers: `--music` (one file, or every audio file of a folder) and those
//! a person uploads from the page. Every song shares the server's one [`Library`] (database,
//! settings, decoded frames); a song's [`Song`] (its analysis and its dance with nothing
//! fixed) is built the first time a session asks for it and lives as long as the server.
//!
//! A song is known by its id: the first 16 hex digits of its content hash, so the same file
//! is the same song wherever it lies, and a session's log (which records the full hash) finds
//! its song again on resume. An upload is decoded and analysed before it is accepted; it is
//! written into the upload folder atomically (`<id>-<name>`), so a restarted server offers it
//! again.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use axum::body::Bytes;

use crate::music::MusicSettings;
use crate::music::grid::GridCorrection;
use crate::session::{Library, Song};

/// The file name endings read as audio in a folder and accepted in an upload.
pub const AUDIO_EXTENSIONS: &[&str] = &["wav", "mp3", "ogg", "oga", "flac", "m4a", "aac"];

/// One song the server offers.
pub struct Entry {
    /// The first 16 hex digits of the content hash.
    pub id: String,
    /// The full content hash (what a session's log records).
    pub hash: String,
    /// The file's name as shown on the page.
    pub name: String,
    pub path: PathBuf,
    pub uploaded: bool,
    /// The file's bytes (served to the page's player), read once.
    bytes: OnceLock<Result<Bytes, String>>,
    /// The song, built once; an error says why this file cannot be danced to.
    song: OnceLock<Result<&'static Song, String>>,
    /// The song on each corrected grid asked for, built once each (at most [`GRIDS_KEPT`]).
    grids: Mutex<Vec<(GridCorrection, &'static Song)>>,
}

/// Corrected grids built per song at most (each is a song: its analysis and first dance).
pub const GRIDS_KEPT: usize = 32;

impl Entry {
    fn new(path: PathBuf, bytes: &[u8], name: String, uploaded: bool) -> Entry {
        let hash = crate::util::content_hash(bytes);
        Entry {
            id: hash[..16].to_string(),
            hash,
            name,
            path,
            uploaded,
            bytes: OnceLock::new(),
            song: OnceLock::new(),
            grids: Mutex::new(Vec::new()),
        }
    }

    /// The file's bytes.
    pub fn bytes(&self) -> Result<Bytes, String> {
        self.bytes
            .get_or_init(|| {
                std::fs::read(&self.path).map(Bytes::from).map_err(|e| format!("{}: {e}", self.path.display()))
            })
            .clone()
    }

    /// The audio type of the file: by its first bytes, else by its ending.
    pub fn content_type(&self) -> &'static str {
        if let Some(t) = self.bytes().ok().and_then(|b| sniff(&b)) {
            return t;
        }
        match extension(&self.path).as_deref() {
            Some("ogg" | "oga") => "audio/ogg",
            Some("mp3") => "audio/mpeg",
            Some("wav") => "audio/wav",
            Some("flac") => "audio/flac",
            Some("m4a" | "aac") => "audio/mp4",
            _ => "application/octet-stream",
        }
    }
}

/// The lowercase ending of a path's file name.
fn extension(path: &Path) -> Option<String> {
    path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase())
}

fn is_audio(path: &Path) -> bool {
    extension(path).is_some_and(|e| AUDIO_EXTENSIONS.contains(&e.as_str()))
}

/// Why an upload is refused (the page shows the sentence).
#[derive(Debug, thiserror::Error)]
pub enum UploadError {
    #[error("{name}: the file is larger than this server accepts ({limit} bytes)")]
    TooLarge { name: String, limit: usize },
    #[error("{name}: not an audio file name (choreo reads {})", AUDIO_EXTENSIONS.join(", "))]
    NotAudioName { name: String },
    #[error("{name}: not audio choreo can read: {why}")]
    NotAudio { name: String, why: String },
    #[error("{name}: no bars were found in the music (no steady beat to dance to)")]
    NoBars { name: String },
    #[error(
        "the server holds its most uploaded songs ({0}); choose one of them (or remove some from the log folder's songs/)"
    )]
    Full(usize),
    #[error("this server takes no uploads (started with --upload-limit-mb 0)")]
    Off,
    #[error("the upload cannot be stored: {0}")]
    Io(String),
}

/// The server's songs.
pub struct Songs {
    pub library: Arc<Library>,
    music: MusicSettings,
    cache_dir: Option<PathBuf>,
    upload_dir: PathBuf,
    /// The largest upload accepted, bytes.
    pub upload_limit: usize,
    /// Uploads held at most.
    pub max_uploads: usize,
    entries: Mutex<Vec<Arc<Entry>>>,
}

impl Songs {
    /// The songs of `music` (a file, or a folder's audio files by name) and of the upload
    /// folder (earlier uploads). A file that cannot be read is skipped and reported; none left
    /// is an error.
    pub fn open(
        library: Arc<Library>,
        music: &Path,
        settings: MusicSettings,
        cache_dir: Option<PathBuf>,
        upload_dir: PathBuf,
        upload_limit: usize,
    ) -> anyhow::Result<Songs> {
        let mut files = Vec::new();
        if music.is_dir() {
            let dir = std::fs::read_dir(music).map_err(|e| anyhow::anyhow!("{}: {e}", music.display()))?;
            let mut found: Vec<PathBuf> =
                dir.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| is_audio(p)).collect();
            found.sort();
            if found.is_empty() {
                anyhow::bail!("{}: no audio files ({}) in the folder", music.display(), AUDIO_EXTENSIONS.join(", "));
            }
            files.extend(found.into_iter().map(|p| (p, false)));
        } else {
            files.push((music.to_path_buf(), false));
        }
        if let Ok(dir) = std::fs::read_dir(&upload_dir) {
            let mut found: Vec<PathBuf> = dir
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| is_audio(p) && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
                .collect();
            found.sort();
            files.extend(found.into_iter().map(|p| (p, true)));
        }
        let mut entries: Vec<Arc<Entry>> = Vec::new();
        for (path, uploaded) in files {
            let bytes = match std::fs::read(&path) {
                Ok(b) => b,
                Err(e) if path == music => anyhow::bail!("{}: {e}", path.display()),
                Err(e) => {
                    tracing::warn!("{}: skipped: {e}", path.display());
                    continue;
                }
            };
            let file = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            // An upload is stored as `<id>-<name>`: shown by its name.
            let name = if uploaded { file.split_once('-').map_or(file.clone(), |(_, n)| n.to_string()) } else { file };
            let e = Entry::new(path, &bytes, crate::util::shown(&name, 120), uploaded);
            if !entries.iter().any(|x| x.hash == e.hash) {
                entries.push(Arc::new(e));
            }
        }
        let songs = Songs {
            library,
            music: settings,
            cache_dir,
            upload_dir,
            upload_limit,
            max_uploads: 64,
            entries: Mutex::new(entries),
        };
        Ok(songs)
    }

    /// Every song, in the order the page lists them.
    pub fn list(&self) -> Vec<Arc<Entry>> {
        self.entries.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// The song by id, or by full content hash (a log's).
    pub fn find(&self, id: &str) -> Option<Arc<Entry>> {
        self.list().into_iter().find(|e| e.id == id || e.hash == id)
    }

    /// The first song that can be danced to (built): the default of a new session. Songs that
    /// cannot are reported and passed over.
    pub fn first(&self) -> Result<(Arc<Entry>, &'static Song), String> {
        let mut why = Vec::new();
        for e in self.list() {
            match self.song(&e) {
                Ok(s) => return Ok((e, s)),
                Err(w) => why.push(w),
            }
        }
        Err(format!("no song can be danced to: {}", why.join("; ")))
    }

    /// The entry's song, analysed and built the first time (the analysis is cached on disk).
    pub fn song(&self, e: &Entry) -> Result<&'static Song, String> {
        e.song
            .get_or_init(|| {
                let built = self.build(&e.path);
                if let Err(w) = &built {
                    tracing::warn!("{w}");
                }
                built
            })
            .clone()
    }

    /// The entry's song on a beat grid (the detected one, or as corrected), built once.
    pub fn song_on(&self, e: &Entry, grid: &GridCorrection) -> Result<&'static Song, String> {
        let base = self.song(e)?;
        if grid.is_identity() {
            return Ok(base);
        }
        grid.validate()?;
        let mut kept = e.grids.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((_, s)) = kept.iter().find(|(g, _)| g == grid) {
            return Ok(s);
        }
        if kept.len() >= GRIDS_KEPT {
            return Err(format!(
                "{}: {GRIDS_KEPT} corrected grids are held for this song already; restart the server to try more",
                e.name
            ));
        }
        let song = Song::with_grid(self.library.clone(), &base.music, grid.clone(), self.music.beats_per_bar)
            .map_err(|err| format!("{}: {err}", e.name))?;
        if song.music.bars.is_empty() {
            return Err(format!("{}: the corrected grid has no whole bar", e.name));
        }
        let song: &'static Song = Box::leak(Box::new(song));
        kept.push((grid.clone(), song));
        Ok(song)
    }

    /// The take tempi of the library's database (for the grid's proposal).
    pub fn take_tempi(&self) -> Vec<f64> {
        self.library.db.takes.iter().map(|t| t.tempo_bpm).collect()
    }

    fn build(&self, path: &Path) -> Result<&'static Song, String> {
        // Sessions borrow the song for their searches: it lives as long as the server (one
        // per file the server offers, at most the folder's and `max_uploads`).
        Ok(Box::leak(Box::new(self.analyse(path)?)))
    }

    fn analyse(&self, path: &Path) -> Result<Song, String> {
        let music = crate::music::cache::analyze_cached(path, &self.music, self.cache_dir.as_deref())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        if music.bars.is_empty() {
            return Err(format!("{}: no bars were found in the music", path.display()));
        }
        Song::new(self.library.clone(), music).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Takes an uploaded file: refused past the size limit, for a name that is not audio, or
    /// for bytes that do not decode; else stored (atomically) and analysed, and its entry
    /// returned (the one already there for a file the server has).
    pub fn upload(&self, name: &str, body: &[u8]) -> Result<(Arc<Entry>, bool), UploadError> {
        let shown_name = crate::util::shown(name, 120);
        if self.upload_limit == 0 {
            return Err(UploadError::Off);
        }
        if body.len() > self.upload_limit {
            return Err(UploadError::TooLarge { name: shown_name, limit: self.upload_limit });
        }
        let safe = safe_name(name).ok_or_else(|| UploadError::NotAudioName { name: shown_name.clone() })?;
        let hash = crate::util::content_hash(body);
        if let Some(e) = self.find(&hash) {
            return Ok((e, false));
        }
        if self.uploads() >= self.max_uploads {
            return Err(UploadError::Full(self.max_uploads));
        }
        std::fs::create_dir_all(&self.upload_dir)
            .map_err(|e| UploadError::Io(format!("{}: {e}", self.upload_dir.display())))?;
        let path = self.upload_dir.join(format!("{}-{safe}", &hash[..16]));
        let ext = extension(Path::new(&safe)).unwrap_or_default();
        let tmp = self.upload_dir.join(format!(".upload-{}-{:08x}.{ext}", std::process::id(), rand::random::<u32>()));
        // Removed however the analysis ends (an error, or a panic in a decoder).
        struct Gone<'a>(&'a Path);
        impl Drop for Gone<'_> {
            fn drop(&mut self) {
                let _ = std::fs::remove_file(self.0);
            }
        }
        std::fs::write(&tmp, body).map_err(|e| UploadError::Io(format!("{}: {e}", tmp.display())))?;
        let gone = Gone(&tmp);
        // Decoded and analysed before it is accepted, and not cached: a refused upload leaves
        // nothing behind.
        let prefix = format!("{}: ", tmp.display());
        let music = crate::music::analyze_file(&tmp, &self.music)
            .map_err(|e| UploadError::NotAudio { name: shown_name.clone(), why: e.to_string().replace(&prefix, "") })?;
        drop(gone);
        if music.bars.is_empty() {
            return Err(UploadError::NoBars { name: shown_name });
        }
        let mut song = Song::new(self.library.clone(), music)
            .map_err(|e| UploadError::NotAudio { name: shown_name.clone(), why: e.to_string() })?;
        // Counted again under the lock the entry goes in with: uploads at once cannot pass it.
        let mut entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(there) = entries.iter().find(|x| x.hash == hash) {
            return Ok((there.clone(), false));
        }
        if entries.iter().filter(|e| e.uploaded).count() >= self.max_uploads {
            return Err(UploadError::Full(self.max_uploads));
        }
        crate::util::write_atomic(&path, body).map_err(|e| UploadError::Io(format!("{}: {e}", path.display())))?;
        song.music.path = path.display().to_string();
        let song: &'static Song = Box::leak(Box::new(song));
        let e = Entry::new(path, body, crate::util::shown(&safe, 120), true);
        let _ = e.song.set(Ok(song));
        let e = Arc::new(e);
        entries.push(e.clone());
        Ok((e, true))
    }

    /// Uploaded songs held.
    fn uploads(&self) -> usize {
        self.list().iter().filter(|e| e.uploaded).count()
    }
}

/// An upload's name as stored: its last component, in safe characters (letters, digits, `.`,
/// `_`, `-`), its stem cut to 80 characters and its audio ending kept; None for a name that is
/// not an audio file's.
fn safe_name(name: &str) -> Option<String> {
    let base = Path::new(name).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let clean: String =
        base.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') { c } else { '_' }).collect();
    let (stem, ext) = clean.rsplit_once('.')?;
    let ext = ext.to_ascii_lowercase();
    let stem: String = stem.trim_start_matches(['.', '_']).chars().take(80).collect();
    (AUDIO_EXTENSIONS.contains(&ext.as_str()) && !stem.is_empty()).then(|| format!("{stem}.{ext}"))
}

/// The audio type of a file by its first bytes (an ending may lie), where they say.
pub fn sniff(bytes: &[u8]) -> Option<&'static str> {
    let at = |i: usize, m: &[u8]| bytes.get(i..i + m.len()) == Some(m);
    if at(0, b"OggS") {
        Some("audio/ogg")
    } else if at(0, b"RIFF") && at(8, b"WAVE") {
        Some("audio/wav")
    } else if at(0, b"fLaC") {
        Some("audio/flac")
    } else if at(4, b"ftyp") {
        Some("audio/mp4")
    } else if at(0, b"ID3") || (bytes.len() > 1 && bytes[0] == 0xff && bytes[1] & 0xe0 == 0xe0) {
        Some("audio/mpeg")
    } else {
        None
    }
}
