//! The report of an experiment folder: merge every finished run's tables (polars, sorted by
//! run and then part/round or bar), draw the figures, write `index.md` and `manifest.json`.
//! Reads only the folder (no motion or music), so that `choreo report DIR` works anywhere the
//! folder is, for example after the shards of a batch job.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use polars::prelude::DataFrame;
use serde::Serialize;

use super::layout::{self, Invocation, RunRecord, SkippedPart};
use super::sweep_figures::{Histograms, Line, LinePanel, LinePanels, Point, RoundsToTarget};
use super::tables::{self, column_f64, column_str};

/// The merged tables of an experiment folder.
pub struct Merged {
    pub rounds: DataFrame,
    pub runs: DataFrame,
    pub junctions: DataFrame,
    /// Records of the runs merged, in grid order.
    pub records: Vec<RunRecord>,
    /// Grid runs with no (readable) results.
    pub missing: Vec<String>,
}

/// Reads every finished run of the grid and stacks its tables.
pub fn merge(dir: &Path, grid: &[PlannedRun]) -> Result<Merged> {
    let (mut rounds, mut runs, mut junctions, mut records, mut missing) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for spec in grid {
        let Some(rec) = RunRecord::read(dir, &spec.id) else {
            missing.push(spec.id.clone());
            continue;
        };
        let rd = layout::run_dir(dir, &spec.id);
        let read = |stem: &str| tables::read_parquet(&rd.join(format!("{stem}.parquet")));
        match (read("rounds"), read("run"), read("junctions")) {
            (Ok(a), Ok(b), Ok(c)) => {
                rounds.push(a);
                runs.push(b);
                junctions.push(c);
                records.push(rec);
            }
            (a, b, c) => {
                let err = a.err().or(b.err()).or(c.err()).map(|e| format!("{e:#}")).unwrap_or_default();
                tracing::warn!("run {}: its tables cannot be read ({err}); left out", spec.id);
                missing.push(spec.id.clone());
            }
        }
    }
    Ok(Merged {
        rounds: tables::concat_sorted(rounds, &["run", "part", "round"])?,
        runs: tables::concat_sorted(runs, &["run"])?,
        junctions: tables::concat_sorted(junctions, &["run", "bar"])?,
        records,
        missing,
    })
}

/// What the report knows of the experiment, as plain data: the experiment hands it over
/// (`experiment::report_plan`), so that this module reads the folder and the plan and
/// nothing of how the runs were made.
#[derive(Clone, Debug)]
pub struct ReportPlan {
    pub name: String,
    /// Feedback rounds of every session.
    pub rounds: usize,
    pub seeds: Vec<u64>,
    /// The bars searched, 0-based.
    pub parts: Vec<usize>,
    /// Number of simulated users and of tracks run.
    pub users: usize,
    pub tracks: usize,
    /// The fix rule's name.
    pub fix: String,
    /// (name, label of its tau) of each schedule, in config order.
    pub schedules: Vec<(String, String)>,
    /// The baselines every schedule is compared with, by name.
    pub references: Vec<String>,
    pub bootstrap_draws: usize,
    /// Choose each user's best arm on the even seeds and report it on the odd ones.
    pub select_on_even_seeds: bool,
    /// The D within which a hidden target counts as reached.
    pub target_radius_d: f64,
    /// Every run of the grid, in grid order.
    pub runs: Vec<PlannedRun>,
}

/// One run of the grid, as the report needs it.
#[derive(Clone, Debug)]
pub struct PlannedRun {
    pub id: String,
    pub schedule: String,
    /// For `no_feedback`, the schedule it mirrors; else empty.
    pub schedule_of: String,
    pub rho_label: String,
    /// The paper's search (not a baseline).
    pub searched: bool,
}

/// What [`build`] wrote.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ReportSummary {
    pub runs_in_grid: usize,
    pub runs_done: usize,
    pub missing: Vec<String>,
    pub tables: Vec<PathBuf>,
    pub figures: Vec<PathBuf>,
    pub figure_errors: Vec<String>,
    pub render_errors: Vec<(String, String)>,
    pub videos: Vec<String>,
    pub index: PathBuf,
    pub manifest: PathBuf,
}

