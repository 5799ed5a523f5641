//! Experiments: config-driven sweeps of simulated users over the whole pipeline.
//!
//! How `choreo run CONFIG` works ([`run_experiment`]):
//!
//! 1. [`config::ExperimentConfig`]: the TOML is parsed (unknown keys rejected by name) and
//!    resolved; the resolved form goes to `config.toml` in the output folder.
//! 2. The motion database is built or loaded from the cache, and every track analysed (a track
//!    that fails is reported, its runs skipped).
//! 3. [`grid::grid`]: schedules x rho x users x music x seeds, in config order, each run with a
//!    stable id and seeds derived from what it is ([`grid::session_seed`]), never from the
//!    thread that runs it. `--shard i/N` keeps the runs with index % N == i.
//! 4. Runs whose `done.json` matches their key are skipped (resume); the others run in
//!    parallel on a pool of `--threads` threads ([`run::compute`], [`run::write`]). Each writes
//!    its own tables and `done.json` last, so an interrupted sweep loses only the runs in
//!    flight.
//! 5. [`crate::report::experiment::build`], given the [`report_plan`], merges every finished
//!    run's tables (polars), draws the figures, and writes `index.md` and `manifest.json`;
//!    `choreo report DIR` redoes this step alone (after shards), and `choreo check` compares
//!    two folders.

pub mod config;
pub mod grid;
pub mod run;
pub mod scaling;
pub mod slurm;
pub mod variety;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use rayon::prelude::*;

use crate::report::layout::{self, Invocation, RunRecord};
pub use config::{ExperimentConfig, FixRule, RenderSelection, ScheduleSpec};
pub use grid::{RunSpec, Shard};

use crate::motion::database::{self, BuildInputs};

/// An experiment config is resolved (the defaults that depend on other tables filled), then
/// checked on its own and against its grid, once, when it is read.
impl crate::util::toml_file::TomlFile for config::ExperimentConfig {
    fn apply(&mut self, overrides: &crate::config::Overrides) {
        crate::util::toml_file::TomlFile::apply(&mut self.stages, overrides);
        if let Some(m) = overrides.max_runs {
            self.experiment.max_runs = Some(m);
        }
    }

    fn resolve(self) -> Result<Self, crate::config::InvalidSetting> {
        let resolved = config::ExperimentConfig::resolve(self);
        resolved.validate()?;
        grid::check(&resolved)?;
        Ok(resolved)
    }
}

/// How to run an experiment (the command line's part).
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Output folder. Default (when None): `reports/<experiment name>/`.
    pub out: Option<PathBuf>,
    /// Worker threads for the runs. Default (None): the machine's available parallelism.
    pub threads: Option<usize>,
    pub shard: Shard,
    /// The command line, for the record.
    pub command: Vec<String>,
    /// Leave the merged report to `choreo report DIR` (an array task, whose report job merges
    /// every shard once): the summary's report is then empty.
    pub skip_report: bool,
}

/// What an invocation did.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub out: PathBuf,
    pub runs_in_grid: usize,
    pub runs_in_shard: usize,
    pub skipped_done: usize,
    pub executed: usize,
    pub skipped_music: usize,
    pub failed: Vec<layout::FailedRun>,
    /// Empty with [`RunOptions::skip_report`].
    pub report: crate::report::experiment::ReportSummary,
}

/// The default output folder of an experiment.
pub fn default_out(config: &ExperimentConfig) -> PathBuf {
    PathBuf::from("reports").join(&config.experiment.name)
}

/// Whether a run of the grid is to be rendered.
pub fn selected_for_render(config: &ExperimentConfig, spec: &RunSpec) -> bool {
    match &config.experiment.render {
        RenderSelection::First => spec.index == 0,
        RenderSelection::None => false,
        RenderSelection::Runs(ids) => ids.iter().any(|id| spec.matches_id(id)),
    }
}

/// The default database path for the experiment's motion folder (as `choreo db build` uses).
pub fn db_path(config: &ExperimentConfig) -> PathBuf {
    crate::motion::database::default_db_path(
        &config.stages.paths.cache_dir,
        &config.experiment.motion,
        config.experiment.independent,
    )
}

