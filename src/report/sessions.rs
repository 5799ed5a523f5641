//! Real sessions beside simulated ones (`choreo report DIR --sessions LOG...`): the logs of
//! `choreo serve` read back ([`crate::session::log`]), their rounds as a table in the harness's
//! round fields, Fig. 4 of the real sessions drawn with the experiment's simulated lines, rounds
//! per fixed bar and time per round, each with its sample size and interval.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::sweep_figures::{Line, LinePanel, LinePanels, Point};
use super::tables::{Col, Table, column_f64, column_str, read_parquet};
use crate::session::log::{Event, SessionLog, read_log};
use crate::util::stats::bootstrap_mean;

/// What [`write`] read and wrote.
#[derive(Clone, Debug, Default)]
pub struct SessionsSummary {
    pub sessions: usize,
    pub rounds: usize,
    /// Logs that could not be read, with why.
    pub skipped: Vec<(PathBuf, String)>,
    pub files: Vec<PathBuf>,
    /// The section appended to `index.md`.
    pub markdown: String,
}

fn mean_sd(v: &[f64]) -> (f64, f64, usize) {
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, 0);
    }
    let m = v.iter().sum::<f64>() / n as f64;
    let var = if n > 1 { v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
    (m, var.sqrt(), n)
}

fn interval(v: &[f64]) -> String {
    let i = bootstrap_mean(v, 2000, 0x5e55);
    if i.n == 0 { "no data (n = 0)".into() } else { format!("{:.3} [{:.3}, {:.3}] (n = {})", i.mean, i.lo, i.hi, i.n) }
}

/// What a session log must have been made on to be merged into an experiment's report: the
/// experiment's database (its key, a hash over every input file's content and the settings)
/// and one of its songs (a content hash), as its `manifest.json` records them.
#[derive(Clone, Debug, Default)]
pub struct MadeOn {
    pub db_key: Option<String>,
    pub music_hashes: Vec<String>,
}

impl MadeOn {
    /// From an experiment folder's `manifest.json`.
    pub fn of_folder(dir: &Path) -> Result<MadeOn> {
        let p = dir.join("manifest.json");
        let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))?;
        Ok(MadeOn {
            db_key: v["database"]["key"].as_str().map(str::to_string),
            music_hashes: v["music"]
                .as_array()
                .map(|a| a.iter().filter_map(|m| m["content_hash"].as_str().map(str::to_string)).collect())
                .unwrap_or_default(),
        })
    }

    /// Why `log` was not made on these, if it was not.
    pub fn refuses(&self, log: &SessionLog) -> Option<String> {
        let st = &log.start;
        if let Some(k) = &self.db_key {
            if &st.db_key != k {
                return Some(format!(
                    "made on another database ({}, key {}; the experiment's is {})",
                    st.db_name,
                    short(&st.db_key),
                    short(k)
                ));
            }
        }
        if !self.music_hashes.iter().any(|h| h == &st.music_hash) {
            return Some(format!(
                "made on a song that is not one of the experiment's ({}, content {})",
                st.music,
                short(&st.music_hash)
            ));
        }
        None
    }
}

fn short(h: &str) -> &str {
    &h[..h.len().min(12)]
}