/// Merges, draws and indexes an experiment folder planned as `plan`.
pub fn build(dir: &Path, plan: &ReportPlan) -> Result<ReportSummary> {
    let mut timings = BTreeMap::new();
    let grid = &plan.runs;
    let t0 = Instant::now();
    let mut merged = merge(dir, grid)?;
    let mut summary = ReportSummary {
        runs_in_grid: grid.len(),
        runs_done: merged.records.len(),
        missing: merged.missing.clone(),
        ..Default::default()
    };
    if merged.runs.height() > 0 {
        for (df, stem) in
            [(&mut merged.rounds, "rounds"), (&mut merged.runs, "runs"), (&mut merged.junctions, "junctions")]
        {
            let pq = dir.join(format!("{stem}.parquet"));
            let csv = dir.join(format!("{stem}.csv"));
            tables::write_parquet(df, &pq)?;
            tables::write_csv(&mut tables::flatten_lists(df)?, &csv)?;
            summary.tables.extend([pq, csv]);
        }
    }
    timings.insert("report.merge".to_string(), t0.elapsed().as_secs_f64());
    let t0 = Instant::now();
    let mut references: Vec<String> = plan.references.clone();
    let (sessions, comparisons, selected, feedback_md) = if merged.runs.height() > 0 {
        let sessions = super::comparisons::sessions(&merged.runs, &merged.rounds)?;
        references = super::comparisons::references_for(&sessions, &references);
        let rows = super::comparisons::compare(&sessions, &references, plan.rounds, plan.bootstrap_draws);
        if !rows.is_empty() {
            let t = super::comparisons::table(&rows);
            summary.tables.extend(t.write(dir, "comparisons")?);
        }
        let selected = super::comparisons::select_best(
            &sessions,
            &references,
            plan.rounds,
            plan.bootstrap_draws,
            plan.select_on_even_seeds,
        );
        let held: Vec<super::comparisons::Comparison> = selected.iter().flat_map(|s| s.rows.iter().cloned()).collect();
        if !held.is_empty() {
            summary.tables.extend(super::comparisons::table(&held).write(dir, "selected")?);
        }
        let users = tables::column_str(&merged.runs, "user")?;
        let tastes = tables::column_str(&merged.runs, "taste").unwrap_or_else(|_| vec![String::new(); users.len()]);
        let tastes: BTreeMap<String, String> = users.into_iter().zip(tastes).collect();
        let feedback = super::feedback::summary(&sessions, &tastes, plan.bootstrap_draws, plan.select_on_even_seeds);
        if !feedback.is_empty() {
            summary.tables.extend(super::comparisons::table(&feedback).write(dir, "feedback")?);
        }
        (Some(sessions), rows, selected, super::feedback::index_md(&feedback, plan.select_on_even_seeds))
    } else {
        (None, Vec::new(), Vec::new(), String::new())
    };
    timings.insert("report.comparisons".to_string(), t0.elapsed().as_secs_f64());
    let t0 = Instant::now();
    if merged.runs.height() > 0 {
        let (files, errors) = draw_figures(dir, plan, &merged, sessions.as_ref())?;
        summary.figures = files;
        summary.figure_errors = errors;
    }
    timings.insert("report.figures".to_string(), t0.elapsed().as_secs_f64());
    for r in &merged.records {
        if let Some(out) = &r.render {
            if let Some(v) = &out.video {
                summary.videos.push(v.clone());
            }
            if let Some(e) = &out.error {
                summary.render_errors.push((r.id.clone(), e.clone()));
            }
        }
    }
    let invocations = Invocation::read_all(dir);
    summary.index = dir.join("index.md");
    let index = index_md(
        plan,
        &merged,
        &summary,
        &invocations,
        &(super::comparisons::index_md(&comparisons, &references, &selected) + &feedback_md),
    )?;
    crate::util::write_atomic(&summary.index, index.as_bytes())
        .with_context(|| format!("writing {}", summary.index.display()))?;
    summary.manifest = dir.join("manifest.json");
    let manifest = manifest_json(plan, &merged, &summary, &invocations, timings);
    crate::util::write_atomic(&summary.manifest, serde_json::to_string_pretty(&manifest)?.as_bytes())
        .with_context(|| format!("writing {}", summary.manifest.display()))?;
    Ok(summary)
}

