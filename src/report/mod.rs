//! Reports: tables (Parquet and CSV through polars), figures (PNG and SVG through plotters),
//! the experiment index, and regression checks.
//!
//! The report reads plain data and draws: the record format of an experiment folder
//! ([`layout`]) and the row types of its tables ([`runs`]) live here, the experiment writes
//! them, and [`experiment::build`] reads the folder with a [`experiment::ReportPlan`] the
//! experiment hands over. Nothing here imports the experiment.

pub mod check;
pub mod comparisons;
pub mod experiment;
pub mod feedback;
pub mod figures;
pub mod layout;
pub mod measures;
pub mod runs;
pub mod scaling_figures;
pub mod sessions;
pub mod sweep_figures;
pub mod tables;
pub mod variety_figures;
