//! The event-driven engine without a global step (issue "Each collision
//! one exact event"): every particle flies freely between events, and the
//! events come at their own times from one queue.
//!
//! - **Free flights.** A free particle is kept as (x, v, tp): x is exact at
//!   its own time tp, so a flight costs nothing until something needs it.
//!   Its events are the first touch (|d| = r2 going in) with each free
//!   particle of the 27 cells around it and the crossing of its cell's
//!   faces (cells of side ≥ r2 + a margin, so two particles within r2 are
//!   always in neighbouring cells); a crossing predicts against the layer
//!   of nine cells it newly borders. Predictions read only the two
//!   particles' stored flights, so the queue is a pure function of the
//!   state: a rebuilt queue holds the same events.
//! - **A contact is one event.** When two free particles touch, their
//!   relative motion through the shell is solved whole by
//!   [`crate::exact::contact_path`] (physics §1 with its friction, to about
//!   1e-10): both particles are then a *pair* until the contact's end,
//!   their centre of mass flying freely, and free again after it with the
//!   outgoing velocities. Momentum is exact; the friction work is the
//!   solve's.
//! - **Everything else falls back, counted.** While a pair is in contact
//!   its particles stay within r2 / 2 of its centre of mass, so no third
//!   particle can reach them outside the ball of radius 1.5 r2 around it
//!   (two pairs: 2 r2 between their centres). A free particle predicted to
//!   enter that ball before the contact's end, or a second pair within 2 r2,
//!   *interrupts* the pair: it is put on its solved path at that time and
//!   becomes a *cluster*. Clusters are stepped by the paper's scheme
//!   (velocity Verlet, the friction sub-step of [`super::law`]) on a global
//!   grid of step `h`, the ticks; at each tick their members take in the
//!   free particles that came within r2, merge with clusters they touch, and
//!   release the members left without contact. A tick comes only while a
//!   cluster exists.
//!
//! The state at a tick time is returned by [`Edmd::particles`]: free
//! flights advanced to it, pairs on their solved paths.
//!
//! The queue is a calendar (module `calendar`: buckets of one tick, the
//! far future in a heap), the particles' flights one record each, the
//! cells fixed slots. Together they measured no faster than the plain
//! forms (a binary heap, arrays per field, a Vec per cell): against the
//! event engine the same 0.93-1.05 at N = 50000 and 0.61-0.69 at 400000
//! (docs/benchmarks.md). They stay as the layout for the next levers.

use std::cmp::Ordering;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use grancool_core::{Model, Particles, SimBox};

use super::calendar::{Calendar, Timed};
use super::law::contact_friction;
use crate::exact::{self, Path};

/// Cells are at least r2 plus this: a particle registered one cell off by
/// the rounding of a face crossing is still in its neighbours' cells.
const CELL_MARGIN: f64 = 0.05;
/// Added to the pair's ball when a cluster's members are checked at a tick
/// (they move between ticks; a pair absorbed early costs only its exactness).
const TICK_MARGIN: f64 = 0.01;
/// The event calendar: buckets of the tick step, 2^16 of them (33 time
/// units at the paper's dt) before the far heap (2^18 measured the same at
/// N = 400000: 6.55-8.21 s against 6.74-7.66 s for 4 time units).
const CALENDAR_LOG2: u32 = 16;
/// Largest flight of a pair's centre of mass during its contact: beyond it
/// the contact is stepped (the pair's registration covers only this).
const DRIFT_MAX: f64 = 0.5;

/// What a particle is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Free,
    Pair(u32),
    Cluster(u32),
}

/// A cell number's hash: one multiplication (the default SipHash cost a
/// tenth of a late run at N = 400000 in the pairs' registrations).
#[derive(Default)]
struct CellHash(u64);

impl Hasher for CellHash {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u32(&mut self, i: u32) {
        self.0 = (u64::from(i) ^ self.0).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// The cells' particles in fixed slots (`cap` a cell) with a count each:
/// a scan of the 27 cells around a particle reads 9 runs of 3 neighbouring
/// cells, where a Vec a cell cost a header and a heap block apiece. `cap`
/// holds every cell: centres at least r1 = 1 apart in a cube of side s fill
/// at most 0.7405 (s + 1)³ / (π / 6) of it (Kepler's bound), 16 for
/// s ≤ 1.25 and 22 for s ≤ 1.55 (a grid of at least 3 cells of side ≥ 1.15).
struct Cells {
    cap: usize,
    count: Vec<u8>,
    slot: Vec<u32>,
}

impl Cells {
    fn new(ncell: usize, side: f64) -> Self {
        let cap = if side <= 1.25 { 16 } else { 32 };
        Self {
            cap,
            count: vec![0; ncell],
            slot: vec![u32::MAX; ncell * cap],
        }
    }

    #[inline]
    fn get(&self, c: usize) -> &[u32] {
        let at = c * self.cap;
        &self.slot[at..at + self.count[c] as usize]
    }

    /// Adds particle i to cell c (a full cell would mean two cores
    /// overlapping, which the engine refuses before: the particle is then
    /// dropped from the scans, and `full` says so).
    #[inline]
    fn insert(&mut self, c: usize, i: u32) -> bool {
        let k = self.count[c] as usize;
        if k == self.cap {
            return false;
        }
        self.slot[c * self.cap + k] = i;
        self.count[c] += 1;
        true
    }

    #[inline]
    fn remove(&mut self, c: usize, i: u32) {
        let at = c * self.cap;
        let k = self.count[c] as usize;
        if let Some(q) = self.slot[at..at + k].iter().position(|&x| x == i) {
            self.slot[at + q] = self.slot[at + k - 1];
            self.count[c] -= 1;
        }
    }
}

/// A particle: its flight x + v (t − tp), exact at its own time tp; the
/// epoch that tells a prediction made before the flight changed; what it
/// is doing; its cell's unwrapped coordinates (a free particle's exact
/// cell, the others' registration).
#[derive(Clone, Copy, Debug)]
struct Fl {
    x: [f64; 3],
    v: [f64; 3],
    tp: f64,
    epoch: u32,
    role: Role,
    ci: [i32; 3],
}

/// Why the engine stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EdmdError {
    #[error("the box side {l} holds fewer than 3 cells of side {side} (r2 + {CELL_MARGIN})")]
    BoxTooSmall { l: f64, side: f64 },
    #[error(
        "particles {id_i} and {id_j} are {r:.6} apart, inside the hard core r1 = {r1}, at t = {t}"
    )]
    Overlap {
        id_i: u32,
        id_j: u32,
        r: f64,
        r1: f64,
        t: f64,
    },
    #[error(
        "particle {id} finds its cell full: more particles in a cell than hard cores can \
         hold, a core overlap"
    )]
    CellFull { id: u32 },
    #[error("the state does not hold together: {what}")]
    BadState { what: &'static str },
    #[error("the tick step h = {h} must be positive and finite")]
    BadStep { h: f64 },
}

