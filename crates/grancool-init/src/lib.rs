//! # grancool-init
//!
//! First stage of the pipeline (**init** → md → coarse → correlate → scale):
//! the initial state of physics §3 steps 1-2, as pure data. It reads nothing and
//! writes nothing; the CLI stores its result as a snapshot file.
//!
//! ## Placement
//! Two ways, chosen by [`Placement`]:
//!
//! - `random` (the default, the paper's): random sequential addition, each
//!   centre uniform over the part of the box still free (module [`rsa`]:
//!   plain darts first, then darts at the cells not yet covered, O(N)).
//!   Its long waves are those of a random placement: the particle structure
//!   factor at the box's smallest wavenumbers is O(0.1), like the fluid's.
//! - `melted`: a lattice with spacing ≥ `min_distance` (simple cubic, or
//!   FCC when that is too tight), a random subset of its sites, melted by
//!   hard-sphere Monte Carlo (each sweep moves every particle by a uniform
//!   random step, rejecting moves that bring two centres closer than
//!   `min_distance`). Locally a hard-sphere fluid, but its long waves keep
//!   the lattice's suppression: S(k) at the smallest shells is about 0.02,
//!   and they relax only by diffusion over the box (docs/study/relaxation.md).
//!   Above the hard-sphere freezing packing (0.494) the lattice would not
//!   melt, so such densities are refused.
//!
//! ## Velocities
//! Every particle gets speed `v0` in a uniformly random direction; then the
//! centre-of-mass velocity is removed (so afterwards speeds differ slightly).
//!
//! Everything is deterministic for a given seed (xoshiro256++).

/// This crate's version: part of the cache key of what its stage computes.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

use grancool_core::{ParamError, Particles, SimBox, validate_positive};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

pub mod rsa;
pub mod structure;

pub use rsa::{Insertion, place_random};

/// Hard-sphere packing fraction above which the fluid cannot exist.
pub const FREEZING_PACKING: f64 = 0.494;
/// Packing fraction beyond which random sequential addition cannot go:
/// its jamming limit in 3D is 0.3841 (Torquato, Uche and Stillinger 2006);
/// a finite box may fill a little further.
pub const RSA_PACKING: f64 = 0.39;
/// The largest initial speed (T0 = 1e12 V0-units; beyond, energies overflow).
pub const MAX_V0: f64 = 1e6;

/// Overlap-check cells a particle at most (1.46 at the paper's density):
/// a density 40 times lower still places.
pub const MAX_CELLS_PER_PARTICLE: f64 = 64.0;

/// Parameters of the initial state.
///
/// The one definition of the init stage's parameters: the pipeline file's
/// `init` section (serde, defaults from [`Default`]), the `grancool init`
/// flags (clap) and the cache key (its serialised fields). The seed is
/// the ensemble's (`ensemble.seeds`), the smallest distance the model's
/// r2: neither is a key of the file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct InitParams {
    /// Number of particles N (required: --n or the params file).
    #[arg(long, default_value_t = InitParams::default().n, hide_default_value = true)]
    pub n: usize,
    /// How the centres are placed: random (random sequential addition, the
    /// paper's) or melted (a lattice melted by hard-sphere Monte Carlo).
    #[arg(long, value_enum, default_value_t = InitParams::default().placement)]
    pub placement: Placement,
    /// Number density N / L³ (the paper's 0.514).
    #[arg(long, default_value_t = InitParams::default().density)]
    pub density: f64,
    /// Seed of the ensemble member.
    #[serde(skip)]
    #[arg(skip = InitParams::default().seed)]
    pub seed: u64,
    /// Initial speed of every particle (√3: T0 = 1).
    #[arg(long, default_value_t = InitParams::default().v0)]
    pub v0: f64,
    /// Smallest allowed centre distance (physics §3: R2, so the shell starts empty).
    #[serde(skip)]
    #[arg(skip = InitParams::default().min_distance)]
    pub min_distance: f64,
    /// Most hard-sphere Monte Carlo sweeps spent melting the lattice.
    #[arg(long, default_value_t = InitParams::default().max_sweeps)]
    pub max_sweeps: usize,
    /// Melting is done when the mean Bragg intensity |Σ exp(i G·r)|² / N at
    /// the lattice's three basis vectors G has fallen below this (about N for
    /// the lattice, O(1) for a fluid).
    #[serde(skip)]
    #[arg(skip = InitParams::default().melt_bragg)]
    pub melt_bragg: f64,
}

/// How the initial centres are placed (crate docs).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Placement {
    /// Random sequential addition: uniform, no two centres closer than
    /// `min_distance` (the paper's).
    Random,
    /// A lattice subset melted by hard-sphere Monte Carlo (grancool before
    /// init 0.4; its long waves keep the lattice's suppression).
    Melted,
}