/// Reads the logs (a bad one, or one made on another database or song than `made_on` says, is
/// skipped and reported), writes `sessions.parquet`/`.csv` and `figures/fig4_sessions.png`
/// under `dir`, and returns the index section.
pub fn write(dir: &Path, logs: &[PathBuf], made_on: &MadeOn) -> Result<SessionsSummary> {
    let mut summary = SessionsSummary::default();
    let mut read: Vec<SessionLog> = Vec::new();
    for p in logs {
        match read_log(p) {
            Ok(l) => match made_on.refuses(&l) {
                None => read.push(l),
                Some(why) => {
                    tracing::warn!("skipped {}: {why}", p.display());
                    summary.skipped.push((p.clone(), why));
                }
            },
            Err(e) => {
                tracing::warn!("skipped: {e}");
                summary.skipped.push((p.clone(), e.to_string()));
            }
        }
    }
    summary.sessions = read.len();
    // The rounds table of the real sessions, in the harness's round fields.
    let (mut session, mut bar, mut round, mut tau, mut rho, mut div, mut rel, mut secs, mut by_more) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let (mut cands, mut liked, mut rejected) = (vec![], vec![], vec![]);
    let u32s = |v: &[usize]| v.iter().map(|&x| x as u32).collect::<Vec<u32>>();
    for l in &read {
        for r in l.rounds() {
            session.push(l.start.session.clone());
            bar.push(r.bar.index() as u32);
            round.push(r.round.round as u32);
            tau.push(r.round.tau);
            rho.push(r.round.rho);
            div.push(r.round.diversity);
            rel.push(r.round.mean_rel);
            secs.push(r.seconds);
            by_more.push(r.closed_by_more);
            cands.push(u32s(&r.round.candidates));
            liked.push(u32s(&r.round.liked));
            rejected.push(u32s(&r.round.rejected));
        }
    }
    summary.rounds = session.len();
    let table = Table::new()
        .col("session", Col::Str(session.clone()))
        .col("part", Col::U32(bar.clone()))
        .col("round", Col::U32(round.clone()))
        .col("tau", Col::F64(tau))
        .col("rho", Col::F64(rho))
        .col("diversity", Col::F64(div.clone()))
        .col("mean_rel", Col::F64(rel))
        .col("candidates", Col::ListU32(cands))
        .col("liked", Col::ListU32(liked))
        .col("rejected", Col::ListU32(rejected))
        .col("seconds", Col::F64(secs.clone()))
        .col("closed_by_more", Col::Bool(by_more.clone()));
    summary.files.extend(table.write(dir, "sessions")?);

    // Fig. 4: per round, the mean over searches (session, bar) of the round's diversity.
    let mut real: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
    for i in 0..div.len() {
        real.entry(round[i]).or_default().push(div[i]);
    }
    let point = |x: u32, v: &[f64]| {
        let (mean, sd, n) = mean_sd(v);
        Point { x: x as f64, mean, sd, n }
    };
    let mut lines = vec![Line {
        label: format!(
            "real sessions ({} searches)",
            read.iter()
                .map(|l| l.rounds().iter().map(|r| r.bar).collect::<std::collections::BTreeSet<_>>().len())
                .sum::<usize>()
        ),
        points: real.iter().map(|(r, v)| point(*r, v)).collect(),
    }];
    let simulated = simulated_diversity(dir).unwrap_or_else(|e| {
        tracing::warn!("{}: no simulated rounds to draw beside the real ones: {e}", dir.display());
        BTreeMap::new()
    });
    for (label, by_round) in &simulated {
        lines.push(Line {
            label: format!("simulated: {label}"),
            points: by_round.iter().map(|(r, v)| point(*r, v)).collect(),
        });
    }
    let fig_dir = crate::report::layout::figures_dir(dir);
    std::fs::create_dir_all(&fig_dir).with_context(|| format!("creating {}", fig_dir.display()))?;
    let fig = LinePanels {
        title: "Fig. 4 of real sessions beside the simulated runs (mean +- sd over searches)".into(),
        panels: vec![LinePanel {
            title: "every schedule".into(),
            x_desc: "feedback round".into(),
            y_desc: "mean pairwise D of the 6 candidates".into(),
            lines,
        }],
    };
    let png = fig_dir.join("fig4_sessions.png");
    match super::figures::save(&fig, &png) {
        Ok(()) => summary.files.extend([png.clone(), png.with_extension("svg")]),
        Err(e) => tracing::warn!("figure fig4_sessions could not be drawn: {e}"),
    }

    // The section of the index.
    let mut md = String::from("\n## Real sessions (`choreo serve` logs)\n\n");
    md.push_str(&format!(
        "{} session logs read, {} rounds; table `sessions.parquet` (`.csv`): the harness's \
        round fields with the session, the bar (`part`) and the seconds each round was on screen.\n\n",
        read.len(),
        summary.rounds
    ));
    for (p, e) in &summary.skipped {
        md.push_str(&format!("- skipped `{}`: {e}\n", p.display()));
    }
    md.push_str("![Fig. 4 of real sessions](figures/fig4_sessions.png)\n\n");
    md.push_str("| round | real: mean D (n) | ");
    let labels: Vec<&String> = simulated.keys().collect();
    for l in &labels {
        md.push_str(&format!("simulated {l}: mean D (n) | "));
    }
    md.push_str("\n|---|---|");
    md.push_str(&"---|".repeat(labels.len()));
    md.push('\n');
    for (r, v) in &real {
        md.push_str(&format!("| {} | {} |", r + 1, interval(v)));
        for l in &labels {
            match simulated[*l].get(r) {
                Some(s) => md.push_str(&format!(" {} |", interval(s))),
                None => md.push_str(" |"),
            }
        }
        md.push('\n');
    }
    // Rounds per fixed bar, time per round.
    let mut per_fixed = Vec::new();
    let (mut likes, mut rejects, mut undos) = (0usize, 0usize, 0usize);
    md.push_str(
        "\n| session | bars searched | rounds | likes | rejects | undos | bars fixed | rounds per fixed \
        bar | final mean junction S_seg | minutes |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for l in &read {
        let rounds = l.rounds();
        let fixed = l.fixed_bars();
        let f: Vec<f64> = fixed.values().map(|(_, r)| *r as f64).collect();
        per_fixed.extend(f.iter().copied());
        let lk: usize = rounds.iter().map(|r| r.round.liked.len()).sum();
        let rj: usize = rounds.iter().map(|r| r.round.rejected.len()).sum();
        let ud = l.lines.iter().filter(|x| matches!(x.event, Event::Undo { .. })).count();
        likes += lk;
        rejects += rj;
        undos += ud;
        let s_seg = l
            .effective()
            .iter()
            .rev()
            .find_map(|x| if let Event::Synthesis { mean_s_seg, .. } = x.event { Some(mean_s_seg) } else { None });
        let bars: std::collections::BTreeSet<usize> = rounds.iter().map(|r| r.bar.index()).collect();
        md.push_str(&format!(
            "| `{}` | {} | {} | {lk} | {rj} | {ud} | {} | {} | {} | {:.1} |\n",
            &l.start.session[..l.start.session.len().min(8)],
            bars.len(),
            rounds.len(),
            fixed.len(),
            if f.is_empty() { "-".into() } else { format!("{:.1}", f.iter().sum::<f64>() / f.len() as f64) },
            s_seg.map_or("-".into(), |s| format!("{s:.3}")),
            l.lines.last().map_or(0.0, |x| x.t_ms) / 60e3
        ));
    }
    let closed: Vec<f64> = secs.iter().zip(&by_more).filter(|(_, m)| **m).map(|(s, _)| *s).collect();
    let mut sorted = closed.clone();
    sorted.sort_by(f64::total_cmp);
    md.push_str(&format!(
        "\nRounds per fixed bar: {}. Likes {likes}, rejects {rejects}, undos {undos}.\n",
        interval(&per_fixed)
    ));
    md.push_str(&format!(
        "Time per round (shown to `more`): {}; median {:.1} s, p25-p75 {:.1}-{:.1} s.\n",
        interval(&closed),
        crate::util::stats::quantile_sorted(&sorted, 0.5),
        crate::util::stats::quantile_sorted(&sorted, 0.25),
        crate::util::stats::quantile_sorted(&sorted, 0.75)
    ));
    summary.markdown = md;
    Ok(summary)
}

