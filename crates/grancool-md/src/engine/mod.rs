//! The engine: state, forces, neighbour lists, one integration step.
//!
//! - `params`: the parameters and the errors of a run;
//! - `records`: the contacts of the last force pass and the per-chunk
//!   gathers that sum them without a scatter;
//! - `list`: the cell grid, the half Verlet list, the pairs' wakes;
//! - `forces`: the contact search and the normal forces;
//! - `integrate`: the kicks, the drift, the friction sub-step, the step;
//! - `turn`: a binary contact's friction in the step where it turns;
//! - `event`: the event-aware engine for the dilute late stage;
//! - `moments`: its thermo rows' velocity sums, kept exactly as it runs.

mod calendar;
mod edmd;
mod event;
mod forces;
mod held;
mod integrate;
mod law;
mod list;
mod moments;
mod params;
mod records;
mod turn;

use std::borrow::Cow;

use grancool_core::{Particles, SimBox, min_image};

use rayon::prelude::*;

pub use edmd::{Edmd, EdmdCounts, EdmdEnergy, EdmdError, EdmdPair, EdmdState};
pub use held::{CollisionCounts, HeldRecord};
use list::{Grid, VerletList};
pub use params::{Collisions, DEFAULT_SKIN, EngineMode, MdError, MdParams, Scheme, StateError};
pub use records::Contact;
use records::Records;

/// Particles per unit of parallel work in the global sums. Fixed, so that
/// results do not depend on the number of threads.
const SUM_CHUNK: usize = 2048;

/// Particles per unit of parallel work in the step: a power of two from
/// N alone (never from the thread count), so results stay bit-identical
/// for any number of threads. Large chunks keep the task overhead and the
/// cross-chunk contacts down; at least about twelve chunks let two threads
/// share a pass evenly (a chunk left over costs a twelfth, not a sixth).
/// `grancool md` on 2 threads, μ = 0, T = 1, interleaved runs
/// (2026-12-16, night): N = 50000: 121-125 M particle-steps/s with 8192
/// (7 chunks) against 128-132 M with 4096 (13 chunks), 108-118 M with 2048;
/// on 1 thread 4096 and 8192 alike; N = 100000: 8192 and 16384 alike
/// (112-123 M); N = 400000 keeps 16384 (single runs there ranged from 77 to
/// 102 M for one setting).
fn chunk_for(n: usize) -> usize {
    let target = (n / 12).max(1);
    (1usize << target.ilog2()).clamp(2048, CHUNK_MAX)
}

thread_local! {
    /// The gathers' accumulator of the chunk a worker thread is on, all
    /// zero between uses (each gather zeroes what it touched). One a thread,
    /// not a slice of an N-long array: reused chunk after chunk it stays in
    /// the core's L2, where a chunk's slice of the long array had gone cold
    /// since the last step (at N = 400000 the scattered adds into it were
    /// 12 % of a hot step, perf).
    static ACC: std::cell::RefCell<Vec<[f64; 3]>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Runs `f` with this thread's accumulator, `len` entries, all zero; `f`
/// must leave them zero.
fn with_acc<R>(len: usize, f: impl FnOnce(&mut [[f64; 3]]) -> R) -> R {
    ACC.with_borrow_mut(|acc| {
        if acc.len() < len {
            acc.resize(len, [0.0; 3]);
        }
        let acc = &mut acc[..len];
        debug_assert!(acc.iter().all(|a| *a == [0.0; 3]));
        f(acc)
    })
}

/// The largest chunk [`chunk_for`] gives: per-chunk scratch of a pass (the
/// force gather's touched mask) fits a fixed buffer on the stack.
const CHUNK_MAX: usize = 16384;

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
    /// Integration steps taken by the event engine so far.
    pub event_steps: u64,
    /// Pairs that entered the shell (r < r2) so far: the collisions.
    pub collisions: u64,
    /// The free flights of the event engine (None: the stepped engine, and
    /// `particles` is all there is).
    pub flight: Option<Flight>,
}

/// The event engine's flights: each particle's position at its stamp step
/// (`particles` holds them all at the current step).
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    pub x0: [Vec<f64>; 3],
    pub stamp: Vec<u64>,
    /// The pairs in exact contacts: for their particles `x0` and `stamp`
    /// are the flights before the contact (module `held`).
    pub held: Vec<HeldRecord>,
}

/// The velocity statistics of a thermo row ([`Engine::velocity_moments`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityMoments {
    pub e_kin: f64,
    pub momentum: [f64; 3],
    /// ⟨v_k⁴⟩ / ⟨v_k²⟩² averaged over the components k.
    pub kurtosis: f64,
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

