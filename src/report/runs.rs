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
        .col("role", Col::Str(b.iter().map(|x| db.segment_take(x.segment).role().unwrap_or("").to_string()).collect()))
        .col("start_s", Col::F64(b.iter().map(|x| x.start_s).collect()))
        .col("end_s", Col::F64(b.iter().map(|x| x.end_s).collect()))
        .col("s_seg", Col::OptF64(b.iter().map(|x| x.s_seg).collect()))
        .col("cost", Col::F64(b.iter().map(|x| x.cost).collect()))
}
