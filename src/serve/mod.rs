//! `choreo serve`: the paper's interactive system (Fig. 1 and 2) as a local web application.
//!
//! One server holds one database ([`crate::session::Library`]) and its songs ([`songs`]: the
//! `--music` file or folder, and songs uploaded from the page); each browser session has its
//! own authoring session ([`Authoring`], keyed by a random session id: the session module holds
//! everything it is and does) on one song, and its own log ([`crate::session::log`], JSON lines
//! under the log folder). The server only turns requests into [`Action`]s and sessions into
//! views. The page (`assets/web/`, three.js vendored beside it) is embedded in the binary:
//! nothing else is ever read from disk but the database, the music given on the command line
//! and the uploads the server itself stored (under names it chose), so no path a request names
//! can reach another file.
//!
//! The API (JSON; every error is a 4xx with `{"error": "..."}` that says what is wrong):
//!
//! | method and path | what |
//! |---|---|
//! | `GET /` and `/assets/...` | the page and its scripts |
//! | `GET /api/songs` | the songs offered (`--music` FILE or DIR, and uploads) and the upload limit |
//! | `POST /api/songs?name=FILE` (the file as the body) | upload a song, decoded and analysed first (413 too large; 422 not audio) |
//! | `POST /api/sessions` (`{song, grid}` optional) | a new session on a song (the first by default) and grid: its timeline |
//! | `GET /api/sessions/{id}` | the timeline: each bar's RMS, beats, state and segment |
//! | `GET /api/sessions/{id}/music` | the session's song (byte ranges supported) |
//! | `GET /api/sessions/{id}/grid` | its beat grid: detected, the correction, corrected, a proposed metrical level, the waveform |
//! | `GET /api/sessions/{id}/dance` | the whole dance, binary ([`poses::encode`]: one dancer, or a couple's two) |
//! | `GET /api/sessions/{id}/dance.json` | the same as JSON (millimetres, every point) |
//! | `POST /api/sessions/{id}/open` `{bar}` | the bar's open round: its 6 candidates |
//! | `GET /api/sessions/{id}/previews?bar=K` | the open round's previews, binary, the candidates in order (kept per segment and bar) |
//! | `POST /api/sessions/{id}/judge` `{bar, segment, verdict}` | like, reject, or clear (`none`) |
//! | `POST /api/sessions/{id}/more` `{bar}` | a feedback round: the next 6 candidates |
//! | `POST /api/sessions/{id}/fix` `{bar, segment}` | fix a segment, re-synthesize the rest |
//! | `POST /api/sessions/{id}/free` `{bar}` | give a bar back to synthesis |
//! | `POST /api/sessions/{id}/shortlist` `{bar, segment, keep}` | keep a segment on the bar's shortlist, or take it off |
//! | `POST /api/sessions/{id}/repeat` `{from, to, bars}` | copy bars onto others (each fixed with its source's segment), re-synthesize the rest |
//! | `POST /api/sessions/{id}/mirror` `{bar}` | mirror the bar's segment left-right (again: take it off), re-synthesize the rest |
//! | `POST /api/sessions/{id}/undo` | take back the last step |
//! | `POST /api/sessions/{id}/redo` | take the last step undone again |
//! | `GET /api/sessions/{id}/export.bvh`, `export.mp4`, `log.jsonl` | take the work away (`export.mp4` waits in the export queue) |
//! | `GET /api/sessions/{id}/export.follow.bvh` | a couple dance's follower (`export.bvh`: its leader), the same frames |
//! | `POST /api/sessions/{id}/export.mp4` | queue an MP4 export: 202 with its job and place (429 when the queue is full) |
//! | `GET /api/sessions/{id}/exports/{job}` (`/file`) | where the export stands (queued n-th, rendering x %, done), then its video |
//! | `POST /api/sessions/{id}/resume` | bring back a session of the log folder (one ended to make room: 410) |
//!
//! A request whose `Host` is not this server (DNS rebinding), or from another site (an
//! `Origin` that is not this server) that would change a session, is refused (403). Every answer that changed the session is sent only after its log
//! lines are on disk.
//! Responses carry `server_ms`, the time spent computing them (the figure the benchmark
//! reports). The work runs on tokio's blocking pool, a session's requests one at a time and at
//! most `--workers` at once, first come, first served ([`blocking`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Path as UrlPath, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};

mod exports;
pub mod songs;

use crate::ids::{BarIndex, SegmentId};
use crate::render::poses::{self, Poses};
use crate::session::log::{Event, LogWriter, Verdict};
use crate::session::{Action, Authoring, StepError};

/// The page and its libraries, embedded: (URL path, bytes, content type).
const ASSETS: &[(&str, &[u8], &str)] = &[
    ("/", include_bytes!("../../assets/web/index.html"), "text/html; charset=utf-8"),
    ("/assets/app.js", include_bytes!("../../assets/web/app.js"), "text/javascript; charset=utf-8"),
    ("/assets/style.css", include_bytes!("../../assets/web/style.css"), "text/css; charset=utf-8"),
    (
        "/assets/vendor/three/three.module.js",
        include_bytes!("../../assets/web/vendor/three/three.module.js"),
        "text/javascript; charset=utf-8",
    ),
    (
        "/assets/vendor/three/three.core.js",
        include_bytes!("../../assets/web/vendor/three/three.core.js"),
        "text/javascript; charset=utf-8",
    ),
    (
        "/assets/vendor/three/OrbitControls.js",
        include_bytes!("../../assets/web/vendor/three/OrbitControls.js"),
        "text/javascript; charset=utf-8",
    ),
    (
        "/assets/vendor/three/LICENSE",
        include_bytes!("../../assets/web/vendor/three/LICENSE"),
        "text/plain; charset=utf-8",
    ),
];

/// How the server runs.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    pub host: String,
    pub port: u16,
    /// Where session logs go (created if missing).
    pub log_dir: PathBuf,
    /// Sessions held at once; a new one past this is refused (503).
    pub max_sessions: usize,
    /// Requests computed at once, the rest queued first come, first served ([`blocking`]);
    /// 0: two per core (measured best of one per core, two, and all at once: `cargo bench
    /// --bench pipeline -- serve`).
    pub workers: usize,
    /// At the session limit, the session idle the longest ends to make way for a new one if it
    /// has been idle this long (seconds; its log stays).
    pub evict_idle_s: f64,
    /// Host names answered beside `localhost`, loopback addresses and the bound address
    /// (`--allow-host`), lowercase.
    pub allow_hosts: Vec<String>,
    /// Video exports waiting or rendering at once; past it an export is refused (429).
    pub export_queue: usize,
    /// Threads rendering exports, apart from the interactive workers.
    pub export_workers: usize,
    pub render: crate::render::RenderSettings,
}

/// A live session: its state and its log.
struct Live {
    auth: Authoring,
    log: LogWriter,
    /// The dance's payload as sent, for the version it shows (built once per change).
    dance_bytes: Option<(u64, Bytes)>,
}

/// A session as the server holds it: locked (in the order requests came) before a request
/// takes a worker, so requests queued on one session never hold the workers others need.
type Shared = Arc<tokio::sync::Mutex<Live>>;

struct Inner {
    /// The songs offered: `--music` and the uploads ([`songs`]).
    songs: songs::Songs,
    options: ServeOptions,
    /// Each session, and when a request last named it.
    sessions: Mutex<HashMap<String, (Shared, Instant)>>,
    /// Sessions ended to make room, by id: their log, and when they ended (answered 410 with
    /// how to resume them).
    ended: Mutex<HashMap<String, (PathBuf, Instant)>>,
    /// The export queue and its own workers ([`exports`]).
    exports: Arc<exports::Exports>,
    /// A permit per worker ([`ServeOptions::workers`]) for the work of a request
    /// ([`blocking`]): fair, so requests are served in the order they came.
    compute: Arc<tokio::sync::Semaphore>,
    /// The page's requests being answered, and when the last was: what an export gives way to.
    interactive: Arc<Interactive>,
}

/// The requests being answered now, from their arrival to their answer (those an export gives
/// way to: [`an_export_gives_way_to`]), and when the last one ended. An export gives way while
/// any is being answered and for [`Interactive::AFTER`] after the last: a click's requests come
/// one after another, and a render resumed between them would contend with the next (its frames
/// in flight and the encoder's go on for a few milliseconds after it is told to wait).
struct Interactive {
    answering: std::sync::atomic::AtomicUsize,
    /// When the last request ended, in microseconds from `since`.
    last_end_us: std::sync::atomic::AtomicU64,
    since: Instant,
}

