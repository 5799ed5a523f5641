//! One run of the grid, the paper's loop end to end ([`compute`], then [`write`]):
//!
//! 1. [`search_parts`]: for each part the simulated user searches and likes; the fix rule picks
//!    the segments to keep; each session is scored in the user's own taste.
//! 2. The rest of the dance is synthesized around the fixed bars.
//! 3. The dance is measured.
//! 4. [`render_video`]: if selected, it is rendered with its music.
//! 5. [`junction_rows`] and [`run_row`]: the tables' rows; [`write`] writes them, then
//!    `done.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;

use super::config::{ExperimentConfig, FixRule};
use super::grid::{self, RunSpec};
use crate::music::MusicAnalysis;
use crate::report::layout::{self, RenderOutcome, RunRecord, SkippedPart};
use crate::report::runs::{JunctionRow, RoundRow, RunRow, junctions_table, rounds_table, runs_table};
use crate::search::{self, Round};

/// What every run shares: the resolved config, the database, the analysed music.
pub struct Shared<'a> {
    pub config: &'a ExperimentConfig,
    pub db: &'a crate::features::Database,
    /// Segments the search may show (one skeleton, as synthesis needs).
    pub allowed: &'a [bool],
    /// Analyses by music path (only the tracks that could be analysed).
    pub music: &'a BTreeMap<std::path::PathBuf, MusicAnalysis>,
    /// The experiment folder.
    pub out: &'a Path,
    /// What dances are measured against (computed once for the database).
    pub reference: &'a crate::metrics::evaluate::Reference,
    /// Per track, the Beat Align Scores of random sequences (the runs' random baseline).
    pub random_alignment: &'a BTreeMap<PathBuf, crate::metrics::BeatAlignment>,
    /// Segment properties for the users that need them (computed once).
    pub taste: Option<&'a search::TasteTable>,
}

/// Everything one run computed, before it is written.
pub struct RunResult {
    pub rounds: Vec<RoundRow>,
    pub run: RunRow,
    pub junctions: Vec<JunctionRow>,
    pub record: RunRecord,
}

/// The key of a run: a hash of everything that shapes its results. A `done.json` with another
/// key (the config or an input changed) does not count as done.
pub fn run_key(shared: &Shared, spec: &RunSpec, render: bool) -> String {
    let c = shared.config;
    let mut h = crate::util::KeyHasher::new();
    h.add("record", &layout::RECORD_VERSION.to_le_bytes());
    h.add("spec", serde_json::to_string(spec).unwrap_or_default().as_bytes());
    for (name, value) in [
        ("motion", serde_json::to_string(&c.stages.motion)),
        ("music", serde_json::to_string(&c.stages.music)),
        ("features", serde_json::to_string(&c.stages.features)),
        ("search", serde_json::to_string(&c.stages.search)),
        ("synthesis", serde_json::to_string(&c.stages.synthesis)),
        ("metrics", serde_json::to_string(&c.stages.metrics)),
        ("parts", serde_json::to_string(&c.experiment.parts)),
        ("fix", serde_json::to_string(&c.experiment.fix)),
    ] {
        h.add(name, value.unwrap_or_default().as_bytes());
    }
    h.add("db", shared.db.key.as_bytes());
    // A replayed session log is an input: its content, not only its name.
    if let crate::search::Policy::Replay { log } = &spec.profile.policy {
        h.add("replay-log", &std::fs::read(log).unwrap_or_default());
    }
    // So is a utility table.
    if let crate::search::Policy::Table { utility, .. } = &spec.profile.policy {
        h.add("utility-table", &std::fs::read(utility).unwrap_or_default());
    }
    h.add("music-content", shared.music.get(&spec.music).map(|m| m.content_hash.as_str()).unwrap_or("").as_bytes());
    h.add("render", &[render as u8]);
    if render {
        h.add("render-settings", serde_json::to_string(&c.stages.render).unwrap_or_default().as_bytes());
    }
    h.finish()
}

