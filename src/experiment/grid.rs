//! The grid of runs: schedules x rho x users x music x seeds, in config order, each with a
//! stable readable id; shards; and the seeds each run derives (from what it is, never from the
//! thread or shard that runs it).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::config::{Baseline, ExperimentConfig};
use crate::search::{Arm, Schedule, UserSpec};

/// One point of the grid with one seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Position in the grid (0-based); the tables are sorted by it.
    pub index: usize,
    /// `<index:04>-<schedule>-<rho>-<user>-<music>-s<seed>`, also the run's folder name.
    pub id: String,
    pub schedule: String,
    pub tau: Schedule,
    /// `0.5` for a grid value, the schedule's label for a schedule's own rho.
    pub rho_label: String,
    pub rho: Schedule,
    pub user: String,
    /// The user as the config wrote it.
    pub profile: UserSpec,
    /// The paper's search, or a baseline.
    pub arm: Arm,
    /// The schedule whose tau and rho the run uses (for `no_feedback`, the schedule it
    /// mirrors; empty for `random` and `music_fit`).
    pub schedule_of: String,
    /// Whether max Sim is normalised over the pool in this run.
    pub normalize_sim: bool,
    /// The schedule's own feedback space, when it sets one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback_space: Option<crate::features::FeedbackSpace>,
    /// The schedule's own feedback kind, when it sets one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback: Option<crate::search::FeedbackKind>,
    pub music: PathBuf,
    /// The track's short name (sanitized file stem, unique within the experiment).
    pub music_label: String,
    pub seed: u64,
}

impl RunSpec {
    /// Whether `id` names this run: the full id, or the id without its index prefix.
    pub fn matches_id(&self, id: &str) -> bool {
        self.id == id || self.id.split_once('-').is_some_and(|(_, rest)| rest == id)
    }
}

/// Lower-case letters, digits, `.` and `_`; anything else becomes `_`, runs of `_` collapse.
pub fn sanitize(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        let c = c.to_ascii_lowercase();
        let c = if c.is_ascii_alphanumeric() || c == '.' { c } else { '_' };
        if c == '_' && out.ends_with('_') {
            continue;
        }
        out.push(c);
    }
    let t = out.trim_matches(|c| c == '_' || c == '.').to_string();
    if t.is_empty() { "x".into() } else { t }
}

/// Short unique names of the music files: sanitized stems (`.hq`, `.ogg` dropped), with
/// `-2`, `-3`, ... where two files share one.
pub fn music_labels(music: &[PathBuf]) -> Vec<String> {
    let stem_of = |m: &PathBuf| {
        let name = m.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let stem = name.split('.').next().unwrap_or("").to_string();
        sanitize(if stem.is_empty() { &name } else { &stem })
    };
    let stems: Vec<String> = music.iter().map(stem_of).collect();
    let mut labels: Vec<String> = Vec::with_capacity(music.len());
    for (m, stem) in music.iter().zip(&stems) {
        // Files that share a name (every song.ogg of a game) are told apart by their folder.
        let shared = stems.iter().filter(|s| *s == stem).count() > 1;
        let folder =
            m.parent().and_then(|p| p.file_name()).map(|n| sanitize(&n.to_string_lossy())).filter(|f| !f.is_empty());
        let base = match (shared, folder) {
            (true, Some(f)) => format!("{f}_{stem}"),
            _ => stem.clone(),
        };
        let mut label = base.clone();
        let mut k = 2;
        while labels.contains(&label) {
            label = format!("{base}-{k}");
            k += 1;
        }
        labels.push(label);
    }
    labels
}

fn rho_id(label: &str, own: bool) -> String {
    if own { "rhosched".into() } else { format!("rho{label}") }
}

/// The rho values of a schedule: (label, schedule, whether it is the schedule's own).
fn rhos_of(config: &ExperimentConfig, s: &super::config::ScheduleSpec) -> Vec<(String, Schedule, bool)> {
    let e = &config.experiment;
    match &s.rho {
        Some(r) => vec![(r.label(), r.clone(), true)],
        None if e.rho.is_empty() => {
            let r = config.stages.search.rho.clone();
            match r {
                Schedule::Constant { value } => vec![(format!("{value}"), r, false)],
                other => vec![(other.label(), other, true)],
            }
        }
        None => e.rho.iter().map(|&v| (format!("{v}"), Schedule::Constant { value: v }, false)).collect(),
    }
}