impl Interactive {
    /// How long after the last request an export still waits.
    const AFTER: std::time::Duration = std::time::Duration::from_millis(20);

    fn new() -> Interactive {
        Interactive { answering: Default::default(), last_end_us: Default::default(), since: Instant::now() }
    }

    fn now_us(&self) -> u64 {
        u64::try_from(self.since.elapsed().as_micros()).unwrap_or(u64::MAX)
    }

    /// Whether a request is being answered, or one ended under [`Self::AFTER`] ago.
    fn busy(&self) -> bool {
        use std::sync::atomic::Ordering::SeqCst;
        if self.answering.load(SeqCst) > 0 {
            return true;
        }
        let last = self.last_end_us.load(SeqCst);
        last > 0 && self.now_us().saturating_sub(last) < Self::AFTER.as_micros() as u64
    }
}

/// The server's shared state.
#[derive(Clone)]
pub struct App(Arc<Inner>);

/// An error as the client sees it: a status and a sentence.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    message: String,
}

impl ApiError {
    fn new(status: StatusCode, message: impl Into<String>) -> ApiError {
        ApiError { status, message: message.into() }
    }

    /// The HTTP status the client gets.
    pub fn status(&self) -> u16 {
        self.status.as_u16()
    }

    /// The sentence the client gets.
    pub fn message(&self) -> &str {
        &self.message
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(serde_json::json!({ "error": self.message }))).into_response()
    }
}

impl From<StepError> for ApiError {
    fn from(e: StepError) -> ApiError {
        let status = match e {
            StepError::NoSuchBar { .. }
            | StepError::NoSuchSegment { .. }
            | StepError::NotAllowed { .. }
            | StepError::NotACandidate { .. }
            | StepError::BadRepeat { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            StepError::NotOpen { .. }
            | StepError::NotFixed { .. }
            | StepError::Exhausted { .. }
            | StepError::NothingToUndo
            | StepError::NothingToRedo
            | StepError::Shortlisted { .. }
            | StepError::Synthesis(_) => StatusCode::CONFLICT,
            // A log that cannot be written is the machine's failure, not the request's.
            StepError::Log { .. } => StatusCode::INTERNAL_SERVER_ERROR,
        };
        ApiError::new(status, e.to_string())
    }
}

/// A log that cannot be written is the machine's failure, not the request's: 500, said plainly.
fn log_failed(path: &Path, e: std::io::Error) -> ApiError {
    tracing::error!("{}: {e}", path.display());
    ApiError::new(
        StatusCode::INTERNAL_SERVER_ERROR,
        format!("the session log {} cannot be written: {e}", path.display()),
    )
}

/// `Json` whose rejections are [`ApiError`]s (a JSON body that says what is wrong).
pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    Json<T>: FromRequest<S, Rejection = axum::extract::rejection::JsonRejection>,
    S: Send + Sync,
{
    type Rejection = ApiError;
    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        match Json::<T>::from_request(req, state).await {
            Ok(Json(v)) => Ok(ApiJson(v)),
            Err(r) => Err(ApiError::new(r.status(), r.body_text())),
        }
    }
}

/// The session id of the path, whose rejections are [`ApiError`]s too.
pub struct SessionId(pub String);

impl<S: Send + Sync> FromRequestParts<S> for SessionId {
    type Rejection = ApiError;
    async fn from_request_parts(parts: &mut axum::http::request::Parts, state: &S) -> Result<Self, Self::Rejection> {
        match UrlPath::<String>::from_request_parts(parts, state).await {
            Ok(UrlPath(id)) => Ok(SessionId(id)),
            Err(r) => Err(ApiError::new(r.status(), r.body_text())),
        }
    }
}

