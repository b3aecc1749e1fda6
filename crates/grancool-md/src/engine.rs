//! The engine: state, forces, neighbour lists, one integration step.

use grancool_core::{Model, ParamError, Particles, SimBox, validate_positive};
use std::time::Instant;

use rayon::prelude::*;
use thiserror::Error;

/// Particles per unit of parallel work. Fixed, so that results do not depend
/// on the number of threads.
const CHUNK: usize = 2048;

/// Where the friction sub-step sits in the step (see the crate docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    /// Friction after the second half-kick (direction from v(t + dt)).
    Split,
    /// Friction before the second half-kick (direction from v(t + dt/2)).
    HalfStep,
}

impl Scheme {
    pub fn name(&self) -> &'static str {
        match self {
            Scheme::Split => "split",
            Scheme::HalfStep => "half-step",
        }
    }

    pub fn parse(s: &str) -> Result<Self, ParamError> {
        match s {
            "split" => Ok(Scheme::Split),
            "half-step" => Ok(Scheme::HalfStep),
            _ => Err(ParamError::new(
                "scheme",
                format!("{s:?} is not one of \"split\", \"half-step\""),
            )),
        }
    }
}

/// Engine parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MdParams {
    pub model: Model,
    /// Time step (default 0.0005).
    pub dt: f64,
    /// Verlet-list skin: the list holds pairs closer than r2 + skin.
    pub skin: f64,
    pub scheme: Scheme,
}

impl MdParams {
    pub fn new(model: Model, dt: f64) -> Self {
        Self {
            model,
            dt,
            skin: 0.2,
            scheme: Scheme::Split,
        }
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        self.model.validate()?;
        validate_positive("dt", self.dt)?;
        validate_positive("skin", self.skin)
    }
}

/// A broken run: what happened, where and to whom.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MdError {
    #[error(
        "particles {id_i} and {id_j} are {r:.6} apart, inside the hard core r1 = {r1}, \
         at step {step}: the time step is too large for this approach speed"
    )]
    Overlap {
        id_i: u32,
        id_j: u32,
        r: f64,
        r1: f64,
        step: u64,
    },
    #[error("non-finite {what} at step {step}{}", id.map(|i| format!(" (particle {i})")).unwrap_or_default())]
    NonFinite {
        what: String,
        id: Option<u32>,
        step: u64,
    },
    #[error(
        "energy blow-up at step {step}: |E_kin + E_pot + W - E_0| = {residual:.4e} exceeds \
         {limit:.4e}"
    )]
    Blowup {
        residual: f64,
        limit: f64,
        step: u64,
    },
    #[error("bad input state: {0}")]
    Input(String),
}

/// A pair inside the shell at the current positions, seen from particle `i`
/// (every pair is held twice, once from each side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    pub i: u32,
    pub j: u32,
    /// Unit vector from i to j (minimum image).
    pub n: [f64; 3],
    pub r: f64,
    /// |F_n| = −dV/dr at r.
    pub f: f64,
}

/// What the force pass leaves for one chunk of particles: its contacts
/// (grouped by i, ascending), the total normal force on each of its
/// contacted particles, and its share of the potential energy.
#[derive(Debug, Clone, Default)]
struct ChunkForces {
    contacts: Vec<Contact>,
    force: Vec<(u32, [f64; 3])>,
    e_pot: f64,
}

/// Everything needed to continue a run bit-identically: the particles in
/// their current order, the positions at the last list build, and the
/// counters.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineState {
    pub particles: Particles,
    pub x_ref: [Vec<f64>; 3],
    pub step: u64,
    pub w_friction: f64,
    pub e0: f64,
    pub n_rebuilds: u64,
}

/// Work done in the last step, for cost accounting.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepCost {
    pub rebuilt: bool,
    pub contacts: usize,
    pub list_pairs: usize,
}

