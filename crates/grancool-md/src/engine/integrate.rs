//! Integration: the kicks and the drift, the friction sub-step, the
//! adaptive rule's update, one step.

use std::time::Instant;

use grancool_core::{Particles, SimBox, min_image};
use rayon::prelude::*;

use super::law::contact_friction;
use super::turn::{Kinks, kink_dv, kink_reach};
use super::{Engine, EngineMode, MdError, Scheme, chunks3, max_nan, with_acc};

/// Lanes of the drift's maximum of v²: independent maxima, so that the
/// compiler keeps them in vector registers (SSE2 has a max of f64 but none
/// of u64).
const DRIFT_LANES: usize = 4;

/// Coordinates per group of [`drift_coordinate`].
const DRIFT_GROUP: usize = 8;

/// x += v dt, wrapped into the box, for one coordinate. In groups of
/// [`DRIFT_GROUP`] as vector code: a group's new values are wrapped only if
/// one of them lies outside (0, l), which a step rarely makes happen (a
/// value inside is its own wrap, bit for bit; 0 itself takes the wrap,
/// which turns -0 into +0 as [`SimBox::wrap`] does).
#[inline(never)] // keeps its slices' noalias, so the loop needs no overlap check
fn drift_coordinate(x: &mut [f64], v: &[f64], dt: f64, simbox: SimBox) {
    const G: usize = DRIFT_GROUP;
    let l = simbox.l;
    let v = &v[..x.len()];
    let mut xs = x.chunks_exact_mut(G);
    let mut vs = v.chunks_exact(G);
    for (xc, vc) in (&mut xs).zip(&mut vs) {
        let mut a = [0.0f64; G];
        for q in 0..G {
            a[q] = xc[q] + vc[q] * dt;
        }
        // The group's smallest and largest value, by halving (NaN lands in
        // either or neither: its wrap is NaN too).
        let (mut lo, mut hi) = (a, a);
        let mut w = G / 2;
        while w > 0 {
            for q in 0..w {
                lo[q] = if lo[q + w] < lo[q] { lo[q + w] } else { lo[q] };
                hi[q] = if hi[q + w] > hi[q] { hi[q + w] } else { hi[q] };
            }
            w /= 2;
        }
        if !(lo[0] > 0.0 && hi[0] < l) {
            for a in &mut a {
                *a = simbox.wrap(*a);
            }
        }
        xc.copy_from_slice(&a);
    }
    for (x, &v) in xs.into_remainder().iter_mut().zip(vs.remainder()) {
        *x = simbox.wrap(*x + v * dt);
    }
}

/// The drift of one chunk: x += v dt, wrapped into the box; returns the
/// largest v² (NaN if any speed is not finite). Written so that the
/// compiler vectorises it with the baseline x86-64 instructions: a loop per
/// coordinate, then one for the maximum over groups of [`DRIFT_LANES`]
/// particles, each lane with its own maximum (a compare and select, exact,
/// so the order of the lanes does not matter) and its own flag for a speed
/// that is not finite. The chunk's velocities are read twice, the second
/// time from cache.
fn drift_lane(pc: [&mut [f64]; 3], vc: &[&mut [f64]; 3], dt: f64, simbox: SimBox) -> f64 {
    const W: usize = DRIFT_LANES;
    let [x, y, z] = pc;
    let n = x.len();
    let (vx, vy, vz) = (&vc[0][..n], &vc[1][..n], &vc[2][..n]);
    drift_coordinate(x, vx, dt, simbox);
    drift_coordinate(y, vy, dt, simbox);
    drift_coordinate(z, vz, dt, simbox);
    let mut m = [0.0f64; W];
    // All ones while every v² of the lane is finite (NaN and inf fail `<=`).
    let mut fin = [u64::MAX; W];
    let mut lane = |q: usize, a: f64, b: f64, c: f64| {
        let v2 = a * a + b * b + c * c;
        m[q] = if v2 > m[q] { v2 } else { m[q] };
        fin[q] &= u64::from(v2 <= f64::MAX).wrapping_neg();
    };
    let groups = vx
        .chunks_exact(W)
        .zip(vy.chunks_exact(W))
        .zip(vz.chunks_exact(W));
    for ((a, b), c) in groups {
        for q in 0..W {
            lane(q, a[q], b[q], c[q]);
        }
    }
    for k in n / W * W..n {
        lane(0, vx[k], vy[k], vz[k]);
    }
    if fin.contains(&0) {
        return f64::NAN;
    }
    m.into_iter().fold(0.0, f64::max)
}