/// The experiment's simulated rounds: diversity per round, per (schedule, rho, user) line, one
/// value per run (the mean over its parts).
fn simulated_diversity(dir: &Path) -> Result<BTreeMap<String, BTreeMap<u32, Vec<f64>>>> {
    let rounds = read_parquet(&dir.join("rounds.parquet"))?;
    let runs = read_parquet(&dir.join("runs.parquet"))?;
    let (run_id, sched, rho, user) = (
        column_f64(&runs, "run")?,
        column_str(&runs, "schedule")?,
        column_str(&runs, "rho")?,
        column_str(&runs, "user")?,
    );
    let label: BTreeMap<u32, String> =
        (0..run_id.len()).map(|i| (run_id[i] as u32, format!("{}, rho {}, {}", sched[i], rho[i], user[i]))).collect();
    let (run, round, div) =
        (column_f64(&rounds, "run")?, column_f64(&rounds, "round")?, column_f64(&rounds, "diversity")?);
    let mut acc: BTreeMap<String, BTreeMap<u32, BTreeMap<u32, Vec<f64>>>> = BTreeMap::new();
    for i in 0..run.len() {
        let Some(l) = label.get(&(run[i] as u32)) else { continue };
        acc.entry(l.clone())
            .or_default()
            .entry(round[i] as u32)
            .or_default()
            .entry(run[i] as u32)
            .or_default()
            .push(div[i]);
    }
    Ok(acc
        .into_iter()
        .map(|(l, by_round)| {
            (l, by_round.into_iter().map(|(r, by_run)| (r, by_run.values().map(|v| mean_sd(v).0).collect())).collect())
        })
        .collect())
}
