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

/// Particles `a..b` (in cell order) of up to three cells next to each other
/// along z in one row of the grid, with the image shift that takes their
/// separations from a particle of the centre cell to the nearest image.
///
/// The shift is exact: a particle's coordinate lies in its cell, so the
/// separation from a neighbour cell across the box edge is within two cells
/// of ±l, and from one that is not, within two cells of 0. With at least 5
/// cells a side two cells are less than l / 2, so the minimum image
/// subtracts l exactly when the neighbour lies across the upper edge: adding
/// the shift gives the same floating-point value as `min_image`.
#[derive(Clone, Copy)]
struct Run {
    a: usize,
    b: usize,
    shift: [f64; 3],
}

/// The runs of the 27 cells around cell `c`: per row (x, y neighbours), the
/// three z cells as one run, or two where the row wraps along z.
fn cell_runs(c: usize, nc: usize, l: f64, cstart: &[u32], runs: &mut Vec<Run>) {
    let (cx, cy, cz) = (c / (nc * nc), (c / nc) % nc, c % nc);
    // The neighbour index and the shift of its image.
    let around = |c: usize| {
        [
            if c == 0 { (nc - 1, -l) } else { (c - 1, 0.0) },
            (c, 0.0),
            if c + 1 == nc { (0, l) } else { (c + 1, 0.0) },
        ]
    };
    let at = |k: usize| cstart[k] as usize;
    runs.clear();
    for (xx, sx) in around(cx) {
        for (yy, sy) in around(cy) {
            let base = (xx * nc + yy) * nc;
            let mut run = |z0: usize, z1: usize, sz: f64| {
                runs.push(Run {
                    a: at(base + z0),
                    b: at(base + z1),
                    shift: [sx, sy, sz],
                });
            };
            if cz == 0 {
                run(nc - 1, nc, -l);
                run(0, 2, 0.0);
            } else if cz + 1 == nc {
                run(nc - 2, nc, 0.0);
                run(0, 1, l);
            } else {
                run(cz - 1, cz + 2, 0.0);
            }
        }
    }
}

/// The width of [`candidates`]'s blocks.
const CAND_BLOCK: usize = 4;

/// The list candidates of particle `i` (j > i in the runs, closer than
/// r_cut) as (d², j) into `cand`; returns how many. Branch-free: every
/// candidate is written, kept if close. `SHIFTED`: the runs' image shifts
/// (exact, see [`Run`]) instead of the minimum image.
#[inline]
fn candidates<const SHIFTED: bool>(
    [x, y, z]: [&[f64]; 3],
    i: usize,
    runs: &[Run],
    cand: &mut [(f64, u32)],
    (l, half, rc2): (f64, f64, f64),
) -> usize {
    let (xi, yi, zi) = (x[i], y[i], z[i]);
    let mut kept = 0;
    for r in runs {
        // Particles are sorted by cell: only j > i.
        let a = r.a.max(i + 1);
        if a >= r.b {
            continue;
        }
        let [sx, sy, sz] = r.shift;
        let mut a = a;
        if SHIFTED {
            // Blocks of a fixed width, the last masked at the run's end: a
            // run holds about 3.6 particles, and a loop of that many ended
            // in a mispredicted branch per run.
            while a < r.b && a + CAND_BLOCK <= x.len() {
                let left = r.b - a;
                let (bx, by, bz) = (
                    &x[a..a + CAND_BLOCK],
                    &y[a..a + CAND_BLOCK],
                    &z[a..a + CAND_BLOCK],
                );
                for q in 0..CAND_BLOCK {
                    let (dx, dy, dz) = ((bx[q] - xi) + sx, (by[q] - yi) + sy, (bz[q] - zi) + sz);
                    let d2 = dx * dx + dy * dy + dz * dz;
                    cand[kept] = (d2, (a + q) as u32);
                    kept += usize::from(d2 < rc2) & usize::from(q < left);
                }
                a += CAND_BLOCK;
            }
            if a >= r.b {
                continue;
            }
        }
        let (px, py, pz) = (&x[a..r.b], &y[a..r.b], &z[a..r.b]);
        for (q, ((&xj, &yj), &zj)) in px.iter().zip(py).zip(pz).enumerate() {
            let (dx, dy, dz) = if SHIFTED {
                ((xj - xi) + sx, (yj - yi) + sy, (zj - zi) + sz)
            } else {
                (
                    min_image(xj - xi, l, half),
                    min_image(yj - yi, l, half),
                    min_image(zj - zi, l, half),
                )
            };
            let d2 = dx * dx + dy * dy + dz * dz;
            cand[kept] = (d2, (a + q) as u32);
            kept += (d2 < rc2) as usize;
        }
    }
    kept
}