fn timed<T>(timings: &mut BTreeMap<String, f64>, name: &str, f: impl FnOnce() -> T) -> T {
    let t0 = Instant::now();
    let v = f();
    *timings.entry(name.to_string()).or_insert(0.0) += t0.elapsed().as_secs_f64();
    v
}

/// Runs (or resumes) an experiment and writes its report. Runs that fail are listed in the
/// summary (and the manifest) and retried by the next invocation; the caller decides the exit
/// code. The steps are those of the module's docs.
pub fn run_experiment(config: &ExperimentConfig, options: &RunOptions) -> Result<RunSummary> {
    let started = layout::now_unix_s();
    let t_all = Instant::now();
    // 1. The output folder, with the resolved config.
    let out = options.out.clone().unwrap_or_else(|| default_out(config));
    prepare_folder(config, &out)?;
    let threads =
        options.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("choreo-run-{i}"))
        .build()
        .context("starting the worker threads")?;
    let mut timings = BTreeMap::new();

    // 2. Inputs: the database and the music, inside the pool so that --threads holds everywhere;
    //    then what every run is measured against.
    let (db, db_info) = timed(&mut timings, "prepare.database", || pool.install(|| load_database(config)))?;
    let allowed = crate::synthesis::allowed_segments(&db, &BTreeMap::new(), config.stages.synthesis.role)
        .context("choosing the segments a dance may use")?;
    let (music, music_info) = timed(&mut timings, "prepare.music", || pool.install(|| analyse_music(config)))?;
    let labels = grid::music_labels(&config.experiment.music);
    let reference = timed(&mut timings, "metrics_reference", || {
        crate::metrics::evaluate::Reference::of(&db, &config.stages.metrics)
    });
    let random_alignment =
        timed(&mut timings, "random_baseline", || pool.install(|| random_alignments(config, &db, &music, &labels)));
    let taste = if config.users.iter().any(|u| u.needs_taste_table()) {
        let map = crate::metrics::evaluate::joint_map(&db, &config.stages.metrics);
        Some(
            timed(&mut timings, "taste_table", || pool.install(|| crate::search::TasteTable::compute(&db, map)))
                .context("computing the segment properties the users judge by")?,
        )
    } else {
        None
    };
    // A utility table that cannot be used stops the experiment before any run (it would fail
    // every run of its user).
    for u in &config.users {
        if let crate::search::Policy::Table { utility, .. } = &u.policy {
            crate::search::taste_file::utilities(utility, &db).with_context(|| format!("user {:?}", u.name))?;
        }
    }
    let shared = run::Shared {
        config,
        db: &db,
        allowed: &allowed,
        music: &music,
        out: &out,
        reference: &reference,
        random_alignment: &random_alignment,
        taste: taste.as_ref(),
    };

    // 3. The grid, this shard, and 4. what is left to do.
    // Only this shard's runs are kept (a Slurm task of a large grid holds its slice alone).
    let mut mine: Vec<RunSpec> = Vec::new();
    let mut runs_in_grid = 0usize;
    grid::for_each_run(config, |r| {
        runs_in_grid += 1;
        if options.shard.contains(r.index) {
            mine.push(r);
        }
    });
    let in_shard: Vec<&RunSpec> = mine.iter().collect();
    let todo = pending_runs(&shared, &in_shard);
    if todo.skipped_done > 0 {
        tracing::info!("{} runs already done: skipped", todo.skipped_done);
    }

    // The field's measures over the data (database, synthesized, random), once per experiment.
    if config.experiment.measures_random > 0 && options.shard.contains(0) {
        let tracks: BTreeMap<PathBuf, (String, crate::music::MusicAnalysis)> = config
            .experiment
            .music
            .iter()
            .zip(labels.iter())
            .filter_map(|(p, l)| music.get(p).map(|a| (p.clone(), (l.clone(), a.clone()))))
            .collect();
        let table = timed(&mut timings, "measures_table", || {
            pool.install(|| {
                crate::metrics::measures::compute(
                    &db,
                    &reference,
                    &tracks,
                    &config.stages.synthesis,
                    &config.stages.metrics,
                    config.experiment.measures_random,
                )
            })
        });
        crate::report::measures::write(&table, &out, &config.stages.metrics).context("writing the measures table")?;
    }

    // The runs.
    let t0 = Instant::now();
    let results = execute_runs(&shared, &todo.pending, &pool, &out);
    timings.insert("runs.wall".into(), t0.elapsed().as_secs_f64());
    for (_, r) in &results {
        if let Ok(rec) = r {
            for (stage, s) in &rec.timings_s {
                *timings.entry(format!("runs.{stage}")).or_insert(0.0) += s;
            }
        }
    }
    let failed: Vec<layout::FailedRun> = results
        .iter()
        .filter_map(|(id, r)| r.as_ref().err().map(|e| layout::FailedRun { id: id.clone(), error: format!("{e:#}") }))
        .collect();
    let executed = results.len() - failed.len();
    timings.insert("total".into(), t_all.elapsed().as_secs_f64());

    // The record of this invocation, then 5. the report over everything done so far.
    let inv = Invocation {
        version: layout::RECORD_VERSION,
        started_unix_s: started,
        command: options.command.clone(),
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        git_revision: layout::git_revision(),
        host: layout::host_name(),
        threads,
        shard: options.shard,
        database: db_info,
        music: music_info,
        runs_in_shard: in_shard.len(),
        runs_skipped_done: todo.skipped_done,
        runs_executed: executed,
        runs_skipped_music: todo.skipped_music,
        failed: failed.clone(),
        timings_s: timings,
    };
    let inv_path = layout::invocations_dir(&out).join(format!(
        "shard{}of{}-{}-{}.json",
        options.shard.index,
        options.shard.count,
        (started * 1000.0) as u64,
        std::process::id()
    ));
    crate::util::write_atomic(&inv_path, serde_json::to_string_pretty(&inv)?.as_bytes())
        .with_context(|| format!("writing {}", inv_path.display()))?;
    let report = if options.skip_report {
        Default::default()
    } else {
        crate::report::experiment::build(&out, &report_plan(config))?
    };
    Ok(RunSummary {
        out,
        runs_in_grid,
        runs_in_shard: in_shard.len(),
        skipped_done: todo.skipped_done,
        executed,
        skipped_music: todo.skipped_music,
        failed,
        report,
    })
}

