//! The grid file (`grid/1`, docs/schemas.md): one coarse-grained snapshot,
//! one row per cell in C order, written by the coarse stage and read by
//! correlate and the report.

use std::path::Path;

use grancool_coarse::{CoarseField, VOID_POLICY};
use grancool_core::RunMeta;
use ndarray::{Array3, Array4};

use grancool_io::{Column, FileError, Table};

pub(crate) const GRID_SCHEMA: &str = "grid/1";

/// The grid as a table: one row per cell in C order (ix slowest).
pub(crate) fn grid_table(f: &CoarseField, meta: &RunMeta) -> Table {
    let m = f.m;
    let cells = m * m * m;
    let mut ix = Vec::with_capacity(cells);
    let (mut iy, mut iz) = (ix.clone(), ix.clone());
    for i in 0..m as u32 {
        for j in 0..m as u32 {
            for k in 0..m as u32 {
                ix.push(i);
                iy.push(j);
                iz.push(k);
            }
        }
    }
    let comp = |a: &Array4<f64>, c: usize| {
        Column::F64(a.index_axis(ndarray::Axis(0), c).iter().copied().collect())
    };
    let mut t = Table::new()
        .with("ix", Column::U32(ix))
        .with("iy", Column::U32(iy))
        .with("iz", Column::U32(iz))
        .with("n", Column::U32(f.count.iter().copied().collect()))
        .with("ux", comp(&f.u, 0))
        .with("uy", comp(&f.u, 1))
        .with("uz", comp(&f.u, 2))
        .with("psi_x", comp(&f.psi, 0))
        .with("psi_y", comp(&f.psi, 1))
        .with("psi_z", comp(&f.psi, 2));
    t.set_meta("grancool.schema", GRID_SCHEMA);
    t.set_meta("m", m);
    t.set_meta("l", f.l);
    t.set_meta("cell_side", f.cell_side());
    t.set_meta("t", meta.t);
    t.set_meta("step", meta.step);
    t.set_meta("seed", meta.seed);
    t.set_meta("mu", meta.model.mu);
    t.set_meta("phase", &meta.phase);
    t.set_meta("void_policy", VOID_POLICY);
    t.set_meta("n_void", f.n_void());
    t
}

/// A grid file read back, with its time and identity.
pub struct GridFile {
    pub field: CoarseField,
    pub t: f64,
    pub step: u64,
    pub seed: u64,
    pub mu: f64,
}

/// The largest grid read: 2048³ cells (8.6e9 rows, beyond any memory here).
const MAX_M: usize = 2048;

pub fn read_grid(path: &Path) -> Result<GridFile, FileError> {
    let t = Table::read(path)?;
    let schema = t.meta_str("grancool.schema")?;
    if schema != "grid/1" {
        return Err(FileError::field(
            path,
            "grancool.schema",
            format!("is {schema:?}, expected \"grid/1\""),
        ));
    }
    let m: usize = t.meta_parse("m")?;
    let l: f64 = t.meta_parse("l")?;
    // m³ must not overflow, and a grid smaller than 4³ has no shells.
    if !(4..=MAX_M).contains(&m) {
        return Err(FileError::field(
            path,
            "m",
            format!("m = {m}: a grid of 4 to {MAX_M} cells a side"),
        ));
    }
    if !(l.is_finite() && l > 0.0) {
        return Err(FileError::field(
            path,
            "l",
            format!("l = {l}: the box side must be finite and > 0"),
        ));
    }
    if t.n_rows() != m * m * m {
        return Err(FileError::field(
            path,
            "m",
            format!("m = {m} but the file has {} rows", t.n_rows()),
        ));
    }
    let (ix, iy, iz) = (t.u32("ix")?, t.u32("iy")?, t.u32("iz")?);
    for r in 0..t.n_rows() {
        let want = ((r / (m * m)) as u32, ((r / m) % m) as u32, (r % m) as u32);
        if (ix[r], iy[r], iz[r]) != want {
            return Err(FileError::field(
                path,
                "ix",
                format!("row {r} is not cell {want:?}: rows must be in C order"),
            ));
        }
    }
    let shape3 = (m, m, m);
    let count = Array3::from_shape_vec(shape3, t.u32("n")?.to_vec()).expect("checked length");
    let stack = |names: [&str; 3]| -> Result<Array4<f64>, FileError> {
        let mut v = Vec::with_capacity(3 * m * m * m);
        for n in names {
            let c = t.f64(n)?;
            if let Some(i) = c.iter().position(|x| !x.is_finite()) {
                return Err(FileError::field(
                    path,
                    n,
                    format!("row {i}: non-finite value"),
                ));
            }
            v.extend_from_slice(c);
        }
        Ok(Array4::from_shape_vec((3, m, m, m), v).expect("checked length"))
    };
    Ok(GridFile {
        field: CoarseField {
            m,
            l,
            count,
            u: stack(["ux", "uy", "uz"])?,
            psi: stack(["psi_x", "psi_y", "psi_z"])?,
        },
        t: t.meta_parse("t")?,
        step: t.meta_parse("step")?,
        seed: t.meta_parse("seed")?,
        mu: t.meta_parse("mu")?,
    })
}
