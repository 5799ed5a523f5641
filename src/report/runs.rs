//! Tables of runs: what a synthesis put where, and (for experiments) rounds, runs, junctions.

use super::tables::{Col, Table};
use crate::motion::MotionDatabase;
use crate::synthesis::Plan;

/// The table of a synthesis plan: bar, segment, fixed, source file, times, S_seg, cost.
pub fn plan_table(plan: &Plan, db: &MotionDatabase) -> Table {
    let b = &plan.bars;
    Table::new()
        .col("bar", Col::U32(b.iter().map(|x| x.bar as u32).collect()))
        .col("segment", Col::U32(b.iter().map(|x| x.segment as u32).collect()))
        .col("fixed", Col::Bool(b.iter().map(|x| x.fixed).collect()))
        .col("source_file", Col::Str(b.iter().map(|x| x.source_file.clone()).collect()))
        .col("role", Col::Str(b.iter().map(|x| bar_role(plan, db, x.segment)).collect()))
        .col("start_s", Col::F64(b.iter().map(|x| x.start_s).collect()))
        .col("end_s", Col::F64(b.iter().map(|x| x.end_s).collect()))
        .col("s_seg", Col::OptF64(b.iter().map(|x| x.s_seg).collect()))
        .col("cost", Col::F64(b.iter().map(|x| x.cost).collect()))
}

/// The role a plan's bar shows: `couple` in a couple dance (its segment names the pair by the
/// leader's piece), else the segment's take's role label.
fn bar_role(plan: &Plan, db: &MotionDatabase, segment: usize) -> String {
    if plan.role == "couple" { plan.role.clone() } else { db.segment_take(segment).role().unwrap_or("").to_string() }
}

/// One feedback round of one part of one run (a row of the `rounds` table).
#[derive(Clone, Debug, PartialEq)]
pub struct RoundRow {
    pub run: u32,
    pub part: u32,
    pub round: u32,
    pub tau: f64,
    pub rho: f64,
    pub diversity: f64,
    pub mean_rel: f64,
    pub candidates: Vec<u32>,
    pub liked: Vec<u32>,
    pub rejected: Vec<u32>,
    pub best_target_d: Option<f64>,
    pub target_found: Option<bool>,
    pub hit: Option<bool>,
    pub regret: Option<f64>,
    pub regret_pct: Option<f64>,
    pub phi_div_p10: f64,
    pub phi_div_p90: f64,
    pub phi_sim_p10: f64,
    pub phi_sim_p90: f64,
    /// The feedback kind of the run (`rocchio`, `learned`; empty for `random`, `music_fit`).
    pub feedback: String,
}

/// The `rounds` table: run, part, round, tau, rho, diversity, mean_rel, candidates, liked,
/// rejected, best_target_d, target_found, hit, regret, regret_pct (in the user's own utility,
/// by this round; regret_pct: the percent of the database better than the best shown), and the
/// p10/p90 over the pool of Phi's two terms (`phi_div_*`: D~, `phi_sim_*`: max Sim over L as it
/// entered Phi; for the learned feedback, its UCB as it entered Phi), and the run's feedback
/// kind.
pub fn rounds_table(rows: &[RoundRow]) -> Table {
    Table::new()
        .col("run", Col::U32(rows.iter().map(|r| r.run).collect()))
        .col("part", Col::U32(rows.iter().map(|r| r.part).collect()))
        .col("round", Col::U32(rows.iter().map(|r| r.round).collect()))
        .col("tau", Col::F64(rows.iter().map(|r| r.tau).collect()))
        .col("rho", Col::F64(rows.iter().map(|r| r.rho).collect()))
        .col("diversity", Col::F64(rows.iter().map(|r| r.diversity).collect()))
        .col("mean_rel", Col::F64(rows.iter().map(|r| r.mean_rel).collect()))
        .col("candidates", Col::ListU32(rows.iter().map(|r| r.candidates.clone()).collect()))
        .col("liked", Col::ListU32(rows.iter().map(|r| r.liked.clone()).collect()))
        .col("rejected", Col::ListU32(rows.iter().map(|r| r.rejected.clone()).collect()))
        .col("best_target_d", Col::OptF64(rows.iter().map(|r| r.best_target_d).collect()))
        .col("target_found", Col::OptBool(rows.iter().map(|r| r.target_found).collect()))
        .col("hit", Col::OptBool(rows.iter().map(|r| r.hit).collect()))
        .col("regret", Col::OptF64(rows.iter().map(|r| r.regret).collect()))
        .col("regret_pct", Col::OptF64(rows.iter().map(|r| r.regret_pct).collect()))
        .col("phi_div_p10", Col::F64(rows.iter().map(|r| r.phi_div_p10).collect()))
        .col("phi_div_p90", Col::F64(rows.iter().map(|r| r.phi_div_p90).collect()))
        .col("phi_sim_p10", Col::F64(rows.iter().map(|r| r.phi_sim_p10).collect()))
        .col("phi_sim_p90", Col::F64(rows.iter().map(|r| r.phi_sim_p90).collect()))
        .col("feedback", Col::Str(rows.iter().map(|r| r.feedback.clone()).collect()))
}

