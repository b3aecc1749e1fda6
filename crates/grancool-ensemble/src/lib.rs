//! # grancool-ensemble
//!
//! The ensemble edge of the pipeline (… → correlate → **aggregate** → scale →
//! report): the only crate that uses polars, so that everything else builds
//! and tests without it, and the runner sees only grancool tables. Tables
//! come in as [`grancool_io::Table`]s (read with arrow-rs) and go out the
//! same way; polars does the group-bys and SQL.
//!
//! - [`mean_lengths`] ([`aggregate_lengths`] on frames): mean, standard
//!   deviation, standard error and count of every length estimator over
//!   runs, per (μ, t). These `l_*_mean` are arithmetic means over runs at
//!   each time (the published `lengths_mean` table); the scaling table's
//!   per-time `l_v` rows are geometric means (grancool-scaling's
//!   `ensemble`, the mean the growth fits use, in log space).
//! - [`mean_curves`] ([`aggregate_curves`]): the same for C(r) or S(k), per
//!   (field, μ, t, r|k).
//! - [`query_tables`] ([`query`]): a polars SQL query over named tables.

use grancool_io::{Column as TCol, Table};
use polars::prelude::*;
use polars::sql::SQLContext;

/// A grancool table as a polars DataFrame (same column names and types).
pub fn to_frame(t: &Table) -> PolarsResult<DataFrame> {
    let cols: Vec<Column> = t
        .columns
        .iter()
        .map(|(name, c)| {
            let name: PlSmallStr = name.as_str().into();
            match c {
                // NaN marks a missing value in the files: null here, as
                // polars users expect (IS NULL, skipped by aggregations).
                TCol::F64(v) => Column::new(
                    name,
                    v.iter()
                        .map(|x| (!x.is_nan()).then_some(*x))
                        .collect::<Vec<Option<f64>>>(),
                ),
                TCol::U32(v) => Column::new(name, v),
                TCol::U64(v) => Column::new(name, v),
                TCol::I64(v) => Column::new(name, v),
                TCol::Str(v) => Column::new(name, v),
            }
        })
        .collect();
    DataFrame::new_infer_height(cols)
}

