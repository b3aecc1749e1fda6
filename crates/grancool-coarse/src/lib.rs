//! # grancool-coarse
//!
//! Third stage of the pipeline (init → md → **coarse** → correlate → scale):
//! physics §4 as pure data in, data out. Takes particles and their box, returns
//! the fields on an M³ grid of non-overlapping cubic cells of side L / M. The
//! CLI's `coarse` stage reads snapshots and writes the grid files
//! (`grid/1`, docs/schemas.md).
//!
//! Per cell c: the particle count n_c, the mean velocity u_c, and the order
//! parameter ψ_c = u_c / |u_c|.
//!
//! - **Cell rule**: a particle at x goes to cell ⌊x / side⌋ on each axis
//!   (clamped to M − 1 against round-off). A particle on a face between two
//!   cells belongs to the upper one; positions are in [0, L), so a particle
//!   at x = 0 is in cell 0 and one just below L in cell M − 1: the periodic
//!   boundary is the face between cells M − 1 and 0 and needs no special case.
//! - **Voids** ([`VOID_POLICY`]): ψ = 0 in cells with no particle, and in the
//!   (measure-zero) cells whose mean velocity is exactly zero. Voids therefore
//!   lower C(0) before normalisation; C is normalised to C(0) = 1 afterwards.

/// This crate's version: part of the cache key of what its stage computes.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

use grancool_core::{Particles, SimBox};
use ndarray::{Array3, Array4};

/// The void treatment, as written into every grid file.
pub const VOID_POLICY: &str = "psi = 0 in cells with no particle or zero mean velocity";

/// The paper's cell side (L = 92, M = 64).
pub const PAPER_CELL_SIDE: f64 = 92.0 / 64.0;

/// The grid of the coarse stage: the one definition of its parameters
/// (the pipeline file's `grid` section, the `grancool coarse` flags, the
/// coarse cache key).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct GridParams {
    /// Grid size M [default: the M whose cell side is nearest --cell-side].
    #[arg(long = "grid")]
    pub m: Option<usize>,
    /// Target cell side when the grid size is not given.
    #[arg(long, default_value_t = PAPER_CELL_SIDE)]
    pub cell_side: f64,
}

impl Default for GridParams {
    fn default() -> Self {
        Self {
            m: None,
            cell_side: PAPER_CELL_SIDE,
        }
    }
}

impl GridParams {
    /// The grid size in a box of side `l`.
    pub fn size_in(&self, l: f64) -> usize {
        self.m.unwrap_or_else(|| grid_size_for(l, self.cell_side))
    }
}

/// Grid size whose cell side is nearest to `cell_side` (at least 1).
pub fn grid_size_for(l: f64, cell_side: f64) -> usize {
    ((l / cell_side).round() as usize).max(1)
}

/// The coarse-grained fields on an M³ grid, indexed [ix, iy, iz].
#[derive(Debug, Clone, PartialEq)]
pub struct CoarseField {
    pub m: usize,
    pub l: f64,
    /// Particles per cell.
    pub count: Array3<u32>,
    /// Mean velocity per cell, [component, ix, iy, iz]; zero in empty cells.
    pub u: Array4<f64>,
    /// Order parameter, [component, ix, iy, iz]; unit vectors or zero.
    pub psi: Array4<f64>,
}

impl CoarseField {
    pub fn cell_side(&self) -> f64 {
        self.l / self.m as f64
    }

    /// Cells with no particle.
    pub fn n_void(&self) -> usize {
        self.count.iter().filter(|&&c| c == 0).count()
    }
}

/// The cell of a coordinate (see the cell rule in the crate docs).
#[inline]
pub fn cell_of(x: f64, side: f64, m: usize) -> usize {
    ((x / side) as usize).min(m - 1)
}