// ---------------------------------------------------------------------------------------------
// Grouping

/// (schedule, rho label) of every run, and the groups in grid order.
struct Groups {
    of_run: BTreeMap<u32, (String, String)>,
    schedules: Vec<String>,
    rhos: Vec<String>,
}

/// Baselines that do not depend on rho (random, music fit) are drawn in every rho panel.
const RHO_FREE: [&str; 2] = ["random", "music_fit"];

fn groups(plan: &ReportPlan, runs: &DataFrame) -> Result<Groups> {
    let run = column_f64(runs, "run")?;
    let sched = column_str(runs, "schedule")?;
    let of = column_str(runs, "schedule_of").unwrap_or_else(|_| sched.clone());
    let rho = column_str(runs, "rho")?;
    let of_run = (0..run.len())
        .map(|i| (run[i] as u32, (super::comparisons::arm_label(&sched[i], &of[i]), rho[i].clone())))
        .collect();
    let mut schedules: Vec<String> = Vec::new();
    let mut rhos: Vec<String> = Vec::new();
    for spec in &plan.runs {
        let label = super::comparisons::arm_label(&spec.schedule, &spec.schedule_of);
        if !schedules.contains(&label) {
            schedules.push(label);
        }
        if !rhos.contains(&spec.rho_label) && !RHO_FREE.contains(&spec.schedule.as_str()) {
            rhos.push(spec.rho_label.clone());
        }
    }
    Ok(Groups { of_run, schedules, rhos })
}

fn mean_sd(v: &[f64]) -> (f64, f64, usize) {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        return (f64::NAN, f64::NAN, 0);
    }
    let m = f.iter().sum::<f64>() / f.len() as f64;
    let sd = if f.len() > 1 {
        (f.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (f.len() - 1) as f64).sqrt()
    } else {
        0.0
    };
    (m, sd, f.len())
}

/// Per (schedule, rho) and round: mean and sd over runs of the run's mean (over parts) of a
/// rounds-table column.
fn per_round(g: &Groups, rounds: &DataFrame, column: &str) -> Result<BTreeMap<(String, String), Vec<Point>>> {
    let run = column_f64(rounds, "run")?;
    let round = column_f64(rounds, "round")?;
    let value = column_f64(rounds, column)?;
    // (group, round) -> run -> values over parts
    type Group = (String, String);
    let mut acc: BTreeMap<(Group, u32), BTreeMap<u32, Vec<f64>>> = BTreeMap::new();
    for i in 0..run.len() {
        let Some(key) = g.of_run.get(&(run[i] as u32)) else { continue };
        acc.entry((key.clone(), round[i] as u32)).or_default().entry(run[i] as u32).or_default().push(value[i]);
    }
    let mut out: BTreeMap<(String, String), Vec<Point>> = BTreeMap::new();
    for ((key, r), by_run) in acc {
        let per_run: Vec<f64> = by_run.values().map(|v| mean_sd(v).0).collect();
        let (mean, sd, n) = mean_sd(&per_run);
        out.entry(key).or_default().push(Point { x: r as f64, mean, sd, n });
    }
    Ok(out)
}

fn line_panels(title: &str, y_desc: &str, g: &Groups, data: &BTreeMap<(String, String), Vec<Point>>) -> LinePanels {
    let panels = g
        .rhos
        .iter()
        .map(|rho| LinePanel {
            title: format!("rho = {rho}"),
            x_desc: "feedback round".into(),
            y_desc: y_desc.into(),
            lines: g
                .schedules
                .iter()
                .filter_map(|s| {
                    let own = data.get(&(s.clone(), rho.clone()));
                    let free = || {
                        RHO_FREE
                            .iter()
                            .find(|b| **b == s.as_str())
                            .and_then(|_| data.iter().find(|((l, _), _)| l == s).map(|(_, v)| v))
                    };
                    own.or_else(free).map(|pts| Line { label: s.clone(), points: pts.clone() })
                })
                .collect(),
        })
        .filter(|p| !p.lines.is_empty())
        .collect();
    LinePanels { title: title.into(), panels }
}

