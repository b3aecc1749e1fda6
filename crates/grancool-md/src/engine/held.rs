//! Exact collisions in the event engine (crate docs, "Exact collisions").
//!
//! A contact found between two free particles, each in no other contact,
//! is solved whole at once (module `exact`) when no third particle can
//! reach either of them before the engine next looks at them after its
//! end: the pair is then *held*. Its two flights are the outgoing ones from
//! the contact's end (stamped at the first base step after it), the
//! contact's friction work is counted from its start, and nothing measures
//! the pair until the engine's first step at or after that stamp releases
//! it. Thermo rows, snapshots and checkpoints read a held pair on its
//! solved path at their time. A list build ends every hold (it renumbers
//! the particles; the pair's state on its path becomes a stepped contact),
//! as does a speed above the bound the holds' isolation assumed. In the
//! build's step, the pairs still touching are held again from their solved
//! state (the record found `inside`; since md 0.5.4) where they are in no
//! other contact and isolated, so a build no longer steps the rest of their
//! contacts.
//!
//! Isolation: during the hold either particle stays within r2 / 2 of the
//! pair's centre of mass (plus its outgoing flight's share after the end),
//! whose flight is straight; a third particle k of either's neighbour list
//! must stay farther from the pair's particles than r2 plus their reach
//! plus what k can stray from a straight line in the interval. A free k
//! flies straight until the engine
//! finds it in a contact: it strays only where its flight began after the
//! pair's contact did, (v_cap + |v_k|) times that lag. A k in a stepped
//! contact strays at most (v_cap + |v_k|) T, with v_cap twice the fastest
//! speed in the gas at the start (checked at every step while holds last).
//! A held k (md 0.5.4; before, it refused the hold) is on its outgoing
//! flight from its contact's end, and before it within (its speed bound +
//! |v_k|) times the time to that end of the flight read backwards; its own
//! hold is then checked again with this pair held, and a hold that a check
//! ends still touching has the holds beside it checked again in turn, until
//! none ends. A build's holds held again from inside still refuse a held
//! neighbour.
//! When a free neighbour of a held pair enters a contact, the hold is
//! checked again with that neighbour as one in a stepped contact, and ended
//! on its path at that step if it fails ([`Engine::recheck_holds`]). A
//! particle outside both lists cannot come within r2 before the list's next
//! build.

use grancool_core::{Model, SimBox, min_image};

use crate::exact::{self, Relative};

use super::event::Event;
use super::{Engine, MdError, StateError};

/// A hold as a checkpoint keeps it: the two particles (engine order,
/// i < j), the step at which the contact was found, their flights before
/// it (positions at their stamps, velocities), and the isolation's speed
/// bound. The solve is a pure function of these, so a restored run holds
/// the pair bit for bit as the run that wrote it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldRecord {
    pub i: u32,
    pub j: u32,
    pub found: u64,
    pub x: [[f64; 3]; 2],
    pub v: [[f64; 3]; 2],
    pub stamp: [u64; 2],
    pub v_cap: f64,
    /// The friction of the solve (0 in the elastic relaxation).
    pub mu: f64,
    /// Found inside the shell (a stepped contact taken whole after a list
    /// build): the flights are the pair's state at `found`, and the solve
    /// starts there instead of at the crossing of r2.
    pub inside: bool,
}

/// How the event engine's contacts went (crate docs, "Exact collisions").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CollisionCounts {
    /// Contacts solved whole as one event.
    pub exact: u64,
    /// Contacts integrated by the step: a third particle could reach the
    /// pair, or one of the two was in another contact.
    pub clustered: u64,
    /// Contacts the exact solve refused (μ ≥ 1, or its step control gave up).
    pub refused: u64,
    /// Holds ended on their path before their end: by a list build, by a
    /// speed above the isolation's bound, or by a recheck.
    pub interrupted: u64,
    /// Holds ended because a free neighbour entered a contact and could
    /// then reach the pair (in contact or past it: counted once here).
    pub rechecked: u64,
    /// Holds ended because some particle's speed passed the bound their
    /// isolation assumed (in contact or past it: counted once here).
    pub speed_bound: u64,
    /// Holds a list build ended inside the shell, held again from their
    /// solved state in the build's step (their rest solved whole).
    pub reheld: u64,
}