/// The search settings of one run: the shared ones with the run's tau, rho and rounds.
pub fn search_settings(config: &ExperimentConfig, spec: &RunSpec) -> search::SearchSettings {
    let mut s = config.stages.search.clone();
    s.tau = spec.tau.clone();
    s.rho = spec.rho.clone();
    s.rounds = config.rounds();
    s.normalize_sim = spec.normalize_sim;
    if spec.feedback_space.is_some() {
        s.feedback_space = spec.feedback_space;
    }
    if let Some(kind) = spec.feedback {
        s.feedback = kind;
    }
    s
}

/// The segment fixed for a searched part under `rule`, if any.
pub fn fixed_segment(session: &crate::session::simulate::SessionResult, rule: FixRule) -> Option<usize> {
    let last_liked = || session.rounds.iter().rev().find_map(|r| r.liked.first().copied());
    match rule {
        FixRule::None => None,
        FixRule::LastLiked => last_liked(),
        FixRule::BestLiked => session.best_liked.or_else(last_liked),
    }
}

/// Rounds (1-based) at which hit and regret are reported, besides the last.
pub const SCORED_ROUNDS: [usize; 3] = [1, 3, 5];

/// hit and regret by round r (1-based; the last round when the session is shorter).
fn score_at(rounds: &[Round], r: usize) -> (Option<f64>, Option<f64>) {
    let Some(round) = rounds.get(r.min(rounds.len()).saturating_sub(1)) else { return (None, None) };
    (round.hit.map(|h| h as u8 as f64), round.regret)
}

/// Rounds-to-target of one session: first round index + 1 at which the target was found.
fn rounds_to_target(rounds: &[Round]) -> Option<f64> {
    rounds.iter().position(|r| r.target_found == Some(true)).map(|i| (i + 1) as f64)
}

fn mean(v: &[f64]) -> f64 {
    crate::util::mean(v).unwrap_or(f64::NAN)
}

/// Computes one run (no files written except the video, when `render` is set), in the steps of
/// the module's docs: search every part and fix what the user liked ([`search_parts`]),
/// synthesize the rest, measure it, render it ([`render_video`]), then the rows
/// ([`junction_rows`], [`run_row`]).
pub fn compute(shared: &Shared, spec: &RunSpec, render: bool) -> anyhow::Result<RunResult> {
    let config = shared.config;
    let db = shared.db;
    let mut timings = BTreeMap::new();
    let music = shared
        .music
        .get(&spec.music)
        .ok_or_else(|| anyhow::anyhow!("{}: the music was not analysed", spec.music.display()))?;

    // 1. Search each part; fix what the user liked.
    let t0 = Instant::now();
    let searched = search_parts(shared, spec, music)?;
    timings.insert("search".to_string(), t0.elapsed().as_secs_f64());

    // 2. Synthesize the rest.
    let t0 = Instant::now();
    let mut synth = config.stages.synthesis.clone();
    synth.seed = grid::synthesis_seed(spec, config.stages.synthesis.seed);
    let (plan, dance) = crate::synthesis::synthesize(db, music, &searched.fixed, &synth).context("synthesis")?;
    timings.insert("synthesis".to_string(), t0.elapsed().as_secs_f64());

    // 3. Measure it.
    let t0 = Instant::now();
    let random = crate::metrics::evaluate::RandomBaseline::Given(shared.random_alignment.get(&spec.music));
    let eval = crate::metrics::evaluate::evaluate_synthesis_with(
        db,
        shared.reference,
        music,
        &plan,
        &dance,
        &synth,
        &config.stages.metrics,
        random,
    );
    timings.insert("metrics".to_string(), t0.elapsed().as_secs_f64());

    // 4. Render it (a failure is recorded, never fatal).
    let render_outcome = render.then(|| {
        let t0 = Instant::now();
        let outcome = render_video(shared, spec, music, &dance);
        timings.insert("render".to_string(), t0.elapsed().as_secs_f64());
        outcome
    });

    // 5. The rows and the record.
    let run = spec.index as u32;
    let junctions = junction_rows(db, run, &plan, &searched.parts, &eval);
    let row = run_row(config, spec, &searched, &plan, &eval, render_outcome.as_ref());
    let record = RunRecord {
        version: layout::RECORD_VERSION,
        index: spec.index,
        id: spec.id.clone(),
        key: run_key(shared, spec, render),
        seed: spec.seed,
        timings_s: timings,
        skipped_parts: searched.skipped,
        render: render_outcome,
        files: BTreeMap::new(),
    };
    Ok(RunResult { rounds: searched.round_rows, run: row, junctions, record })
}

