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
            skin: 0.3,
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

/// A pair inside the shell at the current positions.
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
    pub kick: f64,
    pub drift: f64,
    pub rebuild: f64,
    pub forces: f64,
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
    f: [Vec<f64>; 3],
    xr: [Vec<f64>; 3],
    dv: [Vec<f64>; 3],
    ncont: Vec<u32>,
    touched: Vec<u32>,
    contacts: Vec<Contact>,
    start: Vec<u32>,
    nbr: Vec<u32>,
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

impl Engine {
    /// A fresh engine at step 0; E_0 is the energy of this state.
    pub fn new(particles: Particles, simbox: SimBox, params: MdParams) -> Result<Self, MdError> {
        let n = particles.len();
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
        e.n_rebuilds = 0;
        e.e0 = e.kinetic_energy() + e.potential_energy();
        debug_assert_eq!(e.p.len(), n);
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
            f: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            xr: state.x_ref,
            dv: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            ncont: vec![0; n],
            touched: Vec::new(),
            contacts: Vec::new(),
            start: Vec::new(),
            nbr: Vec::new(),
            grid,
            step: state.step,
            w_friction: state.w_friction,
            e0: state.e0,
            n_rebuilds: state.n_rebuilds,
            last: StepCost::default(),
            timings: Timings::default(),
        };
        e.build_list();
        e.compute_forces()?;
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
    pub fn contacts(&self) -> &[Contact] {
        &self.contacts
    }
    pub fn last_cost(&self) -> StepCost {
        self.last
    }
    pub fn timings(&self) -> Timings {
        self.timings
    }
    /// Normal forces at the current positions, indexed like the particles.
    pub fn forces(&self) -> &[Vec<f64>; 3] {
        &self.f
    }
    /// Sets the friction coefficient (the protocol switches it at t = 0).
    pub fn set_mu(&mut self, mu: f64) {
        self.params.model.mu = mu;
    }

    /// Bytes held per particle by the engine's arrays (capacity, not length).
    pub fn bytes_per_particle(&self) -> f64 {
        let f64s = 3 * (self.f[0].capacity() + self.xr[0].capacity() + self.dv[0].capacity())
            + self.p.x.capacity() * 6;
        let u32s = self.p.id.capacity()
            + self.ncont.capacity()
            + self.touched.capacity()
            + self.start.capacity()
            + self.nbr.capacity();
        let bytes = 8 * f64s + 4 * u32s + self.contacts.capacity() * std::mem::size_of::<Contact>();
        bytes as f64 / self.p.len() as f64
    }

