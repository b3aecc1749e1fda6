//! The event-aware engine for the dilute late stage (crate docs, "Engines").
//!
//! A particle that touches nobody flies in a straight line: its position is
//! kept at a *stamp* step, x(s) = x_stamp + v (s − stamp) dt, and written
//! out only when something needs it (a contact begins, a list build, a
//! snapshot or a checkpoint copy). Each step visits the particles in
//! contact, the list pairs they belong to, and the pairs of free particles
//! whose predicted approach inside r2 has come (a binary heap by step).
//! The contact set of a step is therefore the same as a full scan of the
//! list would find, as long as the predictions are early, never late: they
//! aim at r2 plus a margin far above the rounding of positions, and a pair
//! measured before it touches is predicted again. The schedule decides only
//! what is measured, not what is found, so a state restored from a
//! checkpoint (with its stamps) continues bit-identically with a heap built
//! afresh.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use grancool_core::min_image;
use rayon::prelude::*;

use super::held::{CollisionCounts, Held, HeldRecord, PairState};
use super::law::contact_friction;
use super::list::{due_limit, wake_at};
use super::moments::MomentSums;
use super::turn::{kink_dv, kink_reach};
use super::{Contact, Engine, MdError, Scheme, max_nan};

/// The distance that predictions aim at, beyond r2: orders of magnitude
/// above the rounding of coordinates (|x| < 10⁴: about 10⁻¹² here), so an
/// approach is never predicted late; a grazing pair that stays in the band
/// is measured at each step it spends there.
const MARGIN: f64 = 1e-8;

/// The held pairs' states at a (step, steps taken).
pub(super) type HeldStates = ((u64, u64), Vec<PairState>);

/// A predicted approach: (due step, i, j, epoch of i, epoch of j), i < j.
/// The epochs tell a prediction made before a velocity changed.
type Due = Reverse<(u64, u32, u32, u32, u32)>;

/// A particle's flight, forces and flags in two cache lines: the event
/// engine's steps visit scattered particles, and the stepped layout (one
/// array per coordinate and per quantity) cost a cache miss per array and
/// visit at N = 400000. The first line is all a free particle's flight
/// needs, with the flags every visit of a neighbour reads (in contact,
/// held); a particle in contact uses the second as well.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
pub(super) struct Hot {
    /// Position at `stamp`, wrapped into the box.
    pub(super) x: [f64; 3],
    pub(super) v: [f64; 3],
    /// The step at which `x` is exact.
    pub(super) stamp: u64,
    /// Bumped whenever the particle's velocity or stamp changes.
    pub(super) epoch: u32,
    /// In contact at the current step.
    pub(super) active: bool,
    /// In an exact contact (module `held`): `x` and `v` are the outgoing
    /// flight from `stamp`, after the current step.
    pub(super) held: bool,
    /// Scratch: in contact at the last step, while a step predicts.
    was: bool,
    /// Total normal force (zero unless in contact).
    force: [f64; 3],
    /// Friction velocity change (zero between steps).
    dv: [f64; 3],
    /// Displacement from the build position at the last exact list check.
    disp: f64,
    /// Contacts at the current step (the stick limit's share).
    ncont: u32,
    /// Lower bound on the wakes of the particle's list entries (those of
    /// its current contacts are +inf: the contacts are measured from the
    /// contact list), so a particle in contact scans its neighbours only
    /// when one of them may have come within r2.
    pmin: f32,
}

const _: () = assert!(std::mem::offset_of!(Hot, was) < 64 && std::mem::size_of::<Hot>() == 128);

impl Hot {
    /// Flying freely: neither in a contact of the step nor held.
    #[inline]
    pub(super) fn flies_free(&self) -> bool {
        !(self.active || self.held)
    }
}

/// What the event engine keeps besides the particles and the list. While
/// it runs, the particles' positions and velocities live in `hot`. The
/// engine's `Particles` keep the ids, the positions as of the last
/// write-back (a list build), and the velocities of the free particles: a
/// particle's velocity goes there when it leaves a contact, and `v_moved`
/// marks the particles whose velocity there is not current (those in
/// contact). A thermo row's pass over all velocities thus reads three
/// packed arrays (9.6 MB at N = 400000) and the flights of the particles
/// in contact, not every flight's cache lines (51 MB). Writing the packed
/// arrays at every step instead cost as much as it saved (scattered
/// stores).
pub(super) struct Event {
    pub(super) hot: Vec<Hot>,
    /// One bit per particle: its velocity in the engine's `Particles` is
    /// not current (read it from `hot`).
    pub(super) v_moved: Vec<u64>,
    /// The velocity moments of the engine's `Particles` (the packed
    /// arrays, stale ones included), exact (module `moments`): a thermo row
    /// adds the marked particles' changes and the held pairs' paths, so it
    /// reads O(contacts), not N velocities. None: not representable.
    pub(super) sums: Option<MomentSums>,
    /// Full neighbour lists (both directions) of the half list, CSR.
    pub(super) nbr_start: Vec<u32>,
    pub(super) nbr: Vec<u32>,
    /// Per entry of `nbr`, the `sweep` before which its pair cannot touch
    /// (as the stepped engine's wakes): an active particle measures only
    /// its neighbours whose wake has come.
    wake: Vec<f32>,
    /// Running bound on any displacement since the list build: the fastest
    /// speed of each drift times its step, summed.
    sweep: f64,
    /// Per contact, its two entries in `nbr` (from i to j, from j to i).
    ck: Vec<[u32; 2]>,
    /// The list's rebuild check (with `Hot::disp`): the step before which no
    /// particle that has flown freely since can pass skin / 2; the largest
    /// displacement at that check among the particles in contact since
    /// (which have moved at most the growth of `sweep`), and `sweep` then.
    /// Only the schedule of exact checks follows from these; the rebuild
    /// comes at the first step whose exact largest displacement passes
    /// skin / 2, as in the stepped engine.
    free_until: u64,
    touched_max: f64,
    sweep_check: f64,
    /// Contacts at the current step, by (i, j).
    pub(super) contacts: Vec<Contact>,
    /// Particles with at least one contact, in the order of the contacts.
    active: Vec<u32>,
    queue: Queue,
    /// The free particles' v² (bits, index, epoch), largest on top; an
    /// entry is current while its particle is free with that epoch. With
    /// the active particles' speeds it gives the exact fastest speed, as the
    /// stepped engine's drift measures it (the list's displacement bound and
    /// the step rule read it).
    pub(super) speeds: BinaryHeap<(u64, u32, u32)>,
    /// The pairs in exact contacts (module `held`), the smallest speed
    /// bound their isolation assumed, and how the contacts went.
    /// Boxed: a step's releases move pointers, not the solves' records.
    #[expect(
        clippy::vec_box,
        reason = "a step partitions the holds, each hundreds of bytes"
    )]
    pub(super) held: Vec<Box<Held>>,
    pub(super) v_cap_min: f64,
    pub(super) counts: CollisionCounts,
    /// The held pairs' states at a (step, steps taken), for the readers of
    /// one thermo row.
    pub(super) held_cache: std::sync::Mutex<Option<HeldStates>>,
    /// Queue entries popped, and those that were stale.
    pub(super) popped: u64,
    pub(super) stale: u64,
}

/// The first step at or after `from` + 1 at which two straight flights,
/// `d` apart (j − i) with relative velocity `u` (v_j − v_i), may come within
/// r2: None if they never do.
fn predict(d: [f64; 3], u: [f64; 3], r2: f64, dt: f64, from: u64) -> Option<u64> {
    let reach = r2 + MARGIN;
    let c = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - reach * reach;
    if c.is_nan() {
        return Some(from + 1);
    }
    if c <= 0.0 {
        return Some(from + 1);
    }
    let b = d[0] * u[0] + d[1] * u[1] + d[2] * u[2];
    if b.is_nan() {
        return Some(from + 1);
    }
    if b >= 0.0 {
        return None;
    }
    let a = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    // The earlier root, in the form without cancellation.
    let tau = c / (-b + disc.sqrt());
    let steps = (tau / dt).floor();
    if steps.is_nan() || steps >= 1e15 {
        return None;
    }
    Some(from + (steps as u64).max(1))
}