/// What the search of a run's parts gave: the round rows, the parts searched and skipped, the
/// fixed segments, and the per-session scores the runs table summarises.
pub struct Searched {
    pub round_rows: Vec<RoundRow>,
    /// Parts searched (sorted, distinct) and parts past the end of the song.
    pub parts: Vec<usize>,
    pub skipped: Vec<SkippedPart>,
    /// Bar -> segment fixed by the fix rule.
    pub fixed: crate::synthesis::FixedBars,
    /// Rounds until the target was shown (NaN: never), for sessions with a target.
    pub to_target: Vec<f64>,
    pub has_target: bool,
    /// Diversity of each session's last round, and of every round.
    pub final_diversity: Vec<f64>,
    pub all_diversity: Vec<f64>,
    /// Each session's best target D in its last round.
    pub final_best: Vec<f64>,
    /// hit and regret of each session at [`SCORED_ROUNDS`] and the last round.
    pub hits: Vec<Vec<f64>>,
    pub regrets: Vec<Vec<f64>>,
}

/// Runs a session on every part of the run (in bar order), applies the fix rule, and scores.
pub fn search_parts(shared: &Shared, spec: &RunSpec, music: &MusicAnalysis) -> anyhow::Result<Searched> {
    let config = shared.config;
    let bars = music.bars.len();
    let rms: Vec<f64> = music.bars.iter().map(|b| b.rms_mean).collect();
    let pct = crate::features::percentiles(&rms);
    let settings = search_settings(config, spec);
    let run = spec.index as u32;
    let mut s = Searched {
        round_rows: Vec::new(),
        parts: Vec::new(),
        skipped: Vec::new(),
        fixed: Default::default(),
        to_target: Vec::new(),
        has_target: false,
        final_diversity: Vec::new(),
        all_diversity: Vec::new(),
        final_best: Vec::new(),
        hits: vec![Vec::new(); SCORED_ROUNDS.len() + 1],
        regrets: vec![Vec::new(); SCORED_ROUNDS.len() + 1],
    };
    let mut parts: Vec<usize> = config.experiment.parts.clone();
    parts.sort_unstable();
    parts.dedup();
    for &part in &parts {
        if part >= bars {
            s.skipped.push(SkippedPart { music: spec.music.display().to_string(), part, bars });
            continue;
        }
        s.parts.push(part);
        let inputs = crate::session::simulate::SessionInputs {
            settings: &settings,
            music_percentile: pct[part],
            user: &spec.profile,
            seed: grid::session_seed(spec, part),
            allowed: Some(shared.allowed),
            arm: spec.arm,
            taste: shared.taste,
            part: Some(part),
            music_hash: Some(&music.content_hash),
            taste_seed: Some(grid::taste_seed(spec)),
        };
        let session =
            crate::session::simulate::run_arm(shared.db, &inputs).with_context(|| format!("part {part}: search"))?;
        if let Some(seg) = fixed_segment(&session, config.experiment.fix) {
            s.fixed.insert(part.into(), seg.into());
        }
        s.score(&session.rounds, config.rounds());
        s.round_rows.extend(round_rows(run, part, &session.rounds, &feedback_name(spec, &settings)));
    }
    Ok(s)
}

