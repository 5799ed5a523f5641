//! Reports: tables (Parquet and CSV through polars), figures (PNG and SVG through plotters),
//! the experiment index, and regression checks.

pub mod figures;
pub mod runs;
pub mod tables;