/// The predicted approaches: those due before `horizon` in a binary heap,
/// the later ones in a plain list. Most pairs of the list, predicted at a
/// build, would meet only after the next build (which predicts them all
/// again); a heap of them all (about 10⁶ at N = 400000) made every push and
/// pop a chain of cache misses. When the steps reach the horizon, the list's
/// current entries up to the next horizon move to the heap and the stale
/// ones are dropped.
#[derive(Default)]
struct Queue {
    near: BinaryHeap<Due>,
    far: Vec<Due>,
    horizon: u64,
    /// Steps from one horizon to the next.
    span: u64,
}

impl Queue {
    /// A fresh queue from step `s`, with horizons `span` steps apart.
    fn fresh(all: Vec<Due>, s: u64, span: u64) -> Self {
        let span = span.max(1);
        let horizon = s.saturating_add(span);
        let (near, far): (Vec<Due>, Vec<Due>) = all.into_iter().partition(|d| d.0.0 < horizon);
        Self {
            near: BinaryHeap::from(near),
            far,
            horizon,
            span,
        }
    }

    fn push(&mut self, d: Due) {
        if d.0.0 < self.horizon {
            self.near.push(d);
        } else {
            self.far.push(d);
        }
    }

    /// Makes every entry due at or before `s` reachable from the heap.
    fn reach(&mut self, s: u64, hot: &[Hot]) {
        if s < self.horizon {
            return;
        }
        self.horizon = s.saturating_add(self.span);
        let h = self.horizon;
        let mut keep = Vec::with_capacity(self.far.len());
        for d in self.far.drain(..) {
            let Reverse((due, i, j, ei, ej)) = d;
            if hot[i as usize].epoch != ei || hot[j as usize].epoch != ej {
                continue;
            }
            if due < h {
                self.near.push(d);
            } else {
                keep.push(d);
            }
        }
        self.far = keep;
    }
}

impl Event {
    /// The bytes its arrays hold (capacities).
    pub(super) fn bytes(&self) -> usize {
        use std::mem::size_of;
        self.hot.capacity() * size_of::<Hot>()
            + 8 * self.v_moved.capacity()
            + 4 * (self.nbr_start.capacity() + self.nbr.capacity() + self.wake.capacity())
            + self.ck.capacity() * size_of::<[u32; 2]>()
            + self.contacts.capacity() * size_of::<Contact>()
            + 4 * self.active.capacity()
            + (self.queue.near.capacity() + self.queue.far.capacity()) * size_of::<Due>()
            + self.speeds.capacity() * size_of::<(u64, u32, u32)>()
    }

    fn new(hot: Vec<Hot>) -> Self {
        Self {
            v_moved: vec![0; hot.len().div_ceil(64)],
            sums: None,
            hot,
            nbr_start: Vec::new(),
            nbr: Vec::new(),
            wake: Vec::new(),
            sweep: 0.0,
            ck: Vec::new(),
            free_until: 0,
            touched_max: 0.0,
            sweep_check: 0.0,
            contacts: Vec::new(),
            active: Vec::new(),
            queue: Queue::default(),
            speeds: BinaryHeap::new(),
            held: Vec::new(),
            v_cap_min: f64::INFINITY,
            counts: CollisionCounts::default(),
            held_cache: std::sync::Mutex::new(None),
            popped: 0,
            stale: 0,
        }
    }
}

impl Engine {
    /// Particle i's position at step `s` (its straight flight from its
    /// stamp), wrapped into the box.
    #[inline]
    pub(super) fn pos_at(&self, ev: &Event, i: usize, s: u64) -> [f64; 3] {
        let h = &ev.hot[i];
        if h.stamp == s {
            return h.x;
        }
        // Signed: a held particle's stamp lies ahead (its flight is read
        // backwards only by bounds that allow for it).
        let t = (s as f64 - h.stamp as f64) * self.params.dt;
        let b = self.simbox;
        [
            b.wrap(h.x[0] + h.v[0] * t),
            b.wrap(h.x[1] + h.v[1] * t),
            b.wrap(h.x[2] + h.v[2] * t),
        ]
    }

    /// Every position written out at the current step (stamps become it),
    /// and the engine's `Particles` brought up to date from `hot`.
    fn materialise_all(&mut self, ev: &mut Event) {
        let s = self.step;
        let dt = self.params.dt;
        let b = self.simbox;
        let cl = self.chunk;
        ev.hot.par_chunks_mut(cl).for_each(|hc| {
            for h in hc {
                if h.stamp != s {
                    let t = (s as f64 - h.stamp as f64) * dt;
                    for k in 0..3 {
                        h.x[k] = b.wrap(h.x[k] + h.v[k] * t);
                    }
                    h.stamp = s;
                }
            }
        });
        self.write_back(ev);
        ev.v_moved.fill(0);
        ev.sums = MomentSums::of(&self.p);
    }

    /// Marks particle i's velocity as changed since the write-back.
    #[inline]
    pub(super) fn mark_moved(v_moved: &mut [u64], i: u32) {
        v_moved[i as usize >> 6] |= 1 << (i & 63);
    }

    /// `hot` into the engine's `Particles` (positions at their stamps).
    pub(super) fn write_back(&mut self, ev: &Event) {
        let cl = self.chunk;
        let grancool_core::Particles {
            x,
            y,
            z,
            vx,
            vy,
            vz,
            ..
        } = &mut self.p;
        let pos = super::chunks3_mut([x, y, z], cl);
        let vel = super::chunks3_mut([vx, vy, vz], cl);
        pos.into_par_iter()
            .zip(vel)
            .zip(ev.hot.par_chunks(cl))
            .for_each(|((pc, vc), hc)| {
                let [px, py, pz] = pc;
                let [qx, qy, qz] = vc;
                for (q, h) in hc.iter().enumerate() {
                    (px[q], py[q], pz[q]) = (h.x[0], h.x[1], h.x[2]);
                    (qx[q], qy[q], qz[q]) = (h.v[0], h.v[1], h.v[2]);
                }
            });
    }

    /// `hot` from the engine's `Particles` (after a list build has
    /// reordered them, or on entering), in place, particle i's position
    /// exact at step `stamp(i)`.
    fn fill_hot(&self, hot: &mut [Hot], stamp: impl Fn(usize) -> u64 + Sync) {
        let p = &self.p;
        let cl = self.chunk;
        hot.par_chunks_mut(cl).enumerate().for_each(|(c, hc)| {
            for (q, h) in hc.iter_mut().enumerate() {
                let i = c * cl + q;
                *h = Hot {
                    x: [p.x[i], p.y[i], p.z[i]],
                    v: [p.vx[i], p.vy[i], p.vz[i]],
                    stamp: stamp(i),
                    ..Hot::default()
                };
            }
        });
    }

    /// The particles with their positions and velocities at the current
    /// step.
    pub(super) fn materialised(&self) -> grancool_core::Particles {
        let mut p = self.p.clone();
        if let Some(ev) = &self.event {
            for i in 0..p.len() {
                let [x, y, z] = self.pos_at(ev, i, self.step);
                (p.x[i], p.y[i], p.z[i]) = (x, y, z);
                let v = ev.hot[i].v;
                (p.vx[i], p.vy[i], p.vz[i]) = (v[0], v[1], v[2]);
            }
            // Held pairs on their paths.
            let t = self.step as f64 * self.params.dt;
            let b = self.simbox;
            for h in &ev.held {
                let st = h.at(t);
                for (q, i) in [h.rec.i as usize, h.rec.j as usize].into_iter().enumerate() {
                    (p.x[i], p.y[i], p.z[i]) =
                        (b.wrap(st.x[q][0]), b.wrap(st.x[q][1]), b.wrap(st.x[q][2]));
                    (p.vx[i], p.vy[i], p.vz[i]) = (st.v[q][0], st.v[q][1], st.v[q][2]);
                }
            }
        }
        p
    }

