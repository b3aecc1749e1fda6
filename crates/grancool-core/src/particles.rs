//! Particle storage and the identity of a stored state.

use std::collections::BTreeMap;

use crate::{Model, SimBox};

/// Structure-of-arrays particle storage: ids, positions, velocities.
///
/// Positions lie in [0, l) of the box they belong to. Ids are stable labels;
/// the engine may permute the arrays (for memory locality) but keeps `id`
/// with its particle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    pub id: Vec<u32>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    pub vz: Vec<f64>,
}

impl Particles {
    pub fn with_capacity(n: usize) -> Self {
        Self {
            id: Vec::with_capacity(n),
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            z: Vec::with_capacity(n),
            vx: Vec::with_capacity(n),
            vy: Vec::with_capacity(n),
            vz: Vec::with_capacity(n),
        }
    }

    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    pub fn push(&mut self, id: u32, r: [f64; 3], v: [f64; 3]) {
        self.id.push(id);
        self.x.push(r[0]);
        self.y.push(r[1]);
        self.z.push(r[2]);
        self.vx.push(v[0]);
        self.vy.push(v[1]);
        self.vz.push(v[2]);
    }

    pub fn pos(&self, i: usize) -> [f64; 3] {
        [self.x[i], self.y[i], self.z[i]]
    }

    pub fn vel(&self, i: usize) -> [f64; 3] {
        [self.vx[i], self.vy[i], self.vz[i]]
    }

    /// Total momentum (mass times the velocity sum), summed in index order.
    pub fn momentum(&self, mass: f64) -> [f64; 3] {
        let s = |v: &[f64]| v.iter().sum::<f64>() * mass;
        [s(&self.vx), s(&self.vy), s(&self.vz)]
    }

    /// Kinetic energy Σ m v² / 2.
    pub fn kinetic_energy(&self, mass: f64) -> f64 {
        let mut e = 0.0;
        for i in 0..self.len() {
            e += self.vx[i] * self.vx[i] + self.vy[i] * self.vy[i] + self.vz[i] * self.vz[i];
        }
        0.5 * mass * e
    }

    /// Granular temperature T = 2 E_kin / (3 N) (k_B = 1).
    pub fn temperature(&self, mass: f64) -> f64 {
        2.0 * self.kinetic_energy(mass) / (3.0 * self.len() as f64)
    }

    /// Reorders every array by `perm` (new index k holds old index perm[k]),
    /// in parallel (the engine re-sorts by cell at every list build).
    pub fn permute(&mut self, perm: &[u32]) {
        gather(&mut self.id, perm);
        for a in [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.vx,
            &mut self.vy,
            &mut self.vz,
        ] {
            gather(a, perm);
        }
    }
}

/// What a stored state is: its time, the parameters that made it and where it
/// came from. Written as key-value metadata into every snapshot file.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMeta {
    pub simbox: SimBox,
    /// Simulation time (t = 0 is the end of the elastic relaxation; the
    /// relaxation itself runs at negative t).
    pub t: f64,
    /// Integration steps taken since the initial state.
    pub step: u64,
    /// Seed of the ensemble member.
    pub seed: u64,
    pub model: Model,
    pub dt: f64,
    /// Which part of the protocol produced the state: `init`, `relax`, `cool`.
    pub phase: String,
    /// The command or stage that wrote the state, e.g. `grancool init`.
    pub writer: String,
    /// Stage-specific keys (checkpoint bookkeeping and the like).
    pub extra: BTreeMap<String, String>,
}

impl RunMeta {
    pub fn new(simbox: SimBox, seed: u64, model: Model, dt: f64, writer: &str) -> Self {
        Self {
            simbox,
            t: 0.0,
            step: 0,
            seed,
            model,
            dt,
            phase: "init".into(),
            writer: writer.into(),
            extra: BTreeMap::new(),
        }
    }
}

/// Reorders `v` by `perm` (new index k holds old index perm[k]).
pub fn gather<T: Copy + Send + Sync>(v: &mut Vec<T>, perm: &[u32]) {
    use rayon::prelude::*;
    *v = perm.par_iter().map(|&q| v[q as usize]).collect();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permute_keeps_particles_together() {
        let mut p = Particles::default();
        for i in 0..5u32 {
            let f = i as f64;
            p.push(i, [f, 2.0 * f, 3.0 * f], [-f, f, 0.5 * f]);
        }
        p.permute(&[4, 2, 0, 1, 3]);
        for k in 0..5 {
            let f = p.id[k] as f64;
            assert_eq!(p.pos(k), [f, 2.0 * f, 3.0 * f]);
            assert_eq!(p.vel(k), [-f, f, 0.5 * f]);
        }
    }

    #[test]
    fn temperature_of_unit_speeds() {
        let mut p = Particles::default();
        p.push(0, [0.0; 3], [1.0, 0.0, 0.0]);
        p.push(1, [0.0; 3], [0.0, -1.0, 0.0]);
        assert!((p.kinetic_energy(2.0) - 2.0).abs() < 1e-15);
        assert!((p.temperature(1.0) - 1.0 / 3.0).abs() < 1e-15);
    }
}
