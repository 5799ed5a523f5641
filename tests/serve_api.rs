//! `choreo serve` as an HTTP client meets it, on the bundled data: the authoring loop through
//! the API (open, judge, more, fix, free, undo, export as BVH and MP4), the rounds against the harness's own
//! session code, sessions kept apart, every kind of bad request answered with a 4xx and a JSON
//! error, no file outside the page's reachable by any path, and a killed server's log holding
//! every line it acknowledged.

mod common;

use std::collections::BTreeSet;

use common::server::{Server, ok_json, raw, request, sample_db_file};
use serde_json::{Value, json};

/// A small, fast video for the export tests.
const SMALL_VIDEO: &str = "[render]\nwidth = 96\nheight = 64\nfps = 12.0\nantialias = \"none\"\n";

fn start() -> (Server, tempfile::TempDir) {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let s = Server::start(&sample_db_file(), &common::vibe_ace(), &logs, &tmp.path().join("cache"));
    (s, tmp)
}

/// A new session on the server at `u`: its state and its id.
fn new_session(u: &str) -> (Value, String) {
    let st = ok_json("POST", &format!("{u}/api/sessions"), None);
    let id = st["session"].as_str().unwrap().to_string();
    (st, id)
}

fn segments(state: &Value) -> Vec<u64> {
    state["bars"].as_array().unwrap().iter().map(|b| b["segment"].as_u64().unwrap()).collect()
}

fn candidates(round: &Value) -> Vec<u64> {
    round["candidates"].as_array().unwrap().iter().map(|c| c["segment"].as_u64().unwrap()).collect()
}

