//! The authoring page in a real browser: headless Chromium (Debian's `chromium`, driven through
//! `chromedriver` over the W3C WebDriver protocol) opens `choreo serve` on a folder of the
//! bundled songs, and a person authors a dance by keyboard only: chooses a song, opens a bar,
//! likes, rejects and shortlists candidates over rounds, fixes one, repeats a phrase, undoes and
//! redoes, makes a video; after every step the dancer's bounding box on screen lies inside the
//! view. The page holds one WebGL context (one canvas for the dance and all six previews), is
//! drawn at 1280x720 and 800x900, exports a BVH that `choreo metrics` reads, its log replays in
//! `choreo run` to the same rounds (and `choreo report --sessions` shows it), and a session
//! resumed on a restarted server is the one that was left.
//!
//! `.ci/run` installs Chromium and ChromeDriver; where they are missing this test says it is
//! skipped, unless `CHOREO_REQUIRE_BROWSER` is set (CI sets it), where it fails. With
//! `CHOREO_SCREENSHOT_DIR` set, the page's screenshots are written there (the README's).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::server::{Server, request, sample_db_file};
use serde_json::{Value, json};

const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

struct Driver {
    child: Child,
    base: String,
    session: String,
    agent: ureq::Agent,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.agent.delete(&format!("{}/session/{}", self.base, self.session)).call();
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

impl Driver {
    fn start(chromium: &Path, chromedriver: &Path, profile: &Path) -> Driver {
        let port = free_port();
        let child = Command::new(chromedriver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver");
        let base = format!("http://127.0.0.1:{port}");
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(120)))
            .build()
            .into();
        let t0 = Instant::now();
        loop {
            if let Ok(r) = agent.get(&format!("{base}/status")).call() {
                if r.status() == 200 {
                    break;
                }
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "chromedriver did not start");
            std::thread::sleep(Duration::from_millis(100));
        }
        let args = [
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--window-size=1400,1000",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--autoplay-policy=no-user-gesture-required",
        ];
        let mut args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        args.push(format!("--user-data-dir={}", profile.display()));
        let caps = json!({"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {"binary": chromium, "args": args}}}});
        let mut d = Driver { child, base, session: String::new(), agent };
        let v = d.call("POST", "/session", Some(caps));
        d.session = v["sessionId"].as_str().unwrap_or_else(|| panic!("no session: {v}")).to_string();
        d
    }

    fn call(&self, method: &str, path: &str, body: Option<Value>) -> Value {
        let url = format!("{}{path}", self.base);
        let r = match method {
            "GET" => self.agent.get(&url).call(),
            "POST" => self.agent.post(&url).send_json(body.unwrap_or(json!({}))),
            _ => unreachable!(),
        }
        .unwrap_or_else(|e| panic!("webdriver {method} {path}: {e}"));
        let status = r.status();
        let v: Value = r.into_body().with_config().limit(64 << 20).read_json().expect("webdriver JSON");
        assert!(status == 200, "webdriver {method} {path}: {status} {v}");
        v["value"].clone()
    }

    fn s(&self, p: &str) -> String {
        format!("/session/{}{p}", self.session)
    }

    fn goto(&self, url: &str) {
        self.call("POST", &self.s("/url"), Some(json!({ "url": url })));
    }

    fn exec(&self, script: &str) -> Value {
        self.call("POST", &self.s("/execute/sync"), Some(json!({"script": script, "args": []})))
    }

    fn find(&self, css: &str) -> String {
        let v = self.call("POST", &self.s("/element"), Some(json!({"using": "css selector", "value": css})));
        v[ELEMENT].as_str().unwrap_or_else(|| panic!("no element {css}: {v}")).to_string()
    }

    /// Waits until the script returns true (the page's requests done).
    fn wait(&self, what: &str, script: &str) {
        let t0 = Instant::now();
        loop {
            if self.exec(script) == json!(true) {
                return;
            }
            let errors = self.exec("return window.choreo ? window.choreo.errors : []");
            assert!(
                errors.as_array().is_none_or(|e| e.is_empty()),
                "the page reported errors while waiting for {what}: {errors}"
            );
            assert!(t0.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Presses keys as a person would (W3C key actions on the focused element): each entry is
    /// a key, with Shift held where it starts with `+` (`"+3"`: Shift and 3).
    fn keys(&self, keys: &[&str]) {
        let mut actions = Vec::new();
        for k in keys {
            let (shift, k) = match k.strip_prefix('+') {
                Some(rest) if !rest.is_empty() => (true, rest),
                _ => (false, *k),
            };
            let k = match k {
                "Right" => "\u{E014}",
                "Left" => "\u{E012}",
                "Enter" => "\u{E007}",
                "Escape" => "\u{E00C}",
                "Home" => "\u{E011}",
                "Tab" => "\u{E004}",
                other => other,
            };
            if shift {
                actions.push(json!({"type": "keyDown", "value": "\u{E008}"}));
            }
            actions.push(json!({"type": "keyDown", "value": k}));
            actions.push(json!({"type": "keyUp", "value": k}));
            if shift {
                actions.push(json!({"type": "keyUp", "value": "\u{E008}"}));
            }
        }
        self.call(
            "POST",
            &self.s("/actions"),
            Some(json!({"actions": [{"type": "key", "id": "keyboard", "actions": actions}]})),
        );
    }

    /// Keys sent to one element (focusing it first, as Tab would).
    fn keys_to(&self, css: &str, text: &str) {
        let e = self.find(css);
        self.call("POST", &self.s(&format!("/element/{e}/value")), Some(json!({ "text": text })));
    }

    /// Sizes the window so that the page's viewport is `w` x `h` CSS pixels.
    fn viewport(&self, w: i64, h: i64) {
        for _ in 0..4 {
            let inner = self.exec("return [innerWidth, innerHeight]");
            let (iw, ih) = (inner[0].as_i64().unwrap(), inner[1].as_i64().unwrap());
            if (iw, ih) == (w, h) {
                return;
            }
            let r = self.call("GET", &self.s("/window/rect"), None);
            let (ow, oh) = (r["width"].as_i64().unwrap(), r["height"].as_i64().unwrap());
            self.call("POST", &self.s("/window/rect"), Some(json!({"width": ow + w - iw, "height": oh + h - ih})));
            std::thread::sleep(Duration::from_millis(200));
        }
        panic!("the viewport cannot be made {w}x{h}: {}", self.exec("return [innerWidth, innerHeight]"));
    }

    fn element_png(&self, css: &str) -> Vec<u8> {
        let e = self.find(css);
        decode_base64(self.call("GET", &self.s(&format!("/element/{e}/screenshot")), None).as_str().unwrap())
    }

    fn page_png(&self) -> Vec<u8> {
        decode_base64(self.call("GET", &self.s("/screenshot"), None).as_str().unwrap())
    }
}

fn decode_base64(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let bytes: Vec<u8> = s.bytes().filter(|c| !c.is_ascii_whitespace() && *c != b'=').collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let v: Vec<u32> = chunk.iter().map(|&c| val(c) as u32).collect();
        let n = v.iter().enumerate().fold(0u32, |acc, (i, x)| acc | (x << (18 - 6 * i)));
        for k in 0..chunk.len() - 1 {
            out.push((n >> (16 - 8 * k)) as u8);
        }
    }
    out
}

/// RGB pixels of a PNG.
fn pixels(png_bytes: &[u8]) -> (usize, usize, Vec<[u8; 3]>) {
    let dec = png::Decoder::new(std::io::Cursor::new(png_bytes));
    let mut r = dec.read_info().expect("png");
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).expect("frame");
    let ch = info.color_type.samples();
    let px = buf[..info.buffer_size()].chunks(ch).map(|p| [p[0], p[1], p[2]]).collect();
    (info.width as usize, info.height as usize, px)
}

/// Share of pixels far from the image's most common colour (the background).
fn drawn_share(px: &[[u8; 3]]) -> f64 {
    let mut counts = std::collections::HashMap::new();
    for p in px {
        *counts.entry([p[0] / 8, p[1] / 8, p[2] / 8]).or_insert(0usize) += 1;
    }
    let bg = counts.iter().max_by_key(|(_, n)| **n).map(|(c, _)| [c[0] * 8 + 4, c[1] * 8 + 4, c[2] * 8 + 4]).unwrap();
    let far = px.iter().filter(|p| (0..3).map(|i| (p[i] as i32 - bg[i] as i32).abs()).sum::<i32>() > 60).count();
    far as f64 / px.len() as f64
}

fn changed_share(a: &[[u8; 3]], b: &[[u8; 3]]) -> f64 {
    a.iter().zip(b).filter(|(x, y)| (0..3).map(|i| (x[i] as i32 - y[i] as i32).abs()).sum::<i32>() > 30).count() as f64
        / a.len() as f64
}

fn find_browser() -> Option<(PathBuf, PathBuf)> {
    let chromium = ["/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists())?;
    let driver =
        ["/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver"].iter().map(PathBuf::from).find(|p| p.exists())?;
    Some((chromium, driver))
}

fn save_screenshot(name: &str, png: &[u8]) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(name), png).unwrap();
    if let Some(d) = std::env::var_os("CHOREO_SCREENSHOT_DIR") {
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(Path::new(&d).join(name), png).unwrap();
    }
}

fn choreo(cache: &Path, args: &[&str]) -> String {
    let out =
        Command::new(env!("CARGO_BIN_EXE_choreo")).arg("--cache-dir").arg(cache).args(args).output().expect("choreo");
    assert!(
        out.status.success(),
        "choreo {args:?}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

const IDLE: &str =
    "return !!(window.choreo && window.choreo.state && window.choreo.busy === 0 && window.choreo.version >= 0)";

/// A script true once the page is idle, shows the dance its state names, and `cond` holds.
fn settled(cond: &str) -> String {
    format!("return window.choreo.busy === 0 && window.choreo.version === window.choreo.state.version && {cond}")
}

/// A script true once the page is idle and candidate `i`'s cell has `class`.
fn cell_is(i: usize, class: &str) -> String {
    format!(
        "return window.choreo.busy === 0 && document.querySelector(\"#grid .cell[data-index='{i}']\").classList.contains('{class}')"
    )
}

fn bar_segments(d: &Driver) -> Vec<u64> {
    d.exec("return Array.from(document.querySelectorAll('#timeline .bar')).map(b => +b.dataset.segment)")
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect()
}

#[test]
fn a_person_authors_a_dance_in_headless_chromium() {
    let Some((chromium, chromedriver)) = find_browser() else {
        assert!(
            std::env::var_os("CHOREO_REQUIRE_BROWSER").is_none(),
            "CHOREO_REQUIRE_BROWSER is set but Chromium or ChromeDriver is missing (apt-get install chromium chromium-driver)"
        );
        eprintln!("skipped: Chromium and ChromeDriver are not installed (apt-get install chromium chromium-driver)");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    // A folder of songs (Vibe Ace first by name), and small videos for the export.
    let songs = tmp.path().join("songs");
    std::fs::create_dir_all(&songs).unwrap();
    std::fs::copy(common::vibe_ace(), songs.join("1-vibe-ace.ogg")).unwrap();
    std::fs::copy(common::caribbean(), songs.join("2-caribbean.ogg")).unwrap();
    let config = tmp.path().join("small.toml");
    std::fs::write(&config, "[render]\nwidth = 96\nheight = 64\nfps = 12.0\nantialias = \"none\"\n").unwrap();
    let logs = tmp.path().join("logs");
    let start_server =
        || Server::start_with(&sample_db_file(), &songs, &logs, &cache, &["--config", config.to_str().unwrap()]);
    let server = start_server();
    let d = Driver::start(&chromium, &chromedriver, &tmp.path().join("profile"));
    d.goto(&format!("{}/", server.url));
    d.viewport(1280, 720);
    d.wait("the first dance", IDLE);
    // One WebGL context: one canvas draws the dance and every preview (a canvas holding a WebGL
    // context has no 2D one; the beat grid's waveform is the only other canvas, a 2D one).
    const WEBGL_CANVASES: &str =
        "return Array.from(document.querySelectorAll('canvas')).filter(c => c.getContext('2d') === null).length";
    assert_eq!(d.exec(WEBGL_CANVASES), json!(1), "one WebGL context on the page");
    let in_view = |what: &str| {
        // The frame loop frames the dancer on the frame after a step.
        std::thread::sleep(Duration::from_millis(250));
        let b = d.exec("return window.choreo.danceBox()");
        let f = |k: &str| b[k].as_f64().unwrap_or(f64::NAN);
        assert!(
            f("x0") >= 0.0 && f("y0") >= 0.0 && f("x1") <= f("width") && f("y1") <= f("height") && f("x1") > f("x0"),
            "after {what}, the dancer's box on screen {b} lies outside the view"
        );
    };
    in_view("the first dance");
    let dance = pixels(&d.element_png("#dance"));
    assert!(drawn_share(&dance.2) > 0.01, "the dance view draws a dancer");

    // Choose a song by keyboard: a new session on it; then back to the first.
    let song_of = || d.exec("return window.choreo.state.song");
    let first_song = song_of();
    let first_session = d.exec("return window.choreo.session");
    d.keys_to("#song-select", "\u{E015}");
    d.wait("the second song", &settled("window.choreo.state.song !== window.choreo.songs[0].id"));
    assert_ne!(d.exec("return window.choreo.session"), first_session, "a new song starts a new session");
    in_view("choosing a song");
    // Correct its beat grid by keyboard (G, then the panel's buttons): double the tempo, apply.
    let bars_detected = d.exec("return window.choreo.state.bars.length").as_u64().unwrap();
    let tempo_detected = d.exec("return window.choreo.state.tempo_bpm").as_f64().unwrap();
    // Tab away from the song list, then G.
    d.keys(&["Tab", "g"]);
    d.wait(
        "the beat grid",
        "return window.choreo.busy === 0 && !!window.choreo.grid && !document.getElementById('grid-panel').hidden",
    );
    d.keys_to("#grid-double", "\u{E007}");
    assert_eq!(d.exec("return window.choreo.pending.tempo_factor === 2"), json!(true));
    save_screenshot("beat-grid.png", &d.page_png());
    d.keys_to("#grid-apply", "\u{E007}");
    d.wait("the corrected grid's session", &settled("window.choreo.state.grid.tempo_factor === 2"));
    let bars_doubled = d.exec("return window.choreo.state.bars.length").as_u64().unwrap();
    let tempo_doubled = d.exec("return window.choreo.state.tempo_bpm").as_f64().unwrap();
    assert!(
        bars_doubled.abs_diff(2 * bars_detected) <= 2 && (tempo_doubled / tempo_detected - 2.0).abs() < 0.05,
        "double tempo: {bars_detected} bars at {tempo_detected:.1} BPM became {bars_doubled} at {tempo_doubled:.1}"
    );
    in_view("correcting the grid");
    d.keys_to("#song-select", "\u{E013}");
    d.wait("the first song again", &settled("window.choreo.state.song === window.choreo.songs[0].id"));
    assert_eq!(song_of(), first_song);
    let before = bar_segments(&d);
    assert!(before.len() > 20, "the timeline shows the song's bars: {}", before.len());
    assert_eq!(d.exec("return document.querySelectorAll('#timeline .bar.fixed').length"), json!(0));
    assert_eq!(
        d.exec("return document.querySelectorAll('#timeline .bar[aria-label] .num').length"),
        json!(before.len()),
        "every bar is labelled and numbered"
    );

    // To bar 5 (index 4) by arrows, Enter: its 6 candidates, previewed in the one canvas.
    d.keys_to("#timeline .bar[data-bar='0']", "\u{E014}\u{E014}\u{E014}\u{E014}\u{E007}");
    d.wait(
        "bar 4's candidates",
        "return !!(window.choreo.round && window.choreo.round.bar === 4 && window.choreo.busy === 0)",
    );
    in_view("opening a bar");
    let segs = |d: &Driver| -> Vec<u64> {
        d.exec("return window.choreo.round.candidates.map(c => c.segment)")
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect()
    };
    let round0 = segs(&d);
    assert_eq!(round0.len(), 6);
    assert_eq!(
        d.exec("return Array.from(document.querySelectorAll('#grid .cell')).filter(c => !c.hidden).length"),
        json!(6)
    );
    assert_eq!(d.exec(WEBGL_CANVASES), json!(1), "still one WebGL context with six previews");
    assert_eq!(d.exec("return document.querySelectorAll('#grid canvas').length"), json!(0));
    std::thread::sleep(Duration::from_millis(500));
    // Screenshots of each preview 0.3 s apart (under half a bar: no aliasing by the loop),
    // until one differs from the first, at most 4 after it: a dancer may hold a pose for a
    // moment, not for 1.2 s.
    for i in 0..6 {
        let css = format!("#grid .cell[data-index='{i}'] .preview");
        let (w, h, a) = &pixels(&d.element_png(&css));
        assert!(*w > 50 && *h > 50, "preview {i} is {w}x{h}");
        let drawn = drawn_share(a);
        assert!(drawn > 0.01, "preview {i} is blank ({:.4} of its pixels drawn)", drawn);
        let mut moved = Vec::new();
        while moved.len() < 4 && moved.last().is_none_or(|&m| m <= 0.001) {
            std::thread::sleep(Duration::from_millis(300));
            moved.push(changed_share(a, &pixels(&d.element_png(&css)).2));
        }
        assert!(
            moved.last().is_some_and(|&m| m > 0.001),
            "preview {i}'s pose did not change over {} screenshots 0.3 s apart (changed shares {moved:.5?})",
            moved.len() + 1
        );
    }
    // The frame rate with the six previews playing (software GL here; the README's number).
    std::thread::sleep(Duration::from_millis(2500));
    let fps = d.exec("return window.choreo.fps").as_f64().unwrap();
    eprintln!("page frame rate at 1280x720 with 6 previews: {fps:.1} fps");
    save_screenshot("candidates.png", &d.page_png());

    // 1: like the first; S: keep it on the shortlist; M (twice at once: one round): round 2.
    d.keys(&["1"]);
    d.wait("the like", "return window.choreo.busy === 0 && document.querySelector(\"#grid .cell[data-index='0']\").classList.contains('like')");
    d.keys(&["s"]);
    d.wait(
        "the shortlist",
        &format!(
            "return window.choreo.busy === 0 && JSON.stringify(window.choreo.state.bars[4].shortlist) === '[{}]'",
            round0[0]
        ),
    );
    d.exec("document.getElementById('more').click(); document.getElementById('more').click(); return true");
    d.wait("round 2", "return !!(window.choreo.round && window.choreo.round.round === 1 && window.choreo.busy === 0)");
    let round1 = segs(&d);
    assert!(round1.iter().all(|c| !round0.contains(c)), "more shows new candidates: {round0:?} then {round1:?}");
    assert_eq!(
        d.exec(&format!("return !!document.querySelector('#shortlist .chip[data-segment=\"{}\"]')", round0[0])),
        json!(true),
        "the shortlist stays across rounds"
    );
    assert!(
        d.exec("return document.querySelector(\"#timeline .bar[data-bar='4']\").classList.contains('kept')")
            == json!(true),
        "the timeline marks a bar with a shortlist"
    );
    // Shift+3: reject the third; then like and fix (F) one whose segment differs from bar 4's.
    d.keys(&["+3"]);
    d.wait("the rejection", &cell_is(2, "reject"));
    let k = (0..6).find(|&k| k != 2 && round1[k] != before[4]).unwrap();
    d.keys(&[&(k + 1).to_string()]);
    d.wait("the like in round 2", &cell_is(k, "like"));
    d.keys(&["f"]);
    d.wait("the fix", "return window.choreo.busy === 0 && document.querySelector(\"#timeline .bar[data-bar='4']\").classList.contains('fixed')");
    d.wait("the new dance", "return window.choreo.busy === 0 && window.choreo.version === window.choreo.state.version && window.choreo.version > 0");
    let after = bar_segments(&d);
    assert_eq!(after[4], round1[k]);
    assert_eq!(d.exec("return document.querySelectorAll('#timeline .bar.fixed').length"), json!(1));
    assert!(
        after.iter().enumerate().any(|(b, s)| b != 4 && *s != before[b]),
        "the other bars change around the fixed one"
    );
    in_view("a fix");

    // Repeat a phrase: bars 5-6 (Shift+Right), C, to bar 13, V: bars 13-14 dance them again.
    d.keys_to("#timeline .bar[data-bar='4']", "\u{E011}");
    d.keys(&["Right", "Right", "Right", "Right", "+Right", "c"]);
    d.keys(&["Right"; 8]);
    assert_eq!(d.exec("return window.choreo.selected"), json!(12));
    d.keys(&["v"]);
    d.wait(
        "the repeat",
        &settled("document.querySelector(\"#timeline .bar[data-bar='13']\").classList.contains('fixed')"),
    );
    let repeated = bar_segments(&d);
    assert_eq!((repeated[12], repeated[13]), (repeated[4], repeated[5]), "the phrase is danced again");
    assert_eq!(repeated[4], round1[k]);
    in_view("a repeat");
    // Z: the whole repeat taken back at once; Shift+Z: again.
    d.keys(&["z"]);
    d.wait("the undo", &settled("document.querySelectorAll('#timeline .bar.fixed').length === 1"));
    in_view("an undo");
    d.keys(&["+z"]);
    d.wait("the redo", &settled("document.querySelectorAll('#timeline .bar.fixed').length === 3"));
    assert_eq!(bar_segments(&d), repeated);
    in_view("a redo");
    // R: the selected bar 13 (index 12) danced mirrored, the same segment; the dance changes.
    assert_eq!(d.exec("return window.choreo.selected"), json!(12));
    let version = d.exec("return window.choreo.version");
    d.keys(&["r"]);
    d.wait(
        "the mirror",
        &settled("document.querySelector(\"#timeline .bar[data-bar='12']\").classList.contains('mirrored')"),
    );
    assert_ne!(d.exec("return window.choreo.version"), version, "the dance is drawn again");
    assert_eq!(bar_segments(&d)[12], repeated[12], "a mirror keeps the bar's segment");
    assert_eq!(d.exec("return window.choreo.state.bars.filter(b => b.mirrored).map(b => b.bar)"), json!([12]));
    assert_eq!(d.exec("return document.getElementById('mirror').getAttribute('aria-pressed')"), json!("true"));
    let mirrored = bar_segments(&d);
    in_view("a mirror");
    save_screenshot("authoring.png", &d.page_png());

    // A second bar (Enter on the selected bar 13, index 12), judged otherwise (Shift+3 rejects
    // the third, 6 likes the last): the replay must tell the bars apart.
    d.keys(&["Enter"]);
    d.wait(
        "bar 12's candidates",
        "return !!(window.choreo.round && window.choreo.round.bar === 12 && window.choreo.busy === 0)",
    );
    let bar12 = segs(&d);
    d.keys(&["+3"]);
    d.wait("the rejection on bar 12", &cell_is(2, "reject"));
    d.keys(&["6"]);
    d.wait("the like on bar 12", &cell_is(5, "like"));

    // ?: the keys; Esc closes them.
    d.keys(&["?"]);
    assert_eq!(d.exec("return !document.getElementById('help').hidden"), json!(true));
    d.keys(&["Escape"]);
    assert_eq!(d.exec("return document.getElementById('help').hidden"), json!(true));

    // E: a video of the whole song, from the export queue.
    d.keys(&["e"]);
    let t0 = Instant::now();
    while d.exec("return window.choreo.exportJob ? window.choreo.exportJob.state : 'none'") != json!("done") {
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "the video is not done: {}",
            d.exec("return window.choreo.exportJob")
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    let file = d.exec("return location.origin + window.choreo.exportJob.file").as_str().unwrap().to_string();
    let (code, mp4) = request("GET", &file, None);
    assert_eq!(code, 200);
    assert_eq!(&mp4[4..8], b"ftyp", "an MP4 file");
    in_view("an export");

    // The page at 800x900: the dancer in view, the previews drawn.
    d.viewport(800, 900);
    std::thread::sleep(Duration::from_millis(500));
    in_view("a narrow window");
    save_screenshot("authoring-800x900.png", &d.page_png());
    d.viewport(1280, 720);

    // A reload of the page goes on with the same session: the fixed bars are still fixed.
    let session = d.exec("return window.choreo.session");
    d.goto(&format!("{}/", server.url));
    d.wait("the reloaded page", IDLE);
    assert_eq!(d.exec("return window.choreo.session"), session, "the reload keeps its session");
    assert_eq!(d.exec("return document.querySelectorAll('#timeline .bar.fixed').length"), json!(3));
    assert_eq!(bar_segments(&d), mirrored);
    let kept = d.exec("return window.choreo.state.bars.map(b => b.shortlist)");

    // Export the BVH: choreo metrics reads it.
    let href = |id: &str| d.exec(&format!("return document.getElementById('{id}').href")).as_str().unwrap().to_string();
    let (code, bvh) = request("GET", &href("export-bvh"), None);
    assert_eq!(code, 200);
    let bvh_path = tmp.path().join("dance.bvh");
    std::fs::write(&bvh_path, &bvh).unwrap();
    let start = d.exec("return window.choreo.state.bars[0].start_s").as_f64().unwrap();
    let m: Value = serde_json::from_str(&choreo(
        &cache,
        &[
            "metrics",
            bvh_path.to_str().unwrap(),
            "--music",
            common::vibe_ace().to_str().unwrap(),
            "--start",
            &start.to_string(),
            "--json",
        ],
    ))
    .unwrap();
    assert!(m["frames"].as_u64().unwrap() > 1000, "metrics reads the whole dance: {m}");
    assert!(
        m["beat_alignment"].is_object() || m.get("beat_align").is_some() || m.to_string().contains("music_to_motion"),
        "metrics measured it: {m}"
    );

    // The session log replays in choreo run to the same rounds.
    let (code, log) = request("GET", &href("export-log"), None);
    assert_eq!(code, 200);
    let log_path = tmp.path().join("session.jsonl");
    std::fs::write(&log_path, &log).unwrap();
    let logged = choreo::session::log::read_log(&log_path).unwrap().rounds();
    assert_eq!(
        logged.iter().map(|r| (r.bar.index(), r.round.round)).collect::<Vec<_>>(),
        vec![(4, 0), (4, 1), (12, 0)],
        "{logged:?}"
    );
    let config = tmp.path().join("replay.toml");
    std::fs::write(
        &config,
        format!(
            "[paths]\ncache_dir = \"{}\"\n\n[experiment]\nname = \"replay\"\nmotion = \"{}\"\nmusic = \
                [\"{}\"]\nparts = [4, 12]\nrounds = 2\nbaselines = []\nrender = \"none\"\nmeasures_random = \
                0\n\n[[users]]\nname = \"person\"\nkind = \"replay\"\nlog = \"{}\"\n",
            cache.display(),
            common::sample_motion().display(),
            common::vibe_ace().display(),
            log_path.display()
        ),
    )
    .unwrap();
    let out = tmp.path().join("replay");
    choreo(&cache, &["run", config.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let rounds = choreo::report::tables::read_parquet(&out.join("rounds.parquet")).unwrap();
    let col = |name: &str| -> Vec<Vec<usize>> {
        let c = rounds.column(name).unwrap().list().unwrap().clone();
        c.series_iter()
            .map(|s| s.map(|s| s.u32().unwrap().into_no_null_iter().map(|x| x as usize).collect()).unwrap_or_default())
            .collect()
    };
    let num = |name: &str| -> Vec<usize> {
        rounds.column(name).unwrap().u32().unwrap().into_no_null_iter().map(|x| x as usize).collect()
    };
    let (parts, round_no) = (num("part"), num("round"));
    let (cands, liked, rejected) = (col("candidates"), col("liked"), col("rejected"));
    assert_eq!(cands.len(), 4, "2 rounds on each of 2 bars");
    for l in &logged {
        let r = (0..cands.len())
            .find(|&i| parts[i] == l.bar.index() && round_no[i] == l.round.round)
            .unwrap_or_else(|| panic!("the replay has no round {} on bar {}", l.round.round, l.bar));
        assert_eq!(
            cands[r], l.round.candidates,
            "bar {} round {}: the replay shows what the person saw",
            l.bar, l.round.round
        );
        assert_eq!(
            liked[r], l.round.liked,
            "bar {} round {}: the replay likes what the person liked",
            l.bar, l.round.round
        );
        assert_eq!(
            rejected[r], l.round.rejected,
            "bar {} round {}: the replay rejects what the person rejected",
            l.bar, l.round.round
        );
    }
    assert_eq!(logged[0].round.liked, vec![round0[0] as usize]);
    assert_eq!(
        (logged[2].round.liked.clone(), logged[2].round.rejected.clone()),
        (vec![bar12[5] as usize], vec![bar12[2] as usize])
    );

    // And the report shows the real session beside the simulated run.
    let said = choreo(&cache, &["report", out.to_str().unwrap(), "--sessions", log_path.to_str().unwrap()]);
    assert!(said.contains("1 real sessions"), "{said}");
    let index = std::fs::read_to_string(out.join("index.md")).unwrap();
    assert!(index.contains("## Real sessions"), "{index}");
    assert!(out.join("figures/fig4_sessions.png").is_file());
    assert!(out.join("sessions.csv").is_file());

    // A session resumed on a restarted server (from its log) is the one that was left: its
    // song, its dance, its fixed and mirrored bars and its shortlists.
    let fixed = d.exec("return window.choreo.state.bars.map(b => [b.fixed, b.mirrored])");
    let song = d.exec("return window.choreo.state.song");
    drop(server);
    let server = start_server();
    d.goto(&format!("{}/?session={}", server.url, session.as_str().unwrap()));
    d.wait("the resumed session", IDLE);
    assert_eq!(d.exec("return window.choreo.session"), session);
    assert_eq!(d.exec("return window.choreo.state.song"), song);
    assert_eq!(bar_segments(&d), mirrored);
    assert_eq!(d.exec("return window.choreo.state.bars.map(b => [b.fixed, b.mirrored])"), fixed);
    assert_eq!(d.exec("return window.choreo.state.bars.map(b => b.shortlist)"), kept);
    in_view("a resume");
}