/// A contact solved whole.
#[derive(Debug, Clone)]
struct PairContact {
    i: u32,
    j: u32,
    serial: u32,
    t0: f64,
    t_end: f64,
    /// The centre of mass at t0 (i's image) and its velocity.
    cm0: [f64; 3],
    v_cm: [f64; 3],
    /// How far each particle strays from its *anchor* (its position at t0,
    /// carried with v_cm) during the contact: a bound from the deepest
    /// reach the energy allows and the angle the pair turns (`reach`).
    delta: f64,
    /// x_j − x_i and v_j − v_i at t0.
    d0: [f64; 3],
    u0: [f64; 3],
    path: Path,
    /// The outgoing relative state and the contact's friction work.
    d_end: [f64; 3],
    u_end: [f64; 3],
    w_end: f64,
}

impl PairContact {
    /// The particles' anchors at time t: their positions at t0 carried
    /// with the centre of mass (i's image first).
    fn anchors(&self, t: f64) -> [[f64; 3]; 2] {
        let c = axpy(self.cm0, t - self.t0, self.v_cm);
        [axpy(c, -0.5, self.d0), axpy(c, 0.5, self.d0)]
    }
}

/// A pair's contact as it began: what [`solved`] needs to solve it again
/// (bit for bit: the solve is deterministic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdmdPair {
    pub i: u32,
    pub j: u32,
    pub serial: u32,
    pub t0: f64,
    /// The centre of mass at t0 (i's image) and its velocity.
    pub cm0: [f64; 3],
    pub v_cm: [f64; 3],
    /// x_j − x_i and v_j − v_i at t0.
    pub d0: [f64; 3],
    pub u0: [f64; 3],
}

/// A contact as it began, solved whole; None where the solve refuses it or
/// its centre flies further than the registration covers.
fn solved(model: &Model, rec: &EdmdPair) -> Option<PairContact> {
    let r0 = dot(rec.d0, rec.d0).sqrt();
    let dn = rec.d0.map(|c| c * (model.r2 / r0));
    let (out, path) = exact::contact_path(model, dn, rec.u0)
        .ok()
        .filter(|(out, _)| out.t * dot(rec.v_cm, rec.v_cm).sqrt() <= DRIFT_MAX)?;
    Some(PairContact {
        i: rec.i,
        j: rec.j,
        serial: rec.serial,
        t0: rec.t0,
        t_end: rec.t0 + out.t,
        cm0: rec.cm0,
        v_cm: rec.v_cm,
        delta: reach(model, rec.u0, rec.d0, out.d),
        d0: rec.d0,
        u0: rec.u0,
        path,
        d_end: out.d,
        u_end: out.u,
        w_end: out.w_friction,
    })
}

/// A bound on |d(t) − d0| / 2 over a contact, the distance each particle
/// strays from its anchor: |d − d0|² = (r2 − r)² + 4 r r2 sin²(θ/2) with θ
/// the angle d has turned, which grows monotonically (friction slows the
/// sideways motion but never reverses it) to its value at the end, and
/// r ≥ r_min, where the shell's energy V(r_min) equals the relative
/// kinetic energy at entry (friction only takes energy away): V(r) = E
/// gives (r2 − r) / (r − r1) = √(E / V0).
fn reach(m: &Model, u0: [f64; 3], d0: [f64; 3], d_end: [f64; 3]) -> f64 {
    let e = 0.25 * m.mass * dot(u0, u0);
    let q = (e / m.v0_shell).sqrt();
    let depth = q * (m.r2 - m.r1) / (1.0 + q);
    let c = dot(d0, d_end) / (dot(d0, d0) * dot(d_end, d_end)).sqrt();
    let sin2 = (0.5 * (1.0 - c.clamp(-1.0, 1.0))).max(0.0);
    let turned = 4.0 * m.r2 * m.r2 * sin2;
    // A relative 1e-6 and 1e-9 for the rounding of the solve's end state.
    0.5 * (depth * depth + turned).sqrt() * (1.0 + 1e-6) + 1e-9
}

#[derive(Debug, Clone)]
struct Cluster {
    /// Members by index (sorted).
    members: Vec<u32>,
    /// The time the members' (x, v) hold.
    t: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// The clusters' step to the grid time.
    Tick,
    End {
        p: u32,
        serial: u32,
    },
    InterruptPair {
        p: u32,
        gp: u32,
        q: u32,
        gq: u32,
    },
    Interrupt {
        p: u32,
        serial: u32,
        k: u32,
        ek: u32,
    },
    Touch {
        i: u32,
        j: u32,
        ei: u32,
        ej: u32,
    },
    Cross {
        i: u32,
        ei: u32,
        axis: u8,
        up: bool,
    },
}

