//! The engine: state, forces, neighbour lists, one integration step.

use grancool_core::{Model, ParamError, Particles, SimBox, validate_positive};

use crate::timestep::DtRule;
use std::time::Instant;

use rayon::prelude::*;
use thiserror::Error;

/// Particles per unit of parallel work in the global sums. Fixed, so that
/// results do not depend on the number of threads.
const SUM_CHUNK: usize = 2048;

/// Particles per unit of parallel work in the step: a power of two from
/// N alone (never from the thread count), so results stay bit-identical
/// for any number of threads. Large chunks keep the task overhead and the
/// cross-chunk contacts down; at least about six chunks keep both cores
/// busy. Single runs on 2 threads while tuning (M particle-steps/s):
/// N = 50000: 56, 64, 73, 51 for 2048, 4096, 8192, 16384; N = 400000: 27,
/// 30, 34, 38, 32 for 2048 to 32768 (later repeats at 400000 put 4096 to
/// 16384 within the machine's noise of each other).
fn chunk_for(n: usize) -> usize {
    let target = (n / 6).max(1);
    (1usize << target.ilog2()).clamp(2048, 16384)
}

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
    /// The adaptive step (None: every step is `dt`, the paper's protocol).
    pub dt_rule: Option<DtRule>,
}

impl MdParams {
    pub fn new(model: Model, dt: f64) -> Self {
        Self {
            model,
            dt,
            skin: 0.2,
            scheme: Scheme::Split,
            dt_rule: None,
        }
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        self.model.validate()?;
        validate_positive("dt", self.dt)?;
        validate_positive("skin", self.skin)?;
        match &self.dt_rule {
            Some(r) => r.validate(),
            None => Ok(()),
        }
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

/// A pair inside the shell at the current positions, held once, from its
/// lower index `i` (i < j in the engine's current particle order).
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
    /// Time in base steps: t = step · dt (a step of stride s adds s).
    pub step: u64,
    /// Integration steps actually taken (equal to `step` at a fixed step).
    pub n_steps: u64,
    /// The adaptive rule's current stride (1 at a fixed step).
    pub dt_level: u64,
    pub w_friction: f64,
    pub e0: f64,
    pub n_rebuilds: u64,
    /// Upper bound on any particle's displacement since the last list build
    /// (decides when the exact displacement check runs).
    pub disp_bound: f64,
}

/// Work done in the last step, for cost accounting.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepCost {
    pub rebuilt: bool,
    /// Length of the step in base steps.
    pub stride: u64,
    /// Contacts whose friction impulse was capped at the stick limit.
    pub stuck: usize,
    /// Pairs inside the shell.
    pub contacts: usize,
    /// Pairs held in the (half) Verlet list.
    pub list_pairs: usize,
    /// List pairs whose distance was computed (the rest were skipped by the
    /// build-distance bound).
    pub pairs_checked: usize,
}

/// Wall time spent in each part of the step since the engine was made.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// The first half-kick and the drift.
    pub drift: f64,
    /// The displacement check and the list builds.
    pub rebuild: f64,
    /// The force pass, with the second half-kick (Split scheme): the
    /// contact search and the per-particle gather.
    pub forces: f64,
    /// The gather part of `forces` alone.
    pub gather: f64,
    /// The friction sub-step (and the second half-kick in HalfStep).
    pub friction: f64,
}

/// The cell grid of the list build. Cells are numbered row by row, z
/// fastest: the sweep over particles then reads its neighbours as nine
/// sequential streams, which the hardware prefetches (a Morton order was
/// measured 10 % slower at N = 400000).
struct Grid {
    nc: usize,
    side: f64,
}