/// A held pair.
#[derive(Debug, Clone)]
pub(super) struct Held {
    pub(super) rec: HeldRecord,
    /// The model with the record's μ.
    model: Model,
    /// The contact's start (time; for a record found inside, the found
    /// step), the relative position then, the centre of mass then (near i's
    /// image) and its velocity.
    t_c: f64,
    d0: [f64; 3],
    xc: [f64; 3],
    vc: [f64; 3],
    out: Relative,
    path: exact::Path,
    /// The first base step at or after the contact's end.
    pub(super) release: u64,
    /// Bound on either particle's speed while held: |v_c| + u_max / 2.
    pub(super) vbound: f64,
    /// Bound on the relative speed while held: |u0|, more from inside the
    /// shell ([`exact::speed_bound`]).
    u_max: f64,
}

/// A pair's state at one time: positions (unwrapped), velocities, the
/// friction work so far, and whether it is still in contact.
#[derive(Debug, Clone)]
pub(super) struct PairState {
    pub(super) x: [[f64; 3]; 2],
    pub(super) v: [[f64; 3]; 2],
    pub(super) w: f64,
    pub(super) r: f64,
    pub(super) touching: bool,
}

/// A neighbour of a held pair as the isolation check sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Nearby {
    /// A free flight, straight since `since` (time) until the engine finds
    /// the particle in a contact (when the hold is checked again).
    Free { since: f64 },
    /// In a stepped contact (or entering one): its flight may bend at any
    /// time of the hold.
    Moving,
    /// Held itself, its contact ending at `until` (time) with `vbound` its
    /// speed bound: on its outgoing flight from then, before it within
    /// (vbound + |v|) (until − t) of that flight read backwards (md 0.5.4;
    /// before, a held neighbour refused the hold).
    Held { until: f64, vbound: f64 },
}

/// The smallest speed bound the holds' isolation assumed.
fn v_cap_min(held: &[Box<Held>]) -> f64 {
    held.iter().fold(f64::INFINITY, |m, h| m.min(h.rec.v_cap))
}

