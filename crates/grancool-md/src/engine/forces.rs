//! The force pass: contacts at the current positions, and the gather of
//! each particle's normal force (with the second half-kick).

use std::time::Instant;

use grancool_core::Particles;
use rayon::prelude::*;

use grancool_core::min_image;

use super::list::{due_limit, wake_at};
use super::turn::{Kinks, kink_dv, kink_reach};
use super::{CHUNK_MAX, Contact, Engine, MdError, chunks3, with_acc};

/// What the distance loop needs besides the arrays, passed by value so that
/// it stays in registers.
#[derive(Clone, Copy)]
struct Geometry {
    l: f64,
    half: f64,
    r2: f64,
    r2sq: f64,
    sweep: f64,
}

/// A chunk's contact search: the pairs measured and the contacts begun in
/// the drift, or the pair found closer than r1 (i, j, r).
type ChunkSearch = Result<(usize, u64), (u32, u32, f64)>;

/// Pairs per block of the contact search: the block's due indices and
/// contact candidates live in fixed buffers (a few KiB, in L1), so the
/// branch-free loops need no per-pair room in the engine's arrays.
/// A power of two: an index below it is masked, not bounds-checked.
const BLOCK: usize = 256;

/// The pairs of a block due for a check, in list order, into `due`;
/// returns how many. A pair whose wake lies ahead of the sweep cannot touch
/// yet. Branch-free: every index is written, kept if due.
fn select_due(wake: &[f32], limit: f32, due: &mut [u32; BLOCK]) -> usize {
    debug_assert!(wake.len() <= BLOCK);
    let mut n = 0;
    for (k, &w) in wake.iter().enumerate() {
        // n <= k < BLOCK here (the caller's blocks): the mask only spares
        // the bounds check.
        due[n & (BLOCK - 1)] = k as u32;
        n += (w <= limit) as usize;
    }
    n
}

/// Per-block room of [`measure_due`]'s first passes: each due pair's
/// separation, squared distance, distance and new wake (f32 bits).
struct Measured {
    d: [[f64; BLOCK]; 3],
    rsq: [f64; BLOCK],
    r: [f64; BLOCK],
    wake: [u32; BLOCK],
}

impl Measured {
    /// On the stack of the chunk's task (11 KiB): no allocation per step.
    fn new() -> Self {
        Self {
            d: [[0.0; BLOCK]; 3],
            rsq: [0.0; BLOCK],
            r: [0.0; BLOCK],
            wake: [0; BLOCK],
        }
    }
}

/// Measures the due pairs of a block (`due` indexes `pairs` and `wake`):
/// those inside r2 become contacts (normal not yet normalised, `r` the
/// distance), in order, in `cand`; the others get a new wake, the sweep
/// plus half their gap. Returns the number of contacts. In three passes, so
/// that the square roots and the wakes run as vector loops and the
/// compaction is left with no long latency: the separations, then the
/// distances and wakes, then the branch-free compaction (about half the
/// due pairs touch: every pair is written to the next candidate slot, which
/// advances if it touches, and the wake is selected on its bits).
fn measure_due(
    [x, y, z]: [&[f64]; 3],
    pairs: &[[u32; 2]],
    wake: &mut [f32],
    due: &[u32],
    cand: &mut [Contact; BLOCK],
    w: &mut Measured,
    g: Geometry,
) -> usize {
    let nd = due.len().min(BLOCK);
    let due = &due[..nd];
    for (q, &k) in due.iter().enumerate() {
        let [i, j] = pairs[k as usize];
        let (iu, ju) = (i as usize, j as usize);
        let dx = min_image(x[ju] - x[iu], g.l, g.half);
        let dy = min_image(y[ju] - y[iu], g.l, g.half);
        let dz = min_image(z[ju] - z[iu], g.l, g.half);
        // q < nd <= BLOCK: the mask only spares the bounds checks.
        let q = q & (BLOCK - 1);
        w.d[0][q] = dx;
        w.d[1][q] = dy;
        w.d[2][q] = dz;
        w.rsq[q] = dx * dx + dy * dy + dz * dz;
    }
    for q in 0..nd {
        let r = w.rsq[q].sqrt();
        w.r[q] = r;
        w.wake[q] = wake_at(g.sweep, r, g.r2).to_bits();
    }
    let mut m = 0;
    for (q, &k) in due.iter().enumerate() {
        let k = k as usize;
        let [i, j] = pairs[k];
        let q = q & (BLOCK - 1);
        let touch = w.rsq[q] < g.r2sq;
        // m is below the pairs seen so far, so below BLOCK.
        cand[m & (BLOCK - 1)] = Contact {
            i,
            j,
            n: [w.d[0][q], w.d[1][q], w.d[2][q]],
            r: w.r[q],
            f: 0.0,
        };
        m += touch as usize;
        // A contact keeps its wake (it is due at every step).
        let keep = (touch as u32).wrapping_neg();
        wake[k] = f32::from_bits((wake[k].to_bits() & keep) | (w.wake[q] & !keep));
    }
    m
}