/// Wall time spent in each part of the step since the engine was made.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// The first half-kick and the drift.
    pub drift: f64,
    pub rebuild: f64,
    /// The force pass, with the second half-kick (Split scheme).
    pub forces: f64,
    /// The friction sub-step (and the second half-kick in HalfStep).
    pub friction: f64,
}

struct Grid {
    nc: usize,
    side: f64,
}

/// The MD engine.
pub struct Engine {
    simbox: SimBox,
    params: MdParams,
    p: Particles,
    xr: [Vec<f64>; 3],
    /// Shell contacts of each particle at the current positions.
    ncont: Vec<u32>,
    /// Full Verlet list (each pair from both sides), CSR.
    start: Vec<u32>,
    nbr: Vec<u32>,
    chunks: Vec<ChunkForces>,
    grid: Option<Grid>,
    step: u64,
    w_friction: f64,
    e0: f64,
    n_rebuilds: u64,
    last: StepCost,
    timings: Timings,
}

#[inline]
fn min_image(d: f64, l: f64, half: f64) -> f64 {
    if d > half {
        d - l
    } else if d < -half {
        d + l
    } else {
        d
    }
}

/// Sums per fixed chunk, then the partial sums in order: deterministic.
fn chunked_sum<F: Fn(usize) -> f64 + Sync>(n: usize, term: F) -> f64 {
    let parts: Vec<f64> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            (c * CHUNK..((c + 1) * CHUNK).min(n))
                .map(&term)
                .sum::<f64>()
        })
        .collect();
    parts.iter().sum()
}

/// Splits three arrays into aligned chunks of CHUNK, for parallel writes.
fn chunks3(a: &mut [Vec<f64>; 3]) -> Vec<[&mut [f64]; 3]> {
    let [x, y, z] = a;
    x.chunks_mut(CHUNK)
        .zip(y.chunks_mut(CHUNK))
        .zip(z.chunks_mut(CHUNK))
        .map(|((x, y), z)| [x, y, z])
        .collect()
}

impl Engine {
    /// A fresh engine at step 0; E_0 is the energy of this state.
    pub fn new(particles: Particles, simbox: SimBox, params: MdParams) -> Result<Self, MdError> {
        let state = EngineState {
            x_ref: [
                particles.x.clone(),
                particles.y.clone(),
                particles.z.clone(),
            ],
            particles,
            step: 0,
            w_friction: 0.0,
            e0: f64::NAN,
            n_rebuilds: 0,
        };
        let mut e = Self::from_state(state, simbox, params)?;
        e.e0 = e.kinetic_energy() + e.potential_energy();
        Ok(e)
    }

    /// Restores an engine from [`Engine::state`]; continues bit-identically.
    pub fn from_state(
        state: EngineState,
        simbox: SimBox,
        params: MdParams,
    ) -> Result<Self, MdError> {
        params
            .validate()
            .map_err(|e| MdError::Input(e.to_string()))?;
        let n = state.particles.len();
        if n == 0 {
            return Err(MdError::Input("no particles".into()));
        }
        if n > u32::MAX as usize / 64 {
            return Err(MdError::Input(format!(
                "{n} particles is more than the engine indexes"
            )));
        }
        if state.x_ref.iter().any(|c| c.len() != n) {
            return Err(MdError::Input(
                "reference positions do not match the particles".into(),
            ));
        }
        let l = simbox.l;
        let r_cut = params.model.r2 + params.skin;
        // Cells of side >= r_cut, at most about 2N of them, at least 3 a side.
        let nc_max = ((2 * n) as f64).cbrt().ceil().max(3.0) as usize;
        let nc = ((l / r_cut).floor() as usize).min(nc_max);
        let grid = (nc >= 3).then(|| Grid {
            nc,
            side: l / nc as f64,
        });
        let mut e = Self {
            simbox,
            params,
            p: state.particles,
            xr: state.x_ref,
            ncont: vec![0; n],
            start: Vec::new(),
            nbr: Vec::new(),
            chunks: Vec::new(),
            grid,
            step: state.step,
            w_friction: state.w_friction,
            e0: state.e0,
            n_rebuilds: state.n_rebuilds,
            last: StepCost::default(),
            timings: Timings::default(),
        };
        e.build_list();
        e.compute_forces(false)?;
        Ok(e)
    }

