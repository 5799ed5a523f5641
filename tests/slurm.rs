//! `choreo slurm` against a real Slurm: a one-node cluster (munged, slurmctld, slurmd) started
//! here under a temporary folder and stopped by pid at the end. The quickstart sweep as a
//! 4-task array plus its report job must give tables byte-identical to a single-machine
//! `choreo run`; then a task cancelled (`scancel`) leaves runs missing, the report job
//! says so, and submitting again completes them, identical again.
//!
//! Where Slurm cannot be started (not root, the binaries missing, a daemon that does not come
//! up) the test says so on the process's stderr, past the harness's capture, and returns; with
//! `CHOREO_REQUIRE_SLURM` set that is a failure instead.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Tables a sweep writes (merged).
const TABLES: [&str; 10] = [
    "rounds.parquet",
    "runs.parquet",
    "junctions.parquet",
    "comparisons.parquet",
    "measures.parquet",
    "rounds.csv",
    "runs.csv",
    "junctions.csv",
    "comparisons.csv",
    "measures.csv",
];

struct Cluster {
    dir: tempfile::TempDir,
    conf: PathBuf,
    pid_files: Vec<PathBuf>,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port")
}

fn have(bin: &str) -> bool {
    Command::new("sh").args(["-c", &format!("command -v {bin}")]).output().is_ok_and(|o| o.status.success())
}