/// Regret against round, one panel per user and rho, a line per arm with its 95 % interval of
/// the mean over sessions (normal approximation).
fn regret_figure(plan: &ReportPlan, s: &super::comparisons::Sessions, g: &Groups) -> Option<LinePanels> {
    let mut panels = Vec::new();
    for user in &s.users {
        for rho in &g.rhos {
            let mut lines = Vec::new();
            for arm in &s.arms {
                if !(arm.rho == *rho || RHO_FREE.contains(&arm.schedule.as_str())) {
                    continue;
                }
                let Some(sessions) = s.by.get(&(arm.clone(), user.clone())) else { continue };
                let points: Vec<Point> = (1..=plan.rounds)
                    .filter_map(|r| {
                        let v: Vec<f64> = sessions
                            .values()
                            .map(|x| x.value(super::comparisons::Metric::Regret(r)))
                            .filter(|x| x.is_finite())
                            .collect();
                        if v.is_empty() {
                            return None;
                        }
                        let (mean, sd, n) = mean_sd(&v);
                        Some(Point { x: r as f64, mean, sd: 1.96 * sd / (n as f64).sqrt(), n })
                    })
                    .collect();
                if !points.is_empty() {
                    lines.push(Line { label: arm.label.clone(), points });
                }
            }
            if !lines.is_empty() {
                panels.push(LinePanel {
                    title: format!("{user}, rho = {rho}"),
                    x_desc: "rounds shown (r)".into(),
                    y_desc: "regret@r (z units of the user's utility)".into(),
                    lines,
                });
            }
        }
    }
    (!panels.is_empty()).then(|| LinePanels {
        title: "Regret by round in each user's own utility (mean over sessions, band: 95 % interval)".into(),
        panels,
    })
}

