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

/// The couple measures: one row per track and group (`couple`: the synthesized couple dance,
/// `random`: a random couple sequence over the same bars); the captured couples' reference is
/// in `measures.md`.
pub fn couples_table(m: &MeasuresTable) -> Table {
    type M = crate::metrics::couple::CoupleMeasures;
    let mut rows: Vec<(&str, &str, &M)> = Vec::new();
    for (track, r) in &m.couples {
        rows.push(("couple", track, &r.dance));
        rows.push(("random", track, &r.random));
    }
    let f = |g: fn(&M) -> f64| Col::F64(rows.iter().map(|r| g(r.2)).collect());
    let opt = |g: fn(&M) -> Option<f64>| Col::F64(rows.iter().map(|r| g(r.2).unwrap_or(f64::NAN)).collect());
    Table::new()
        .col("group", Col::Str(rows.iter().map(|r| r.0.to_string()).collect()))
        .col("track", Col::Str(rows.iter().map(|r| r.1.to_string()).collect()))
        .col("frames", Col::U32(rows.iter().map(|r| r.2.frames as u32).collect()))
        .col("distance_p05_m", f(|m| m.distance_p05_m))
        .col("distance_p50_m", f(|m| m.distance_p50_m))
        .col("distance_p95_m", f(|m| m.distance_p95_m))
        .col("distance_outside_share", f(|m| m.distance_outside_share))
        .col("interpenetration_share", f(|m| m.interpenetration_share))
        .col("junction_rel_jump_mean_m", opt(|m| m.junction_rel_jump_mean_m))
        .col("junction_rel_jump_share", opt(|m| m.junction_rel_jump_share))
        .col("lead_bas_music_to_motion", f(|m| m.lead_beat_alignment.music_to_motion))
        .col("follow_bas_music_to_motion", f(|m| m.follow_beat_alignment.music_to_motion))
}

/// The couple measures in words (a section of `measures.md`).
fn couples_markdown(m: &MeasuresTable) -> String {
    let Some((_, first)) = m.couples.first() else { return String::new() };
    let c = &first.captured;
    let mut md = format!(
        "
### Couples

Each track danced by a couple (`role = \"couple\"`, no bar fixed) beside a random couple \
        sequence over the same bars and the {} captured couples ({} frames): the partners' distance \
        (median, and the share of frames outside the captured 1st-99th percentile, {:.2}-{:.2} m), the share \
        of frames where the two bodies' capsules overlap (the captured couples' own: {:.1} %, the proxy's \
        error on real pairs), the jump of the follower's pose relative to the leader's at junctions (mean, \
        and the share above the captured couples' 99th percentile of the same window's change, {:.2} m), and \
        each partner's beat alignment (Bailando's, music to motion). Rows in [couples.csv](couples.csv).\n\n\
        | track | distance median (m) couple / random | outside range couple / random | overlap couple / random | \
        junction jump (m) couple / random | above captured p99 couple / random | BAS leader / follower (random) |\n\
        |---|---|---|---|---|---|---|\n",
        c.pairs,
        c.frames,
        c.distance_p01_m,
        c.distance_p99_m,
        100.0 * c.interpenetration_share,
        c.window_change_p99_m
    );
    let pct = |x: f64| format!("{:.1} %", 100.0 * x);
    let o = |x: Option<f64>, f: &dyn Fn(f64) -> String| x.map(f).unwrap_or_else(|| "–".into());
    for (track, r) in &m.couples {
        let (a, b) = (&r.dance, &r.random);
        md.push_str(&format!(
            "| {track} | {:.2} / {:.2} | {} / {} | {} / {} | {} / {} | {} / {} | {:.3} / {:.3} ({:.3} / {:.3}) |\n",
            a.distance_p50_m,
            b.distance_p50_m,
            pct(a.distance_outside_share),
            pct(b.distance_outside_share),
            pct(a.interpenetration_share),
            pct(b.interpenetration_share),
            o(a.junction_rel_jump_mean_m, &|x| format!("{x:.2}")),
            o(b.junction_rel_jump_mean_m, &|x| format!("{x:.2}")),
            o(a.junction_rel_jump_share, &pct),
            o(b.junction_rel_jump_share, &pct),
            a.lead_beat_alignment.music_to_motion,
            a.follow_beat_alignment.music_to_motion,
            b.lead_beat_alignment.music_to_motion,
            b.follow_beat_alignment.music_to_motion,
        ));
    }
    md
}

/// Writes `measures.parquet`, `measures.csv` and `measures.md` into `dir` (and, where the
/// database has couples, `couples.parquet` and `couples.csv`), atomically.
pub fn write(m: &MeasuresTable, dir: &Path, settings: &metrics::MetricsSettings) -> Result<()> {
    table(m).write(dir, "measures")?;
    if !m.couples.is_empty() {
        couples_table(m).write(dir, "couples")?;
    }
    let p = dir.join("measures.md");
    let md = markdown(m, settings) + &couples_markdown(m);
    crate::util::write_atomic(&p, md.as_bytes()).with_context(|| format!("writing {}", p.display()))
}