/// The most runs one experiment's grid may hold unless `experiment.max_runs` (or `--max-runs`)
/// says more: far beyond any real sweep (the largest shipped has about 5,000), and a million
/// runs' specs already take about a gigabyte before the first run starts.
pub const MAX_GRID_RUNS: u64 = 1_000_000;

/// The memory a grid's run specs take at once at most (where the grid is listed whole: the
/// report's plan, `experiment.render`'s ids), bytes; past it a grid is refused with the numbers.
pub const MAX_GRID_BYTES: u128 = 4 << 30;

/// About how many bytes one run's spec takes (its struct, its id and labels, its copy of the
/// user), from the largest user.
fn bytes_per_run(config: &ExperimentConfig) -> u128 {
    let user = config.users.iter().map(|u| serde_json::to_string(u).map_or(256, |t| t.len())).max().unwrap_or(0);
    let names = config.experiment.schedules.iter().map(|s| s.name.len()).max().unwrap_or(0) * 3;
    (std::mem::size_of::<RunSpec>() + 160 + names + 2 * user) as u128
}

/// How many runs [`grid`] would make, counted without making them.
pub fn grid_size(config: &ExperimentConfig) -> u128 {
    let e = &config.experiment;
    let per = e.users.iter().filter(|n| config.users.iter().any(|u| &u.name == *n)).count() as u128
        * e.music.len() as u128
        * e.seeds.len() as u128;
    let rhos: u128 = e.schedules.iter().map(|s| rhos_of(config, s).len() as u128).sum();
    let mut total = rhos * per;
    for b in &e.baselines {
        total += match b {
            Baseline::Random | Baseline::MusicFit => per,
            Baseline::NoFeedback | Baseline::RandomMusic => rhos * per,
        };
    }
    total
}

/// The whole grid, in order: every schedule x rho x user x track x seed, then the baselines
/// in the order `experiment.baselines` names them (`random` and `music_fit`: user x track x
/// seed; `no_feedback`: every distinct (tau, rho) of the schedules x user x track x seed).
/// Pure: the same config gives the same runs and ids, and adding baselines leaves the
/// schedules' indices as they were.
pub fn grid(config: &ExperimentConfig) -> Vec<RunSpec> {
    let mut all = Vec::new();
    for_each_run(config, |r| all.push(r));
    all
}

/// The runs of [`grid`] one at a time, none kept: a caller that needs only some (a shard's)
/// holds only those.
pub fn for_each_run(config: &ExperimentConfig, mut f: impl FnMut(RunSpec)) {
    let mut out = Sink { n: 0, f: &mut f };
    expand(config, &mut out);
}

/// Where [`expand`] puts each run, counting them.
struct Sink<'a> {
    n: usize,
    f: &'a mut dyn FnMut(RunSpec),
}

impl Sink<'_> {
    fn len(&self) -> usize {
        self.n
    }
    fn push(&mut self, r: RunSpec) {
        self.n += 1;
        (self.f)(r)
    }
}