    /// The exact check: every particle's displacement since the list build
    /// (into `disp`), the largest, and the steps for which the particles
    /// flying freely stay within `half_skin` (their own speeds).
    fn event_check_displacement(&self, ev: &mut Event, half_skin: f64) -> (f64, u64) {
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let xr = &self.list.xr;
        let cl = self.chunk;
        let s = self.step;
        let dt = self.params.dt;
        let b = self.simbox;
        let parts: Vec<(f64, f64)> = ev
            .hot
            .par_chunks_mut(cl)
            .enumerate()
            .map(|(c, hc)| {
                let (mut m, mut horizon): (f64, f64) = (0.0, f64::INFINITY);
                for (q, h) in hc.iter_mut().enumerate() {
                    if h.held {
                        // Bounded from the hold below.
                        continue;
                    }
                    let i = c * cl + q;
                    let t = (s as f64 - h.stamp as f64) * dt;
                    let x = [0, 1, 2].map(|k| {
                        if h.stamp == s {
                            h.x[k]
                        } else {
                            b.wrap(h.x[k] + h.v[k] * t)
                        }
                    });
                    let e = [0, 1, 2].map(|k| min_image(x[k] - xr[k][i], l, half));
                    let di = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                    // Rounded up, for the bounds built on it.
                    h.disp = di + 1e-12;
                    m = max_nan(m, di);
                    let w = h.v;
                    let v = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
                    let room = half_skin - h.disp - 1e-9;
                    let t = if v > 0.0 { room / v } else { f64::INFINITY };
                    horizon = if t < horizon || t.is_nan() {
                        t
                    } else {
                        horizon
                    };
                }
                (m, horizon)
            })
            .collect();
        let mut m = parts.iter().fold(0.0, |a, x| max_nan(a, x.0));
        let mut horizon = parts.iter().fold(f64::INFINITY, |a, x| a.min(x.1));
        // A held particle has moved at most its hold's speed bound since the
        // contact's start, where its position is exact.
        let now = s as f64 * dt;
        for hd in &ev.held {
            for (q, p) in [hd.rec.i, hd.rec.j].into_iter().enumerate() {
                let di = self.held_displacement(hd, q, now);
                ev.hot[p as usize].disp = di + 1e-12;
                m = max_nan(m, di);
                let t = (half_skin - di - 1e-9) / hd.vbound;
                horizon = if t < horizon || t.is_nan() {
                    t
                } else {
                    horizon
                };
            }
        }
        let steps = if horizon.is_nan() || horizon <= 0.0 {
            0
        } else {
            (horizon / dt).floor().min(1e15) as u64
        };
        (m, s + steps)
    }