/// The action a request's route (`open`, `judge`, `more`, `fix`, `free`, `shortlist`, `repeat`, `mirror`, `undo`,
/// `redo`) and JSON
/// body ask for, read with the handlers' own body types: what the fuzzer drives the session
/// with.
pub fn action_of(route: &str, body: &[u8]) -> Result<Action, String> {
    let e = |e: serde_json::Error| e.to_string();
    Ok(match route {
        "open" => Action::Open { bar: serde_json::from_slice::<BarBody>(body).map_err(e)?.bar },
        "more" => Action::More { bar: serde_json::from_slice::<BarBody>(body).map_err(e)?.bar },
        "free" => Action::Free { bar: serde_json::from_slice::<BarBody>(body).map_err(e)?.bar },
        "mirror" => Action::Mirror { bar: serde_json::from_slice::<BarBody>(body).map_err(e)?.bar },
        "judge" => {
            let b: JudgeBody = serde_json::from_slice(body).map_err(e)?;
            Action::Judge { bar: b.bar, segment: b.segment, verdict: b.verdict }
        }
        "fix" => {
            let b: FixBody = serde_json::from_slice(body).map_err(e)?;
            Action::Fix { bar: b.bar, segment: b.segment }
        }
        "shortlist" => {
            let b: ShortlistBody = serde_json::from_slice(body).map_err(e)?;
            Action::Shortlist { bar: b.bar, segment: b.segment, keep: b.keep }
        }
        "repeat" => {
            let b: RepeatBody = serde_json::from_slice(body).map_err(e)?;
            Action::Repeat { from: b.from, to: b.to, bars: b.bars }
        }
        "undo" => Action::Undo,
        "redo" => Action::Redo,
        other => return Err(format!("no route {other:?}")),
    })
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BarBody {
    bar: BarIndex,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JudgeBody {
    bar: BarIndex,
    segment: SegmentId,
    verdict: Verdict,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FixBody {
    bar: BarIndex,
    segment: SegmentId,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ShortlistBody {
    bar: BarIndex,
    segment: SegmentId,
    keep: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RepeatBody {
    from: BarIndex,
    to: BarIndex,
    bars: usize,
}

/// One bar on the timeline.
#[derive(Serialize)]
struct BarView {
    bar: BarIndex,
    start_s: f64,
    end_s: f64,
    rms: f64,
    beats_s: Vec<f64>,
    segment: SegmentId,
    fixed: bool,
    s_seg: Option<f64>,
    successor: Option<bool>,
    source: String,
    /// Rounds shown on this bar so far (0: never searched).
    rounds: usize,
    /// The bar's shortlist, in the order kept.
    shortlist: Vec<SegmentId>,
    /// Its segment danced mirrored left-right.
    mirrored: bool,
}

/// The timeline and what the session can do next.
#[derive(Serialize)]
struct StateView {
    session: String,
    version: u64,
    can_undo: bool,
    can_redo: bool,
    /// The song's id ([`songs`]) and file name.
    song: String,
    /// The beat grid's correction (none: as detected).
    grid: crate::music::grid::GridCorrection,
    music: String,
    duration_s: f64,
    tempo_bpm: f64,
    db: String,
    segments: usize,
    mean_s_seg: f64,
    bars: Vec<BarView>,
    server_ms: f64,
}

/// One candidate in the 2 x 3 grid.
#[derive(Serialize)]
struct CandidateView {
    segment: SegmentId,
    source: String,
    verdict: Verdict,
    rel: f64,
}

/// One description the learned taste follows.
#[derive(Serialize)]
struct LearnedView {
    feature: String,
    weight: f64,
}

/// A bar's open round.
#[derive(Serialize)]
struct RoundView {
    bar: BarIndex,
    round: usize,
    tau: f64,
    rho: f64,
    diversity: f64,
    start_s: f64,
    end_s: f64,
    fixed_segment: Option<SegmentId>,
    rounds_closed: usize,
    /// Whether there is a step to take back (the page's undo button).
    can_undo: bool,
    /// Whether there is an undone step to take again.
    can_redo: bool,
    /// How feedback moves this search (`rocchio`, `learned`).
    feedback: &'static str,
    /// With the learned feedback: what it has learned so far, the strongest descriptions of
    /// the segments it follows (correlation with the learned taste, -1 to 1).
    learned: Vec<LearnedView>,
    candidates: Vec<CandidateView>,
    /// Dancers in each candidate's preview (`GET previews?bar=`): 2 for a couple dance.
    dancers_per_candidate: usize,
    server_ms: f64,
}

impl App {
    /// A server for its songs over one database. The first song that can be danced to is
    /// built now (the default of a new session), so that a server with none fails at start.
    pub fn new(songs: songs::Songs, options: ServeOptions) -> anyhow::Result<App> {
        let (export_queue, export_workers) = (options.export_queue, options.export_workers);
        sweep_dead_exports(&options.log_dir);
        std::fs::create_dir_all(&options.log_dir)
            .map_err(|e| anyhow::anyhow!("creating the log folder {}: {e}", options.log_dir.display()))?;
        songs.first().map_err(|e| anyhow::anyhow!(e))?;
        let workers = match options.workers {
            0 => 2 * std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        let workers = workers.min(tokio::sync::Semaphore::MAX_PERMITS);
        let compute = Arc::new(tokio::sync::Semaphore::new(workers));
        Ok(App(Arc::new(Inner {
            songs,
            options,
            sessions: Mutex::new(HashMap::new()),
            ended: Mutex::new(HashMap::new()),
            exports: exports::Exports::start(export_queue, export_workers),
            compute,
            interactive: Arc::new(Interactive::new()),
        })))
    }

    /// The routes.
    pub fn router(&self) -> Router {
        Router::new()
            .route("/", get(asset))
            .route("/assets/{*path}", get(asset))
            .route("/api/songs", get(list_songs).post(upload_song).layer(axum::extract::DefaultBodyLimit::disable()))
            .route("/api/sessions", post(create_session))
            .route("/api/sessions/{id}/music", get(session_music))
            .route("/api/sessions/{id}/grid", get(session_grid))
            .route("/api/sessions/{id}", get(session_state))
            .route("/api/sessions/{id}/dance", get(session_dance))
            .route("/api/sessions/{id}/dance.json", get(session_dance_json))
            .route("/api/sessions/{id}/previews", get(session_previews))
            .route("/api/sessions/{id}/open", post(open_bar))
            .route("/api/sessions/{id}/judge", post(judge))
            .route("/api/sessions/{id}/more", post(more))
            .route("/api/sessions/{id}/fix", post(fix))
            .route("/api/sessions/{id}/free", post(free))
            .route("/api/sessions/{id}/shortlist", post(shortlist))
            .route("/api/sessions/{id}/repeat", post(repeat))
            .route("/api/sessions/{id}/mirror", post(mirror))
            .route("/api/sessions/{id}/undo", post(undo))
            .route("/api/sessions/{id}/redo", post(redo))
            .route("/api/sessions/{id}/export.bvh", get(export_bvh))
            .route("/api/sessions/{id}/export.follow.bvh", get(export_follow_bvh))
            .route("/api/sessions/{id}/export.mp4", get(export_mp4).post(start_export))
            .route("/api/sessions/{id}/exports/{job}", get(export_status))
            .route("/api/sessions/{id}/exports/{job}/file", get(export_file))
            .route("/api/sessions/{id}/log.jsonl", get(session_log))
            .fallback(not_found)
            .method_not_allowed_fallback(method_not_allowed)
            .route("/api/sessions/{id}/resume", post(resume_session))
            .layer(axum::middleware::from_fn_with_state(self.clone(), guard))
            .with_state(self.clone())
    }

    fn session(&self, id: &str) -> Result<Shared, ApiError> {
        let mut sessions = self.0.sessions.lock().unwrap_or_else(|p| p.into_inner());
        let Some((live, used)) = sessions.get_mut(id) else {
            drop(sessions);
            return Err(self.gone_or_unknown(id));
        };
        *used = Instant::now();
        Ok(live.clone())
    }

    /// Marks a session used now (after a request on it ends, so that a long request counts
    /// as use until its end).
    fn touch(&self, id: &str) {
        let mut sessions = self.0.sessions.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((_, used)) = sessions.get_mut(id) {
            *used = Instant::now();
        }
    }

    /// 410 for a session ended to make room (with how to resume it), else 404.
    fn gone_or_unknown(&self, id: &str) -> ApiError {
        let ended = self.0.ended.lock().unwrap_or_else(|p| p.into_inner());
        match ended.get(id) {
            Some((log, when)) => ApiError::new(
                StatusCode::GONE,
                format!(
                    "session {id} was ended {:.0} s ago to make room while the server was full; its log is kept \
                    at {}: resume it with POST /api/sessions/{id}/resume (the page's Resume button), or start the \
                    server with --resume {}",
                    when.elapsed().as_secs_f64(),
                    log.display(),
                    log.display()
                ),
            ),
            None => ApiError::new(
                StatusCode::NOT_FOUND,
                format!(
                    "no session {:?} (it may have ended with a restart of the server: resume it from its log with \
                    choreo serve --resume LOG, or start a new one)",
                    crate::util::shown(id, 80)
                ),
            ),
        }
    }

    /// Resumes a session of this server's log folder by id (one ended to make room, or one
    /// from before a restart), if there is room; returns its state.
    fn resume_by_id(&self, id: &str, t0: Instant) -> Result<StateView, ApiError> {
        if let Ok(live) = self.session(id) {
            let live = live.try_lock().map_err(|_| {
                ApiError::new(StatusCode::CONFLICT, format!("session {id} is busy with a request; try again"))
            })?;
            return Ok(state_view(id, &live.auth, t0));
        }
        if !is_session_id(id) {
            return Err(ApiError::new(StatusCode::NOT_FOUND, "no session by that id (ids are letters and digits)"));
        }
        let path = self.0.options.log_dir.join(format!("{id}.jsonl"));
        if !path.is_file() {
            return Err(ApiError::new(StatusCode::NOT_FOUND, format!("no session {id} and no log of it")));
        }
        let song = self
            .song_of_log(&path)
            .map_err(|e| ApiError::new(StatusCode::CONFLICT, format!("session {id} cannot be resumed: {e}")))?;
        let (auth, writer) = Authoring::resume(song, &path)
            .map_err(|e| ApiError::new(StatusCode::CONFLICT, format!("session {id} cannot be resumed: {e}")))?;
        let view = state_view(id, &auth, t0);
        let mut sessions = self.0.sessions.lock().unwrap_or_else(|p| p.into_inner());
        if sessions.contains_key(id) {
            return Ok(view);
        }
        if !self.make_room(&mut sessions) {
            return Err(full(self.0.options.max_sessions, self.0.options.evict_idle_s));
        }
        sessions.insert(
            id.to_string(),
            (Arc::new(tokio::sync::Mutex::new(Live { auth, log: writer, dance_bytes: None })), Instant::now()),
        );
        drop(sessions);
        self.0.ended.lock().unwrap_or_else(|p| p.into_inner()).remove(id);
        Ok(view)
    }

    /// Resumes the session a log records ([`Authoring::resume`]) under its own id; returns
    /// the id.
    pub fn resume(&self, log: &Path) -> anyhow::Result<String> {
        let song = self.song_of_log(log).map_err(|e| anyhow::anyhow!("{}: {e}", log.display()))?;
        let (auth, writer) = Authoring::resume(song, log)?;
        let id = crate::session::log::read_log(log)?.start.session;
        if !is_session_id(&id) {
            anyhow::bail!("{}: the session id {id:?} is not one this server gives (letters and digits)", log.display());
        }
        let mut sessions = self.0.sessions.lock().unwrap_or_else(|p| p.into_inner());
        if sessions.contains_key(&id) {
            anyhow::bail!("{}: session {id} is already being served", log.display());
        }
        let live = Live { auth, log: writer, dance_bytes: None };
        sessions.insert(id.clone(), (Arc::new(tokio::sync::Mutex::new(live)), Instant::now()));
        Ok(id)
    }

    /// The song a session's log ran on (by the content hash its start line records).
    fn song_of_log(&self, log: &Path) -> Result<&'static crate::session::Song, String> {
        let start = crate::session::log::read_log(log).map_err(|e| e.to_string())?.start;
        let entry = self.0.songs.find(&start.music_hash).ok_or_else(|| {
            format!(
                "the session ran on a song this server does not offer ({}, content hash {}): start it with --music \
                naming that file or its folder",
                crate::util::shown(&start.music, 120),
                start.music_hash
            )
        })?;
        self.0.songs.song_on(&entry, &start.grid)
    }

    /// Starts a session on a song (by id; the first by default): its log's start line, the
    /// first synthesis.
    fn start_session(
        &self,
        song_id: Option<&str>,
        grid: crate::music::grid::GridCorrection,
        t0: Instant,
    ) -> Result<StateView, ApiError> {
        let (entry, song) = match song_id {
            Some(id) => {
                let e = self.0.songs.find(id).ok_or_else(|| {
                    ApiError::new(
                        StatusCode::NOT_FOUND,
                        format!("no song {:?} on this server (GET /api/songs lists them)", crate::util::shown(id, 40)),
                    )
                })?;
                let s = self.0.songs.song(&e).map_err(|w| {
                    ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, format!("{} cannot be danced to: {w}", e.name))
                })?;
                (e, s)
            }
            None => self.0.songs.first().map_err(|w| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, w))?,
        };
        let song = if grid.is_identity() {
            song
        } else {
            self.0
                .songs
                .song_on(&entry, &grid)
                .map_err(|w| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, format!("the corrected beat grid: {w}")))?
        };
        {
            let mut sessions = self.0.sessions.lock().unwrap_or_else(|p| p.into_inner());
            if !self.make_room(&mut sessions) {
                return Err(full(self.0.options.max_sessions, self.0.options.evict_idle_s));
            }
        }
        let id = new_session_id();
        let path = self.0.options.log_dir.join(format!("{id}.jsonl"));
        let mut log = LogWriter::create(&path).map_err(|e| log_failed(&path, e))?;
        let auth = Authoring::begin(song, &id, &entry.path.display().to_string(), &mut log)?;
        let view = state_view(&id, &auth, t0);
        // Checked again with the insert, under one lock: sessions started at once cannot pass
        // the limit together.
        let mut sessions = self.0.sessions.lock().unwrap_or_else(|p| p.into_inner());
        if !self.make_room(&mut sessions) {
            drop(sessions);
            let _ = std::fs::remove_file(&path);
            return Err(full(self.0.options.max_sessions, self.0.options.evict_idle_s));
        }
        sessions.insert(id, (Arc::new(tokio::sync::Mutex::new(Live { auth, log, dance_bytes: None })), Instant::now()));
        Ok(view)
    }
}

impl App {
    /// Whether a new session fits: at the limit, the session idle the longest goes if it has
    /// been idle for `--evict-idle-s` and no request holds it (its log stays on disk, and a
    /// page that comes back to it is answered 410 with how to resume it). A session with a
    /// request in flight, or used within the idle limit, is never ended.
    fn make_room(&self, sessions: &mut HashMap<String, (Shared, Instant)>) -> bool {
        let (max, idle) = (self.0.options.max_sessions, self.0.options.evict_idle_s);
        if sessions.len() < max {
            return true;
        }
        // The map holds one reference; a request on the session holds another.
        let oldest = sessions
            .iter()
            .filter(|(_, (live, _))| Arc::strong_count(live) == 1)
            .min_by_key(|(_, (_, used))| *used)
            .map(|(id, (_, used))| (id.clone(), used.elapsed()));
        match oldest {
            Some((id, was)) if was.as_secs_f64() >= idle => {
                tracing::info!("session {id} ends after {:.0} s idle: the server is full", was.as_secs_f64());
                sessions.remove(&id);
                let mut ended = self.0.ended.lock().unwrap_or_else(|p| p.into_inner());
                if ended.len() >= MAX_ENDED {
                    ended.clear();
                }
                ended.insert(id.clone(), (self.0.options.log_dir.join(format!("{id}.jsonl")), Instant::now()));
                true
            }
            _ => false,
        }
    }
}

/// Removes the temporaries of exports whose server is gone (`.<session>-export-<pid>-...`, and
/// the encoder's own beside them): a server killed mid-export leaves them, and no other
/// process will.
fn sweep_dead_exports(log_dir: &Path) {
    let Ok(dir) = std::fs::read_dir(log_dir) else { return };
    for e in dir.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((_, rest)) = name.split_once("-export-").filter(|_| name.starts_with('.')) else { continue };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else { continue };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            match std::fs::remove_file(e.path()) {
                Ok(()) => tracing::info!("removed {}, left by a server that was killed mid-export", e.path().display()),
                Err(err) => tracing::warn!("cannot remove {}: {err}", e.path().display()),
            }
        }
    }
}

