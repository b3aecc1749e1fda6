#![allow(dead_code)]

use grancool_core::{Model, Particles, SimBox};
use grancool_init::{InitParams, Placement, initial_state};
use grancool_md::{Engine, MdParams};

/// A random dense state whose pairs may sit inside the shell (min distance
/// `dmin` < r2), speeds from the equal-speed start. The melted lattice (the
/// states these tests were written for; random addition's would do too).
pub(crate) fn dense(n: usize, dmin: f64, seed: u64) -> (Particles, SimBox) {
    initial_state(&InitParams {
        n,
        density: 0.514,
        seed,
        min_distance: dmin,
        placement: Placement::Melted,
        ..InitParams::default()
    })
    .unwrap()
}

/// A gas at the paper's density with its velocities scaled to temperature
/// about `t`: cold gases have few contacts, as late in a cooling run.
pub(crate) fn cold(n: usize, t: f64, seed: u64) -> (Particles, SimBox) {
    let (mut p, b) = dense(n, 1.1, seed);
    let t0 = p.temperature(1.0);
    let s = (t / t0).sqrt();
    for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
        for x in v.iter_mut() {
            *x *= s;
        }
    }
    (p, b)
}

pub(crate) fn engine(p: Particles, b: SimBox, mu: f64) -> Engine {
    let model = Model {
        mu,
        ..Model::default()
    };
    Engine::new(p, b, MdParams::new(model, 0.0005)).unwrap()
}

pub(crate) fn two(l: f64, r: [[f64; 3]; 2], v: [[f64; 3]; 2]) -> (Particles, SimBox) {
    let mut p = Particles::default();
    p.push(0, r[0], v[0]);
    p.push(1, r[1], v[1]);
    (p, SimBox::new(l).unwrap())
}

/// Velocity of the particle with `id`.
pub(crate) fn vel_of(e: &Engine, id: u32) -> [f64; 3] {
    let p = e.particles();
    let k = p.id.iter().position(|&i| i == id).unwrap();
    p.vel(k)
}

/// Runs `f` inside a rayon pool of `threads` threads.
pub(crate) fn on_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Every bit of an engine's state that a continuation must reproduce: ids,
/// positions and velocities in the engine's order, the friction work, the
/// kinetic energy, the step and the list builds.
pub(crate) fn bits(e: &Engine) -> Vec<u64> {
    let p = e.particles();
    let mut out: Vec<u64> = p.id.iter().map(|&i| u64::from(i)).collect();
    for c in [&p.x, &p.y, &p.z, &p.vx, &p.vy, &p.vz] {
        out.extend(c.iter().map(|v| v.to_bits()));
    }
    out.push(e.w_friction().to_bits());
    out.push(e.kinetic_energy().to_bits());
    out.push(e.step());
    out.push(e.n_rebuilds());
    out
}