impl Kind {
    /// A total order of simultaneous events from their content alone.
    fn key(&self) -> (u8, u32, u32, u32, u32) {
        match *self {
            Kind::Tick => (0, 0, 0, 0, 0),
            Kind::End { p, serial } => (1, p, serial, 0, 0),
            Kind::InterruptPair { p, gp, q, gq } => (2, p, gp, q, gq),
            Kind::Interrupt { p, serial, k, ek } => (3, p, serial, k, ek),
            Kind::Touch { i, j, ei, ej } => (4, i, j, ei, ej),
            Kind::Cross { i, ei, axis, up } => (5, i, ei, u32::from(axis), u32::from(up)),
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct Ev {
    t: f64,
    kind: Kind,
}

impl Timed for Ev {
    fn time(&self) -> f64 {
        self.t
    }
}

impl PartialEq for Ev {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Ev {}
impl PartialOrd for Ev {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Ev {
    /// Reversed: the heap's top is the earliest event.
    fn cmp(&self, o: &Self) -> Ordering {
        o.t.total_cmp(&self.t)
            .then_with(|| o.kind.key().cmp(&self.kind.key()))
    }
}

/// A contact inside a cluster: the members' places in its list, the unit
/// normal from the first to the second, the normal force.
type MemberContact = (usize, usize, [f64; 3], f64);

/// Counts of what the engine did (cumulative).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EdmdCounts {
    /// Contacts begun between two free particles: the collisions.
    pub touches: u64,
    /// Of those, solved whole and ended as one event.
    pub exact: u64,
    /// Pairs interrupted into a cluster (a third body within reach).
    pub interrupted: u64,
    /// Contacts the solve refused or whose drift was too long: stepped.
    pub refused: u64,
    /// Free particles taken into a cluster at a tick (contacts begun there).
    pub joined: u64,
    /// Cell-face crossings.
    pub crossings: u64,
    /// Events processed (stale ones included) and ticks.
    pub events: u64,
    pub stale: u64,
    pub ticks: u64,
}

/// Everything a continuation needs, bit for bit ([`Edmd::state`],
/// [`Edmd::from_state`]): the flights and what each particle is doing, the
/// pairs as they began (solved again on restore) and the clusters, in
/// their slots; the queue is not kept: it is a pure function of these
/// (module docs) and is predicted again.
#[derive(Debug, Clone, PartialEq)]
pub struct EdmdState {
    pub model: Model,
    pub simbox: SimBox,
    pub h: f64,
    pub n_now: u64,
    pub ids: Vec<u32>,
    /// Per particle: x, v and tp.
    pub x: Vec<[f64; 3]>,
    pub v: Vec<[f64; 3]>,
    pub tp: Vec<f64>,
    pub epoch: Vec<u32>,
    /// Per particle: 0 free, 1 in pair slot `id`, 2 in cluster slot `id`.
    pub role: Vec<(u8, u32)>,
    pub ci: Vec<[i32; 3]>,
    pub pairs: Vec<Option<EdmdPair>>,
    pub free_pairs: Vec<u32>,
    /// Per slot: the members and their time.
    pub clusters: Vec<Option<(Vec<u32>, f64)>>,
    pub free_clusters: Vec<u32>,
    pub next_serial: u32,
    pub tick_at: Option<u64>,
    pub w_friction: f64,
    pub counts: EdmdCounts,
}

/// The energies of the current state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdmdEnergy {
    pub e_kin: f64,
    pub e_pot: f64,
    pub w_friction: f64,
}

/// The event-driven engine (module docs).
pub struct Edmd {
    model: Model,
    l: f64,
    half: f64,
    nc: i32,
    side: f64,
    /// Tick step and the grid index of the current time.
    h: f64,
    n_now: u64,
    t: f64,
    ids: Vec<u32>,
    /// Each particle's flight and state, in one record: a prediction reads
    /// its partners' at random.
    f: Vec<Fl>,
    /// Each cell's particles.
    cells: Cells,
    /// Per cell, the pairs whose ball (radius 1.5 r2 + TICK_MARGIN around
    /// the centre's path) reaches into it.
    near_pairs: HashMap<u32, Vec<u32>, BuildHasherDefault<CellHash>>,
    pairs: Vec<Option<PairContact>>,
    free_pairs: Vec<u32>,
    clusters: Vec<Option<Cluster>>,
    free_clusters: Vec<u32>,
    next_gen: u32,
    tick_at: Option<u64>,
    /// A particle that found its cell full (see [`Cells`]).
    cell_full: Option<u32>,
    queue: Calendar<Ev>,
    w_friction: f64,
    counts: EdmdCounts,
}

#[inline]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
fn axpy(x: [f64; 3], s: f64, v: [f64; 3]) -> [f64; 3] {
    [x[0] + s * v[0], x[1] + s * v[1], x[2] + s * v[2]]
}

/// The first s ≥ 0 at which |d + u s| = rr: while approaching (`inside`
/// false: a pair already inside and receding has none), or at once when
/// already inside (`inside` true: entering a ball, whatever the direction).
#[inline]
fn entry(d: [f64; 3], u: [f64; 3], rr: f64, inside: bool) -> Option<f64> {
    let c = dot(d, d) - rr * rr;
    let b = dot(d, u);
    if c <= 0.0 {
        return (inside || b < 0.0).then_some(0.0);
    }
    if b >= 0.0 {
        return None;
    }
    let uu = dot(u, u);
    let disc = b * b - uu * c;
    if disc <= 0.0 {
        return None;
    }
    // The smaller root, without cancellation.
    Some(c / (-b + disc.sqrt()))
}

impl Edmd {
    /// The engine from `particles` at time `n0 · h` (`h` the clusters' tick
    /// step, the paper's dt). Pairs already inside r2 start as clusters.
    ///
    /// # Errors
    /// A box too small for the cell grid, a bad `h`, a core overlap.
    pub fn new(
        particles: &Particles,
        simbox: SimBox,
        model: Model,
        h: f64,
        n0: u64,
    ) -> Result<Self, EdmdError> {
        let n = particles.len();
        let mut e = Self::empty(simbox, model, h, n0, n)?;
        let t = e.t;
        e.ids.clone_from(&particles.id);
        e.f = (0..n)
            .map(|i| Fl {
                x: particles.pos(i),
                v: particles.vel(i),
                tp: t,
                epoch: 0,
                role: Role::Free,
                ci: [0; 3],
            })
            .collect();
        for i in 0..n {
            e.f[i].x = e.f[i].x.map(|c| simbox.wrap(c));
            let c = e.cell_of(e.f[i].x);
            e.f[i].ci = c;
            let k = e.cell_index(c);
            if !e.cells.insert(k, i as u32) {
                return Err(EdmdError::CellFull { id: e.ids[i] });
            }
        }
        // Contacts in the initial state: their connected groups are clusters.
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn find(p: &mut [u32], mut a: u32) -> u32 {
            while p[a as usize] != a {
                p[a as usize] = p[p[a as usize] as usize];
                a = p[a as usize];
            }
            a
        }
        let mut in_contact = vec![false; n];
        for i in 0..n {
            for j in e.neighbours(e.f[i].ci) {
                if j as usize <= i {
                    continue;
                }
                let d = e.min_image(sub(e.f[j as usize].x, e.f[i].x));
                let r2 = dot(d, d);
                if r2 < e.model.r2 * e.model.r2 {
                    e.check_core(i as u32, j, r2.sqrt())?;
                    in_contact[i] = true;
                    in_contact[j as usize] = true;
                    let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j));
                    parent[a.max(b) as usize] = a.min(b);
                }
            }
        }
        let mut groups: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for (i, _) in in_contact.iter().enumerate().filter(|c| *c.1) {
            let r = find(&mut parent, i as u32);
            groups.entry(r).or_default().push(i as u32);
        }
        for (_, members) in groups {
            e.new_cluster(members, t);
        }
        for i in 0..n as u32 {
            if e.f[i as usize].role == Role::Free {
                e.predict(i);
            }
        }
        Ok(e)
    }

    /// An engine with no particles yet, its grid and queue made.
    fn empty(simbox: SimBox, model: Model, h: f64, n0: u64, n: usize) -> Result<Self, EdmdError> {
        if !(h > 0.0 && h.is_finite()) {
            return Err(EdmdError::BadStep { h });
        }
        let l = simbox.l;
        let nc = (l / (model.r2 + CELL_MARGIN)).floor() as i32;
        if nc < 3 {
            return Err(EdmdError::BoxTooSmall {
                l,
                side: model.r2 + CELL_MARGIN,
            });
        }
        let ncell = (nc as usize).pow(3);
        Ok(Self {
            model,
            l,
            half: 0.5 * l,
            nc,
            side: l / f64::from(nc),
            h,
            n_now: n0,
            t: n0 as f64 * h,
            ids: Vec::with_capacity(n),
            f: Vec::with_capacity(n),
            cells: Cells::new(ncell, l / f64::from(nc)),
            near_pairs: HashMap::default(),
            pairs: Vec::new(),
            free_pairs: Vec::new(),
            clusters: Vec::new(),
            free_clusters: Vec::new(),
            next_gen: 0,
            tick_at: None,
            cell_full: None,
            queue: Calendar::new(h, CALENDAR_LOG2),
            w_friction: 0.0,
            counts: EdmdCounts::default(),
        })
    }

    /// The state to continue from bit-identically ([`Edmd::from_state`]).
    #[must_use]
    pub fn state(&self) -> EdmdState {
        let role = |r: Role| match r {
            Role::Free => (0, 0),
            Role::Pair(p) => (1, p),
            Role::Cluster(c) => (2, c),
        };
        EdmdState {
            model: self.model,
            simbox: SimBox { l: self.l },
            h: self.h,
            n_now: self.n_now,
            ids: self.ids.clone(),
            x: self.f.iter().map(|q| q.x).collect(),
            v: self.f.iter().map(|q| q.v).collect(),
            tp: self.f.iter().map(|q| q.tp).collect(),
            epoch: self.f.iter().map(|q| q.epoch).collect(),
            role: self.f.iter().map(|q| role(q.role)).collect(),
            ci: self.f.iter().map(|q| q.ci).collect(),
            pairs: self
                .pairs
                .iter()
                .map(|p| {
                    p.as_ref().map(|pc| EdmdPair {
                        i: pc.i,
                        j: pc.j,
                        serial: pc.serial,
                        t0: pc.t0,
                        cm0: pc.cm0,
                        v_cm: pc.v_cm,
                        d0: pc.d0,
                        u0: pc.u0,
                    })
                })
                .collect(),
            free_pairs: self.free_pairs.clone(),
            clusters: self
                .clusters
                .iter()
                .map(|c| c.as_ref().map(|c| (c.members.clone(), c.t)))
                .collect(),
            free_clusters: self.free_clusters.clone(),
            next_serial: self.next_gen,
            tick_at: self.tick_at,
            w_friction: self.w_friction,
            counts: self.counts,
        }
    }

    /// The engine from [`Edmd::state`]: it continues as the one that gave
    /// the state would have (the queue predicted again from the state).
    ///
    /// # Errors
    /// A state whose parts do not fit together (lengths, roles, slots), or
    /// whose box is too small for the cell grid.
    pub fn from_state(st: &EdmdState) -> Result<Self, EdmdError> {
        let bad = |what| EdmdError::BadState { what };
        let n = st.ids.len();
        if [
            st.x.len(),
            st.v.len(),
            st.tp.len(),
            st.epoch.len(),
            st.role.len(),
            st.ci.len(),
        ]
        .iter()
        .any(|&k| k != n)
        {
            return Err(bad("the per-particle columns differ in length"));
        }
        let mut e = Self::empty(st.simbox, st.model, st.h, st.n_now, 0)?;
        e.ids.clone_from(&st.ids);
        e.f = (0..n)
            .map(|i| {
                let role = match st.role[i] {
                    (0, _) => Role::Free,
                    (1, p) if st.pairs.get(p as usize).is_some_and(Option::is_some) => {
                        Role::Pair(p)
                    }
                    (2, c) if st.clusters.get(c as usize).is_some_and(Option::is_some) => {
                        Role::Cluster(c)
                    }
                    _ => return Err(bad("a particle's role names no live pair or cluster")),
                };
                Ok(Fl {
                    x: st.x[i],
                    v: st.v[i],
                    tp: st.tp[i],
                    epoch: st.epoch[i],
                    role,
                    ci: st.ci[i],
                })
            })
            .collect::<Result<_, _>>()?;
        for i in 0..n {
            let c = e.cell_index(e.f[i].ci);
            if !e.cells.insert(c, i as u32) {
                return Err(EdmdError::CellFull { id: e.ids[i] });
            }
        }
        e.pairs = vec![None; st.pairs.len()];
        e.free_pairs.clone_from(&st.free_pairs);
        e.clusters = st
            .clusters
            .iter()
            .map(|c| {
                c.as_ref().map(|(m, t)| Cluster {
                    members: m.clone(),
                    t: *t,
                })
            })
            .collect();
        e.free_clusters.clone_from(&st.free_clusters);
        e.next_gen = st.next_serial;
        e.w_friction = st.w_friction;
        e.counts = st.counts;
        for (p, rec) in st.pairs.iter().enumerate() {
            if let Some(rec) = rec {
                if rec.i as usize >= n || rec.j as usize >= n {
                    return Err(bad("a pair names a particle past the last"));
                }
                let pc = solved(&e.model, rec).ok_or(bad("a pair's contact no longer solves"))?;
                e.enter_pair(p as u32, pc);
            }
        }
        for i in 0..n as u32 {
            if e.f[i as usize].role == Role::Free {
                e.predict(i);
            }
        }
        e.tick_at = st.tick_at;
        if let Some(k) = st.tick_at {
            e.queue.push(Ev {
                t: k as f64 * e.h,
                kind: Kind::Tick,
            });
        }
        Ok(e)
    }

    fn check_core(&self, i: u32, j: u32, r: f64) -> Result<(), EdmdError> {
        if r < self.model.r1 {
            return Err(EdmdError::Overlap {
                id_i: self.ids[i as usize],
                id_j: self.ids[j as usize],
                r,
                r1: self.model.r1,
                t: self.t,
            });
        }
        Ok(())
    }

    #[inline]
    fn min_image(&self, d: [f64; 3]) -> [f64; 3] {
        d.map(|c| grancool_core::min_image(c, self.l, self.half))
    }

    #[inline]
    fn wrap(&self, c: f64) -> f64 {
        let y = c.rem_euclid(self.l);
        if y >= self.l { 0.0 } else { y }
    }

    #[inline]
    fn cell_of(&self, x: [f64; 3]) -> [i32; 3] {
        x.map(|c| ((c / self.side) as i32).clamp(0, self.nc - 1))
    }

    #[inline]
    fn cell_index(&self, c: [i32; 3]) -> usize {
        let w = |a: i32| a.rem_euclid(self.nc) as usize;
        let nc = self.nc as usize;
        (w(c[0]) * nc + w(c[1])) * nc + w(c[2])
    }

    /// The particles of the 27 cells around cell `c`.
    fn neighbours(&self, c: [i32; 3]) -> Vec<u32> {
        let mut out = Vec::with_capacity(32);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let k = self.cell_index([c[0] + dx, c[1] + dy, c[2] + dz]);
                    out.extend_from_slice(self.cells.get(k));
                }
            }
        }
        out
    }

    #[inline]
    fn at(&self, i: usize, t: f64) -> [f64; 3] {
        axpy(self.f[i].x, t - self.f[i].tp, self.f[i].v)
    }

    fn push(&mut self, t: f64, kind: Kind) {
        self.queue.push(Ev {
            t: t.max(self.t),
            kind,
        });
    }

    /// Moves particle i's registration to cell `c` (unwrapped coordinates).
    fn set_cell(&mut self, i: u32, c: [i32; 3]) {
        let old = self.cell_index(self.f[i as usize].ci);
        let new = self.cell_index(c);
        self.f[i as usize].ci = c;
        if old != new {
            self.cells.remove(old, i);
            if !self.cells.insert(new, i) {
                self.cell_full.get_or_insert(i);
            }
        }
    }

    /// Puts particle i's flight at time t (wrapped), a new epoch.
    fn rebase(&mut self, i: u32, t: f64) {
        let iu = i as usize;
        let x = self.at(iu, t).map(|c| self.wrap(c));
        self.f[iu].x = x;
        self.f[iu].tp = t;
        self.f[iu].epoch = self.f[iu].epoch.wrapping_add(1);
        let c = self.cell_of(x);
        self.set_cell(i, c);
    }

    /// Every event of free particle i: touches with the free particles
    /// around it, the pairs whose ball reaches its cell, its next crossing.
    ///
    /// Only events before its next crossing are queued: at each crossing
    /// (and each new flight) a particle predicts against its whole new
    /// neighbourhood, so a touch is queued by whichever of the two
    /// particles last predicted, within that particle's horizon, and the
    /// queue holds a few events a particle instead of every far approach.
    fn predict(&mut self, i: u32) {
        let horizon = self.predict_cross(i);
        for c in self.around(self.f[i as usize].ci) {
            for m in 0..self.cells.get(c).len() {
                let j = self.cells.get(c)[m];
                self.predict_touch(i, j, horizon);
            }
        }
        self.predict_balls(i, horizon);
    }

    /// The 27 cells around cell `c`.
    fn around(&self, c: [i32; 3]) -> [usize; 27] {
        let mut out = [0; 27];
        let mut k = 0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    out[k] = self.cell_index([c[0] + dx, c[1] + dy, c[2] + dz]);
                    k += 1;
                }
            }
        }
        out
    }

    fn predict_touch(&mut self, i: u32, j: u32, horizon: f64) {
        let (iu, ju) = (i as usize, j as usize);
        if i == j || self.f[ju].role != Role::Free {
            return;
        }
        let tau = self.f[iu].tp.max(self.f[ju].tp);
        let (a, b) = if i < j { (iu, ju) } else { (ju, iu) };
        let d = self.min_image(sub(self.at(b, tau), self.at(a, tau)));
        let u = sub(self.f[b].v, self.f[a].v);
        if let Some(s) = entry(d, u, self.model.r2, false)
            && tau + s <= horizon
        {
            let kind = Kind::Touch {
                i: a as u32,
                j: b as u32,
                ei: self.f[a].epoch,
                ej: self.f[b].epoch,
            };
            self.push(tau + s, kind);
        }
    }

    /// Free particle i against the pairs registered in its cell.
    fn predict_balls(&mut self, i: u32, horizon: f64) {
        let cell = self.cell_index(self.f[i as usize].ci);
        let Some(ps) = self.near_pairs.get(&(cell as u32)) else {
            return;
        };
        for k in 0..ps.len() {
            let p = self.near_pairs[&(cell as u32)][k];
            self.predict_ball(p, i, horizon);
        }
    }

    fn predict_ball(&mut self, p: u32, k: u32, horizon: f64) {
        let Some(pc) = self.pairs[p as usize].as_ref() else {
            return;
        };
        let ku = k as usize;
        let tau = pc.t0.max(self.f[ku].tp);
        let u = sub(self.f[ku].v, pc.v_cm);
        let rb = self.model.r2 + pc.delta + 1e-9;
        let first = pc
            .anchors(tau)
            .into_iter()
            .filter_map(|a| entry(self.min_image(sub(self.at(ku, tau), a)), u, rb, true))
            .min_by(f64::total_cmp);
        let (t_end, serial) = (pc.t_end, pc.serial);
        if let Some(s) = first
            && tau + s < t_end
            && tau + s <= horizon
        {
            let ek = self.f[ku].epoch;
            self.push(tau + s, Kind::Interrupt { p, serial, k, ek });
        }
    }

    fn predict_pair_pair(&mut self, p: u32, q: u32) {
        let (Some(a), Some(b)) = (
            self.pairs[p as usize].as_ref(),
            self.pairs[q as usize].as_ref(),
        ) else {
            return;
        };
        let tau = a.t0.max(b.t0);
        let u = sub(b.v_cm, a.v_cm);
        let rb = self.model.r2 + a.delta + b.delta + 1e-9;
        let mut first: Option<f64> = None;
        for xa in a.anchors(tau) {
            for xb in b.anchors(tau) {
                if let Some(s) = entry(self.min_image(sub(xb, xa)), u, rb, true) {
                    first = Some(first.map_or(s, |f: f64| f.min(s)));
                }
            }
        }
        let until = a.t_end.min(b.t_end);
        let (gp, gq) = (a.serial, b.serial);
        if let Some(s) = first
            && tau + s < until
        {
            let (p, gp, q, gq) = if p < q {
                (p, gp, q, gq)
            } else {
                (q, gq, p, gp)
            };
            self.push(tau + s, Kind::InterruptPair { p, gp, q, gq });
        }
    }

    /// Queues particle i's next crossing; its time (+inf at rest).
    fn predict_cross(&mut self, i: u32) -> f64 {
        let Some((t, axis, up)) = self.cross_time(i) else {
            return f64::INFINITY;
        };
        let ei = self.f[i as usize].epoch;
        self.push(t, Kind::Cross { i, ei, axis, up });
        t
    }

    fn cross_time(&self, i: u32) -> Option<(f64, u8, bool)> {
        let iu = i as usize;
        let mut best: Option<(f64, u8, bool)> = None;
        for a in 0..3 {
            let va = self.f[iu].v[a];
            let (face, up) = if va > 0.0 {
                (f64::from(self.f[iu].ci[a] + 1) * self.side, true)
            } else if va < 0.0 {
                (f64::from(self.f[iu].ci[a]) * self.side, false)
            } else {
                continue;
            };
            let t = self.f[iu].tp + (face - self.f[iu].x[a]) / va;
            if best.is_none_or(|b| t < b.0) {
                best = Some((t, a as u8, up));
            }
        }
        best
    }

    fn schedule_tick(&mut self) {
        if self.tick_at.is_none() {
            // The grid point after now (or now itself, by rounding: a step
            // of length zero).
            let n = (self.t / self.h).floor() as u64 + 1;
            self.tick_at = Some(n);
            self.queue.push(Ev {
                t: n as f64 * self.h,
                kind: Kind::Tick,
            });
        }
    }

    fn new_cluster(&mut self, members: Vec<u32>, t: f64) -> u32 {
        let mut members = members;
        members.sort_unstable();
        members.dedup();
        let id = if let Some(id) = self.free_clusters.pop() {
            id
        } else {
            self.clusters.push(None);
            (self.clusters.len() - 1) as u32
        };
        for &m in &members {
            let mu = m as usize;
            if self.f[mu].role == Role::Free {
                self.rebase(m, t);
            }
            self.f[mu].role = Role::Cluster(id);
        }
        self.clusters[id as usize] = Some(Cluster { members, t });
        self.schedule_tick();
        id
    }

    /// The cells that pair p's ball may reach (around the centre's path).
    fn pair_cells(&self, pc: &PairContact) -> Vec<usize> {
        let rb = self.model.r2 + pc.delta + TICK_MARGIN;
        let ends = [pc.anchors(pc.t0), pc.anchors(pc.t_end)];
        let mut lo = [0i32; 3];
        let mut hi = [0i32; 3];
        for a in 0..3 {
            let xs = ends.iter().flatten().map(|x| x[a]);
            let l = xs.clone().fold(f64::INFINITY, f64::min) - rb;
            let h = xs.fold(f64::NEG_INFINITY, f64::max) + rb;
            lo[a] = (l / self.side).floor() as i32;
            hi[a] = ((h / self.side).floor() as i32).min(lo[a] + self.nc - 1);
        }
        let mut out = Vec::with_capacity(64);
        for cx in lo[0]..=hi[0] {
            for cy in lo[1]..=hi[1] {
                for cz in lo[2]..=hi[2] {
                    out.push(self.cell_index([cx, cy, cz]));
                }
            }
        }
        out
    }

    /// Free particles i < j touch at time t: their contact, solved whole.
    fn start_pair(&mut self, i: u32, j: u32, t: f64) {
        self.counts.touches += 1;
        self.rebase(i, t);
        self.rebase(j, t);
        let (iu, ju) = (i as usize, j as usize);
        let d0 = self.min_image(sub(self.f[ju].x, self.f[iu].x));
        let u0 = sub(self.f[ju].v, self.f[iu].v);
        let v_cm = [0, 1, 2].map(|a| 0.5 * (self.f[iu].v[a] + self.f[ju].v[a]));
        let rec = EdmdPair {
            i,
            j,
            serial: self.next_gen,
            t0: t,
            cm0: axpy(self.f[iu].x, 0.5, d0),
            v_cm,
            d0,
            u0,
        };
        let Some(pc) = solved(&self.model, &rec) else {
            self.counts.refused += 1;
            self.new_cluster(vec![i, j], t);
            return;
        };
        self.counts.exact += 1;
        self.next_gen = self.next_gen.wrapping_add(1);
        let p = if let Some(p) = self.free_pairs.pop() {
            p
        } else {
            self.pairs.push(None);
            (self.pairs.len() - 1) as u32
        };
        self.f[iu].role = Role::Pair(p);
        self.f[ju].role = Role::Pair(p);
        self.enter_pair(p, pc);
    }

    /// Pair p's registration and events: its end, and who can reach it:
    /// the free particles in its cells now (a later one enters by a
    /// crossing or a new flight, and checks), and the pairs whose balls
    /// share a cell with it.
    fn enter_pair(&mut self, p: u32, pc: PairContact) {
        let cells = self.pair_cells(&pc);
        let (t_end, serial) = (pc.t_end, pc.serial);
        self.pairs[p as usize] = Some(pc);
        self.push(t_end, Kind::End { p, serial });
        let mut others: Vec<u32> = Vec::new();
        for &c in &cells {
            for k in 0..self.cells.get(c).len() {
                let q = self.cells.get(c)[k];
                if self.f[q as usize].role == Role::Free {
                    // No horizon here: one event more is cheaper than the
                    // particle's crossing time.
                    self.predict_ball(p, q, f64::INFINITY);
                }
            }
            let ps = self.near_pairs.entry(c as u32).or_default();
            others.extend_from_slice(ps);
            ps.push(p);
        }
        others.sort_unstable();
        others.dedup();
        for q in others {
            if q != p {
                self.predict_pair_pair(p, q);
            }
        }
    }

    fn unregister_pair(&mut self, p: u32) -> PairContact {
        let pc = self.pairs[p as usize].take().expect("live pair");
        for c in self.pair_cells(&pc) {
            if let Some(v) = self.near_pairs.get_mut(&(c as u32)) {
                if let Some(at) = v.iter().position(|&q| q == p) {
                    v.swap_remove(at);
                }
                if v.is_empty() {
                    self.near_pairs.remove(&(c as u32));
                }
            }
        }
        self.free_pairs.push(p);
        pc
    }

    /// Puts both particles of a pair on their flight from state (d, u) of
    /// relative motion at time t.
    fn place_pair(&mut self, pc: &PairContact, t: f64, d: [f64; 3], u: [f64; 3]) {
        let cm = axpy(pc.cm0, t - pc.t0, pc.v_cm);
        for (q, s) in [(pc.i, -0.5), (pc.j, 0.5)] {
            let qu = q as usize;
            self.f[qu].x = axpy(cm, s, d).map(|c| self.wrap(c));
            self.f[qu].v = axpy(pc.v_cm, s, u);
            self.f[qu].tp = t;
            self.f[qu].epoch = self.f[qu].epoch.wrapping_add(1);
            let c = self.cell_of(self.f[qu].x);
            self.set_cell(q, c);
        }
    }

    fn end_pair(&mut self, p: u32) {
        let pc = self.unregister_pair(p);
        let t = pc.t_end;
        self.place_pair(&pc, t, pc.d_end, pc.u_end);
        self.w_friction += pc.w_end;
        for q in [pc.i, pc.j] {
            self.f[q as usize].role = Role::Free;
        }
        self.predict(pc.i);
        self.predict(pc.j);
    }

    /// Pair p at time t, off its path, as particles for a cluster.
    fn break_pair(&mut self, p: u32, t: f64) -> [u32; 2] {
        self.counts.interrupted += 1;
        let pc = self.unregister_pair(p);
        let rel = pc.path.at(t - pc.t0);
        self.place_pair(&pc, t, rel.d, rel.u);
        self.w_friction += rel.w_friction;
        [pc.i, pc.j]
    }

    fn cross(&mut self, i: u32, axis: u8, up: bool) {
        self.counts.crossings += 1;
        let iu = i as usize;
        let a = axis as usize;
        let mut c = self.f[iu].ci;
        c[a] += if up { 1 } else { -1 };
        self.set_cell(i, c);
        self.predict(i);
    }

    /// Every cluster to grid time g, then joins, merges and releases.
    fn tick(&mut self, n: u64) -> Result<(), EdmdError> {
        self.counts.ticks += 1;
        let g = n as f64 * self.h;
        for c in 0..self.clusters.len() {
            if self.clusters[c].is_some() {
                self.step_cluster(c as u32, g)?;
            }
        }
        // Joins and merges, decided from the stepped state, applied in order.
        let mut join_free: Vec<(u32, u32)> = Vec::new();
        let mut join_pair: Vec<(u32, u32)> = Vec::new();
        let mut merge: Vec<(u32, u32)> = Vec::new();
        let rr = self.model.r2 * self.model.r2;
        for c in 0..self.clusters.len() {
            let Some(cl) = self.clusters[c].as_ref() else {
                continue;
            };
            for &m in &cl.members {
                let mu = m as usize;
                for k in self.neighbours(self.f[mu].ci) {
                    let ku = k as usize;
                    match self.f[ku].role {
                        Role::Free => {
                            let d = self.min_image(sub(self.at(ku, g), self.f[mu].x));
                            if dot(d, d) < rr {
                                join_free.push((c as u32, k));
                            }
                        }
                        Role::Cluster(c2) if c2 as usize != c && k > m => {
                            let d = self.min_image(sub(self.f[ku].x, self.f[mu].x));
                            if dot(d, d) < rr {
                                merge.push((c as u32, c2));
                            }
                        }
                        _ => {}
                    }
                }
                let cell = self.cell_index(self.f[mu].ci);
                for &p in self.near_pairs.get(&(cell as u32)).into_iter().flatten() {
                    let pc = self.pairs[p as usize].as_ref().expect("registered pair");
                    let rb = self.model.r2 + pc.delta + TICK_MARGIN;
                    let near = pc.anchors(g).into_iter().any(|a| {
                        let d = self.min_image(sub(a, self.f[mu].x));
                        dot(d, d) < rb * rb
                    });
                    if near {
                        join_pair.push((c as u32, p));
                    }
                }
            }
        }
        // Union of clusters: the smallest id takes the others.
        let mut parent: Vec<u32> = (0..self.clusters.len() as u32).collect();
        fn find(p: &mut [u32], mut a: u32) -> u32 {
            while p[a as usize] != a {
                a = p[a as usize];
            }
            a
        }
        merge.sort_unstable();
        for &(a, b) in &merge {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            parent[ra.max(rb) as usize] = ra.min(rb);
        }
        // By particle (pair), the smallest cluster first: the same choice
        // whatever order the cells list their particles in.
        join_free.sort_unstable_by_key(|&(c, k)| (k, c));
        join_free.dedup_by_key(|&mut (_, k)| k);
        join_pair.sort_unstable_by_key(|&(c, p)| (p, c));
        join_pair.dedup_by_key(|&mut (_, p)| p);
        // Where each newcomer came from: contacts between particles of
        // different origins began inside the step just taken.
        let mut add: Vec<(u32, u32)> = Vec::new();
        let mut origin: HashMap<u32, u64> = HashMap::new();
        for (c, k) in join_free {
            self.counts.joined += 1;
            self.rebase(k, g);
            add.push((find(&mut parent, c), k));
            origin.insert(k, (1 << 40) + u64::from(k));
        }
        for (c, p) in join_pair {
            let two = self.break_pair(p, g);
            let root = find(&mut parent, c);
            add.extend(two.map(|q| (root, q)));
            for q in two {
                origin.insert(q, (1 << 41) + u64::from(p));
            }
        }
        for c in 0..self.clusters.len() as u32 {
            let root = find(&mut parent, c);
            if root != c
                && let Some(cl) = self.clusters[c as usize].take()
            {
                self.free_clusters.push(c);
                for &q in &cl.members {
                    origin.insert(q, u64::from(c));
                }
                add.extend(cl.members.into_iter().map(|q| (root, q)));
            }
        }
        let grown: BTreeSet<u32> = add.iter().map(|&(r, _)| r).collect();
        for (root, q) in add {
            self.f[q as usize].role = Role::Cluster(root);
            self.clusters[root as usize]
                .as_mut()
                .expect("live root")
                .members
                .push(q);
        }
        self.release(g, &grown, &origin)?;
        self.tick_at = None;
        if self.clusters.iter().any(Option::is_some) {
            self.tick_at = Some(n + 1);
            self.queue.push(Ev {
                t: (n + 1) as f64 * self.h,
                kind: Kind::Tick,
            });
        }
        Ok(())
    }

    /// Releases the cluster members left without contact at grid time g;
    /// contacts between particles of different `origin` (a cluster's own
    /// members by default) began in the step just taken and get its second
    /// half-kick.
    fn release(
        &mut self,
        g: f64,
        grown: &BTreeSet<u32>,
        origin: &HashMap<u32, u64>,
    ) -> Result<(), EdmdError> {
        for c in 0..self.clusters.len() {
            let Some(mut cl) = self.clusters[c].take() else {
                continue;
            };
            cl.members.sort_unstable();
            cl.members.dedup();
            let mut touching = vec![false; cl.members.len()];
            let grew = grown.contains(&(c as u32));
            for (a, b, d, r2) in self.member_pairs(c as u32, &cl.members) {
                let (m, k) = (cl.members[a], cl.members[b]);
                touching[a] = true;
                touching[b] = true;
                let from = |q: u32| origin.get(&q).copied().unwrap_or(c as u64);
                if grew && from(m) != from(k) {
                    // The second half-kick of velocity Verlet that the step
                    // just taken gave its own contacts.
                    let r = r2.sqrt();
                    self.check_core(m, k, r)?;
                    let s = 0.5 * self.h * self.model.force(r) / (r * self.model.mass);
                    self.f[m as usize].v = axpy(self.f[m as usize].v, -s, d);
                    self.f[k as usize].v = axpy(self.f[k as usize].v, s, d);
                }
            }
            let mut keep = Vec::with_capacity(cl.members.len());
            for (a, &m) in cl.members.iter().enumerate() {
                if touching[a] {
                    keep.push(m);
                } else {
                    self.f[m as usize].role = Role::Free;
                    self.f[m as usize].epoch = self.f[m as usize].epoch.wrapping_add(1);
                    self.f[m as usize].tp = g;
                }
            }
            let released: Vec<u32> = cl
                .members
                .iter()
                .zip(&touching)
                .filter(|&(_, &t)| !t)
                .map(|(&m, _)| m)
                .collect();
            if keep.is_empty() {
                self.free_clusters.push(c as u32);
            } else {
                cl.members = keep;
                self.clusters[c] = Some(cl);
            }
            for m in released {
                self.predict(m);
            }
        }
        Ok(())
    }

    /// The contacts among a cluster's members: (a, b, unit normal a → b,
    /// normal force) by member position.
    fn cluster_contacts(&self, c: u32, members: &[u32]) -> Result<Vec<MemberContact>, EdmdError> {
        let mut out = Vec::new();
        for (a, b, d, r2) in self.member_pairs(c, members) {
            let r = r2.sqrt();
            self.check_core(members[a], members[b], r)?;
            out.push((a, b, d.map(|x| x / r), self.model.force(r)));
        }
        Ok(out)
    }

    /// The pairs of cluster c's `members` (sorted) within r2: their places
    /// in the list, d = x_b − x_a and r², in the order of the places (so
    /// the sums do not depend on the order the cells list particles in).
    /// A large cluster (a hot gas's) is searched through the cells.
    fn member_pairs(&self, c: u32, members: &[u32]) -> Vec<(usize, usize, [f64; 3], f64)> {
        let rr = self.model.r2 * self.model.r2;
        let mut out = Vec::new();
        let mut add = |a: usize, b: usize, m: u32, k: u32| {
            let d = self.min_image(sub(self.f[k as usize].x, self.f[m as usize].x));
            let r2 = dot(d, d);
            if r2 < rr {
                out.push((a, b, d, r2));
            }
        };
        if members.len() <= 24 {
            for (a, &m) in members.iter().enumerate() {
                for (b, &k) in members.iter().enumerate().skip(a + 1) {
                    add(a, b, m, k);
                }
            }
            return out;
        }
        for (a, &m) in members.iter().enumerate() {
            for k in self.neighbours(self.f[m as usize].ci) {
                if k > m
                    && self.f[k as usize].role == Role::Cluster(c)
                    && let Ok(b) = members.binary_search(&k)
                {
                    add(a, b, m, k);
                }
            }
        }
        out.sort_unstable_by_key(|&(a, b, _, _)| (a, b));
        out
    }

    /// One step of the paper's scheme (physics §2, split) from the
    /// cluster's time to g: kick, drift, kick, friction.
    fn step_cluster(&mut self, c: u32, g: f64) -> Result<(), EdmdError> {
        let cl = self.clusters[c as usize].take().expect("live cluster");
        let hh = g - cl.t;
        if hh > 0.0 {
            let m = self.model.mass;
            let kick = |e: &mut Self, cs: &[(usize, usize, [f64; 3], f64)]| {
                for &(a, b, n, f) in cs {
                    let s = 0.5 * hh * f / m;
                    let (ia, ib) = (cl.members[a] as usize, cl.members[b] as usize);
                    e.f[ia].v = axpy(e.f[ia].v, -s, n);
                    e.f[ib].v = axpy(e.f[ib].v, s, n);
                }
            };
            let cs = self.cluster_contacts(c, &cl.members)?;
            kick(self, &cs);
            for &q in &cl.members {
                let qu = q as usize;
                self.f[qu].x = axpy(self.f[qu].x, hh, self.f[qu].v).map(|x| self.wrap(x));
                self.f[qu].tp = g;
                let cc = self.cell_of(self.f[qu].x);
                self.set_cell(q, cc);
            }
            let cs = self.cluster_contacts(c, &cl.members)?;
            kick(self, &cs);
            let mut ncont = vec![0u32; cl.members.len()];
            for &(a, b, _, _) in &cs {
                ncont[a] += 1;
                ncont[b] += 1;
            }
            let ke = |e: &Self| -> f64 {
                cl.members
                    .iter()
                    .map(|&q| dot(e.f[q as usize].v, e.f[q as usize].v))
                    .sum::<f64>()
                    * 0.5
                    * m
            };
            let before = ke(self);
            let ws: Vec<[f64; 3]> = cs
                .iter()
                .map(|&(a, b, n, f)| {
                    let (ia, ib) = (cl.members[a] as usize, cl.members[b] as usize);
                    let vr = sub(self.f[ia].v, self.f[ib].v);
                    let fr = contact_friction(
                        vr,
                        n,
                        f,
                        m,
                        self.model.mu,
                        hh,
                        ncont[a] + ncont[b],
                        false,
                    );
                    fr.w
                })
                .collect();
            for (&(a, b, _, _), w) in cs.iter().zip(ws) {
                let (ia, ib) = (cl.members[a] as usize, cl.members[b] as usize);
                self.f[ia].v = sub(self.f[ia].v, w);
                self.f[ib].v = axpy(self.f[ib].v, 1.0, w);
            }
            self.w_friction += before - ke(self);
            for &q in &cl.members {
                self.f[q as usize].epoch = self.f[q as usize].epoch.wrapping_add(1);
            }
        }
        self.clusters[c as usize] = Some(Cluster {
            members: cl.members,
            t: g,
        });
        Ok(())
    }

    /// Runs every event up to grid time n · h (the clusters stepped to it).
    ///
    /// # Errors
    /// A core overlap in a cluster.
    pub fn advance(&mut self, n: u64) -> Result<(), EdmdError> {
        let t_end = n as f64 * self.h;
        while let Some(ev) = self.queue.pop_until(t_end) {
            self.counts.events += 1;
            self.t = ev.t;
            match ev.kind {
                Kind::Tick => {
                    let k = (ev.t / self.h).round() as u64;
                    if self.tick_at == Some(k) {
                        self.n_now = k;
                        self.tick(k)?;
                    } else {
                        self.counts.stale += 1;
                    }
                }
                Kind::End { p, serial } => {
                    if self.pair_live(p, serial) {
                        self.end_pair(p);
                    } else {
                        self.counts.stale += 1;
                    }
                }
                Kind::InterruptPair { p, gp, q, gq } => {
                    if self.pair_live(p, gp) && self.pair_live(q, gq) {
                        let mut m = self.break_pair(p, ev.t).to_vec();
                        m.extend(self.break_pair(q, ev.t));
                        self.new_cluster(m, ev.t);
                    } else {
                        self.counts.stale += 1;
                    }
                }
                Kind::Interrupt { p, serial, k, ek } => {
                    if self.pair_live(p, serial) && self.free_at(k, ek) {
                        let m = self.break_pair(p, ev.t).to_vec();
                        self.new_cluster(m, ev.t);
                    } else {
                        self.counts.stale += 1;
                    }
                }
                Kind::Touch { i, j, ei, ej } => {
                    if self.free_at(i, ei) && self.free_at(j, ej) {
                        self.start_pair(i, j, ev.t);
                    } else {
                        self.counts.stale += 1;
                    }
                }
                Kind::Cross { i, ei, axis, up } => {
                    if self.free_at(i, ei) {
                        self.cross(i, axis, up);
                    } else {
                        self.counts.stale += 1;
                    }
                }
            }
        }
        self.t = t_end;
        self.n_now = n;
        match self.cell_full {
            Some(i) => Err(EdmdError::CellFull {
                id: self.ids[i as usize],
            }),
            None => Ok(()),
        }
    }

    fn pair_live(&self, p: u32, serial: u32) -> bool {
        self.pairs
            .get(p as usize)
            .and_then(Option::as_ref)
            .is_some_and(|pc| pc.serial == serial)
    }

    fn free_at(&self, i: u32, e: u32) -> bool {
        self.f[i as usize].role == Role::Free && self.f[i as usize].epoch == e
    }

    /// The time now.
    #[must_use]
    pub fn t(&self) -> f64 {
        self.t
    }

    #[must_use]
    pub fn counts(&self) -> EdmdCounts {
        self.counts
    }

    /// Events in the queue (stale ones included).
    #[must_use]
    pub fn queue_len(&self) -> usize {
        self.queue.len()
    }

    /// Pairs in an exact contact and particles in clusters now.
    #[must_use]
    pub fn in_contact(&self) -> (usize, usize) {
        let pairs = self.pairs.iter().flatten().count();
        let clustered = self
            .clusters
            .iter()
            .flatten()
            .map(|c| c.members.len())
            .sum();
        (pairs, clustered)
    }

    /// Per particle (in the input's order): in a contact now, whole or in
    /// a cluster (a free particle never is: its touches are events).
    #[must_use]
    pub fn busy(&self) -> Vec<bool> {
        self.f.iter().map(|q| q.role != Role::Free).collect()
    }

    /// Positions and velocities now (the last `advance`'s grid time).
    #[must_use]
    pub fn particles(&self) -> Particles {
        let n = self.f.len();
        let mut x: Vec<[f64; 3]> = self.f.iter().map(|q| q.x).collect();
        let mut v: Vec<[f64; 3]> = self.f.iter().map(|q| q.v).collect();
        for (i, xi) in x.iter_mut().enumerate() {
            if self.f[i].role == Role::Free {
                *xi = self.at(i, self.t).map(|c| self.wrap(c));
            }
        }
        for pc in self.pairs.iter().flatten() {
            let rel = pc.path.at(self.t - pc.t0);
            let cm = axpy(pc.cm0, self.t - pc.t0, pc.v_cm);
            for (q, s) in [(pc.i, -0.5), (pc.j, 0.5)] {
                x[q as usize] = axpy(cm, s, rel.d).map(|c| self.wrap(c));
                v[q as usize] = axpy(pc.v_cm, s, rel.u);
            }
        }
        let mut out = Particles::with_capacity(n);
        for i in 0..n {
            out.push(self.ids[i], x[i], v[i]);
        }
        out
    }

    /// Kinetic and shell energy now and the friction work so far.
    #[must_use]
    pub fn energy(&self) -> EdmdEnergy {
        let m = self.model.mass;
        let p = self.particles();
        let e_kin = 0.5 * m * (0..p.len()).map(|i| dot(p.vel(i), p.vel(i))).sum::<f64>();
        let mut e_pot = 0.0;
        let mut w = self.w_friction;
        for pc in self.pairs.iter().flatten() {
            let rel = pc.path.at(self.t - pc.t0);
            e_pot += self.model.energy(dot(rel.d, rel.d).sqrt());
            w += rel.w_friction;
        }
        for (c, cl) in self.clusters.iter().enumerate() {
            if let Some(cl) = cl {
                for (_, _, _, r2) in self.member_pairs(c as u32, &cl.members) {
                    e_pot += self.model.energy(r2.sqrt());
                }
            }
        }
        EdmdEnergy {
            e_kin,
            e_pot,
            w_friction: w,
        }
    }
}