fn draw_figures(
    dir: &Path,
    plan: &ReportPlan,
    m: &Merged,
    sessions: Option<&super::comparisons::Sessions>,
) -> Result<(Vec<PathBuf>, Vec<String>)> {
    let fig_dir = layout::figures_dir(dir);
    std::fs::create_dir_all(&fig_dir).with_context(|| format!("creating {}", fig_dir.display()))?;
    let g = groups(plan, &m.runs)?;
    let mut files = Vec::new();
    let mut errors = Vec::new();
    let mut save = |name: &str, r: Result<(), super::figures::BoxErr>| {
        let png = fig_dir.join(format!("{name}.png"));
        match r {
            Ok(()) => files.extend([png.clone(), png.with_extension("svg")]),
            Err(e) => {
                tracing::warn!("figure {name} could not be drawn: {e}");
                errors.push(format!("{name}: {e}"));
            }
        }
    };
    // Fig. 4: diversity against round.
    let div = per_round(&g, &m.rounds, "diversity")?;
    let per_line = plan.runs.iter().filter(|r| r.searched).count() / grid_arm_count(plan).max(1);
    let fig = line_panels(
        &format!(
            "Fig. 4: diversity of the candidates by feedback round (mean +- sd over the {per_line} runs of each line)"
        ),
        "mean pairwise D of the 6 candidates",
        &g,
        &div,
    );
    save("fig4_diversity", super::figures::save(&fig, &fig_dir.join("fig4_diversity.png")));
    if let Some(fig) = sessions.and_then(|s| regret_figure(plan, s, &g)) {
        save("regret", super::figures::save(&fig, &fig_dir.join("regret.png")));
    }
    let rel = per_round(&g, &m.rounds, "mean_rel")?;
    let fig =
        line_panels("Music fit of the candidates by feedback round (mean +- sd over runs)", "mean rel(q, m)", &g, &rel);
    save("mean_rel", super::figures::save(&fig, &fig_dir.join("mean_rel.png")));
    // Target seekers: best D and rounds to the target.
    let has_target =
        column_f64(&m.runs, "mean_rounds_to_target").map(|v| v.iter().any(|x| x.is_finite())).unwrap_or(false);
    if has_target {
        let best = per_round(&g, &m.rounds, "best_target_d")?;
        let fig = line_panels(
            "Smallest D to the hidden target shown so far, by round (mean +- sd over runs)",
            "best D to target",
            &g,
            &best,
        );
        save("best_target_d", super::figures::save(&fig, &fig_dir.join("best_target_d.png")));
        let rtt = column_f64(&m.runs, "mean_rounds_to_target")?;
        let found = column_f64(&m.runs, "target_found_fraction")?;
        let run = column_f64(&m.runs, "run")?;
        let mut schedules = Vec::new();
        for s in &g.schedules {
            let mut rt = Vec::new();
            let mut fr = Vec::new();
            for rho in &g.rhos {
                let idx: Vec<usize> = (0..run.len())
                    .filter(|&i| g.of_run.get(&(run[i] as u32)) == Some(&(s.clone(), rho.clone())))
                    .collect();
                let (m1, sd1, n1) = mean_sd(&idx.iter().map(|&i| rtt[i]).collect::<Vec<_>>());
                let (m2, _, n2) = mean_sd(&idx.iter().map(|&i| found[i]).collect::<Vec<_>>());
                rt.push((n1 > 0).then_some((m1, sd1)));
                fr.push((n2 > 0).then_some(m2));
            }
            schedules.push((s.clone(), rt, fr));
        }
        let fig = RoundsToTarget {
            title: "Rounds until the hidden target is shown, per tau schedule and rho".into(),
            rho_labels: g.rhos.clone(),
            schedules,
            rounds: plan.rounds,
        };
        save("rounds_to_target", super::figures::save(&fig, &fig_dir.join("rounds_to_target.png")));
    }
    // Junction S_seg: free junctions, junctions touching a fixed bar, random-sequence means.
    let jr = column_f64(&m.junctions, "run")?;
    let js = column_f64(&m.junctions, "s_seg")?;
    let jfixed: Vec<bool> = m
        .junctions
        .column("fixed")
        .ok()
        .and_then(|c| c.bool().ok().map(|b| b.iter().map(|x| x.unwrap_or(false)).collect()))
        .unwrap_or_else(|| vec![false; jr.len()]);
    let (mut free, mut touching) = (Vec::new(), Vec::new());
    for i in 1..jr.len() {
        if jr[i] != jr[i - 1] || !js[i].is_finite() {
            continue;
        }
        if jfixed[i] || jfixed[i - 1] { touching.push(js[i]) } else { free.push(js[i]) }
    }
    let random = column_f64(&m.runs, "random_mean_s_seg")?;
    let mut samples = vec![("junctions between free bars".to_string(), free)];
    if !touching.is_empty() {
        samples.push(("junctions into or out of a fixed bar".to_string(), touching));
    }
    let markers = vec![("random sequences over the same bars: mean junction S_seg per run".to_string(), random)];
    let n_runs = m.runs.height();
    let fig = Histograms {
        title: format!("Junction S_seg of the synthesized dances ({n_runs} runs) against random sequences"),
        x_desc: "S_seg".into(),
        samples,
        markers,
        bins: 40,
    };
    save("junction_s_seg", super::figures::save(&fig, &fig_dir.join("junction_s_seg.png")));
    Ok((files, errors))
}

// ---------------------------------------------------------------------------------------------
// index.md

fn fmt_ms(v: &[f64]) -> String {
    let (m, sd, n) = mean_sd(v);
    if n == 0 { "n/a".into() } else { format!("{m:.3} ± {sd:.3}") }
}