    /// The bound on held particle q's (0: i, 1: j) displacement since the
    /// list build at time `now`: exact at the contact's start, then at most
    /// the hold's speed bound.
    fn held_displacement(&self, hd: &Held, q: usize, now: f64) -> f64 {
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let p = [hd.rec.i, hd.rec.j][q] as usize;
        let x0 = hd.start_position(q);
        let xr = &self.list.xr;
        let e = [0, 1, 2].map(|k| min_image(x0[k] - xr[k][p], l, half));
        (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
            + hd.vbound * (now - hd.start_time()).max(0.0)
    }

    /// The list check's schedule made to cover a new hold: its particles'
    /// displacement is bounded from now on by the hold's speed bound from
    /// the contact's start (as [`Engine::event_check_displacement`] bounds
    /// it), which the horizon of their free flights at the last check did
    /// not allow for. Without it a run and its restore (which checks at
    /// once) could find the same passing of skin / 2 at different steps.
    pub(super) fn cover_hold(&self, ev: &mut Event, hd: &Held) {
        let half_skin = 0.5 * self.params.skin;
        let dt = self.params.dt;
        let s = self.step.max(hd.rec.found);
        let now = s as f64 * dt;
        for q in 0..2 {
            let di = self.held_displacement(hd, q, now);
            let t = (half_skin - di - 1e-9) / hd.vbound;
            let steps = if t.is_nan() || t <= 0.0 {
                0
            } else {
                (t / dt).floor().min(1e15) as u64
            };
            ev.free_until = ev.free_until.min(s + steps);
        }
    }

    /// The full neighbour lists from the half list.
    fn build_neighbours(&self, ev: &mut Event) {
        let n = self.p.len();
        let mut count = vec![0u32; n + 1];
        for &[i, j] in self.list.pairs.iter().flatten() {
            count[i as usize + 1] += 1;
            count[j as usize + 1] += 1;
        }
        for k in 0..n {
            count[k + 1] += count[k];
        }
        let mut fill = count.clone();
        let mut nbr = vec![0u32; count[n] as usize];
        for &[i, j] in self.list.pairs.iter().flatten() {
            nbr[fill[i as usize] as usize] = j;
            fill[i as usize] += 1;
            nbr[fill[j as usize] as usize] = i;
            fill[j as usize] += 1;
        }
        ev.wake = vec![0.0; nbr.len()];
        ev.sweep = 0.0;
        ev.hot.iter_mut().for_each(|h| h.pmin = 0.0);
        ev.nbr_start = count;
        ev.nbr = nbr;
    }

    /// The entry of `j` among `i`'s neighbours (u32::MAX if none: then the
    /// contact is measured from the contact list alone).
    fn entry(ev: &Event, i: u32, j: u32) -> u32 {
        let (k0, k1) = (
            ev.nbr_start[i as usize] as usize,
            ev.nbr_start[i as usize + 1] as usize,
        );
        ev.nbr[k0..k1]
            .iter()
            .position(|&x| x == j)
            .map_or(u32::MAX, |q| (k0 + q) as u32)
    }

    /// Marks a contact's two entries as measured from the contact list.
    fn hold(ev: &mut Event, kk: [u32; 2]) {
        for k in kk {
            if let Some(w) = ev.wake.get_mut(k as usize) {
                *w = f32::INFINITY;
            }
        }
    }

    /// A contact that has ended: its entries get the wake of distance `r`.
    fn release(ev: &mut Event, c: &Contact, kk: [u32; 2], r: f64, r2: f64) {
        let w = wake_at(ev.sweep, r, r2);
        for (k, p) in kk.into_iter().zip([c.i, c.j]) {
            if let Some(x) = ev.wake.get_mut(k as usize) {
                *x = w;
            }
            let m = &mut ev.hot[p as usize].pmin;
            *m = m.min(w);
        }
    }

    /// Sorts the contacts (with their entries) by (i, j) and holds their
    /// entries.
    fn settle_contacts(ev: &mut Event, mut cs: Vec<(Contact, [u32; 2])>) {
        cs.sort_unstable_by_key(|(c, _)| (c.i, c.j));
        ev.contacts.clear();
        ev.ck.clear();
        for (c, kk) in cs {
            Self::hold(ev, kk);
            ev.contacts.push(c);
            ev.ck.push(kk);
        }
    }

    /// [`Engine::settle_contacts`] for a step: `kept` are the last step's
    /// contacts still touching (sorted, their entries held), `new` the
    /// contacts found this step (entries held); merged by (i, j).
    fn merge_contacts(
        ev: &mut Event,
        kept: Vec<(Contact, [u32; 2])>,
        mut new: Vec<(Contact, [u32; 2])>,
    ) {
        new.sort_unstable_by_key(|(c, _)| (c.i, c.j));
        ev.contacts.clear();
        ev.ck.clear();
        let (mut a, mut b) = (kept.into_iter().peekable(), new.into_iter().peekable());
        loop {
            let take_a = match (a.peek(), b.peek()) {
                (Some(x), Some(y)) => (x.0.i, x.0.j) <= (y.0.i, y.0.j),
                (Some(_), None) => true,
                (None, Some(_)) => false,
                (None, None) => break,
            };
            let (c, kk) = if take_a { a.next() } else { b.next() }.expect("peeked");
            ev.contacts.push(c);
            ev.ck.push(kk);
        }
    }

    /// Measures pair (i, j), i < j, at step `s`: its distance, and the
    /// contact if inside r2.
    #[inline]
    fn measure(
        &self,
        ev: &Event,
        i: u32,
        j: u32,
        s: u64,
    ) -> Result<(f64, Option<Contact>), MdError> {
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let a = self.pos_at(ev, i as usize, s);
        let b = self.pos_at(ev, j as usize, s);
        let d = [0, 1, 2].map(|k| min_image(b[k] - a[k], l, half));
        let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let model = self.params.model;
        if r.is_nan() || r < model.r1 {
            return Err(MdError::Overlap {
                id_i: self.p.id[i as usize],
                id_j: self.p.id[j as usize],
                r,
                r1: model.r1,
                step: s,
            });
        }
        if r >= model.r2 {
            return Ok((r, None));
        }
        let inv = 1.0 / r;
        Ok((
            r,
            Some(Contact {
                i,
                j,
                n: d.map(|x| x * inv),
                r,
                f: model.force(r),
            }),
        ))
    }

    /// Pushes the prediction of pair (i, j) made at step `s`.
    pub(super) fn push_prediction(&self, ev: &mut Event, i: u32, j: u32, s: u64) {
        if let Some(d) = self.prediction(ev, i, j, s) {
            ev.queue.push(d);
        }
    }

    /// The prediction of pair (i, j) made at step `s`, if they approach.
    fn prediction(&self, ev: &Event, i: u32, j: u32, s: u64) -> Option<Due> {
        let (i, j) = (i.min(j), i.max(j));
        if ev.hot[i as usize].held || ev.hot[j as usize].held {
            return None;
        }
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let a = self.pos_at(ev, i as usize, s);
        let b = self.pos_at(ev, j as usize, s);
        let d = [0, 1, 2].map(|k| min_image(b[k] - a[k], l, half));
        let (iu, ju) = (i as usize, j as usize);
        let (vi, vj) = (ev.hot[iu].v, ev.hot[ju].v);
        let u = [vj[0] - vi[0], vj[1] - vi[1], vj[2] - vi[2]];
        predict(d, u, self.params.model.r2, self.params.dt, s)
            .map(|due| Reverse((due, i, j, ev.hot[iu].epoch, ev.hot[ju].epoch)))
    }

    /// Every contact of the list at the current step (positions written
    /// out), then the forces, counts and active set from them, and a fresh
    /// queue of every free pair's prediction.
    fn event_full_scan(&self, ev: &mut Event) -> Result<(), MdError> {
        let s = self.step;
        let ev_ref = &*ev;
        // Only the pairs whose wake has come can be inside r2: the build's
        // wakes with the list's sweep, as in the stepped engine's search (at
        // a build the sweep is zero and these are the pairs built inside
        // the shell).
        let limit = due_limit(self.list.sweep);
        let parts: Vec<Result<Vec<Contact>, MdError>> = self
            .list
            .pairs
            .par_iter()
            .zip(self.list.wake.par_iter())
            .map(|(pc, wc)| {
                let mut cs = Vec::new();
                for (&[i, j], &w) in pc.iter().zip(wc) {
                    if w > limit || ev_ref.hot[i as usize].held || ev_ref.hot[j as usize].held {
                        continue;
                    }
                    if let (_, Some(c)) = self.measure(ev_ref, i, j, s)? {
                        cs.push(c);
                    }
                }
                Ok(cs)
            })
            .collect();
        let mut cs = Vec::new();
        for part in parts {
            cs.extend(part?);
        }
        let cs: Vec<(Contact, [u32; 2])> = cs
            .into_iter()
            .map(|c| {
                let kk = [Self::entry(ev, c.i, c.j), Self::entry(ev, c.j, c.i)];
                (c, kk)
            })
            .collect();
        Self::settle_contacts(ev, cs);
        ev.active.clear();
        ev.hot.iter_mut().for_each(|h| h.active = false);
        ev.hot.iter_mut().for_each(|h| {
            h.force = [0.0; 3];
            h.ncont = 0;
        });
        Ok(())
    }

    /// Forces, counts and the active set from `ev.contacts` (the old active
    /// set's entries cleared first); returns the old active set.
    fn event_gather(ev: &mut Event) -> Vec<u32> {
        let old = std::mem::take(&mut ev.active);
        for &i in &old {
            let i = i as usize;
            ev.hot[i].force = [0.0; 3];
            ev.hot[i].active = false;
            ev.hot[i].ncont = 0;
        }
        // The active set in the order of first appearance in the (sorted)
        // contacts: deterministic, and no sort.
        let mut act = Vec::with_capacity(2 * ev.contacts.len());
        for c in &ev.contacts {
            let (i, j) = (c.i as usize, c.j as usize);
            for q in 0..3 {
                let w = c.f * c.n[q];
                ev.hot[i].force[q] -= w;
                ev.hot[j].force[q] += w;
            }
            ev.hot[i].ncont += 1;
            ev.hot[j].ncont += 1;
            for x in [c.i, c.j] {
                if !ev.hot[x as usize].active {
                    ev.hot[x as usize].active = true;
                    act.push(x);
                }
            }
        }
        ev.active = act;
        old
    }

    /// The half-kick of the active particles: v += h F.
    /// The end of a step's velocity update for the particles in contact:
    /// the second half-kick and the friction sub-step, in the scheme's order.
    pub(super) fn event_close_step(&mut self, ev: &mut Event, friction: bool) {
        let h = self.cur_dt;
        let hk = 0.5 * h / self.params.model.mass;
        let split = self.params.scheme == Scheme::Split;
        if split {
            Self::event_kick(ev, hk);
        }
        if friction {
            self.event_friction(ev, h);
        } else {
            self.last.stuck = 0;
        }
        if !split {
            Self::event_kick(ev, hk);
        }
    }

    fn event_kick(ev: &mut Event, h: f64) {
        for &i in &ev.active {
            let i = i as usize;
            let f = ev.hot[i].force;
            let v = &mut ev.hot[i].v;
            for k in 0..3 {
                v[k] += h * f[k];
            }
        }
    }

    /// The friction sub-step of physics §1 over the current contacts (as
    /// [`Engine::friction`], serially); returns the energy removed.
    fn event_friction(&mut self, ev: &mut Event, h: f64) -> f64 {
        let mu = self.params.model.mu;
        self.last.stuck = 0;
        if mu == 0.0 || ev.contacts.is_empty() {
            return 0.0;
        }
        let m = self.params.model.mass;
        let turn = self.corrected() && self.params.scheme == Scheme::Split;
        let mut stuck = 0;
        for c in &ev.contacts {
            let (i, j) = (c.i as usize, c.j as usize);
            let (vi, vj) = (ev.hot[i].v, ev.hot[j].v);
            let vr = [vi[0] - vj[0], vi[1] - vj[1], vi[2] - vj[2]];
            let (ni, nj) = (ev.hot[i].ncont, ev.hot[j].ncont);
            let fr = contact_friction(vr, c.n, c.f, m, mu, h, ni + nj, turn && ni == 1 && nj == 1);
            stuck += fr.stuck;
            for (q, w) in fr.w.iter().enumerate() {
                ev.hot[i].dv[q] -= w;
                ev.hot[j].dv[q] += w;
            }
        }
        let mut de = 0.0;
        for &i in &ev.active {
            let i = i as usize;
            let dv = ev.hot[i].dv;
            ev.hot[i].dv = [0.0; 3];
            let v = &mut ev.hot[i].v;
            for k in 0..3 {
                de += dv[k] * (2.0 * v[k] + dv[k]);
                v[k] += dv[k];
            }
        }
        self.last.stuck = stuck;
        let removed = -0.5 * m * de;
        self.w_friction += removed;
        removed
    }

    #[inline]
    fn v2_of(ev: &Event, i: usize) -> f64 {
        let v = ev.hot[i].v;
        v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    }

    /// The largest v² of all particles: the free ones' from the heap (stale
    /// entries dropped), the active ones' by a scan.
    fn event_v2max(ev: &mut Event) -> f64 {
        let mut m = 0.0;
        while let Some(&(bits, i, e)) = ev.speeds.peek() {
            let iu = i as usize;
            if ev.hot[iu].flies_free() && ev.hot[iu].epoch == e {
                m = f64::from_bits(bits);
                break;
            }
            ev.speeds.pop();
        }
        for &i in &ev.active {
            m = max_nan(m, Self::v2_of(ev, i as usize));
        }
        for h in &ev.held {
            m = max_nan(m, h.vbound * h.vbound);
        }
        m
    }

    /// The heap of every free particle's speed, afresh.
    fn fill_speeds(ev: &mut Event) {
        let ev_ref = &*ev;
        let v: Vec<(u64, u32, u32)> = (0..ev.hot.len())
            .into_par_iter()
            .filter(|&i| ev_ref.hot[i].flies_free())
            .map(|i| {
                (
                    Self::v2_of(ev_ref, i).to_bits(),
                    i as u32,
                    ev_ref.hot[i].epoch,
                )
            })
            .collect();
        ev.speeds = BinaryHeap::from(v);
    }

    /// Turns the event engine on at the current step, from a state whose
    /// positions are exact at `stamp` (all the current step when coming
    /// from the stepped engine) and whose list is built. Contacts, forces,
    /// the queue and the speeds follow from the state.
    pub(super) fn enter_event(
        &mut self,
        stamp: Vec<u64>,
        held: &[HeldRecord],
    ) -> Result<(), MdError> {
        let mut hot = vec![Hot::default(); self.p.len()];
        self.fill_hot(&mut hot, |i| stamp[i]);
        let mut ev = Event::new(hot);
        self.build_neighbours(&mut ev);
        self.restore_holds(&mut ev, held)?;
        ev.sums = MomentSums::of(&self.p);
        self.event_full_scan(&mut ev)?;
        Self::event_gather(&mut ev);
        Self::fill_speeds(&mut ev);
        self.predict_all(&mut ev);
        self.last.contacts = ev.contacts.len();
        self.event = Some(ev);
        Ok(())
    }

    /// After a full scan at the end of a step's drift: the contacts that
    /// began in it, judged as the stepped engine's count does (the pair at
    /// r2 or beyond at x − h v).
    pub(super) fn entered_in_drift(&self, ev: &Event) -> u64 {
        let r2 = self.params.model.r2;
        let h = self.cur_dt;
        ev.contacts
            .iter()
            .filter(|c| {
                let (vi, vj) = (ev.hot[c.i as usize].v, ev.hot[c.j as usize].v);
                c.entered(std::array::from_fn(|k| vj[k] - vi[k]), h, r2)
            })
            .count() as u64
    }

    /// Predictions for every list pair of two free particles (a fresh queue).
    fn predict_all(&self, ev: &mut Event) {
        let s = self.step;
        let ev_ref = &*ev;
        let all = self.predict_free_pairs(
            |i| !ev_ref.hot[i as usize].flies_free(),
            |i, j| self.prediction(ev_ref, i, j, s),
        );
        self.fresh_queue(ev, all);
    }

    /// Every list pair of which neither particle is `active`, predicted by
    /// `predict` over the list's cells in parallel, in the list's order.
    fn predict_free_pairs(
        &self,
        active: impl Fn(u32) -> bool + Sync,
        predict: impl Fn(u32, u32) -> Option<Due> + Sync,
    ) -> Vec<Due> {
        let parts: Vec<Vec<Due>> = self
            .list
            .pairs
            .par_iter()
            .map(|pc| {
                pc.iter()
                    .filter(|&&[i, j]| !active(i) && !active(j))
                    .filter_map(|&[i, j]| predict(i, j))
                    .collect()
            })
            .collect();
        parts.concat()
    }

    /// [`Engine::predict_all`] in the step of a list build: every flight is
    /// at the current step, its position and velocity those of the engine's
    /// `Particles`, and every free particle's epoch 0, so the predictions
    /// read the packed arrays (48 bytes a particle, near each other in the
    /// cell order) instead of the flights' cache lines; the same queue.
    fn predict_all_built(&self, ev: &mut Event) {
        let s = self.step;
        let mut act = vec![0u64; ev.hot.len().div_ceil(64)];
        for &i in &ev.active {
            act[i as usize >> 6] |= 1 << (i & 63);
        }
        let on = |i: u32| (act[i as usize >> 6] >> (i & 63)) & 1 != 0;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let (r2, dt) = (self.params.model.r2, self.params.dt);
        let p = &self.p;
        let all = self.predict_free_pairs(on, |i, j| {
            let (i, j) = (i.min(j), i.max(j));
            let (a, b) = (i as usize, j as usize);
            let d = [
                min_image(p.x[b] - p.x[a], l, half),
                min_image(p.y[b] - p.y[a], l, half),
                min_image(p.z[b] - p.z[a], l, half),
            ];
            let u = [p.vx[b] - p.vx[a], p.vy[b] - p.vy[a], p.vz[b] - p.vz[a]];
            predict(d, u, r2, dt, s).map(|due| Reverse((due, i, j, 0, 0)))
        });
        self.fresh_queue(ev, all);
    }

    /// The queue from a full set of predictions made at the current step.
    fn fresh_queue(&self, ev: &mut Event, all: Vec<Due>) {
        let s = self.step;
        // Horizons twice the steps apart in which the fastest particle can
        // cross half the skin: no build comes sooner.
        let vmax = self.v2max.sqrt();
        let span = if vmax > 0.0 {
            (self.params.skin / vmax / self.params.dt).clamp(1.0, 1e15) as u64
        } else {
            u64::MAX
        };
        ev.queue = Queue::fresh(all, s, span);
    }

    /// One step of the event engine (see the module docs). Returns false
    /// when the automatic choice has gone back to the stepped engine at a
    /// list build in this step: the step is then finished by the stepped
    /// force pass (positions written out, the list built, `step` advanced).
    pub(super) fn event_step(&mut self, stride: u64, friction: bool) -> Result<bool, MdError> {
        use std::time::Instant;
        let mut ev = self.event.take().expect("event mode");
        let t0 = Instant::now();
        let s1 = self.step + stride;
        let h = self.cur_dt;
        let m = self.params.model.mass;
        let hk = 0.5 * h / m;
        // 1. The first half-kick and the drift of the particles in contact.
        {
            let b = self.simbox;
            for &i in &ev.active {
                let i = i as usize;
                let hp = &mut ev.hot[i];
                let f = hp.force;
                for (k, fk) in f.iter().enumerate() {
                    hp.v[k] += hk * fk;
                    hp.x[k] = b.wrap(hp.x[k] + hp.v[k] * h);
                }
                hp.stamp = s1;
            }
        }
        // The drift's fastest speed, as the stepped engine measures it.
        self.v2max = Self::event_v2max(&mut ev);
        let t1 = Instant::now();
        // 2. The list.
        let (rebuilt, ended) = match self.event_list_step(&mut ev, s1, h, friction) {
            Ok(ListStep::Kept) => (false, Vec::new()),
            Ok(ListStep::Rebuilt(ended)) => (true, ended),
            Ok(ListStep::Left) => {
                self.event_steps -= 1;
                self.timings.drift += (t1 - t0).as_secs_f64();
                self.timings.rebuild += t1.elapsed().as_secs_f64();
                return Ok(false);
            }
            Err(e) => {
                self.event = Some(ev);
                return Err(e);
            }
        };
        let t2 = Instant::now();
        // 3. The contacts at s1.
        let mut retry = Vec::new();
        // Pairs that crossed r2 in this step's drift (module `turn`).
        let mut edges: Vec<(u32, u32)> = Vec::new();
        let old_active = if rebuilt {
            self.event_full_scan(&mut ev)?;
            self.collisions += self.entered_in_drift(&ev);
            Self::event_gather(&mut ev);
            self.rehold_ended(&mut ev, s1, &ended, friction);
            edges = self.near_edge(&ev.contacts);
            Vec::new()
        } else {
            match self.event_contacts(&mut ev, s1, friction, &mut edges, &mut retry) {
                Ok(a) => a,
                Err(e) => {
                    self.event = Some(ev);
                    return Err(e);
                }
            }
        };
        // 4-5. The end of the step.
        let t3 = self.event_close(&mut ev, s1, friction, (old_active, &edges, retry), rebuilt);
        self.last.contacts = ev.contacts.len();
        self.last.list_pairs = ev.nbr.len() / 2;
        self.event = Some(ev);
        self.next_dt_level();
        self.add_timings([t0, t1, t2, t3, Instant::now()]);
        Ok(true)
    }

    /// Step 2 of [`Engine::event_step`]: the list, rebuilt when some
    /// particle may have moved skin / 2 (the step's counters move on here).
    fn event_list_step(
        &mut self,
        ev: &mut Event,
        s1: u64,
        h: f64,
        friction: bool,
    ) -> Result<ListStep, MdError> {
        // 2. The list: rebuilt when some particle may have moved skin / 2.
        let half_skin = 0.5 * self.params.skin;
        self.last.rebuilt = false;
        self.step = s1;
        self.n_steps += 1;
        self.event_steps += 1;
        let reach = self.v2max.sqrt() * h;
        self.list.disp_bound += reach;
        ev.sweep += reach;
        // The particles in contact in this step's drift have moved by their
        // changed velocities: their bound is the sweep's growth.
        for &i in &ev.active {
            ev.touched_max = ev.touched_max.max(ev.hot[i as usize].disp);
        }
        let touched = ev.touched_max + (ev.sweep - ev.sweep_check);
        if s1 >= ev.free_until || touched.is_nan() || touched > half_skin {
            let (d, until) = self.event_check_displacement(ev, half_skin);
            ev.free_until = until;
            ev.sweep_check = ev.sweep;
            ev.touched_max = 0.0;
            // The bound is not tightened to `d` here: these checks come on
            // the event engine's own schedule, which a restore starts
            // afresh, and the bound is saved with the state (md 0.5.4).
            if !d.is_finite() {
                self.write_back(ev);
                return Err(self.non_finite(s1));
            }
            if d > half_skin {
                // Holds end at a build (it renumbers the particles): the
                // pairs still touching are found by the build's scan, and
                // held again after it (by their ids).
                let touching = self.end_holds(ev, s1, false);
                let ended_ids: Vec<[u32; 2]> = touching
                    .iter()
                    .map(|&(i, j)| [self.p.id[i as usize], self.p.id[j as usize]])
                    .collect();
                // The contacts that ended in this drift, before the build
                // renumbers the particles.
                let ended = self.near_edge(&ev.contacts);
                self.apply_event_kinks(ev, &ended, friction);
                self.materialise_all(ev);
                self.rebuild();
                self.last.rebuilt = true;
                if self.params.engine == super::EngineMode::Auto
                    && ev.contacts.len() as f64 > LEAVE_EVENT * self.p.len() as f64
                {
                    // Back to the stepped engine for the rest of the step.
                    return Ok(ListStep::Left);
                }
                // The build may have reordered the particles.
                self.fill_hot(&mut ev.hot, |_| s1);
                self.build_neighbours(ev);
                // Everyone at the build position; the fastest sets the
                // free horizon.
                ev.hot.iter_mut().for_each(|h| h.disp = 0.0);
                let vmax = self.v2max.sqrt();
                ev.free_until = if vmax > 0.0 {
                    s1 + ((half_skin - 1e-9) / vmax / self.params.dt)
                        .floor()
                        .min(1e15) as u64
                } else {
                    u64::MAX
                };
                ev.touched_max = 0.0;
                ev.sweep_check = ev.sweep;
                return Ok(ListStep::Rebuilt(ended_ids));
            }
        }
        Ok(ListStep::Kept)
    }

    /// The holds at the start of a step's contact search: released when
    /// their stamp has come; all ended (on their paths, as stepped contacts
    /// from now) if some speed has passed the bound their isolation
    /// assumed. Returns the pairs so ended that still touch.
    fn settle_holds(&mut self, ev: &mut Event, s1: u64) -> Vec<(u32, u32)> {
        let mut unheld = Vec::new();
        if !ev.held.is_empty() {
            if self.v2max.sqrt() > ev.v_cap_min {
                ev.counts.speed_bound += ev.held.len() as u64;
                unheld = self.end_holds(ev, s1, true);
                for &(i, j) in &unheld {
                    self.repredict_around(ev, i, s1);
                    self.repredict_around(ev, j, s1);
                }
            } else {
                self.release_holds(ev, s1);
            }
        }
        unheld
    }

    /// Step 3 of [`Engine::event_step`] between list builds: the last
    /// step's contacts measured again, the neighbours of the particles in
    /// contact whose wake has come, the predictions come due (new contacts
    /// of free pairs held whole where they can be, module `held`); the
    /// contacts settled and gathered. Returns the old active set.
    fn event_contacts(
        &mut self,
        ev: &mut Event,
        s1: u64,
        friction: bool,
        edges: &mut Vec<(u32, u32)>,
        retry: &mut Vec<(u32, u32)>,
    ) -> Result<Vec<u32>, MdError> {
        let limit = due_limit(ev.sweep);
        let r2 = self.params.model.r2;
        let mut cs: Vec<(Contact, [u32; 2])> = Vec::with_capacity(ev.contacts.len() + 16);
        let mut fresh: Vec<(Contact, [u32; 2])> = Vec::new();
        let unheld = self.settle_holds(ev, s1);
        let mut checked = 0;
        // (a) The last step's contacts, measured again.
        let (old_cs, old_ck) = (std::mem::take(&mut ev.contacts), std::mem::take(&mut ev.ck));
        for (c, &kk) in old_cs.iter().zip(&old_ck) {
            checked += 1;
            match self.measure(ev, c.i, c.j, s1) {
                Ok((_, Some(nc))) => cs.push((nc, kk)),
                Ok((r, None)) => {
                    Self::release(ev, c, kk, r, r2);
                    edges.push((c.i, c.j));
                }
                Err(e) => return Err(e),
            }
        }
        // The contacts that ended: the impulse their last half-cell
        // missed, before anything reads their velocities.
        self.apply_event_kinks(ev, edges, friction);
        edges.clear();
        // (b) The other neighbours of the particles in contact whose
        // wake has come, scanned only when the particle's bound says one
        // may have.
        for a in 0..ev.active.len() {
            let i = ev.active[a];
            if ev.hot[i as usize].pmin > limit {
                continue;
            }
            let (k0, k1) = (
                ev.nbr_start[i as usize] as usize,
                ev.nbr_start[i as usize + 1] as usize,
            );
            let mut m = f32::INFINITY;
            for k in k0..k1 {
                let w = ev.wake[k];
                if w > limit {
                    m = m.min(w);
                    continue;
                }
                let j = ev.nbr[k];
                if ev.hot[j as usize].held {
                    // Measured after its release (module `held`).
                    m = m.min(w);
                    continue;
                }
                checked += 1;
                match self.measure(ev, i.min(j), i.max(j), s1) {
                    Ok((_, Some(c))) => {
                        let back = Self::entry(ev, j, i);
                        let kk = if i < j {
                            [k as u32, back]
                        } else {
                            [back, k as u32]
                        };
                        Self::hold(ev, kk);
                        fresh.push((c, kk));
                        self.collisions += 1;
                    }
                    Ok((r, None)) => {
                        let w = wake_at(ev.sweep, r, r2);
                        ev.wake[k] = w;
                        m = m.min(w);
                    }
                    Err(e) => return Err(e),
                }
            }
            ev.hot[i as usize].pmin = m;
        }
        let cand = Self::due_pairs(ev, s1);
        self.new_contacts(ev, s1, friction, (&cand, &unheld), &mut fresh, retry)?;
        self.last.pairs_checked = checked + cand.len();
        edges.extend(fresh.iter().map(|(c, _)| (c.i, c.j)));
        Self::merge_contacts(ev, cs, fresh);
        Ok(Self::event_gather(ev))
    }

    /// The pairs whose predicted approach has come due by step `s1`, less
    /// the stale ones, sorted.
    fn due_pairs(ev: &mut Event, s1: u64) -> Vec<(u32, u32)> {
        let mut cand: Vec<(u32, u32)> = Vec::new();
        ev.queue.reach(s1, &ev.hot);
        while let Some(&Reverse((due, i, j, ei, ej))) = ev.queue.near.peek() {
            if due > s1 {
                break;
            }
            ev.queue.near.pop();
            ev.popped += 1;
            let (iu, ju) = (i as usize, j as usize);
            if ev.hot[iu].epoch != ei
                || ev.hot[ju].epoch != ej
                || ev.hot[iu].active
                || ev.hot[ju].active
            {
                ev.stale += 1;
                continue;
            }
            cand.push((i, j));
        }
        cand.sort_unstable();
        cand.dedup();
        cand
    }

    /// The due pairs (and the pairs whose hold ended still touching)
    /// measured: those inside r2 become contacts, stepped or, where they can
    /// be, held whole; the rest are predicted again (`retry`).
    fn new_contacts(
        &mut self,
        ev: &mut Event,
        s1: u64,
        friction: bool,
        (cand, unheld): (&[Pair], &[Pair]),
        fresh: &mut Vec<(Contact, [u32; 2])>,
        retry: &mut Vec<(u32, u32)>,
    ) -> Result<(), MdError> {
        let mut free_fresh: Vec<Contact> = Vec::new();
        for &(i, j) in cand {
            match self.measure(ev, i, j, s1) {
                Ok((_, Some(c))) => free_fresh.push(c),
                Ok((_, None)) => retry.push((i, j)),
                Err(e) => return Err(e),
            }
        }
        self.collisions += free_fresh.len() as u64;
        let mut stepped_new = Vec::with_capacity(free_fresh.len() + unheld.len());
        for &(i, j) in unheld {
            match self.measure(ev, i, j, s1) {
                Ok((_, Some(c))) => stepped_new.push(c),
                Ok((_, None)) => {}
                Err(e) => return Err(e),
            }
        }
        // A new contact of two free particles in no other contact of
        // this step is held whole if it is isolated (module `held`).
        let exact = self.params.collisions == super::Collisions::Exact;
        let single = |p: u32, fresh: &[(Contact, [u32; 2])], ff: &[Contact]| {
            fresh.iter().filter(|(c, _)| c.i == p || c.j == p).count()
                + ff.iter().filter(|c| c.i == p || c.j == p).count()
                == 1
        };
        // Holds beside a new hold that it ended still touching.
        let mut beside = Vec::new();
        for c in &free_fresh {
            let lone = exact && single(c.i, fresh, &free_fresh) && single(c.j, fresh, &free_fresh);
            if lone {
                let rec = self.held_record(ev, c.i, c.j, s1, friction);
                if self.try_hold(ev, rec, true, Some(&mut beside)) {
                    continue;
                }
            } else if exact {
                ev.counts.clustered += 1;
            }
            stepped_new.push(*c);
        }
        for (i, j) in beside {
            match self.measure(ev, i, j, s1) {
                Ok((_, Some(c))) => stepped_new.push(c),
                Ok((_, None)) => {}
                Err(e) => return Err(e),
            }
        }
        // A free neighbour of a held pair that now enters a contact may
        // bend its flight towards the pair: the hold is checked again; so
        // are the holds beside a hold that this ends still touching (holds
        // may be neighbours since md 0.5.4), until none ends.
        let mut entering: Vec<u32> = fresh
            .iter()
            .flat_map(|(c, _)| [c.i, c.j])
            .chain(stepped_new.iter().flat_map(|c| [c.i, c.j]))
            .collect();
        while exact && !ev.held.is_empty() && !entering.is_empty() {
            let mut next = Vec::new();
            for (i, j) in self.recheck_holds(ev, &entering, s1) {
                match self.measure(ev, i, j, s1) {
                    Ok((_, Some(c))) => {
                        stepped_new.push(c);
                        next.extend([i, j]);
                    }
                    Ok((_, None)) => {}
                    Err(e) => return Err(e),
                }
            }
            entering = next;
        }
        for c in stepped_new {
            let kk = [Self::entry(ev, c.i, c.j), Self::entry(ev, c.j, c.i)];
            Self::hold(ev, kk);
            fresh.push((c, kk));
        }
        Ok(())
    }

    /// Steps 4 and 5 of [`Engine::event_step`]: the flights of new
    /// contacts written out, the kinks, the second half-kick and the
    /// friction; epochs, packed velocities and new predictions.
    fn event_close(
        &mut self,
        ev: &mut Event,
        s1: u64,
        friction: bool,
        (old_active, edges, retry): (Vec<u32>, &[Pair], Vec<Pair>),
        rebuilt: bool,
    ) -> std::time::Instant {
        // Particles that start a contact have their flights written out.
        {
            let b = self.simbox;
            let dt = self.params.dt;
            for &i in &ev.active {
                let hp = &mut ev.hot[i as usize];
                if hp.stamp != s1 {
                    let t = (s1 - hp.stamp) as f64 * dt;
                    for k in 0..3 {
                        hp.x[k] = b.wrap(hp.x[k] + hp.v[k] * t);
                    }
                    hp.stamp = s1;
                }
            }
        }
        self.apply_event_kinks(ev, edges, friction);
        let t3 = std::time::Instant::now();
        // 4. The second half-kick and the friction, in the scheme's order.
        self.event_close_step(ev, friction);
        // Every velocity this step changed belongs to a particle in contact
        // before or after it: their epochs move on. A particle that has left
        // contact keeps its velocity until its next contact: it goes into
        // the packed arrays now, once, and the particles in contact stay
        // marked (see [`Event`]).
        for &i in old_active.iter().chain(&ev.active) {
            let h = &mut ev.hot[i as usize];
            h.epoch = h.epoch.wrapping_add(1);
        }
        {
            let p = &mut self.p;
            for &i in &old_active {
                let (iu, h) = (i as usize, &ev.hot[i as usize]);
                if !h.active {
                    if let Some(s) = &mut ev.sums
                        && !s.replace([p.vx[iu], p.vy[iu], p.vz[iu]], h.v)
                    {
                        ev.sums = None;
                    }
                    (p.vx[iu], p.vy[iu], p.vz[iu]) = (h.v[0], h.v[1], h.v[2]);
                    ev.v_moved[iu >> 6] &= !(1 << (i & 63));
                }
            }
        }
        for a in 0..ev.active.len() {
            Self::mark_moved(&mut ev.v_moved, ev.active[a]);
        }
        // 5. New predictions for the pairs whose particles fly freely now.
        if rebuilt {
            self.predict_all_built(ev);
            Self::fill_speeds(ev);
        } else {
            for &i in &old_active {
                ev.hot[i as usize].was = true;
            }
            for &i in &old_active {
                if ev.hot[i as usize].active {
                    continue;
                }
                ev.speeds.push((
                    Self::v2_of(ev, i as usize).to_bits(),
                    i,
                    ev.hot[i as usize].epoch,
                ));
                for k in ev.nbr_start[i as usize]..ev.nbr_start[i as usize + 1] {
                    let j = ev.nbr[k as usize];
                    if ev.hot[j as usize].active {
                        continue;
                    }
                    // A pair of two particles that both left contact: once.
                    if j < i && ev.hot[j as usize].was {
                        continue;
                    }
                    self.push_prediction(ev, i, j, s1);
                }
            }
            for &i in &old_active {
                ev.hot[i as usize].was = false;
            }
            for (i, j) in retry {
                if !ev.hot[i as usize].active && !ev.hot[j as usize].active {
                    self.push_prediction(ev, i, j, s1);
                }
            }
        }
        t3
    }

    /// In the step of a list build, before its second half-kick: the holds
    /// the build ended inside the shell (`ended`, by particle id: the build
    /// renumbers) held again from their solved state now, each if it is in
    /// no other contact and no third particle can reach it. Their velocity
    /// here is the solved one less the half-kick still to come, which is
    /// given back, so the rest of the contact starts from the solved state.
    fn rehold_ended(&mut self, ev: &mut Event, s1: u64, ended: &[[u32; 2]], friction: bool) {
        if ended.is_empty() {
            return;
        }
        let at = indices_of(&self.p.id, ended.iter().flatten().copied().collect());
        let index = |id: u32| {
            at.binary_search_by_key(&id, |&(w, _)| w)
                .ok()
                .map(|q| at[q].1)
        };
        let mut pairs: Vec<(u32, u32)> = ended
            .iter()
            .filter_map(|&[a, b]| {
                let (i, j) = (index(a)?, index(b)?);
                Some((i.min(j), i.max(j)))
            })
            .collect();
        pairs.sort_unstable();
        let hk = 0.5 * self.cur_dt / self.params.model.mass;
        let mut taken = Vec::new();
        for (i, j) in pairs {
            if ev.hot[i as usize].ncont != 1 || ev.hot[j as usize].ncont != 1 {
                continue;
            }
            let mut rec = HeldRecord {
                inside: true,
                ..self.held_record(ev, i, j, s1, friction)
            };
            for (q, p) in [i, j].into_iter().enumerate() {
                let f = ev.hot[p as usize].force;
                for (v, fk) in rec.v[q].iter_mut().zip(f) {
                    *v += hk * fk;
                }
            }
            if self.try_hold(ev, rec, true, None) {
                taken.push((i, j));
            }
        }
        self.drop_held_contacts(ev, &taken);
    }

    /// The contacts of `pairs` (now held) out of the step's contacts and
    /// active set; their list entries measured again after the release.
    fn drop_held_contacts(&self, ev: &mut Event, pairs: &[(u32, u32)]) {
        if pairs.is_empty() {
            return;
        }
        let r2 = self.params.model.r2;
        let contacts = std::mem::take(&mut ev.contacts);
        let ck = std::mem::take(&mut ev.ck);
        for (c, kk) in contacts.into_iter().zip(ck) {
            if pairs.binary_search(&(c.i, c.j)).is_ok() {
                Self::release(ev, &c, kk, c.r, r2);
                for p in [c.i, c.j] {
                    let h = &mut ev.hot[p as usize];
                    h.force = [0.0; 3];
                    h.ncont = 0;
                }
            } else {
                ev.contacts.push(c);
                ev.ck.push(kk);
            }
        }
        let hot = &ev.hot;
        ev.active.retain(|&i| !hot[i as usize].held);
    }

    /// The impulses velocity Verlet misses at the pairs of `pairs` that
    /// crossed r2 in this step's drift (module `turn`), with their
    /// friction: all measured from the current velocities, then applied.
    /// The particles are at the current step.
    fn apply_event_kinks(&mut self, ev: &mut Event, pairs: &[(u32, u32)], friction: bool) {
        if pairs.is_empty() || !self.corrected() {
            return;
        }
        let model = self.params.model;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let h = self.cur_dt;
        let mu = if friction { model.mu } else { 0.0 };
        let mut dv: Vec<(u32, u32, [f64; 3])> = Vec::new();
        let mut removed = 0.0;
        for &(i, j) in pairs {
            let (a, b) = (&ev.hot[i as usize], &ev.hot[j as usize]);
            let d: [f64; 3] = std::array::from_fn(|q| min_image(b.x[q] - a.x[q], l, half));
            let u: [f64; 3] = std::array::from_fn(|q| b.v[q] - a.v[q]);
            if let Some((g, e)) = kink_dv(d, u, h, &model, mu) {
                dv.push((i, j, g));
                removed += e;
            }
        }
        for (i, j, g) in dv {
            for (q, gq) in g.iter().enumerate() {
                ev.hot[i as usize].v[q] -= gq;
                ev.hot[j as usize].v[q] += gq;
            }
        }
        self.w_friction += removed;
    }

    /// The kinks of the contacts that began in a step that has just entered
    /// the event engine (at its list build).
    pub(super) fn event_entry_kinks(&mut self, friction: bool) {
        let mut ev = self.event.take().expect("event mode");
        let e = self.near_edge(&ev.contacts);
        self.apply_event_kinks(&mut ev, &e, friction);
        self.event = Some(ev);
    }

    /// Marks the particles in contact as moved (see [`Event`]), after a
    /// step that has just entered the event engine.
    pub(super) fn mark_active_moved(&mut self) {
        let ev = self.event.as_mut().expect("event mode");
        for a in 0..ev.active.len() {
            Self::mark_moved(&mut ev.v_moved, ev.active[a]);
        }
    }

    /// The contacts of `cs` close enough to r2 to have begun or ended in
    /// this step (by the drift's fastest speed), as pairs.
    fn near_edge(&self, cs: &[Contact]) -> Vec<(u32, u32)> {
        if !self.corrected() {
            return Vec::new();
        }
        let edge = self.params.model.r2 - kink_reach(self.cur_dt, self.v2max.sqrt());
        cs.iter()
            .filter(|c| c.r > edge)
            .map(|c| (c.i, c.j))
            .collect()
    }

    /// The error for a position or velocity that is not finite.
    pub(super) fn non_finite(&self, step: u64) -> MdError {
        let p = &self.p;
        let i = (0..p.len()).find(|&i| {
            ![p.x[i], p.y[i], p.z[i], p.vx[i], p.vy[i], p.vz[i]]
                .iter()
                .all(|v| v.is_finite())
        });
        MdError::NonFinite {
            what: "position or velocity".into(),
            id: i.map(|i| p.id[i]),
            step,
        }
    }
}

/// Two particles, by index.
type Pair = (u32, u32);

/// The engine index of each id of `want` that `ids` holds, as (id, index)
/// sorted by id, by one pass over the ids (a bitset of the wanted ones, so
/// the pass costs a load a particle).
fn indices_of(ids: &[u32], mut want: Vec<u32>) -> Vec<(u32, u32)> {
    want.sort_unstable();
    want.dedup();
    let Some(&max) = want.last() else {
        return Vec::new();
    };
    let mut bits = vec![0u64; max as usize / 64 + 1];
    for &w in &want {
        bits[w as usize >> 6] |= 1 << (w & 63);
    }
    let mut at: Vec<(u32, u32)> = ids
        .iter()
        .enumerate()
        .filter(|&(_, &id)| id <= max && bits[id as usize >> 6] >> (id & 63) & 1 == 1)
        .map(|(k, &id)| (id, k as u32))
        .collect();
    at.sort_unstable();
    at
}

/// What step 2 of an event step did with the list.
enum ListStep {
    Kept,
    /// Rebuilt: the ids of the pairs whose hold the build ended inside the
    /// shell.
    Rebuilt(Vec<[u32; 2]>),
    /// Rebuilt, and the automatic choice went back to the stepped engine.
    Left,
}

/// The automatic choice enters the event engine at a list build when the
/// contacts per particle are below this, and leaves it when they are above
/// [`LEAVE_EVENT`] (a gap, so that it does not go back and forth).
pub(super) const ENTER_EVENT: f64 = 0.01;
pub(super) const LEAVE_EVENT: f64 = 0.03;

#[cfg(test)]
mod tests {
    use super::*;

