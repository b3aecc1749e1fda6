//! The neighbour list: the cell grid, the half Verlet list sorted by build
//! distance, the displacement check and the wakes of sleeping pairs.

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
    /// Per chunk, its list pairs (i, j), i in the chunk, each particle's
    /// entries by increasing build distance.
    pub(super) pairs: Vec<Vec<[u32; 2]>>,
    /// Per chunk and pair, the value of `sweep` up to which the pair cannot
    /// touch (see [`wake_at`]); a pair is checked only once `sweep` reaches it.
    pub(super) wake: Vec<Vec<f32>>,
    /// Running bound on any displacement since the build: the fastest speed
    /// times dt, summed over the steps. Unlike `disp_bound` it never drops
    /// to the exact displacement, so every pair's wake stays valid.
    pub(super) sweep: f64,
    /// The cell grid of the builds (None: too small a box, all pairs).
    pub(super) grid: Option<Grid>,
    /// Upper bound on any displacement since the build.
    pub(super) disp_bound: f64,
}

/// The largest f32 at or below `s` (+inf for NaN, so that every pair is
/// due): `w <= due_limit(s)` in f32 is `w as f64 <= s`.
#[inline]
pub(super) fn due_limit(s: f64) -> f32 {
    if s.is_nan() {
        return f32::INFINITY;
    }
    let f = s as f32;
    if f as f64 > s { f.next_down() } else { f }
}

/// The `sweep` up to which a pair at distance `r` when `sweep` was `s` cannot
/// touch: each of its particles moves at most by the growth of `sweep`, so
/// the pair stays at or beyond r2 until `sweep` has grown by (r − r2) / 2.
/// Rounded down in f32 with room for the rounding of positions, distances
/// and the running sums; a pair already inside r2 gets a wake below `s`
/// (checked at every step).
#[inline]
pub(super) fn wake_at(s: f64, r: f64, r2: f64) -> f32 {
    let w = s + 0.5 * (r - r2);
    (w - 1e-9 - 1e-6 * w.abs()) as f32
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
        self.list.disp_bound = 0.0;
        self.build_list();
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
        let dist2 = |xr: &[Vec<f64>; 3], i: usize, j: usize| {
            let dx = min_image(xr[0][j] - xr[0][i], l, half);
            let dy = min_image(xr[1][j] - xr[1][i], l, half);
            let dz = min_image(xr[2][j] - xr[2][i], l, half);
            dx * dx + dy * dy + dz * dz
        };
        let r2 = self.params.model.r2;
        // The list is built from the reference positions, where the sweep is
        // zero; the current positions may have moved since by the bound (zero
        // after a rebuild, the state's on a restore), so the sweep starts
        // there and the pairs wake as if measured at the build.
        self.list.sweep = self.list.disp_bound;
        // Each particle's candidates (d², j), sorted by d² then j: the order
        // of the pairs, and so of the contacts (kept from the earlier level
        // filter, so trajectories stay as they were).
        let sort_push =
            |cand: &mut [(f64, u32)], i: usize, pairs: &mut Vec<[u32; 2]>, wake: &mut Vec<f32>| {
                cand.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                for &(d2, j) in cand.iter() {
                    pairs.push([i as u32, j]);
                    wake.push(wake_at(0.0, d2.sqrt(), r2));
                }
            };
        let mut pairs = std::mem::take(&mut self.list.pairs);
        let mut wake = std::mem::take(&mut self.list.wake);
        pairs.resize_with(n.div_ceil(cl), Vec::new);
        wake.resize_with(n.div_ceil(cl), Vec::new);
        let Some(grid) = &self.list.grid else {
            // Tiny box: all pairs.
            let mut cand = Vec::new();
            for (ch, (pc, wc)) in pairs.iter_mut().zip(wake.iter_mut()).enumerate() {
                pc.clear();
                wc.clear();
                for i in ch * cl..((ch + 1) * cl).min(n) {
                    for j in i + 1..n {
                        let d2 = dist2(&self.list.xr, i, j);
                        if d2 < rc2 {
                            cand.push((d2, j as u32));
                        }
                    }
                    sort_push(&mut cand, i, pc, wc);
                    cand.clear();
                }
            }
            (self.list.pairs, self.list.wake) = (pairs, wake);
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
        pairs
            .par_iter_mut()
            .zip(wake.par_iter_mut())
            .enumerate()
            .for_each(|(ch, (pc, wc))| {
                let lo = ch * cl;
                let hi = ((ch + 1) * cl).min(n);
                pc.clear();
                wc.clear();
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
                    sort_push(&mut cand[..kept], i, pc, wc);
                }
                // Grown by pushes, a buffer may hold up to twice its pairs.
                if pc.capacity() > pc.len() + pc.len() / 4 {
                    pc.shrink_to(pc.len() + pc.len() / 8);
                    wc.shrink_to(wc.len() + wc.len() / 8);
                }
            });
        (self.list.pairs, self.list.wake) = (pairs, wake);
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn due_limit_is_the_largest_f32_at_or_below() {
        for s in [0.0, 1e-9, 0.1, 0.3, 1.0 / 3.0, 0.7, 2.5, 1e5, -0.2] {
            let f = due_limit(s);
            assert!(f as f64 <= s, "{s}: {f}");
            assert!(f.next_up() as f64 > s, "{s}: {f} is not the largest");
        }
        assert_eq!(due_limit(f64::NAN), f32::INFINITY);
    }

    #[test]
    fn wake_at_lies_below_the_exact_bound() {
        for s in [0.0, 0.05, 0.1, 1.0, 10.0] {
            for gap in [-0.1, 0.0, 1e-7, 0.01, 0.2, 0.5] {
                let r2 = 1.1;
                let w = wake_at(s, r2 + gap, r2) as f64;
                assert!(w < s + 0.5 * gap, "s {s} gap {gap}: {w}");
                assert!(w > s + 0.5 * gap - 1e-4, "s {s} gap {gap}: {w} too low");
            }
        }
    }
}