impl std::fmt::Display for Placement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Placement::Random => "random",
            Placement::Melted => "melted",
        })
    }
}

impl Default for InitParams {
    fn default() -> Self {
        Self {
            n: 20_000,
            placement: Placement::Random,
            density: 0.514,
            seed: 1,
            v0: 3f64.sqrt(),
            min_distance: 1.1,
            max_sweeps: 2000,
            melt_bragg: 4.0,
        }
    }
}

impl InitParams {
    pub fn validate(&self) -> Result<SimBox, ParamError> {
        if self.n == 0 {
            return Err(ParamError::new("n", "must be at least 1"));
        }
        if self.n > u32::MAX as usize {
            return Err(ParamError::new("n", "must fit in 32 bits"));
        }
        validate_positive("density", self.density)?;
        validate_positive("min_distance", self.min_distance)?;
        if !self.v0.is_finite() || self.v0 < 0.0 || self.v0 > MAX_V0 {
            return Err(ParamError::new(
                "v0",
                format!(
                    "must be finite, >= 0 and at most {MAX_V0:e} (√3 gives T0 = 1), got {}",
                    self.v0
                ),
            ));
        }
        let packing = self.packing();
        if packing > FREEZING_PACKING {
            return Err(ParamError::new(
                "density",
                format!(
                    "density {} with min_distance {} is a packing fraction of {packing:.3}, \
                     above the hard-sphere freezing point {FREEZING_PACKING}: no random \
                     non-overlapping placement exists there",
                    self.density, self.min_distance
                ),
            ));
        }
        // The overlap checks' cells (side >= min_distance) grow as
        // N / (density d³); a vanishing density would ask for more cells
        // than memory or a usize holds.
        let cells = self.n as f64 / (self.density * self.min_distance.powi(3));
        if cells > MAX_CELLS_PER_PARTICLE * self.n as f64 + 1e6 {
            return Err(ParamError::new(
                "density",
                format!(
                    "density {} is so low that the box of {} particles holds {cells:.3e} cells \
                     of side {} for the overlap checks (at most {MAX_CELLS_PER_PARTICLE} a \
                     particle): raise it",
                    self.density, self.n, self.min_distance
                ),
            ));
        }
        if self.placement == Placement::Random && packing > RSA_PACKING {
            return Err(ParamError::new(
                "density",
                format!(
                    "density {} with min_distance {} is a packing fraction of {packing:.3}, \
                     past the limit of random sequential addition (about 0.384, refused \
                     above {RSA_PACKING}): lower the density, or place with \
                     `placement: melted` (up to {FREEZING_PACKING})",
                    self.density, self.min_distance
                ),
            ));
        }
        SimBox::for_density(self.n, self.density)
    }

    /// Packing fraction of spheres of diameter `min_distance`.
    pub fn packing(&self) -> f64 {
        self.density * std::f64::consts::PI * self.min_distance.powi(3) / 6.0
    }
}

/// How the melting went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Melt {
    /// Monte Carlo sweeps done.
    pub sweeps: usize,
    /// Mean Bragg intensity of the starting lattice at the end.
    pub bragg: f64,
    /// Acceptance of the last sweep.
    pub acceptance: f64,
}

/// How the placement went, so far or at its end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Placed {
    /// Random sequential addition.
    Inserted(Insertion),
    /// A melted lattice.
    Melted(Melt),
}

/// The initial state: particles (ids 0..N) and their box.
pub fn initial_state(p: &InitParams) -> Result<(Particles, SimBox), ParamError> {
    initial_state_with_progress(p, &mut |_| {}).map(|(parts, b, _)| (parts, b))
}

/// As [`initial_state`], calling `progress` as the placement goes (after
/// every sweep of a melt, every few thousand darts of an insertion).
pub fn initial_state_with_progress(
    p: &InitParams,
    progress: &mut dyn FnMut(&Placed),
) -> Result<(Particles, SimBox, Placed), ParamError> {
    let simbox = p.validate()?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(p.seed);
    let (pos, placed) = match p.placement {
        Placement::Random => {
            let (pos, ins) = place_random(p.n, simbox, p.min_distance, &mut rng, &mut |i| {
                progress(&Placed::Inserted(*i));
            })?;
            (pos, Placed::Inserted(ins))
        }
        Placement::Melted => {
            let (pos, melt) = place(
                p.n,
                simbox,
                p.min_distance,
                p.max_sweeps,
                p.melt_bragg,
                &mut rng,
                &mut |m| progress(&Placed::Melted(*m)),
            )?;
            if melt.bragg >= p.melt_bragg {
                return Err(ParamError::new(
                    "max_sweeps",
                    format!(
                        "the starting lattice did not melt in {} sweeps (Bragg intensity {:.1}, \
                         target {}): raise max_sweeps or lower the density",
                        melt.sweeps, melt.bragg, p.melt_bragg
                    ),
                ));
            }
            (pos, Placed::Melted(melt))
        }
    };
    let mut vel = equal_speed_velocities(p.n, p.v0, &mut rng);
    remove_mean(&mut vel);
    let mut parts = Particles::with_capacity(p.n);
    for (i, (r, v)) in pos.into_iter().zip(vel).enumerate() {
        parts.push(i as u32, r, v);
    }
    Ok((parts, simbox, placed))
}