/// Per-chunk records of the last force pass. Chunk c holds the contacts
/// whose lower index lies in c; `foreign` indexes those whose upper index
/// lies in another chunk, and `sources[c]` says where the contacts reaching
/// into c from other chunks are, so each chunk can gather its particles'
/// sums itself, in a fixed order, without a scatter.
struct Records {
    chunk: usize,
    contacts: Vec<Vec<Contact>>,
    /// (chunk of j, index into `contacts[c]`), sorted.
    foreign: Vec<Vec<(u32, u32)>>,
    /// (source chunk, range of its `foreign`) for the contacts reaching in.
    sources: Vec<Vec<(u32, u32, u32)>>,
    /// Total normal force on each contacted particle of the chunk.
    force: Vec<Vec<(u32, [f64; 3])>>,
    /// Friction velocity change of j per contact (i gets the opposite).
    impulse: Vec<Vec<[f64; 3]>>,
}

impl Records {
    fn new(n: usize, chunk: usize) -> Self {
        let nchunks = n.div_ceil(chunk);
        fn v<T>(n: usize) -> Vec<Vec<T>> {
            (0..n).map(|_| Vec::new()).collect()
        }
        Self {
            chunk,
            contacts: v(nchunks),
            foreign: v(nchunks),
            sources: v(nchunks),
            force: v(nchunks),
            impulse: v(nchunks),
        }
    }

    fn bytes(&self) -> usize {
        fn cap<T>(v: &[Vec<T>]) -> usize {
            v.iter()
                .map(|x| x.capacity() * std::mem::size_of::<T>())
                .sum()
        }
        cap(&self.contacts)
            + cap(&self.foreign)
            + cap(&self.sources)
            + cap(&self.force)
            + cap(&self.impulse)
    }

    /// Rebuilds `sources` from `foreign` (cheap: one entry per pair of
    /// chunks that share contacts).
    fn link(&mut self) {
        for s in &mut self.sources {
            s.clear();
        }
        for (src, f) in self.foreign.iter().enumerate() {
            let mut a = 0;
            while a < f.len() {
                let jc = f[a].0;
                let b = a + f[a..].partition_point(|e| e.0 == jc);
                self.sources[jc as usize].push((src as u32, a as u32, b as u32));
                a = b;
            }
        }
    }

    /// Adds, for every contact touching chunk `c`, `−w` to particle i and
    /// `+w` to particle j in `acc` (the chunk's slice, starting at particle
    /// `lo`); with `count`, also counts each particle's contacts.
    /// The order of the terms is fixed by the records, not by the threads.
    fn gather<W: Fn(usize, usize) -> [f64; 3]>(
        &self,
        c: usize,
        acc: &mut [[f64; 3]],
        mut count: Option<&mut [u32]>,
        w: W,
    ) {
        let lo = c * self.chunk;
        let hi = lo + acc.len();
        for (k, ct) in self.contacts[c].iter().enumerate() {
            let wv = w(c, k);
            let a = ct.i as usize - lo;
            for q in 0..3 {
                acc[a][q] -= wv[q];
            }
            let jb = ct.j as usize;
            let inside = jb < hi;
            if inside {
                for q in 0..3 {
                    acc[jb - lo][q] += wv[q];
                }
            }
            if let Some(n) = count.as_deref_mut() {
                n[a] += 1;
                if inside {
                    n[jb - lo] += 1;
                }
            }
        }
        for &(src, a, b) in &self.sources[c] {
            let src = src as usize;
            for &(_, k) in &self.foreign[src][a as usize..b as usize] {
                let k = k as usize;
                let wv = w(src, k);
                let jb = self.contacts[src][k].j as usize - lo;
                for q in 0..3 {
                    acc[jb][q] += wv[q];
                }
                if let Some(n) = count.as_deref_mut() {
                    n[jb] += 1;
                }
            }
        }
    }
}