/// The half-kick of one chunk's contacted particles (its force records,
/// particle indices from `lo`): v += h F.
fn kick_lane(vc: &mut [&mut [f64]; 3], force: &[(u32, [f64; 3])], lo: usize, h: f64) {
    let [vx, vy, vz] = vc;
    let n = vx.len();
    // One length for the three, so one bounds check a particle.
    let (vy, vz) = (&mut vy[..n], &mut vz[..n]);
    for (i, f) in force {
        let k = *i as usize - lo;
        vx[k] += h * f[0];
        vy[k] += h * f[1];
        vz[k] += h * f[2];
    }
}

impl Engine {
    /// The first half-kick (forces of the last force pass) fused with the
    /// drift; returns the largest squared speed of the drift (NaN if any
    /// velocity is not finite).
    pub(super) fn kick_drift(&mut self) -> f64 {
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
            .map(|(ch, (pc, mut vc))| {
                kick_lane(&mut vc, &force[ch], ch * cl, h);
                drift_lane(pc, &vc, dt, simbox)
            })
            .collect();
        let [a, b, c] = pos;
        (*x, *y, *z) = (a, b, c);
        let [a, b, c] = vel;
        (*vx, *vy, *vz) = (a, b, c);
        parts.into_iter().fold(0.0, max_nan)
    }

    /// The second half-kick alone (HalfStep scheme).
    pub(super) fn kick(&mut self) {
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
            .for_each(|(ch, mut vc)| kick_lane(&mut vc, &force[ch], ch * cl, h));
        let [a, b, c] = vel;
        (self.p.vx, self.p.vy, self.p.vz) = (a, b, c);
    }

