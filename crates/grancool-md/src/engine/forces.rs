//! The force pass: contacts at the current positions, and the gather of
//! each particle's normal force (with the second half-kick).

use std::time::Instant;

use grancool_core::Particles;
use rayon::prelude::*;

use grancool_core::min_image;

use super::list::{due_limit, wake_at};
use super::{Contact, Engine, MdError, chunks3};

impl Engine {
    /// Finds the contacts at the current positions, then gathers each
    /// particle's contact count and total normal force; with `kick`, applies
    /// the half-kick at once.
    pub(super) fn compute_forces(&mut self, kick: bool) -> Result<(), MdError> {
        let cl = self.chunk;
        let model = self.params.model;
        let r2sq = model.r2 * model.r2;
        let h = 0.5 * self.cur_dt / model.mass;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        // Slices, not &Vec, so that pointer and length stay in registers.
        let (x, y, z) = (&self.p.x[..], &self.p.y[..], &self.p.z[..]);
        let n = x.len();
        let r2 = model.r2;
        let sweep = self.list.sweep;
        let limit = due_limit(sweep);
        let found: Vec<Result<usize, (u32, u32, f64)>> = self
            .rec
            .contacts
            .par_iter_mut()
            .zip(self.rec.foreign.par_iter_mut())
            .zip(self.list.pairs.par_iter())
            .zip(self.list.wake.par_iter_mut())
            .zip(self.list.due.par_iter_mut())
            .enumerate()
            .map(|(ch, ((((cs, fr), pairs), wake), due))| {
                let hi = ((ch + 1) * cl).min(n);
                let np = pairs.len();
                let wake = &mut wake[..np];
                if due.len() <= np {
                    due.resize(np + 1, 0);
                }
                // The pairs due for a check, in list order: a pair whose wake
                // lies ahead cannot touch yet. Branch-free: every index is
                // written, kept if due (the buffer has one spare slot).
                let mut checked = 0;
                for (k, &w) in wake.iter().enumerate() {
                    due[checked] = k as u32;
                    checked += (w <= limit) as usize;
                }
                // The due pairs are measured; those apart sleep until the
                // sweep has covered half their gap. Branch-free as well (about
                // half the due pairs touch): every pair is written to the
                // next contact slot, which advances if it touches.
                if cs.len() <= checked {
                    cs.resize(checked + 1, Contact::ZERO);
                }
                let mut m = 0;
                for &k in &due[..checked] {
                    let k = k as usize;
                    let [i, j] = pairs[k];
                    let (iu, ju) = (i as usize, j as usize);
                    let dx = min_image(x[ju] - x[iu], l, half);
                    let dy = min_image(y[ju] - y[iu], l, half);
                    let dz = min_image(z[ju] - z[iu], l, half);
                    let rsq = dx * dx + dy * dy + dz * dz;
                    let r = rsq.sqrt();
                    let touch = rsq < r2sq;
                    cs[m] = Contact {
                        i,
                        j,
                        n: [dx, dy, dz],
                        r,
                        f: 0.0,
                    };
                    m += touch as usize;
                    let w = wake_at(sweep, r, r2);
                    wake[k] = if touch { wake[k] } else { w };
                }
                cs.truncate(m);
                for c in cs.iter_mut() {
                    let r = c.r;
                    if r.is_nan() || r < model.r1 {
                        return Err((c.i, c.j, r));
                    }
                    let inv = 1.0 / r;
                    for q in 0..3 {
                        c.n[q] *= inv;
                    }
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
                        // Copied out by value and zeroed in place: taking
                        // the element (mem::take) went through the stack
                        // with a stalled 16-byte reload, 27 % of the gather.
                        let f = acc[k];
                        acc[k] = [0.0; 3];
                        fc.push(((lo + k) as u32, [f[0], f[1], f[2]]));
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
        self.last.list_pairs = self.list.pairs.iter().map(Vec::len).sum();
        self.last.pairs_checked = checked;
        self.timings.gather += tq.elapsed().as_secs_f64();
        Ok(())
    }
}