impl Engine {
    /// The kinks of this step's contacts that were outside r2 at the step's
    /// start (module `turn`), per chunk, in the contacts' order.
    fn entry_kinks(&self, friction: bool) -> Kinks {
        let model = self.params.model;
        let edge = model.r2 - kink_reach(self.cur_dt, self.v2max.sqrt());
        let mu = if friction { model.mu } else { 0.0 };
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        let h = self.cur_dt;
        let p = &self.p;
        self.rec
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
            .collect()
    }

    /// Finds the contacts at the current positions, then gathers each
    /// particle's contact count and total normal force; with `kick`, applies
    /// the half-kick at once. With `kinks` (whether friction acts), the
    /// step's drift came before, and the contacts it began get their kinks
    /// (module `turn`); a state being set up has no such drift.
    pub(super) fn compute_forces(
        &mut self,
        kick: bool,
        kinks: Option<bool>,
    ) -> Result<(), MdError> {
        let (checked, entered) = self.search_contacts(kinks.is_some())?;
        self.collisions += entered;
        // The contacts that began in this step's drift (module `turn`),
        // from the drift's velocities, applied after the gather.
        let entered = match kinks {
            Some(friction) if self.corrected() => self.entry_kinks(friction),
            _ => Vec::new(),
        };
        let tq = Instant::now();
        self.gather_forces(kick);

        self.apply_kinks(entered);
        self.last.contacts = self.n_contacts();
        self.last.list_pairs = self.list.pairs.iter().map(Vec::len).sum();
        self.last.pairs_checked = checked;
        self.timings.gather += tq.elapsed().as_secs_f64();
        Ok(())
    }

