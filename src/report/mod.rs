//! Reports: tables (Parquet and CSV through polars), figures (PNG and SVG through plotters),
//! the experiment index, and regression checks.

pub mod check;
pub mod comparisons;
pub mod experiment;
pub mod figures;
pub mod measures;
pub mod runs;
pub mod scaling_figures;
pub mod sweep_figures;
pub mod tables;
