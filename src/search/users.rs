//! Simulated choreographers, written in the config, not in code.
//!
//! ```toml
//! [[users]]
//! name = "seeker"
//! kind = "target"                   # likes the candidates nearest its hidden target
//! target = { kind = "random" }      # or { kind = "segment", id = 12 } or { kind = "label", key = "role", value = "follow" }
//! likes = 1                         # how many it likes per round
//! temperature = 0.0                 # softmax noise over -D / temperature (0 = always the nearest)
//! reject_rest = true
//!
//! [[users]]
//! name = "energetic"
//! kind = "intensity"
//! likes = 2
//!
//! [[users]]
//! name = "coin"
//! kind = "random"
//! like_probability = 0.3
//! seed = 7
//!
//! [[users]]
//! name = "by-hand"
//! kind = "scripted"                 # positions within each round's candidates (0-based)
//! rounds = [{ like = [0], reject = [1, 2] }, { like = [3, 4] }]
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::features::FeatureTables;
use crate::motion::MotionDatabase;

/// What a target seeker is looking for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetSpec {
    /// A random segment, drawn from the session's seed.
    Random,
    /// One segment.
    Segment { id: usize },
    /// Any segment whose take carries this label.
    Label { key: String, value: String },
}

/// One scripted round: positions (0-based) of the candidates to like and to reject.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScriptedRound {
    pub like: Vec<usize>,
    pub reject: Vec<usize>,
}

/// A simulated user's policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Policy {
    /// Likes the candidates nearest (by D) to a hidden target, rejects the rest.
    Target {
        target: TargetSpec,
        #[serde(default = "one")]
        likes: usize,
        /// Softmax temperature over -D; 0 chooses the nearest deterministically.
        #[serde(default)]
        temperature: f64,
        #[serde(default = "yes")]
        reject_rest: bool,
    },
    /// Likes the most energetic candidates (highest mean intensity).
    Intensity {
        #[serde(default = "one")]
        likes: usize,
        #[serde(default = "yes")]
        reject_rest: bool,
    },
    /// Likes each candidate with a probability, rejects the others; its own seed.
    Random {
        #[serde(default = "third")]
        like_probability: f64,
        #[serde(default)]
        seed: u64,
    },
    /// A fixed list of decisions per round; rounds past the list judge nothing.
    Scripted { rounds: Vec<ScriptedRound> },
}

fn one() -> usize {
    1
}
fn yes() -> bool {
    true
}
fn third() -> f64 {
    1.0 / 3.0
}

/// A named user as the config writes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UserSpec {
    pub name: String,
    #[serde(flatten)]
    pub policy: Policy,
}

impl Policy {
    /// The built-in policies `target`, `intensity`, `random`.
    pub fn builtin(name: &str) -> Option<Policy> {
        match name {
            "target" => Some(Policy::Target { target: TargetSpec::Random, likes: 1, temperature: 0.0, reject_rest: true }),
            "intensity" => Some(Policy::Intensity { likes: 1, reject_rest: true }),
            "random" => Some(Policy::Random { like_probability: 1.0 / 3.0, seed: 0 }),
            _ => None,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        match self {
            Policy::Target { temperature, .. } if *temperature < 0.0 || !temperature.is_finite() => Err(format!("temperature must be >= 0, got {temperature}")),
            Policy::Random { like_probability, .. } if !(0.0..=1.0).contains(like_probability) => Err(format!("like_probability must lie in [0, 1], got {like_probability}")),
            _ => Ok(()),
        }
    }
}

/// The target a seeker has, resolved against a database.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Segments that count as the target.
    pub segments: Vec<usize>,
}

impl Target {
    /// Smallest D from `m` to any target segment.
    pub fn distance(&self, tables: &FeatureTables, m: usize) -> f64 {
        let measure = tables.measure();
        self.segments.iter().map(|&t| measure.dist(m, t)).fold(f64::INFINITY, f64::min)
    }
}

/// A policy in action: decides likes and rejections for each round.
pub struct Decider {
    policy: Policy,
    rng: ChaCha8Rng,
    pub target: Option<Target>,
}