/// Speeds all equal to `v0`, directions uniform on the sphere.
pub fn equal_speed_velocities(n: usize, v0: f64, rng: &mut impl RngExt) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            let cz: f64 = rng.random_range(-1.0..=1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let s = (1.0 - cz * cz).max(0.0).sqrt();
            [v0 * s * phi.cos(), v0 * s * phi.sin(), v0 * cz]
        })
        .collect()
}

/// Subtracts the mean, so that the total momentum vanishes.
pub fn remove_mean(v: &mut [[f64; 3]]) {
    let n = v.len() as f64;
    let mut m = [0.0; 3];
    for a in v.iter() {
        for k in 0..3 {
            m[k] += a[k];
        }
    }
    for c in &mut m {
        *c /= n;
    }
    for a in v.iter_mut() {
        for k in 0..3 {
            a[k] -= m[k];
        }
    }
}

/// Lattice sites with nearest-neighbour spacing ≥ `d`, at least `n` of them,
/// and the wavenumber of the lattice's basis vectors.
fn lattice(n: usize, simbox: SimBox, d: f64) -> Result<(Vec<[f64; 3]>, f64), ParamError> {
    let l = simbox.l;
    let m = (n as f64).cbrt().ceil() as usize;
    let m = if m * m * m < n { m + 1 } else { m };
    let a = l / m as f64;
    if a >= d {
        let mut s = Vec::with_capacity(m * m * m);
        for i in 0..m {
            for j in 0..m {
                for k in 0..m {
                    s.push([
                        (i as f64 + 0.5) * a,
                        (j as f64 + 0.5) * a,
                        (k as f64 + 0.5) * a,
                    ]);
                }
            }
        }
        return Ok((s, std::f64::consts::TAU / a));
    }
    let mut m = ((n as f64) / 4.0).cbrt().ceil() as usize;
    if 4 * m * m * m < n {
        m += 1;
    }
    let a = l / m as f64;
    if a / 2f64.sqrt() < d {
        return Err(ParamError::new(
            "density",
            format!("no lattice with spacing >= {d} holds {n} particles in a box of side {l}"),
        ));
    }
    let basis = [
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.0],
        [0.5, 0.0, 0.5],
        [0.0, 0.5, 0.5],
    ];
    let mut s = Vec::with_capacity(4 * m * m * m);
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                for b in &basis {
                    s.push([
                        (i as f64 + b[0] + 0.25) * a,
                        (j as f64 + b[1] + 0.25) * a,
                        (k as f64 + b[2] + 0.25) * a,
                    ]);
                }
            }
        }
    }
    Ok((s, std::f64::consts::TAU / a))
}

/// Mean of |Σ exp(i g r_k)|² / N over the three axes k.
fn bragg(pos: &[[f64; 3]], g: f64) -> f64 {
    let mut total = 0.0;
    for k in 0..3 {
        let (c, s) = pos.iter().fold((0.0, 0.0), |(c, s), r| {
            (c + (g * r[k]).cos(), s + (g * r[k]).sin())
        });
        total += c * c + s * s;
    }
    total / (3.0 * pos.len() as f64)
}

/// A uniform grid of cells of side ≥ `d` for the overlap checks.
pub(crate) struct Grid {
    nc: usize,
    side: f64,
    count: Vec<u8>,
    slots: Vec<u32>,
}

pub(crate) const CAP: usize = 32;

impl Grid {
    fn new(l: f64, d: f64) -> Self {
        let nc = ((l / d).floor() as usize).max(1);
        Self {
            nc,
            side: l / nc as f64,
            count: vec![0; nc * nc * nc],
            slots: vec![0; nc * nc * nc * CAP],
        }
    }

    fn coords(&self, r: [f64; 3]) -> [usize; 3] {
        r.map(|c| ((c / self.side) as usize).min(self.nc - 1))
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[0] * self.nc + c[1]) * self.nc + c[2]
    }

    fn insert(&mut self, cell: usize, i: u32) {
        let k = self.count[cell] as usize;
        // A cell of side < 1.3 d cannot hold CAP hard spheres (volume bound).
        assert!(k < CAP, "hard-sphere cell overflow");
        self.slots[cell * CAP + k] = i;
        self.count[cell] += 1;
    }

    fn remove(&mut self, cell: usize, i: u32) {
        let k = self.count[cell] as usize;
        let s = &mut self.slots[cell * CAP..cell * CAP + k];
        let at = s
            .iter()
            .position(|&j| j == i)
            .expect("particle in its cell");
        s[at] = s[k - 1];
        self.count[cell] -= 1;
    }
}

