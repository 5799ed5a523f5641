//! Tables: built column by column, written as Parquet (list columns kept) and CSV (lists joined
//! with `;`), atomically, through polars; read back and merged for `choreo report`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use polars::prelude::*;

/// One column of a table.
#[derive(Clone, Debug, PartialEq)]
pub enum Col {
    F64(Vec<f64>),
    I64(Vec<i64>),
    U32(Vec<u32>),
    Str(Vec<String>),
    Bool(Vec<bool>),
    OptF64(Vec<Option<f64>>),
    OptBool(Vec<Option<bool>>),
    ListF64(Vec<Vec<f64>>),
    ListU32(Vec<Vec<u32>>),
}

impl Col {
    pub fn len(&self) -> usize {
        match self {
            Col::F64(v) => v.len(),
            Col::I64(v) => v.len(),
            Col::U32(v) => v.len(),
            Col::Str(v) => v.len(),
            Col::Bool(v) => v.len(),
            Col::OptF64(v) => v.len(),
            Col::OptBool(v) => v.len(),
            Col::ListF64(v) => v.len(),
            Col::ListU32(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn to_column(&self, name: &str, flatten_lists: bool) -> Column {
        let n: PlSmallStr = name.into();
        let join = |v: &[String]| v.join(";");
        match self {
            Col::F64(v) => Column::new(n, v),
            Col::I64(v) => Column::new(n, v),
            Col::U32(v) => Column::new(n, v),
            Col::Str(v) => Column::new(n, v),
            Col::Bool(v) => Column::new(n, v),
            Col::OptF64(v) => Column::new(n, v),
            Col::OptBool(v) => Column::new(n, v),
            Col::ListF64(rows) if flatten_lists => Column::new(
                n,
                rows.iter().map(|r| join(&r.iter().map(|x| format!("{x}")).collect::<Vec<_>>())).collect::<Vec<_>>(),
            ),
            Col::ListU32(rows) if flatten_lists => Column::new(
                n,
                rows.iter().map(|r| join(&r.iter().map(|x| x.to_string()).collect::<Vec<_>>())).collect::<Vec<_>>(),
            ),
            Col::ListF64(rows) => {
                let total = rows.iter().map(|r| r.len()).sum();
                let mut b = ListPrimitiveChunkedBuilder::<Float64Type>::new(n, rows.len(), total, DataType::Float64);
                for r in rows {
                    b.append_slice(r);
                }
                b.finish().into_series().into_column()
            }
            Col::ListU32(rows) => {
                let total = rows.iter().map(|r| r.len()).sum();
                let mut b = ListPrimitiveChunkedBuilder::<UInt32Type>::new(n, rows.len(), total, DataType::UInt32);
                for r in rows {
                    b.append_slice(r);
                }
                b.finish().into_series().into_column()
            }
        }
    }
}

/// A table: named columns of equal length.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    pub names: Vec<String>,
    pub cols: Vec<Col>,
}

impl Table {
    pub fn new() -> Table {
        Table::default()
    }

    /// Adds a column (builder style).
    pub fn col(mut self, name: &str, col: Col) -> Table {
        self.names.push(name.to_string());
        self.cols.push(col);
        self
    }

    pub fn rows(&self) -> usize {
        self.cols.first().map(Col::len).unwrap_or(0)
    }

    pub fn to_frame(&self, flatten_lists: bool) -> Result<DataFrame> {
        let n = self.rows();
        for (name, c) in self.names.iter().zip(&self.cols) {
            anyhow::ensure!(c.len() == n, "column {name} has {} rows, expected {n}", c.len());
        }
        let cols = self.names.iter().zip(&self.cols).map(|(name, c)| c.to_column(name, flatten_lists)).collect();
        Ok(DataFrame::new(n, cols)?)
    }

    /// Writes `<dir>/<stem>.parquet` and `<dir>/<stem>.csv`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<[PathBuf; 2]> {
        let pq = dir.join(format!("{stem}.parquet"));
        let csv = dir.join(format!("{stem}.csv"));
        write_parquet(&mut self.to_frame(false)?, &pq)?;
        write_csv(&mut self.to_frame(true)?, &csv)?;
        Ok([pq, csv])
    }
}

/// Writes a frame as Parquet (zstd), atomically.
pub fn write_parquet(df: &mut DataFrame, path: &Path) -> Result<()> {
    crate::util::write_atomic_with(path, |w| {
        ParquetWriter::new(w)
            .with_compression(ParquetCompression::Zstd(None))
            .finish(df)
            .map(|_| ())
            .map_err(std::io::Error::other)
    })
    .with_context(|| format!("writing {}", path.display()))
}

/// Writes a frame as CSV with a header, atomically (list columns must be flattened first).
pub fn write_csv(df: &mut DataFrame, path: &Path) -> Result<()> {
    crate::util::write_atomic_with(path, |w| {
        CsvWriter::new(w).include_header(true).finish(df).map_err(std::io::Error::other)
    })
    .with_context(|| format!("writing {}", path.display()))
}

/// Reads a Parquet file.
pub fn read_parquet(path: &Path) -> Result<DataFrame> {
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    anyhow::Context::with_context(ParquetReader::new(f).finish(), || format!("reading {}", path.display()))
}

/// Stacks frames with the same columns and sorts by `by` (stable).
pub fn concat_sorted(frames: Vec<DataFrame>, by: &[&str]) -> Result<DataFrame> {
    let mut acc = DataFrame::empty();
    for f in frames {
        acc.vstack_mut_owned(f)?;
    }
    acc.rechunk_mut();
    if acc.height() == 0 || by.is_empty() {
        return Ok(acc);
    }
    Ok(acc.sort(by.iter().copied(), SortMultipleOptions::default().with_maintain_order(true))?)
}

/// A frame with list columns turned into `;`-joined strings (for CSV).
pub fn flatten_lists(df: &DataFrame) -> Result<DataFrame> {
    let mut cols = Vec::with_capacity(df.width());
    for c in df.columns() {
        if let DataType::List(_) = c.dtype() {
            let ca = c.list()?;
            let strings: Vec<String> = ca
                .series_iter()
                .map(|o| {
                    o.map(|s| {
                        (0..s.len()).filter_map(|i| s.get(i).ok()).map(|v| v.to_string()).collect::<Vec<_>>().join(";")
                    })
                    .unwrap_or_default()
                })
                .collect();
            cols.push(Column::new(c.name().clone(), strings));
        } else {
            cols.push(c.clone());
        }
    }
    Ok(DataFrame::new(df.height(), cols)?)
}

/// The column `name` as f64 values (ints cast).
pub fn column_f64(df: &DataFrame, name: &str) -> Result<Vec<f64>> {
    let c = anyhow::Context::with_context(df.column(name), || format!("no column {name}"))?;
    let c = c.cast(&DataType::Float64)?;
    Ok(c.f64()?.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
}

/// The column `name` as strings.
pub fn column_str(df: &DataFrame, name: &str) -> Result<Vec<String>> {
    let c = anyhow::Context::with_context(df.column(name), || format!("no column {name}"))?;
    Ok(c.str()?.iter().map(|v| v.unwrap_or("").to_string()).collect())
}

/// Exports a database's tables: takes, segments (with features), and pairwise S_seg and D.
pub fn export_database(db: &crate::features::Database, out: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let takes = Table::new()
        .col("take", Col::U32((0..db.takes.len() as u32).collect()))
        .col("file", Col::Str(db.takes.iter().map(|t| t.path.clone()).collect()))
        .col("role", Col::Str(db.takes.iter().map(|t| t.role().unwrap_or("").to_string()).collect()))
        .col(
            "labels",
            Col::Str(
                db.takes
                    .iter()
                    .map(|t| t.labels.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(";"))
                    .collect(),
            ),
        )
        .col("frames", Col::U32(db.takes.iter().map(|t| t.frames as u32).collect()))
        .col("frame_time_s", Col::F64(db.takes.iter().map(|t| t.frame_time_s).collect()))
        .col("tempo_bpm", Col::F64(db.takes.iter().map(|t| t.tempo_bpm).collect()))
        .col("beats", Col::U32(db.takes.iter().map(|t| t.beats_s.len() as u32).collect()))
        .col("beat_source", Col::Str(db.takes.iter().map(|t| format!("{:?}", t.beat_source).to_lowercase()).collect()));
    files.extend(takes.write(out, "takes")?);
    let f = db.features();
    let segs = &db.segments;
    let k = f.eigen.k;
    let segments = Table::new()
        .col("segment", Col::U32(segs.iter().map(|s| s.id as u32).collect()))
        .col("file", Col::Str(segs.iter().map(|s| db.takes[s.take].path.clone()).collect()))
        .col("role", Col::Str(segs.iter().map(|s| db.takes[s.take].role().unwrap_or("").to_string()).collect()))
        .col(
            "labels",
            Col::Str(
                segs.iter()
                    .map(|s| {
                        db.takes[s.take].labels.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(";")
                    })
                    .collect(),
            ),
        )
        .col("start_frame", Col::U32(segs.iter().map(|s| s.start_frame as u32).collect()))
        .col("end_frame", Col::U32(segs.iter().map(|s| s.end_frame as u32).collect()))
        .col("beats_s", Col::ListF64(segs.iter().map(|s| s.beats_s.clone()).collect()))
        .col("mean_intensity", Col::F64(segs.iter().map(|s| s.mean_intensity).collect()))
        .col("intensity_percentile", Col::F64(f.intensity_percentile.clone()))
        .col(
            "eigenvalues",
            Col::ListF64(
                (0..segs.len())
                    .map(|s| f.eigen.values[s * k..(s + 1) * k].iter().map(|&v| v as f64).collect())
                    .collect(),
            ),
        )
        .col(
            "kinetic",
            Col::ListF64(
                (0..segs.len())
                    .map(|s| {
                        f.kinetic.raw[s * f.kinetic.dim..(s + 1) * f.kinetic.dim].iter().map(|&v| v as f64).collect()
                    })
                    .collect(),
            ),
        )
        .col("successor", Col::OptF64((0..segs.len()).map(|s| db.true_successor(s).map(|x| x as f64)).collect()));
    files.extend(segments.write(out, "segments")?);
    // Pairwise: every stored S_seg, and D where the database is small enough for all pairs.
    let measure = f.measure();
    let dense = f.connectivity.is_dense();
    let (mut a, mut b, mut s, mut d) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..segs.len() {
        for (j, v) in f.connectivity.row(i) {
            a.push(i as u32);
            b.push(j as u32);
            s.push(v as f64);
            d.push(if dense { Some(measure.dist(i, j)) } else { None });
        }
    }
    let pairs =
        Table::new().col("from", Col::U32(a)).col("to", Col::U32(b)).col("s_seg", Col::F64(s)).col("d", Col::OptF64(d));
    files.extend(pairs.write(out, "pairs")?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_round_trip_through_parquet_and_merge() {
        let dir = tempfile::tempdir().unwrap();
        let t = Table::new()
            .col("run", Col::U32(vec![2, 1]))
            .col("x", Col::F64(vec![0.5, 1.5]))
            .col("name", Col::Str(vec!["b".into(), "a".into()]))
            .col("list", Col::ListU32(vec![vec![1, 2], vec![]]));
        let [pq, csv] = t.write(dir.path(), "t").unwrap();
        let back = read_parquet(&pq).unwrap();
        assert_eq!(back.height(), 2);
        assert_eq!(column_f64(&back, "x").unwrap(), vec![0.5, 1.5]);
        let text = std::fs::read_to_string(csv).unwrap();
        assert!(text.starts_with("run,x,name,list"), "{text}");
        assert!(text.contains("1;2"), "{text}");
        let merged = concat_sorted(vec![back.clone(), back], &["run"]).unwrap();
        assert_eq!(column_f64(&merged, "run").unwrap(), vec![1.0, 1.0, 2.0, 2.0]);
        assert_eq!(flatten_lists(&merged).unwrap().height(), 4);
    }
}