fn index_md(
    plan: &ReportPlan,
    m: &Merged,
    s: &ReportSummary,
    invocations: &[Invocation],
    comparisons_md: &str,
) -> Result<String> {
    let mut md = String::new();
    md.push_str(&format!("# Experiment `{}`\n\n", plan.name));
    md.push_str(&format!(
        "{} of {} runs done: {} tau schedules x {} rho x {} users x {} tracks x {} seeds; parts {:?}, {} rounds each; fix = `{}`.\n\n",
        s.runs_done,
        s.runs_in_grid,
        plan.schedules.len(),
        grid_rho_count(plan),
        plan.users,
        plan.tracks,
        plan.seeds.len(),
        plan.parts,
        plan.rounds,
        plan.fix
    ));
    if let Some(inv) = invocations.last() {
        md.push_str(&format!(
            "choreo {} (revision `{}`), database `{}` ({} segments), last run on {} with {} threads.\n\n",
            inv.crate_version, inv.git_revision, inv.database.name, inv.database.segments, inv.host, inv.threads
        ));
    }
    if m.runs.height() > 0 {
        md.push_str("## Headline measures (mean ± sd over runs)\n\n");
        md.push_str(
            "| schedule | rho | runs | final diversity | rounds to target | target found | mean S_seg \
            (random) | BAS music→motion | BAS motion→music |\n|---|---|---|---|---|---|---|---|---|\n",
        );
        let g = groups(plan, &m.runs)?;
        let run = column_f64(&m.runs, "run")?;
        let col = |name: &str| column_f64(&m.runs, name).unwrap_or_else(|_| vec![f64::NAN; run.len()]);
        let (div, rtt, found, sseg, rnd, b1, b2) = (
            col("final_diversity"),
            col("mean_rounds_to_target"),
            col("target_found_fraction"),
            col("mean_s_seg"),
            col("random_mean_s_seg"),
            col("bas_music_to_motion"),
            col("bas_motion_to_music"),
        );
        let mut cells: Vec<(String, String)> = Vec::new();
        for sch in &g.schedules {
            for rho in g.rhos.iter().chain(["na".to_string(), "1".to_string()].iter()) {
                let key = (sch.clone(), rho.clone());
                if !cells.contains(&key) && g.of_run.values().any(|v| *v == key) {
                    cells.push(key);
                }
            }
        }
        for (sch, rho) in &cells {
            {
                let idx: Vec<usize> = (0..run.len())
                    .filter(|&i| g.of_run.get(&(run[i] as u32)) == Some(&(sch.clone(), rho.clone())))
                    .collect();
                if idx.is_empty() {
                    continue;
                }
                let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<f64>>();
                md.push_str(&format!(
                    "| {sch} | {rho} | {} | {} | {} | {} | {} ({}) | {} | {} |\n",
                    idx.len(),
                    fmt_ms(&pick(&div)),
                    fmt_ms(&pick(&rtt)),
                    fmt_ms(&pick(&found)),
                    fmt_ms(&pick(&sseg)),
                    fmt_ms(&pick(&rnd)).split(' ').next().unwrap_or(""),
                    fmt_ms(&pick(&b1)),
                    fmt_ms(&pick(&b2)),
                ));
            }
        }
        let sigma = column_f64(&m.runs, "bas_sigma_s").ok().and_then(|v| v.first().copied()).unwrap_or(f64::NAN);
        md.push_str(&format!(
            "\nRounds to target: first round (1-based) whose candidates include the target or a segment within \
                D {} of it; never found counts as {}. BAS with sigma {sigma} s. Schedules: {}.\n\n",
            plan.target_radius_d,
            plan.rounds + 1,
            plan.schedules.iter().map(|(name, tau)| format!("`{name}` = {tau}")).collect::<Vec<_>>().join(", ")
        ));
    } else {
        md.push_str("No run has finished yet.\n\n");
    }
    md.push_str(comparisons_md);
    md.push_str(&synthesis_md(m));
    if let Ok(measures) = std::fs::read_to_string(s.index.with_file_name("measures.md")) {
        md.push_str("## The field's measures: the database, synthesized and random dances\n\n");
        md.push_str(&measures);
        md.push_str("\nOne row per dance: [Parquet](measures.parquet), [CSV](measures.csv).\n\n");
    }
    if !s.figures.is_empty() {
        md.push_str("## Figures\n\n");
        for f in s.figures.iter().filter(|f| f.extension().is_some_and(|x| x == "png")) {
            let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let stem = name.trim_end_matches(".png");
            md.push_str(&format!("### {stem}\n\n![{stem}](figures/{name})\n\n[SVG](figures/{stem}.svg)\n\n"));
        }
    }
    for e in &s.figure_errors {
        md.push_str(&format!("- figure not drawn: {e}\n"));
    }
    md.push_str("## Videos\n\n");
    if s.videos.is_empty() && s.render_errors.is_empty() {
        md.push_str("No run was rendered (`experiment.render`).\n\n");
    }
    for v in &s.videos {
        md.push_str(&format!("- [{v}]({v})\n"));
    }
    for (id, err) in &s.render_errors {
        md.push_str(&format!("- run `{id}`: rendering failed (its results are kept): {}\n", err.replace('\n', " ")));
    }
    md.push('\n');
    let skipped: Vec<&SkippedPart> = skipped_parts(m);
    let skipped_music: Vec<(&str, &str)> = invocations
        .last()
        .map(|i| i.music.iter().filter_map(|mi| mi.error.as_deref().map(|e| (mi.path.as_str(), e))).collect())
        .unwrap_or_default();
    let failed: Vec<&layout::FailedRun> =
        invocations.iter().flat_map(|i| i.failed.iter()).filter(|f| s.missing.contains(&f.id)).collect();
    if !skipped.is_empty() || !skipped_music.is_empty() || !failed.is_empty() || !s.missing.is_empty() {
        md.push_str("## Skipped and missing\n\n");
        for p in skipped {
            md.push_str(&format!("- part {} of {} skipped: the song has {} bars\n", p.part, p.music, p.bars));
        }
        for (p, e) in skipped_music {
            md.push_str(&format!("- music {p} skipped with its runs: {e}\n"));
        }
        for f in failed {
            md.push_str(&format!("- run `{}` failed: {}\n", f.id, f.error));
        }
        if !s.missing.is_empty() {
            md.push_str(&format!(
                "- {} runs have no results yet (first: `{}`); run `choreo run` again to resume\n",
                s.missing.len(),
                s.missing[0]
            ));
        }
        md.push('\n');
    }
    md.push_str("## Tables\n\n");
    for t in ["runs", "rounds", "junctions", "comparisons"] {
        md.push_str(&format!("- `{t}`: [Parquet]({t}.parquet), [CSV]({t}.csv)\n"));
    }
    md.push_str(
        "\nThe resolved configuration is [config.toml](config.toml); versions, seeds, inputs and \
        timings are in [manifest.json](manifest.json).\n",
    );
    Ok(md)
}