    pub fn kinetic_energy(&self) -> f64 {
        let p = &self.p;
        0.5 * self.params.model.mass
            * chunked_sum(p.len(), |i| {
                p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i]
            })
    }

    /// Potential energy of the current contacts.
    pub fn potential_energy(&self) -> f64 {
        self.contacts
            .iter()
            .map(|c| self.params.model.energy(c.r))
            .sum()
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
    /// the half list from the reference positions. A state restored from a
    /// checkpoint is already in this order, so the sort is the identity.
    fn build_list(&mut self) {
        let n = self.p.len();
        let r_cut = self.params.model.r2 + self.params.skin;
        let rc2 = r_cut * r_cut;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let Some(grid) = &self.grid else {
            // Tiny box: all pairs.
            self.start.clear();
            self.nbr.clear();
            self.start.push(0);
            for i in 0..n {
                for j in i + 1..n {
                    let dx = min_image(self.xr[0][j] - self.xr[0][i], l, half);
                    let dy = min_image(self.xr[1][j] - self.xr[1][i], l, half);
                    let dz = min_image(self.xr[2][j] - self.xr[2][i], l, half);
                    if dx * dx + dy * dy + dz * dz < rc2 {
                        self.nbr.push(j as u32);
                    }
                }
                self.start.push(self.nbr.len() as u32);
            }
            return;
        };
        let (nc, side) = (grid.nc, grid.side);
        let coord = |x: f64| ((x / side) as usize).min(nc - 1);
        let cell: Vec<u32> = (0..n)
            .map(|i| {
                ((coord(self.xr[0][i]) * nc + coord(self.xr[1][i])) * nc + coord(self.xr[2][i]))
                    as u32
            })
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
            for a in self.xr.iter_mut().chain(self.f.iter_mut()) {
                *a = perm.iter().map(|&q| a[q as usize]).collect();
            }
        }
        let cell_sorted: Vec<u32> = perm.iter().map(|&q| cell[q as usize]).collect();
        drop(cell);
        // The 13 forward neighbour cells: each pair of cells is visited once.
        let mut fwd = Vec::with_capacity(13);
        for dx in -1i64..=1 {
            for dy in -1i64..=1 {
                for dz in -1i64..=1 {
                    if (dx, dy, dz) > (0, 0, 0) {
                        fwd.push([dx, dy, dz]);
                    }
                }
            }
        }
        let xr = &self.xr;
        let parts: Vec<(Vec<u32>, Vec<u32>)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ch| {
                let lo = ch * CHUNK;
                let hi = ((ch + 1) * CHUNK).min(n);
                let mut counts = Vec::with_capacity(hi - lo);
                let mut list = Vec::with_capacity(8 * (hi - lo));
                for i in lo..hi {
                    let before = list.len();
                    let (xi, yi, zi) = (xr[0][i], xr[1][i], xr[2][i]);
                    let c = cell_sorted[i] as usize;
                    let (cx, cy, cz) = (c / (nc * nc), (c / nc) % nc, c % nc);
                    let visit = |cell: usize, from: usize, list: &mut Vec<u32>| {
                        let end = cstart[cell + 1] as usize;
                        for j in from..end {
                            let dx = min_image(xr[0][j] - xi, l, half);
                            let dy = min_image(xr[1][j] - yi, l, half);
                            let dz = min_image(xr[2][j] - zi, l, half);
                            if dx * dx + dy * dy + dz * dz < rc2 {
                                list.push(j as u32);
                            }
                        }
                    };
                    visit(c, i + 1, &mut list);
                    for d in &fwd {
                        let q = |a: usize, d: i64| ((a as i64 + d + nc as i64) as usize) % nc;
                        let nb = (q(cx, d[0]) * nc + q(cy, d[1])) * nc + q(cz, d[2]);
                        visit(nb, cstart[nb] as usize, &mut list);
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

    /// Finds the contacts at the current positions and scatters their normal
    /// forces; resets the forces and contact counts of the previous ones.
    fn compute_forces(&mut self) -> Result<(), MdError> {
        for &i in &self.touched {
            let i = i as usize;
            self.f[0][i] = 0.0;
            self.f[1][i] = 0.0;
            self.f[2][i] = 0.0;
            self.ncont[i] = 0;
        }
        self.touched.clear();
        let n = self.p.len();
        let model = self.params.model;
        let r2sq = model.r2 * model.r2;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let (x, y, z) = (&self.p.x, &self.p.y, &self.p.z);
        let (start, nbr) = (&self.start, &self.nbr);
        let parts: Vec<Vec<Contact>> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ch| {
                let mut out = Vec::new();
                for i in ch * CHUNK..((ch + 1) * CHUNK).min(n) {
                    let (xi, yi, zi) = (x[i], y[i], z[i]);
                    for &j in &nbr[start[i] as usize..start[i + 1] as usize] {
                        let ju = j as usize;
                        let dx = min_image(x[ju] - xi, l, half);
                        let dy = min_image(y[ju] - yi, l, half);
                        let dz = min_image(z[ju] - zi, l, half);
                        let rsq = dx * dx + dy * dy + dz * dz;
                        if rsq < r2sq {
                            let r = rsq.sqrt();
                            let inv = 1.0 / r;
                            out.push(Contact {
                                i: i as u32,
                                j,
                                n: [dx * inv, dy * inv, dz * inv],
                                r,
                                f: model.force(r),
                            });
                        }
                    }
                }
                out
            })
            .collect();
        self.contacts.clear();
        for part in parts {
            self.contacts.extend_from_slice(&part);
        }
        if let Some(c) = self.contacts.iter().find(|c| !(c.r >= model.r1)) {
            return Err(MdError::Overlap {
                id_i: self.p.id[c.i as usize],
                id_j: self.p.id[c.j as usize],
                r: c.r,
                r1: model.r1,
                step: self.step,
            });
        }
        for c in &self.contacts {
            let (i, j) = (c.i as usize, c.j as usize);
            for k in 0..3 {
                let fk = c.f * c.n[k];
                self.f[k][j] += fk;
                self.f[k][i] -= fk;
            }
            for q in [c.i, c.j] {
                if self.ncont[q as usize] == 0 {
                    self.touched.push(q);
                }
                self.ncont[q as usize] += 1;
            }
        }
        self.last.contacts = self.contacts.len();
        self.last.list_pairs = self.nbr.len();
        Ok(())
    }

    fn half_kick(&mut self) {
        let h = 0.5 * self.params.dt / self.params.model.mass;
        for &i in &self.touched {
            let i = i as usize;
            self.p.vx[i] += h * self.f[0][i];
            self.p.vy[i] += h * self.f[1][i];
            self.p.vz[i] += h * self.f[2][i];
        }
    }

    /// Drifts every particle; returns the largest squared displacement since
    /// the last list build.
    fn drift(&mut self) -> f64 {
        let dt = self.params.dt;
        let simbox = self.simbox;
        let (l, half) = (simbox.l, 0.5 * simbox.l);
        let p = &mut self.p;
        let xr = &self.xr;
        let parts: Vec<f64> =
            p.x.par_chunks_mut(CHUNK)
                .zip(p.y.par_chunks_mut(CHUNK))
                .zip(p.z.par_chunks_mut(CHUNK))
                .enumerate()
                .map(|(ch, ((x, y), z))| {
                    let o = ch * CHUNK;
                    let mut m: f64 = 0.0;
                    for k in 0..x.len() {
                        let i = o + k;
                        x[k] = simbox.wrap(x[k] + p.vx[i] * dt);
                        y[k] = simbox.wrap(y[k] + p.vy[i] * dt);
                        z[k] = simbox.wrap(z[k] + p.vz[i] * dt);
                        let dx = min_image(x[k] - xr[0][i], l, half);
                        let dy = min_image(y[k] - xr[1][i], l, half);
                        let dz = min_image(z[k] - xr[2][i], l, half);
                        m = m.max(dx * dx + dy * dy + dz * dz);
                    }
                    m
                })
                .collect();
        parts.into_iter().fold(0.0, f64::max)
    }

    /// The friction sub-step over time `h`; returns the kinetic energy removed.
    fn friction(&mut self, h: f64) -> f64 {
        let mu = self.params.model.mu;
        if mu == 0.0 || self.contacts.is_empty() {
            return 0.0;
        }
        let m = self.params.model.mass;
        let p = &self.p;
        for c in &self.contacts {
            let (i, j) = (c.i as usize, c.j as usize);
            let vr = [p.vx[i] - p.vx[j], p.vy[i] - p.vy[j], p.vz[i] - p.vz[j]];
            let s = (vr[0] * vr[0] + vr[1] * vr[1] + vr[2] * vr[2]).sqrt();
            if s == 0.0 {
                continue;
            }
            // Stick limit, shared among the contacts of both particles.
            let cap = m * s / (self.ncont[i] + self.ncont[j]) as f64;
            let jm = (mu * c.f * h).min(cap) / (m * s);
            for k in 0..3 {
                self.dv[k][j] += jm * vr[k];
                self.dv[k][i] -= jm * vr[k];
            }
        }
        let mut de = 0.0;
        for &i in &self.touched {
            let i = i as usize;
            let v = [&mut self.p.vx[i], &mut self.p.vy[i], &mut self.p.vz[i]];
            for (k, vk) in v.into_iter().enumerate() {
                let d = self.dv[k][i];
                de += d * (2.0 * *vk + d);
                *vk += d;
                self.dv[k][i] = 0.0;
            }
        }
        let removed = -0.5 * m * de;
        self.w_friction += removed;
        removed
    }

    /// One velocity-Verlet step with the friction sub-step.
    pub fn step_once(&mut self) -> Result<(), MdError> {
        let t0 = Instant::now();
        self.half_kick();
        let t1 = Instant::now();
        let max_d2 = self.drift();
        let t2 = Instant::now();
        let half_skin = 0.5 * self.params.skin;
        self.last.rebuilt = false;
        if !(max_d2 <= half_skin * half_skin) {
            if !max_d2.is_finite() {
                let i = (0..self.p.len())
                    .find(|&i| !self.p.x[i].is_finite() || !self.p.vx[i].is_finite());
                return Err(MdError::NonFinite {
                    what: "position".into(),
                    id: i.map(|i| self.p.id[i]),
                    step: self.step + 1,
                });
            }
            // Forces were already used by the first half-kick: drop them
            // before the arrays are re-sorted.
            for &i in &self.touched {
                let i = i as usize;
                for k in 0..3 {
                    self.f[k][i] = 0.0;
                }
                self.ncont[i] = 0;
            }
            self.touched.clear();
            self.rebuild();
            self.last.rebuilt = true;
        }
        let t3 = Instant::now();
        self.step += 1;
        self.compute_forces()?;
        let t4 = Instant::now();
        let (t5, t6);
        match self.params.scheme {
            Scheme::Split => {
                self.half_kick();
                t5 = Instant::now();
                self.friction(self.params.dt);
                t6 = Instant::now();
            }
            Scheme::HalfStep => {
                t5 = Instant::now();
                self.friction(self.params.dt);
                t6 = Instant::now();
                self.half_kick();
            }
        }
        let s = |a: Instant, b: Instant| (b - a).as_secs_f64();
        let tm = &mut self.timings;
        tm.kick += s(t0, t1) + s(t4, t5) + s(t6, Instant::now());
        tm.drift += s(t1, t2);
        tm.rebuild += s(t2, t3);
        tm.forces += s(t3, t4);
        tm.friction += s(t5, t6);
        Ok(())
    }
}