    /// The contact search of [`Engine::compute_forces`]: every list pair
    /// whose wake has come measured, the contacts with their normals and
    /// forces per chunk; returns the pairs measured and, with `count` (a
    /// drift came before), the contacts that began in that drift.
    ///
    /// Those are the pairs that were at r2 or beyond before the drift
    /// (x − h v, v the drift's velocities); only pairs within the drift's
    /// reach of r2 can be. A pair whose velocity an exit kink changed after
    /// the drift (the adaptive step's corrections) is judged from its new
    /// one. Counted here, while the chunk's contacts are in cache: a pass
    /// of its own over them was about 6 % of a hot step (perf, N = 50000).
    fn search_contacts(&mut self, count: bool) -> Result<(usize, u64), MdError> {
        let cl = self.chunk;
        let model = self.params.model;
        let r2sq = model.r2 * model.r2;
        let (l, half) = (self.simbox.l, 0.5 * self.simbox.l);
        // Slices, not &Vec, so that pointer and length stay in registers.
        let (x, y, z) = (&self.p.x[..], &self.p.y[..], &self.p.z[..]);
        let n = x.len();
        let r2 = model.r2;
        let sweep = self.list.sweep;
        let limit = due_limit(sweep);
        let h = self.cur_dt;
        let edge = r2 - 2.0 * self.v2max.sqrt() * h;
        let (vx, vy, vz) = (&self.p.vx[..], &self.p.vy[..], &self.p.vz[..]);
        let found: Vec<ChunkSearch> = self
            .rec
            .contacts
            .par_iter_mut()
            .zip(self.rec.foreign.par_iter_mut())
            .zip(self.list.pairs.par_iter())
            .zip(self.list.wake.par_iter_mut())
            .enumerate()
            .map(|(ch, (((cs, fr), pairs), wake))| {
                let hi = ((ch + 1) * cl).min(n);
                let np = pairs.len();
                let wake = &mut wake[..np];
                let geom = Geometry {
                    l,
                    half,
                    r2,
                    r2sq,
                    sweep,
                };
                cs.clear();
                let mut due = [0u32; BLOCK];
                let mut cand = [Contact::ZERO; BLOCK];
                let mut measured = Measured::new();
                let mut checked = 0;
                for start in (0..np).step_by(BLOCK) {
                    let end = (start + BLOCK).min(np);
                    let nd = select_due(&wake[start..end], limit, &mut due);
                    let m = measure_due(
                        [x, y, z],
                        &pairs[start..end],
                        &mut wake[start..end],
                        &due[..nd],
                        &mut cand,
                        &mut measured,
                        geom,
                    );
                    cs.extend_from_slice(&cand[..m]);
                    checked += nd;
                }
                let mut entered = 0;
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
                    if count && r > edge {
                        let (i, j) = (c.i as usize, c.j as usize);
                        let u = [vx[j] - vx[i], vy[j] - vy[i], vz[j] - vz[i]];
                        entered += c.entered(u, h, r2) as u64;
                    }
                }
                fr.clear();
                fr.extend(
                    cs.iter()
                        .enumerate()
                        .filter(|(_, c)| c.j as usize >= hi)
                        .map(|(k, c)| ((c.j as usize / cl) as u32, k as u32)),
                );
                fr.sort_unstable();
                Ok((checked, entered))
            })
            .collect();
        let (mut checked, mut entered) = (0, 0);
        for r in found {
            match r {
                Ok((c, e)) => {
                    checked += c;
                    entered += e;
                }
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
        Ok((checked, entered))
    }

    /// The gather of [`Engine::compute_forces`]: each chunk's contacts
    /// summed into its particles' forces (and contact counts when friction
    /// reads them), the half-kick given at once where `kick`.
    fn gather_forces(&mut self, kick: bool) {
        let cl = self.chunk;
        let model = self.params.model;
        let h = 0.5 * self.cur_dt / model.mass;
        // Without friction (mu = 0) no one reads the contact counts.
        let counted = model.mu != 0.0;
        self.rec.link();
        let Particles { vx, vy, vz, .. } = &mut self.p;
        let mut v = [std::mem::take(vx), std::mem::take(vy), std::mem::take(vz)];
        let mut force = std::mem::take(&mut self.rec.force);
        let rec = &self.rec;
        let lanes: Vec<_> = chunks3(&mut v, cl)
            .into_iter()
            .zip(self.ncont.chunks_mut(cl))
            .zip(force.iter_mut())
            .collect();
        lanes
            .into_par_iter()
            .enumerate()
            .for_each(|(ch, ((vc, nc), fc))| {
                with_acc(nc.len(), |acc| {
                    // On the stack: no allocation per chunk and step.
                    let mut mask_buf = [0u64; CHUNK_MAX / 64];
                    let bits = &mut mask_buf[..nc.len().div_ceil(64)];
                    // The counts serve the friction's stick limit alone.
                    let counts = if counted {
                        nc.fill(0);
                        Some(nc)
                    } else {
                        None
                    };
                    rec.gather(ch, acc, Some(&mut *bits), counts, |c, k| {
                        let ct = &rec.contacts[c][k];
                        [ct.f * ct.n[0], ct.f * ct.n[1], ct.f * ct.n[2]]
                    });
                    // The contacted particles in index order, so that the kicks
                    // stream through memory: the set bits of the touched mask (no
                    // branch per particle), each kicked at once.
                    let lo = ch * cl;
                    let [vx, vy, vz] = vc;
                    let m = acc.len();
                    let (vx, vy, vz) = (&mut vx[..m], &mut vy[..m], &mut vz[..m]);
                    fc.clear();
                    for (w, &word) in bits.iter().enumerate() {
                        let mut mask = word;
                        while mask != 0 {
                            let k = w * 64 + mask.trailing_zeros() as usize;
                            mask &= mask - 1;
                            // Copied out by value and zeroed in place: taking
                            // the element (mem::take) went through the stack
                            // with a stalled 16-byte reload, 27 % of the gather.
                            let f = acc[k];
                            acc[k] = [0.0; 3];
                            fc.push(((lo + k) as u32, [f[0], f[1], f[2]]));
                            if kick {
                                vx[k] += h * f[0];
                                vy[k] += h * f[1];
                                vz[k] += h * f[2];
                            }
                        }
                    }
                });
            });
        self.rec.force = force;
        let [a, b, c] = v;
        (*vx, *vy, *vz) = (a, b, c);
    }
}
