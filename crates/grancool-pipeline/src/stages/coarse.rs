//! The coarse stage: one snapshot file onto the M³ grid of physics §4,
//! into one grid file (`grid/1`).

use std::path::Path;

use crate::formats::grid::grid_table;
use anyhow::{Result, bail};
use grancool_coarse::{coarse_grain, grid_size_for};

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
    let need = crate::file::config::memory_need(0, m);
    if let Some(avail) = crate::file::config::available_memory()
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