/// Step 1: the output folder, cleared of what a killed run left half-written (never what a live
/// shard beside this one is writing; not at all inside a Slurm job, where the writer may live on
/// another node), with the resolved config in it (written only when it differs, so that the
/// tasks of an array never write it at once).
pub fn prepare_folder(config: &ExperimentConfig, out: &Path) -> Result<()> {
    crate::util::prepare_output_dir(out)?;
    if !slurm::in_slurm_job() {
        let swept = layout::sweep_stale_temporaries(out);
        if !swept.is_empty() {
            tracing::info!(
                "removed {} temporaries left by an interrupted run (first: {})",
                swept.len(),
                swept[0].display()
            );
        }
    }
    let path = layout::config_path(out);
    let text = config.to_toml();
    if std::fs::read_to_string(&path).ok().as_deref() == Some(text.as_str()) {
        return Ok(());
    }
    crate::util::write_atomic(&path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

/// Step 2: the database (built, or loaded from the cache) and its record.
fn load_database(config: &ExperimentConfig) -> Result<(crate::features::Database, layout::DatabaseInfo)> {
    let e = &config.experiment;
    let (manifest, manifest_path) = database::resolve_manifest(&e.motion, e.manifest.as_deref())
        .with_context(|| format!("reading the manifest for {}", e.motion.display()))?;
    let inputs = BuildInputs {
        motion_dir: e.motion.clone(),
        manifest,
        manifest_path: manifest_path.clone(),
        settings: config.stages.motion.clone(),
        database: config.stages.database.clone(),
        independent: e.independent,
    };
    let db_file = db_path(config);
    let built = crate::features::build_or_load(&inputs, &config.stages.features, &db_file)
        .with_context(|| format!("building the motion database from {}", e.motion.display()))?;
    let db = built.db;
    let info = layout::DatabaseInfo {
        path: db_file.display().to_string(),
        name: db.name.clone(),
        key: db.key.clone(),
        motion_dir: e.motion.display().to_string(),
        manifest: manifest_path.map(|p| p.display().to_string()),
        segments: db.segments.len(),
        cache_hit: built.cache_hit,
        files: db
            .inputs
            .iter()
            .map(|s| layout::InputFile { path: s.path.clone(), content_hash: s.content_hash.clone() })
            .collect(),
        skipped: db.skipped.clone(),
    };
    Ok((db, info))
}

/// Step 2: every track analysed (or loaded from the cache); a track that fails is recorded and
/// its runs skipped, and no track at all is an error.
fn analyse_music(
    config: &ExperimentConfig,
) -> Result<(BTreeMap<PathBuf, crate::music::MusicAnalysis>, Vec<layout::MusicInfo>)> {
    let e = &config.experiment;
    let labels = grid::music_labels(&e.music);
    let analysed: Vec<(PathBuf, String, Result<crate::music::MusicAnalysis, crate::music::MusicError>)> = e
        .music
        .par_iter()
        .zip(labels.par_iter())
        .map(|(p, l)| {
            (
                p.clone(),
                l.clone(),
                crate::music::cache::analyze_cached(p, &config.stages.music, Some(&config.stages.paths.cache_dir)),
            )
        })
        .collect();
    let mut music = BTreeMap::new();
    let mut music_info = Vec::new();
    for (path, label, a) in analysed {
        match a {
            Ok(a) => {
                music_info.push(layout::MusicInfo {
                    path: path.display().to_string(),
                    label,
                    content_hash: Some(a.content_hash.clone()),
                    tempo_bpm: Some(a.tempo_bpm),
                    bars: Some(a.bars.len()),
                    duration_s: Some(a.duration_s),
                    error: None,
                });
                for &p in &e.parts {
                    if p >= a.bars.len() {
                        tracing::warn!(
                            "{}: part {p} does not exist (the song has {} bars): skipped for this track",
                            path.display(),
                            a.bars.len()
                        );
                    }
                }
                music.insert(path, a);
            }
            Err(err) => {
                tracing::warn!("music skipped with its runs: {err}");
                music_info.push(layout::MusicInfo {
                    path: path.display().to_string(),
                    label,
                    content_hash: None,
                    tempo_bpm: None,
                    bars: None,
                    duration_s: None,
                    error: Some(err.to_string()),
                });
            }
        }
    }
    if music.is_empty() {
        let errors: Vec<&str> = music_info.iter().filter_map(|m| m.error.as_deref()).collect();
        anyhow::bail!("no music track could be analysed: {}", errors.join("; "));
    }
    Ok((music, music_info))
}

/// Step 2: per track, the Beat Align Scores of random sequences (the runs' random baseline).
fn random_alignments(
    config: &ExperimentConfig,
    db: &crate::features::Database,
    music: &BTreeMap<PathBuf, crate::music::MusicAnalysis>,
    labels: &[String],
) -> BTreeMap<PathBuf, crate::metrics::BeatAlignment> {
    config
        .experiment
        .music
        .par_iter()
        .zip(labels.par_iter())
        .filter_map(|(p, l)| {
            music
                .get(p)
                .and_then(|a| {
                    crate::metrics::measures::random_alignment(
                        db,
                        l,
                        a,
                        &config.stages.synthesis,
                        &config.stages.metrics,
                    )
                })
                .map(|b| (p.clone(), b))
        })
        .collect()
}

/// Step 4: the runs of the shard left to do, each with whether it is rendered.
struct Pending<'a> {
    pending: Vec<(&'a RunSpec, bool)>,
    skipped_done: usize,
    skipped_music: usize,
}

/// Step 4: a run whose `done.json` matches its key and whose files are as written is done;
/// a run whose music could not be analysed is skipped.
fn pending_runs<'a>(shared: &run::Shared, in_shard: &[&'a RunSpec]) -> Pending<'a> {
    let mut todo = Pending { pending: Vec::new(), skipped_done: 0, skipped_music: 0 };
    for &spec in in_shard {
        if !shared.music.contains_key(&spec.music) {
            todo.skipped_music += 1;
            continue;
        }
        let render = selected_for_render(shared.config, spec);
        let key = run::run_key(shared, spec, render);
        match RunRecord::read(shared.out, &spec.id) {
            Some(r) if r.key == key => match r.verify(shared.out) {
                Ok(()) => todo.skipped_done += 1,
                Err(why) => {
                    tracing::warn!("run {}: done, but {why}: it is run again", spec.id);
                    todo.pending.push((spec, render));
                }
            },
            _ => todo.pending.push((spec, render)),
        }
    }
    todo
}

