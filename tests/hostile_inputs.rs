//! The hostile user's findings of issue 32, one regression test each, named after its defect:
//! a clear error that names the file, field or value and the rule, exit code 2, no panic.

mod common;

use common::{choreo_cli as choreo, choreo_fails as fails};

/// Regression (issue 32.1): a newline in `--partition` (or `--time`) became a shell line of its
/// own in the generated sbatch script.
#[test]
fn slurm_values_with_a_newline_cannot_inject_script_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let out = tmp.path().join("out");
    let base = ["slurm", "configs/quickstart.toml", "--dry-run", "--out", out.to_str().unwrap()];
    for (flag, value, says) in [
        ("--partition", "debug\ntouch /tmp/pwned", "--partition"),
        ("--partition", "debug;touch", "not a Slurm partition"),
        ("--time", "10\ntouch /tmp/pwned", "--time"),
        ("--time", "1:2:3:4", "not a Slurm time limit"),
        ("--time", "$(id)", "not a Slurm time limit"),
    ] {
        let mut args = base.to_vec();
        args.extend([flag, value]);
        let err = fails(&cache, &args);
        assert!(err.contains(says), "{flag} {value:?}: {err}");
    }
    // A path an #SBATCH line cannot carry is refused by name.
    let spaced = tmp.path().join("a folder");
    let err = fails(&cache, &["slurm", "configs/quickstart.toml", "--dry-run", "--out", spaced.to_str().unwrap()]);
    assert!(err.contains("the output folder") && err.contains("white space"), "{err}");
    // Good values pass, and the dry run prints the two sbatch commands, the report after the array.
    let o = choreo(&cache, &[&base[..], &["--partition", "debug,long", "--time", "1-02:30:00"]].concat());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        text.contains("#SBATCH --partition=debug,long\n") && text.contains("#SBATCH --time=1-02:30:00\n"),
        "{text}"
    );
    assert!(text.contains("ARRAY_JOB=$(sbatch --parsable '"), "{text}");
    assert!(text.contains("sbatch --parsable --dependency=afterany:$ARRAY_JOB '"), "{text}");
    assert!(!out.exists(), "a dry run writes nothing");
}

