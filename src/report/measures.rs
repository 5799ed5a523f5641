//! The measures table: the field's measures of [`crate::metrics::measures::compute`] as one row
//! per dance (Parquet, CSV), and a summary (Markdown) with fps, clip length, clip counts, sigma
//! and the quirks setting beside every number.

use std::path::Path;

use anyhow::{Context, Result};

use super::tables::{Col, Table};
use crate::metrics::measures::{MeasuresTable, Row};
use crate::metrics::{self, DanceMeasures};

fn mean_sd(v: &[f64]) -> String {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return "–".into();
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let sd =
        if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt() } else { 0.0 };
    format!("{m:.3} ± {sd:.3}")
}

/// One row per dance.
pub fn table(m: &MeasuresTable) -> Table {
    let r = &m.rows;
    let f = |g: fn(&DanceMeasures) -> f64| Col::F64(r.iter().map(|x| g(&x.measures)).collect());
    let u = |g: fn(&DanceMeasures) -> usize| Col::U32(r.iter().map(|x| g(&x.measures) as u32).collect());
    Table::new()
        .col("group", Col::Str(r.iter().map(|x| x.group.clone()).collect()))
        .col("source", Col::Str(r.iter().map(|x| x.source.clone()).collect()))
        .col("track", Col::Str(r.iter().map(|x| x.track.clone()).collect()))
        .col("beats_source", Col::Str(r.iter().map(|x| x.measures.beats_source.clone()).collect()))
        .col("fps", f(|m| m.fps))
        .col("clip_s", f(|m| m.clip_s))
        .col("bas_motion_to_music", f(|m| m.bas_motion_to_music))
        .col("bas_music_to_motion", f(|m| m.bas_music_to_motion))
        .col("bas_sigma_s", f(|m| m.bas_sigma_s))
        .col("music_beats", u(|m| m.music_beats))
        .col("motion_beats_fact", u(|m| m.motion_beats_fact))
        .col("motion_beats_bailando", u(|m| m.motion_beats_bailando))
        .col("pfc", f(|m| m.pfc))
        .col("pfc_fps", f(|m| m.pfc_fps))
        .col("pfc_clip_s", f(|m| m.pfc_clip_s))
        .col("pfc_clips", u(|m| m.pfc_clips))
        .col("foot_skating_ratio", f(|m| m.foot_skating_ratio))
        .col("feature_clips", u(|m| m.feature_clips))
        .col(
            "kinetic",
            Col::ListF64(r.iter().map(|x| x.measures.kinetic.iter().map(|&v| v as f64).collect()).collect()),
        )
        .col(
            "geometric",
            Col::ListF64(r.iter().map(|x| x.measures.geometric.iter().map(|&v| v as f64).collect()).collect()),
        )
        .col("upstream_quirks", Col::Bool(r.iter().map(|x| x.measures.upstream_quirks).collect()))
}

