//! `choreo serve`: the authoring page for one song over one database, in a browser.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::{GlobalArgs, load_config};

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The motion database (from `choreo db build`).
    #[arg(long, value_name = "DB")]
    pub db: PathBuf,
    /// The song to dance to, or a folder of songs to choose from on the page (its audio
    /// files: wav, mp3, ogg, flac, m4a). Songs uploaded from the page are kept in the log
    /// folder's `songs/` and offered again after a restart.
    #[arg(long, value_name = "FILE|DIR")]
    pub music: PathBuf,
    /// The largest song the page may upload, in megabytes (0: no uploads).
    #[arg(long, value_name = "MB", default_value_t = 64)]
    pub upload_limit_mb: u32,
    /// The address to listen on (loopback by default: the page is for the person at this
    /// machine).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// The port (0: any free port; the address is printed).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Where each session's log (JSON lines) is written.
    #[arg(long, value_name = "DIR", default_value = "reports/sessions")]
    pub log_dir: PathBuf,
    /// Sessions held at once.
    #[arg(long, default_value_t = 256)]
    pub max_sessions: usize,
    /// Requests computed at once; the rest wait their turn, first come, first served
    /// (0: two per core).
    #[arg(long, default_value_t = 0)]
    pub workers: usize,
    /// When the server holds --max-sessions, the session idle the longest makes way for a new
    /// one if it has been idle this many seconds (its log stays).
    #[arg(long, value_name = "SECONDS", default_value_t = 600.0)]
    pub evict_idle_s: f64,
    /// MP4 exports waiting or rendering at once (past it an export is refused, 429).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub export_queue: u16,
    /// Threads rendering exports, apart from the interactive workers (at a lower CPU priority).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=16))]
    pub export_workers: u16,
    /// A host name the server answers beside localhost, loopback addresses and the address it
    /// listens on (repeatable): the name the page is opened at, e.g. behind a proxy. Any other
    /// `Host` is refused (a defence against DNS rebinding).
    #[arg(long, value_name = "NAME")]
    pub allow_host: Vec<String>,
    /// Resume the session a log records (from --log-dir or elsewhere), exactly as it stood:
    /// it goes on in the same log, and the page opens on it at `/?session=ID` (the address is
    /// printed). The log must come from this database, song and settings.
    #[arg(long, value_name = "LOG")]
    pub resume: Option<PathBuf>,
}

pub fn run(args: ServeArgs, global: &GlobalArgs) -> Result<()> {
    for name in &args.allow_host {
        let ok = !name.is_empty()
            && name.len() <= 253
            && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '.'));
        if !ok {
            anyhow::bail!(
                "--allow-host {:?} is not a host name (letters, digits, '-' and '.')",
                crate::util::shown(name, 80)
            );
        }
    }
    if !(args.evict_idle_s.is_finite() && args.evict_idle_s >= 0.0) {
        anyhow::bail!("--evict-idle-s must be a finite number of seconds >= 0, got {}", args.evict_idle_s);
    }
    let config = load_config(global)?;
    let db = crate::features::read_database(&args.db)?;
    let library = crate::session::Library::new(db, config.search.clone(), config.synthesis.clone())
        .context("choosing the segments a dance may use")?;
    let songs = crate::serve::songs::Songs::open(
        std::sync::Arc::new(library),
        &args.music,
        config.music.clone(),
        Some(config.paths.cache_dir.clone()),
        args.log_dir.join("songs"),
        args.upload_limit_mb as usize * 1_000_000,
    )?;
    let options = crate::serve::ServeOptions {
        host: args.host.clone(),
        port: args.port,
        log_dir: args.log_dir.clone(),
        max_sessions: args.max_sessions.max(1),
        workers: args.workers,
        evict_idle_s: args.evict_idle_s,
        allow_hosts: args.allow_host.iter().map(|h| h.to_ascii_lowercase()).collect(),
        export_queue: usize::from(args.export_queue),
        export_workers: usize::from(args.export_workers),
        render: config.render.clone(),
    };
    let app = crate::serve::App::new(songs, options)?;
    let resumed = match &args.resume {
        Some(log) => Some(app.resume(log)?),
        None => None,
    };
    let rt =
        tokio::runtime::Builder::new_multi_thread().enable_all().build().context("starting the server's runtime")?;
    let log_dir = args.log_dir.clone();
    rt.block_on(crate::serve::serve(app, move |addr| {
        use std::io::Write;
        println!("choreo serve: http://{addr}/ (session logs in {}; Ctrl-C stops)", log_dir.display());
        if let Some(id) = &resumed {
            println!("resumed session {id}: http://{addr}/?session={id}");
        }
        let _ = std::io::stdout().flush();
    }))
}