    /// The friction sub-step over time `h`; returns the kinetic energy removed.
    pub(super) fn friction(&mut self, h: f64) -> f64 {
        let cl = self.chunk;
        let mu = self.params.model.mu;
        self.last.stuck = 0;
        if mu == 0.0 || self.rec.contacts.iter().all(Vec::is_empty) {
            return 0.0;
        }
        let m = self.params.model.mass;
        let (vx, vy, vz) = (&self.p.vx[..], &self.p.vy[..], &self.p.vz[..]);
        let ncont = &self.ncont[..];
        // The split scheme's turning steps (module `turn`).
        let turn = self.corrected() && self.params.scheme == Scheme::Split;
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
                    let isolated = ncont[i] == 1 && ncont[j] == 1;
                    let fr = contact_friction(
                        vr,
                        c.n,
                        c.f,
                        m,
                        mu,
                        h,
                        ncont[i] + ncont[j],
                        turn && isolated,
                    );
                    stuck += fr.stuck;
                    fr.w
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
        let lanes = chunks3(&mut vel, cl);
        let de: Vec<f64> = lanes
            .into_par_iter()
            .enumerate()
            .map(|(ch, vc)| {
                with_acc(vc[0].len(), |acc| {
                    rec.gather(ch, acc, None, None, |c, k| rec.impulse[c][k]);
                    let lo = ch * cl;
                    let [vx, vy, vz] = vc;
                    let m = acc.len();
                    let (vx, vy, vz) = (&mut vx[..m], &mut vy[..m], &mut vz[..m]);
                    let mut de = 0.0;
                    // The contacted particles: those with a force record. The
                    // change is copied out and zeroed in place (as in the force
                    // gather: `mem::take` stalled on a 16-byte reload).
                    for &(i, _) in &rec.force[ch] {
                        let k = i as usize - lo;
                        let dv = acc[k];
                        acc[k] = [0.0; 3];
                        de += dv[0] * (2.0 * vx[k] + dv[0]);
                        vx[k] += dv[0];
                        de += dv[1] * (2.0 * vy[k] + dv[1]);
                        vy[k] += dv[1];
                        de += dv[2] * (2.0 * vz[k] + dv[2]);
                        vz[k] += dv[2];
                    }
                    de
                })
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
        let (vx, vy, vz) = (&self.p.vx[..], &self.p.vy[..], &self.p.vz[..]);
        let quarter_m = 0.25 * model.mass;
        let one = |e: f64, c: &super::Contact| {
            let (i, j) = (c.i as usize, c.j as usize);
            let vn = (vx[j] - vx[i]) * c.n[0] + (vy[j] - vy[i]) * c.n[1] + (vz[j] - vz[i]) * c.n[2];
            max_nan(e, model.energy(c.r) + quarter_m * vn * vn)
        };
        if let Some(ev) = &self.event {
            let e = ev.contacts.iter().fold(0.0f64, |e, c| {
                let (vi, vj) = (ev.hot[c.i as usize].v, ev.hot[c.j as usize].v);
                let vn =
                    (vj[0] - vi[0]) * c.n[0] + (vj[1] - vi[1]) * c.n[1] + (vj[2] - vi[2]) * c.n[2];
                max_nan(e, model.energy(c.r) + quarter_m * vn * vn)
            });
            return max_nan(e, model.mass * self.v2max);
        }
        let contacts = self
            .rec
            .contacts
            .par_iter()
            .map(|cs| cs.iter().fold(0.0f64, one))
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
        self.step_with(stride, true)
    }

    /// [`Engine::step_by`], with the friction sub-step only if `friction`
    /// (the protocol's elastic relaxation runs without it).
    pub fn step_with(&mut self, stride: u64, friction: bool) -> Result<(), MdError> {
        let stride = stride.max(1);
        self.cur_dt = self.params.dt * stride as f64;
        self.last.stride = stride;
        if self.event.is_some() {
            if self.event_step(stride, friction)? {
                return Ok(());
            }
            // The automatic choice went back to the stepped engine at this
            // step's list build: the stepped force pass finishes it.
            let t = Instant::now();
            return self.finish_stepped(friction, t, t, t);
        }
        let t0 = Instant::now();
        let v2max = self.kick_drift();
        self.v2max = v2max;
        // The last step's contacts that this drift ended (module `turn`),
        // before a list build renumbers them.
        self.exit_kinks(friction);
        let t1 = Instant::now();
        let half_skin = 0.5 * self.params.skin;
        self.last.rebuilt = false;
        // The bound grows by the fastest speed each step; the exact check
        // (which reads the reference positions) runs only when it passes
        // half the skin. NaN fails every comparison and lands in the check.
        let reach = v2max.sqrt() * self.cur_dt;
        self.list.disp_bound += reach;
        self.list.sweep += reach;
        if self.list.disp_bound.is_nan() || self.list.disp_bound > half_skin {
            let d = self.max_displacement();
            if !d.is_finite() {
                return Err(self.non_finite(self.step + stride));
            }
            if d > half_skin {
                self.rebuild();
                self.last.rebuilt = true;
                // The automatic choice, from the contacts of the last step.
                if self.params.engine == EngineMode::Auto
                    && (self.last.contacts as f64) < super::event::ENTER_EVENT * self.p.len() as f64
                {
                    self.step += stride;
                    self.n_steps += 1;
                    self.event_steps += 1;
                    let n = self.p.len();
                    let r = self.enter_event(vec![self.step; n], &[]);
                    if let Some(ev) = &self.event {
                        self.collisions += self.entered_in_drift(ev);
                    }
                    let t2 = Instant::now();
                    self.timings.drift += (t1 - t0).as_secs_f64();
                    self.timings.rebuild += (t2 - t1).as_secs_f64();
                    r?;
                    self.event_entry_kinks(friction);
                    self.finish_event(friction);
                    return Ok(());
                }
            } else {
                self.list.disp_bound = d;
            }
        }
        let t2 = Instant::now();
        self.step += stride;
        self.n_steps += 1;
        self.finish_stepped(friction, t0, t1, t2)
    }

    /// The kinks (module `turn`) of the last step's contacts that the
    /// drift has ended: measured from the drift's velocities, then applied.
    fn exit_kinks(&mut self, friction: bool) {
        if !self.corrected() {
            return;
        }
        let model = self.params.model;
        let edge = model.r2 - kink_reach(self.cur_dt, self.v2max.sqrt());
        let mu = if friction { model.mu } else { 0.0 };
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let h = self.cur_dt;
        let p = &self.p;
        let found: Kinks = self
            .rec
            .contacts
            .par_iter()
            .map(|cs| {
                cs.iter()
                    .filter(|c| c.r > edge)
                    .filter_map(|c| {
                        let (i, j) = (c.i as usize, c.j as usize);
                        let d = [
                            min_image(p.x[j] - p.x[i], l, half),
                            min_image(p.y[j] - p.y[i], l, half),
                            min_image(p.z[j] - p.z[i], l, half),
                        ];
                        let u = [p.vx[j] - p.vx[i], p.vy[j] - p.vy[i], p.vz[j] - p.vz[i]];
                        kink_dv(d, u, h, &model, mu).map(|(g, e)| (c.i, c.j, g, e))
                    })
                    .collect()
            })
            .collect();
        self.apply_kinks(found);
    }

    /// Kink velocity changes (j gets +g, i −g) and the energy their friction
    /// removes, applied in the order given.
    pub(super) fn apply_kinks(&mut self, found: Kinks) {
        let p = &mut self.p;
        for (i, j, g, e) in found.into_iter().flatten() {
            let (i, j) = (i as usize, j as usize);
            p.vx[i] -= g[0];
            p.vy[i] -= g[1];
            p.vz[i] -= g[2];
            p.vx[j] += g[0];
            p.vy[j] += g[1];
            p.vz[j] += g[2];
            self.w_friction += e;
        }
    }

    /// Whether the step carries the corrections of module `turn`: only a
    /// step longer than the base step (the adaptive rule's), so that a step
    /// of dt is the paper's plain velocity Verlet, with the rule or without
    /// (the two runs of a seed are bit-identical until the rule first
    /// lengthens the step), and costs what it did: the kinks' passes took
    /// 20 % of a hot gas's step at N = 400000.
    pub(super) fn corrected(&self) -> bool {
        self.params.dt_rule.is_some() && self.last.stride > 1
    }

    /// The rest of a step that has just entered the event engine at its
    /// list build (contacts, forces and queue found at the new positions):
    /// the second half-kick, the friction and the step rule.
    fn finish_event(&mut self, friction: bool) {
        let mut ev = self.event.take().expect("event mode");
        let t3 = Instant::now();
        self.event_close_step(&mut ev, friction);
        self.event = Some(ev);
        self.mark_active_moved();
        self.next_dt_level();
        self.timings.friction += t3.elapsed().as_secs_f64();
    }

    /// The stepped force pass, friction and step rule of a step whose
    /// drift (and list build) are done and whose `step` has advanced.
    fn finish_stepped(
        &mut self,
        friction: bool,
        t0: Instant,
        t1: Instant,
        t2: Instant,
    ) -> Result<(), MdError> {
        let split = self.params.scheme == Scheme::Split;
        self.compute_forces(split, Some(friction))?;
        let t3 = Instant::now();
        if friction {
            self.friction(self.cur_dt);
        } else {
            self.last.stuck = 0;
        }
        if !split {
            self.kick();
        }
        self.next_dt_level();
        self.add_timings([t0, t1, t2, t3, Instant::now()]);
        Ok(())
    }

    /// With a time-step rule, the stride it asks for next.
    pub(super) fn next_dt_level(&mut self) {
        if let Some(rule) = self.params.dt_rule {
            let allowed =
                rule.allowed_stride(&self.params.model, self.params.dt, self.collision_energy());
            self.dt_level = rule.next_level(self.dt_level, allowed);
        }
    }

    /// A step's clock readings at its phase boundaries (start, after the
    /// drift, after the list, after the forces, end) into the timings.
    pub(super) fn add_timings(&mut self, t: [Instant; 5]) {
        let s = |a: Instant, b: Instant| (b - a).as_secs_f64();
        let tm = &mut self.timings;
        tm.drift += s(t[0], t[1]);
        tm.rebuild += s(t[1], t[2]);
        tm.forces += s(t[2], t[3]);
        tm.friction += s(t[3], t[4]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bit-pattern maximum against a plain floating-point one, and the
    /// wrapped positions against `SimBox::wrap` of each coordinate.
    #[test]
    fn drift_lane_matches_the_plain_loop() {
        let simbox = SimBox::new(5.0).unwrap();
        let n = 37;
        let dt = 0.3;
        let v: Vec<f64> = (0..3 * n)
            .map(|k| ((k * 7919) % 61) as f64 / 6.0 - 5.0)
            .collect();
        let x0: Vec<f64> = (0..3 * n)
            .map(|k| ((k * 104729) % 97) as f64 / 19.5)
            .collect();
        let mut x = x0.clone();
        let mut vv = v.clone();
        let (xa, rest) = x.split_at_mut(n);
        let (xb, xc) = rest.split_at_mut(n);
        let (va, rest) = vv.split_at_mut(n);
        let (vb, vc) = rest.split_at_mut(n);
        let m = drift_lane([xa, xb, xc], &[va, vb, vc], dt, simbox);
        let mut want = 0.0f64;
        for k in 0..n {
            let v2: f64 = (0..3).map(|q| v[q * n + k] * v[q * n + k]).sum();
            want = want.max(v2);
            for q in 0..3 {
                let i = q * n + k;
                assert_eq!(
                    x[i],
                    simbox.wrap(x0[i] + v[i] * dt),
                    "coordinate {q} of {k}"
                );
                assert!((0.0..5.0).contains(&x[i]));
            }
        }
        assert_eq!(m, want);
        assert!(m > 0.0);
    }

    /// Each group path of `drift_coordinate` (all inside, one outside at
    /// either end, landing on 0 or -0, NaN) against `SimBox::wrap` of each
    /// value, bit for bit.
    #[test]
    fn drift_coordinate_matches_the_wrap_bit_for_bit() {
        let simbox = SimBox::new(5.0).unwrap();
        let l = simbox.l;
        let g = DRIFT_GROUP;
        let cases: Vec<(f64, f64)> = vec![
            (1.0, 0.5),
            (4.9, 0.5),
            (0.1, -0.5),
            (0.05, -0.5),
            (-0.0, 0.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (l.next_down(), 0.0),
            (1e-17, -1.0),
            (2.0, f64::NAN),
        ];
        for &(x_odd, v_odd) in &cases {
            // The odd value at each place of a group, then in the remainder.
            for at in 0..g + 3 {
                let n = g + 3;
                let mut x: Vec<f64> = (0..n).map(|k| 1.0 + 0.3 * k as f64).collect();
                let mut v: Vec<f64> = (0..n).map(|k| 0.1 - 0.02 * k as f64).collect();
                x[at] = x_odd;
                v[at] = v_odd;
                let want: Vec<f64> = (0..n).map(|k| simbox.wrap(x[k] + v[k] * 0.2)).collect();
                drift_coordinate(&mut x, &v, 0.2, simbox);
                for k in 0..n {
                    assert_eq!(
                        x[k].to_bits(),
                        want[k].to_bits(),
                        "odd ({x_odd}, {v_odd}) at {at}: value {k} is {} not {}",
                        x[k],
                        want[k]
                    );
                }
            }
        }
    }

    #[test]
    fn drift_lane_reports_a_non_finite_speed() {
        let simbox = SimBox::new(5.0).unwrap();
        // Every position of a group of lanes and of the remainder after it.
        let n = DRIFT_LANES + 3;
        for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for at in 0..n {
                for comp in 0..3 {
                    let mut x = [vec![1.0; n], vec![1.0; n], vec![1.0; n]];
                    let mut v = [vec![0.5; n], vec![0.5; n], vec![0.5; n]];
                    v[comp][at] = bad;
                    let [a, b, c] = &mut x;
                    let [p, q, r] = &mut v;
                    let m = drift_lane([a, b, c], &[p, q, r], 0.1, simbox);
                    assert!(m.is_nan(), "{bad} at {at}, component {comp} gave {m}");
                }
            }
        }
    }
}
