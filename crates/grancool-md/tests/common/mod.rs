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

/// The relative motion d' = u, u' = (2F/m)(d̂ − μ û) by classical RK4 at a
/// fixed step from a state outside the shell (free flight until inside),
/// until the pair is outside again going apart; the last step bisected to
/// the crossing, then free flight to `t_end`.
pub(crate) fn rk4_relative(m: &Model, d0: [f64; 3], u0: [f64; 3], t_end: f64, h: f64) -> [f64; 3] {
    let f = |y: &[f64; 6]| -> [f64; 6] {
        let r = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
        let s = (y[3] * y[3] + y[4] * y[4] + y[5] * y[5]).sqrt();
        let b = r - m.r1;
        let fr = 2.0 * m.v0_shell * (m.r2 - r) * (m.r2 - m.r1) / (b * b * b);
        let a = 2.0 * fr / m.mass;
        let mut o = [0.0; 6];
        for k in 0..3 {
            o[k] = y[3 + k];
            o[3 + k] = a * (y[k] / r - m.mu * y[3 + k] / s);
        }
        o
    };
    let step = |y: &[f64; 6], h: f64| -> [f64; 6] {
        let add = |a: &[f64; 6], b: &[f64; 6], c: f64| -> [f64; 6] {
            std::array::from_fn(|k| a[k] + c * b[k])
        };
        let k1 = f(y);
        let k2 = f(&add(y, &k1, 0.5 * h));
        let k3 = f(&add(y, &k2, 0.5 * h));
        let k4 = f(&add(y, &k3, h));
        std::array::from_fn(|k| y[k] + h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]))
    };
    let rad = |y: &[f64; 6]| (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
    // Free flight to the entry (exact, as the engine's).
    let a: f64 = u0.iter().map(|x| x * x).sum();
    let b: f64 = (0..3).map(|k| d0[k] * u0[k]).sum();
    let c: f64 = d0.iter().map(|x| x * x).sum::<f64>() - m.r2 * m.r2;
    let t_in = c / (-b + (b * b - a * c).sqrt());
    let mut y = [0.0; 6];
    for k in 0..3 {
        y[k] = d0[k] + u0[k] * t_in;
        y[3 + k] = u0[k];
    }
    let mut t = t_in;
    loop {
        let next = step(&y, h);
        let rd: f64 = (0..3).map(|k| next[k] * next[3 + k]).sum();
        if rad(&next) >= m.r2 && rd > 0.0 {
            let (mut lo, mut hi) = (0.0, h);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                if rad(&step(&y, mid)) < m.r2 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            y = step(&y, lo);
            t += lo;
            break;
        }
        y = next;
        t += h;
    }
    assert!(
        t < t_end,
        "the reference contact ends at {t}, after t_end = {t_end} (d0 {d0:?}, u0 {u0:?})"
    );
    [y[3], y[4], y[5]]
}