impl Cluster {
    /// Starts the daemons, or says why it cannot.
    fn start() -> Result<Cluster, String> {
        let uid = Command::new("id")
            .arg("-u")
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default();
        if uid != "0" {
            return Err(format!("not root (uid {uid}): slurmd must run as root"));
        }
        for bin in ["munged", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "sinfo"] {
            if !have(bin) {
                return Err(format!("`{bin}` is not installed (apt-get install slurm-wlm munge)"));
            }
        }
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let root = dir.path().to_path_buf();
        let d = root.as_path();
        for sub in ["state", "spool", "log", "munge"] {
            std::fs::create_dir_all(d.join(sub)).map_err(|e| e.to_string())?;
        }
        // A key of our own, readable by root alone.
        let key = d.join("munge/munge.key");
        let bytes: Vec<u8> =
            (0..1024u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8 ^ (std::process::id() as u8)).collect();
        std::fs::write(&key, bytes).map_err(|e| e.to_string())?;
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o400)).map_err(|e| e.to_string())?;
        std::fs::set_permissions(d.join("munge"), std::fs::Permissions::from_mode(0o700)).map_err(|e| e.to_string())?;
        let socket = d.join("munge/munge.sock");
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "localhost".into());
        let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        let p = |s: &str| d.join(s).display().to_string();
        let conf = d.join("slurm.conf");
        let text = format!(
            "ClusterName=choreo-test\nSlurmctldHost={host}(127.0.0.1)\nSlurmUser=root\nSlurmdUser=root\n\
            AuthType=auth/munge\nAuthInfo=socket={socket}\nCredType=cred/munge\n\
             StateSaveLocation={state}\nSlurmdSpoolDir={spool}\nSlurmctldPidFile={ctld_pid}\n\
             SlurmdPidFile={d_pid}\nSlurmctldLogFile={ctld_log}\nSlurmdLogFile={d_log}\n\
             SlurmctldPort={p1}\nSlurmdPort={p2}\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\nJobCompType=jobcomp/none\n\
             SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
             MpiDefault=none\nReturnToService=2\nNodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} \
             State=UNKNOWN\nPartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
            socket = socket.display(),
            state = p("state"),
            spool = p("spool"),
            ctld_pid = p("slurmctld.pid"),
            d_pid = p("slurmd.pid"),
            ctld_log = p("log/slurmctld.log"),
            d_log = p("log/slurmd.log"),
            p1 = free_port(),
            p2 = free_port(),
        );
        std::fs::write(&conf, text).map_err(|e| e.to_string())?;
        let munged_pid = d.join("munged.pid");
        let mut cluster = Cluster { conf: conf.clone(), pid_files: vec![munged_pid], dir };
        let run = |cmd: &mut Command, what: &str| -> Result<(), String> {
            let o = cmd.output().map_err(|e| format!("{what}: {e}"))?;
            if o.status.success() {
                Ok(())
            } else {
                Err(format!("{what} failed: {}", String::from_utf8_lossy(&o.stderr)))
            }
        };
        run(
            Command::new("munged")
                .arg(format!("--socket={}", socket.display()))
                .arg(format!("--key-file={}", key.display()))
                .arg(format!("--pid-file={}", p("munged.pid")))
                .arg(format!("--log-file={}", p("log/munged.log")))
                .arg(format!("--seed-file={}", p("munge/seed")))
                .arg("--force"),
            "munged",
        )?;
        cluster.pid_files.push(d_path(&cluster, "slurmctld.pid"));
        run(Command::new("slurmctld").arg("-f").arg(&conf), "slurmctld")?;
        cluster.pid_files.push(d_path(&cluster, "slurmd.pid"));
        run(Command::new("slurmd").arg("-f").arg(&conf), "slurmd")?;
        // Up when the node is idle.
        let t0 = Instant::now();
        loop {
            let o = cluster.cmd("sinfo").args(["-h", "-o", "%t"]).output().map_err(|e| e.to_string())?;
            let state = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if state == "idle" {
                return Ok(cluster);
            }
            if t0.elapsed() > Duration::from_secs(60) {
                let log = std::fs::read_to_string(d_path(&cluster, "log/slurmctld.log")).unwrap_or_default();
                return Err(format!("the node did not come up (state {state:?}):\n{log}"));
            }
            std::thread::sleep(Duration::from_millis(300));
        }
    }

    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Jobs still queued or running.
    fn queue(&self) -> Vec<String> {
        let o = self.cmd("squeue").args(["-h", "-o", "%i %T"]).output().expect("squeue");
        String::from_utf8_lossy(&o.stdout).lines().map(str::to_string).collect()
    }

    fn wait_idle(&self, limit: Duration) {
        let t0 = Instant::now();
        while !self.queue().is_empty() {
            assert!(t0.elapsed() < limit, "jobs still queued after {limit:?}: {:?}", self.queue());
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

fn d_path(c: &Cluster, rel: &str) -> PathBuf {
    c.dir.path().join(rel)
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for f in self.pid_files.iter().rev() {
            if let Some(pid) = std::fs::read_to_string(f).ok().and_then(|s| s.trim().parse::<i32>().ok()) {
                unsafe { libc::kill(pid, libc::SIGTERM) };
            }
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn choreo(cluster: Option<&Cluster>, args: &[&str]) -> String {
    let mut c = match cluster {
        Some(cl) => cl.cmd(env!("CARGO_BIN_EXE_choreo")),
        None => Command::new(env!("CARGO_BIN_EXE_choreo")),
    };
    let o = c.current_dir(common::root()).args(args).output().expect("the binary runs");
    assert!(o.status.success(), "choreo {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn submit(cluster: &Cluster, out: &Path, cache: &Path, cpus: &str) -> (String, String) {
    let text = choreo(
        Some(cluster),
        &[
            "slurm",
            "configs/quickstart.toml",
            "--tasks",
            "4",
            "--cpus-per-task",
            cpus,
            "--out",
            out.to_str().unwrap(),
            "--cache-dir",
            cache.to_str().unwrap(),
        ],
    );
    let line = text.lines().find(|l| l.starts_with("array_job=")).unwrap_or_else(|| panic!("no job ids in:\n{text}"));
    let mut ids = line.split_whitespace().map(|kv| kv.split_once('=').unwrap().1.to_string());
    (ids.next().unwrap(), ids.next().unwrap())
}

/// Whether a report job's log says every run of the grid was merged ("N of N runs merged").
fn complete(log: &str) -> bool {
    log.lines().filter_map(|l| l.split_once(" runs merged")).any(|(head, _)| {
        let parts: Vec<&str> = head.split(" of ").collect();
        parts.len() == 2
            && parts[0]
                .trim()
                .parse::<usize>()
                .ok()
                .is_some_and(|a| a > 0 && Some(a) == parts[1].trim().parse::<usize>().ok())
    })
}

fn assert_same_tables(a: &Path, b: &Path) {
    for t in TABLES {
        let x = std::fs::read(a.join(t)).unwrap_or_else(|e| panic!("{}: {e}", a.join(t).display()));
        let y = std::fs::read(b.join(t)).unwrap_or_else(|e| panic!("{}: {e}", b.join(t).display()));
        assert!(x == y, "{t} differs between {} and {}", a.display(), b.display());
    }
}

#[test]
fn a_slurm_array_gives_the_tables_of_a_single_run_and_resumes_after_scancel() {
    let cluster = match Cluster::start() {
        Ok(c) => c,
        Err(why) => {
            assert!(
                std::env::var_os("CHOREO_REQUIRE_SLURM").is_none(),
                "CHOREO_REQUIRE_SLURM is set but Slurm cannot be started: {why}"
            );
            // Straight to the process's stderr, past the test harness's capture: a skip is seen.
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "SKIPPED tests/slurm.rs: Slurm cannot be started here: {why}");
            return;
        }
    };
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let single = tmp.path().join("single");
    let t0 = Instant::now();
    choreo(
        None,
        &[
            "run",
            "configs/quickstart.toml",
            "--out",
            single.to_str().unwrap(),
            "--cache-dir",
            cache.to_str().unwrap(),
            "--threads",
            "2",
        ],
    );
    let single_s = t0.elapsed().as_secs_f64();

    // The dry run prints both scripts and submits nothing.
    let dry = choreo(
        Some(&cluster),
        &[
            "slurm",
            "configs/quickstart.toml",
            "--tasks",
            "4",
            "--dry-run",
            "--out",
            tmp.path().join("dry").to_str().unwrap(),
        ],
    );
    assert!(
        dry.contains("#SBATCH --array=0-3") && dry.contains("--shard slurm --no-report") && dry.contains("report"),
        "{dry}"
    );
    assert!(cluster.queue().is_empty() && !tmp.path().join("dry").exists());

    // 4 tasks and the report job: the same tables.
    let out = tmp.path().join("cluster");
    let t0 = Instant::now();
    let (array, report) = submit(&cluster, &out, &cache, "1");
    assert_ne!(array, report);
    cluster.wait_idle(Duration::from_secs(900));
    let cluster_s = t0.elapsed().as_secs_f64();
    let report_log = std::fs::read_to_string(out.join("slurm/report.log")).unwrap();
    assert!(complete(&report_log) && !report_log.contains("missing"), "{report_log}");
    for task in 0..4 {
        let log = std::fs::read_to_string(out.join(format!("slurm/task-{task}.log"))).unwrap();
        assert!(log.contains(&format!("in shard {task}/4")), "task {task}: {log}");
    }
    assert_same_tables(&single, &out);
    assert!(out.join("index.md").is_file() && out.join("videos").read_dir().unwrap().count() == 1);
    eprintln!(
        "quickstart: single machine {single_s:.1} s, 4-task Slurm array with its report job {cluster_s:.1} s (both on this machine)"
    );

    // A task cancelled: the report job lists what is missing; a second submission completes
    // it and skips what was done. The partition is down while the array is submitted and the
    // task cancelled, so that the task cannot finish first: on a warm cache a quickstart task
    // does its runs within about a second of starting, sooner than a cancel of a running task
    // reliably lands (CI once saw all 18 runs merged after such a cancel).
    let shard_runs = |log: &str| -> usize {
        let field = log.lines().find_map(|l| l.split_once(" in shard 1/4: ")).map(|(head, _)| {
            head.rsplit(", ").next().unwrap_or_default().split_whitespace().next().unwrap_or_default().to_string()
        });
        field.and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("no run count for shard 1 in:\n{log}"))
    };
    let task1_runs = shard_runs(&std::fs::read_to_string(tmp.path().join("cluster/slurm/task-1.log")).unwrap());
    assert!(task1_runs > 0, "shard 1 of the quickstart holds no runs");
    let partition = |state: &str| {
        let o = cluster
            .cmd("scontrol")
            .args(["update", "PartitionName=debug", &format!("State={state}")])
            .output()
            .unwrap();
        assert!(o.status.success(), "scontrol update partition {state}: {}", String::from_utf8_lossy(&o.stderr));
    };
    partition("DOWN");
    let out = tmp.path().join("cancelled");
    let (array, _) = submit(&cluster, &out, &cache, "2");
    let task = format!("{array}_1");
    let o = cluster.cmd("scancel").arg(&task).output().unwrap();
    assert!(o.status.success(), "scancel: {}", String::from_utf8_lossy(&o.stderr));
    partition("UP");
    cluster.wait_idle(Duration::from_secs(900));
    let report_log = std::fs::read_to_string(out.join("slurm/report.log")).unwrap();
    assert!(report_log.contains("missing:"), "the report job does not say which runs are missing:\n{report_log}");
    let missing = report_log.lines().filter(|l| l.trim_start().starts_with("missing:")).count();
    eprintln!("after scancel of {task}: {missing} runs missing");
    assert_eq!(missing, task1_runs, "the report job should list exactly the runs of the cancelled task:\n{report_log}");
    let (again, _) = submit(&cluster, &out, &cache, "1");
    cluster.wait_idle(Duration::from_secs(900));
    let report_log = std::fs::read_to_string(out.join("slurm/report.log")).unwrap();
    assert!(complete(&report_log) && !report_log.contains("missing:"), "{report_log}");
    // Task 0 of the second array found its runs done (nothing of it was cancelled).
    let log0 = std::fs::read_to_string(out.join("slurm/task-0.log")).unwrap();
    assert!(log0.contains("0 run now"), "job {again}, task 0 reran finished runs:\n{log0}");
    assert_same_tables(&single, &out);
}