/// Ended sessions remembered for their 410 (past this, the oldest are forgotten: 404).
const MAX_ENDED: usize = 100_000;

/// Whether `id` is a session id this server gives: letters and digits, at most 64.
fn is_session_id(id: &str) -> bool {
    !id.is_empty() && id.len() <= 64 && id.chars().all(|c| c.is_ascii_alphanumeric())
}

fn full(max: usize, idle: f64) -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        format!(
            "the server holds its most sessions ({max}), all used in the last {idle:.0} s; try again later (or start it with a larger --max-sessions)"
        ),
    )
}

/// 128 random bits, hex.
fn new_session_id() -> String {
    use rand::Rng;
    let mut r = rand::rng();
    format!("{:016x}{:016x}", r.random::<u64>(), r.random::<u64>())
}

fn ms(t0: Instant) -> f64 {
    t0.elapsed().as_secs_f64() * 1e3
}

fn state_view(id: &str, auth: &Authoring, t0: Instant) -> StateView {
    let song = auth.song();
    let junctions = auth.junctions();
    let bars = song
        .music
        .bars
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let j = &junctions[k];
            let bar = BarIndex(k);
            BarView {
                bar,
                start_s: b.start_s,
                end_s: b.end_s,
                rms: b.rms_mean,
                beats_s: b.beats_s.clone(),
                segment: j.segment,
                fixed: j.fixed,
                s_seg: j.s_seg,
                successor: j.successor,
                source: song.library.db.segment_take(j.segment.index()).path.clone(),
                rounds: auth.bars.get(&bar).map_or(0, |s| s.closed.len() + 1),
                shortlist: auth.shortlist.get(&bar).cloned().unwrap_or_default(),
                mirrored: j.mirrored,
            }
        })
        .collect();
    StateView {
        session: id.to_string(),
        version: auth.version,
        can_undo: auth.can_undo(),
        can_redo: auth.can_redo(),
        song: song.music.content_hash.chars().take(16).collect(),
        grid: song.grid.clone(),
        music: Path::new(&song.music.path).file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default(),
        duration_s: song.music.duration_s,
        tempo_bpm: song.music.tempo_bpm,
        db: song.library.db.name.clone(),
        segments: song.library.db.segments.len(),
        mean_s_seg: auth.plan.mean_s_seg,
        bars,
        server_ms: ms(t0),
    }
}

/// The open round of a bar, with a preview of every candidate placed on the bar's beats.
fn round_view(auth: &Authoring, bar: BarIndex, t0: Instant) -> Result<RoundView, ApiError> {
    let song = auth.song();
    let b = auth.bars.get(&bar).ok_or(StepError::NotOpen { bar })?;
    let music_bar = &song.music.bars[bar.index()];
    // The previews are built now (in parallel, kept by the song) so that the page's
    // `previews` request finds them ready.
    {
        use rayon::prelude::*;
        b.open
            .candidates
            .par_iter()
            .map(|&c| song.preview(bar, SegmentId(c)).map(|_| ()))
            .collect::<Result<Vec<()>, _>>()
            .map_err(|e| ApiError::new(StatusCode::CONFLICT, format!("a candidate cannot be previewed: {e}")))?;
    }
    let mut candidates = Vec::new();
    for &c in &b.open.candidates {
        candidates.push(CandidateView {
            segment: SegmentId(c),
            source: song.library.db.segment_take(c).path.clone(),
            verdict: b.verdicts.get(&SegmentId(c)).copied().unwrap_or(Verdict::None),
            rel: b.open.mean_rel,
        });
    }
    for (cv, &c) in candidates.iter_mut().zip(&b.open.candidates) {
        cv.rel = crate::features::rel(song.percentile[bar.index()], song.library.db.features().intensity_percentile[c]);
    }
    Ok(RoundView {
        bar,
        round: b.open.round,
        tau: b.open.tau,
        rho: b.open.rho,
        diversity: b.open.diversity,
        start_s: music_bar.start_s,
        end_s: music_bar.end_s,
        fixed_segment: auth.fixed.get(&bar).copied(),
        rounds_closed: b.closed.len(),
        can_undo: auth.can_undo(),
        can_redo: auth.can_redo(),
        feedback: song.library.search.feedback.name(),
        learned: b.learned_so_far().into_iter().map(|(feature, weight)| LearnedView { feature, weight }).collect(),
        candidates,
        dancers_per_candidate: if song.library.synthesis.role == crate::synthesis::role::RoleSetting::Couple {
            2
        } else {
            1
        },
        server_ms: ms(t0),
    })
}

