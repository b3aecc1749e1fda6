//! The scaling table (`scaling/1`, docs/schemas.md): one row per quantity
//! and μ of the ensemble analysis (grancool-scaling's `analysis::Row`),
//! written by the scale stage and read by publish, the report and compare.

use grancool_scaling::analysis::Row;
use grancool_scaling::quantity::Quantity;

use grancool_io::{Column, FileError, Table};

pub(crate) const SCALING_SCHEMA: &str = "scaling/1";

/// The rows as a table; `t` is the time of a per-time row (a window of
/// one point) and NaN otherwise.
pub fn rows_table(rows: &[Row]) -> Table {
    let s = |g: fn(&Row) -> String| Column::Str(rows.iter().map(g).collect());
    let f = |g: fn(&Row) -> f64| Column::F64(rows.iter().map(g).collect());
    let mut t = Table::new()
        .with("quantity", s(|r| r.quantity.name()))
        .with("mu", f(|r| r.mu))
        .with("value", f(|r| r.value))
        .with("error", f(|r| r.error))
        .with("window_lo", f(|r| r.window.0))
        .with("window_hi", f(|r| r.window.1))
        .with(
            "t",
            f(|r| {
                if r.window.0 == r.window.1 {
                    r.window.0
                } else {
                    f64::NAN
                }
            }),
        )
        .with("method", s(|r| r.method.clone()))
        .with("note", s(|r| r.note.clone()))
        .with(
            "n_runs",
            Column::U64(rows.iter().map(|r| r.n_runs as u64).collect()),
        );
    t.set_meta("grancool.schema", SCALING_SCHEMA);
    t
}

/// The rows of a scaling table read back.
pub fn read_rows(t: &Table) -> Result<Vec<Row>, FileError> {
    let (q, mu, v, e, lo, hi, me, no, nr) = (
        t.str("quantity")?,
        t.f64("mu")?,
        t.f64("value")?,
        t.f64("error")?,
        t.f64("window_lo")?,
        t.f64("window_hi")?,
        t.str("method")?,
        t.str("note")?,
        t.u64("n_runs")?,
    );
    let path = t.source.clone().unwrap_or_default();
    (0..t.n_rows())
        .map(|k| {
            let quantity = Quantity::parse(&q[k]).ok_or_else(|| {
                FileError::field(
                    &path,
                    "quantity",
                    format!("row {k}: {:?} is no quantity of the scaling table", q[k]),
                )
            })?;
            Ok(Row {
                quantity,
                mu: mu[k],
                value: v[k],
                error: e[k],
                window: (lo[k], hi[k]),
                method: me[k].clone(),
                note: no[k].clone(),
                n_runs: nr[k] as usize,
            })
        })
        .collect()
}