impl Searched {
    /// Adds one session's scores.
    fn score(&mut self, rounds: &[Round], last_round: usize) {
        for (k, &r) in SCORED_ROUNDS.iter().chain(std::iter::once(&last_round)).enumerate() {
            let (h, g) = score_at(rounds, r);
            if let Some(h) = h {
                self.hits[k].push(h);
            }
            if let Some(g) = g {
                self.regrets[k].push(g);
            }
        }
        if rounds.iter().any(|r| r.target_found.is_some()) {
            self.has_target = true;
            self.to_target.push(rounds_to_target(rounds).unwrap_or(f64::NAN));
            if let Some(d) = rounds.last().and_then(|r| r.best_target_d) {
                self.final_best.push(d);
            }
        }
        if let Some(last) = rounds.last() {
            self.final_diversity.push(last.diversity);
        }
        self.all_diversity.extend(rounds.iter().map(|r| r.diversity));
    }
}

/// The rounds table's rows of one session.
fn round_rows(run: u32, part: usize, rounds: &[Round], feedback: &str) -> Vec<RoundRow> {
    let u32s = |v: &[usize]| v.iter().map(|&x| x as u32).collect::<Vec<u32>>();
    rounds
        .iter()
        .map(|r| RoundRow {
            run,
            part: part as u32,
            round: r.round as u32,
            tau: r.tau,
            rho: r.rho,
            diversity: r.diversity,
            mean_rel: r.mean_rel,
            candidates: u32s(&r.candidates),
            liked: u32s(&r.liked),
            rejected: u32s(&r.rejected),
            best_target_d: r.best_target_d,
            target_found: r.target_found,
            hit: r.hit,
            regret: r.regret,
            regret_pct: r.regret_pct,
            phi_div_p10: r.phi.div_p10,
            phi_div_p90: r.phi.div_p90,
            phi_sim_p10: r.phi.sim_p10,
            phi_sim_p90: r.phi.sim_p90,
            feedback: feedback.to_string(),
        })
        .collect()
}

/// The feedback kind a run's search uses (`rocchio`, `learned`): its own for the search, the
/// kind of the arm it mirrors for `no_feedback` and `random_music`, empty for the baselines
/// that use none (`random`, `music_fit`).
fn feedback_name(spec: &RunSpec, settings: &search::SearchSettings) -> String {
    match spec.arm {
        search::Arm::Random | search::Arm::MusicFit => String::new(),
        _ => settings.feedback.name().to_string(),
    }
}

/// Renders a run's dance with its music into `videos/`; a failure is recorded in the outcome.
pub fn render_video(
    shared: &Shared,
    spec: &RunSpec,
    music: &MusicAnalysis,
    dance: &crate::synthesis::Dance,
) -> RenderOutcome {
    let rel = layout::video_rel(&spec.id);
    let out = shared.out.join(&rel);
    let title = format!(
        "{} | tau {} | rho {} | {} | seed {}",
        spec.schedule,
        spec.tau.label(),
        spec.rho_label,
        spec.user,
        spec.seed
    );
    let rendered = std::fs::create_dir_all(layout::videos_dir(shared.out))
        .map_err(|e| format!("{}: {e}", layout::videos_dir(shared.out).display()))
        .and_then(|_| {
            let clip = crate::render::dance_clip(dance, music, Some(title));
            crate::render::render_clip(&clip, Some(&spec.music), &out, &shared.config.stages.render)
                .map_err(|e| e.to_string())
        });
    match rendered {
        Ok(report) => {
            RenderOutcome { video: Some(rel), error: None, adapter: Some(report.adapter), frames: Some(report.frames) }
        }
        Err(e) => {
            tracing::warn!("run {}: rendering failed (the results are kept): {e}", spec.id);
            RenderOutcome { video: None, error: Some(e), adapter: None, frames: None }
        }
    }
}