thread_local! {
    /// A one-thread rayon pool on each of tokio's blocking threads: a request's parallel
    /// iterators run on its own thread, so many requests at once share the cores through the
    /// OS scheduler instead of queueing behind each other in rayon's global pool (measured: a
    /// bar's candidates under 50 clients went from 1 s at p99 to milliseconds).
    static REQUEST_POOL: Option<rayon::ThreadPool> = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .thread_name(|_| "choreo-serve".into())
        .build()
        .ok();
}

/// Runs `f` on tokio's blocking pool, with rayon confined to the calling thread, once a worker
/// is free ([`ServeOptions::workers`], two per core): requests wait their turn first come, first
/// served rather than all sharing the cores at once. Measured with 50 clients that all fix a
/// bar at the same moment (two runs): p99 0.54 and 0.38 s with two per core, 0.76 and 0.68 s
/// with one (the cores idle while a request writes its log line or its answer), 0.69 and
/// 0.86 s with all at once (each 30 ms re-synthesis stretched among the 49 others).
async fn blocking<T: Send + 'static>(
    app: &App,
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    // The permit goes with the work: a client that hangs up does not free its worker while
    // the work still runs.
    let permit = app
        .0
        .compute
        .clone()
        .acquire_owned()
        .await
        .map_err(|e| ApiError::new(StatusCode::SERVICE_UNAVAILABLE, format!("the server is shutting down: {e}")))?;
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        REQUEST_POOL.with(|pool| match pool {
            Some(p) => p.install(f),
            None => f(),
        })
    })
    .await
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, format!("the request's worker failed: {e}")))?
}

/// Runs `f` on a session, on the blocking pool.
async fn with_session<T: Send + 'static>(
    app: App,
    id: String,
    f: impl FnOnce(&str, &mut Live) -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    let live = app.session(&id)?;
    let mut guard = live.lock_owned().await;
    let (a, key) = (app.clone(), id.clone());
    let r = blocking(&app, move || f(&id, &mut guard)).await;
    a.touch(&key);
    r
}

/// Whether a `Host` header names this server: `localhost`, a loopback address, the address it
/// is bound to (any address when bound to all of them), or a name given with `--allow-host`.
/// An IP address cannot be rebound by DNS; a name can, so names are listed (OWASP's DNS
/// rebinding defence).
fn host_allowed(host: &str, options: &ServeOptions) -> bool {
    let host = host.trim().to_ascii_lowercase();
    // The name without its port: `[::1]:8080`, `127.0.0.1:8080`, `localhost`.
    let name = match host.strip_prefix('[') {
        Some(rest) => match rest.split_once(']') {
            Some((ip, port)) if port.is_empty() || port.strip_prefix(':').is_some_and(is_port) => ip.to_string(),
            _ => return false,
        },
        None => match host.rsplit_once(':') {
            Some((n, port)) if is_port(port) => n.to_string(),
            Some(_) => return false,
            None => host.clone(),
        },
    };
    if name.is_empty() {
        return false;
    }
    let bound = options.host.trim_start_matches('[').trim_end_matches(']').to_ascii_lowercase();
    if let Ok(ip) = name.parse::<std::net::IpAddr>() {
        let bound_ip = bound.parse::<std::net::IpAddr>().ok();
        return ip.is_loopback() || bound_ip == Some(ip) || bound_ip.is_some_and(|b| b.is_unspecified());
    }
    name == "localhost" || name == bound || options.allow_hosts.iter().any(|a| a == &name)
}

fn is_port(p: &str) -> bool {
    !p.is_empty() && p.len() <= 5 && p.chars().all(|c| c.is_ascii_digit())
}

/// Every request: its `Host` must name this server ([`host_allowed`]: a page of another site
/// that rebinds its name to this machine is refused), and a request that would change
/// something and says it comes from a page (`Origin`) must come from this server's own page,
/// so no web page open in the same browser can start sessions or judge in a person's name.
async fn guard(State(app): State<App>, req: Request, next: axum::middleware::Next) -> Response {
    let host = req.headers().get(header::HOST).and_then(|h| h.to_str().ok());
    let Some(host) = host.filter(|h| host_allowed(h, &app.0.options)) else {
        let said = req.headers().get(header::HOST).map(|h| String::from_utf8_lossy(h.as_bytes()).into_owned());
        return ApiError::new(
            StatusCode::FORBIDDEN,
            match said {
                Some(h) => format!(
                    "this server does not answer the host {:?}: open it at localhost or its own address, or start it \
                    with --allow-host NAME",
                    crate::util::shown(&h, 80)
                ),
                None => "a request must name its host (the Host header)".to_string(),
            },
        )
        .into_response();
    };
    let safe = matches!(*req.method(), axum::http::Method::GET | axum::http::Method::HEAD);
    if !safe {
        if let Some(origin) = req.headers().get(header::ORIGIN) {
            let from = origin.to_str().ok().and_then(|o| o.split_once("://")).map(|(_, rest)| rest);
            if from.is_none_or(|f| !f.eq_ignore_ascii_case(host)) {
                return ApiError::new(
                    StatusCode::FORBIDDEN,
                    format!(
                        "a request from another site ({}) may not change a session",
                        crate::util::shown(&String::from_utf8_lossy(origin.as_bytes()), 80)
                    ),
                )
                .into_response();
            }
        }
    }
    let _answering = an_export_gives_way_to(req.uri().path()).then(|| Answering::new(&app.0.interactive));
    json_errors(next.run(req).await).await
}

/// Whether an export gives way to a request for `path`: to every request but an export's status
/// and file (the page polls the status while it waits) and a request that waits for the video
/// itself (which the export would otherwise wait for in turn).
fn an_export_gives_way_to(path: &str) -> bool {
    !(path.contains("/exports/") || path.ends_with("/export.mp4"))
}

/// A request counted in [`Inner::interactive`] until it is answered (or dropped unanswered).
struct Answering(Arc<Interactive>);

impl Answering {
    fn new(interactive: &Arc<Interactive>) -> Answering {
        interactive.answering.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Answering(interactive.clone())
    }
}

impl Drop for Answering {
    fn drop(&mut self) {
        use std::sync::atomic::Ordering::SeqCst;
        self.0.last_end_us.store(self.0.now_us().max(1), SeqCst);
        self.0.answering.fetch_sub(1, SeqCst);
    }
}

/// A 4xx that an extractor answered in plain text (a query or a path that does not parse, a
/// body past its limit) said as every other error is: `{"error": ...}`.
async fn json_errors(resp: Response) -> Response {
    let json = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if !resp.status().is_client_error() || json {
        return resp;
    }
    let (parts, body) = resp.into_parts();
    let text = axum::body::to_bytes(body, 64 << 10).await.unwrap_or_default();
    let message = crate::util::shown(String::from_utf8_lossy(&text).trim(), 400);
    let mut out = ApiError::new(parts.status, message).into_response();
    for name in [header::ALLOW, header::CONTENT_RANGE] {
        if let Some(v) = parts.headers.get(&name) {
            out.headers_mut().insert(name, v.clone());
        }
    }
    out
}

async fn asset(uri: axum::http::Uri) -> Response {
    match ASSETS.iter().find(|(p, _, _)| *p == uri.path()) {
        Some((_, bytes, kind)) => {
            ([(header::CONTENT_TYPE, *kind), (header::CACHE_CONTROL, "no-cache")], *bytes).into_response()
        }
        None => not_found(uri).await.into_response(),
    }
}

async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, format!("nothing at {}", uri.path()))
}

async fn method_not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> ApiError {
    ApiError::new(StatusCode::METHOD_NOT_ALLOWED, format!("{method} is not allowed on {}", uri.path()))
}

/// The music file, whole or one byte range (the page's audio element seeks with ranges).
/// A beat grid as the page draws it.
#[derive(Serialize)]
struct GridLine {
    tempo_bpm: f64,
    beats_s: Vec<f64>,
    /// Where each bar starts.
    bars_s: Vec<f64>,
}

#[derive(Serialize)]
struct GridView {
    duration_s: f64,
    beats_per_bar: usize,
    detected: GridLine,
    correction: crate::music::grid::GridCorrection,
    corrected: GridLine,
    /// The metrical level that suits the database's takes ([`crate::music::grid::propose`]).
    proposal: Option<crate::music::grid::Proposal>,
    /// The waveform's envelope: (min, max) per step of `waveform_step_s`.
    waveform_step_s: f64,
    waveform_min: Vec<f32>,
    waveform_max: Vec<f32>,
}