/// The final dances: how much is the database played back, how many junctions jump, how far
/// the segments were warped (quantiles over runs of each run's value).
fn synthesis_md(m: &Merged) -> String {
    let col = |name: &str| {
        column_f64(&m.runs, name)
            .ok()
            .map(|v| v.into_iter().filter(|x| x.is_finite()).collect::<Vec<f64>>())
            .filter(|v| !v.is_empty())
    };
    let q = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let at = |p: f64| crate::util::stats::quantile_sorted(&s, p);
        (at(0.0), at(0.5), at(1.0))
    };
    let rows = [
        ("successor_share", "share of junctions that are the database played back (true successors)"),
        ("longest_replay_bars", "longest stretch replayed unchanged from one take, bars"),
        ("longest_take_run_bars", "longest run of bars from one take"),
        ("segments_used", "distinct segments in the dance"),
        ("role_switches", "role switches between adjacent bars (0 unless synthesis.role = \"any\")"),
        ("junction_jump_share", "share of junctions above the database's p99 angular-velocity jump"),
        ("warp_min", "smallest time warp of a placed segment (music bar / its own 4 counts)"),
        ("warp_median", "median time warp"),
        ("warp_max", "largest time warp"),
    ];
    let mut md = String::new();
    for (name, what) in rows {
        if let Some(v) = col(name) {
            let (lo, med, hi) = q(&v);
            md.push_str(&format!("| {what} | {med:.3} | {lo:.3} – {hi:.3} | {} |\n", v.len()));
        }
    }
    if md.is_empty() {
        return md;
    }
    let p99 = column_f64(&m.junctions, "angular_jump_db_p99").ok().and_then(|v| v.first().copied()).unwrap_or(f64::NAN);
    format!(
        "## The final dances: playback, junction jumps, time warps\n\n| per run | median | range | runs \
            |\n|---|---|---|---|\n{md}\nThe database's own p99 of the angular-velocity jump: {p99:.2} rad/s. \
            Per junction: `successor`, `warp`, `angular_jump` in the junctions table.\n\n"
    )
}

