//! Random sequential addition (RSA): the paper's placement, "randomly
//! placing particles ... such that there is no overlap", exactly.
//!
//! Each new centre is uniform over the part of the box still free (at least
//! `d` from every centre placed before), as plain RSA gives, but darts are
//! not thrown at the whole box once it is nearly full:
//!
//! 1. Darts at the whole box while at least [`SWITCH_ACCEPTANCE`] of them
//!    land free.
//! 2. Then darts at *active cells* only (Ebeida et al.'s maximal Poisson-disk
//!    sampling, stopped at N): the box is cut into equal cubes of side
//!    ≤ d / √3, and a cube is dropped once it is provably covered, i.e. it
//!    holds a centre (its diameter is ≤ d) or all eight corners lie within
//!    d of one centre (a ball is convex). A dart picks a uniform active cube
//!    and a uniform point in it: uniform over the active union, which holds
//!    the whole free region, so an accepted dart is uniform over the free
//!    region, as in plain RSA. A cube whose dart was rejected is split in
//!    eight and its covered children dropped (cubes of several sizes are
//!    drawn in proportion to their volumes), so the cells close in on the
//!    free region where the darts find the box taken.
//!
//! Cost O(N) at the paper's packing (0.36 with diameter R2, the RSA limit
//! being about 0.38), instead of plain insertion's ~1700 darts a particle.

use grancool_core::{ParamError, SimBox};
use rand::RngExt;

use crate::{Grid, is_free};

/// Below this fraction of free darts, phase 1 hands over to the cells.
const SWITCH_ACCEPTANCE: f64 = 0.1;
/// Darts between acceptance checks and progress calls.
const BATCH: u64 = 4096;
/// Finest level of the active cells (side d / √3 / 2^20, about 1e-6 d).
const MAX_LEVEL: usize = 21;

/// How an RSA placement went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Insertion {
    /// Centres placed so far.
    pub placed: usize,
    /// Darts thrown, free or not.
    pub attempts: u64,
    /// Active cells split in eight (after a dart in them was rejected).
    pub refinements: u64,
    /// Active cells left at the end (0 in phase 1).
    pub active_cells: usize,
    /// Centres placed when the active cells took over (N if they never did).
    pub cells_from: usize,
}

/// Active cells by level: level ℓ holds cubes of side `side0 / 2^ℓ`, by
/// their lower corners.
struct Active {
    side0: f64,
    levels: Vec<Vec<[f64; 3]>>,
}

impl Active {
    fn side(&self, level: usize) -> f64 {
        self.side0 / (1u64 << level) as f64
    }

    fn is_empty(&self) -> bool {
        self.levels.iter().all(Vec::is_empty)
    }

    fn len(&self) -> usize {
        self.levels.iter().map(Vec::len).sum()
    }

    /// A level drawn with probability proportional to its volume, then a
    /// cube uniformly within it: a uniform cube-weighted-by-volume.
    fn pick(&self, rng: &mut impl RngExt) -> (usize, usize) {
        let w = |l: usize| self.levels[l].len() as f64 / (1u64 << (3 * l)) as f64;
        let total: f64 = (0..self.levels.len()).map(w).sum();
        let mut u = rng.random_range(0.0..total);
        for l in 0..self.levels.len() {
            let x = w(l);
            if u < x {
                return (l, rng.random_range(0..self.levels[l].len()));
            }
            u -= x;
        }
        // Rounding left u past the end: the last level with cubes.
        let level = (0..self.levels.len())
            .rev()
            .find(|&l| !self.levels[l].is_empty())
            .expect("pick is called on cells left");
        (level, rng.random_range(0..self.levels[level].len()))
    }
}

/// True when the cube at `c` of side `s` is covered by one exclusion ball
/// (all corners closer than `d` to one centre), or holds a centre.
fn covered(
    pos: &[[f64; 3]],
    grid: Option<&Grid>,
    simbox: SimBox,
    c: [f64; 3],
    s: f64,
    d2: f64,
) -> bool {
    let mid = [c[0] + 0.5 * s, c[1] + 0.5 * s, c[2] + 0.5 * s];
    let h = 0.5 * s;
    // One image of the centre for all eight corners: the ball is convex
    // only image by image.
    let by = |q: [f64; 3]| {
        let dv = [
            simbox.min_image(mid[0] - q[0]),
            simbox.min_image(mid[1] - q[1]),
            simbox.min_image(mid[2] - q[2]),
        ];
        let inside = dv.iter().all(|x| x.abs() <= h);
        let far: f64 = dv.iter().map(|x| (x.abs() + h).powi(2)).sum();
        inside || far < d2
    };
    match grid {
        None => pos.iter().any(|&q| by(q)),
        Some(g) => {
            let cc = g.coords([
                simbox.wrap(mid[0]),
                simbox.wrap(mid[1]),
                simbox.wrap(mid[2]),
            ]);
            let nc = g.nc;
            for dx in [nc - 1, 0, 1] {
                for dy in [nc - 1, 0, 1] {
                    for dz in [nc - 1, 0, 1] {
                        let cell =
                            g.index([(cc[0] + dx) % nc, (cc[1] + dy) % nc, (cc[2] + dz) % nc]);
                        let k = g.count[cell] as usize;
                        if g.slots[cell * crate::CAP..cell * crate::CAP + k]
                            .iter()
                            .any(|&j| by(pos[j as usize]))
                        {
                            return true;
                        }
                    }
                }
            }
            false
        }
    }
}

