//! `choreo variety CONFIG`: the variety experiment (naturalness against variety over settings
//! of the synthesis's variety controls, with a Pareto figure).

use anyhow::Result;

use super::GlobalArgs;
use super::study::{Study, StudyArgs};
use crate::experiment::variety::{self, VarietyConfig, VarietyResult};

pub fn run(args: StudyArgs, global: &GlobalArgs) -> Result<()> {
    super::study::run(
        args,
        global,
        Study::<VarietyConfig, VarietyResult> {
            name: |c| &c.variety.name,
            compute: |c| variety::run(c),
            write: |r, out, c| r.write(out, c).map(drop),
            report: |r| (r.markdown(), r.skipped.clone()),
        },
    )
}