/// The session's beat grid: the detected one, its correction, the corrected one, the
/// proposal of a metrical level and the waveform to draw them on.
async fn session_grid(State(app): State<App>, SessionId(id): SessionId) -> Result<Json<GridView>, ApiError> {
    let song = app.session(&id)?.lock().await.auth.song();
    let entry = app
        .0
        .songs
        .find(&song.music.content_hash)
        .ok_or_else(|| ApiError::new(StatusCode::GONE, "the session's song is no longer offered"))?;
    let detected = app.0.songs.song(&entry).map_err(|e| ApiError::new(StatusCode::GONE, e))?;
    let line = |m: &crate::music::MusicAnalysis| GridLine {
        tempo_bpm: m.tempo_bpm,
        beats_s: m.beats_s.clone(),
        bars_s: m.bars.iter().map(|b| b.start_s).collect(),
    };
    // At most 4000 steps of envelope: enough for a page wide waveform.
    let m = &detected.music;
    let every = m.waveform_min.len().div_ceil(4000).max(1);
    let fold = |v: &[f32], f: fn(f32, f32) -> f32, init: f32| -> Vec<f32> {
        v.chunks(every).map(|c| c.iter().copied().fold(init, f)).collect()
    };
    Ok(Json(GridView {
        duration_s: m.duration_s,
        beats_per_bar: song.music.bars.first().map_or(4, |b| b.beats_s.len().saturating_sub(1).max(1)),
        detected: line(m),
        correction: song.grid.clone(),
        corrected: line(&song.music),
        proposal: crate::music::grid::propose(m.tempo_bpm, &app.0.songs.take_tempi()),
        waveform_step_s: every as f64 / m.frame_rate_hz,
        waveform_min: fold(&m.waveform_min, f32::min, f32::INFINITY),
        waveform_max: fold(&m.waveform_max, f32::max, f32::NEG_INFINITY),
    }))
}

/// The session's song, for the page's player (byte ranges supported).
async fn session_music(State(app): State<App>, SessionId(id): SessionId, headers: HeaderMap) -> Response {
    let hash = match app.session(&id) {
        Ok(live) => live.lock().await.auth.song().music.content_hash.clone(),
        Err(e) => return e.into_response(),
    };
    let Some(entry) = app.0.songs.find(&hash) else {
        return ApiError::new(StatusCode::GONE, "the session's song is no longer offered").into_response();
    };
    let bytes = match entry.bytes() {
        Ok(b) => b,
        Err(e) => return ApiError::new(StatusCode::GONE, format!("the song cannot be read: {e}")).into_response(),
    };
    let bytes = &bytes;
    let kind = entry.content_type();
    let n = bytes.len();
    let range = headers.get(header::RANGE).and_then(|v| v.to_str().ok()).and_then(|v| parse_range(v, n));
    match range {
        Some(Ok((a, b))) => {
            let mut r = (
                StatusCode::PARTIAL_CONTENT,
                [(header::CONTENT_TYPE, kind), (header::ACCEPT_RANGES, "bytes")],
                bytes.slice(a..=b),
            )
                .into_response();
            r.headers_mut()
                .insert(header::CONTENT_RANGE, HeaderValue::from_str(&format!("bytes {a}-{b}/{n}")).expect("ascii"));
            r
        }
        Some(Err(())) => {
            let mut r = ApiError::new(
                StatusCode::RANGE_NOT_SATISFIABLE,
                format!("the range lies outside the file ({n} bytes)"),
            )
            .into_response();
            r.headers_mut()
                .insert(header::CONTENT_RANGE, HeaderValue::from_str(&format!("bytes */{n}")).expect("ascii"));
            r
        }
        None => ([(header::CONTENT_TYPE, kind), (header::ACCEPT_RANGES, "bytes")], bytes.clone()).into_response(),
    }
}

/// `bytes=a-b`, `bytes=a-` or `bytes=-n` against a length; None for anything else (served
/// whole), Err for a range outside the file.
fn parse_range(v: &str, n: usize) -> Option<Result<(usize, usize), ()>> {
    let spec = v.strip_prefix("bytes=")?;
    if spec.contains(',') {
        return None;
    }
    let (a, b) = spec.split_once('-')?;
    let (a, b) = match (a.trim(), b.trim()) {
        ("", s) => {
            let k: usize = s.parse().ok()?;
            (n.saturating_sub(k), n.checked_sub(1)?)
        }
        (a, "") => (a.parse().ok()?, n.checked_sub(1)?),
        (a, b) => (a.parse().ok()?, b.parse::<usize>().ok()?.min(n.saturating_sub(1))),
    };
    Some(if a <= b && b < n { Ok((a, b)) } else { Err(()) })
}

/// `POST /api/sessions` with no body (the first song) or `{"song": ID}`.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct NewSessionBody {
    song: Option<String>,
    /// The beat grid as the person corrected it ([`crate::music::grid`]).
    grid: Option<crate::music::grid::GridCorrection>,
}

async fn create_session(State(app): State<App>, body: Bytes) -> Result<Json<StateView>, ApiError> {
    let body: NewSessionBody = if body.iter().all(|b| b.is_ascii_whitespace()) {
        NewSessionBody::default()
    } else {
        serde_json::from_slice(&body)
            .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, format!("the new session's body: {e}")))?
    };
    let a = app.clone();
    blocking(&app, move || {
        a.start_session(body.song.as_deref(), body.grid.unwrap_or_default(), Instant::now()).map(Json)
    })
    .await
}

/// One song on the page's list.
#[derive(Serialize)]
struct SongView {
    id: String,
    name: String,
    uploaded: bool,
}

#[derive(Serialize)]
struct SongsView {
    songs: Vec<SongView>,
    /// The largest upload accepted, bytes.
    upload_limit: usize,
    extensions: &'static [&'static str],
}

fn song_view(e: &songs::Entry) -> SongView {
    SongView { id: e.id.clone(), name: e.name.clone(), uploaded: e.uploaded }
}

async fn list_songs(State(app): State<App>) -> Json<SongsView> {
    let s = &app.0.songs;
    Json(SongsView {
        songs: s.list().iter().map(|e| song_view(e)).collect(),
        upload_limit: s.upload_limit,
        extensions: songs::AUDIO_EXTENSIONS,
    })
}

/// `POST /api/songs?name=FILE` with the file as the body: decoded and analysed before it is
/// accepted (201 with the song; 413 past the size limit; 422 for what is not audio).
async fn upload_song(
    State(app): State<App>,
    axum::extract::Query(q): axum::extract::Query<HashMap<String, String>>,
    body: axum::body::Body,
) -> Result<Response, ApiError> {
    let name = q.get("name").cloned().unwrap_or_default();
    let limit = app.0.songs.upload_limit;
    if limit == 0 {
        return Err(ApiError::new(StatusCode::FORBIDDEN, songs::UploadError::Off.to_string()));
    }
    let bytes = axum::body::to_bytes(body, limit + 1).await.map_err(|_| {
        ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            songs::UploadError::TooLarge { name: crate::util::shown(&name, 120), limit }.to_string(),
        )
    })?;
    let a = app.clone();
    let e = blocking(&app, move || {
        a.0.songs.upload(&name, &bytes).map_err(|e| {
            let status = match e {
                songs::UploadError::TooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
                songs::UploadError::NotAudioName { .. }
                | songs::UploadError::NotAudio { .. }
                | songs::UploadError::NoBars { .. } => StatusCode::UNPROCESSABLE_ENTITY,
                songs::UploadError::Full(_) => StatusCode::CONFLICT,
                songs::UploadError::Off => StatusCode::FORBIDDEN,
                songs::UploadError::Io(_) => StatusCode::INTERNAL_SERVER_ERROR,
            };
            ApiError::new(status, e.to_string())
        })
    })
    .await?;
    // 201 for a new song; 200 for a file the server already offers (nothing was stored).
    let (e, created) = e;
    Ok((if created { StatusCode::CREATED } else { StatusCode::OK }, Json(song_view(&e))).into_response())
}

async fn resume_session(State(app): State<App>, SessionId(id): SessionId) -> Result<Json<StateView>, ApiError> {
    let a = app.clone();
    blocking(&app, move || a.resume_by_id(&id, Instant::now()).map(Json)).await
}

async fn session_state(State(app): State<App>, SessionId(id): SessionId) -> Result<Json<StateView>, ApiError> {
    with_session(app, id, |id, live| Ok(Json(state_view(id, &live.auth, Instant::now())))).await
}

