//! Video exports apart from the interactive path: a bounded queue worked by its own threads
//! (at a lower CPU priority), so that rendering MP4s never holds the workers that search
//! candidates and fix bars.
//!
//! A job is queued with [`Exports::submit`] and answered at once with its place in the queue;
//! the page asks [`Exports::status`] (queued at place n, rendering at a share of frames, done,
//! failed) and fetches the file when it is done. Past [`Exports::capacity`] jobs waiting or
//! running, a new one is refused ([`Full`], a 429). A finished job's file is kept for
//! [`KEEP_DONE`] and then removed.

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use serde::Serialize;

/// How long a finished export's file stays to be fetched.
pub const KEEP_DONE: Duration = Duration::from_secs(600);

/// The work of one job: renders, telling its progress (0 to 1), and gives the file.
pub type Work = Box<dyn FnOnce(&dyn Fn(f64)) -> Result<PathBuf, String> + Send>;

/// Where a job stands.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum Status {
    /// Waiting: `position` 1 is next.
    Queued {
        position: usize,
    },
    /// Rendering: `progress` is the share of frames drawn.
    Running {
        progress: f64,
    },
    Done,
    Failed {
        error: String,
    },
}

struct Job {
    session: String,
    status: Status,
    work: Option<Work>,
    file: Option<PathBuf>,
    finished: Option<Instant>,
}

struct State {
    waiting: VecDeque<String>,
    jobs: HashMap<String, Job>,
    next: u64,
}

/// The queue was full: how many jobs it holds.
#[derive(Debug)]
pub struct Full {
    pub capacity: usize,
}

/// The export queue and its workers.
pub struct Exports {
    state: Mutex<State>,
    wake: Condvar,
    capacity: usize,
}

impl Exports {
    /// A queue holding at most `capacity` jobs (waiting and running) worked by `workers`
    /// threads.
    pub fn start(capacity: usize, workers: usize) -> Arc<Exports> {
        let e = Arc::new(Exports {
            state: Mutex::new(State { waiting: VecDeque::new(), jobs: HashMap::new(), next: 0 }),
            wake: Condvar::new(),
            capacity: capacity.max(1),
        });
        for i in 0..workers.max(1) {
            let q = Arc::clone(&e);
            let spawned = std::thread::Builder::new().name(format!("export-{i}")).spawn(move || q.work());
            if let Err(err) = spawned {
                tracing::error!("cannot start export worker {i}: {err}");
            }
        }
        e
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Queues `work` for `session`; its job id and place in the queue (1: next).
    pub fn submit(&self, session: &str, work: Work) -> Result<(String, usize), Full> {
        let mut st = self.lock();
        // Finished jobs past their time go, with their files.
        let now = Instant::now();
        let stale: Vec<String> = st
            .jobs
            .iter()
            .filter(|(_, j)| j.finished.is_some_and(|t| now.duration_since(t) > KEEP_DONE))
            .map(|(id, _)| id.clone())
            .collect();
        for id in stale {
            if let Some(f) = st.jobs.remove(&id).and_then(|j| j.file) {
                let _ = std::fs::remove_file(f);
            }
        }
        let active =
            st.jobs.values().filter(|j| matches!(j.status, Status::Queued { .. } | Status::Running { .. })).count();
        if active >= self.capacity {
            return Err(Full { capacity: self.capacity });
        }
        st.next += 1;
        let id = format!("x{:x}{:08x}", st.next, rand::random::<u32>());
        st.waiting.push_back(id.clone());
        let position = st.waiting.len();
        st.jobs.insert(
            id.clone(),
            Job {
                session: session.to_string(),
                status: Status::Queued { position },
                work: Some(work),
                file: None,
                finished: None,
            },
        );
        drop(st);
        self.wake.notify_one();
        Ok((id, position))
    }

    /// Where job `id` stands, and its session; None for a job this server does not know.
    pub fn status(&self, id: &str) -> Option<(Status, String)> {
        let st = self.lock();
        let j = st.jobs.get(id)?;
        let status = match &j.status {
            Status::Queued { .. } => {
                Status::Queued { position: st.waiting.iter().position(|w| w == id).map_or(0, |p| p + 1) }
            }
            s => s.clone(),
        };
        Some((status, j.session.clone()))
    }

    /// The file of a finished job.
    pub fn file(&self, id: &str) -> Option<PathBuf> {
        self.lock().jobs.get(id).and_then(|j| j.file.clone())
    }

    /// A worker: takes the next job, runs it, records how it ended.
    fn work(self: Arc<Self>) {
        lower_priority();
        loop {
            let (id, work) = {
                let mut st = self.lock();
                loop {
                    if let Some(id) = st.waiting.pop_front() {
                        let work = st.jobs.get_mut(&id).and_then(|j| {
                            j.status = Status::Running { progress: 0.0 };
                            j.work.take()
                        });
                        if let Some(w) = work {
                            break (id, w);
                        }
                        continue;
                    }
                    st = self.wake.wait(st).unwrap_or_else(|p| p.into_inner());
                }
            };
            let report = |p: f64| {
                if let Some(j) = self.lock().jobs.get_mut(&id) {
                    j.status = Status::Running { progress: p.clamp(0.0, 1.0) };
                }
            };
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&report)))
                .unwrap_or_else(|_| Err("the export failed unexpectedly".to_string()));
            let mut st = self.lock();
            if let Some(j) = st.jobs.get_mut(&id) {
                j.finished = Some(Instant::now());
                match result {
                    Ok(file) => {
                        j.status = Status::Done;
                        j.file = Some(file);
                    }
                    Err(error) => j.status = Status::Failed { error },
                }
            }
        }
    }
}

/// The export threads (and the renderer's and encoder's threads and processes they start,
/// which inherit it) yield the CPU to the interactive requests: this thread runs under
/// Linux's SCHED_IDLE policy, on a core only while no interactive thread wants it, and a
/// request that wakes preempts it at once (nice 10 still left a candidates request waiting
/// for the render's time slice: p99 3.8x idle with four exports queued). Where the policy
/// cannot be set, nice 19.
fn lower_priority() {
    // SAFETY: sched_setscheduler and setpriority on the calling thread (pid 0 and, under
    // PRIO_PROCESS, its thread id name it on Linux), with a parameter that lives across the
    // call; neither has memory effects.
    #[cfg(target_os = "linux")]
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        if libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) != 0 {
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            libc::setpriority(libc::PRIO_PROCESS, tid, 19);
        }
    }
}