fn expand(config: &ExperimentConfig, out: &mut Sink<'_>) {
    let e = &config.experiment;
    let labels = music_labels(&e.music);
    let users: Vec<&UserSpec> = e.users.iter().filter_map(|n| config.users.iter().find(|u| &u.name == n)).collect();
    let push = |out: &mut Sink<'_>,
                arm: Arm,
                schedule: &str,
                schedule_of: &str,
                id_schedule: &str,
                tau: &Schedule,
                rho_label: &str,
                rho: &Schedule,
                own: bool,
                normalize_sim: bool,
                (feedback_space, feedback): (
        Option<crate::features::FeedbackSpace>,
        Option<crate::search::FeedbackKind>,
    )| {
        for u in &users {
            for (m, label) in e.music.iter().zip(&labels) {
                for &seed in &e.seeds {
                    let index = out.len();
                    let id = format!(
                        "{index:04}-{id_schedule}-{}-{}-{label}-s{seed}",
                        rho_id(rho_label, own),
                        sanitize(&u.name)
                    );
                    out.push(RunSpec {
                        index,
                        id,
                        schedule: schedule.to_string(),
                        tau: tau.clone(),
                        rho_label: rho_label.to_string(),
                        rho: rho.clone(),
                        user: u.name.clone(),
                        profile: (*u).clone(),
                        arm,
                        schedule_of: schedule_of.to_string(),
                        normalize_sim,
                        feedback_space,
                        feedback,
                        music: m.clone(),
                        music_label: label.clone(),
                        seed,
                    });
                }
            }
        }
    };
    for s in &e.schedules {
        let norm = s.normalize_sim.unwrap_or(config.stages.search.normalize_sim);
        for (rho_label, rho, own) in &rhos_of(config, s) {
            push(
                out,
                Arm::Search,
                &s.name,
                &s.name,
                &sanitize(&s.name),
                &s.tau,
                rho_label,
                rho,
                *own,
                norm,
                (s.feedback_space, s.feedback),
            );
        }
    }
    let none = Schedule::Constant { value: 0.0 };
    for b in &e.baselines {
        match b {
            Baseline::Random => {
                push(out, Arm::Random, "random", "", "random", &none, "na", &none, false, false, (None, None))
            }
            Baseline::MusicFit => push(
                out,
                Arm::MusicFit,
                "music_fit",
                "",
                "music_fit",
                &none,
                "1",
                &Schedule::Constant { value: 1.0 },
                false,
                false,
                (None, None),
            ),
            Baseline::RandomMusic => {
                // One twin per schedule and rho: it matches that search's own candidates.
                for s in &e.schedules {
                    let norm = s.normalize_sim.unwrap_or(config.stages.search.normalize_sim);
                    for (rho_label, rho, own) in &rhos_of(config, s) {
                        push(
                            out,
                            Arm::RandomMusic,
                            "random_music",
                            &s.name,
                            &format!("random_music.{}", sanitize(&s.name)),
                            &s.tau,
                            rho_label,
                            rho,
                            *own,
                            norm,
                            (s.feedback_space, s.feedback),
                        );
                    }
                }
            }
            Baseline::NoFeedback => {
                // Without feedback L stays empty, so normalize_sim cannot matter: one run per
                // distinct (tau, rho) and feedback kind (each kind's twin shows what its arm
                // shows with the likes ignored).
                let mut seen: Vec<(String, String, crate::search::FeedbackKind)> = Vec::new();
                for s in &e.schedules {
                    let kind = s.feedback.unwrap_or(config.stages.search.feedback);
                    for (rho_label, rho, own) in &rhos_of(config, s) {
                        let key = (s.tau.label(), rho_label.clone(), kind);
                        if seen.contains(&key) {
                            continue;
                        }
                        seen.push(key);
                        push(
                            out,
                            Arm::NoFeedback,
                            "no_feedback",
                            &s.name,
                            &format!("no_feedback.{}", sanitize(&s.name)),
                            &s.tau,
                            rho_label,
                            rho,
                            *own,
                            false,
                            (None, s.feedback),
                        );
                    }
                }
            }
        }
    }
}

pub use crate::report::layout::Shard;

/// A 64-bit seed from labelled parts (BLAKE3, so that neighbouring inputs give unrelated seeds).
pub fn derive_seed(parts: &[(&str, &[u8])]) -> u64 {
    let mut h = crate::util::KeyHasher::new();
    for (label, bytes) in parts {
        h.add(label, bytes);
    }
    let hex = h.finish();
    u64::from_str_radix(&hex[..16], 16).unwrap_or(0)
}

/// The seed of one search session: from the run's seed, user, track and part. Schedules and
/// rho values are left out on purpose: every schedule meets the same hidden targets for a seed
/// (a paired comparison), and no seed depends on the thread, the shard or the grid position.
pub fn session_seed(spec: &RunSpec, part: usize) -> u64 {
    derive_seed(&[
        ("seed", &spec.seed.to_le_bytes()),
        ("user", spec.user.as_bytes()),
        ("music", spec.music_label.as_bytes()),
        ("part", &(part as u64).to_le_bytes()),
    ])
}

/// The seed of a taste drawn per seed (a style user's `draw = K`): from the run's seed and
/// user only, so that every track, part and arm of a seed meets the same taste.
pub fn taste_seed(spec: &RunSpec) -> u64 {
    derive_seed(&[("taste-seed", &spec.seed.to_le_bytes()), ("user", spec.user.as_bytes())])
}

/// The seed of a run's synthesis baselines: from the configured synthesis seed and the run's
/// seed (again the same for every schedule).
pub fn synthesis_seed(spec: &RunSpec, configured: u64) -> u64 {
    derive_seed(&[
        ("synthesis", &configured.to_le_bytes()),
        ("seed", &spec.seed.to_le_bytes()),
        ("music", spec.music_label.as_bytes()),
    ])
}

