//! The correlate stage's three tables (docs/schemas.md): `correlation.parquet`
//! (`corr/1`: C(r) shells), `structure.parquet` (`struct/1`: S(k) shells)
//! and `lengths.parquet` (`lengths/3`: every length estimator of every
//! field at each snapshot), written by correlate and read by the analysis,
//! publish and the report.

use grancool_core::estimator::{ESTIMATORS, Field};
use std::path::Path;

use grancool_correlate::Lengths;

use grancool_io::{Column, FileError, Table};

pub(crate) const CORR_SCHEMA: &str = "corr/1";
pub(crate) const STRUCT_SCHEMA: &str = "struct/1";
/// The lengths table's schema; part of the correlate stage's cache key, so
/// a new schema recomputes the stage without rerunning md.
pub(crate) const LENGTHS_SCHEMA: &str = "lengths/3";

/// The fields analysed, as named in the `field` column and, by
/// their registry prefixes ([`Field::prefix`]), in the lengths table's
/// column names.
pub(crate) const FIELDS: [&str; 3] = ["velocity", "velocity_masked", "density"];

/// One shell of C(r) (x = r, y = c) or S(k) (x = k, y = s) of one field
/// at one snapshot.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ShellRow {
    pub field: String,
    pub t: f64,
    pub step: u64,
    pub mu: f64,
    pub seed: u64,
    pub x: f64,
    pub y: f64,
    /// Lattice vectors in the shell.
    pub count: u64,
}

/// One row of the lengths table: a snapshot's estimators of each field.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LengthRow {
    pub t: f64,
    pub step: u64,
    pub mu: f64,
    pub seed: u64,
    /// In the order of [`FIELDS`].
    pub fields: [Lengths; 3],
    pub n_void: u64,
    pub void_fraction: f64,
    /// Grid cells a side.
    pub m: u64,
    /// Box side L.
    pub box_l: f64,
}

/// Shell rows as a table; `x`, `y` name the two value columns.
pub(crate) fn shell_table(rows: &[ShellRow], x: &str, y: &str, schema: &str) -> Table {
    let f = |g: fn(&ShellRow) -> f64| Column::F64(rows.iter().map(g).collect());
    let u = |g: fn(&ShellRow) -> u64| Column::U64(rows.iter().map(g).collect());
    let mut t = Table::new()
        .with(
            "field",
            Column::Str(rows.iter().map(|r| r.field.clone()).collect()),
        )
        .with("t", f(|r| r.t))
        .with("step", u(|r| r.step))
        .with("mu", f(|r| r.mu))
        .with("seed", u(|r| r.seed))
        .with(x, f(|r| r.x))
        .with(y, f(|r| r.y))
        .with("count", u(|r| r.count));
    t.set_meta("grancool.schema", schema);
    t
}

/// The lengths table; an estimator that does not exist is NaN.
pub(crate) fn lengths_table(l: &[LengthRow]) -> Table {
    let f = |g: &dyn Fn(&LengthRow) -> f64| Column::F64(l.iter().map(g).collect());
    let mut t = Table::new()
        .with("t", f(&|r| r.t))
        .with("step", Column::U64(l.iter().map(|r| r.step).collect()))
        .with("mu", f(&|r| r.mu))
        .with("seed", Column::U64(l.iter().map(|r| r.seed).collect()));
    let nan = |x: Option<f64>| x.unwrap_or(f64::NAN);
    // Every length of the registry, field by field, then the field's
    // amplitude.
    for (k, field) in Field::ALL.iter().enumerate() {
        for e in ESTIMATORS.iter().filter(|e| e.field == *field) {
            t.push(e.column, f(&|r| nan(r.fields[k].of(e.measure))));
        }
        t.push(
            &format!("amp_{}", field.prefix()),
            f(&|r| r.fields[k].amplitude),
        );
    }
    t.push("n_void", Column::U64(l.iter().map(|r| r.n_void).collect()));
    t.push("void_fraction", f(&|r| r.void_fraction));
    t.push("m", Column::U64(l.iter().map(|r| r.m).collect()));
    t.push("box_l", f(&|r| r.box_l));
    t.set_meta("grancool.schema", LENGTHS_SCHEMA);
    t
}

/// Writes the three tables into `dir`.
pub(crate) fn write_correlation(
    dir: &Path,
    corr: &[ShellRow],
    strc: &[ShellRow],
    lens: &[LengthRow],
) -> Result<(), FileError> {
    shell_table(corr, "r", "c", CORR_SCHEMA).write(&dir.join("correlation.parquet"))?;
    shell_table(strc, "k", "s", STRUCT_SCHEMA).write(&dir.join("structure.parquet"))?;
    lengths_table(lens).write(&dir.join("lengths.parquet"))
}

/// (t, x, y) of one field's shells in a correlation or structure table.
pub(crate) fn read_shells(
    path: &Path,
    field: &str,
    x: &str,
    y: &str,
) -> Result<Vec<(f64, f64, f64)>, FileError> {
    let t = Table::read(path)?;
    let (f, tt, xx, yy) = (t.str("field")?, t.f64("t")?, t.f64(x)?, t.f64(y)?);
    Ok((0..t.n_rows())
        .filter(|&k| f[k] == field)
        .map(|k| (tt[k], xx[k], yy[k]))
        .collect())
}