    /// The state to checkpoint.
    pub fn state(&self) -> EngineState {
        EngineState {
            particles: self.p.clone(),
            x_ref: self.xr.clone(),
            step: self.step,
            w_friction: self.w_friction,
            e0: self.e0,
            n_rebuilds: self.n_rebuilds,
        }
    }

    pub fn particles(&self) -> &Particles {
        &self.p
    }
    pub fn simbox(&self) -> SimBox {
        self.simbox
    }
    pub fn params(&self) -> &MdParams {
        &self.params
    }
    pub fn step(&self) -> u64 {
        self.step
    }
    pub fn w_friction(&self) -> f64 {
        self.w_friction
    }
    pub fn e0(&self) -> f64 {
        self.e0
    }
    pub fn n_rebuilds(&self) -> u64 {
        self.n_rebuilds
    }
    pub fn last_cost(&self) -> StepCost {
        self.last
    }
    pub fn timings(&self) -> Timings {
        self.timings
    }

    /// Pairs inside the shell at the current positions.
    pub fn n_contacts(&self) -> usize {
        self.chunks.iter().map(|c| c.contacts.len()).sum::<usize>() / 2
    }

    /// Every contact, from both sides, in particle order.
    pub fn contacts(&self) -> impl Iterator<Item = &Contact> {
        self.chunks.iter().flat_map(|c| c.contacts.iter())
    }

    /// Normal forces at the current positions, indexed like the particles.
    pub fn forces(&self) -> [Vec<f64>; 3] {
        let n = self.p.len();
        let mut f = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        for (i, fi) in self.chunks.iter().flat_map(|c| c.force.iter()) {
            for k in 0..3 {
                f[k][*i as usize] = fi[k];
            }
        }
        f
    }

    /// Sets the friction coefficient (the protocol switches it at t = 0).
    pub fn set_mu(&mut self, mu: f64) {
        self.params.model.mu = mu;
    }

    /// Bytes held per particle by the engine's arrays (capacity, not length).
    pub fn bytes_per_particle(&self) -> f64 {
        let f64s = 3 * self.xr[0].capacity() + 6 * self.p.x.capacity();
        let u32s = self.p.id.capacity()
            + self.ncont.capacity()
            + self.start.capacity()
            + self.nbr.capacity();
        let chunk_bytes: usize = self
            .chunks
            .iter()
            .map(|c| {
                c.contacts.capacity() * std::mem::size_of::<Contact>()
                    + c.force.capacity() * std::mem::size_of::<(u32, [f64; 3])>()
            })
            .sum();
        (8 * f64s + 4 * u32s + chunk_bytes) as f64 / self.p.len() as f64
    }