/// One bar of one run's synthesized dance (a row of the `junctions` table): the segment it got
/// and the S_seg of the junction into it from the previous bar (none for the first bar).
#[derive(Clone, Debug, PartialEq)]
pub struct JunctionRow {
    pub run: u32,
    pub bar: u32,
    pub segment: u32,
    pub fixed: bool,
    /// Whether the bar was one of the searched parts.
    pub searched: bool,
    pub source_file: String,
    pub s_seg: Option<f64>,
    pub cost: f64,
    /// Whether the bar holds the previous bar's segment's true successor (the database played
    /// back across this junction; None for the first bar).
    pub successor: Option<bool>,
    /// The bar's time warp: its length in the music over its segment's own four counts.
    pub warp: f64,
    /// The angular-velocity jump statistic into this bar (rad/s; None for the first bar), and
    /// the database's own 99th percentile of it.
    pub angular_jump: Option<f64>,
    pub angular_jump_db_p99: f64,
}

/// The `junctions` table: run, bar, segment, fixed, searched, source_file, s_seg, cost,
/// successor, warp, angular_jump, angular_jump_db_p99.
pub fn junctions_table(rows: &[JunctionRow]) -> Table {
    Table::new()
        .col("run", Col::U32(rows.iter().map(|r| r.run).collect()))
        .col("bar", Col::U32(rows.iter().map(|r| r.bar).collect()))
        .col("segment", Col::U32(rows.iter().map(|r| r.segment).collect()))
        .col("fixed", Col::Bool(rows.iter().map(|r| r.fixed).collect()))
        .col("searched", Col::Bool(rows.iter().map(|r| r.searched).collect()))
        .col("source_file", Col::Str(rows.iter().map(|r| r.source_file.clone()).collect()))
        .col("s_seg", Col::OptF64(rows.iter().map(|r| r.s_seg).collect()))
        .col("cost", Col::F64(rows.iter().map(|r| r.cost).collect()))
        .col("successor", Col::OptBool(rows.iter().map(|r| r.successor).collect()))
        .col("warp", Col::F64(rows.iter().map(|r| r.warp).collect()))
        .col("angular_jump", Col::OptF64(rows.iter().map(|r| r.angular_jump).collect()))
        .col("angular_jump_db_p99", Col::F64(rows.iter().map(|r| r.angular_jump_db_p99).collect()))
}