/// Regression (issue 32.2): a database header whose length reads 0xFF..FF panicked (an
/// overflowing slice). Every length is bounded by the file's size and both parts carry a
/// checksum: a corrupt, truncated or foreign file is a clear error naming it; a corrupt cache
/// is rebuilt.
#[test]
fn a_corrupt_database_header_is_a_clear_error_and_a_corrupt_cache_is_rebuilt() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let good = std::fs::read(common::server::sample_db_file()).unwrap();
    let damaged = |name: &str, f: &dyn Fn(&mut Vec<u8>)| {
        let mut b = good.clone();
        f(&mut b);
        let p = tmp.path().join(name);
        std::fs::write(&p, &b).unwrap();
        p
    };
    let n = good.len();
    for (name, f, says) in [
        // Where the old layout kept its header length: the input that panicked.
        (
            "old-offset.choreodb",
            &(|b: &mut Vec<u8>| b[8..16].copy_from_slice(&[0xFF; 8])) as &dyn Fn(&mut Vec<u8>),
            "another build",
        ),
        ("huge-header.choreodb", &|b: &mut Vec<u8>| b[16..24].copy_from_slice(&[0xFF; 8]), "truncated"),
        ("huge-body.choreodb", &|b: &mut Vec<u8>| b[24..32].copy_from_slice(&[0xFF; 8]), "truncated"),
        ("cut.choreodb", &|b: &mut Vec<u8>| b.truncate(n / 2), "truncated"),
        ("flipped.choreodb", &|b: &mut Vec<u8>| b[n - 100] ^= 1, "checksum"),
        ("short.choreodb", &|b: &mut Vec<u8>| b.truncate(12), "truncated"),
        ("foreign.choreodb", &|b: &mut Vec<u8>| b[..8].copy_from_slice(b"NOTADB!!"), "not a choreo motion database"),
    ] {
        let p = damaged(name, f);
        let err = fails(&cache, &["db", "inspect", p.to_str().unwrap()]);
        assert!(err.contains(name) && err.contains(says), "{name}: {err}");
    }
    // A damaged cache file where `db build` keeps its database is rebuilt, not an error.
    let out = damaged("cache.choreodb", &|b: &mut Vec<u8>| b[n - 100] ^= 1);
    let o = choreo(
        &cache,
        &[
            "--cache-dir",
            cache.to_str().unwrap(),
            "db",
            "build",
            "--motion",
            common::sample_motion().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = choreo(&cache, &["db", "inspect", out.to_str().unwrap()]);
    assert!(o.status.success(), "the rebuilt file reads: {}", String::from_utf8_lossy(&o.stderr));
}

/// Regression (issue 32.7): `choreo scale` with `song_s = inf` panicked (a capacity overflow);
/// NaN, a negative or an absurdly large length likewise. Every number in every config is
/// finite and in range, the error naming the field and the range.
#[test]
fn a_non_finite_or_absurd_setting_is_named_with_its_range() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let scale = |name: &str, body: &str| {
        let p = tmp.path().join(name);
        std::fs::write(
            &p,
            format!(
                "[scaling]\nname = \"t\"\nmotion = \"{}\"\nmusic = \"{}\"\n{body}\n",
                common::sample_motion().display(),
                common::vibe_ace().display()
            ),
        )
        .unwrap();
        p
    };
    for (body, says) in [
        ("song_s = [inf]", "scaling.song_s[0] = inf: every number in a config must be finite"),
        ("song_s = [nan]", "scaling.song_s[0] = NaN"),
        ("song_s = [-5.0]", "scaling.song_s[0] must lie in [1, 3600], got -5"),
        ("song_s = [1e12]", "scaling.song_s[0] must lie in [1, 3600]"),
        ("repeats = 1000000000000", "scaling.repeats must lie in [1, 100]"),
        ("segments = [1000000000]", "scaling.segments[0] must lie in [1, 1000000]"),
        ("dense_max_segments = 100000", "scaling.dense_max_segments must lie in [0, 20000]"),
        ("[motion.beats]\nbaseline_s = 1e12", "motion.beats.baseline_s must lie in (0, 10]"),
        ("[music.tempo]\nwindow_s = 1e9", "music.tempo.window_s must lie in [1, 60]"),
        ("[search]\nrounds = 1000000000000", "search.rounds must lie in [1, 1000]"),
        ("[synthesis]\nblend_window_s = 1e300", "synthesis.blend_window_s must lie in [0, 2]"),
        ("[metrics]\npfc_fps = 1e12", "metrics.pfc_fps must lie in [1, 240]"),
        ("[features]\ndense_limit = 50000", "features.dense_limit must lie in [0, 20000]"),
    ] {
        let p = scale("scale.toml", body);
        let err = fails(&cache, &["scale", p.to_str().unwrap(), "--out", tmp.path().join("out").to_str().unwrap()]);
        assert!(err.contains(says) && err.contains("scale.toml"), "{body}: {err}");
    }
    // The same rule holds in every kind of config: the stage config and an experiment.
    let stage = tmp.path().join("stage.toml");
    std::fs::write(&stage, "[search.rocchio]\nb = -inf\n").unwrap();
    let err = fails(&cache, &["--config", stage.to_str().unwrap(), "config", "show"]);
    assert!(err.contains("search.rocchio.b = -inf") && err.contains("stage.toml"), "{err}");
    let exp = tmp.path().join("exp.toml");
    let text = std::fs::read_to_string(common::repo("configs/quickstart.toml")).unwrap();
    std::fs::write(&exp, text.replace("rounds = 8", "rounds = 100000")).unwrap();
    let err = fails(&cache, &["run", exp.to_str().unwrap(), "--out", tmp.path().join("o").to_str().unwrap()]);
    assert!(err.contains("experiment.rounds must lie in [1, 1000]"), "{err}");
}

/// Regression (issue 32.6): a grid near the size cap took 7.6 GB before its first run. A grid
/// is counted and its memory estimated before it is expanded, refused over `--max-runs` (or
/// `experiment.max_runs`) with the numbers, and a shard keeps only its own runs.
#[test]
fn a_huge_grid_is_refused_with_its_size_before_it_is_expanded() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let text = std::fs::read_to_string(common::repo("configs/quickstart.toml")).unwrap();
    let seeds: Vec<String> = (0..200_000).map(|s| s.to_string()).collect();
    let big = tmp.path().join("big.toml");
    std::fs::write(&big, text.replace("seeds = [0, 1, 2]", &format!("seeds = [{}]", seeds.join(", ")))).unwrap();
    let out = tmp.path().join("out");
    let t0 = std::time::Instant::now();
    let err = fails(&cache, &["run", big.to_str().unwrap(), "--out", out.to_str().unwrap(), "--max-runs", "100000"]);
    assert!(err.contains("the grid holds 1200000 runs") && err.contains("the 100000 allowed"), "{err}");
    assert!(err.contains("GB of run specs") && err.contains("--max-runs"), "{err}");
    assert!(t0.elapsed().as_secs() < 30, "refused before anything is built");
    // The default is a million: this one (1.2 million) is refused without the flag too.
    let err = fails(&cache, &["run", big.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(err.contains("the 1000000 allowed"), "{err}");
    assert!(!out.exists(), "nothing is written for a refused grid");
}