    pub fn kinetic_energy(&self) -> f64 {
        let p = &self.p;
        0.5 * self.params.model.mass
            * chunked_sum(p.len(), |i| {
                p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i]
            })
    }

    /// Potential energy at the current positions.
    pub fn potential_energy(&self) -> f64 {
        self.chunks.iter().map(|c| c.e_pot).sum()
    }

    /// ⟨v_k⁴⟩ / ⟨v_k²⟩² averaged over the components k (about the mean
    /// velocity, which is zero up to round-off).
    pub fn velocity_kurtosis(&self) -> f64 {
        let p = &self.p;
        let n = p.len();
        let mut k = 0.0;
        for c in [&p.vx, &p.vy, &p.vz] {
            let m2 = chunked_sum(n, |i| c[i] * c[i]) / n as f64;
            let m4 = chunked_sum(n, |i| c[i].powi(4)) / n as f64;
            k += m4 / (m2 * m2) / 3.0;
        }
        k
    }

    pub fn momentum(&self) -> [f64; 3] {
        let m = self.params.model.mass;
        let p = &self.p;
        [
            m * chunked_sum(p.len(), |i| p.vx[i]),
            m * chunked_sum(p.len(), |i| p.vy[i]),
            m * chunked_sum(p.len(), |i| p.vz[i]),
        ]
    }

    /// Smallest distance among neighbour-list pairs (exact whenever it is
    /// below r2; infinite when the list is empty).
    pub fn min_pair_distance(&self) -> f64 {
        let n = self.p.len();
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let p = &self.p;
        let parts: Vec<f64> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut m = f64::INFINITY;
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    for &j in &self.nbr[self.start[i] as usize..self.start[i + 1] as usize] {
                        let j = j as usize;
                        let dx = min_image(p.x[j] - p.x[i], l, half);
                        let dy = min_image(p.y[j] - p.y[i], l, half);
                        let dz = min_image(p.z[j] - p.z[i], l, half);
                        m = m.min(dx * dx + dy * dy + dz * dz);
                    }
                }
                m
            })
            .collect();
        parts.into_iter().fold(f64::INFINITY, f64::min).sqrt()
    }

    /// Rebuilds the Verlet list from the current positions.
    pub fn rebuild(&mut self) {
        for k in 0..3 {
            let src = [&self.p.x, &self.p.y, &self.p.z][k];
            self.xr[k].copy_from_slice(src);
        }
        self.build_list();
        self.n_rebuilds += 1;
    }

    /// Sorts the particles by the cell of their reference position and builds
    /// the full list from the reference positions. A state restored from a
    /// checkpoint is already in this order, so the sort is the identity.
    /// Invalidates the per-chunk force records (their indices).
    fn build_list(&mut self) {
        let n = self.p.len();
        let r_cut = self.params.model.r2 + self.params.skin;
        let rc2 = r_cut * r_cut;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        self.chunks.clear();
        let Some(grid) = &self.grid else {
            // Tiny box: all pairs.
            self.start.clear();
            self.nbr.clear();
            self.start.push(0);
            for i in 0..n {
                for j in 0..n {
                    let dx = min_image(self.xr[0][j] - self.xr[0][i], l, half);
                    let dy = min_image(self.xr[1][j] - self.xr[1][i], l, half);
                    let dz = min_image(self.xr[2][j] - self.xr[2][i], l, half);
                    if i != j && dx * dx + dy * dy + dz * dz < rc2 {
                        self.nbr.push(j as u32);
                    }
                }
                self.start.push(self.nbr.len() as u32);
            }
            return;
        };
        let (nc, side) = (grid.nc, grid.side);
        let coord = |x: f64| ((x / side) as usize).min(nc - 1);
        let xr = &self.xr;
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
            for a in self.xr.iter_mut() {
                *a = perm.iter().map(|&q| a[q as usize]).collect();
            }
        }
        let cell_sorted: Vec<u32> = perm.iter().map(|&q| cell[q as usize]).collect();
        drop(cell);
        drop(perm);
        let xr = &self.xr;
        let parts: Vec<(Vec<u32>, Vec<u32>)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ch| {
                let lo = ch * CHUNK;
                let hi = ((ch + 1) * CHUNK).min(n);
                let mut counts = Vec::with_capacity(hi - lo);
                let mut list = Vec::with_capacity(12 * (hi - lo));
                for i in lo..hi {
                    let before = list.len();
                    let (xi, yi, zi) = (xr[0][i], xr[1][i], xr[2][i]);
                    let c = cell_sorted[i] as usize;
                    let (cx, cy, cz) = (c / (nc * nc), (c / nc) % nc, c % nc);
                    for ox in [nc - 1, 0, 1] {
                        for oy in [nc - 1, 0, 1] {
                            for oz in [nc - 1, 0, 1] {
                                let nb =
                                    (((cx + ox) % nc) * nc + (cy + oy) % nc) * nc + (cz + oz) % nc;
                                let (a, b) = (cstart[nb] as usize, cstart[nb + 1] as usize);
                                for (j, ((&xj, &yj), &zj)) in xr[0][a..b]
                                    .iter()
                                    .zip(&xr[1][a..b])
                                    .zip(&xr[2][a..b])
                                    .enumerate()
                                {
                                    let dx = min_image(xj - xi, l, half);
                                    let dy = min_image(yj - yi, l, half);
                                    let dz = min_image(zj - zi, l, half);
                                    if dx * dx + dy * dy + dz * dz < rc2 && a + j != i {
                                        list.push((a + j) as u32);
                                    }
                                }
                            }
                        }
                    }
                    counts.push((list.len() - before) as u32);
                }
                (counts, list)
            })
            .collect();
        self.start.clear();
        self.nbr.clear();
        self.start.push(0);
        let mut acc = 0u32;
        for (counts, list) in parts {
            for c in counts {
                acc += c;
                self.start.push(acc);
            }
            self.nbr.extend_from_slice(&list);
        }
    }

    /// Finds every particle's contacts at the current positions (each
    /// particle gathers its own: no scatter, so chunks run in parallel) and
    /// its total normal force; with `kick`, applies the half-kick at once.
    fn compute_forces(&mut self, kick: bool) -> Result<(), MdError> {
        let model = self.params.model;
        let r2sq = model.r2 * model.r2;
        let h = 0.5 * self.params.dt / model.mass;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let Particles {
            x,
            y,
            z,
            vx,
            vy,
            vz,
            ..
        } = &mut self.p;
        let (x, y, z) = (&*x, &*y, &*z);
        let (start, nbr) = (&self.start, &self.nbr);
        let mut v = [std::mem::take(vx), std::mem::take(vy), std::mem::take(vz)];
        let lanes: Vec<_> = chunks3(&mut v)
            .into_iter()
            .zip(self.ncont.chunks_mut(CHUNK))
            .collect();
        let results: Vec<Result<ChunkForces, (u32, u32, f64)>> = lanes
            .into_par_iter()
            .enumerate()
            .map(|(ch, (vc, nc))| {
                let lo = ch * CHUNK;
                let mut out = ChunkForces::default();
                for (k, ncont) in nc.iter_mut().enumerate() {
                    let i = lo + k;
                    let (xi, yi, zi) = (x[i], y[i], z[i]);
                    let first = out.contacts.len();
                    let mut fi = [0.0; 3];
                    for &j in &nbr[start[i] as usize..start[i + 1] as usize] {
                        let ju = j as usize;
                        let dx = min_image(x[ju] - xi, l, half);
                        let dy = min_image(y[ju] - yi, l, half);
                        let dz = min_image(z[ju] - zi, l, half);
                        let rsq = dx * dx + dy * dy + dz * dz;
                        if rsq < r2sq {
                            let r = rsq.sqrt();
                            if r.is_nan() || r < model.r1 {
                                return Err((i as u32, j, r));
                            }
                            let inv = 1.0 / r;
                            let nv = [dx * inv, dy * inv, dz * inv];
                            let f = model.force(r);
                            // The force on i from j points from j to i.
                            for q in 0..3 {
                                fi[q] -= f * nv[q];
                            }
                            out.e_pot += 0.5 * model.energy(r);
                            out.contacts.push(Contact {
                                i: i as u32,
                                j,
                                n: nv,
                                r,
                                f,
                            });
                        }
                    }
                    *ncont = (out.contacts.len() - first) as u32;
                    if *ncont > 0 {
                        out.force.push((i as u32, fi));
                        if kick {
                            for q in 0..3 {
                                vc[q][k] += h * fi[q];
                            }
                        }
                    }
                }
                Ok(out)
            })
            .collect();
        let [a, b, c] = v;
        (*vx, *vy, *vz) = (a, b, c);
        self.chunks.clear();
        for r in results {
            match r {
                Ok(c) => self.chunks.push(c),
                Err((i, j, r)) => {
                    return Err(MdError::Overlap {
                        id_i: self.p.id[i as usize],
                        id_j: self.p.id[j as usize],
                        r,
                        r1: model.r1,
                        step: self.step,
                    });
                }
            }
        }
        self.last.contacts = self.n_contacts();
        self.last.list_pairs = self.nbr.len() / 2;
        Ok(())
    }

    /// The first half-kick (forces of the last force pass) fused with the
    /// drift; returns the largest squared displacement since the list build.
    fn kick_drift(&mut self) -> f64 {
        let dt = self.params.dt;
        let h = 0.5 * dt / self.params.model.mass;
        let simbox = self.simbox;
        let (l, half) = (simbox.l, 0.5 * simbox.l);
        let Particles {
            x,
            y,
            z,
            vx,
            vy,
            vz,
            ..
        } = &mut self.p;
        let mut pos = [std::mem::take(x), std::mem::take(y), std::mem::take(z)];
        let mut vel = [std::mem::take(vx), std::mem::take(vy), std::mem::take(vz)];
        let xr = &self.xr;
        let chunks = &self.chunks;
        let lanes: Vec<_> = chunks3(&mut pos)
            .into_iter()
            .zip(chunks3(&mut vel))
            .collect();
        let parts: Vec<f64> = lanes
            .into_par_iter()
            .enumerate()
            .map(|(ch, (pc, vc))| {
                let lo = ch * CHUNK;
                if let Some(cf) = chunks.get(ch) {
                    for (i, fi) in &cf.force {
                        let k = *i as usize - lo;
                        for q in 0..3 {
                            vc[q][k] += h * fi[q];
                        }
                    }
                }
                let mut m: f64 = 0.0;
                for k in 0..pc[0].len() {
                    let i = lo + k;
                    let mut d2 = 0.0;
                    for q in 0..3 {
                        let c = simbox.wrap(pc[q][k] + vc[q][k] * dt);
                        pc[q][k] = c;
                        let d = min_image(c - xr[q][i], l, half);
                        d2 += d * d;
                    }
                    m = m.max(d2);
                }
                m
            })
            .collect();
        let [a, b, c] = pos;
        (*x, *y, *z) = (a, b, c);
        let [a, b, c] = vel;
        (*vx, *vy, *vz) = (a, b, c);
        parts
            .into_iter()
            .fold(0.0, |a, b| if b > a || b.is_nan() { b } else { a })
    }

    /// The second half-kick alone (HalfStep scheme).
    fn kick(&mut self) {
        let h = 0.5 * self.params.dt / self.params.model.mass;
        let chunks = &self.chunks;
        let mut vel = [
            std::mem::take(&mut self.p.vx),
            std::mem::take(&mut self.p.vy),
            std::mem::take(&mut self.p.vz),
        ];
        chunks3(&mut vel)
            .into_par_iter()
            .enumerate()
            .for_each(|(ch, vc)| {
                if let Some(cf) = chunks.get(ch) {
                    for (i, fi) in &cf.force {
                        let k = *i as usize - ch * CHUNK;
                        for q in 0..3 {
                            vc[q][k] += h * fi[q];
                        }
                    }
                }
            });
        let [a, b, c] = vel;
        (self.p.vx, self.p.vy, self.p.vz) = (a, b, c);
    }

    /// The friction sub-step over time `h`; returns the kinetic energy removed.
    fn friction(&mut self, h: f64) -> f64 {
        let mu = self.params.model.mu;
        if mu == 0.0 || self.chunks.iter().all(|c| c.contacts.is_empty()) {
            return 0.0;
        }
        let m = self.params.model.mass;
        let (vx, vy, vz) = (&self.p.vx, &self.p.vy, &self.p.vz);
        let ncont = &self.ncont;
        // Impulses from the velocities before the sub-step (all pairs at once).
        // J_ij is computed with the same bits from both sides, so the pair's
        // two changes are exactly opposite.
        let dv: Vec<Vec<(u32, [f64; 3])>> = self
            .chunks
            .par_iter()
            .map(|cf| {
                let mut out: Vec<(u32, [f64; 3])> = Vec::with_capacity(cf.force.len());
                for c in &cf.contacts {
                    let (i, j) = (c.i as usize, c.j as usize);
                    let vr = [vx[i] - vx[j], vy[i] - vy[j], vz[i] - vz[j]];
                    let s = (vr[0] * vr[0] + vr[1] * vr[1] + vr[2] * vr[2]).sqrt();
                    if out.last().is_none_or(|e| e.0 != c.i) {
                        out.push((c.i, [0.0; 3]));
                    }
                    if s == 0.0 {
                        continue;
                    }
                    // Stick limit, shared among the contacts of both particles.
                    let cap = m * s / (ncont[i] + ncont[j]) as f64;
                    let jm = (mu * c.f * h).min(cap) / (m * s);
                    let acc = &mut out.last_mut().expect("pushed above").1;
                    for (a, r) in acc.iter_mut().zip(vr) {
                        *a -= jm * r;
                    }
                }
                out
            })
            .collect();
        let mut vel = [
            std::mem::take(&mut self.p.vx),
            std::mem::take(&mut self.p.vy),
            std::mem::take(&mut self.p.vz),
        ];
        let de: Vec<f64> = chunks3(&mut vel)
            .into_par_iter()
            .zip(dv.par_iter())
            .enumerate()
            .map(|(ch, (vc, d))| {
                let mut de = 0.0;
                for (i, dvi) in d {
                    let k = *i as usize - ch * CHUNK;
                    for q in 0..3 {
                        de += dvi[q] * (2.0 * vc[q][k] + dvi[q]);
                        vc[q][k] += dvi[q];
                    }
                }
                de
            })
            .collect();
        let [a, b, c] = vel;
        (self.p.vx, self.p.vy, self.p.vz) = (a, b, c);
        let removed = -0.5 * m * de.iter().sum::<f64>();
        self.w_friction += removed;
        removed
    }

    /// One velocity-Verlet step with the friction sub-step.
    pub fn step_once(&mut self) -> Result<(), MdError> {
        let t0 = Instant::now();
        let max_d2 = self.kick_drift();
        let t1 = Instant::now();
        let half_skin = 0.5 * self.params.skin;
        self.last.rebuilt = false;
        if max_d2.is_nan() || max_d2 > half_skin * half_skin {
            if !max_d2.is_finite() {
                let p = &self.p;
                let i = (0..p.len()).find(|&i| {
                    ![p.x[i], p.y[i], p.z[i], p.vx[i], p.vy[i], p.vz[i]]
                        .iter()
                        .all(|v| v.is_finite())
                });
                return Err(MdError::NonFinite {
                    what: "position or velocity".into(),
                    id: i.map(|i| p.id[i]),
                    step: self.step + 1,
                });
            }
            self.rebuild();
            self.last.rebuilt = true;
        }
        let t2 = Instant::now();
        self.step += 1;
        let split = self.params.scheme == Scheme::Split;
        self.compute_forces(split)?;
        let t3 = Instant::now();
        self.friction(self.params.dt);
        if !split {
            self.kick();
        }
        let t4 = Instant::now();
        let s = |a: Instant, b: Instant| (b - a).as_secs_f64();
        let tm = &mut self.timings;
        tm.drift += s(t0, t1);
        tm.rebuild += s(t1, t2);
        tm.forces += s(t2, t3);
        tm.friction += s(t3, t4);
        Ok(())
    }
}