/// Step 4: the runs, in parallel on the pool; their tables are written by one writer thread
/// outside the pool (polars runs its own pool, and a rayon worker that waits on another pool
/// steals work meanwhile, which would nest runs inside each other's writes). Sorted by run id.
fn execute_runs(
    shared: &run::Shared,
    pending: &[(&RunSpec, bool)],
    pool: &rayon::ThreadPool,
    out: &Path,
) -> Vec<(String, Result<RunRecord>)> {
    let bar = crate::util::progress_bar(pending.len() as u64, "runs");
    let mut results: Vec<(String, Result<RunRecord>)> = std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::channel::<(String, Result<run::RunResult>)>();
        let bar = &bar;
        let writer = scope.spawn(move || {
            let mut done = Vec::new();
            for (id, r) in rx {
                let r = r.and_then(|res| run::write(out, res));
                if let Err(e) = &r {
                    tracing::error!("run {id} failed: {e:#}");
                }
                bar.inc(1);
                done.push((id, r));
            }
            done
        });
        pool.install(|| {
            pending.par_iter().for_each_with(tx, |tx, (spec, render)| {
                // A stale record must not survive a failed rerun.
                let _ = std::fs::remove_file(layout::done_path(out, &spec.id));
                let _ = tx.send((spec.id.clone(), run::compute(shared, spec, *render)));
            })
        });
        writer.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    });
    results.sort_by(|a, b| a.0.cmp(&b.0));
    bar.finish_and_clear();
    results
}