/// True when `r` is at least `d` from every other particle (`skip` excluded).
fn is_free(
    pos: &[[f64; 3]],
    grid: Option<&Grid>,
    simbox: SimBox,
    r: [f64; 3],
    d2: f64,
    skip: u32,
) -> bool {
    let Some(grid) = grid else {
        return pos
            .iter()
            .enumerate()
            .all(|(j, &q)| j as u32 == skip || simbox.dist2(r, q) >= d2);
    };
    let c = grid.coords(r);
    let nc = grid.nc;
    for dx in [nc - 1, 0, 1] {
        for dy in [nc - 1, 0, 1] {
            for dz in [nc - 1, 0, 1] {
                let cell = grid.index([(c[0] + dx) % nc, (c[1] + dy) % nc, (c[2] + dz) % nc]);
                let k = grid.count[cell] as usize;
                for &j in &grid.slots[cell * CAP..cell * CAP + k] {
                    if j != skip && simbox.dist2(r, pos[j as usize]) < d2 {
                        return false;
                    }
                }
            }
        }
    }
    true
}

/// Random non-overlapping placement: a lattice subset melted by hard-sphere
/// Monte Carlo (see the crate docs).
/// Sweeps until the lattice's Bragg intensity is below `melt_bragg` or
/// `max_sweeps` are done.
pub fn place(
    n: usize,
    simbox: SimBox,
    d: f64,
    max_sweeps: usize,
    melt_bragg: f64,
    rng: &mut impl RngExt,
    progress: &mut dyn FnMut(&Melt),
) -> Result<(Vec<[f64; 3]>, Melt), ParamError> {
    let (sites, g) = lattice(n, simbox, d)?;
    // Partial Fisher-Yates: a uniformly random subset of n sites.
    let mut order: Vec<usize> = (0..sites.len()).collect();
    for i in 0..n {
        let j = rng.random_range(i..order.len());
        order.swap(i, j);
    }
    // Keep the chosen sites in lattice order: neighbours in space stay close
    // in memory, which makes the sweeps several times faster at large N.
    let mut chosen: Vec<usize> = Vec::with_capacity(n);
    chosen.extend_from_slice(&order[..n]);
    chosen.sort_unstable();
    let mut pos: Vec<[f64; 3]> = chosen.iter().map(|&k| sites[k]).collect();
    // Boxes under three cells a side are checked pair by pair.
    let mut grid = Some(Grid::new(simbox.l, d)).filter(|g| g.nc >= 3);
    let mut cell_of = vec![0; n];
    if let Some(g) = grid.as_mut() {
        for (i, &r) in pos.iter().enumerate() {
            cell_of[i] = g.index(g.coords(r));
            g.insert(cell_of[i], i as u32);
        }
    }
    let d2 = d * d;
    // Step size adapted towards an acceptance of 0.2, which melted fastest.
    let mut delta = 0.5 * d;
    let mut melt = Melt {
        sweeps: 0,
        bragg: bragg(&pos, g),
        acceptance: 1.0,
    };
    while melt.bragg >= melt_bragg && melt.sweeps < max_sweeps {
        let mut accepted = 0usize;
        for i in 0..n {
            let r = pos[i];
            let trial = [
                simbox.wrap(r[0] + rng.random_range(-delta..delta)),
                simbox.wrap(r[1] + rng.random_range(-delta..delta)),
                simbox.wrap(r[2] + rng.random_range(-delta..delta)),
            ];
            if is_free(&pos, grid.as_ref(), simbox, trial, d2, i as u32) {
                accepted += 1;
                pos[i] = trial;
                if let Some(g) = grid.as_mut() {
                    let c = g.index(g.coords(trial));
                    if c != cell_of[i] {
                        g.remove(cell_of[i], i as u32);
                        g.insert(c, i as u32);
                        cell_of[i] = c;
                    }
                }
            }
        }
        let acc = accepted as f64 / n as f64;
        delta = (delta * (acc / 0.2).clamp(0.5, 1.5)).clamp(1e-3 * d, 0.5 * simbox.l.min(2.0 * d));
        // The Bragg sum costs about half a sweep: look every few sweeps.
        let sweeps = melt.sweeps + 1;
        melt = Melt {
            sweeps,
            bragg: if sweeps.is_multiple_of(8) || sweeps == max_sweeps {
                bragg(&pos, g)
            } else {
                melt.bragg
            },
            acceptance: acc,
        };
        progress(&melt);
    }
    Ok((pos, melt))
}

#[cfg(test)]
mod tests;