/// The summary: mean ± sd per group (and per track), with what each was measured on.
pub fn markdown(m: &MeasuresTable, settings: &metrics::MetricsSettings) -> String {
    let mut md = String::new();
    md.push_str(
        "| group | dances | fps | clip (s) | BAS motion→music (FACT) | BAS music→motion (Bailando) | \
        PFC ×10⁴ | PFC clips | foot skating |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    // Each group's row, then (for more than one track) one row per track.
    let mut keys: Vec<(String, String)> = Vec::new();
    for g in ["database", "synthesized", "random"] {
        let mut tracks: Vec<String> =
            m.rows.iter().filter(|r| r.group == g && !r.track.is_empty()).map(|r| r.track.clone()).collect();
        tracks.dedup();
        if m.rows.iter().any(|r| r.group == g) {
            keys.push((g.to_string(), String::new()));
        }
        if tracks.len() > 1 {
            keys.extend(tracks.into_iter().map(|t| (g.to_string(), t)));
        }
    }
    for (g, t) in &keys {
        let rows: Vec<&Row> = m.rows.iter().filter(|r| &r.group == g && (t.is_empty() || &r.track == t)).collect();
        let pick = |f: fn(&DanceMeasures) -> f64| rows.iter().map(|r| f(&r.measures)).collect::<Vec<f64>>();
        let name = if t.is_empty() { format!("**{g}**") } else { format!("{g}: {t}") };
        md.push_str(&format!(
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            rows.len(),
            mean_sd(&pick(|m| m.fps)).split(' ').next().unwrap_or(""),
            mean_sd(&pick(|m| m.clip_s)),
            mean_sd(&pick(|m| m.bas_motion_to_music)),
            mean_sd(&pick(|m| m.bas_music_to_motion)),
            mean_sd(&pick(|m| m.pfc)),
            rows.iter().map(|r| r.measures.pfc_clips).sum::<usize>(),
            mean_sd(&pick(|m| m.foot_skating_ratio)),
        ));
    }
    md.push_str("\n| group | FID_k | FID_g | Div_k | Div_g | clips | reference |\n|---|---|---|---|---|---|---|\n");
    for g in &m.groups {
        let Some(d) = &g.distributions else { continue };
        let fid = |s: &Option<crate::metrics::fid::FeatureScores>| {
            s.as_ref().map(|x| format!("{:.3}", x.fid)).unwrap_or_else(|| "–".into())
        };
        let div = |s: &Option<crate::metrics::fid::FeatureScores>| {
            s.as_ref().map(|x| format!("{:.3} (ref {:.3})", x.div, x.div_reference)).unwrap_or_else(|| "–".into())
        };
        let clips = d.kinetic.as_ref().map(|k| k.clips).unwrap_or(0);
        let (fk, fg) = if g.group == "database" {
            ("0 (the reference itself)".to_string(), "0 (the reference itself)".to_string())
        } else {
            (fid(&d.kinetic), fid(&d.geometric))
        };
        md.push_str(&format!(
            "| {} | {fk} | {fg} | {} | {} | {clips} | {} |\n",
            g.group,
            div(&d.kinetic),
            div(&d.geometric),
            d.reference
        ));
    }
    md.push_str(&format!(
        "\nAt equal counts: every group drawn {} times at {} clips without replacement (half the smallest \
        group's clips unless `metrics.equal_clips` says otherwise), each draw scored against the whole \
        reference; the mean and the 95 % range of the draws. \
         FID is biased upward at small counts (Chong and Forsyth 2020), so only numbers at one count compare; \
         KID (cubic kernel, unbiased) does not drift with the count. The database's own row is its floor: real \
         clips of the reference drawn at that count, each draw scored against the clips it left out (the reference column says how many).\n\n",
        settings.subsamples, m.equal_clips
    ));
    md.push_str(
        "| group | clips | FID_k | KID_k | Div_k | FID_g | KID_g | Div_g |\n|---|---|---|---|---|---|---|---|\n",
    );
    for g in &m.groups {
        let cell = |s: &Option<crate::metrics::fid::EqualCountScores>,
                    f: fn(&crate::metrics::fid::EqualCountScores) -> String| {
            s.as_ref().map(f).unwrap_or_else(|| "–".into())
        };
        let group_clips = g
            .kinetic_equal
            .as_ref()
            .map(|e| format!("{} of {}, against {}", e.clips, e.group_clips, e.reference_clips))
            .unwrap_or_else(|| "–".into());
        md.push_str(&format!(
            "| {} | {group_clips} | {} | {} | {} | {} | {} | {} |\n",
            g.group,
            cell(&g.kinetic_equal, |e| e.fid.show(2)),
            cell(&g.kinetic_equal, |e| e.kid.show(3)),
            cell(&g.kinetic_equal, |e| e.div.show(2)),
            cell(&g.geometric_equal, |e| e.fid.show(2)),
            cell(&g.geometric_equal, |e| e.kid.show(3)),
            cell(&g.geometric_equal, |e| e.div.show(2)),
        ));
    }
    md.push_str(&format!(
        "\nBAS: sigma {} s; FACT's motion beats are minima over ±{:.3} s of the summed speed of the joint map's \
        19 parts, Bailando's the local minima of their mean speed smoothed over {:.3} s. \
         The database's takes are scored against their own detected beats, the other dances against the \
         music's. PFC: EDGE's score ×10⁴ at {} fps on {} s clips. \
         Foot skating: contact when the ankle is within {} m and the toe within {} m of the ground, sliding above {} m/s. \
         FID/Div: {} s clips, kinetic (57) and geometric (32) features z-scored by the reference's statistics. Upstream quirks {}. \
         Random: {} sequences per track over every bar, assembled like the synthesized dance.\n",
        settings.bas_sigma_s,
        settings.fact_extrema_order_s,
        settings.bailando_smoothing_s,
        settings.pfc_fps,
        settings.pfc_clip_s,
        settings.skating.ankle_height_m,
        settings.skating.toe_height_m,
        settings.skating.slide_speed_m_s,
        settings.clip_s,
        if settings.upstream_quirks { "ON (public-code bugs reproduced)" } else { "off" },
        m.random_per_track,
    ));
    for s in &m.skipped {
        md.push_str(&format!("\n- skipped: {s}"));
    }
    md
}

/// Writes `measures.parquet`, `measures.csv` and `measures.md` into `dir`, atomically.
pub fn write(m: &MeasuresTable, dir: &Path, settings: &metrics::MetricsSettings) -> Result<()> {
    table(m).write(dir, "measures")?;
    let p = dir.join("measures.md");
    crate::util::write_atomic(&p, markdown(m, settings).as_bytes()).with_context(|| format!("writing {}", p.display()))
}