/// The junctions table's rows: one per bar of the dance.
pub fn junction_rows(
    db: &crate::motion::MotionDatabase,
    run: u32,
    plan: &crate::synthesis::Plan,
    searched: &[usize],
    eval: &crate::metrics::evaluate::SynthesisEval,
) -> Vec<JunctionRow> {
    plan.bars
        .iter()
        .enumerate()
        .map(|(k, b)| JunctionRow {
            successor: (k > 0).then(|| db.true_successor(plan.bars[k - 1].segment) == Some(b.segment)),
            warp: b.warp,
            angular_jump: k.checked_sub(1).and_then(|j| eval.junction_jumps.get(j).copied()),
            angular_jump_db_p99: eval.jump_reference.p99,
            run,
            bar: b.bar as u32,
            segment: b.segment as u32,
            fixed: b.fixed,
            searched: searched.contains(&b.bar),
            source_file: b.source_file.clone(),
            s_seg: b.s_seg,
            cost: b.cost,
        })
        .collect()
}

/// The runs table's row of a run.
pub fn run_row(
    config: &ExperimentConfig,
    spec: &RunSpec,
    s: &Searched,
    plan: &crate::synthesis::Plan,
    eval: &crate::metrics::evaluate::SynthesisEval,
    render: Option<&RenderOutcome>,
) -> RunRow {
    let s_segs: Vec<f64> = plan.bars.iter().filter_map(|b| b.s_seg).collect();
    let mut warps: Vec<f64> = plan.bars.iter().map(|b| b.warp).collect();
    warps.sort_by(f64::total_cmp);
    let rounds_n = config.rounds() as f64;
    let to_target = &s.to_target;
    let found = to_target.iter().filter(|x| x.is_finite()).count();
    let dist = eval.distributions.as_ref();
    let ba = &eval.beat_alignment;
    RunRow {
        run: spec.index as u32,
        run_id: spec.id.clone(),
        schedule: spec.schedule.clone(),
        schedule_of: spec.schedule_of.clone(),
        normalize_sim: spec.normalize_sim,
        feedback_space: search_settings(config, spec).feedback_space.map(|f| f.name().to_string()).unwrap_or_default(),
        feedback: feedback_name(spec, &search_settings(config, spec)),
        taste: spec.profile.describe_taste(grid::taste_seed(spec)),
        taste_unit: spec.profile.taste_unit().name().to_string(),
        decider: spec.profile.decider.name().to_string(),
        hit: s.hits.iter().map(|v| (!v.is_empty()).then(|| mean(v))).collect(),
        regret: s.regrets.iter().map(|v| (!v.is_empty()).then(|| mean(v))).collect(),
        tau: spec.tau.label(),
        rho: spec.rho_label.clone(),
        user: spec.user.clone(),
        music: spec.music_label.clone(),
        seed: spec.seed as i64,
        parts: s.parts.iter().map(|&p| p as u32).collect(),
        parts_skipped: s.skipped.iter().map(|p| p.part as u32).collect(),
        rounds: config.rounds() as u32,
        rounds_to_target: to_target.clone(),
        targets_found: found as u32,
        target_found_fraction: (s.has_target && !to_target.is_empty()).then(|| found as f64 / to_target.len() as f64),
        mean_rounds_to_target: (s.has_target && !to_target.is_empty()).then(|| {
            mean(&to_target.iter().map(|&x| if x.is_finite() { x } else { rounds_n + 1.0 }).collect::<Vec<_>>())
        }),
        final_diversity: mean(&s.final_diversity),
        mean_diversity: mean(&s.all_diversity),
        final_best_target_d: (!s.final_best.is_empty()).then(|| mean(&s.final_best)),
        bars: plan.bars.len() as u32,
        fixed_bars: plan.bars.iter().filter(|b| b.fixed).count() as u32,
        mean_s_seg: plan.mean_s_seg,
        min_s_seg: s_segs.iter().copied().fold(f64::NAN, f64::min),
        random_mean_s_seg: plan.random_mean_s_seg,
        total_cost: plan.total_cost,
        bas_sigma_s: ba.sigma_s,
        bas_music_to_motion: ba.music_to_motion,
        bas_motion_to_music: ba.motion_to_music,
        random_bas_music_to_motion: eval.random_beat_alignment.as_ref().map(|b| b.music_to_motion),
        random_bas_motion_to_music: eval.random_beat_alignment.as_ref().map(|b| b.motion_to_music),
        original_bas_music_to_motion: eval.original_beat_alignment.as_ref().map(|b| b.music_to_motion),
        original_bas_motion_to_music: eval.original_beat_alignment.as_ref().map(|b| b.motion_to_music),
        physical_foot_contact: eval.physical_foot_contact,
        successor_share: plan.playback.successor_share,
        longest_replay_bars: plan.playback.longest_replay_bars as u32,
        longest_take_run_bars: plan.playback.longest_take_run_bars as u32,
        takes_used: plan.playback.takes_used as u32,
        segments_used: plan.playback.segments_used as u32,
        role: plan.role.clone(),
        role_switches: plan.playback.role_switches as u32,
        junction_jump_share: eval.junction_jump_share,
        warp_min: warps.first().copied().unwrap_or(f64::NAN),
        warp_median: crate::util::median(&warps).unwrap_or(f64::NAN),
        warp_max: warps.last().copied().unwrap_or(f64::NAN),
        foot_skating_ratio: eval.foot_skating_ratio,
        junction_max_speed_m_s: eval.continuity.junction_max_speed_m_s,
        inside_max_speed_m_s: eval.continuity.inside_max_speed_m_s,
        fid_k: dist.and_then(|d| d.kinetic.as_ref()).map(|k| k.fid),
        div_k: dist.and_then(|d| d.kinetic.as_ref()).map(|k| k.div),
        fid_g: dist.and_then(|d| d.geometric.as_ref()).map(|k| k.fid),
        div_g: dist.and_then(|d| d.geometric.as_ref()).map(|k| k.div),
        video: render.and_then(|r| r.video.clone()).unwrap_or_default(),
    }
}