/// One run of an experiment (a row of the `runs` table): its grid point, what the search
/// found, and the measures of the final dance. NaN / null where a measure does not apply.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct RunRow {
    pub run: u32,
    pub run_id: String,
    /// The schedule's name, or the baseline's (`random`, `music_fit`, `no_feedback`).
    pub schedule: String,
    /// The schedule whose tau and rho the run used (a `no_feedback` run's mirror; empty for
    /// `random` and `music_fit`).
    pub schedule_of: String,
    pub normalize_sim: bool,
    /// The schedule's feedback space (`eigen`, `kinetic`; empty: the features' default).
    pub feedback_space: String,
    /// How feedback moved the search (`rocchio`, `learned`; empty for `random`, `music_fit`).
    pub feedback: String,
    /// The user's taste in words (a drawn style's weights, a target's space, a table), how it
    /// varies between sessions (`fixed`, `seed`, `session`: what the comparisons cluster by),
    /// and its decision rule.
    pub taste: String,
    pub taste_unit: String,
    pub decider: String,
    /// Mean over parts of hit by round 1, 3, 5 and the last (users with a utility).
    pub hit: Vec<Option<f64>>,
    /// Mean over parts of regret by round 1, 3, 5 and the last.
    pub regret: Vec<Option<f64>>,
    /// The tau schedule's label.
    pub tau: String,
    /// The rho value (or the schedule's own rho label).
    pub rho: String,
    pub user: String,
    pub music: String,
    pub seed: i64,
    /// Parts searched, and parts skipped because the song is shorter.
    pub parts: Vec<u32>,
    pub parts_skipped: Vec<u32>,
    pub rounds: u32,
    /// Per searched part: first round index + 1 at which the target was found, NaN if never
    /// (empty for users without a target).
    pub rounds_to_target: Vec<f64>,
    pub targets_found: u32,
    /// Share of searched parts whose target was found (users with a target).
    pub target_found_fraction: Option<f64>,
    /// Mean over parts of rounds-to-target, a part never found counting as rounds + 1
    /// (censored), so that the mean is always defined.
    pub mean_rounds_to_target: Option<f64>,
    /// Mean over parts of the last round's diversity, and of all rounds' diversity.
    pub final_diversity: f64,
    pub mean_diversity: f64,
    /// Mean over parts of the smallest D to the target shown by the last round.
    pub final_best_target_d: Option<f64>,
    pub bars: u32,
    pub fixed_bars: u32,
    pub mean_s_seg: f64,
    pub min_s_seg: f64,
    pub random_mean_s_seg: f64,
    pub total_cost: f64,
    pub bas_sigma_s: f64,
    pub bas_music_to_motion: f64,
    pub bas_motion_to_music: f64,
    pub random_bas_music_to_motion: Option<f64>,
    pub random_bas_motion_to_music: Option<f64>,
    pub original_bas_music_to_motion: Option<f64>,
    pub original_bas_motion_to_music: Option<f64>,
    pub physical_foot_contact: Option<f64>,
    pub foot_skating_ratio: Option<f64>,
    pub junction_max_speed_m_s: f64,
    pub inside_max_speed_m_s: f64,
    pub fid_k: Option<f64>,
    pub div_k: Option<f64>,
    pub fid_g: Option<f64>,
    pub div_g: Option<f64>,
    /// Share of junctions that play the database back (true successors), the longest such
    /// stretch and the longest run of bars from one take (bars), and the takes used.
    pub successor_share: f64,
    pub longest_replay_bars: u32,
    pub longest_take_run_bars: u32,
    pub takes_used: u32,
    pub segments_used: u32,
    /// The role the dance kept (`lead`, `follow`, `any`, `couple`) and its role switches
    /// between adjacent bars (0 wanted for every role but `any`).
    pub role: String,
    pub role_switches: u32,
    /// Share of junctions whose angular-velocity jump is above the database's 99th percentile.
    pub junction_jump_share: f64,
    /// The placed segments' time warps: smallest, median, largest.
    pub warp_min: f64,
    pub warp_median: f64,
    pub warp_max: f64,
    /// The video, relative to the experiment folder; empty when not rendered.
    pub video: String,
}