#[test]
fn the_authoring_loop_through_the_api_matches_the_harness_session() {
    let (s, _tmp) = start();
    let u = &s.url;
    let (st, id) = new_session(u);
    let bars = st["bars"].as_array().unwrap().len();
    assert!(bars > 20, "Vibe Ace has its bars: {bars}");
    assert!(
        st["bars"]
            .as_array()
            .unwrap()
            .iter()
            .all(|b| b["fixed"] == false && b["beats_s"].as_array().unwrap().len() == 5)
    );
    let before = segments(&st);
    let api = |p: &str| format!("{u}/api/sessions/{id}/{p}");

    // The dance as poses: every frame has every point.
    let (code, json_bytes) = request("GET", &api("dance.json"), None);
    assert_eq!(code, 200);
    let d: Value = serde_json::from_slice(&json_bytes).unwrap();
    let p = &d["dancers"][0];
    assert_eq!(d["dancers"].as_array().unwrap().len(), 1, "one dancer (role auto)");
    let (frames, points) = (p["frames"].as_u64().unwrap(), p["points"].as_u64().unwrap());
    assert_eq!(p["positions"].as_array().unwrap().len() as u64, frames * points * 3);
    assert!(frames as f64 / p["fps"].as_f64().unwrap() > 50.0, "the whole song is danced");
    // The page's payload: the same visible points to the millimetre, in at most a quarter of
    // the JSON's bytes.
    let (code, bin) = request("GET", &api("dance"), None);
    assert_eq!(code, 200);
    assert!(bin.len() * 4 <= json_bytes.len(), "binary {} bytes against JSON {} bytes", bin.len(), json_bytes.len());
    let back = choreo::render::poses::decode(&bin).expect("the payload reads back");
    assert_eq!(back.len(), 1);
    assert_eq!((back[0].frames as u64, back[0].points as u64), (frames, points));
    let json_pos: Vec<i64> = p["positions"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
    let hidden: Vec<bool> = p["hidden"].as_array().unwrap().iter().map(|v| v.as_bool().unwrap()).collect();
    let mut compared = 0;
    for f in 0..frames as usize {
        for j in (0..points as usize).filter(|&j| !hidden[j]) {
            for c in 0..3 {
                let k = (f * points as usize + j) * 3 + c;
                assert!((back[0].positions[k] as i64 - json_pos[k]).abs() <= 1, "frame {f} point {j}");
                compared += 1;
            }
        }
    }
    assert!(compared > 1000);

    // Round 0 of bar 4: 6 previews placed on the bar's beats.
    let r0 = ok_json("POST", &api("open"), Some(json!({"bar": 4})));
    let c0 = candidates(&r0);
    assert_eq!(c0.len(), 6);
    let bar_len = r0["end_s"].as_f64().unwrap() - r0["start_s"].as_f64().unwrap();
    assert_eq!(r0["dancers_per_candidate"], 1);
    let (code, bin) = request("GET", &api("previews?bar=4"), None);
    assert_eq!(code, 200);
    let previews = choreo::render::poses::decode(&bin).expect("the previews read back");
    assert_eq!(previews.len(), 6, "one dancer per candidate");
    for p in &previews {
        let secs = p.frames as f64 / p.fps;
        assert!((secs - bar_len).abs() < 0.1, "a preview lasts its bar: {secs} against {bar_len}");
        assert!((p.start_s - r0["start_s"].as_f64().unwrap()).abs() < 0.05);
    }
    fails("GET", &api("previews?bar=5"), None, 409, "no search open");
    // Opening again shows the same round (no new round).
    assert_eq!(candidates(&ok_json("POST", &api("open"), Some(json!({"bar": 4})))), c0);

    // Like one, reject one, more: round 1 is new segments, chosen with that feedback.
    ok_json("POST", &api("judge"), Some(json!({"bar": 4, "segment": c0[2], "verdict": "like"})));
    ok_json("POST", &api("judge"), Some(json!({"bar": 4, "segment": c0[0], "verdict": "reject"})));
    let r1 = ok_json("POST", &api("more"), Some(json!({"bar": 4})));
    assert_eq!(r1["round"], 1);
    let c1 = candidates(&r1);
    assert!(c1.iter().all(|c| !c0.contains(c)), "round 1 shows nothing shown before: {c0:?} then {c1:?}");

    // The same rounds from the harness's session code, driven by the same decisions.
    let db = choreo::features::read_database(&sample_db_file()).unwrap();
    let music = common::analysis(&common::vibe_ace());
    let settings = choreo::search::SearchSettings::default();
    let rms: Vec<f64> = music.bars.iter().map(|b| b.rms_mean).collect();
    let pct = choreo::features::percentiles(&rms);
    let allowed = choreo::synthesis::allowed_segments(&db, &Default::default(), Default::default()).unwrap();
    let mut session = choreo::search::Session::new(db.features(), &settings, pct[4]);
    session.restrict(&allowed);
    let h0: Vec<u64> = session.propose().iter().map(|&c| c as u64).collect();
    assert_eq!(h0, c0, "round 0 is the harness's round 0");
    session.record(&h0.iter().map(|&c| c as usize).collect::<Vec<_>>(), &[c0[2] as usize], &[c0[0] as usize]);
    let h1: Vec<u64> = session.propose().iter().map(|&c| c as u64).collect();
    assert_eq!(h1, c1, "round 1 is the harness's round 1 after the same like and reject");

    // Fix a candidate: the bar is fixed with it, and synthesis moves other bars around it.
    let seg = c1.iter().copied().find(|c| *c != before[4]).unwrap();
    let fixed = ok_json("POST", &api("fix"), Some(json!({"bar": 4, "segment": seg})));
    let after = segments(&fixed);
    assert_eq!(after[4], seg);
    assert_eq!(fixed["bars"][4]["fixed"], true);
    assert!(
        after.iter().enumerate().any(|(k, s)| k != 4 && *s != before[k]),
        "the other bars are re-synthesized around the fixed one"
    );
    assert!(fixed["version"].as_u64().unwrap() > st["version"].as_u64().unwrap());
    assert_eq!(fixed["bars"][4]["rounds"], 2);

    // Undo takes the fix back (the dance is as before), then free on a free bar is refused.
    let undone = ok_json("POST", &api("undo"), None);
    assert_eq!(segments(&undone), before);
    assert_eq!(undone["bars"][4]["fixed"], false);
    let (code, body) = request("POST", &api("free"), Some(r#"{"bar": 4}"#));
    assert_eq!(code, 409, "{}", String::from_utf8_lossy(&body));
    // Undo the more: bar 4 is back at round 0 with its verdicts.
    ok_json("POST", &api("undo"), None);
    let back = ok_json("POST", &api("open"), Some(json!({"bar": 4})));
    assert_eq!(back["round"], 0);
    assert_eq!(candidates(&back), c0);
    let verdicts: Vec<&str> =
        back["candidates"].as_array().unwrap().iter().map(|c| c["verdict"].as_str().unwrap()).collect();
    assert_eq!(verdicts[2], "like");
    assert_eq!(verdicts[0], "reject");
    // Fix and free again: free gives the bar back.
    ok_json("POST", &api("fix"), Some(json!({"bar": 4, "segment": c0[1]})));
    let freed = ok_json("POST", &api("free"), Some(json!({"bar": 4})));
    assert_eq!(freed["bars"][4]["fixed"], false);

    // Exports: a BVH the project's own reader takes, and the log with every step.
    let (code, bvh) = request("GET", &api("export.bvh"), None);
    assert_eq!(code, 200);
    let parsed =
        choreo::motion::bvh::parse_bvh(&bvh, std::path::Path::new("export.bvh")).expect("the exported BVH parses");
    assert!(parsed.frames > 1000, "{} frames", parsed.frames);
    let (code, log) = request("GET", &api("log.jsonl"), None);
    assert_eq!(code, 200);
    let events: Vec<String> = String::from_utf8(log)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["event"].as_str().unwrap().to_string())
        .collect();
    for e in ["start", "synthesis", "shown", "judge", "more", "fix", "undo", "free", "export"] {
        assert!(events.iter().any(|x| x == e), "the log has a {e} line: {events:?}");
    }
    // Read back, undos applied: round 0 of bar 4 with its like and reject, and the final state.
    let read = choreo::session::log::read_log(&s.log_dir.join(format!("{id}.jsonl"))).unwrap();
    let rounds = read.rounds();
    assert_eq!(rounds.len(), 1, "the undone round is gone: {rounds:?}");
    assert_eq!(rounds[0].round.liked, vec![c0[2] as usize]);
    assert_eq!(rounds[0].round.rejected, vec![c0[0] as usize]);
    assert!(read.fixed_bars().is_empty());
}

#[test]
fn sessions_are_kept_apart() {
    let (s, _tmp) = start();
    let u = &s.url;
    let a = ok_json("POST", &format!("{u}/api/sessions"), None);
    let b = ok_json("POST", &format!("{u}/api/sessions"), None);
    let (ia, ib) = (a["session"].as_str().unwrap(), b["session"].as_str().unwrap());
    assert_ne!(ia, ib);
    let r = ok_json("POST", &format!("{u}/api/sessions/{ia}/open"), Some(json!({"bar": 2})));
    let seg = candidates(&r)[0];
    ok_json(
        "POST",
        &format!("{u}/api/sessions/{ia}/judge"),
        Some(json!({"bar": 2, "segment": seg, "verdict": "like"})),
    );
    ok_json("POST", &format!("{u}/api/sessions/{ia}/fix"), Some(json!({"bar": 2, "segment": seg})));
    // B sees none of it: no search on bar 2, nothing fixed, its dance unchanged, nothing to undo.
    let sb = ok_json("GET", &format!("{u}/api/sessions/{ib}"), None);
    assert_eq!(segments(&sb), segments(&b));
    assert!(sb["bars"].as_array().unwrap().iter().all(|x| x["fixed"] == false && x["rounds"] == 0));
    assert_eq!(sb["can_undo"], false);
    let (code, _) = request(
        "POST",
        &format!("{u}/api/sessions/{ib}/judge"),
        Some(&json!({"bar": 2, "segment": seg, "verdict": "like"}).to_string()),
    );
    assert_eq!(code, 409, "B has no search open on bar 2");
    // Each has its own log; A's log has the fix, B's does not.
    let la = std::fs::read_to_string(s.log_dir.join(format!("{ia}.jsonl"))).unwrap();
    let lb = std::fs::read_to_string(s.log_dir.join(format!("{ib}.jsonl"))).unwrap();
    assert!(la.contains("\"event\":\"fix\""));
    assert!(!lb.contains("\"event\":\"fix\"") && !lb.contains("\"event\":\"judge\""));
}

/// Status and JSON error of a request that must fail.
fn fails(method: &str, url: &str, body: Option<&str>, want: u16, says: &str) {
    let (code, bytes) = request(method, url, body);
    let text = String::from_utf8_lossy(&bytes);
    assert_eq!(code, want, "{method} {url} {body:?}: {text}");
    let v: Value = serde_json::from_slice(&bytes)
        .unwrap_or_else(|e| panic!("{method} {url}: the error is not JSON ({e}): {text}"));
    let msg = v["error"].as_str().unwrap_or_else(|| panic!("no error field: {v}"));
    assert!(msg.contains(says), "{method} {url} {body:?}: {msg:?} does not say {says:?}");
}

#[test]
fn bad_requests_get_a_4xx_with_a_json_error_and_the_server_stays_up() {
    let (s, _tmp) = start();
    let u = &s.url;
    let (st, id) = new_session(u);
    let id = id.as_str();
    let bars = st["bars"].as_array().unwrap().len();
    let segs = st["segments"].as_u64().unwrap();
    let api = |p: &str| format!("{u}/api/sessions/{id}/{p}");
    // Malformed JSON, wrong types, missing and unknown fields.
    fails("POST", &api("open"), Some("{\"bar\": 4"), 400, "");
    fails("POST", &api("open"), Some("not json"), 400, "");
    fails("POST", &api("open"), Some(r#"{"bar": "four"}"#), 422, "bar");
    fails("POST", &api("open"), Some(r#"{"bar": -1}"#), 422, "bar");
    fails("POST", &api("open"), Some(r#"{}"#), 422, "bar");
    fails("POST", &api("open"), Some(r#"{"bar": 1, "extra": 2}"#), 422, "extra");
    fails("POST", &api("judge"), Some(r#"{"bar": 1, "segment": 2, "verdict": "love"}"#), 422, "verdict");
    // No content type.
    let (code, _) = {
        let a: ureq::Agent = ureq::Agent::config_builder().http_status_as_error(false).build().into();
        let r = a.post(&api("open")).send("{\"bar\": 1}").unwrap();
        (r.status().as_u16(), ())
    };
    assert_eq!(code, 415);
    // A session id that is not text; a request from another site that would change something
    // (a page elsewhere in the same browser), refused; the page's own origin is welcome.
    fails("GET", &format!("{u}/api/sessions/%FF%FE"), None, 400, "");
    let from = |origin: &str| {
        let a: ureq::Agent = ureq::Agent::config_builder().http_status_as_error(false).build().into();
        let r = a.post(&format!("{u}/api/sessions")).header("Origin", origin).send_empty().unwrap();
        let code = r.status().as_u16();
        (code, r.into_body().read_json::<Value>().unwrap())
    };
    let (code, v) = from("http://evil.example");
    assert_eq!(code, 403, "{v}");
    assert!(v["error"].as_str().unwrap().contains("another site"), "{v}");
    let (code, v) = from("null");
    assert_eq!(code, 403, "{v}");
    let (code, v) = from(u);
    assert_eq!(code, 200, "{v}");
    // Unknown session, unknown route, wrong method.
    fails("GET", &format!("{u}/api/sessions/0123456789abcdef0123456789abcdef"), None, 404, "no session");
    fails("POST", &format!("{u}/api/sessions/nope/open"), Some(r#"{"bar": 1}"#), 404, "no session");
    fails("GET", &format!("{u}/api/nothing"), None, 404, "nothing at");
    fails("GET", &api("open"), None, 405, "not allowed");
    // Bar and segment out of range; a segment that is not a candidate; a step out of order.
    fails("POST", &api("open"), Some(&format!(r#"{{"bar": {bars}}}"#)), 422, &format!("bar {bars} does not exist"));
    fails("POST", &api("open"), Some(r#"{"bar": 18446744073709551615}"#), 422, "does not exist");
    fails(
        "POST",
        &api("fix"),
        Some(&format!(r#"{{"bar": 1, "segment": {segs}}}"#)),
        422,
        &format!("segment {segs} does not exist"),
    );
    fails("POST", &api("fix"), Some(&format!(r#"{{"bar": {bars}, "segment": 1}}"#)), 422, "does not exist");
    fails("POST", &api("judge"), Some(r#"{"bar": 3, "segment": 1, "verdict": "like"}"#), 409, "no search open");
    fails("POST", &api("more"), Some(r#"{"bar": 3}"#), 409, "no search open");
    let r = ok_json("POST", &api("open"), Some(json!({"bar": 3})));
    let shown: BTreeSet<u64> = candidates(&r).into_iter().collect();
    let other = (0..segs).find(|s| !shown.contains(s)).unwrap();
    fails(
        "POST",
        &api("judge"),
        Some(&format!(r#"{{"bar": 3, "segment": {other}, "verdict": "like"}}"#)),
        422,
        "not one of bar 3's candidates",
    );
    fails(
        "POST",
        &api("judge"),
        Some(&format!(r#"{{"bar": 3, "segment": {segs}, "verdict": "like"}}"#)),
        422,
        "does not exist",
    );
    fails("POST", &api("free"), Some(r#"{"bar": 3}"#), 409, "not fixed");
    // The session is intact after all of it: nothing was logged as a step but the open.
    let now = ok_json("GET", &format!("{u}/api/sessions/{id}"), None);
    assert_eq!(segments(&now), segments(&st));
    assert_eq!(now["can_undo"], false);
    fails("POST", &api("undo"), None, 409, "nothing to undo");
    // Byte ranges of the music; one past the end is refused.
    let n = std::fs::metadata(common::vibe_ace()).unwrap().len();
    let (code, whole) = request("GET", &api("music"), None);
    assert_eq!((code, whole.len() as u64), (200, n));
    let (code, body) = raw(&s.addr(), &format!("GET /api/sessions/{id}/music HTTP/1.1\r\nRange: bytes={}-", n + 5));
    assert_eq!(code, 416, "{body}");
}

#[test]
fn no_path_reaches_a_file_outside_the_page() {
    let (s, _tmp) = start();
    let secret = std::fs::read_to_string(common::repo("Cargo.toml")).unwrap();
    let marker = "[dependencies]";
    assert!(secret.contains(marker));
    let id = ok_json("POST", &format!("{}/api/sessions", s.url), None)["session"].as_str().unwrap().to_string();
    for path in [
        "/assets/../Cargo.toml",
        "/assets/../../Cargo.toml",
        "/assets/..%2f..%2fCargo.toml",
        "/assets/%2e%2e/%2e%2e/Cargo.toml",
        "/assets/vendor/three/../../../../Cargo.toml",
        "/assets/vendor/three/..%5c..%5c..%5c..%5cCargo.toml",
        "/../Cargo.toml",
        "//etc/passwd",
        "/assets//etc/passwd",
        "/assets/%2fetc%2fpasswd",
        "/music/../Cargo.toml",
        "/music%2f..%2fCargo.toml",
        &format!("/api/sessions/{id}/../../../Cargo.toml"),
        "/api/sessions/..%2f..%2f..%2fCargo.toml/log.jsonl",
        &format!("/api/sessions/{id}%2f..%2f..%2fCargo.toml/log.jsonl"),
        "/api/sessions/..%2f..%2f..%2f..%2fetc%2fpasswd/log.jsonl",
    ] {
        let (code, body) = raw(&s.addr(), &format!("GET {path} HTTP/1.1"));
        assert!(code == 404 || code == 400, "{path}: {code}");
        assert!(!body.contains(marker) && !body.contains("root:x:0"), "{path} leaked a file");
    }
    // What may be read is read.
    for path in ["/", "/assets/app.js", "/assets/vendor/three/three.module.js", "/assets/vendor/three/LICENSE"] {
        let (code, _) = raw(&s.addr(), &format!("GET {path} HTTP/1.1"));
        assert_eq!(code, 200, "{path}");
    }
}

#[test]
fn a_killed_server_loses_no_acknowledged_log_line() {
    let (mut s, tmp) = start();
    let u = s.url.clone();
    let (_, id) = new_session(&u);
    let api = |p: &str| format!("{u}/api/sessions/{id}/{p}");
    let r = ok_json("POST", &api("open"), Some(json!({"bar": 6})));
    let c = candidates(&r);
    let mut acknowledged = 0;
    for (i, seg) in c.iter().enumerate() {
        let verdict = if i % 2 == 0 { "like" } else { "reject" };
        ok_json("POST", &api("judge"), Some(json!({"bar": 6, "segment": seg, "verdict": verdict})));
        acknowledged += 1;
    }
    ok_json("POST", &api("more"), Some(json!({"bar": 6})));
    // SIGKILL: no chance to flush anything.
    s.child.kill().unwrap();
    s.child.wait().unwrap();
    let read = choreo::session::log::read_log(&tmp.path().join("logs").join(format!("{id}.jsonl")))
        .expect("the log reads after a kill");
    let judges = read.lines.iter().filter(|l| matches!(l.event, choreo::session::log::Event::Judge { .. })).count();
    assert_eq!(judges, acknowledged, "every acknowledged judgement is on disk");
    let rounds = read.rounds();
    assert_eq!(rounds.len(), 2, "the closed round and the one shown by more");
    assert_eq!(rounds[0].round.liked.len(), 3);
    assert_eq!(rounds[0].round.rejected.len(), 3);
    assert!(rounds[0].closed_by_more);
}

/// The MP4 export is the project's renderer on the session's current dance, with the music:
/// a video of the configured size, an audio stream, as long as the whole song (its intro and
/// its ending too, not only the danced bars), and a log line.
#[test]
fn the_dance_exports_as_an_mp4_with_its_music() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::on_sample(tmp.path(), Some(SMALL_VIDEO), &[]);
    let u = &s.url;
    let (st, id) = new_session(u);
    let bars = st["bars"].as_array().unwrap();
    let danced_s = bars.last().unwrap()["end_s"].as_f64().unwrap() - bars[0]["start_s"].as_f64().unwrap();
    let length_s = st["duration_s"].as_f64().unwrap();
    assert!(length_s - danced_s > 2.0, "the song runs past its bars: {length_s:.2} s against {danced_s:.2} s");
    let round = ok_json("POST", &format!("{u}/api/sessions/{id}/open"), Some(json!({ "bar": 3 })));
    ok_json("POST", &format!("{u}/api/sessions/{id}/fix"), Some(json!({ "bar": 3, "segment": candidates(&round)[2] })));
    let (code, mp4) = request("GET", &format!("{u}/api/sessions/{id}/export.mp4"), None);
    assert_eq!(code, 200, "{}", String::from_utf8_lossy(&mp4[..mp4.len().min(300)]));
    assert_eq!(&mp4[4..8], b"ftyp", "an MP4 file");
    let path = tmp.path().join("dance.mp4");
    std::fs::write(&path, &mp4).unwrap();
    let probe = |entries: &str| {
        let out = std::process::Command::new("ffprobe")
            .args(["-v", "error", "-show_entries", entries, "-of", "csv=p=0"])
            .arg(&path)
            .output()
            .expect("ffprobe (install ffmpeg)");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let streams = probe("stream=codec_type,width,height");
    assert!(streams.lines().any(|l| l.starts_with("video,96,64")), "a 96x64 video: {streams}");
    assert!(streams.lines().any(|l| l.starts_with("audio")), "with the music: {streams}");
    let video_s: f64 = probe("format=duration").trim().parse().unwrap();
    assert!(
        (video_s - length_s).abs() < 0.2,
        "the video is as long as the song: {video_s:.2} s against {length_s:.2} s"
    );
    let log = choreo::session::log::read_log(&tmp.path().join("logs").join(format!("{id}.jsonl"))).unwrap();
    assert!(
        log.lines.iter().any(|l| matches!(&l.event, choreo::session::log::Event::Export { format } if format == "mp4")),
        "the export is logged"
    );
}

/// An undo takes back its own step's lines in the log and nothing else: a bar opened after the
/// undone step keeps its round, and its verdicts and feedback count (the report and the replay
/// read the log so).
#[test]
fn an_undo_takes_back_only_its_own_step_in_the_log() {
    let (s, tmp) = start();
    let u = &s.url;
    let (_, id) = new_session(u);
    let api = |p: &str| format!("{u}/api/sessions/{id}/{p}");
    let bar0 = candidates(&ok_json("POST", &api("open"), Some(json!({ "bar": 0 }))));
    ok_json("POST", &api("judge"), Some(json!({ "bar": 0, "segment": bar0[0], "verdict": "like" })));
    let bar1 = candidates(&ok_json("POST", &api("open"), Some(json!({ "bar": 1 }))));
    ok_json("POST", &api("undo"), None);
    ok_json("POST", &api("judge"), Some(json!({ "bar": 1, "segment": bar1[3], "verdict": "like" })));
    ok_json("POST", &api("judge"), Some(json!({ "bar": 1, "segment": bar1[4], "verdict": "reject" })));
    let next = candidates(&ok_json("POST", &api("more"), Some(json!({ "bar": 1 }))));
    // A fix and its undo: the fix's synthesis goes with it.
    ok_json("POST", &api("fix"), Some(json!({ "bar": 1, "segment": next[0] })));
    ok_json("POST", &api("undo"), None);
    let log = choreo::session::log::read_log(&tmp.path().join("logs").join(format!("{id}.jsonl"))).unwrap();
    let rounds = log.rounds();
    let got: Vec<(usize, usize, Vec<usize>, Vec<usize>)> = rounds
        .iter()
        .map(|r| (r.bar.index(), r.round.round, r.round.liked.clone(), r.round.rejected.clone()))
        .collect();
    let want =
        vec![(0, 0, vec![], vec![]), (1, 0, vec![bar1[3] as usize], vec![bar1[4] as usize]), (1, 1, vec![], vec![])];
    assert_eq!(got, want, "the like on bar 0 is taken back; bar 1's round stands");
    assert!(rounds[1].closed_by_more);
    assert_eq!(rounds[2].round.candidates, next.iter().map(|&c| c as usize).collect::<Vec<_>>());
    assert!(log.fixed_bars().is_empty(), "the fix is taken back");
    // What the server shows agrees: bar 1 open on its second round, nothing fixed.
    let st = ok_json("GET", &format!("{u}/api/sessions/{id}"), None);
    assert!(st["bars"].as_array().unwrap().iter().all(|b| b["fixed"] == false));
    let effective: Vec<String> = log
        .effective()
        .iter()
        .map(|l| serde_json::to_value(&l.event).unwrap()["event"].as_str().unwrap_or("?").to_string())
        .collect();
    assert_eq!(
        effective.iter().filter(|e| **e == "synthesis").count(),
        2,
        "the first synthesis and the undo's, not the fix's: {effective:?}"
    );
}

/// A full server refuses a new session with a 503 while every session is in use, and makes way
/// by ending the session idle the longest once it has been idle long enough; that session's
/// page is told it is gone (404), its log stays, and the sessions in use go on.
#[test]
fn a_full_server_ends_the_longest_idle_session_and_keeps_its_log() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let s = Server::on_sample(tmp.path(), None, &["--max-sessions", "2", "--evict-idle-s", "1.5"]);
    let u = &s.url;
    let new = || ok_json("POST", &format!("{u}/api/sessions"), None)["session"].as_str().unwrap().to_string();
    let (a, b) = (new(), new());
    fails("POST", &format!("{u}/api/sessions"), None, 503, "most sessions (2)");
    std::thread::sleep(std::time::Duration::from_millis(1700));
    // a is used again; b stays idle, and makes way.
    ok_json("GET", &format!("{u}/api/sessions/{a}"), None);
    let c = new();
    // The ended session answers 410 with how to resume it (issue 32.8), not a bare 404.
    fails("GET", &format!("{u}/api/sessions/{b}"), None, 410, &format!("{b}/resume"));
    for id in [&a, &c] {
        ok_json("POST", &format!("{u}/api/sessions/{id}/open"), Some(json!({ "bar": 2 })));
    }
    assert!(choreo::session::log::read_log(&logs.join(format!("{b}.jsonl"))).is_ok(), "the ended session's log stays");
    // Every session in use again: full, and b cannot come back yet.
    fails("POST", &format!("{u}/api/sessions"), None, 503, "most sessions");
    fails("POST", &format!("{u}/api/sessions/{b}/resume"), None, 503, "most sessions");
    // Once a is idle, b comes back from its log in a's place, as it stood.
    std::thread::sleep(std::time::Duration::from_millis(1700));
    ok_json("GET", &format!("{u}/api/sessions/{c}"), None);
    let back = ok_json("POST", &format!("{u}/api/sessions/{b}/resume"), None);
    assert_eq!(back["session"], json!(b));
    ok_json("POST", &format!("{u}/api/sessions/{b}/open"), Some(json!({ "bar": 3 })));
    fails("GET", &format!("{u}/api/sessions/{a}"), None, 410, "resume");
    // Ids that are not the server's are not paths.
    fails("POST", &format!("{u}/api/sessions/..%2F..%2Fetc/resume"), None, 404, "");
    fails("POST", &format!("{u}/api/sessions/0123456789abcdef0123456789abcdef/resume"), None, 404, "no log");
}

/// Regression (issue 32.8): a session with a request in flight was ended to make room (the
/// one named least recently, though its export was still running). Eviction takes only
/// sessions no request holds.
#[test]
fn a_session_with_a_request_in_flight_is_never_ended() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::on_sample(tmp.path(), None, &["--max-sessions", "2", "--evict-idle-s", "0"]);
    let u = s.url.clone();
    let new = |u: &str| ok_json("POST", &format!("{u}/api/sessions"), None)["session"].as_str().unwrap().to_string();
    let (a, b) = (new(&u), new(&u));
    // a's export runs (seconds); b is named after it started, so a is the least recently named.
    let export = {
        let (u, a) = (u.clone(), a.clone());
        std::thread::spawn(move || request("GET", &format!("{u}/api/sessions/{a}/export.mp4"), None))
    };
    std::thread::sleep(std::time::Duration::from_millis(400));
    ok_json("GET", &format!("{u}/api/sessions/{b}"), None);
    let c = new(&u);
    let (code, mp4) = export.join().unwrap();
    assert_eq!(code, 200, "the export finishes: {}", String::from_utf8_lossy(&mp4[..mp4.len().min(300)]));
    ok_json("GET", &format!("{u}/api/sessions/{a}"), None);
    fails("GET", &format!("{u}/api/sessions/{b}"), None, 410, "resume");
    ok_json("GET", &format!("{u}/api/sessions/{c}"), None);
}

/// Regression (issue 32.5): a request with a foreign `Host` was answered, so a page whose name
/// is rebound by DNS to this machine could drive the server as its own origin. Only
/// localhost, loopback addresses, the bound address and `--allow-host` names are answered.
#[test]
fn a_foreign_host_is_refused_against_dns_rebinding() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::on_sample(tmp.path(), None, &["--allow-host", "Studio.local"]);
    let addr = s.addr();
    let port = addr.rsplit_once(':').unwrap().1.to_string();
    let send = |head: &str| -> (u16, String) {
        use std::io::{Read, Write};
        let mut c = std::net::TcpStream::connect(&addr).unwrap();
        write!(c, "{head}Connection: close\r\nContent-Length: 0\r\n\r\n").unwrap();
        let mut out = String::new();
        let _ = c.read_to_string(&mut out);
        let code = out.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
        (code, out)
    };
    for host in [
        format!("evil.example:{port}"),
        "evil.example".into(),
        format!("localhost.evil.example:{port}"),
        format!("127.0.0.1:{port}:1"),
    ] {
        let (code, out) = send(&format!("GET / HTTP/1.1\r\nHost: {host}\r\n"));
        assert_eq!(code, 403, "Host {host}: {out}");
        assert!(out.contains("does not answer the host") && out.contains("--allow-host"), "{out}");
        // The rebinding attack proper: the foreign page's own origin, on a state change.
        let (code, out) = send(&format!("POST /api/sessions HTTP/1.1\r\nHost: {host}\r\nOrigin: http://{host}\r\n"));
        assert_eq!(code, 403, "POST with Host {host}: {out}");
    }
    let (code, out) = send("GET / HTTP/1.0\r\n");
    assert_eq!(code, 403, "no Host: {out}");
    for host in [
        format!("localhost:{port}"),
        format!("127.0.0.1:{port}"),
        format!("[::1]:{port}"),
        format!("studio.LOCAL:{port}"),
        "LocalHost".into(),
    ] {
        let (code, out) = send(&format!("GET / HTTP/1.1\r\nHost: {host}\r\n"));
        assert_eq!(code, 200, "Host {host}: {out}");
    }
    // The page's own origin may change a session; another origin may not, even to an allowed host.
    let (code, out) =
        send(&format!("POST /api/sessions HTTP/1.1\r\nHost: localhost:{port}\r\nOrigin: http://localhost:{port}\r\n"));
    assert_eq!(code, 200, "{out}");
    let (code, out) =
        send(&format!("POST /api/sessions HTTP/1.1\r\nHost: localhost:{port}\r\nOrigin: http://evil.example\r\n"));
    assert_eq!(code, 403, "{out}");
}

/// A replay is by segment id and by bar: a log replays only on the database and the song its
/// session ran on, and says so otherwise, naming the log; on the same ones it shows again what
/// the person saw and judges as they judged.
#[test]
fn a_replay_refuses_a_log_of_another_database_or_song() {
    let (s, tmp) = start();
    let u = s.url.clone();
    let (_, id) = new_session(&u);
    let api = |p: &str| format!("{u}/api/sessions/{id}/{p}");
    let r = ok_json("POST", &api("open"), Some(json!({"bar": 4})));
    let c = candidates(&r);
    ok_json("POST", &api("judge"), Some(json!({"bar": 4, "segment": c[1], "verdict": "like"})));
    ok_json("POST", &api("judge"), Some(json!({"bar": 4, "segment": c[3], "verdict": "reject"})));
    ok_json("POST", &api("more"), Some(json!({"bar": 4})));
    let log = tmp.path().join("logs").join(format!("{id}.jsonl"));

    let db = choreo::features::read_database(&sample_db_file()).unwrap();
    let music = common::analysis(&common::vibe_ace());
    let rms: Vec<f64> = music.bars.iter().map(|b| b.rms_mean).collect();
    let pct = choreo::features::percentiles(&rms);
    let allowed = choreo::synthesis::allowed_segments(&db, &Default::default(), Default::default()).unwrap();
    let settings = choreo::search::SearchSettings { rounds: 2, ..Default::default() };
    let replay = |log: &std::path::Path, music_hash: &str| {
        let user = choreo::search::users::UserSpec::new(
            "person",
            choreo::search::users::Policy::Replay { log: log.to_path_buf() },
        );
        let inputs = choreo::session::simulate::SessionInputs {
            settings: &settings,
            music_percentile: pct[4],
            user: &user,
            seed: 0,
            allowed: Some(&allowed),
            arm: Default::default(),
            taste: None,
            part: Some(4),
            music_hash: Some(music_hash),
            taste_seed: None,
        };
        choreo::session::simulate::run_arm(&db, &inputs).map_err(|e| e.to_string())
    };

    let same = replay(&log, &music.content_hash).expect("the same database and song replay");
    assert_eq!(same.rounds[0].candidates.iter().map(|&c| c as u64).collect::<Vec<_>>(), c);
    assert_eq!(same.rounds[0].liked, vec![c[1] as usize]);
    assert_eq!(same.rounds[0].rejected, vec![c[3] as usize]);

    let other_song = common::analysis(&common::caribbean());
    let e = replay(&log, &other_song.content_hash).expect_err("another song");
    assert!(e.contains("another song") && e.contains(&log.display().to_string()), "{e}");

    // The same log with its database key changed: the ids would name other motion.
    let text = std::fs::read_to_string(&log).unwrap();
    let moved = text.replacen(&format!("\"db_key\":\"{}\"", db.key), "\"db_key\":\"0000\"", 1);
    assert_ne!(moved, text, "the start line carries the database key");
    let other_db = tmp.path().join("other-db.jsonl");
    std::fs::write(&other_db, moved).unwrap();
    let e = replay(&other_db, &music.content_hash).expect_err("another database");
    assert!(e.contains("another database") && e.contains("other-db.jsonl"), "{e}");
}

/// A step whose log line cannot be written (a full disk: every write to `/dev/full` fails with
/// ENOSPC) is not taken: the client gets a 500 naming the log, and the session is what it was,
/// so that it stays what its log says. Then, with a log that writes, the same steps go through,
/// and the log holds exactly the steps taken.
#[test]
fn a_step_the_log_cannot_record_is_not_taken() {
    use choreo::ids::{BarIndex, SegmentId};
    use choreo::session::log::{Event, LogWriter, Verdict, read_log};
    use choreo::session::{Action, Authoring, Song, StepError};
    let db = choreo::features::read_database(&sample_db_file()).unwrap();
    let song: &'static Song = Box::leak(Box::new(
        Song::standalone(db, common::analysis(&common::vibe_ace()), Default::default(), Default::default()).unwrap(),
    ));
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("session.jsonl");
    let mut log = LogWriter::create(&path).unwrap();
    let full_path = std::path::Path::new("/dev/full");
    let mut full = LogWriter::on_file(full_path, std::fs::OpenOptions::new().write(true).open(full_path).unwrap());
    let music = common::vibe_ace().display().to_string();
    assert!(
        Authoring::begin(song, "test", &music, &mut full).is_err(),
        "a session whose log cannot start is not begun"
    );
    let mut auth = Authoring::begin(song, "test", &music, &mut log).unwrap();
    let failed = |e: StepError| {
        assert!(!e.is_request_error(), "{e}");
        assert!(e.to_string().contains("/dev/full"), "{e}");
        // The server answers it with a 500.
        assert_eq!(choreo::serve::ApiError::from(e).status(), 500);
    };
    let state = |a: &Authoring| {
        let bars: Vec<_> =
            a.bars.iter().map(|(b, s)| (*b, s.closed.clone(), s.open.clone(), s.verdicts.clone())).collect();
        (bars, a.fixed.clone(), a.plan.clone(), a.can_undo(), a.can_redo())
    };
    let bar = BarIndex(4);

    // A bar opened while the disk is full is not opened.
    failed(auth.step(&mut full, Action::Open { bar }).unwrap_err());
    assert!(auth.bars.is_empty(), "the round shown was not logged, so it is not kept");
    auth.step(&mut log, Action::Open { bar }).unwrap();
    let c: Vec<SegmentId> = auth.bars[&bar].open.candidates.iter().map(|&c| SegmentId(c)).collect();
    auth.step(&mut log, Action::Judge { bar, segment: c[0], verdict: Verdict::Like }).unwrap();

    // Each kind of step, on a full disk: refused, and nothing changed.
    let before = state(&auth);
    for action in [
        Action::Judge { bar, segment: c[1], verdict: Verdict::Reject },
        Action::More { bar },
        Action::Fix { bar, segment: c[0] },
    ] {
        failed(auth.step(&mut full, action.clone()).unwrap_err());
        assert!(state(&auth) == before, "{action:?} on a full disk left the session changed");
    }
    // The same steps where the log writes; then an undo refused on a full disk keeps the fix.
    auth.step(&mut log, Action::More { bar }).unwrap();
    let c1: Vec<SegmentId> = auth.bars[&bar].open.candidates.iter().map(|&c| SegmentId(c)).collect();
    auth.step(&mut log, Action::Fix { bar, segment: c1[2] }).unwrap();
    let fixed = state(&auth);
    assert_eq!(auth.fixed.get(&bar), Some(&c1[2]));
    failed(auth.step(&mut full, Action::Undo).unwrap_err());
    assert!(state(&auth) == fixed, "an undo the log could not record took the fix back");
    assert!(auth.plan.bars[4].fixed && auth.plan.bars[4].segment == c1[2].index(), "the dance still has the fix");
    auth.step(&mut log, Action::Undo).unwrap();
    assert!(auth.fixed.is_empty());
    // Redo takes the fix again; a redo the log cannot record is not taken either.
    assert!(auth.can_redo());
    let undone = state(&auth);
    failed(auth.step(&mut full, Action::Redo).unwrap_err());
    assert!(state(&auth) == undone, "a redo the log could not record changed the session");
    auth.step(&mut log, Action::Redo).unwrap();
    assert!(state(&auth) == fixed, "redo puts the session back as it was before the undo");
    auth.step(&mut log, Action::Undo).unwrap();

    // The log: the steps taken, each once, nothing of the refused ones.
    let read = read_log(&path).unwrap_or_else(|e| panic!("{e}"));
    let kinds: Vec<&str> = read
        .lines
        .iter()
        .map(|l| match &l.event {
            Event::Shown { .. } => "shown",
            Event::Judge { .. } => "judge",
            Event::More { .. } => "more",
            Event::Fix { .. } => "fix",
            Event::Undo { .. } => "undo",
            Event::Redo => "redo",
            Event::Synthesis { .. } => "synthesis",
            Event::Start(_) => "start",
            _ => "other",
        })
        .collect();
    assert_eq!(
        kinds,
        [
            "start",
            "synthesis",
            "shown",
            "judge",
            "more",
            "shown",
            "fix",
            "synthesis",
            "undo",
            "synthesis",
            "redo",
            "fix",
            "synthesis",
            "undo",
            "synthesis"
        ]
    );
    assert!(read.lines.iter().enumerate().all(|(i, l)| l.seq == i as u64), "seqs run on without gaps");
}

/// Regression (issue 32.9, the probe's lesser findings): huge but valid numbers, numbers past
/// any integer, unknown ids and odd Unicode in a path each get a clear 4xx with a JSON error,
/// the odd characters escaped where the error repeats them, and the server stays up.
#[test]
fn huge_numbers_unknown_ids_and_odd_unicode_get_a_clear_4xx() {
    let (s, _tmp) = start();
    let u = &s.url;
    let (_, id) = new_session(u);
    let api = |p: &str| format!("{u}/api/sessions/{id}/{p}");
    let max = u64::MAX.to_string();
    fails("POST", &api("open"), Some(&format!(r#"{{"bar": {max}}}"#)), 422, &format!("bar {max}"));
    fails("POST", &api("open"), Some(r#"{"bar": 184467440737095516160}"#), 422, "bar");
    fails("POST", &api("open"), Some(r#"{"bar": 1e300}"#), 422, "bar");
    fails("POST", &api("open"), Some(r#"{"bar": 4.5}"#), 422, "bar");
    fails("POST", &api("fix"), Some(&format!(r#"{{"bar": 4, "segment": {max}}}"#)), 422, "segment");
    ok_json("POST", &api("open"), Some(json!({ "bar": 4 })));
    let judge = format!(r#"{{"bar": 4, "segment": {max}, "verdict": "like"}}"#);
    fails("POST", &api("judge"), Some(&judge), 422, "");
    // An unknown session, by a long id and by one of invisible and right-to-left characters.
    fails("GET", &format!("{u}/api/sessions/{}", "f".repeat(5000)), None, 404, "no session");
    let (code, bytes) = request("GET", &format!("{u}/api/sessions/a%E2%80%AEb%E2%80%8Bc"), None);
    let text = String::from_utf8_lossy(&bytes);
    assert_eq!(code, 404, "{text}");
    assert!(text.contains(r"\\u{202e}") && !text.contains('\u{202e}'), "escaped where it is repeated: {text}");
    fails("POST", &format!("{u}/api/sessions/a%E2%80%AEb/resume"), None, 404, "");
    // Still up and answering.
    ok_json("GET", &format!("{u}/api/sessions/{id}"), None);
}

/// Regression (issue 32.4): four MP4 exports at once held every worker for about 35 s, so the
/// page could not search or fix. Exports wait in a bounded queue worked by their own thread:
/// each is answered at once with its place, the page is told how it stands, a request past
/// the queue is refused (429), and searching and fixing go on while videos render.
#[test]
fn exports_wait_in_their_own_queue_and_the_page_stays_interactive() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::on_sample(tmp.path(), Some(SMALL_VIDEO), &["--export-queue", "2", "--workers", "1"]);
    let u = &s.url;
    let (_, id) = new_session(u);
    let post = |p: &str| request("POST", &format!("{u}/api/sessions/{id}/{p}"), None);
    let (code, first) = post("export.mp4");
    assert_eq!(code, 202, "{}", String::from_utf8_lossy(&first));
    let first: Value = serde_json::from_slice(&first).unwrap();
    // The worker takes the first job in its own time; wait until it has, so the second's place
    // is known (on a loaded machine the worker may not have woken before the next request).
    let job_url = |job: &Value| format!("{u}/api/sessions/{id}/exports/{}", job["job"].as_str().unwrap());
    let waited = std::time::Instant::now();
    while ok_json("GET", &job_url(&first), None)["state"] == "queued" {
        assert!(waited.elapsed().as_secs() < 60, "the worker never took the first export");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let (code, second) = post("export.mp4");
    assert_eq!(code, 202, "{}", String::from_utf8_lossy(&second));
    let second: Value = serde_json::from_slice(&second).unwrap();
    assert_eq!(second["state"], "queued", "{second}");
    assert_eq!(second["position"], 1, "next after the one rendering: {second}");
    fails("POST", &format!("{u}/api/sessions/{id}/export.mp4"), None, 429, "export queue is full (2 videos");
    // With the one interactive worker, a search and a fix are answered while the videos render.
    let t0 = std::time::Instant::now();
    let round = ok_json("POST", &format!("{u}/api/sessions/{id}/open"), Some(json!({ "bar": 3 })));
    ok_json("POST", &format!("{u}/api/sessions/{id}/fix"), Some(json!({ "bar": 3, "segment": candidates(&round)[0] })));
    let interactive_s = t0.elapsed().as_secs_f64();
    let status = |job: &Value| ok_json("GET", &job_url(job), None);
    // The search and the fix did not wait for the videos: the second is not rendered yet.
    let behind = status(&second);
    assert!(behind["state"] == "queued" || behind["state"] == "running", "after {interactive_s:.1} s: {behind}");
    let mut seen = BTreeSet::new();
    let done = |job: &Value, seen: &mut BTreeSet<String>| loop {
        let st = status(job);
        seen.insert(st["state"].as_str().unwrap().to_string());
        match st["state"].as_str().unwrap() {
            "done" => break st,
            "failed" => panic!("{st}"),
            _ => std::thread::sleep(std::time::Duration::from_millis(100)),
        }
    };
    let a = done(&first, &mut seen);
    let b = done(&second, &mut seen);
    assert!(seen.contains("running"), "the page is told the video renders: {seen:?}");
    for job in [&a, &b] {
        let (code, mp4) = request("GET", &format!("{u}{}", job["file"].as_str().unwrap()), None);
        assert_eq!(code, 200);
        assert_eq!(&mp4[4..8], b"ftyp", "an MP4 file");
    }
    // A job is the session's own: another session cannot see it.
    let (_, other) = new_session(u);
    fails(
        "GET",
        &format!("{u}/api/sessions/{other}/exports/{}", first["job"].as_str().unwrap()),
        None,
        404,
        "no export",
    );
    // The log records both exports.
    let log = choreo::session::log::read_log(&tmp.path().join("logs").join(format!("{id}.jsonl"))).unwrap();
    let exports = log.lines.iter().filter(|l| matches!(l.event, choreo::session::log::Event::Export { .. })).count();
    assert_eq!(exports, 2, "both exports are in the log");
}

/// `--music DIR`: the page chooses among the folder's songs, and a song uploaded from the page
/// is decoded before it is accepted: a file that is not audio is refused with its name, one too
/// large is refused, a real one becomes a song a session dances to, is kept in the log folder
/// and offered again after a restart, where its session resumes.
#[test]
fn songs_from_a_folder_and_from_uploads() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("songs");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(common::vibe_ace(), dir.join("a-vibe-ace.ogg")).unwrap();
    std::fs::write(dir.join("notes.txt"), "not a song").unwrap();
    let logs = tmp.path().join("logs");
    let start =
        || Server::start_with(&sample_db_file(), &dir, &logs, &tmp.path().join("cache"), &["--upload-limit-mb", "3"]);
    let s = start();
    let u = &s.url;
    let list = ok_json("GET", &format!("{u}/api/songs"), None);
    let songs = list["songs"].as_array().unwrap();
    assert_eq!(songs.len(), 1, "only the audio file: {list}");
    assert_eq!(songs[0]["name"], "a-vibe-ace.ogg");
    assert_eq!(list["upload_limit"], 3_000_000);

    // Not audio, by name and by content; too large.
    fails("POST", &format!("{u}/api/songs?name=notes.txt"), Some("hello"), 422, "notes.txt: not an audio file name");
    fails("POST", &format!("{u}/api/songs?name=fake.mp3"), Some("hello, not a song"), 422, "fake.mp3: not audio");
    let big = "x".repeat(3_000_001);
    fails("POST", &format!("{u}/api/songs?name=big.ogg"), Some(&big), 413, "larger than this server accepts");
    fails("POST", &format!("{u}/api/sessions"), Some(r#"{"song": "nope"}"#), 404, "no song");
    // WAV headers no decoder should trust: a rate of 0 (a division by zero in the resampler
    // once: a 500), 1 Hz and 4 GHz (gigabytes to resample): refused by their rate, at once.
    fn files(dir: &std::path::Path) -> usize {
        std::fs::read_dir(dir)
            .map_or(0, |d| d.filter_map(|e| e.ok()).map(|e| if e.path().is_dir() { files(&e.path()) } else { 1 }).sum())
    }
    let cached = || files(&tmp.path().join("cache"));
    let cached_before = cached();
    for rate in [0u32, 1, u32::MAX] {
        let bytes = wav(rate, 20_000);
        let (code, body) = post_bytes(&format!("{u}/api/songs?name=odd.wav"), &bytes);
        let text = String::from_utf8_lossy(&body);
        assert_eq!(code, 422, "rate {rate}: {text}");
        assert!(text.contains("sample rate") && text.contains("odd.wav"), "rate {rate}: {text}");
    }
    // Silence decodes but has no beat: refused as such, and nothing of it is cached or kept.
    let (code, body) = post_bytes(&format!("{u}/api/songs?name=quiet.wav"), &wav(8000, 80_000));
    let text = String::from_utf8_lossy(&body).into_owned();
    assert!(code == 422 && text.contains("quiet.wav: no bars"), "{code} {text}");
    assert_eq!(cached(), cached_before, "a refused upload leaves no analysis behind");
    let stored = std::fs::read_dir(logs.join("songs")).map_or(0, |d| d.count());
    assert_eq!(stored, 0, "nothing of a refused upload is stored, not even a temporary");
    assert_eq!(ok_json("GET", &format!("{u}/api/songs"), None)["songs"].as_array().unwrap().len(), 1);

    // A real upload (the other sample track).
    let bytes = std::fs::read(common::caribbean()).unwrap();
    let resp = common::server::agent().post(&format!("{u}/api/songs?name=My%20Song.ogg")).send(&bytes[..]).unwrap();
    assert_eq!(resp.status().as_u16(), 201);
    let up: Value = serde_json::from_slice(&resp.into_body().read_to_vec().unwrap()).unwrap();
    assert_eq!(up["name"], "My_Song.ogg", "the name as stored");
    // The same file again, under another (long) name: the song the server has, 200.
    let long = format!("{}.ogg", "B".repeat(120));
    let (code, again) = post_bytes(&format!("{u}/api/songs?name={long}"), &bytes);
    assert_eq!(code, 200, "{}", String::from_utf8_lossy(&again));
    assert_eq!(serde_json::from_slice::<Value>(&again).unwrap()["id"], up["id"]);
    assert_eq!(up["uploaded"], true);
    let song = up["id"].as_str().unwrap().to_string();
    let st = ok_json("POST", &format!("{u}/api/sessions"), Some(json!({ "song": song })));
    assert_eq!(st["song"], song.as_str());
    let id = st["session"].as_str().unwrap().to_string();
    let first = ok_json("POST", &format!("{u}/api/sessions"), None);
    assert_ne!(first["song"], song.as_str(), "the first song by default");
    assert_ne!(first["bars"].as_array().unwrap().len(), st["bars"].as_array().unwrap().len());
    let (code, music) = request("GET", &format!("{u}/api/sessions/{id}/music"), None);
    assert_eq!((code, music.len()), (200, bytes.len()), "the session plays its own song");
    let r = ok_json("POST", &format!("{u}/api/sessions/{id}/open"), Some(json!({ "bar": 2 })));
    ok_json("POST", &format!("{u}/api/sessions/{id}/fix"), Some(json!({ "bar": 2, "segment": candidates(&r)[1] })));
    let before = ok_json("GET", &format!("{u}/api/sessions/{id}"), None);
    // A corrected beat grid: double the tempo, the downbeat a beat later. Twice the bars, a
    // grid view that says so, and a resume on it; a grid no song can have is refused.
    let g = json!({ "song": song, "grid": { "tempo_factor": 2.0, "downbeat_shift": 1 } });
    let doubled = ok_json("POST", &format!("{u}/api/sessions"), Some(g));
    let (n1, n2) = (st["bars"].as_array().unwrap().len(), doubled["bars"].as_array().unwrap().len());
    assert!(n2.abs_diff(2 * n1) <= 2, "double tempo: {n1} bars became {n2}");
    let grid_id = doubled["session"].as_str().unwrap().to_string();
    let view = ok_json("GET", &format!("{u}/api/sessions/{grid_id}/grid"), None);
    assert_eq!(view["correction"]["tempo_factor"], 2.0);
    assert_eq!(view["corrected"]["bars_s"].as_array().unwrap().len(), n2);
    let ratio = view["corrected"]["tempo_bpm"].as_f64().unwrap() / view["detected"]["tempo_bpm"].as_f64().unwrap();
    assert!((ratio - 2.0).abs() < 0.05, "{ratio}");
    assert!(view["proposal"]["tempo_factor"].is_number(), "{view}");
    assert!(!view["waveform_max"].as_array().unwrap().is_empty());
    fails(
        "POST",
        &format!("{u}/api/sessions"),
        Some(&json!({ "song": song, "grid": { "tempo_factor": 3.0 } }).to_string()),
        422,
        "tempo_factor",
    );
    let most_negative = json!({ "song": song, "grid": { "downbeat_shift": i64::MIN } }).to_string();
    fails("POST", &format!("{u}/api/sessions"), Some(&most_negative), 422, "downbeat_shift");
    // A query that does not parse is answered in JSON like every other error.
    fails("GET", &format!("{u}/api/sessions/{grid_id}/previews?bar=abc"), None, 400, "bar");
    drop(s);

    // After a restart the upload is offered again and its session resumes as it was.
    let s = start();
    let u = &s.url;
    let list = ok_json("GET", &format!("{u}/api/songs"), None);
    assert!(list["songs"].as_array().unwrap().iter().any(|x| x["id"] == song.as_str()), "{list}");
    let back = ok_json("POST", &format!("{u}/api/sessions/{id}/resume"), None);
    assert_eq!(back["song"], song.as_str());
    assert_eq!(segments(&back), segments(&before));
    let back = ok_json("POST", &format!("{u}/api/sessions/{grid_id}/resume"), None);
    assert_eq!(back["bars"].as_array().unwrap().len(), n2, "resumed on its corrected grid");
    assert_eq!(back["grid"]["downbeat_shift"], 1);
}

/// A mono 16-bit PCM WAV of `samples` zeros whose header says `rate` Hz.
fn wav(rate: u32, samples: u32) -> Vec<u8> {
    let data = samples * 2;
    let mut v = Vec::new();
    v.extend_from_slice(b"RIFF");
    v.extend_from_slice(&(36 + data).to_le_bytes());
    v.extend_from_slice(b"WAVEfmt ");
    v.extend_from_slice(&16u32.to_le_bytes());
    v.extend_from_slice(&1u16.to_le_bytes());
    v.extend_from_slice(&1u16.to_le_bytes());
    v.extend_from_slice(&rate.to_le_bytes());
    v.extend_from_slice(&rate.wrapping_mul(2).to_le_bytes());
    v.extend_from_slice(&2u16.to_le_bytes());
    v.extend_from_slice(&16u16.to_le_bytes());
    v.extend_from_slice(b"data");
    v.extend_from_slice(&data.to_le_bytes());
    v.resize(v.len() + data as usize, 0);
    v
}

/// POSTs raw bytes; the status and the body.
fn post_bytes(url: &str, bytes: &[u8]) -> (u16, Vec<u8>) {
    let resp = common::server::agent().post(url).send(bytes).unwrap();
    let code = resp.status().as_u16();
    (code, resp.into_body().read_to_vec().unwrap())
}

/// A server with `role = "couple"`: the page's dance and every preview carry both partners
/// (on the same frames), and both export as BVH with the same frame count; a single dancer's
/// session has no follower to export.
#[test]
fn a_couple_server_sends_and_exports_both_partners() {
    let tmp = tempfile::tempdir().unwrap();
    let s = Server::on_sample(tmp.path(), Some("[synthesis]\nrole = \"couple\"\n"), &[]);
    let u = &s.url;
    let (_, id) = new_session(u);
    let api = |p: &str| format!("{u}/api/sessions/{id}/{p}");
    let (code, bin) = request("GET", &api("dance"), None);
    assert_eq!(code, 200);
    let dancers = choreo::render::poses::decode(&bin).unwrap();
    assert_eq!(dancers.len(), 2, "leader and follower");
    assert_eq!(dancers[0].frames, dancers[1].frames);
    assert_ne!(dancers[0].color, dancers[1].color, "each partner in its colour");
    let r = ok_json("POST", &api("open"), Some(json!({"bar": 3})));
    assert_eq!(r["dancers_per_candidate"], 2);
    let (_, bin) = request("GET", &api("previews?bar=3"), None);
    assert_eq!(choreo::render::poses::decode(&bin).unwrap().len(), 12, "both partners of 6 candidates");
    let frames = |text: &[u8]| -> usize {
        let t = String::from_utf8_lossy(text);
        let line = t.lines().find(|l| l.starts_with("Frames:")).unwrap_or_else(|| panic!("no Frames: line"));
        line.trim_start_matches("Frames:").trim().parse().unwrap()
    };
    let (c1, lead) = request("GET", &api("export.bvh"), None);
    let (c2, follow) = request("GET", &api("export.follow.bvh"), None);
    assert_eq!((c1, c2), (200, 200));
    assert!(frames(&lead) > 1000 && frames(&lead) == frames(&follow), "the same frames");
    assert_ne!(lead, follow);
    // A couple is not mirrored: refused with the reason, the session as it was.
    fails("POST", &api("mirror"), Some(r#"{"bar": 3}"#), 409, "couple dance cannot be mirrored");
    let after = ok_json("GET", &format!("{u}/api/sessions/{id}"), None);
    assert!(after["bars"].as_array().unwrap().iter().all(|b| b["mirrored"] == false && b["fixed"] == false));
    drop(s);

    // One dancer: no follower.
    let s = Server::start(&sample_db_file(), &common::vibe_ace(), &tmp.path().join("logs1"), &tmp.path().join("cache"));
    let (_, id) = new_session(&s.url);
    fails("GET", &format!("{}/api/sessions/{id}/export.follow.bvh", s.url), None, 404, "one dancer");
}
