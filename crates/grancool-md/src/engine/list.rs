//! The neighbour list: the cell grid, the half Verlet list sorted by build
//! distance, the displacement check and the active-pair filter.

use rayon::prelude::*;

use grancool_core::min_image;

use super::{Engine, max_nan};

/// The cell grid of the list build. Cells are numbered row by row, z
/// fastest: the sweep over particles then reads its neighbours as nine
/// sequential streams, which the hardware prefetches (a Morton order was
/// measured 10 % slower at N = 400000).
/// The half Verlet list (j > i) and what decides when it is rebuilt: the
/// reference positions of the build, the cell grid it is built on, the
/// pairs that can touch under the displacement bound.
pub(super) struct VerletList {
    /// Positions at the last build.
    pub(super) xr: [Vec<f64>; 3],
    /// CSR: particle i's entries are `nbr[start[i]..start[i + 1]]`, sorted
    /// by their squared distance at the build, `d0sq`.
    pub(super) start: Vec<u32>,
    pub(super) nbr: Vec<u32>,
    pub(super) d0sq: Vec<f32>,
    /// Per chunk, the list pairs (i, j) that can touch under the current
    /// displacement bound, rounded up to a level (see `reach_level`).
    pub(super) active: Vec<Vec<[u32; 2]>>,
    /// How many entries of each `active` buffer are in use.
    pub(super) active_len: Vec<usize>,
    pub(super) active_level: Option<u32>,
    /// The cell grid of the builds (None: too small a box, all pairs).
    pub(super) grid: Option<Grid>,
    /// Upper bound on any displacement since the build.
    pub(super) disp_bound: f64,
}

pub(super) struct Grid {
    pub(super) nc: usize,
    pub(super) side: f64,
}

impl Engine {
    /// Largest displacement of any particle since the list build (NaN if
    /// some position is not finite).
    pub(super) fn max_displacement(&self) -> f64 {
        let cl = self.chunk;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let (p, xr) = (&self.p, &self.list.xr);
        let n = p.len();
        let parts: Vec<f64> = (0..n.div_ceil(cl))
            .into_par_iter()
            .map(|c| {
                let mut m: f64 = 0.0;
                #[allow(clippy::needless_range_loop)] // six arrays, one index
                for i in c * cl..((c + 1) * cl).min(n) {
                    let dx = min_image(p.x[i] - xr[0][i], l, half);
                    let dy = min_image(p.y[i] - xr[1][i], l, half);
                    let dz = min_image(p.z[i] - xr[2][i], l, half);
                    m = max_nan(m, dx * dx + dy * dy + dz * dz);
                }
                m
            })
            .collect();
        parts.into_iter().fold(0.0, max_nan).sqrt()
    }

    /// Rebuilds the Verlet list from the current positions.
    pub fn rebuild(&mut self) {
        for k in 0..3 {
            let src = [&self.p.x, &self.p.y, &self.p.z][k];
            self.list.xr[k].copy_from_slice(src);
        }
        self.build_list();
        self.list.disp_bound = 0.0;
        self.n_rebuilds += 1;
    }