fn norm(a: &[f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

impl Held {
    /// Solves the contact of a record: the straight flights to the found
    /// step, back along them to |d| = r2, then the contact.
    pub(super) fn solve(
        rec: HeldRecord,
        model: &Model,
        dt: f64,
        simbox: SimBox,
    ) -> Result<Self, exact::Refused> {
        let model = &Model {
            mu: rec.mu,
            ..*model
        };
        let (l, half) = (simbox.l, 0.5 * simbox.l);
        let at = |q: usize| -> [f64; 3] {
            let t = (rec.found - rec.stamp[q]) as f64 * dt;
            std::array::from_fn(|k| rec.x[q][k] + rec.v[q][k] * t)
        };
        let (xi, xj) = (at(0), at(1));
        let d1: [f64; 3] = std::array::from_fn(|k| min_image(xj[k] - xi[k], l, half));
        let (vi, vj) = (rec.v[0], rec.v[1]);
        let u: [f64; 3] = std::array::from_fn(|k| vj[k] - vi[k]);
        if rec.inside {
            return Self::solve_inside(rec, model, dt, (xi, d1), (vi, vj, u));
        }
        // |d1 + u τ| = r2 at the entering root τ_c <= 0 (|d1| < r2).
        let a = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
        let b = d1[0] * u[0] + d1[1] * u[1] + d1[2] * u[2];
        let c = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2] - model.r2 * model.r2;
        let sq = (b * b - a * c).max(0.0).sqrt();
        let tau = if b < 0.0 {
            c / (-b + sq)
        } else {
            (-b - sq) / a
        };
        if tau.is_nan() || tau > 0.0 || !tau.is_finite() {
            return Err(exact::Refused::NotEntering);
        }
        let d0: [f64; 3] = std::array::from_fn(|k| d1[k] + u[k] * tau);
        let (out, path) = exact::contact_path(model, d0, u)?;
        let x0: [f64; 3] = std::array::from_fn(|k| xi[k] + vi[k] * tau);
        let start = (rec.found as f64 * dt + tau, x0, d0);
        Ok(Self::from_solve(
            rec,
            model,
            dt,
            start,
            (vi, vj),
            (out, path),
            a.sqrt(),
        ))
    }

    /// [`Held::solve`] for a record found inside the shell: the contact's
    /// rest from the pair's state at the found step.
    fn solve_inside(
        rec: HeldRecord,
        model: &Model,
        dt: f64,
        (xi, d0): ([f64; 3], [f64; 3]),
        (vi, vj, u): ([f64; 3], [f64; 3], [f64; 3]),
    ) -> Result<Self, exact::Refused> {
        let solved = exact::contact_path_inside(model, d0, u)?;
        let start = (rec.found as f64 * dt, xi, d0);
        let u_max = exact::speed_bound(model, d0, u);
        Ok(Self::from_solve(
            rec,
            model,
            dt,
            start,
            (vi, vj),
            solved,
            u_max,
        ))
    }

    /// A hold from its solve: `start` is the solve's start (time, i's
    /// position, d = x_j − x_i), `v` the two velocities then.
    fn from_solve(
        rec: HeldRecord,
        model: &Model,
        dt: f64,
        (t_c, xi, d0): (f64, [f64; 3], [f64; 3]),
        (vi, vj): ([f64; 3], [f64; 3]),
        (out, path): (Relative, exact::Path),
        u_max: f64,
    ) -> Self {
        let xc: [f64; 3] = std::array::from_fn(|k| xi[k] + 0.5 * d0[k]);
        let vc: [f64; 3] = std::array::from_fn(|k| 0.5 * (vi[k] + vj[k]));
        let t_e = t_c + out.t;
        let release = ((t_e / dt).ceil().max(0.0) as u64).max(rec.found);
        Self {
            rec,
            model: *model,
            t_c,
            d0,
            xc,
            vc,
            out,
            path,
            release,
            vbound: norm(&vc) + 0.5 * u_max,
            u_max,
        }
    }

    /// The contact's start (time).
    pub(super) fn start_time(&self) -> f64 {
        self.t_c
    }

    /// The contact's end (time).
    pub(super) fn t_end(&self) -> f64 {
        self.t_c + self.out.t
    }

    /// The friction work of the whole contact.
    pub(super) fn w_total(&self) -> f64 {
        self.out.w_friction
    }

    /// The pair at time `t` (≥ the contact's start): on its solved path
    /// inside the contact, on the outgoing flights after it.
    pub(super) fn at(&self, t: f64) -> PairState {
        let t_e = self.t_end();
        let (d, u, w, touching) = if t >= t_e {
            let s = t - t_e;
            let d: [f64; 3] = std::array::from_fn(|k| self.out.d[k] + self.out.u[k] * s);
            (d, self.out.u, self.out.w_friction, false)
        } else {
            // From the solve's stored steps: deterministic, so every reader
            // (and a restored run) sees the same state.
            let p = self.path.at(t - self.t_c);
            (p.d, p.u, p.w_friction, true)
        };
        let s = t - self.t_c;
        let cm: [f64; 3] = std::array::from_fn(|k| self.xc[k] + self.vc[k] * s);
        PairState {
            x: [
                std::array::from_fn(|k| cm[k] - 0.5 * d[k]),
                std::array::from_fn(|k| cm[k] + 0.5 * d[k]),
            ],
            v: [
                std::array::from_fn(|k| self.vc[k] - 0.5 * u[k]),
                std::array::from_fn(|k| self.vc[k] + 0.5 * u[k]),
            ],
            w,
            r: norm(&d),
            touching,
        }
    }

    /// Particle q's (0: i, 1: j) position at the contact's start.
    pub(super) fn start_position(&self, q: usize) -> [f64; 3] {
        let sign = if q == 0 { -0.5 } else { 0.5 };
        std::array::from_fn(|k| self.xc[k] + sign * self.d0[k])
    }

    /// Whether no third particle can reach the pair before the engine
    /// releases it: `others` gives each listed neighbour's position at the
    /// found step (on its current straight flight), velocity and state.
    ///
    /// Particle i stays within (u_max / 2)(t − t_c) of its frozen point
    /// X(t) − d0 / 2, which flies straight with the centre of mass (|d − d0|
    /// grows at most as fast as |u| ≤ u_max: the friction only takes energy
    /// from the relative motion, and u_max counts the shell's energy at the
    /// start, none at its edge); j likewise. A neighbour k,
    /// moving at most v_cap, strays from its straight flight at most
    /// (v_cap + |v_k|) times the part of the interval in which it may bend
    /// ([`Nearby`]).
    pub(super) fn isolated(
        &self,
        others: impl Iterator<Item = ([f64; 3], [f64; 3], Nearby)>,
        dt: f64,
        dt_longest: f64,
        simbox: SimBox,
    ) -> bool {
        let model = &self.model;
        let (l, half) = (simbox.l, 0.5 * simbox.l);
        let t_found = self.rec.found as f64 * dt;
        let t_last = self.release as f64 * dt + dt_longest;
        let span = t_last - self.t_c;
        let spread = 0.5 * self.u_max * span;
        let cm: [f64; 3] = std::array::from_fn(|k| self.xc[k] + self.vc[k] * (t_found - self.t_c));
        let frozen: [[f64; 3]; 2] = [
            std::array::from_fn(|k| cm[k] - 0.5 * self.d0[k]),
            std::array::from_fn(|k| cm[k] + 0.5 * self.d0[k]),
        ];
        let (ta, tb) = (self.t_c - t_found, t_last - t_found);
        for (x, v, state) in others {
            let (bends, cap) = match state {
                Nearby::Held { until, vbound } => {
                    ((until - self.t_c).max(0.0), self.rec.v_cap.max(vbound))
                }
                Nearby::Moving => (span, self.rec.v_cap),
                Nearby::Free { since } => ((since - self.t_c).clamp(0.0, span), self.rec.v_cap),
            };
            let w: [f64; 3] = std::array::from_fn(|k| v[k] - self.vc[k]);
            let ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
            let need = model.r2 + spread + (cap + norm(&v)) * bends + 1e-9;
            for f in &frozen {
                let e0: [f64; 3] = std::array::from_fn(|k| min_image(x[k] - f[k], l, half));
                let tau = if ww > 0.0 {
                    (-(e0[0] * w[0] + e0[1] * w[1] + e0[2] * w[2]) / ww).clamp(ta, tb)
                } else {
                    0.0
                };
                let closest = norm(&std::array::from_fn(|k| e0[k] + w[k] * tau));
                if closest.is_nan() || closest <= need {
                    return false;
                }
            }
        }
        true
    }
}

impl Engine {
    /// The collision counts of the event engine so far (zero in the
    /// stepped engine).
    pub fn collision_counts(&self) -> CollisionCounts {
        self.event
            .as_ref()
            .map_or_else(CollisionCounts::default, |e| e.counts)
    }

    /// The held pairs' states at the current step, those still in contact
    /// only.
    pub(super) fn held_in_contact(&self) -> Vec<(&Held, PairState)> {
        let Some(ev) = &self.event else {
            return Vec::new();
        };
        let t = self.step as f64 * self.params.dt;
        // A thermo row reads them several times (energies, moments,
        // contacts): solved once a step.
        let key = (self.step, self.n_steps);
        let mut cache = ev
            .held_cache
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if cache.as_ref().is_none_or(|(k, _)| *k != key) {
            let states = ev.held.iter().map(|h| h.at(t)).collect();
            *cache = Some((key, states));
        }
        let states = cache.as_ref().map_or(&[][..], |(_, s)| s.as_slice());
        ev.held
            .iter()
            .zip(states)
            .filter(|(h, _)| t < h.t_end())
            .map(|(h, st)| (&**h, st.clone()))
            .collect()
    }

    /// Ends every hold at step `s`, in the step's contact search (before
    /// its second half-kick), each as [`Engine::end_hold`]. Returns the
    /// pairs still in contact.
    pub(super) fn end_holds(&mut self, ev: &mut Event, s: u64, free_now: bool) -> Vec<(u32, u32)> {
        let touching = std::mem::take(&mut ev.held)
            .into_iter()
            .filter_map(|h| self.end_hold(ev, h, s, free_now))
            .collect();
        ev.v_cap_min = f64::INFINITY;
        touching
    }

    /// Ends one hold (taken out of `ev.held`) at step `s`: the pair is put
    /// on its path at that time (positions exact at `s`, the friction work
    /// its own so far), a stepped contact from now on if it is still inside
    /// r2. The velocity of such a pair is its path's less the half-kick of
    /// the step's force that the step is still to give it. A pair past its
    /// contact flies freely from `s`, released as at its stamp when
    /// `free_now` (a list build predicts everyone afresh instead). Returns
    /// the pair if it is still in contact.
    pub(super) fn end_hold(
        &mut self,
        ev: &mut Event,
        h: Box<Held>,
        s: u64,
        free_now: bool,
    ) -> Option<(u32, u32)> {
        let t = s as f64 * self.params.dt;
        let b = self.simbox;
        let hk = 0.5 * self.cur_dt / self.params.model.mass;
        let mut st = h.at(t);
        self.w_friction += st.w - h.w_total();
        if st.touching {
            ev.counts.interrupted += 1;
            // The force on j is +F d̂, on i −F d̂.
            let d: [f64; 3] = std::array::from_fn(|k| st.x[1][k] - st.x[0][k]);
            let g = hk * self.params.model.force(st.r) / st.r;
            for (k, dk) in d.iter().enumerate() {
                st.v[0][k] += g * dk;
                st.v[1][k] -= g * dk;
            }
        }
        for (q, p) in [h.rec.i, h.rec.j].into_iter().enumerate() {
            let hp = &mut ev.hot[p as usize];
            hp.x = st.x[q].map(|c| b.wrap(c));
            hp.v = st.v[q];
            hp.stamp = s;
            hp.held = false;
            hp.epoch = hp.epoch.wrapping_add(1);
            Self::mark_moved(&mut ev.v_moved, p);
        }
        if st.touching {
            Some((h.rec.i, h.rec.j))
        } else {
            if free_now {
                self.fly_free(ev, &[h], s);
            }
            None
        }
    }

    /// The longest step the engine may take (the isolation's look-ahead
    /// past a hold's release).
    fn longest_step(&self) -> f64 {
        self.params.dt * self.params.dt_rule.map_or(1, |r| r.max_stride) as f64
    }

    /// The holds that a particle now entering a contact (`entering`, free
    /// until this step) could reach, checked again with it as a particle in
    /// a stepped contact ([`Nearby::Moving`]); those that fail are ended at
    /// `s` ([`Engine::end_hold`]). Called in the contact search of the step
    /// that found the contacts, so the particle's flight was straight until
    /// then. Returns the ended pairs still touching.
    pub(super) fn recheck_holds(
        &mut self,
        ev: &mut Event,
        entering: &[u32],
        s: u64,
    ) -> Vec<(u32, u32)> {
        let moving: Vec<(u32, Option<Nearby>)> = entering
            .iter()
            .filter(|&&k| !(ev.hot[k as usize].held || ev.hot[k as usize].active))
            .map(|&k| (k, None))
            .collect();
        self.recheck_beside(ev, &moving, s)
    }

    /// [`Engine::recheck_holds`] for particles that now bend their flights
    /// in the way `Some` names (a new hold's pair), `None` as in a stepped
    /// contact ([`Nearby::Moving`]); the other holds they may reach checked
    /// again. Ended pairs still touching are returned.
    fn recheck_beside(
        &mut self,
        ev: &mut Event,
        entering: &[(u32, Option<Nearby>)],
        s: u64,
    ) -> Vec<(u32, u32)> {
        if ev.held.is_empty() {
            return Vec::new();
        }
        let longest = self.longest_step();
        let mut fail: Vec<usize> = Vec::new();
        for &(k, how) in entering {
            let ku = k as usize;
            for e in ev.nbr_start[ku]..ev.nbr_start[ku + 1] {
                let q = ev.nbr[e as usize];
                if !ev.hot[q as usize].held {
                    continue;
                }
                let Some(at) = ev.held.iter().position(|h| h.rec.i == q || h.rec.j == q) else {
                    continue;
                };
                if fail.contains(&at) {
                    continue;
                }
                let h = &ev.held[at];
                if h.rec.i == k || h.rec.j == k {
                    continue;
                }
                let x = self.pos_at(ev, ku, h.rec.found);
                let me = std::iter::once((x, ev.hot[ku].v, how.unwrap_or(Nearby::Moving)));
                if !h.isolated(me, self.params.dt, longest, self.simbox) {
                    fail.push(at);
                }
            }
        }
        if fail.is_empty() {
            return Vec::new();
        }
        fail.sort_unstable();
        let mut ended = Vec::with_capacity(fail.len());
        let mut keep = Vec::with_capacity(ev.held.len());
        for (at, h) in std::mem::take(&mut ev.held).into_iter().enumerate() {
            if fail.binary_search(&at).is_ok() {
                ended.push(h);
            } else {
                keep.push(h);
            }
        }
        ev.held = keep;
        ev.counts.rechecked += ended.len() as u64;
        ev.v_cap_min = v_cap_min(&ev.held);
        let touching: Vec<(u32, u32)> = ended
            .into_iter()
            .filter_map(|h| self.end_hold(ev, h, s, true))
            .collect();
        for &(i, j) in &touching {
            self.repredict_around(ev, i, s);
            self.repredict_around(ev, j, s);
        }
        touching
    }

    /// Holds the pair of `rec` if its contact solves and no third particle
    /// can reach it (`check`; a restored hold was checked by the run that
    /// wrote it); returns whether it did. With `beside`, a held neighbour
    /// counts by its own hold's bound (and that hold is checked again with
    /// this pair held: the pairs of those it ends still touching are pushed
    /// to `beside`); without, a held neighbour refuses the hold.
    pub(super) fn try_hold(
        &mut self,
        ev: &mut Event,
        rec: HeldRecord,
        check: bool,
        beside: Option<&mut Vec<(u32, u32)>>,
    ) -> bool {
        let model = self.params.model;
        let Ok(held) = Held::solve(rec, &model, self.params.dt, self.simbox) else {
            ev.counts.refused += 1;
            return false;
        };
        if check {
            let longest = self.longest_step();
            let s = rec.found;
            let others = [rec.i, rec.j].into_iter().flat_map(|p| {
                let (k0, k1) = (
                    ev.nbr_start[p as usize] as usize,
                    ev.nbr_start[p as usize + 1] as usize,
                );
                ev.nbr[k0..k1].iter().copied()
            });
            let ev_ref = &*ev;
            let dt = self.params.dt;
            let others = others.filter(|&k| k != rec.i && k != rec.j).map(|k| {
                let hk = &ev_ref.hot[k as usize];
                let state = if hk.held {
                    Self::held_nearby(ev_ref, k)
                } else if hk.active {
                    Nearby::Moving
                } else {
                    Nearby::Free {
                        since: hk.stamp as f64 * dt,
                    }
                };
                (self.pos_at(ev_ref, k as usize, s), hk.v, state)
            });
            // Gathered before the checks: the neighbours' flights are cache
            // misses at N = 400000, and loaded apart they overlap.
            let others: Vec<_> = others.collect();
            let refused =
                beside.is_none() && others.iter().any(|o| matches!(o.2, Nearby::Held { .. }));
            if refused || !held.isolated(others.into_iter(), self.params.dt, longest, self.simbox) {
                ev.counts.clustered += 1;
                return false;
            }
        }
        // The outgoing flights, stamped at the release step.
        let st = held.at(held.release as f64 * self.params.dt);
        let b = self.simbox;
        for (q, p) in [rec.i, rec.j].into_iter().enumerate() {
            let hp = &mut ev.hot[p as usize];
            hp.x = st.x[q].map(|c| b.wrap(c));
            hp.v = st.v[q];
            hp.stamp = held.release;
            hp.held = true;
            hp.active = false;
            hp.epoch = hp.epoch.wrapping_add(1);
            Self::mark_moved(&mut ev.v_moved, p);
        }
        ev.v_cap_min = ev.v_cap_min.min(rec.v_cap);
        // A restored hold's friction is in the state's count already.
        if check {
            self.w_friction += held.w_total();
            if rec.inside {
                ev.counts.reheld += 1;
            } else {
                ev.counts.exact += 1;
            }
        }
        self.cover_hold(ev, &held);
        ev.held.push(Box::new(held));
        if check && let Some(out) = beside {
            // The holds beside it took this pair for free flights.
            let me = [rec.i, rec.j].map(|p| (p, Some(Self::held_nearby(ev, p))));
            let ended = self.recheck_beside(ev, &me, rec.found);
            out.extend(ended);
        }
        true
    }

    /// A held particle as a neighbour's isolation sees it: its hold's end
    /// and speed bound.
    fn held_nearby(ev: &Event, p: u32) -> Nearby {
        ev.held
            .iter()
            .find(|h| h.rec.i == p || h.rec.j == p)
            .map_or(Nearby::Moving, |h| Nearby::Held {
                until: h.t_end(),
                vbound: h.vbound,
            })
    }

    /// The record of a hold of (i, j) found at step `s`, from their current
    /// flights.
    pub(super) fn held_record(
        &self,
        ev: &Event,
        i: u32,
        j: u32,
        s: u64,
        friction: bool,
    ) -> HeldRecord {
        let (a, b) = (&ev.hot[i as usize], &ev.hot[j as usize]);
        HeldRecord {
            i,
            j,
            found: s,
            x: [a.x, b.x],
            v: [a.v, b.v],
            stamp: [a.stamp, b.stamp],
            v_cap: 2.0 * self.v2max.sqrt(),
            mu: if friction { self.params.model.mu } else { 0.0 },
            inside: false,
        }
    }

    /// Releases the holds whose stamp has come by step `s`: the pair flies
    /// freely from now on (its velocities go to the packed arrays) and is
    /// predicted against its neighbours.
    pub(super) fn release_holds(&mut self, ev: &mut Event, s: u64) {
        if ev.held.iter().all(|h| h.release > s) {
            return;
        }
        let (due, keep): (Vec<Box<Held>>, Vec<Box<Held>>) = std::mem::take(&mut ev.held)
            .into_iter()
            .partition(|h| h.release <= s);
        ev.held = keep;
        ev.v_cap_min = v_cap_min(&ev.held);
        for h in &due {
            for p in [h.rec.i, h.rec.j] {
                let hp = &mut ev.hot[p as usize];
                hp.held = false;
                hp.epoch = hp.epoch.wrapping_add(1);
            }
        }
        self.fly_free(ev, &due, s);
    }

    /// The pairs of `holds`, no longer held, fly freely from step `s`:
    /// their velocities go to the packed arrays and they are predicted
    /// against their free neighbours.
    fn fly_free(&mut self, ev: &mut Event, holds: &[Box<Held>], s: u64) {
        for h in holds {
            // Both particles' neighbours' flags first, in one pass of
            // independent loads: each is a cache miss at N = 400000, and
            // interleaved with the predictions they came one after another.
            let mut free = [0u64; 2];
            let mut old = [[0.0; 3]; 2];
            for (q, p) in [h.rec.i, h.rec.j].into_iter().enumerate() {
                let pu = p as usize;
                old[q] = [self.p.vx[pu], self.p.vy[pu], self.p.vz[pu]];
                let (k0, k1) = (ev.nbr_start[pu] as usize, ev.nbr_start[pu + 1] as usize);
                for (b, &o) in ev.nbr[k0..k1.min(k0 + 64)].iter().enumerate() {
                    free[q] |= u64::from(ev.hot[o as usize].flies_free()) << b;
                }
            }
            for (q, p) in [h.rec.i, h.rec.j].into_iter().enumerate() {
                let pu = p as usize;
                let v = ev.hot[pu].v;
                if let Some(s) = &mut ev.sums
                    && !s.replace(old[q], v)
                {
                    ev.sums = None;
                }
                (self.p.vx[pu], self.p.vy[pu], self.p.vz[pu]) = (v[0], v[1], v[2]);
                ev.v_moved[pu >> 6] &= !(1 << (p & 63));
                let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                ev.speeds.push((v2.to_bits(), p, ev.hot[pu].epoch));
                let k0 = ev.nbr_start[pu];
                for k in k0..ev.nbr_start[pu + 1] {
                    let o = ev.nbr[k as usize];
                    let b = k - k0;
                    let is_free = if b < 64 {
                        free[q] >> b & 1 == 1
                    } else {
                        ev.hot[o as usize].flies_free()
                    };
                    // The pair itself: once, from its lower particle.
                    if !is_free || (o == h.rec.i && p == h.rec.j) {
                        continue;
                    }
                    self.push_prediction(ev, p, o, s);
                }
            }
        }
    }

    /// The holds to restore with a state: their records, the particles'
    /// flights set back to those before the contact.
    pub(super) fn restore_holds(
        &mut self,
        ev: &mut Event,
        recs: &[HeldRecord],
    ) -> Result<(), MdError> {
        for rec in recs {
            let n = ev.hot.len() as u32;
            if rec.i >= n || rec.j >= n || rec.i == rec.j {
                return Err(StateError::HeldPairIndex {
                    i: rec.i,
                    j: rec.j,
                    n,
                }
                .into());
            }
            for (q, p) in [rec.i, rec.j].into_iter().enumerate() {
                let hp = &mut ev.hot[p as usize];
                hp.x = rec.x[q];
                hp.v = rec.v[q];
                hp.stamp = rec.stamp[q];
            }
            if !self.try_hold(ev, *rec, false, None) {
                return Err(StateError::HeldPairUnsolved { i: rec.i, j: rec.j }.into());
            }
        }
        Ok(())
    }
}

impl Engine {
    /// Particle `p`, free again at step `s` after a hold ended: its speed
    /// into the heap and its pairs with free neighbours predicted.
    pub(super) fn repredict_around(&self, ev: &mut Event, p: u32, s: u64) {
        let pu = p as usize;
        let v = ev.hot[pu].v;
        let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        ev.speeds.push((v2.to_bits(), p, ev.hot[pu].epoch));
        for k in ev.nbr_start[pu]..ev.nbr_start[pu + 1] {
            let q = ev.nbr[k as usize];
            if ev.hot[q as usize].flies_free() {
                self.push_prediction(ev, p, q, s);
            }
        }
    }
}