/// The box cut into cubes of side ≤ d / √3, less the covered ones.
fn first_cells(pos: &[[f64; 3]], grid: Option<&Grid>, simbox: SimBox, d2: f64) -> Active {
    let m = ((simbox.l * 3f64.sqrt() / d2.sqrt()).ceil() as usize).max(1);
    let side = simbox.l / m as f64;
    let mut corners = Vec::new();
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                let c = [i as f64 * side, j as f64 * side, k as f64 * side];
                if !covered(pos, grid, simbox, c, side, d2) {
                    corners.push(c);
                }
            }
        }
    }
    Active {
        side0: side,
        levels: vec![corners],
    }
}

/// `n` centres in `simbox` by RSA, no two closer than `d`; `progress` is
/// called every [`BATCH`] darts.
pub fn place_random(
    n: usize,
    simbox: SimBox,
    d: f64,
    rng: &mut impl RngExt,
    progress: &mut dyn FnMut(&Insertion),
) -> Result<(Vec<[f64; 3]>, Insertion), ParamError> {
    let d2 = d * d;
    let l = simbox.l;
    let mut pos: Vec<[f64; 3]> = Vec::with_capacity(n);
    // Boxes under three cells a side are checked pair by pair.
    let mut grid = Some(Grid::new(l, d)).filter(|g| g.nc >= 3);
    let mut ins = Insertion {
        placed: 0,
        attempts: 0,
        refinements: 0,
        active_cells: 0,
        cells_from: n,
    };
    let add = |pos: &mut Vec<[f64; 3]>, grid: &mut Option<Grid>, r: [f64; 3]| {
        let i = pos.len() as u32;
        pos.push(r);
        if let Some(g) = grid.as_mut() {
            let c = g.index(g.coords(r));
            g.insert(c, i);
        }
    };
    // Phase 1: the whole box.
    let mut batch_hits = 0u64;
    let mut batch = 0u64;
    while pos.len() < n {
        let r = [
            rng.random_range(0.0..l),
            rng.random_range(0.0..l),
            rng.random_range(0.0..l),
        ];
        ins.attempts += 1;
        batch += 1;
        if is_free(&pos, grid.as_ref(), simbox, r, d2, u32::MAX) {
            add(&mut pos, &mut grid, r);
            batch_hits += 1;
        }
        if batch == BATCH {
            ins.placed = pos.len();
            progress(&ins);
            if (batch_hits as f64) < SWITCH_ACCEPTANCE * BATCH as f64 {
                break;
            }
            batch = 0;
            batch_hits = 0;
        }
    }
    if pos.len() == n {
        ins.placed = n;
        return Ok((pos, ins));
    }
    // Phase 2: darts at the active cells. A rejected dart's cube is split
    // in eight and its covered children dropped: the cells follow the free
    // region where darts find it taken.
    ins.cells_from = pos.len();
    let mut act = first_cells(&pos, grid.as_ref(), simbox, d2);
    let budget = 1000 * n as u64 + 1_000_000 + ins.attempts;
    while pos.len() < n && !act.is_empty() && ins.attempts < budget {
        let (level, k) = act.pick(rng);
        let c = act.levels[level][k];
        let s = act.side(level);
        let r = [
            simbox.wrap(c[0] + rng.random_range(0.0..s)),
            simbox.wrap(c[1] + rng.random_range(0.0..s)),
            simbox.wrap(c[2] + rng.random_range(0.0..s)),
        ];
        ins.attempts += 1;
        if is_free(&pos, grid.as_ref(), simbox, r, d2, u32::MAX) {
            add(&mut pos, &mut grid, r);
            // The cube now holds a centre: covered.
            act.levels[level].swap_remove(k);
        } else if level + 1 < MAX_LEVEL {
            act.levels[level].swap_remove(k);
            ins.refinements += 1;
            if act.levels.len() == level + 1 {
                act.levels.push(Vec::new());
            }
            let h = 0.5 * s;
            for o in 0..8u8 {
                let ch = [
                    c[0] + f64::from(o & 1) * h,
                    c[1] + f64::from((o >> 1) & 1) * h,
                    c[2] + f64::from((o >> 2) & 1) * h,
                ];
                if !covered(&pos, grid.as_ref(), simbox, ch, h, d2) {
                    act.levels[level + 1].push(ch);
                }
            }
        } else if covered(&pos, grid.as_ref(), simbox, c, s, d2) {
            act.levels[level].swap_remove(k);
        }
        if ins.attempts.is_multiple_of(BATCH) {
            ins.placed = pos.len();
            ins.active_cells = act.len();
            progress(&ins);
        }
    }
    ins.placed = pos.len();
    ins.active_cells = act.len();
    if pos.len() < n {
        let packing = pos.len() as f64 / simbox.volume() * std::f64::consts::PI * d2 * d / 6.0;
        return Err(ParamError::new(
            "density",
            format!(
                "random sequential addition filled the box at {} of {n} particles \
                 (packing {packing:.3} with diameter {d}; its limit is about 0.38): lower \
                 the density, or place with `placement: melted`",
                pos.len()
            ),
        ));
    }
    Ok((pos, ins))
}
