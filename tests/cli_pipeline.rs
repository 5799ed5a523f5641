//! The paper's loop through the command line, as a user runs it on the bundled data: build a
//! database, search a bar, fix the liked segment and synthesize the rest, measure and render the
//! dance with its music, render the candidate grid, export the database's tables.

mod common;

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn choreo(cache: &Path, args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_choreo"))
        .env("CHOREO_CACHE_DIR", cache)
        .args(args)
        .output()
        .expect("the binary runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "choreo {args:?} failed ({}):\n{err}", o.status);
    assert!(!err.contains("panicked"), "{err}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("not JSON ({e}):\n{text}"))
}

fn ids(v: &Value) -> Vec<u64> {
    v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect()
}

fn ffprobe(path: &Path) -> String {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-show_entries", "stream=codec_type,width,height", "-of", "csv=p=0"])
        .arg(path)
        .output()
        .expect("ffprobe (install ffmpeg)");
    assert!(out.status.success(), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn search_synth_metrics_render_and_export_from_the_command_line() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let p = |name: &str| tmp.path().join(name).display().to_string();
    let music = common::vibe_ace().display().to_string();
    let db = p("sample.choreodb");
    choreo(&cache, &["db", "build", "--motion", &common::sample_motion().display().to_string(), "--out", &db]);

    // search: 4 rounds of 6 distinct candidates, never shown twice; the target user likes one
    // of each round's candidates and rejects the rest.
    let s = json(&choreo(
        &cache,
        &[
            "search", "--db", &db, "--music", &music, "--part", "3", "--policy", "target", "--rounds", "4", "--seed",
            "2", "--json",
        ],
    ));
    let rounds = s["rounds"].as_array().unwrap();
    assert_eq!(rounds.len(), 4);
    let mut seen = std::collections::BTreeSet::new();
    for r in rounds {
        let c = ids(&r["candidates"]);
        assert_eq!(c.len(), 6);
        assert!(c.iter().all(|x| seen.insert(*x)), "a candidate shown twice: {c:?}");
        let (liked, rejected) = (ids(&r["liked"]), ids(&r["rejected"]));
        assert_eq!(liked.len(), 1);
        assert_eq!(liked.len() + rejected.len(), 6);
        assert!(liked.iter().chain(&rejected).all(|x| c.contains(x)));
    }
    let liked = ids(&rounds[3]["liked"])[0];

    // synth: the liked segment fixed on bar 3, every bar filled, the BVH and the table written.
    let (bvh, table) = (p("dance.bvh"), p("dance.csv"));
    let d = json(&choreo(
        &cache,
        &[
            "synth",
            "--db",
            &db,
            "--music",
            &music,
            "--fix",
            &format!("3={liked}"),
            "--out-bvh",
            &bvh,
            "--out-table",
            &table,
            "--json",
        ],
    ));
    let bars = d["bars"].as_u64().unwrap() as usize;
    assert!(bars > 20, "{bars} bars");
    let assignments = d["assignments"].as_array().unwrap();
    assert_eq!(assignments.len(), bars);
    assert_eq!(assignments[3]["segment"].as_u64(), Some(liked));
    assert_eq!(assignments[3]["fixed"].as_bool(), Some(true));
    assert_eq!(assignments.iter().filter(|a| a["fixed"].as_bool() == Some(true)).count(), 1);
    let csv = std::fs::read_to_string(&table).unwrap();
    assert_eq!(csv.lines().count(), bars + 1, "one row per bar:\n{csv}");
    assert!(Path::new(&table).with_extension("parquet").is_file());

    // metrics reads the BVH written, against the music and the database.
    let m = json(&choreo(
        &cache,
        &["metrics", &bvh, "--music", &music, "--start", &d["start_s"].to_string(), "--reference", &db, "--json"],
    ));
    let frames = d["frames"].as_u64().unwrap();
    assert_eq!(m["frames"].as_u64(), Some(frames), "metrics reads the whole dance: {m}");
    assert!((m["fps"].as_f64().unwrap() - 60.0).abs() < 1e-3, "{m}");
    let bas = m["bas_music_to_motion"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&bas) && m["music_beats"].as_u64().unwrap() > 50, "{m}");
    // FID, KID and Div at one clip count for the dance and the database's own held-out clips.
    let eq = &m["distributions"]["equal"];
    let clips = eq["clips"].as_u64().unwrap();
    assert!(
        clips >= 2
            && eq["kinetic"]["clips"].as_u64() == Some(clips)
            && eq["database_kinetic"]["clips"].as_u64() == Some(clips),
        "{eq}"
    );
    for side in ["kinetic", "database_kinetic", "geometric", "database_geometric"] {
        let (lo, mean, hi) = (
            eq[side]["fid"]["lo"].as_f64().unwrap(),
            eq[side]["fid"]["mean"].as_f64().unwrap(),
            eq[side]["fid"]["hi"].as_f64().unwrap(),
        );
        assert!(lo <= mean && mean <= hi && eq[side]["kid"]["mean"].is_number(), "{side}: {eq}");
    }

    // render: the dance with its music (4 s, small).
    let mp4 = p("dance.mp4");
    choreo(
        &cache,
        &[
            "render",
            &bvh,
            "--music",
            &music,
            "--start",
            &d["start_s"].to_string(),
            "--duration",
            "4",
            "--size",
            "128x72",
            "--fps",
            "12",
            "--height-m",
            "0",
            "--out",
            &mp4,
        ],
    );
    let streams = ffprobe(Path::new(&mp4));
    assert!(streams.contains("video,128,72") && streams.contains("audio"), "{streams}");

    // render-candidates: a search round's six candidates side by side.
    let grid = p("grid.mp4");
    choreo(
        &cache,
        &[
            "render-candidates",
            "--db",
            &db,
            "--music",
            &music,
            "--part",
            "3",
            "--policy",
            "target",
            "--round",
            "1",
            "--out",
            &grid,
            "--size",
            "192x108",
            "--fps",
            "6",
        ],
    );
    let streams = ffprobe(Path::new(&grid));
    assert!(streams.contains("video,192,108") && streams.contains("audio"), "{streams}");

    // db export: takes, segments and pairs, one segment row per segment.
    let out = p("export");
    let listed = choreo(&cache, &["db", "export", &db, "--out", &out]);
    for f in ["takes.parquet", "takes.csv", "segments.parquet", "segments.csv", "pairs.parquet", "pairs.csv"] {
        assert!(Path::new(&out).join(f).is_file() && listed.contains(f), "{f} missing:\n{listed}");
    }
    let inspect = json(&choreo(&cache, &["db", "inspect", &db, "--json"]));
    let segments = std::fs::read_to_string(Path::new(&out).join("segments.csv")).unwrap().lines().count() - 1;
    assert_eq!(Some(segments as u64), inspect["segments"].as_u64(), "{}", inspect);
    let takes = std::fs::read_to_string(Path::new(&out).join("takes.csv")).unwrap().lines().count() - 1;
    assert_eq!(takes, 8, "the sample has 8 takes");
}
