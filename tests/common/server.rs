//! A `choreo serve` started by a test (the real binary, on a free loopback port), and a small
//! HTTP client for it.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use serde_json::Value;

/// The sample database, built once per test binary with the CLI (the file `serve` reads).
pub fn sample_db_file() -> PathBuf {
    static DB: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DB.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir").keep();
        let out = dir.join("sample.choreodb");
        let st = Command::new(env!("CARGO_BIN_EXE_choreo"))
            .args([
                "--cache-dir",
                dir.join("cache").to_str().unwrap(),
                "db",
                "build",
                "--motion",
                super::sample_motion().to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .expect("choreo db build");
        assert!(st.status.success(), "db build: {}", String::from_utf8_lossy(&st.stderr));
        out
    })
    .clone()
}

/// A running server; killed when dropped.
pub struct Server {
    pub child: Child,
    pub url: String,
    pub log_dir: PathBuf,
}

impl Server {
    /// A server on the sample database and Vibe Ace, its logs in `dir/logs` and its cache in
    /// `dir/cache`, with `config` (TOML, written to `dir/config.toml`) where given, and `extra`
    /// arguments.
    pub fn on_sample(dir: &Path, config: Option<&str>, extra: &[&str]) -> Server {
        let mut args: Vec<String> = Vec::new();
        if let Some(toml) = config {
            let path = dir.join("config.toml");
            std::fs::write(&path, toml).expect("the test's config");
            args.extend(["--config".to_string(), path.to_str().unwrap().to_string()]);
        }
        args.extend(extra.iter().map(|a| a.to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        Self::start_with(&sample_db_file(), &super::vibe_ace(), &dir.join("logs"), &dir.join("cache"), &args)
    }

    /// `choreo serve --port 0` on the database and music, logs under `log_dir`.
    pub fn start(db: &Path, music: &Path, log_dir: &Path, cache: &Path) -> Server {
        Self::start_with(db, music, log_dir, cache, &[])
    }

    pub fn start_with(db: &Path, music: &Path, log_dir: &Path, cache: &Path, extra: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_choreo"))
            .args([
                "--cache-dir",
                cache.to_str().unwrap(),
                "serve",
                "--db",
                db.to_str().unwrap(),
                "--music",
                music.to_str().unwrap(),
                "--port",
                "0",
                "--log-dir",
                log_dir.to_str().unwrap(),
            ])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("choreo serve");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).expect("the server's first line");
        let url = line
            .split_whitespace()
            .find(|w| w.starts_with("http://"))
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .trim_end_matches('/')
            .to_string();
        Server { child, url, log_dir: log_dir.to_path_buf() }
    }

    /// host:port
    pub fn addr(&self) -> String {
        self.url.trim_start_matches("http://").to_string()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder().http_status_as_error(false).build().into()
}

/// (status, body) of a request; `body` is sent as JSON text when given.
pub fn request(method: &str, url: &str, body: Option<&str>) -> (u16, Vec<u8>) {
    let a = agent();
    let resp = match (method, body) {
        ("GET", _) => a.get(url).call(),
        ("POST", Some(b)) => a.post(url).header("content-type", "application/json").send(b),
        ("POST", None) => a.post(url).send_empty(),
        _ => panic!("method {method}"),
    }
    .unwrap_or_else(|e| panic!("{method} {url}: {e}"));
    let status = resp.status().as_u16();
    let bytes = resp.into_body().with_config().limit(512 << 20).read_to_vec().expect("body");
    (status, bytes)
}

/// A request that must succeed with JSON.
pub fn ok_json(method: &str, url: &str, body: Option<Value>) -> Value {
    let text = body.map(|b| b.to_string());
    let (status, bytes) = request(method, url, text.as_deref());
    let v: Value = serde_json::from_slice(&bytes).unwrap_or_else(|e| {
        panic!("{method} {url}: not JSON ({e}): {}", String::from_utf8_lossy(&bytes[..bytes.len().min(300)]))
    });
    assert_eq!(status, 200, "{method} {url}: {v}");
    v
}

/// A raw HTTP/1.1 request line sent verbatim (no client normalises the path), the status and
/// body back.
pub fn raw(addr: &str, request_line: &str) -> (u16, String) {
    let mut s = std::net::TcpStream::connect(addr).expect("connect");
    write!(s, "{request_line}\r\nHost: {addr}\r\nConnection: close\r\n\r\n").unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    let status = out.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = out.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    (status, body)
}