/// Distinct (schedule, rho) of the paper's search in the grid.
fn grid_arm_count(plan: &ReportPlan) -> usize {
    let mut v: Vec<(&str, &str)> =
        plan.runs.iter().filter(|r| r.searched).map(|r| (r.schedule.as_str(), r.rho_label.as_str())).collect();
    v.sort();
    v.dedup();
    v.len()
}

fn grid_rho_count(plan: &ReportPlan) -> usize {
    let mut v: Vec<&str> = plan.runs.iter().map(|r| r.rho_label.as_str()).collect();
    v.sort();
    v.dedup();
    v.len()
}

/// Skipped parts over the merged runs, one per (music, part).
fn skipped_parts(m: &Merged) -> Vec<&SkippedPart> {
    let mut v: Vec<&SkippedPart> = m.records.iter().flat_map(|r| r.skipped_parts.iter()).collect();
    v.sort_by(|a, b| (&a.music, a.part).cmp(&(&b.music, b.part)));
    v.dedup();
    v
}

// ---------------------------------------------------------------------------------------------
// manifest.json

#[derive(Serialize)]
struct Manifest<'a> {
    experiment: &'a str,
    crate_version: &'static str,
    git_revision: String,
    host: String,
    /// Worker threads of the latest `choreo run` (each invocation records its own).
    threads: Option<usize>,
    written_unix_s: f64,
    seeds: &'a [u64],
    runs_in_grid: usize,
    runs_done: usize,
    missing_runs: &'a [String],
    /// Summed over runs and invocations, plus this report's own stages.
    timings_s: BTreeMap<String, f64>,
    skipped_parts: Vec<&'a SkippedPart>,
    skipped_music: Vec<&'a layout::MusicInfo>,
    failed_runs: Vec<&'a layout::FailedRun>,
    render: Vec<RenderEntry<'a>>,
    database: Option<&'a layout::DatabaseInfo>,
    music: Vec<&'a layout::MusicInfo>,
    invocations: &'a [Invocation],
}

#[derive(Serialize)]
struct RenderEntry<'a> {
    run: &'a str,
    #[serde(flatten)]
    outcome: &'a layout::RenderOutcome,
    render_s: Option<f64>,
}

fn manifest_json<'a>(
    plan: &'a ReportPlan,
    m: &'a Merged,
    s: &'a ReportSummary,
    invocations: &'a [Invocation],
    report_timings: BTreeMap<String, f64>,
) -> Manifest<'a> {
    let mut timings = BTreeMap::new();
    for r in &m.records {
        for (stage, t) in &r.timings_s {
            *timings.entry(format!("runs.{stage}")).or_insert(0.0) += t;
        }
    }
    for inv in invocations {
        for (stage, t) in inv.timings_s.iter().filter(|(k, _)| !k.starts_with("runs.") || k.as_str() == "runs.wall") {
            *timings.entry(format!("invocations.{stage}")).or_insert(0.0) += t;
        }
    }
    timings.extend(report_timings);
    let last = invocations.last();
    Manifest {
        experiment: &plan.name,
        crate_version: env!("CARGO_PKG_VERSION"),
        git_revision: layout::git_revision(),
        host: layout::host_name(),
        threads: last.map(|i| i.threads),
        written_unix_s: layout::now_unix_s(),
        seeds: &plan.seeds,
        runs_in_grid: s.runs_in_grid,
        runs_done: s.runs_done,
        missing_runs: &s.missing,
        timings_s: timings,
        skipped_parts: skipped_parts(m),
        skipped_music: last.map(|i| i.music.iter().filter(|x| x.error.is_some()).collect()).unwrap_or_default(),
        failed_runs: invocations.iter().flat_map(|i| i.failed.iter()).filter(|f| s.missing.contains(&f.id)).collect(),
        render: m
            .records
            .iter()
            .filter_map(|r| {
                r.render.as_ref().map(|o| RenderEntry {
                    run: &r.id,
                    outcome: o,
                    render_s: r.timings_s.get("render").copied(),
                })
            })
            .collect(),
        database: last.map(|i| &i.database),
        music: last.map(|i| i.music.iter().collect()).unwrap_or_default(),
        invocations,
    }
}
