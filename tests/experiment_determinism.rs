//! The experiment harness's promises about its tables: the same config and seeds give the same
//! bytes whatever the thread count, and a sweep that is interrupted (runs lost) or split into
//! shards ends with the same tables as one uninterrupted run.

mod common;

use std::path::{Path, PathBuf};

use choreo::experiment::{ExperimentConfig, RunOptions, Shard, run_experiment};

const TABLES: [&str; 8] = [
    "runs.parquet",
    "runs.csv",
    "rounds.parquet",
    "rounds.csv",
    "junctions.parquet",
    "junctions.csv",
    "comparisons.parquet",
    "comparisons.csv",
];

/// A small sweep on the bundled data: 2 schedules x 2 rho x 1 user x 1 track x 2 seeds = 8
/// runs, and the baselines on the same seeds: random 2, music_fit 2, no_feedback 2 x 2 x 2 = 8;
/// 20 in all.
fn config(cache: &Path) -> ExperimentConfig {
    let text = common::experiment_toml(
        cache,
        "determinism",
        "seeds = [0, 1]\nparts = [2, 6]\nrounds = 4\nrho = [0.3, 0.7]\nusers = [\"seeker\"]\nrender = \"none\"",
        r#"
[[experiment.schedules]]
name = "exp"
tau = { kind = "exponential", start = 0.9, gamma = 0.7, min = 0.05 }

[[experiment.schedules]]
name = "const"
tau = { kind = "constant", value = 0.5 }

[search]
target_radius_d = 0.5

[synthesis]
random_baseline = 20
"#,
    );
    ExperimentConfig::parse(&text, Path::new("determinism.toml")).expect("the test config parses")
}

fn run(config: &ExperimentConfig, out: &Path, threads: usize, shard: Shard) -> choreo::experiment::RunSummary {
    let opts = RunOptions {
        out: Some(out.to_path_buf()),
        threads: Some(threads),
        shard,
        command: vec!["test".into()],
        skip_report: false,
    };
    let s = run_experiment(config, &opts).expect("the sweep runs");
    assert!(s.failed.is_empty(), "failed runs: {:?}", s.failed);
    s
}

fn assert_same_tables(a: &Path, b: &Path) {
    for t in TABLES {
        let x = std::fs::read(a.join(t)).unwrap_or_else(|e| panic!("{}: {e}", a.join(t).display()));
        let y = std::fs::read(b.join(t)).unwrap_or_else(|e| panic!("{}: {e}", b.join(t).display()));
        assert!(x == y, "{t} differs between {} and {}", a.display(), b.display());
    }
}

fn run_dirs(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(out.join("runs")).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

#[test]
fn one_and_two_threads_give_identical_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let c = config(&tmp.path().join("cache"));
    let one = tmp.path().join("one");
    let two = tmp.path().join("two");
    let s = run(&c, &one, 1, Shard::default());
    assert_eq!((s.runs_in_grid, s.executed), (20, 20));
    run(&c, &two, 2, Shard::default());
    assert_same_tables(&one, &two);
    // The tables hold what the issue asks for.
    let runs = choreo::report::tables::read_parquet(&one.join("runs.parquet")).unwrap();
    assert_eq!(runs.height(), 20);
    for col in [
        "run",
        "run_id",
        "schedule",
        "schedule_of",
        "hit_5",
        "regret_5",
        "rho",
        "user",
        "music",
        "seed",
        "rounds_to_target",
        "final_diversity",
        "mean_s_seg",
        "random_mean_s_seg",
        "total_cost",
        "bas_music_to_motion",
        "bas_motion_to_music",
        "video",
    ] {
        assert!(runs.column(col).is_ok(), "runs has no column {col}");
    }
    let rounds = choreo::report::tables::read_parquet(&one.join("rounds.parquet")).unwrap();
    assert_eq!(rounds.height(), 20 * 2 * 4, "20 runs x 2 parts x 4 rounds");
    for col in ["hit", "regret", "phi_div_p10", "phi_div_p90", "phi_sim_p10", "phi_sim_p90"] {
        assert!(rounds.column(col).is_ok(), "rounds has no column {col}");
    }
    let comparisons = choreo::report::tables::read_parquet(&one.join("comparisons.parquet")).unwrap();
    for col in ["metric", "schedule", "rho", "user", "reference", "diff", "lo", "hi", "pairs"] {
        assert!(comparisons.column(col).is_ok(), "comparisons has no column {col}");
    }
    assert!(comparisons.height() > 0);
    // Figures and the index exist.
    for f in [
        "figures/fig4_diversity.png",
        "figures/fig4_diversity.svg",
        "figures/regret.png",
        "figures/rounds_to_target.png",
        "figures/junction_s_seg.png",
        "index.md",
        "manifest.json",
        "config.toml",
    ] {
        assert!(one.join(f).is_file(), "{f} missing");
    }
}

#[test]
fn interrupted_and_sharded_sweeps_end_with_the_same_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let c = config(&tmp.path().join("cache"));
    let whole = tmp.path().join("whole");
    run(&c, &whole, 2, Shard::default());

    // Shards into one folder, then merged.
    let sharded = tmp.path().join("sharded");
    let s0 = run(&c, &sharded, 1, "0/2".parse().unwrap());
    assert_eq!(s0.executed, 10);
    let s1 = run(&c, &sharded, 1, "1/2".parse().unwrap());
    assert_eq!((s1.executed, s1.report.runs_done), (10, 20));
    assert_same_tables(&whole, &sharded);
    // `choreo report DIR` rebuilds the merged tables from the runs alone.
    for t in TABLES {
        std::fs::remove_file(sharded.join(t)).unwrap();
    }
    let folder = choreo::experiment::load_folder_config(&sharded).unwrap();
    let r = choreo::report::experiment::build(&sharded, &choreo::experiment::report_plan(&folder)).unwrap();
    assert_eq!((r.runs_done, r.runs_in_grid), (20, 20));
    assert_same_tables(&whole, &sharded);

    // "Kill" it: lose every other run's folder and one run's done.json, leave a half-written
    // temporary file; a restart redoes exactly those and ends with the same tables.
    let dirs = run_dirs(&sharded);
    for d in dirs.iter().step_by(2) {
        std::fs::remove_dir_all(d).unwrap();
    }
    std::fs::remove_file(dirs[1].join("done.json")).unwrap();
    std::fs::write(dirs[3].join(".run.parquet.123.456.tmp"), b"half").unwrap();
    let again = run(&c, &sharded, 2, Shard::default());
    assert_eq!((again.executed, again.skipped_done), (11, 9));
    assert_same_tables(&whole, &sharded);

    // Nothing left to do: a rerun skips every run and keeps the tables.
    let idle = run(&c, &sharded, 2, Shard::default());
    assert_eq!((idle.executed, idle.skipped_done), (0, 20));
    assert_same_tables(&whole, &sharded);

    // Regression: a finished run (done.json in place) whose run.parquet was truncated was
    // never recomputed ("5 of 6 runs have results", exit 0). Its files do not verify now, so
    // it is run again, and the tables come back whole.
    let dirs = run_dirs(&sharded);
    let victim = dirs[4].join("run.parquet");
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    let repaired = run(&c, &sharded, 2, Shard::default());
    assert_eq!((repaired.executed, repaired.skipped_done), (1, 19));
    assert_same_tables(&whole, &sharded);
}