#[derive(Serialize)]
struct DanceView<'a> {
    version: u64,
    /// One dancer, or a couple's leader and follower.
    dancers: &'a [Poses],
}

/// The whole dance as the page draws it, in the compact binary payload ([`poses::encode`]),
/// built once per change of the dance (the page reads its version from the session's state).
async fn session_dance(State(app): State<App>, SessionId(id): SessionId) -> Result<Response, ApiError> {
    with_session(app, id, |_, live| {
        let version = live.auth.version;
        let bytes = match &live.dance_bytes {
            Some((v, b)) if *v == version => b.clone(),
            _ => {
                let b = Bytes::from(poses::encode(&live.auth.poses));
                live.dance_bytes = Some((version, b.clone()));
                b
            }
        };
        Ok(([(header::CONTENT_TYPE, "application/octet-stream")], bytes).into_response())
    })
    .await
}

/// The same dance as JSON (millimetres, every point): for tools and for reading by eye.
async fn session_dance_json(State(app): State<App>, SessionId(id): SessionId) -> Result<Response, ApiError> {
    with_session(app, id, |_, live| {
        let view = DanceView { version: live.auth.version, dancers: &live.auth.poses };
        Ok(Json(view).into_response())
    })
    .await
}

/// `?bar=K`: the previews of the bar's open round, its candidates in order, each with its
/// dancers (`dancers_per_candidate` in the round), in the binary payload ([`poses::encode`]).
async fn session_previews(
    State(app): State<App>,
    SessionId(id): SessionId,
    axum::extract::Query(q): axum::extract::Query<BarBody>,
) -> Result<Response, ApiError> {
    with_session(app, id, move |_, live| {
        let auth = &live.auth;
        let b = auth.bars.get(&q.bar).ok_or(StepError::NotOpen { bar: q.bar })?;
        let song = auth.song();
        let mut all = Vec::new();
        for &c in &b.open.candidates {
            let p = song
                .preview(q.bar, SegmentId(c))
                .map_err(|e| ApiError::new(StatusCode::CONFLICT, format!("segment {c} cannot be previewed: {e}")))?;
            all.extend(p.iter().cloned());
        }
        Ok(([(header::CONTENT_TYPE, "application/octet-stream")], poses::encode(&all)).into_response())
    })
    .await
}

async fn open_bar(
    State(app): State<App>,
    SessionId(id): SessionId,
    ApiJson(body): ApiJson<BarBody>,
) -> Result<Json<RoundView>, ApiError> {
    with_session(app, id, move |_, live| {
        let t0 = Instant::now();
        live.auth.step(&mut live.log, Action::Open { bar: body.bar })?;
        Ok(Json(round_view(&live.auth, body.bar, t0)?))
    })
    .await
}

#[derive(Serialize)]
struct JudgeView {
    bar: BarIndex,
    round: usize,
    segment: SegmentId,
    verdict: Verdict,
    can_undo: bool,
    server_ms: f64,
}

async fn judge(
    State(app): State<App>,
    SessionId(id): SessionId,
    ApiJson(body): ApiJson<JudgeBody>,
) -> Result<Json<JudgeView>, ApiError> {
    with_session(app, id, move |_, live| {
        let t0 = Instant::now();
        live.auth.step(&mut live.log, Action::Judge { bar: body.bar, segment: body.segment, verdict: body.verdict })?;
        let round = live.auth.bars[&body.bar].open.round;
        Ok(Json(JudgeView {
            bar: body.bar,
            round,
            segment: body.segment,
            verdict: body.verdict,
            can_undo: live.auth.can_undo(),
            server_ms: ms(t0),
        }))
    })
    .await
}

async fn more(
    State(app): State<App>,
    SessionId(id): SessionId,
    ApiJson(body): ApiJson<BarBody>,
) -> Result<Json<RoundView>, ApiError> {
    with_session(app, id, move |_, live| {
        let t0 = Instant::now();
        live.auth.step(&mut live.log, Action::More { bar: body.bar })?;
        Ok(Json(round_view(&live.auth, body.bar, t0)?))
    })
    .await
}

/// A step through the session's one `step` (fix, free, shortlist, repeat, mirror, undo, redo),
/// answered with the timeline as it stands after it.
async fn stepped(app: App, id: String, action: Action) -> Result<Json<StateView>, ApiError> {
    with_session(app, id, move |id, live| {
        let t0 = Instant::now();
        live.auth.step(&mut live.log, action)?;
        Ok(Json(state_view(id, &live.auth, t0)))
    })
    .await
}

async fn fix(
    State(app): State<App>,
    SessionId(id): SessionId,
    ApiJson(b): ApiJson<FixBody>,
) -> Result<Json<StateView>, ApiError> {
    stepped(app, id, Action::Fix { bar: b.bar, segment: b.segment }).await
}

async fn free(
    State(app): State<App>,
    SessionId(id): SessionId,
    ApiJson(b): ApiJson<BarBody>,
) -> Result<Json<StateView>, ApiError> {
    stepped(app, id, Action::Free { bar: b.bar }).await
}

async fn shortlist(
    State(app): State<App>,
    SessionId(id): SessionId,
    ApiJson(b): ApiJson<ShortlistBody>,
) -> Result<Json<StateView>, ApiError> {
    stepped(app, id, Action::Shortlist { bar: b.bar, segment: b.segment, keep: b.keep }).await
}

async fn repeat(
    State(app): State<App>,
    SessionId(id): SessionId,
    ApiJson(b): ApiJson<RepeatBody>,
) -> Result<Json<StateView>, ApiError> {
    stepped(app, id, Action::Repeat { from: b.from, to: b.to, bars: b.bars }).await
}

async fn mirror(
    State(app): State<App>,
    SessionId(id): SessionId,
    ApiJson(b): ApiJson<BarBody>,
) -> Result<Json<StateView>, ApiError> {
    stepped(app, id, Action::Mirror { bar: b.bar }).await
}

async fn undo(State(app): State<App>, SessionId(id): SessionId) -> Result<Json<StateView>, ApiError> {
    stepped(app, id, Action::Undo).await
}

async fn redo(State(app): State<App>, SessionId(id): SessionId) -> Result<Json<StateView>, ApiError> {
    stepped(app, id, Action::Redo).await
}

fn attachment(kind: &'static str, name: String, bytes: Vec<u8>) -> Response {
    let mut r = ([(header::CONTENT_TYPE, kind)], bytes).into_response();
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        r.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    r
}

async fn export_bvh(State(app): State<App>, SessionId(id): SessionId) -> Result<Response, ApiError> {
    export_dancer_bvh(app, id, 0).await
}

/// A couple dance's follower, with the leader's frames (`export.bvh` is the leader's).
async fn export_follow_bvh(State(app): State<App>, SessionId(id): SessionId) -> Result<Response, ApiError> {
    export_dancer_bvh(app, id, 1).await
}

/// Dancer `which` of the session's dance as BVH at the output rate (0: the dance, or a
/// couple's leader; 1: a couple's follower).
async fn export_dancer_bvh(app: App, id: String, which: usize) -> Result<Response, ApiError> {
    with_session(app, id, move |id, live| {
        let mut dancers = live
            .auth
            .song()
            .full_rate_dancers(&live.auth.plan)
            .map_err(|e| ApiError::new(StatusCode::CONFLICT, format!("the dance cannot be assembled: {e}")))?;
        if which >= dancers.len() {
            return Err(ApiError::new(
                StatusCode::NOT_FOUND,
                "this dance has one dancer: its BVH is export.bvh (a follower is exported for role = \"couple\")",
            ));
        }
        let d = dancers.swap_remove(which);
        let text = crate::motion::bvh::bvh_text(&d.skeleton, d.frame_time_s, &d.channels);
        let path = live.log.path().to_path_buf();
        live.log.append(Event::Export { format: "bvh".into() }).map_err(|e| log_failed(&path, e))?;
        let name = if which == 0 { format!("choreo-{id}.bvh") } else { format!("choreo-{id}.follow.bvh") };
        Ok(attachment("text/plain; charset=utf-8", name, text.into_bytes()))
    })
    .await
}