/// Writes a run's tables, then its `done.json` (last, atomically).
pub fn write(out: &Path, mut result: RunResult) -> anyhow::Result<RunRecord> {
    let dir = layout::run_dir(out, &result.record.id);
    let t0 = Instant::now();
    for (table, stem) in [
        (rounds_table(&result.rounds), "rounds"),
        (runs_table(std::slice::from_ref(&result.run)), "run"),
        (junctions_table(&result.junctions), "junctions"),
    ] {
        let mut df = table.to_frame(false)?;
        let path = dir.join(format!("{stem}.parquet"));
        crate::report::tables::write_parquet(&mut df, &path)?;
        let bytes = std::fs::read(&path).map_err(|e| anyhow::anyhow!("reading back {}: {e}", path.display()))?;
        result
            .record
            .files
            .insert(format!("runs/{}/{stem}.parquet", result.record.id), crate::util::content_hash(&bytes));
    }
    if let Some(video) = result.record.render.as_ref().and_then(|r| r.video.clone()) {
        let path = out.join(&video);
        let bytes = std::fs::read(&path).map_err(|e| anyhow::anyhow!("reading back {}: {e}", path.display()))?;
        result.record.files.insert(video, crate::util::content_hash(&bytes));
    }
    result.record.timings_s.insert("write".to_string(), t0.elapsed().as_secs_f64());
    let json = serde_json::to_string_pretty(&result.record)?;
    let done = layout::done_path(out, &result.record.id);
    crate::util::write_atomic(&done, json.as_bytes())
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", done.display()))?;
    Ok(result.record)
}