/// The `runs` table, one row per run, columns as in [`RunRow`].
pub fn runs_table(rows: &[RunRow]) -> Table {
    let f = |g: fn(&RunRow) -> f64| Col::F64(rows.iter().map(g).collect());
    let o = |g: fn(&RunRow) -> Option<f64>| Col::OptF64(rows.iter().map(g).collect());
    let s = |g: fn(&RunRow) -> &str| Col::Str(rows.iter().map(|r| g(r).to_string()).collect());
    Table::new()
        .col("run", Col::U32(rows.iter().map(|r| r.run).collect()))
        .col("run_id", s(|r| &r.run_id))
        .col("schedule", s(|r| &r.schedule))
        .col("schedule_of", s(|r| &r.schedule_of))
        .col("normalize_sim", Col::Bool(rows.iter().map(|r| r.normalize_sim).collect()))
        .col("feedback_space", s(|r| &r.feedback_space))
        .col("feedback", s(|r| &r.feedback))
        .col("taste", s(|r| &r.taste))
        .col("taste_unit", s(|r| &r.taste_unit))
        .col("decider", s(|r| &r.decider))
        .col("hit_1", o(|r| r.hit.first().copied().flatten()))
        .col("hit_3", o(|r| r.hit.get(1).copied().flatten()))
        .col("hit_5", o(|r| r.hit.get(2).copied().flatten()))
        .col("hit_last", o(|r| r.hit.get(3).copied().flatten()))
        .col("regret_1", o(|r| r.regret.first().copied().flatten()))
        .col("regret_3", o(|r| r.regret.get(1).copied().flatten()))
        .col("regret_5", o(|r| r.regret.get(2).copied().flatten()))
        .col("regret_last", o(|r| r.regret.get(3).copied().flatten()))
        .col("tau", s(|r| &r.tau))
        .col("rho", s(|r| &r.rho))
        .col("user", s(|r| &r.user))
        .col("music", s(|r| &r.music))
        .col("seed", Col::I64(rows.iter().map(|r| r.seed).collect()))
        .col("parts", Col::ListU32(rows.iter().map(|r| r.parts.clone()).collect()))
        .col("parts_skipped", Col::ListU32(rows.iter().map(|r| r.parts_skipped.clone()).collect()))
        .col("rounds", Col::U32(rows.iter().map(|r| r.rounds).collect()))
        .col("rounds_to_target", Col::ListF64(rows.iter().map(|r| r.rounds_to_target.clone()).collect()))
        .col("targets_found", Col::U32(rows.iter().map(|r| r.targets_found).collect()))
        .col("target_found_fraction", o(|r| r.target_found_fraction))
        .col("mean_rounds_to_target", o(|r| r.mean_rounds_to_target))
        .col("final_diversity", f(|r| r.final_diversity))
        .col("mean_diversity", f(|r| r.mean_diversity))
        .col("final_best_target_d", o(|r| r.final_best_target_d))
        .col("bars", Col::U32(rows.iter().map(|r| r.bars).collect()))
        .col("fixed_bars", Col::U32(rows.iter().map(|r| r.fixed_bars).collect()))
        .col("mean_s_seg", f(|r| r.mean_s_seg))
        .col("min_s_seg", f(|r| r.min_s_seg))
        .col("random_mean_s_seg", f(|r| r.random_mean_s_seg))
        .col("total_cost", f(|r| r.total_cost))
        .col("bas_sigma_s", f(|r| r.bas_sigma_s))
        .col("bas_music_to_motion", f(|r| r.bas_music_to_motion))
        .col("bas_motion_to_music", f(|r| r.bas_motion_to_music))
        .col("random_bas_music_to_motion", o(|r| r.random_bas_music_to_motion))
        .col("random_bas_motion_to_music", o(|r| r.random_bas_motion_to_music))
        .col("original_bas_music_to_motion", o(|r| r.original_bas_music_to_motion))
        .col("original_bas_motion_to_music", o(|r| r.original_bas_motion_to_music))
        .col("physical_foot_contact", o(|r| r.physical_foot_contact))
        .col("foot_skating_ratio", o(|r| r.foot_skating_ratio))
        .col("junction_max_speed_m_s", f(|r| r.junction_max_speed_m_s))
        .col("inside_max_speed_m_s", f(|r| r.inside_max_speed_m_s))
        .col("fid_k", o(|r| r.fid_k))
        .col("div_k", o(|r| r.div_k))
        .col("fid_g", o(|r| r.fid_g))
        .col("div_g", o(|r| r.div_g))
        .col("successor_share", f(|r| r.successor_share))
        .col("longest_replay_bars", Col::U32(rows.iter().map(|r| r.longest_replay_bars).collect()))
        .col("longest_take_run_bars", Col::U32(rows.iter().map(|r| r.longest_take_run_bars).collect()))
        .col("takes_used", Col::U32(rows.iter().map(|r| r.takes_used).collect()))
        .col("role", Col::Str(rows.iter().map(|r| r.role.clone()).collect()))
        .col("role_switches", Col::U32(rows.iter().map(|r| r.role_switches).collect()))
        .col("segments_used", Col::U32(rows.iter().map(|r| r.segments_used).collect()))
        .col("junction_jump_share", f(|r| r.junction_jump_share))
        .col("warp_min", f(|r| r.warp_min))
        .col("warp_median", f(|r| r.warp_median))
        .col("warp_max", f(|r| r.warp_max))
        .col("video", s(|r| &r.video))
}