impl App {
    /// Queues an MP4 export of the session's dance as it stands now: its job and place.
    fn submit_export(&self, id: &str, live: &Live) -> Result<(String, usize), ApiError> {
        let plan = live.auth.plan.clone();
        let song = live.auth.song();
        // The job holds the session while it waits and renders: a session with an export
        // pending is in use and is not ended to make room.
        let held = self.session(id)?;
        let (app, session) = (self.clone(), id.to_string());
        let work: exports::Work = Box::new(move |progress| {
            let out = app.0.options.log_dir.join(format!(
                ".{session}-export-{}-{:08x}.mp4",
                std::process::id(),
                rand::random::<u32>()
            ));
            let dancers = song.full_rate_dancers(&plan).map_err(|e| format!("the dance cannot be assembled: {e}"))?;
            // The whole song, intro and ending too, the dancers holding a pose outside the bars.
            let clip = crate::render::whole_song_clip(
                &dancers.iter().collect::<Vec<_>>(),
                &song.music,
                Some(format!("choreo serve | {session}")),
            );
            // The render gives way to the page's requests: while one is being answered (and just
            // after), the render and its encoder wait between frames and ffmpeg is stopped, for
            // at most half a second at a time, so that a server never left idle still finishes
            // its exports (slowly: a frame each half second).
            let interactive = app.0.interactive.clone();
            let give_way = crate::render::GiveWay {
                busy: Arc::new(move || interactive.busy()),
                max_wait: std::time::Duration::from_millis(500),
            };
            crate::render::render_clip_with_progress(
                &clip,
                Some(Path::new(&song.music.path)),
                &out,
                &app.0.options.render,
                &progress,
                Some(give_way),
            )
            .map_err(|e| {
                let _ = std::fs::remove_file(&out);
                format!("the video cannot be rendered here: {e}")
            })?;
            // The log records the export.
            let mut live = held.blocking_lock();
            if let Err(e) = live.log.append(Event::Export { format: "mp4".into() }) {
                tracing::warn!("{}: cannot record the export: {e}", live.log.path().display());
            }
            Ok(out)
        });
        self.0.exports.submit(id, work).map_err(|f| {
            ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                format!(
                    "the export queue is full ({} videos waiting or rendering): try again when one is done",
                    f.capacity
                ),
            )
        })
    }

    /// Job `job` of session `id`: its state (404 for a job of another session).
    fn export_view(&self, id: &str, job: &str) -> Result<ExportView, ApiError> {
        match self.0.exports.status(job) {
            Some((status, session)) if session == id => {
                let file = (status == exports::Status::Done).then(|| format!("/api/sessions/{id}/exports/{job}/file"));
                Ok(ExportView { job: job.to_string(), status, file, capacity: self.0.exports.capacity() })
            }
            _ => Err(ApiError::new(
                StatusCode::NOT_FOUND,
                format!("session {id} has no export {:?}", crate::util::shown(job, 40)),
            )),
        }
    }
}

/// An export job as the page sees it.
#[derive(Serialize)]
struct ExportView {
    job: String,
    #[serde(flatten)]
    status: exports::Status,
    /// Where the video is, once done.
    #[serde(skip_serializing_if = "Option::is_none")]
    file: Option<String>,
    /// Jobs the queue holds at most.
    capacity: usize,
}

/// Queues an export (202 with the job and its place; 429 when the queue is full).
async fn start_export(State(app): State<App>, SessionId(id): SessionId) -> Result<Response, ApiError> {
    let a = app.clone();
    let view = with_session(app, id, move |id, live| {
        let (job, _) = a.submit_export(id, live)?;
        a.export_view(id, &job)
    })
    .await?;
    Ok((StatusCode::ACCEPTED, Json(view)).into_response())
}

async fn export_status(
    State(app): State<App>,
    UrlPath((id, job)): UrlPath<(String, String)>,
) -> Result<Json<ExportView>, ApiError> {
    app.session(&id)?;
    app.export_view(&id, &job).map(Json)
}

async fn export_file(
    State(app): State<App>,
    UrlPath((id, job)): UrlPath<(String, String)>,
) -> Result<Response, ApiError> {
    app.session(&id)?;
    let view = app.export_view(&id, &job)?;
    let Some(path) = app.0.exports.file(&job) else {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!("export {job} is not done yet ({})", view.status_word()),
        ));
    };
    let bytes = tokio::fs::read(&path)
        .await
        .map_err(|e| ApiError::new(StatusCode::GONE, format!("export {job}'s file is gone ({e}): export again")))?;
    Ok(attachment("video/mp4", format!("choreo-{id}.mp4"), bytes))
}

impl ExportView {
    fn status_word(&self) -> String {
        match &self.status {
            exports::Status::Queued { position } => format!("number {position} in the queue"),
            exports::Status::Running { progress } => format!("rendering, {:.0} %", progress * 100.0),
            exports::Status::Done => "done".into(),
            exports::Status::Failed { error } => format!("failed: {error}"),
        }
    }
}

/// The video in one request: queued like any export (so it never holds an interactive
/// worker), answered once it is rendered.
async fn export_mp4(State(app): State<App>, SessionId(id): SessionId) -> Result<Response, ApiError> {
    let a = app.clone();
    let job = with_session(app.clone(), id.clone(), move |id, live| a.submit_export(id, live).map(|(j, _)| j)).await?;
    loop {
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        let view = app.export_view(&id, &job)?;
        match view.status {
            exports::Status::Done => break,
            exports::Status::Failed { error } => return Err(ApiError::new(StatusCode::SERVICE_UNAVAILABLE, error)),
            _ => {}
        }
    }
    export_file(State(app), UrlPath((id, job))).await
}

async fn session_log(State(app): State<App>, SessionId(id): SessionId) -> Result<Response, ApiError> {
    with_session(app, id, |id, live| {
        let path = live.log.path();
        let bytes = std::fs::read(path).map_err(|e| log_failed(path, e))?;
        Ok(attachment("application/x-ndjson", format!("choreo-{id}.jsonl"), bytes))
    })
    .await
}

/// Binds and serves until Ctrl-C; `on_bound` hears the address once it is listening.
pub async fn serve(app: App, on_bound: impl FnOnce(std::net::SocketAddr)) -> anyhow::Result<()> {
    let o = &app.0.options;
    let listener = tokio::net::TcpListener::bind((o.host.as_str(), o.port))
        .await
        .map_err(|e| anyhow::anyhow!("cannot listen on {}:{}: {e}", o.host, o.port))?;
    on_bound(listener.local_addr()?);
    axum::serve(listener, app.router())
        .with_graceful_shutdown(async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{Answering, Interactive, an_export_gives_way_to, parse_range};
    use std::sync::Arc;
    use std::time::{Duration, Instant};

    #[test]
    fn an_export_does_not_give_way_to_its_status_or_to_a_request_waiting_for_its_video() {
        for path in ["/api/sessions/s1/judge", "/api/sessions/s1/open", "/api/sessions/s1/dance", "/"] {
            assert!(an_export_gives_way_to(path), "{path}");
        }
        // A plain GET of the video waits in the export queue: counted, the export would wait
        // for it and it for the export (half a second a frame).
        for path in ["/api/sessions/s1/exports/j1", "/api/sessions/s1/exports/j1/file", "/api/sessions/s1/export.mp4"] {
            assert!(!an_export_gives_way_to(path), "{path}");
        }
    }

    #[test]
    fn an_export_gives_way_while_a_request_is_answered_and_just_after() {
        let i = Arc::new(Interactive::new());
        assert!(!i.busy(), "busy before any request");
        let answering = [Answering::new(&i), Answering::new(&i)];
        assert!(i.busy());
        let [a, b] = answering;
        drop(a);
        assert!(i.busy(), "a request still being answered");
        let t = Instant::now();
        drop(b);
        let just_after = i.busy();
        if t.elapsed() < Interactive::AFTER {
            assert!(just_after, "not busy just after the last request");
        }
        std::thread::sleep(Interactive::AFTER + Duration::from_millis(5));
        assert!(!i.busy(), "still busy {:?} after the last request", Interactive::AFTER);
    }

    #[test]
    fn ranges() {
        assert_eq!(parse_range("bytes=0-9", 100), Some(Ok((0, 9))));
        assert_eq!(parse_range("bytes=90-", 100), Some(Ok((90, 99))));
        assert_eq!(parse_range("bytes=-10", 100), Some(Ok((90, 99))));
        assert_eq!(parse_range("bytes=50-500", 100), Some(Ok((50, 99))));
        assert_eq!(parse_range("bytes=200-300", 100), Some(Err(())));
        assert_eq!(parse_range("bytes=0-1,5-6", 100), None);
        assert_eq!(parse_range("items=0-1", 100), None);
    }
}