/// A DataFrame back as a grancool table (f64, u32, u64, i64 and string
/// columns; other types are cast to f64 or string).
pub fn from_frame(df: &DataFrame) -> PolarsResult<Table> {
    let mut t = Table::new();
    for c in df.columns() {
        let s = c.as_materialized_series();
        let name = c.name().as_str();
        let col = match s.dtype() {
            DataType::UInt32 => TCol::U32(s.u32()?.into_no_null_iter().collect()),
            DataType::UInt64 => TCol::U64(s.u64()?.into_no_null_iter().collect()),
            DataType::Int64 => TCol::I64(s.i64()?.into_no_null_iter().collect()),
            DataType::String => TCol::Str(
                s.str()?
                    .iter()
                    .map(|v| v.unwrap_or("").to_string())
                    .collect(),
            ),
            DataType::Float64 => {
                TCol::F64(s.f64()?.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
            }
            _ => {
                let f = s.cast(&DataType::Float64)?;
                TCol::F64(f.f64()?.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
            }
        };
        t.push(name, col);
    }
    Ok(t)
}

fn stats(name: &str) -> [Expr; 4] {
    [
        col(name).mean().alias(format!("{name}_mean")),
        col(name).std(1).alias(format!("{name}_std")),
        (col(name).std(1) / col(name).count().cast(DataType::Float64).sqrt())
            .alias(format!("{name}_err")),
        col(name)
            .count()
            .cast(DataType::UInt64)
            .alias(format!("{name}_n")),
    ]
}

/// Per (μ, t): statistics over runs of every length estimator (`l_*`), the
/// amplitudes (`amp_*`) and the void fraction (NaN values, where an
/// estimator is undefined, are left out of the statistics).
pub fn aggregate_lengths(lengths: &DataFrame) -> PolarsResult<DataFrame> {
    let names: Vec<String> = lengths
        .get_column_names()
        .iter()
        .map(std::string::ToString::to_string)
        .filter(|n| n.starts_with("l_") || n.starts_with("amp_") || n == "void_fraction")
        .collect();
    let mut aggs: Vec<Expr> = Vec::new();
    for n in &names {
        aggs.extend(stats(n));
    }
    lengths
        .clone()
        .lazy()
        .with_columns(
            names
                .iter()
                .map(|n| col(n.as_str()).fill_nan(lit(NULL)).alias(n.as_str()))
                .collect::<Vec<_>>(),
        )
        .group_by([col("mu"), col("t")])
        .agg(aggs)
        .sort(["mu", "t"], SortMultipleOptions::default())
        .collect()
}

/// Per (field, μ, t, x): statistics of y over runs; x is `r` or `k`, y is
/// `c` or `s`.
pub fn aggregate_curves(curves: &DataFrame, x: &str, y: &str) -> PolarsResult<DataFrame> {
    curves
        .clone()
        .lazy()
        .group_by([col("field"), col("mu"), col("t"), col(x)])
        .agg(stats(y))
        .sort(["field", "mu", "t", x], SortMultipleOptions::default())
        .collect()
}

/// What failed, with polars's error as its source.
#[derive(Debug, thiserror::Error)]
#[error("{what}")]
pub struct EnsembleError {
    pub what: &'static str,
    #[source]
    pub source: PolarsError,
}

fn failed(what: &'static str) -> impl Fn(PolarsError) -> EnsembleError {
    move |source| EnsembleError { what, source }
}

/// [`aggregate_lengths`] of a lengths table, as a table.
pub fn mean_lengths(t: &Table) -> Result<Table, EnsembleError> {
    to_frame(t)
        .and_then(|df| aggregate_lengths(&df))
        .and_then(|df| from_frame(&df))
        .map_err(failed("the ensemble means of the lengths"))
}

/// [`aggregate_curves`] of a correlation or structure table, as a table.
pub fn mean_curves(t: &Table, x: &str, y: &str) -> Result<Table, EnsembleError> {
    to_frame(t)
        .and_then(|df| aggregate_curves(&df, x, y))
        .and_then(|df| from_frame(&df))
        .map_err(failed("the ensemble means of the curves"))
}

/// The result of [`query_tables`].
pub struct QueryResult(DataFrame);

impl QueryResult {
    pub fn height(&self) -> usize {
        self.0.height()
    }

    pub fn width(&self) -> usize {
        self.0.width()
    }

    /// As text ([`render`]).
    pub fn render(&self, csv: bool) -> String {
        render(&self.0, csv)
    }

    pub fn to_table(&self) -> Result<Table, EnsembleError> {
        from_frame(&self.0).map_err(failed("the query's result as a table"))
    }
}

/// [`query`] over named grancool tables; polars's error is the source.
pub fn query_tables(tables: &[(String, Table)], sql: &str) -> Result<QueryResult, EnsembleError> {
    let frames = tables
        .iter()
        .map(|(n, t)| Ok((n.as_str(), to_frame(t)?)))
        .collect::<PolarsResult<Vec<_>>>()
        .map_err(failed("the tables as frames"))?;
    query(&frames, sql)
        .map(QueryResult)
        .map_err(failed("the SQL query"))
}

/// Runs a polars SQL query over the named tables.
pub fn query(tables: &[(&str, DataFrame)], sql: &str) -> PolarsResult<DataFrame> {
    let mut ctx = SQLContext::new();
    for (name, df) in tables {
        ctx.register(name, df.clone().lazy());
    }
    ctx.execute(sql)?.collect()
}

/// A float in the fewest characters that give it back exactly: plain
/// decimals between 1e-4 and 1e15, exponent form outside.
pub fn compact(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A DataFrame as aligned text (or CSV with `csv`), every row; nulls as
/// `null` (empty in CSV).
pub fn render(df: &DataFrame, csv: bool) -> String {
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(std::string::ToString::to_string)
        .collect();
    let cells: Vec<Vec<String>> = (0..df.height())
        .map(|r| {
            df.columns()
                .iter()
                .map(|c| match c.get(r) {
                    Ok(AnyValue::String(s)) => s.to_string(),
                    Ok(AnyValue::StringOwned(s)) => s.to_string(),
                    Ok(AnyValue::Null) if csv => String::new(),
                    Ok(AnyValue::Null) => "null".into(),
                    Ok(AnyValue::Float64(v)) => compact(v),
                    Ok(v) => format!("{v}"),
                    Err(_) => "?".into(),
                })
                .collect()
        })
        .collect();
    if csv {
        // A real CSV writer: fields with commas or quotes are quoted.
        let mut w = csv::Writer::from_writer(Vec::new());
        let _ = w.write_record(&names);
        for row in &cells {
            let _ = w.write_record(row);
        }
        return w
            .into_inner()
            .map(|b| String::from_utf8_lossy(&b).into_owned())
            .unwrap_or_default();
    }
    let width: Vec<usize> = (0..names.len())
        .map(|k| {
            cells
                .iter()
                .map(|r| r[k].len())
                .chain([names[k].len()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |row: &[String]| -> String {
        row.iter()
            .zip(&width)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect::<Vec<_>>()
            .join("  ")
            + "\n"
    };
    let mut out = line(&names);
    for row in &cells {
        out.push_str(&line(row));
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn floats_print_compactly_and_exactly() {
        for v in [
            -4.547473508864641e-13,
            1e-5,
            0.25,
            3.0,
            123456.789,
            2.5e16,
            0.0,
        ] {
            let s = super::compact(v);
            assert!(s.len() <= 22, "{s}");
            assert_eq!(s.parse::<f64>().unwrap(), v, "{s}");
        }
        assert_eq!(
            super::compact(-4.547473508864641e-13),
            "-4.547473508864641e-13"
        );
        assert_eq!(super::compact(0.25), "0.25");
    }

    use super::*;

    fn lengths() -> Table {
        // Two runs at two times; run 2 has no length at t = 1.
        Table::new()
            .with("t", TCol::F64(vec![1.0, 2.0, 1.0, 2.0]))
            .with("mu", TCol::F64(vec![0.1; 4]))
            .with("seed", TCol::U64(vec![1, 1, 2, 2]))
            .with("l_v", TCol::F64(vec![1.0, 2.0, f64::NAN, 4.0]))
            .with("l_rho", TCol::F64(vec![1.0, 1.0, 3.0, 1.0]))
    }

    #[test]
    fn lengths_aggregate_by_hand() {
        let df = aggregate_lengths(&to_frame(&lengths()).unwrap()).unwrap();
        let t = from_frame(&df).unwrap();
        assert_eq!(t.f64("t").unwrap(), &[1.0, 2.0]);
        assert_eq!(t.f64("l_v_mean").unwrap(), &[1.0, 3.0]);
        assert_eq!(t.u64("l_v_n").unwrap(), &[1, 2]);
        // std of (2, 4) with ddof 1 = sqrt 2; error sqrt 2 / sqrt 2 = 1.
        assert!((t.f64("l_v_std").unwrap()[1] - 2f64.sqrt()).abs() < 1e-12);
        assert!((t.f64("l_v_err").unwrap()[1] - 1.0).abs() < 1e-12);
        assert_eq!(t.f64("l_rho_mean").unwrap(), &[2.0, 1.0]);
    }

    #[test]
    fn sql_over_tables_and_round_trip() {
        let df = to_frame(&lengths()).unwrap();
        let out = query(
            &[("lengths", df.clone())],
            "SELECT seed, MAX(l_rho) AS m FROM lengths GROUP BY seed ORDER BY seed",
        )
        .unwrap();
        let t = from_frame(&out).unwrap();
        assert_eq!(t.u64("seed").unwrap(), &[1, 2]);
        assert_eq!(t.f64("m").unwrap(), &[1.0, 3.0]);
        let back = from_frame(&df).unwrap();
        assert_eq!(back.u64("seed").unwrap(), lengths().u64("seed").unwrap());
        let text = render(&out, true);
        assert_eq!(text, "seed,m\n1,1\n2,3\n");
        assert!(query(&[("lengths", df)], "SELECT nope FROM lengths").is_err());
    }

    #[test]
    fn curves_aggregate() {
        let t = Table::new()
            .with("field", TCol::Str(vec!["velocity".into(); 4]))
            .with("t", TCol::F64(vec![1.0; 4]))
            .with("mu", TCol::F64(vec![0.1; 4]))
            .with("seed", TCol::U64(vec![1, 1, 2, 2]))
            .with("r", TCol::F64(vec![0.0, 1.0, 0.0, 1.0]))
            .with("c", TCol::F64(vec![1.0, 0.5, 1.0, 0.7]));
        let out = from_frame(&aggregate_curves(&to_frame(&t).unwrap(), "r", "c").unwrap()).unwrap();
        assert_eq!(out.f64("r").unwrap(), &[0.0, 1.0]);
        assert!((out.f64("c_mean").unwrap()[1] - 0.6).abs() < 1e-12);
        assert_eq!(out.u64("c_n").unwrap(), &[2, 2]);
    }
}