    /// Sorts the particles by the cell of their reference position and builds
    /// the half list (j > i) from the reference positions, each particle's
    /// entries by increasing distance. A state restored from a checkpoint is
    /// already in this order, so the sort is the identity. Invalidates the
    /// per-chunk records (their indices).
    pub(super) fn build_list(&mut self) {
        let cl = self.chunk;
        let n = self.p.len();
        let r_cut = self.params.model.r2 + self.params.skin;
        let rc2 = r_cut * r_cut;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        self.clear_records();
        self.list.active_level = None;
        let dist2 = |xr: &[Vec<f64>; 3], i: usize, j: usize| {
            let dx = min_image(xr[0][j] - xr[0][i], l, half);
            let dy = min_image(xr[1][j] - xr[1][i], l, half);
            let dz = min_image(xr[2][j] - xr[2][i], l, half);
            dx * dx + dy * dy + dz * dz
        };
        // Each particle's candidates (j, d²), sorted by d² then j: the order
        // the force pass scans them in, so it can stop at the first pair that
        // is too far to touch.
        let sort_push = |cand: &mut [(f64, u32)], list: &mut Vec<u32>, d0: &mut Vec<f32>| {
            cand.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for &(d2, j) in cand.iter() {
                list.push(j);
                d0.push(d2 as f32);
            }
        };
        let Some(grid) = &self.list.grid else {
            // Tiny box: all pairs.
            self.list.start.clear();
            self.list.nbr.clear();
            self.list.d0sq.clear();
            self.list.start.push(0);
            let mut cand = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    let d2 = dist2(&self.list.xr, i, j);
                    if d2 < rc2 {
                        cand.push((d2, j as u32));
                    }
                }
                sort_push(&mut cand, &mut self.list.nbr, &mut self.list.d0sq);
                cand.clear();
                self.list.start.push(self.list.nbr.len() as u32);
            }
            return;
        };
        let (nc, side) = (grid.nc, grid.side);
        let coord = |x: f64| ((x / side) as usize).min(nc - 1);
        let xr = &self.list.xr;
        let cell: Vec<u32> = (0..n)
            .into_par_iter()
            .map(|i| ((coord(xr[0][i]) * nc + coord(xr[1][i])) * nc + coord(xr[2][i])) as u32)
            .collect();
        // Stable counting sort by cell.
        let ncell = nc * nc * nc;
        let mut cstart = vec![0u32; ncell + 1];
        for &c in &cell {
            cstart[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            cstart[c + 1] += cstart[c];
        }
        let mut fill = cstart.clone();
        let mut perm = vec![0u32; n];
        for (i, &c) in cell.iter().enumerate() {
            perm[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        drop(fill);
        if perm.iter().enumerate().any(|(k, &p)| k as u32 != p) {
            self.p.permute(&perm);
            for a in &mut self.list.xr {
                grancool_core::gather(a, &perm);
            }
        }
        let cell_sorted: Vec<u32> = perm.iter().map(|&q| cell[q as usize]).collect();
        drop(cell);
        drop(perm);
        let xr = &self.list.xr;
        // Room for every particle of the 27 cells, plus one slot.
        let max_cell = cstart.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
        type Part = (Vec<u32>, Vec<u32>, Vec<f32>);
        let parts: Vec<Part> = (0..n.div_ceil(cl))
            .into_par_iter()
            .map(|ch| {
                let lo = ch * cl;
                let hi = ((ch + 1) * cl).min(n);
                let mut counts = Vec::with_capacity(hi - lo);
                let mut list = Vec::with_capacity(6 * (hi - lo));
                let mut d0 = Vec::with_capacity(6 * (hi - lo));
                let mut cand = vec![(0.0, 0u32); 27 * max_cell as usize + 1];
                // The particle ranges of the 27 cells around the current cell,
                // z-neighbours merged where they are adjacent in memory;
                // recomputed when the cell changes (no divisions per pair).
                let wrap3 = |c: usize| {
                    [
                        if c == 0 { nc - 1 } else { c - 1 },
                        c,
                        if c + 1 == nc { 0 } else { c + 1 },
                    ]
                };
                let mut ranges: Vec<(usize, usize)> = Vec::with_capacity(27);
                let mut cur = usize::MAX;
                for (i, &c) in cell_sorted.iter().enumerate().take(hi).skip(lo) {
                    let before = list.len();
                    let c = c as usize;
                    if c != cur {
                        cur = c;
                        ranges.clear();
                        let (cx, cy, cz) = (c / (nc * nc), (c / nc) % nc, c % nc);
                        for xx in wrap3(cx) {
                            for yy in wrap3(cy) {
                                let base = (xx * nc + yy) * nc;
                                for zz in wrap3(cz) {
                                    let (a, b) = (
                                        cstart[base + zz] as usize,
                                        cstart[base + zz + 1] as usize,
                                    );
                                    match ranges.last_mut() {
                                        Some(last) if last.1 == a => last.1 = b,
                                        _ => ranges.push((a, b)),
                                    }
                                }
                            }
                        }
                    }
                    let mut kept = 0;
                    for &(a, b) in &ranges {
                        // Particles are sorted by cell: only j > i. Branch-
                        // free: every candidate is written, kept if close.
                        for j in a.max(i + 1)..b {
                            let d2 = dist2(xr, i, j);
                            cand[kept] = (d2, j as u32);
                            kept += (d2 < rc2) as usize;
                        }
                    }
                    sort_push(&mut cand[..kept], &mut list, &mut d0);
                    counts.push((list.len() - before) as u32);
                }
                (counts, list, d0)
            })
            .collect();
        self.list.start.clear();
        self.list.nbr.clear();
        self.list.d0sq.clear();
        self.list.start.push(0);
        let mut acc = 0u32;
        for (counts, list, d0) in parts {
            for c in counts {
                acc += c;
                self.list.start.push(acc);
            }
            self.list.nbr.extend_from_slice(&list);
            self.list.d0sq.extend_from_slice(&d0);
        }
    }

    pub(super) fn clear_records(&mut self) {
        let r = &mut self.rec;
        for c in 0..r.contacts.len() {
            r.contacts[c].clear();
            r.foreign[c].clear();
            r.sources[c].clear();
            r.force[c].clear();
            r.impulse[c].clear();
        }
    }

    /// Levels of the active-pair filter: level k admits pairs whose build
    /// distance is below r2 + k·skin/8; the current level is the smallest
    /// one that covers r2 + 2·disp_bound (a pair can touch only if its build
    /// distance is below r2 plus both particles' displacements).
    pub(super) fn reach_level(&self) -> u32 {
        let k = (16.0 * self.list.disp_bound / self.params.skin).ceil();
        if k.is_nan() {
            8
        } else {
            k.clamp(0.0, 8.0) as u32
        }
    }

    /// Refilters the active pairs when the level has changed (at most 9
    /// times per list build). Filtering keeps the list order, so the contacts
    /// come out in the same order whatever the level.
    pub(super) fn refresh_active(&mut self) {
        let cl = self.chunk;
        let level = self.reach_level();
        if self.list.active_level == Some(level) {
            return;
        }
        let model = self.params.model;
        let reach = model.r2 + self.params.skin * level as f64 / 8.0;
        // The margin covers rounding and the f32 distances.
        let thr2 = (reach * reach * (1.0 + 1e-5)) as f32;
        let (start, nbr, d0sq) = (&self.list.start, &self.list.nbr, &self.list.d0sq);
        let n = self.p.len();
        self.list
            .active
            .par_iter_mut()
            .zip(self.list.active_len.par_iter_mut())
            .enumerate()
            .for_each(|(ch, (act, len))| {
                let (lo, hi) = (ch * cl, ((ch + 1) * cl).min(n));
                let total = (start[hi] - start[lo]) as usize;
                if act.len() <= total {
                    act.resize(total + 1, [0, 0]);
                }
                // Branch-free compaction: every entry is written, kept if
                // close enough (the buffer has one spare slot).
                let mut kept = 0;
                for i in lo..hi {
                    let (a, b) = (start[i] as usize, start[i + 1] as usize);
                    for k in a..b {
                        act[kept] = [i as u32, nbr[k]];
                        kept += (d0sq[k] < thr2) as usize;
                    }
                }
                *len = kept;
            });
        self.list.active_level = Some(level);
    }
}