/// What the report needs to know of the experiment (plain data; see
/// [`crate::report::experiment::ReportPlan`]).
pub fn report_plan(config: &ExperimentConfig) -> crate::report::experiment::ReportPlan {
    let e = &config.experiment;
    crate::report::experiment::ReportPlan {
        name: e.name.clone(),
        rounds: config.rounds(),
        seeds: e.seeds.clone(),
        parts: e.parts.clone(),
        users: e.users.len(),
        tracks: e.music.len(),
        fix: e.fix.name().to_string(),
        schedules: e.schedules.iter().map(|s| (s.name.clone(), s.tau.label())).collect(),
        references: config.references().iter().map(|b| b.name().to_string()).collect(),
        bootstrap_draws: e.bootstrap_draws,
        select_on_even_seeds: e.select_on == config::SelectOn::EvenSeeds,
        target_radius_d: config.stages.search.target_radius_d,
        runs: {
            let mut runs = Vec::new();
            grid::for_each_run(config, |r| {
                runs.push(crate::report::experiment::PlannedRun {
                    id: r.id,
                    schedule: r.schedule,
                    schedule_of: r.schedule_of,
                    rho_label: r.rho_label,
                    searched: r.arm == crate::search::Arm::Search,
                })
            });
            runs
        },
    }
}

/// Loads the resolved config an experiment folder holds.
pub fn load_folder_config(dir: &Path) -> Result<ExperimentConfig> {
    let p = layout::config_path(dir);
    if !p.is_file() {
        anyhow::bail!("{} has no config.toml: is it the output folder of `choreo run`?", dir.display());
    }
    Ok(ExperimentConfig::load(&p)?)
}