/// The MD engine.
pub struct Engine {
    simbox: SimBox,
    params: MdParams,
    p: Particles,
    /// The neighbour list and what decides when it is rebuilt.
    list: VerletList,
    /// Shell contacts of each particle at the current positions (counted
    /// only with friction: the stick limit is their one reader).
    ncont: Vec<u32>,
    rec: Records,
    /// Particles per chunk of the step's parallel passes ([`chunk_for`]).
    chunk: usize,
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
    last: StepCost,
    timings: Timings,
    /// The event engine's state while it drives the steps.
    event: Option<event::Event>,
    event_steps: u64,
    /// Pairs that entered the shell so far (the collisions).
    collisions: u64,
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

/// Splits three borrowed arrays into aligned chunks of `cl`.
fn chunks3_mut([x, y, z]: [&mut Vec<f64>; 3], cl: usize) -> Vec<[&mut [f64]; 3]> {
    x.chunks_mut(cl)
        .zip(y.chunks_mut(cl))
        .zip(z.chunks_mut(cl))
        .map(|((x, y), z)| [x, y, z])
        .collect()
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
            event_steps: 0,
            collisions: 0,
            flight: None,
        };
        let mut e = Self::from_state(state, simbox, params)?;
        // Auto starts stepped and chooses at each list build, from the
        // contacts it has measured (a state fresh from placement has none
        // but is hot).
        e.e0 = e.kinetic_energy() + e.potential_energy();
        Ok(e)
    }

    /// Restores an engine from [`Engine::state`]; continues bit-identically.
    pub fn from_state(
        state: EngineState,
        simbox: SimBox,
        params: MdParams,
    ) -> Result<Self, MdError> {
        params.validate()?;
        let n = state.particles.len();
        if n == 0 {
            return Err(StateError::NoParticles.into());
        }
        if n > u32::MAX as usize / 64 {
            return Err(StateError::TooMany { n }.into());
        }
        if state.x_ref.iter().any(|c| c.len() != n) {
            return Err(StateError::Length {
                what: "reference positions",
                n,
            }
            .into());
        }
        let max_level = params.dt_rule.map_or(1, |r| r.max_stride);
        if state.dt_level == 0 || state.dt_level > max_level {
            return Err(StateError::StepLevel {
                level: state.dt_level,
                max: max_level,
            }
            .into());
        }
        if let Some(f) = &state.flight {
            if f.stamp.len() != n || f.x0.iter().any(|c| c.len() != n) {
                return Err(StateError::Length {
                    what: "free flights",
                    n,
                }
                .into());
            }
            if f.stamp.iter().any(|&s| s > state.step) {
                return Err(StateError::StampAhead { step: state.step }.into());
            }
        }
        if state.disp_bound.is_nan() || state.disp_bound < 0.0 {
            return Err(StateError::DisplacementBound(state.disp_bound).into());
        }
        let l = simbox.l;
        let r_cut = params.model.r2 + params.skin;
        // Below this the nearest image of a pair within reach is not unique.
        if l < 2.0 * r_cut {
            return Err(StateError::BoxTooSmall {
                l,
                min: 2.0 * r_cut,
            }
            .into());
        }
        // Cells of side >= r_cut, at most about 2N of them, at least 3 a side.
        let nc_max = ((2 * n) as f64).cbrt().ceil().max(3.0) as usize;
        let nc = ((l / r_cut).floor() as usize).min(nc_max);
        let grid = (nc >= 3).then(|| Grid {
            nc,
            side: l / nc as f64,
        });
        let mut particles = state.particles;
        let flight = state
            .flight
            .filter(|_| params.engine != EngineMode::Stepped);
        if let Some(f) = &flight {
            particles.x.clone_from(&f.x0[0]);
            particles.y.clone_from(&f.x0[1]);
            particles.z.clone_from(&f.x0[2]);
        }
        let mut e = Self {
            simbox,
            params,
            p: particles,
            list: VerletList {
                xr: state.x_ref,
                pairs: Vec::new(),
                wake: Vec::new(),
                sweep: state.disp_bound,
                grid,
                disp_bound: state.disp_bound,
            },
            ncont: vec![0; n],
            rec: Records::new(n, chunk_for(n)),
            chunk: chunk_for(n),
            step: state.step,
            n_steps: state.n_steps,
            dt_level: state.dt_level,
            cur_dt: params.dt,
            v2max: 0.0,
            w_friction: state.w_friction,
            e0: state.e0,
            n_rebuilds: state.n_rebuilds,
            last: StepCost::default(),
            timings: Timings::default(),
            event: None,
            event_steps: state.event_steps,
            collisions: state.collisions,
        };
        e.build_list(false);
        match flight {
            Some(f) => e.enter_event(f.stamp, &f.held)?,
            None if params.engine == EngineMode::Event => {
                let n = e.p.len();
                e.enter_event(vec![state.step; n], &[])?;
            }
            None => e.compute_forces(false, None)?,
        }
        Ok(e)
    }

    /// The state to checkpoint.
    pub fn state(&self) -> EngineState {
        EngineState {
            particles: self.materialised(),
            flight: self.event.as_ref().map(|ev| {
                let mut f = Flight {
                    x0: [0, 1, 2].map(|k| ev.hot.iter().map(|h| h.x[k]).collect()),
                    stamp: ev.hot.iter().map(|h| h.stamp).collect(),
                    held: ev.held.iter().map(|h| h.rec).collect(),
                };
                for r in &f.held {
                    for (q, p) in [r.i as usize, r.j as usize].into_iter().enumerate() {
                        for k in 0..3 {
                            f.x0[k][p] = r.x[q][k];
                        }
                        f.stamp[p] = r.stamp[q];
                    }
                }
                f
            }),
            event_steps: self.event_steps,
            collisions: self.collisions,
            x_ref: self.list.xr.clone(),
            step: self.step,
            n_steps: self.n_steps,
            dt_level: self.dt_level,
            w_friction: self.w_friction,
            e0: self.e0,
            n_rebuilds: self.n_rebuilds,
            disp_bound: self.list.disp_bound,
        }
    }

    /// The particles at the current step (a copy with the flights written
    /// out while the event engine runs).
    pub fn particles(&self) -> Cow<'_, Particles> {
        if self.event.is_some() {
            Cow::Owned(self.materialised())
        } else {
            Cow::Borrowed(&self.p)
        }
    }

    /// Particles in the engine's order (velocities are always current;
    /// positions only in the stepped engine).
    pub fn n_particles(&self) -> usize {
        self.p.len()
    }

    /// Whether the event engine drives the steps now.
    pub fn in_event(&self) -> bool {
        self.event.is_some()
    }

    /// Integration steps the event engine took.
    pub fn event_steps(&self) -> u64 {
        self.event_steps
    }

    /// Pairs that entered the shell (r < r2) in the steps so far, each
    /// contact counted once when it begins: the collisions.
    pub fn collisions(&self) -> u64 {
        self.collisions
    }

    /// Queue entries the event engine popped since it was entered, and how
    /// many of them were stale (made before a velocity changed).
    pub fn event_queue_counts(&self) -> (u64, u64) {
        self.event.as_ref().map_or((0, 0), |e| (e.popped, e.stale))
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
    /// The kinetic energy friction has removed so far (a held pair's
    /// contact counted up to now, module `held`).
    pub fn w_friction(&self) -> f64 {
        let pending: f64 = self
            .held_in_contact()
            .iter()
            .map(|(h, st)| h.w_total() - st.w)
            .sum();
        self.w_friction - pending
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

    /// Chunks of the step's parallel passes: the most threads a pass can
    /// keep busy.
    pub fn n_chunks(&self) -> usize {
        self.p.len().div_ceil(self.chunk)
    }

    /// Pairs inside the shell at the current positions.
    pub fn n_contacts(&self) -> usize {
        if let Some(ev) = &self.event {
            return ev.contacts.len() + self.held_in_contact().len();
        }
        self.rec.contacts.iter().map(Vec::len).sum()
    }

    /// Contacts whose two particles lie in different chunks of the parallel
    /// passes (they reach their upper particle through the cross-chunk
    /// gather).
    pub fn n_cross_chunk_contacts(&self) -> usize {
        if self.event.is_some() {
            return 0;
        }
        self.rec.foreign.iter().map(Vec::len).sum()
    }

    /// Every contact, once, in the order of its lower index.
    pub fn contacts(&self) -> impl Iterator<Item = &Contact> {
        let (stepped, event): (&[Vec<Contact>], &[Contact]) = match &self.event {
            Some(ev) => (&[], &ev.contacts),
            None => (&self.rec.contacts, &[]),
        };
        stepped.iter().flatten().chain(event)
    }

    /// Normal forces at the current positions, indexed like the particles.
    pub fn forces(&self) -> [Vec<f64>; 3] {
        let n = self.p.len();
        let mut f = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        if self.event.is_some() {
            for c in self.contacts() {
                for (fk, nk) in f.iter_mut().zip(c.n) {
                    fk[c.i as usize] -= c.f * nk;
                    fk[c.j as usize] += c.f * nk;
                }
            }
            return f;
        }
        for (i, fi) in self.rec.force.iter().flatten() {
            for k in 0..3 {
                f[k][*i as usize] = fi[k];
            }
        }
        f
    }

    /// Bytes held per particle by the engine's arrays (capacity, not length),
    /// the event engine's included while it runs.
    pub fn bytes_per_particle(&self) -> f64 {
        let f64s = 3 * self.list.xr[0].capacity() + 6 * self.p.x.capacity();
        let u32s = self.p.id.capacity() + self.ncont.capacity();
        // The gathers' accumulators: one chunk per worker thread.
        let scratch = rayon::current_num_threads() * CHUNK_MAX * std::mem::size_of::<[f64; 3]>();
        let pairs: usize = self.list.pairs.iter().map(|a| 8 * a.capacity()).sum();
        let wake: usize = self.list.wake.iter().map(|a| 4 * a.capacity()).sum();
        let event = self.event.as_ref().map_or(0, event::Event::bytes);
        (8 * f64s + 4 * u32s + scratch + pairs + wake + self.rec.bytes() + event) as f64
            / self.p.len() as f64
    }

    /// Particle i's velocity: the event engine's flight for a particle it
    /// marks (in contact), else the packed arrays (see `Event`).
    #[inline]
    fn vel(&self, i: usize) -> [f64; 3] {
        if let Some(ev) = &self.event
            && (ev.v_moved[i >> 6] >> (i & 63)) & 1 != 0
        {
            return ev.hot[i].v;
        }
        [self.p.vx[i], self.p.vy[i], self.p.vz[i]]
    }

    pub fn kinetic_energy(&self) -> f64 {
        if let Some(m) = self.running_moments() {
            return m.e_kin;
        }
        let sum = chunked_sum(self.p.len(), |i| {
            let v = self.vel(i);
            v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        });
        0.5 * self.params.model.mass * (sum + self.held_moments()[0])
    }

    /// What the held pairs in contact add to the sums of
    /// [`Engine::velocity_moments`]: their velocities on their paths less
    /// the outgoing ones the flights hold.
    fn held_moments(&self) -> [f64; 10] {
        let mut s = [0.0; 10];
        let Some(ev) = &self.event else {
            return s;
        };
        for (h, st) in self.held_in_contact() {
            for (q, p) in [h.rec.i as usize, h.rec.j as usize].into_iter().enumerate() {
                for (v, sign) in [(st.v[q], 1.0), (ev.hot[p].v, -1.0)] {
                    s[0] += sign * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
                    for k in 0..3 {
                        s[1 + k] += sign * v[k];
                        s[4 + k] += sign * v[k] * v[k];
                        s[7 + k] += sign * v[k].powi(4);
                    }
                }
            }
        }
        s
    }

    /// Potential energy at the current positions (from the contacts, chunk
    /// by chunk in order).
    pub fn potential_energy(&self) -> f64 {
        let model = self.params.model;
        if let Some(ev) = &self.event {
            let held: f64 = self
                .held_in_contact()
                .iter()
                .map(|(_, st)| model.energy(st.r))
                .sum();
            return ev.contacts.iter().map(|c| model.energy(c.r)).sum::<f64>() + held;
        }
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
        self.velocity_moments().kurtosis
    }

    pub fn momentum(&self) -> [f64; 3] {
        self.velocity_moments().momentum
    }

    /// The kinetic energy, the momentum and the velocity kurtosis (a thermo
    /// row's worth): in the event engine from its running sums (crate docs,
    /// "Thermo rows late"), else in one pass over the velocities. Every sum
    /// of the pass runs over the fixed chunks of [`chunked_sum`] in their
    /// order, so `e_kin` equals [`Engine::kinetic_energy`] (the one sum,
    /// kept for callers that need only it) bit for bit.
    pub fn velocity_moments(&self) -> VelocityMoments {
        self.running_moments()
            .unwrap_or_else(|| self.velocity_moments_pass())
    }

    /// [`Engine::velocity_moments`] by a pass over every velocity, as md
    /// 0.5.1 took every thermo row (the stepped engine's way, and the
    /// event engine's where its running sums cannot hold a velocity; the
    /// benchmark's baseline).
    pub fn velocity_moments_pass(&self) -> VelocityMoments {
        let n = self.p.len();
        // Per chunk: Σ v², Σ v_k, Σ v_k², Σ v_k⁴ (k = x, y, z).
        let parts: Vec<[f64; 10]> = (0..n.div_ceil(SUM_CHUNK))
            .into_par_iter()
            .map(|c| {
                // -0.0 is the start of `Iterator::sum` for floats.
                let mut s = [-0.0f64; 10];
                for i in c * SUM_CHUNK..((c + 1) * SUM_CHUNK).min(n) {
                    let v = self.vel(i);
                    s[0] += v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                    for k in 0..3 {
                        s[1 + k] += v[k];
                        s[4 + k] += v[k] * v[k];
                        s[7 + k] += v[k].powi(4);
                    }
                }
                s
            })
            .collect();
        let held = self.held_moments();
        let total = |q: usize| parts.iter().map(|s| s[q]).sum::<f64>() + held[q];
        let m = self.params.model.mass;
        let mut kurtosis = 0.0;
        for k in 0..3 {
            let m2 = total(4 + k) / n as f64;
            let m4 = total(7 + k) / n as f64;
            kurtosis += m4 / (m2 * m2) / 3.0;
        }
        VelocityMoments {
            e_kin: 0.5 * m * total(0),
            momentum: [m * total(1), m * total(2), m * total(3)],
            kurtosis,
        }
    }

    /// [`Engine::velocity_moments`] from the event engine's running sums
    /// (None outside it, or where they are not representable): the packed
    /// arrays' sums, the marked particles' changes (a scan of one bit a
    /// particle) and the held pairs' paths, in fixed point but for the last.
    fn running_moments(&self) -> Option<VelocityMoments> {
        let ev = self.event.as_ref()?;
        let mut s = ev.sums?;
        for (w, &bits) in ev.v_moved.iter().enumerate() {
            let mut b = bits;
            while b != 0 {
                let i = w * 64 + b.trailing_zeros() as usize;
                b &= b - 1;
                let old = [self.p.vx[i], self.p.vy[i], self.p.vz[i]];
                if !s.replace(old, ev.hot[i].v) {
                    return None;
                }
            }
        }
        let f = s.to_f64();
        let held = self.held_moments();
        let n = self.p.len() as f64;
        let m = self.params.model.mass;
        let mut kurtosis = 0.0;
        let mut v2 = 0.0;
        for k in 0..3 {
            let m2 = f[3 + k] + held[4 + k];
            v2 += f[3 + k];
            kurtosis += (f[6 + k] + held[7 + k]) / n / (m2 / n * (m2 / n)) / 3.0;
        }
        Some(VelocityMoments {
            e_kin: 0.5 * m * (v2 + held[0]),
            momentum: [0, 1, 2].map(|k| m * (f[k] + held[1 + k])),
            kurtosis,
        })
    }

    /// The event engine's running velocity sums against a recount from
    /// the velocities (None outside the event engine): equal by
    /// construction (fixed point), so anything but `Some(true)` there is a
    /// bookkeeping fault; md checks it at every checkpoint.
    pub fn running_sums_agree(&self) -> Option<bool> {
        let ev = self.event.as_ref()?;
        Some(ev.sums == moments::MomentSums::of(&self.p))
    }

    /// Smallest distance among neighbour-list pairs (exact whenever it is
    /// below r2; infinite when the list is empty). Every pair closer than
    /// r2 is a contact of the last force pass, with its exact distance, so
    /// while there are contacts their smallest distance is the answer and
    /// the list is not read.
    pub fn min_pair_distance(&self) -> f64 {
        if let Some(ev) = &self.event {
            let held = self.held_in_contact();
            if !ev.contacts.is_empty() || !held.is_empty() {
                let m = held.iter().fold(f64::INFINITY, |m, (_, st)| m.min(st.r));
                return ev.contacts.iter().fold(m, |m, c| m.min(c.r));
            }
            let p = self.materialised();
            return self.min_list_distance(&p);
        }
        if self.n_contacts() > 0 {
            return self
                .rec
                .contacts
                .par_iter()
                .map(|cs| cs.iter().fold(f64::INFINITY, |m, c| m.min(c.r)))
                .reduce(|| f64::INFINITY, f64::min);
        }
        self.min_list_distance(&self.p)
    }

    /// [`Engine::min_pair_distance`] from the whole list.
    fn min_list_distance(&self, p: &Particles) -> f64 {
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let parts: Vec<f64> = self
            .list
            .pairs
            .par_iter()
            .map(|pc| {
                let mut m = f64::INFINITY;
                for &[i, j] in pc {
                    let (i, j) = (i as usize, j as usize);
                    let dx = min_image(p.x[j] - p.x[i], l, half);
                    let dy = min_image(p.y[j] - p.y[i], l, half);
                    let dz = min_image(p.z[j] - p.z[i], l, half);
                    m = m.min(dx * dx + dy * dy + dz * dz);
                }
                m
            })
            .collect();
        parts.into_iter().fold(f64::INFINITY, f64::min).sqrt()
    }
}