impl Decider {
    /// Resolves the policy for one session. `seed` drives random targets and softmax noise;
    /// a random user's own seed is mixed in.
    pub fn new(policy: &Policy, db: &MotionDatabase, seed: u64, allowed: &[bool]) -> Result<Decider, String> {
        policy.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let target = match policy {
            Policy::Target { target, .. } => Some(resolve_target(target, db, &mut rng, allowed)?),
            _ => None,
        };
        if let Policy::Random { seed: own, .. } = policy {
            rng = ChaCha8Rng::seed_from_u64(seed ^ own.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        }
        Ok(Decider { policy: policy.clone(), rng, target })
    }

    /// Likes and rejections (segment ids) for one round's candidates.
    pub fn decide(&mut self, round: usize, candidates: &[usize], db: &MotionDatabase) -> (Vec<usize>, Vec<usize>) {
        let tables = db.features();
        match &self.policy {
            Policy::Target { likes, temperature, reject_rest, .. } => {
                let target = self.target.as_ref().expect("target seekers have a target");
                let d: Vec<f64> = candidates.iter().map(|&c| target.distance(tables, c)).collect();
                let chosen = if *temperature <= 0.0 {
                    let mut order: Vec<usize> = (0..candidates.len()).collect();
                    order.sort_by(|&a, &b| d[a].total_cmp(&d[b]).then(candidates[a].cmp(&candidates[b])));
                    order.into_iter().take(*likes).collect::<Vec<_>>()
                } else {
                    softmax_choose(&d, *likes, *temperature, &mut self.rng)
                };
                split(candidates, &chosen, *reject_rest)
            }
            Policy::Intensity { likes, reject_rest } => {
                let mut order: Vec<usize> = (0..candidates.len()).collect();
                let w = |i: usize| db.segments[candidates[i]].mean_intensity;
                order.sort_by(|&a, &b| w(b).total_cmp(&w(a)).then(candidates[a].cmp(&candidates[b])));
                let chosen: Vec<usize> = order.into_iter().take(*likes).collect();
                split(candidates, &chosen, *reject_rest)
            }
            Policy::Random { like_probability, .. } => {
                let p = *like_probability;
                let chosen: Vec<usize> = (0..candidates.len()).filter(|_| self.rng.random::<f64>() < p).collect();
                split(candidates, &chosen, true)
            }
            Policy::Scripted { rounds } => {
                let Some(r) = rounds.get(round) else { return (vec![], vec![]) };
                let pick = |pos: &[usize]| pos.iter().filter_map(|&p| candidates.get(p).copied()).collect::<Vec<_>>();
                (pick(&r.like), pick(&r.reject))
            }
        }
    }
}

fn split(candidates: &[usize], chosen: &[usize], reject_rest: bool) -> (Vec<usize>, Vec<usize>) {
    let liked: Vec<usize> = chosen.iter().map(|&i| candidates[i]).collect();
    let rejected = if reject_rest { candidates.iter().copied().filter(|c| !liked.contains(c)).collect() } else { vec![] };
    (liked, rejected)
}

/// Draws `k` positions without replacement with probabilities proportional to exp(-d / T).
fn softmax_choose(d: &[f64], k: usize, temperature: f64, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut left: Vec<usize> = (0..d.len()).collect();
    let mut out = Vec::new();
    while out.len() < k && !left.is_empty() {
        let lo = left.iter().map(|&i| d[i]).fold(f64::INFINITY, f64::min);
        let w: Vec<f64> = left.iter().map(|&i| (-(d[i] - lo) / temperature).exp()).collect();
        let total: f64 = w.iter().sum();
        let mut x = rng.random::<f64>() * total;
        let mut pick = left.len() - 1;
        for (j, wj) in w.iter().enumerate() {
            if x < *wj {
                pick = j;
                break;
            }
            x -= wj;
        }
        out.push(left.remove(pick));
    }
    out
}

fn resolve_target(spec: &TargetSpec, db: &MotionDatabase, rng: &mut ChaCha8Rng, allowed: &[bool]) -> Result<Target, String> {
    match spec {
        TargetSpec::Random => {
            let pool: Vec<usize> = (0..db.segments.len()).filter(|&s| allowed.get(s).copied().unwrap_or(true)).collect();
            if pool.is_empty() {
                return Err("no segment to draw a target from".into());
            }
            Ok(Target { segments: vec![pool[rng.random_range(0..pool.len())]] })
        }
        TargetSpec::Segment { id } => {
            if *id >= db.segments.len() {
                return Err(format!("target segment {id} does not exist (the database has {})", db.segments.len()));
            }
            Ok(Target { segments: vec![*id] })
        }
        TargetSpec::Label { key, value } => {
            let segments: Vec<usize> = db.segments.iter().filter(|s| db.takes[s.take].labels.get(key) == Some(value)).map(|s| s.id).collect();
            if segments.is_empty() {
                return Err(format!("no segment carries the label {key} = {value:?}"));
            }
            Ok(Target { segments })
        }
    }
}