    /// The predicted step against a scan of the straight flights: never
    /// after the first step inside r2, and at most one step before the
    /// first step inside r2 + MARGIN.
    #[test]
    fn prediction_is_early_by_at_most_a_step() {
        let r2 = 1.1;
        let dt = 0.001;
        let mut found = 0;
        for k in 0..400 {
            let a = k as f64 * 0.37;
            let d = [1.5 + 0.3 * a.sin(), 0.4 * a.cos(), 0.2 * (2.0 * a).sin()];
            let u = [
                -0.3 - 0.2 * a.cos(),
                0.05 * a.sin(),
                -0.07 * (3.0 * a).cos(),
            ];
            let got = predict(d, u, r2, dt, 100);
            let dist = |s: u64| {
                let t = (s - 100) as f64 * dt;
                (0..3)
                    .map(|q| (d[q] + u[q] * t).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            let first_in = (101..20000u64).find(|&s| dist(s) < r2);
            let first_band = (101..20000u64).find(|&s| dist(s) < r2 + MARGIN);
            match (got, first_in) {
                (Some(g), Some(f)) => {
                    assert!(g <= f, "case {k}: predicted {g}, inside at {f}");
                    assert!(g + 1 >= first_band.unwrap(), "case {k}: {g} too early");
                    found += 1;
                }
                (None, Some(f)) => panic!("case {k}: missed, inside at {f}"),
                _ => {}
            }
        }
        assert!(found > 100, "only {found} approaching cases");
        // Separating and already-inside pairs.
        assert_eq!(predict([2.0, 0.0, 0.0], [0.1, 0.0, 0.0], r2, dt, 5), None);
        assert_eq!(
            predict([1.05, 0.0, 0.0], [0.1, 0.0, 0.0], r2, dt, 5),
            Some(6)
        );
        // A miss: passes at distance 1.5.
        assert_eq!(predict([3.0, 1.5, 0.0], [-1.0, 0.0, 0.0], r2, dt, 5), None);
    }
}