/// Sorts a particle's candidates by d², then j: an insertion sort, since a
/// particle keeps about two (the library's sort cost as much as the
/// candidates' distances). A d² is a sum of squares, never −0 or NaN (the
/// positions are finite at a build), so its bits order as its values; the
/// keys are distinct (j), so the order is that of any sort by them.
#[inline]
fn sort_candidates(cand: &mut [(f64, u32)]) {
    let key = |e: &(f64, u32)| (e.0.to_bits(), e.1);
    for k in 1..cand.len() {
        let e = cand[k];
        let mut q = k;
        while q > 0 && key(&cand[q - 1]) > key(&e) {
            cand[q] = cand[q - 1];
            q -= 1;
        }
        cand[q] = e;
    }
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
        self.build_list(true);
        self.n_rebuilds += 1;
    }

    /// Sorts the particles by the cell of their reference position and builds
    /// the half list (j > i) from the reference positions, each particle's
    /// entries by increasing distance. A state restored from a checkpoint is
    /// already in this order, so the sort is the identity. Invalidates the
    /// per-chunk records (their indices).
    ///
    /// `own`: the reference positions are a copy of the particles' (a
    /// rebuild), so after the sort they are copied again rather than
    /// permuted (three of the ten gathers a sort costs).
    pub(super) fn build_list(&mut self, own: bool) {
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
                sort_candidates(cand);
                pairs.extend(cand.iter().map(|&(_, j)| [i as u32, j]));
                wake.extend(cand.iter().map(|&(d2, _)| wake_at(0.0, d2.sqrt(), r2)));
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
            if own {
                for (a, src) in self
                    .list
                    .xr
                    .iter_mut()
                    .zip([&self.p.x, &self.p.y, &self.p.z])
                {
                    a.copy_from_slice(src);
                }
            } else {
                for a in &mut self.list.xr {
                    grancool_core::gather(a, &perm);
                }
            }
        }
        let cell_sorted: Vec<u32> = perm.iter().map(|&q| cell[q as usize]).collect();
        drop(cell);
        drop(perm);
        let xs = [
            &self.list.xr[0][..],
            &self.list.xr[1][..],
            &self.list.xr[2][..],
        ];
        // Room for every particle of the 27 cells, plus one slot.
        let max_cell = cstart.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
        // With at least 5 cells a side, a neighbour cell's image is fixed
        // (module docs of `Run`): the shift replaces the minimum image.
        let shifted = nc >= 5;
        let geom = (l, half, rc2);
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
                let mut runs: Vec<Run> = Vec::with_capacity(18);
                let mut cur = usize::MAX;
                for (i, &c) in cell_sorted.iter().enumerate().take(hi).skip(lo) {
                    let c = c as usize;
                    if c != cur {
                        cur = c;
                        cell_runs(c, nc, l, &cstart, &mut runs);
                    }
                    let kept = if shifted {
                        candidates::<true>(xs, i, &runs, &mut cand, geom)
                    } else {
                        candidates::<false>(xs, i, &runs, &mut cand, geom)
                    };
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

    /// The cell runs and both candidate loops against all pairs j > i with
    /// the minimum image: the same pairs with bit-identical d², for boxes of
    /// 3 to 8 cells a side (3 and 4 need the minimum image), with particles
    /// on the cell faces and the box edges as well as inside.
    #[test]
    fn cell_candidates_match_all_pairs_bit_for_bit() {
        use rand::{RngExt, SeedableRng};
        let r_cut = 1.3;
        for nc in 3..=8 {
            let side = r_cut * 1.01;
            let l = side * nc as f64;
            let half = 0.5 * l;
            let rc2 = r_cut * r_cut;
            let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(nc as u64);
            let mut pts: Vec<[f64; 3]> = (0..12 * nc * nc * nc)
                .map(|_| [0; 3].map(|_| rng.random::<f64>() * l))
                .collect();
            // On the faces of cells and of the box.
            for k in 0..nc {
                let f = k as f64 * side;
                pts.push([f, 0.0, l.next_down()]);
                pts.push([l.next_down(), f, 0.0]);
                pts.push([0.5 * side, l.next_down(), f]);
            }
            let coord = |x: f64| ((x / side) as usize).min(nc - 1);
            let cell = |p: &[f64; 3]| (coord(p[0]) * nc + coord(p[1])) * nc + coord(p[2]);
            pts.sort_by_key(cell);
            let mut cstart = vec![0u32; nc * nc * nc + 1];
            for p in &pts {
                cstart[cell(p) + 1] += 1;
            }
            for c in 0..nc * nc * nc {
                cstart[c + 1] += cstart[c];
            }
            let xs: [Vec<f64>; 3] = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).collect());
            let xs = [&xs[0][..], &xs[1][..], &xs[2][..]];
            let mut runs = Vec::new();
            let mut cand = vec![(0.0, 0u32); pts.len() + 1];
            let mut total = 0;
            for i in 0..pts.len() {
                let mut want: Vec<(u64, u32)> = Vec::new();
                for j in i + 1..pts.len() {
                    let d = [0, 1, 2].map(|k| min_image(xs[k][j] - xs[k][i], l, half));
                    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    if d2 < rc2 {
                        want.push((d2.to_bits(), j as u32));
                    }
                }
                cell_runs(cell(&pts[i]), nc, l, &cstart, &mut runs);
                let mut paths = vec![false];
                if nc >= 5 {
                    paths.push(true);
                }
                for shifted in paths {
                    let k = if shifted {
                        candidates::<true>(xs, i, &runs, &mut cand, (l, half, rc2))
                    } else {
                        candidates::<false>(xs, i, &runs, &mut cand, (l, half, rc2))
                    };
                    let mut got: Vec<(u64, u32)> =
                        cand[..k].iter().map(|&(d2, j)| (d2.to_bits(), j)).collect();
                    got.sort_unstable_by_key(|e| e.1);
                    assert_eq!(got, want, "nc {nc}, particle {i}, shifted {shifted}");
                }
                total += want.len();
            }
            assert!(total > pts.len(), "nc {nc}: only {total} pairs");
        }
    }

    /// The insertion sort against the library's sort by (total order of
    /// d², then j), on short and long lists with ties in d² and zeros.
    #[test]
    fn candidate_sort_matches_the_library_sort() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        for len in [0usize, 1, 2, 3, 5, 8, 17, 40] {
            for _ in 0..200 {
                let mut js: Vec<u32> = (0..1000).collect();
                let mut cand: Vec<(f64, u32)> = (0..len)
                    .map(|k| {
                        let j = js.swap_remove(rng.random_range(0..js.len()));
                        // A few ties and exact zeros among the distances.
                        let d2 = match k % 4 {
                            0 => 0.0,
                            1 => 0.5,
                            _ => rng.random::<f64>() * 1.69,
                        };
                        (d2, j)
                    })
                    .collect();
                let mut want = cand.clone();
                want.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                sort_candidates(&mut cand);
                let bits =
                    |v: &[(f64, u32)]| v.iter().map(|e| (e.0.to_bits(), e.1)).collect::<Vec<_>>();
                assert_eq!(bits(&cand), bits(&want), "length {len}");
            }
        }
    }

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
