//! `choreo scale CONFIG`: the scaling experiment (time and peak memory of each stage against
//! the database size and the song length, with log-log slopes).

use anyhow::Result;

use super::GlobalArgs;
use super::study::{Study, StudyArgs};
use crate::experiment::scaling::{self, ScalingConfig, ScalingResult};

pub fn run(args: StudyArgs, global: &GlobalArgs) -> Result<()> {
    super::study::run(
        args,
        global,
        Study::<ScalingConfig, ScalingResult> {
            name: |c| &c.scaling.name,
            compute: |c| scaling::run(c),
            write: |r, out, c| r.write(out, c).map(drop),
            report: |r| (r.markdown(), Vec::new()),
        },
    )
}