/// The MD engine.
pub struct Engine {
    simbox: SimBox,
    params: MdParams,
    p: Particles,
    xr: [Vec<f64>; 3],
    /// Shell contacts of each particle at the current positions.
    ncont: Vec<u32>,
    /// Half Verlet list (j > i), CSR, each particle's entries sorted by their
    /// squared distance at the build, `d0sq`.
    start: Vec<u32>,
    nbr: Vec<u32>,
    d0sq: Vec<f32>,
    /// Per chunk, the list pairs (i, j) that can touch under the current
    /// displacement bound, rounded up to a level (see `reach_level`).
    active: Vec<Vec<[u32; 2]>>,
    /// How many entries of each `active` buffer are in use.
    active_len: Vec<usize>,
    active_level: Option<u32>,
    rec: Records,
    /// Particles per chunk of the step's parallel passes ([`chunk_for`]).
    chunk: usize,
    /// Per-particle accumulator of the gathers; all zero between passes.
    scratch: Vec<[f64; 3]>,
    grid: Option<Grid>,
    step: u64,
    n_steps: u64,
    dt_level: u64,
    /// Length of the current step (dt · stride).
    cur_dt: f64,
    /// Largest squared speed seen by the last drift.
    v2max: f64,
    w_friction: f64,
    e0: f64,
    n_rebuilds: u64,
    disp_bound: f64,
    last: StepCost,
    timings: Timings,
}

/// Branch-free (selects, not jumps): the list and force loops call it three
/// times a pair.
#[inline(always)]
fn min_image(d: f64, l: f64, half: f64) -> f64 {
    let up = if d > half { l } else { 0.0 };
    let down = if d < -half { l } else { 0.0 };
    d - up + down
}

/// max that keeps a NaN once it has seen one.
#[inline]
fn max_nan(a: f64, b: f64) -> f64 {
    if b > a || b.is_nan() { b } else { a }
}

/// Sums per fixed chunk, then the partial sums in order: deterministic.
fn chunked_sum<F: Fn(usize) -> f64 + Sync>(n: usize, term: F) -> f64 {
    let parts: Vec<f64> = (0..n.div_ceil(SUM_CHUNK))
        .into_par_iter()
        .map(|c| {
            (c * SUM_CHUNK..((c + 1) * SUM_CHUNK).min(n))
                .map(&term)
                .sum::<f64>()
        })
        .collect();
    parts.iter().sum()
}

