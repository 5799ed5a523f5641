//! `choreo check`: passes against its own output, fails with a readable table (exit code 1,
//! naming the measure) when the current folder was made with a setting that lowers quality.

mod common;

use std::path::Path;
use std::process::Command;

fn write_config(dir: &Path, name: &str, extra: &str) -> std::path::PathBuf {
    let text = common::experiment_toml(
        &dir.join("cache"),
        name,
        "seeds = [0, 1]\nparts = [3]\nrounds = 3\nrender = \"none\"",
        &format!("[synthesis]\nrandom_baseline = 10\n{extra}"),
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn choreo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_choreo")).args(args).output().expect("the binary runs")
}

#[test]
fn check_passes_against_itself_and_fails_against_a_better_baseline() {
    let tmp = tempfile::tempdir().unwrap();
    let good = write_config(tmp.path(), "good", "");
    // Weighting music fit heavily in the synthesis cost trades away connectivity: the mean
    // junction S_seg falls by far more than its tolerance (0.05).
    let worse = write_config(tmp.path(), "worse", "rel_weight = 5.0");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    // Through the binary: `choreo run CONFIG` once failed because its positional shared clap's
    // id `config` with the global `--config` option.
    for (cfg, out) in [(&good, &a), (&worse, &b)] {
        let o = choreo(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--threads", "2"]);
        assert!(o.status.success(), "choreo run failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let same = choreo(&["check", a.to_str().unwrap(), "--baseline", a.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&same.stdout);
    assert_eq!(same.status.code(), Some(0), "{text}");
    assert!(text.contains("PASS"), "{text}");

    let dropped = choreo(&["check", b.to_str().unwrap(), "--baseline", a.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&dropped.stdout);
    assert_eq!(dropped.status.code(), Some(1), "{text}");
    let line =
        text.lines().find(|l| l.starts_with("mean_s_seg")).unwrap_or_else(|| panic!("no mean_s_seg line in\n{text}"));
    assert!(line.contains("DROP"), "{text}");
    assert!(text.contains("FAIL: quality dropped in mean_s_seg"), "{text}");

    // A folder without results is an error that names it.
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = choreo(&["check", empty.to_str().unwrap(), "--baseline", a.to_str().unwrap()]);
    // Regression: this exited 1, the code of a regression; an error has its own (2).
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("empty"), "{}", String::from_utf8_lossy(&o.stderr));
}
