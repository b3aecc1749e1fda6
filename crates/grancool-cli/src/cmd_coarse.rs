//! `grancool coarse`: snapshots onto the M³ grid (schema `grid/1`).

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::Args;
use grancool_coarse::{CoarseField, PAPER_CELL_SIDE, VOID_POLICY, coarse_grain, grid_size_for};
use grancool_core::RunMeta;
use grancool_io::{Column, FileError, Table};
use ndarray::{Array3, Array4};

use crate::Ui;

#[derive(Args)]
pub struct CoarseArgs {
    /// Snapshot files.
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Output: a file for one input, a folder for several.
    #[arg(long)]
    pub out: PathBuf,
    /// Grid size M [default: the cell side nearest --cell-side].
    #[arg(long)]
    pub grid: Option<usize>,
    /// Target cell side when --grid is not given.
    #[arg(long, default_value_t = PAPER_CELL_SIDE)]
    pub cell_side: f64,
}

pub fn run(a: CoarseArgs, ui: Ui) -> Result<()> {
    if a.grid == Some(0) {
        bail!("parameter `grid`: must be at least 1");
    }
    grancool_core::validate_positive("cell_side", a.cell_side)?;
    let single = a.input.len() == 1 && a.out.extension().is_some_and(|e| e == "parquet");
    for input in &a.input {
        let out = if single {
            a.out.clone()
        } else {
            a.out
                .join(input.file_name().map_or("grid.parquet".into(), |n| {
                    n.to_string_lossy().replace("snap_", "grid_")
                }))
        };
        let (m, n_void) = coarse_file(input, &out, a.grid, a.cell_side)?;
        ui.say(format!(
            "wrote {}: {m}³ grid, {n_void} empty cells",
            out.display()
        ));
    }
    Ok(())
}

/// Coarse-grains one snapshot file into one grid file; returns (M, voids).
pub fn coarse_file(
    input: &Path,
    out: &Path,
    grid: Option<usize>,
    cell_side: f64,
) -> Result<(usize, usize)> {
    let (p, meta) = grancool_io::read_snapshot(input)?;
    // Overlapping hard cores: not a state of this model.
    if let Some((i, j, r)) = grancool_core::pair_closer_than(&p, meta.simbox, meta.model.r1) {
        bail!(
            "{}: particles {} and {} are {r:.6} apart, inside the hard core r1 = {}: not a state \
             of this model",
            input.display(),
            p.id[i],
            p.id[j],
            meta.model.r1
        );
    }
    let m = grid.unwrap_or_else(|| grid_size_for(meta.simbox.l, cell_side));
    // Refuse before allocating: M³ cells of counts, velocities and ψ.
    let need = crate::pipeline::memory_need(0, m);
    if let Some(avail) = crate::pipeline::available_memory()
        && need > avail
    {
        bail!(
            "{}: a {m}³ grid needs about {:.1} GB, and this machine has {:.1} GB available",
            input.display(),
            need as f64 / 1e9,
            avail as f64 / 1e9
        );
    }
    let f = coarse_grain(&p, meta.simbox, m);
    let mut t = grid_table(&f, &meta);
    t.set_meta(
        "source",
        input
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
    );
    t.write(out)?;
    Ok((m, f.n_void()))
}

/// The grid as a table: one row per cell in C order (ix slowest).
pub fn grid_table(f: &CoarseField, meta: &RunMeta) -> Table {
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
    t.set_meta("grancool.schema", "grid/1");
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
    if m == 0 || t.n_rows() != m * m * m {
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