/// Splits three arrays into aligned chunks of `cl`, for parallel writes.
fn chunks3(a: &mut [Vec<f64>; 3], cl: usize) -> Vec<[&mut [f64]; 3]> {
    let [x, y, z] = a;
    x.chunks_mut(cl)
        .zip(y.chunks_mut(cl))
        .zip(z.chunks_mut(cl))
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
            n_steps: 0,
            dt_level: 1,
            w_friction: 0.0,
            e0: f64::NAN,
            n_rebuilds: 0,
            disp_bound: 0.0,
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
        let max_level = params.dt_rule.map_or(1, |r| r.max_stride);
        if state.dt_level == 0 || state.dt_level > max_level {
            return Err(MdError::Input(format!(
                "step level {} is outside 1..={max_level} for this time-step rule",
                state.dt_level
            )));
        }
        if state.disp_bound.is_nan() || state.disp_bound < 0.0 {
            return Err(MdError::Input(format!(
                "displacement bound must be >= 0, got {}",
                state.disp_bound
            )));
        }
        let l = simbox.l;
        let r_cut = params.model.r2 + params.skin;
        // Below this the nearest image of a pair within reach is not unique.
        if l < 2.0 * r_cut {
            return Err(MdError::Input(format!(
                "the box side {l:.4} is below 2 (r2 + skin) = {:.4}: the minimum-image \
                 convention breaks; use more particles or a lower density",
                2.0 * r_cut
            )));
        }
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
            d0sq: Vec::new(),
            active: (0..n.div_ceil(chunk_for(n))).map(|_| Vec::new()).collect(),
            active_len: vec![0; n.div_ceil(chunk_for(n))],
            active_level: None,
            rec: Records::new(n, chunk_for(n)),
            chunk: chunk_for(n),
            scratch: vec![[0.0; 3]; n],
            grid,
            step: state.step,
            n_steps: state.n_steps,
            dt_level: state.dt_level,
            cur_dt: params.dt,
            v2max: 0.0,
            w_friction: state.w_friction,
            e0: state.e0,
            n_rebuilds: state.n_rebuilds,
            disp_bound: state.disp_bound,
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
            n_steps: self.n_steps,
            dt_level: self.dt_level,
            w_friction: self.w_friction,
            e0: self.e0,
            n_rebuilds: self.n_rebuilds,
            disp_bound: self.disp_bound,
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
    /// Time in base steps (t = step · dt).
    pub fn step(&self) -> u64 {
        self.step
    }
    /// Integration steps taken.
    pub fn n_steps(&self) -> u64 {
        self.n_steps
    }
    /// The stride the adaptive rule asks for the next step (1 at a fixed
    /// step); the protocol shortens it to land on its output times.
    pub fn dt_level(&self) -> u64 {
        self.dt_level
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
        self.rec.contacts.iter().map(Vec::len).sum()
    }

    /// Every contact, once, in the order of its lower index.
    pub fn contacts(&self) -> impl Iterator<Item = &Contact> {
        self.rec.contacts.iter().flatten()
    }

    /// Normal forces at the current positions, indexed like the particles.
    pub fn forces(&self) -> [Vec<f64>; 3] {
        let n = self.p.len();
        let mut f = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        for (i, fi) in self.rec.force.iter().flatten() {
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
            + self.nbr.capacity()
            + self.d0sq.capacity();
        let scratch = self.scratch.capacity() * std::mem::size_of::<[f64; 3]>();
        let active: usize = self.active.iter().map(|a| 8 * a.capacity()).sum();
        (8 * f64s + 4 * u32s + scratch + active + self.rec.bytes()) as f64 / self.p.len() as f64
    }

    pub fn kinetic_energy(&self) -> f64 {
        let p = &self.p;
        0.5 * self.params.model.mass
            * chunked_sum(p.len(), |i| {
                p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i]
            })
    }

    /// Potential energy at the current positions (from the contacts, chunk
    /// by chunk in order).
    pub fn potential_energy(&self) -> f64 {
        let model = self.params.model;
        let parts: Vec<f64> = self
            .rec
            .contacts
            .par_iter()
            .map(|cs| cs.iter().map(|c| model.energy(c.r)).sum::<f64>())
            .collect();
        parts.iter().sum()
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
        let cl = self.chunk;
        let n = self.p.len();
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let p = &self.p;
        let parts: Vec<f64> = (0..n.div_ceil(cl))
            .into_par_iter()
            .map(|c| {
                let mut m = f64::INFINITY;
                for i in c * cl..((c + 1) * cl).min(n) {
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

    /// Largest displacement of any particle since the list build (NaN if
    /// some position is not finite).
    fn max_displacement(&self) -> f64 {
        let cl = self.chunk;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let (p, xr) = (&self.p, &self.xr);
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
            self.xr[k].copy_from_slice(src);
        }
        self.build_list();
        self.disp_bound = 0.0;
        self.n_rebuilds += 1;
    }

    /// Sorts the particles by the cell of their reference position and builds
    /// the half list (j > i) from the reference positions, each particle's
    /// entries by increasing distance. A state restored from a checkpoint is
    /// already in this order, so the sort is the identity. Invalidates the
    /// per-chunk records (their indices).
    fn build_list(&mut self) {
        let cl = self.chunk;
        let n = self.p.len();
        let r_cut = self.params.model.r2 + self.params.skin;
        let rc2 = r_cut * r_cut;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        self.clear_records();
        self.active_level = None;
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
        let Some(grid) = &self.grid else {
            // Tiny box: all pairs.
            self.start.clear();
            self.nbr.clear();
            self.d0sq.clear();
            self.start.push(0);
            let mut cand = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    let d2 = dist2(&self.xr, i, j);
                    if d2 < rc2 {
                        cand.push((d2, j as u32));
                    }
                }
                sort_push(&mut cand, &mut self.nbr, &mut self.d0sq);
                cand.clear();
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
            fn gather<T: Copy + Send + Sync>(v: &mut Vec<T>, perm: &[u32]) {
                *v = perm.par_iter().map(|&q| v[q as usize]).collect();
            }
            let p = &mut self.p;
            gather(&mut p.id, &perm);
            for a in [
                &mut p.x, &mut p.y, &mut p.z, &mut p.vx, &mut p.vy, &mut p.vz,
            ] {
                gather(a, &perm);
            }
            for a in self.xr.iter_mut() {
                gather(a, &perm);
            }
        }
        let cell_sorted: Vec<u32> = perm.iter().map(|&q| cell[q as usize]).collect();
        drop(cell);
        drop(perm);
        let xr = &self.xr;
        type Part = (Vec<u32>, Vec<u32>, Vec<f32>);
        let parts: Vec<Part> = (0..n.div_ceil(cl))
            .into_par_iter()
            .map(|ch| {
                let lo = ch * cl;
                let hi = ((ch + 1) * cl).min(n);
                let mut counts = Vec::with_capacity(hi - lo);
                let mut list = Vec::with_capacity(6 * (hi - lo));
                let mut d0 = Vec::with_capacity(6 * (hi - lo));
                // Room for every particle of the 27 cells, plus one slot.
                let max_cell = cstart.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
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
        self.start.clear();
        self.nbr.clear();
        self.d0sq.clear();
        self.start.push(0);
        let mut acc = 0u32;
        for (counts, list, d0) in parts {
            for c in counts {
                acc += c;
                self.start.push(acc);
            }
            self.nbr.extend_from_slice(&list);
            self.d0sq.extend_from_slice(&d0);
        }
    }

    fn clear_records(&mut self) {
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
    fn reach_level(&self) -> u32 {
        let k = (16.0 * self.disp_bound / self.params.skin).ceil();
        if k.is_nan() {
            8
        } else {
            k.clamp(0.0, 8.0) as u32
        }
    }

    /// Refilters the active pairs when the level has changed (at most 9
    /// times per list build). Filtering keeps the list order, so the contacts
    /// come out in the same order whatever the level.
    fn refresh_active(&mut self) {
        let cl = self.chunk;
        let level = self.reach_level();
        if self.active_level == Some(level) {
            return;
        }
        let model = self.params.model;
        let reach = model.r2 + self.params.skin * level as f64 / 8.0;
        // The margin covers rounding and the f32 distances.
        let thr2 = (reach * reach * (1.0 + 1e-5)) as f32;
        let (start, nbr, d0sq) = (&self.start, &self.nbr, &self.d0sq);
        let n = self.p.len();
        self.active
            .par_iter_mut()
            .zip(self.active_len.par_iter_mut())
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
        self.active_level = Some(level);
    }

    /// Finds the contacts at the current positions, then gathers each
    /// particle's contact count and total normal force; with `kick`, applies
    /// the half-kick at once.
    fn compute_forces(&mut self, kick: bool) -> Result<(), MdError> {
        let cl = self.chunk;
        let model = self.params.model;
        let r2sq = model.r2 * model.r2;
        let h = 0.5 * self.cur_dt / model.mass;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        self.refresh_active();
        let (x, y, z) = (&self.p.x, &self.p.y, &self.p.z);
        let n = x.len();
        let (active, active_len) = (&self.active, &self.active_len);
        let found: Vec<Result<usize, (u32, u32, f64)>> = self
            .rec
            .contacts
            .par_iter_mut()
            .zip(self.rec.foreign.par_iter_mut())
            .zip(active.par_iter())
            .enumerate()
            .map(|(ch, ((cs, fr), act))| {
                let hi = ((ch + 1) * cl).min(n);
                let act = &act[..active_len[ch]];
                cs.clear();
                // One flat loop over the chunk's pairs: no per-particle loop
                // exits to mispredict.
                for &[i, j] in act {
                    let (iu, ju) = (i as usize, j as usize);
                    let dx = min_image(x[ju] - x[iu], l, half);
                    let dy = min_image(y[ju] - y[iu], l, half);
                    let dz = min_image(z[ju] - z[iu], l, half);
                    let rsq = dx * dx + dy * dy + dz * dz;
                    if rsq < r2sq {
                        cs.push(Contact {
                            i,
                            j,
                            n: [dx, dy, dz],
                            r: rsq,
                            f: 0.0,
                        });
                    }
                }
                let checked = act.len();
                for c in cs.iter_mut() {
                    let r = c.r.sqrt();
                    if r.is_nan() || r < model.r1 {
                        return Err((c.i, c.j, r));
                    }
                    let inv = 1.0 / r;
                    for q in 0..3 {
                        c.n[q] *= inv;
                    }
                    c.r = r;
                    c.f = model.force(r);
                }
                fr.clear();
                fr.extend(
                    cs.iter()
                        .enumerate()
                        .filter(|(_, c)| c.j as usize >= hi)
                        .map(|(k, c)| ((c.j as usize / cl) as u32, k as u32)),
                );
                fr.sort_unstable();
                Ok(checked)
            })
            .collect();
        let mut checked = 0;
        for r in found {
            match r {
                Ok(c) => checked += c,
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
        let tq = Instant::now();
        self.rec.link();
        let Particles { vx, vy, vz, .. } = &mut self.p;
        let mut v = [std::mem::take(vx), std::mem::take(vy), std::mem::take(vz)];
        let mut force = std::mem::take(&mut self.rec.force);
        let rec = &self.rec;
        let lanes: Vec<_> = chunks3(&mut v, cl)
            .into_iter()
            .zip(self.ncont.chunks_mut(cl))
            .zip(self.scratch.chunks_mut(cl))
            .zip(force.iter_mut())
            .collect();
        lanes
            .into_par_iter()
            .enumerate()
            .for_each(|(ch, (((vc, nc), acc), fc))| {
                nc.fill(0);
                rec.gather(ch, acc, Some(nc), |c, k| {
                    let ct = &rec.contacts[c][k];
                    [ct.f * ct.n[0], ct.f * ct.n[1], ct.f * ct.n[2]]
                });
                // The contacted particles in index order, so that the kicks
                // stream through memory: a bit mask per 64 particles, then
                // its set bits (no branch per particle).
                let lo = ch * cl;
                fc.clear();
                for (w, n64) in nc.chunks(64).enumerate() {
                    let mut mask = n64
                        .iter()
                        .enumerate()
                        .fold(0u64, |m, (b, &c)| m | (((c != 0) as u64) << b));
                    while mask != 0 {
                        let k = w * 64 + mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        fc.push(((lo + k) as u32, std::mem::take(&mut acc[k])));
                    }
                }
                if kick {
                    for (i, fi) in fc.iter() {
                        let k = *i as usize - lo;
                        for q in 0..3 {
                            vc[q][k] += h * fi[q];
                        }
                    }
                }
            });
        self.rec.force = force;
        let [a, b, c] = v;
        (*vx, *vy, *vz) = (a, b, c);
        self.last.contacts = self.n_contacts();
        self.last.list_pairs = self.nbr.len();
        self.last.pairs_checked = checked;
        self.timings.gather += tq.elapsed().as_secs_f64();
        Ok(())
    }

    /// The first half-kick (forces of the last force pass) fused with the
    /// drift; returns the largest squared speed of the drift (NaN if any
    /// velocity is not finite).
    fn kick_drift(&mut self) -> f64 {
        let cl = self.chunk;
        let dt = self.cur_dt;
        let h = 0.5 * dt / self.params.model.mass;
        let simbox = self.simbox;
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
        let force = &self.rec.force;
        let lanes: Vec<_> = chunks3(&mut pos, cl)
            .into_iter()
            .zip(chunks3(&mut vel, cl))
            .collect();
        let parts: Vec<f64> = lanes
            .into_par_iter()
            .enumerate()
            .map(|(ch, (pc, vc))| {
                let lo = ch * cl;
                for (i, fi) in &force[ch] {
                    let k = *i as usize - lo;
                    for q in 0..3 {
                        vc[q][k] += h * fi[q];
                    }
                }
                let (mut m, mut sum) = (0.0f64, 0.0);
                for k in 0..pc[0].len() {
                    let mut v2 = 0.0;
                    for q in 0..3 {
                        let v = vc[q][k];
                        pc[q][k] = simbox.wrap(pc[q][k] + v * dt);
                        v2 += v * v;
                    }
                    m = if v2 > m { v2 } else { m };
                    sum += v2;
                }
                // The sum is NaN or infinite whenever some speed is.
                if sum.is_finite() { m } else { f64::NAN }
            })
            .collect();
        let [a, b, c] = pos;
        (*x, *y, *z) = (a, b, c);
        let [a, b, c] = vel;
        (*vx, *vy, *vz) = (a, b, c);
        parts.into_iter().fold(0.0, max_nan)
    }

    /// The second half-kick alone (HalfStep scheme).
    fn kick(&mut self) {
        let cl = self.chunk;
        let h = 0.5 * self.cur_dt / self.params.model.mass;
        let force = &self.rec.force;
        let mut vel = [
            std::mem::take(&mut self.p.vx),
            std::mem::take(&mut self.p.vy),
            std::mem::take(&mut self.p.vz),
        ];
        chunks3(&mut vel, cl)
            .into_par_iter()
            .enumerate()
            .for_each(|(ch, vc)| {
                for (i, fi) in &force[ch] {
                    let k = *i as usize - ch * cl;
                    for q in 0..3 {
                        vc[q][k] += h * fi[q];
                    }
                }
            });
        let [a, b, c] = vel;
        (self.p.vx, self.p.vy, self.p.vz) = (a, b, c);
    }

    /// The friction sub-step over time `h`; returns the kinetic energy removed.
    fn friction(&mut self, h: f64) -> f64 {
        let cl = self.chunk;
        let mu = self.params.model.mu;
        self.last.stuck = 0;
        if mu == 0.0 || self.rec.contacts.iter().all(Vec::is_empty) {
            return 0.0;
        }
        let m = self.params.model.mass;
        let (vx, vy, vz) = (&self.p.vx, &self.p.vy, &self.p.vz);
        let ncont = &self.ncont;
        // Impulses from the velocities before the sub-step (all pairs at once).
        let mut impulse = std::mem::take(&mut self.rec.impulse);
        let stuck: usize = impulse
            .par_iter_mut()
            .zip(self.rec.contacts.par_iter())
            .map(|(imp, cs)| {
                imp.clear();
                let mut stuck = 0;
                imp.extend(cs.iter().map(|c| {
                    let (i, j) = (c.i as usize, c.j as usize);
                    let vr = [vx[i] - vx[j], vy[i] - vy[j], vz[i] - vz[j]];
                    let s = (vr[0] * vr[0] + vr[1] * vr[1] + vr[2] * vr[2]).sqrt();
                    if s == 0.0 {
                        stuck += 1;
                        return [0.0; 3];
                    }
                    // Stick limit, shared among the contacts of both particles.
                    let cap = m * s / (ncont[i] + ncont[j]) as f64;
                    let slide = mu * c.f * h;
                    stuck += (slide >= cap) as usize;
                    let jm = slide.min(cap) / (m * s);
                    vr.map(|r| jm * r)
                }));
                stuck
            })
            .sum();
        self.last.stuck = stuck;
        self.rec.impulse = impulse;
        let rec = &self.rec;
        let mut vel = [
            std::mem::take(&mut self.p.vx),
            std::mem::take(&mut self.p.vy),
            std::mem::take(&mut self.p.vz),
        ];
        let lanes: Vec<_> = chunks3(&mut vel, cl)
            .into_iter()
            .zip(self.scratch.chunks_mut(cl))
            .collect();
        let de: Vec<f64> = lanes
            .into_par_iter()
            .enumerate()
            .map(|(ch, (vc, acc))| {
                rec.gather(ch, acc, None, |c, k| rec.impulse[c][k]);
                let lo = ch * cl;
                let mut de = 0.0;
                // The contacted particles: those with a force record.
                for &(i, _) in &rec.force[ch] {
                    let k = i as usize - lo;
                    let dv = std::mem::take(&mut acc[k]);
                    for q in 0..3 {
                        de += dv[q] * (2.0 * vc[q][k] + dv[q]);
                        vc[q][k] += dv[q];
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

    /// The largest normal-motion energy of a collision the next step can
    /// meet (crate `timestep`): each contact's V(r) plus the kinetic energy
    /// of its normal relative velocity (reduced mass m/2), and a head-on
    /// meeting of two particles at the fastest speed of the last drift.
    pub fn collision_energy(&self) -> f64 {
        let model = self.params.model;
        let (vx, vy, vz) = (&self.p.vx, &self.p.vy, &self.p.vz);
        let quarter_m = 0.25 * model.mass;
        let contacts = self
            .rec
            .contacts
            .par_iter()
            .map(|cs| {
                cs.iter().fold(0.0f64, |e, c| {
                    let (i, j) = (c.i as usize, c.j as usize);
                    let vn = (vx[j] - vx[i]) * c.n[0]
                        + (vy[j] - vy[i]) * c.n[1]
                        + (vz[j] - vz[i]) * c.n[2];
                    max_nan(e, model.energy(c.r) + quarter_m * vn * vn)
                })
            })
            .reduce(|| 0.0, max_nan);
        max_nan(contacts, model.mass * self.v2max)
    }

    /// One velocity-Verlet step of the base length dt, with the friction
    /// sub-step.
    pub fn step_once(&mut self) -> Result<(), MdError> {
        self.step_by(1)
    }

    /// One velocity-Verlet step of length `stride` · dt, with the friction
    /// sub-step; then, with a time-step rule, the rule's next stride
    /// ([`Engine::dt_level`]). Velocity Verlet is self-starting, so the step
    /// may change between any two steps.
    pub fn step_by(&mut self, stride: u64) -> Result<(), MdError> {
        let stride = stride.max(1);
        self.cur_dt = self.params.dt * stride as f64;
        self.last.stride = stride;
        let t0 = Instant::now();
        let v2max = self.kick_drift();
        self.v2max = v2max;
        let t1 = Instant::now();
        let half_skin = 0.5 * self.params.skin;
        self.last.rebuilt = false;
        // The bound grows by the fastest speed each step; the exact check
        // (which reads the reference positions) runs only when it passes
        // half the skin. NaN fails every comparison and lands in the check.
        self.disp_bound += v2max.sqrt() * self.cur_dt;
        if self.disp_bound.is_nan() || self.disp_bound > half_skin {
            let d = self.max_displacement();
            if !d.is_finite() {
                let p = &self.p;
                let i = (0..p.len()).find(|&i| {
                    ![p.x[i], p.y[i], p.z[i], p.vx[i], p.vy[i], p.vz[i]]
                        .iter()
                        .all(|v| v.is_finite())
                });
                return Err(MdError::NonFinite {
                    what: "position or velocity".into(),
                    id: i.map(|i| p.id[i]),
                    step: self.step + stride,
                });
            }
            if d > half_skin {
                self.rebuild();
                self.last.rebuilt = true;
            } else {
                self.disp_bound = d;
            }
        }
        let t2 = Instant::now();
        self.step += stride;
        self.n_steps += 1;
        let split = self.params.scheme == Scheme::Split;
        self.compute_forces(split)?;
        let t3 = Instant::now();
        self.friction(self.cur_dt);
        if !split {
            self.kick();
        }
        if let Some(rule) = self.params.dt_rule {
            let allowed =
                rule.allowed_stride(&self.params.model, self.params.dt, self.collision_energy());
            self.dt_level = rule.next_level(self.dt_level, allowed);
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