/// The checks that need the grid: its size under [`MAX_GRID_RUNS`], and every run named for a
/// video in it.
pub fn check(config: &ExperimentConfig) -> Result<(), crate::config::InvalidSetting> {
    // Counted and estimated before a single run is made.
    let runs = grid_size(config);
    let max = config.experiment.max_runs.unwrap_or(MAX_GRID_RUNS);
    let bytes = runs.saturating_mul(bytes_per_run(config));
    let gb = |b: u128| b as f64 / (1u128 << 30) as f64;
    if runs > max as u128 {
        return Err(format!(
            "the grid holds {runs} runs (schedules x rho x users x tracks x seeds, and the baselines; \
            about {:.1} GB of run specs): more than the {max} allowed; make it smaller, split it into \
            several experiments, or raise experiment.max_runs (--max-runs)",
            gb(bytes)
        )
        .into());
    }
    if bytes > MAX_GRID_BYTES {
        return Err(format!(
            "the grid's {runs} runs would take about {:.1} GB to list (about {} bytes each, most of it each \
            run's copy of its user): more than {:.0} GB; make the users or the grid smaller",
            gb(bytes),
            bytes / runs.max(1),
            gb(MAX_GRID_BYTES)
        )
        .into());
    }
    if let super::config::RenderSelection::Runs(ids) = &config.experiment.render {
        let mut found = vec![false; ids.len()];
        let mut first = String::new();
        for_each_run(config, |r| {
            if r.index == 0 {
                first = r.id.clone();
            }
            for (f, id) in found.iter_mut().zip(ids) {
                *f |= r.matches_id(id);
            }
        });
        if let Some((id, _)) = ids.iter().zip(&found).find(|(_, f)| !**f) {
            return Err(format!("experiment.render: no run has the id {id:?} (the first is {first:?})").into());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_partition() {
        let s: Shard = "1/3".parse().unwrap();
        assert_eq!((s.index, s.count), (1, 3));
        assert!(s.contains(4) && !s.contains(3));
        assert!("3/3".parse::<Shard>().is_err());
        assert!("x".parse::<Shard>().is_err());
    }

    #[test]
    fn labels_are_short_and_unique() {
        let l = music_labels(&[
            PathBuf::from("a/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"),
            PathBuf::from("a/Kevin_MacLeod_-_Vibe_Ace.ogg"),
            PathBuf::from("song.ogg"),
        ]);
        assert_eq!(l, vec!["a_kevin_macleod_vibe_ace", "a_kevin_macleod_vibe_ace-2", "song"]);
        // Songs that share a file name are told apart by their folder.
        let l = music_labels(&[
            PathBuf::from("fof/metal_madness/song.ogg"),
            PathBuf::from("fof/war_of_freedom/song.ogg"),
            PathBuf::from("x/Nebula.ogg"),
        ]);
        assert_eq!(l, vec!["metal_madness_song", "war_of_freedom_song", "nebula"]);
        assert_eq!(sanitize("Hello World!"), "hello_world");
    }

    /// Pinned values: every experiment's hidden targets, noise utilities and synthesis
    /// baselines come from these seeds, so a change here (in the labels, their order, the hash
    /// or its truncation) changes every result, and must be a deliberate one.
    #[test]
    fn seeds_are_pinned() {
        assert_eq!(derive_seed(&[("seed", &1u64.to_le_bytes())]), PINNED[0]);
        assert_eq!(derive_seed(&[("seed", &2u64.to_le_bytes())]), PINNED[1]);
        let text = "[experiment]\nname = \"t\"\nmotion = \"m\"\nmusic = [\"music/Vibe Ace.ogg\"]\nseeds = \
            [7]\nparts = [3]\nbaselines = []\n[[users]]\nname = \"seeker\"\nkind = \"noise\"\n";
        let config = crate::experiment::ExperimentConfig::parse(text, std::path::Path::new("t.toml")).unwrap();
        let spec = &grid(&config)[0];
        assert_eq!((spec.seed, spec.user.as_str(), spec.music_label.as_str()), (7, "seeker", "vibe_ace"));
        assert_eq!(session_seed(spec, 3), PINNED[2]);
        assert_eq!(synthesis_seed(spec, 0), PINNED[3]);
        // The schedule is left out on purpose (paired comparisons): same seed for another.
        let mut other = spec.clone();
        other.schedule = "other".into();
        assert_eq!(session_seed(&other, 3), PINNED[2]);
        assert_ne!(session_seed(spec, 4), PINNED[2]);
    }

    const PINNED: [u64; 4] = [11190716942894839980, 10409338132919044189, 14655685149565634203, 3585970234713382485];
}