/// Coarse-grains `p` onto an `m`³ grid of the box.
pub fn coarse_grain(p: &Particles, simbox: SimBox, m: usize) -> CoarseField {
    assert!(m > 0, "grid size must be at least 1");
    let side = simbox.l / m as f64;
    let mut count = Array3::<u32>::zeros((m, m, m));
    let mut u = Array4::<f64>::zeros((3, m, m, m));
    for i in 0..p.len() {
        let c = (
            cell_of(p.x[i], side, m),
            cell_of(p.y[i], side, m),
            cell_of(p.z[i], side, m),
        );
        count[c] += 1;
        u[(0, c.0, c.1, c.2)] += p.vx[i];
        u[(1, c.0, c.1, c.2)] += p.vy[i];
        u[(2, c.0, c.1, c.2)] += p.vz[i];
    }
    let mut psi = Array4::<f64>::zeros((3, m, m, m));
    for ((ix, iy, iz), &n) in count.indexed_iter() {
        if n == 0 {
            continue;
        }
        let mut norm2 = 0.0;
        for k in 0..3 {
            u[(k, ix, iy, iz)] /= n as f64;
            norm2 += u[(k, ix, iy, iz)] * u[(k, ix, iy, iz)];
        }
        if norm2 > 0.0 {
            let inv = 1.0 / norm2.sqrt();
            for k in 0..3 {
                psi[(k, ix, iy, iz)] = u[(k, ix, iy, iz)] * inv;
            }
        }
    }
    CoarseField {
        m,
        l: simbox.l,
        count,
        u,
        psi,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts(list: &[([f64; 3], [f64; 3])]) -> Particles {
        let mut p = Particles::default();
        for (k, (r, v)) in list.iter().enumerate() {
            p.push(k as u32, *r, *v);
        }
        p
    }

    #[test]
    fn known_particles_give_known_cells() {
        let b = SimBox::new(4.0).unwrap();
        // Cell side 1: particles in cells (0,0,0) x2, (3,1,2), and one on
        // the face x = 2 (belongs to cell 2).
        let p = parts(&[
            ([0.1, 0.2, 0.3], [1.0, 0.0, 0.0]),
            ([0.9, 0.9, 0.9], [0.0, 3.0, 0.0]),
            ([3.5, 1.5, 2.5], [0.0, 0.0, -2.0]),
            ([2.0, 0.5, 0.5], [1.0, 1.0, 0.0]),
        ]);
        let f = coarse_grain(&p, b, 4);
        assert_eq!(f.count[(0, 0, 0)], 2);
        assert_eq!(f.count[(3, 1, 2)], 1);
        assert_eq!(f.count[(2, 0, 0)], 1);
        assert_eq!(f.count[(1, 0, 0)], 0);
        assert_eq!(f.count.sum(), 4);
        assert_eq!(f.n_void(), 64 - 3);
        // Mean of (1,0,0) and (0,3,0) is (0.5,1.5,0); psi its direction.
        assert_eq!(
            [f.u[(0, 0, 0, 0)], f.u[(1, 0, 0, 0)], f.u[(2, 0, 0, 0)]],
            [0.5, 1.5, 0.0]
        );
        let s = (0.5f64 * 0.5 + 1.5 * 1.5).sqrt();
        assert!((f.psi[(0, 0, 0, 0)] - 0.5 / s).abs() < 1e-15);
        assert!((f.psi[(1, 0, 0, 0)] - 1.5 / s).abs() < 1e-15);
        assert_eq!(f.psi[(2, 3, 1, 2)], -1.0);
        let r = 0.5f64.sqrt();
        assert!((f.psi[(0, 2, 0, 0)] - r).abs() < 1e-15);
        // Empty cells: zero mean velocity and zero psi.
        for k in 0..3 {
            assert_eq!(f.u[(k, 1, 1, 1)], 0.0);
            assert_eq!(f.psi[(k, 1, 1, 1)], 0.0);
        }
    }

    #[test]
    fn periodic_edges_and_round_off() {
        let b = SimBox::new(3.0).unwrap();
        let below_l = 3.0f64.next_down();
        let p = parts(&[
            ([0.0, below_l, 1.5], [0.0, 0.0, 1.0]),
            ([below_l, 0.0, 0.0], [2.0, 0.0, 0.0]),
        ]);
        let f = coarse_grain(&p, b, 3);
        assert_eq!(f.count[(0, 2, 1)], 1);
        assert_eq!(f.count[(2, 0, 0)], 1);
        // A cell whose particles' velocities cancel is a void for psi.
        let p = parts(&[
            ([0.5, 0.5, 0.5], [1.0, 0.0, 0.0]),
            ([0.6, 0.5, 0.5], [-1.0, 0.0, 0.0]),
        ]);
        let f = coarse_grain(&p, b, 3);
        assert_eq!(f.count[(0, 0, 0)], 2);
        assert_eq!(f.psi[(0, 0, 0, 0)], 0.0);
    }

    #[test]
    fn psi_is_unit_or_zero_and_counts_sum_to_n() {
        let b = SimBox::new(10.0).unwrap();
        let mut p = Particles::default();
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..2000 {
            p.push(
                k,
                [10.0 * rnd(), 10.0 * rnd(), 10.0 * rnd()],
                [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5],
            );
        }
        let f = coarse_grain(&p, b, grid_size_for(10.0, PAPER_CELL_SIDE));
        assert_eq!(f.m, 7);
        assert_eq!(f.count.sum(), 2000);
        for ((ix, iy, iz), &n) in f.count.indexed_iter() {
            let norm: f64 = (0..3).map(|k| f.psi[(k, ix, iy, iz)].powi(2)).sum();
            if n > 0 {
                assert!((norm - 1.0).abs() < 1e-12);
            } else {
                assert_eq!(norm, 0.0);
            }
        }
    }

    #[test]
    fn paper_grid() {
        assert_eq!(grid_size_for(92.0, PAPER_CELL_SIDE), 64);
        assert_eq!(grid_size_for(33.9, PAPER_CELL_SIDE), 24);
    }
}
