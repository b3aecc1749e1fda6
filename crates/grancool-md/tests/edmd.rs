//! The event-driven engine without a global step (`Edmd`): an isolated
//! contact is one exact event, against an independent fine RK4 of the same
//! contact; a cold gas keeps its momentum, closes its energy balance, never
//! lets two free particles overlap their shells, and cools as the stepped
//! engine does from the same state.

mod common;
use common::*;

use grancool_core::{Model, Particles, SimBox};
use grancool_md::Edmd;

const DT: f64 = 0.0005;

fn model(mu: f64) -> Model {
    Model {
        mu,
        ..Model::default()
    }
}

fn mom(p: &Particles) -> [f64; 3] {
    let mut m = [0.0; 3];
    for i in 0..p.len() {
        let v = p.vel(i);
        for k in 0..3 {
            m[k] += v[k];
        }
    }
    m
}

fn balance(e: &Edmd) -> f64 {
    let en = e.energy();
    en.e_kin + en.e_pot + en.w_friction
}

#[test]
fn a_two_body_collision_is_one_exact_event() {
    let mut worst: f64 = 0.0;
    for mu in [0.1, 0.15, 0.3] {
        for s in [0.02, 0.2, 3.0] {
            for bfrac in [0.0, 0.45, 0.9] {
                let m = model(mu);
                let r2 = m.r2;
                let gap = 0.02;
                let x0 = 3.0;
                let bimp = bfrac * r2;
                let dx = (r2 * r2 - bimp * bimp).sqrt() + gap;
                let start = [[x0, x0, x0], [x0 + dx, x0 + bimp, x0]];
                let vel = [[0.5 * s, 0.0, 0.0], [-0.5 * s, 0.0, 0.0]];
                let (p, b) = two(8.0, start, vel);
                let mut e = Edmd::new(&p, b, m, DT, 0).unwrap();
                let e0 = balance(&e);
                let t_end = gap / s + 0.2;
                let steps = (t_end / DT).ceil() as u64;
                // Inside the contact too: the path's kinetic and shell
                // energy and the friction so far.
                for n in (0..=steps).step_by(7) {
                    e.advance(n).unwrap();
                    let bal = balance(&e) - e0;
                    assert!(
                        bal.abs() < 1e-10 * e0,
                        "balance {bal:e} of {e0:e} at step {n}"
                    );
                }
                e.advance(steps).unwrap();
                let q = e.particles();
                let (vi, vj) = (q.vel(0), q.vel(1));
                let u: [f64; 3] = std::array::from_fn(|k| vj[k] - vi[k]);
                let want = if bfrac == 0.0 {
                    [s * ((1.0 - mu) / (1.0 + mu)).sqrt(), 0.0, 0.0]
                } else {
                    rk4_relative(
                        &m,
                        [dx, bimp, 0.0],
                        [-s, 0.0, 0.0],
                        t_end,
                        5e-8 * (0.05f64).min(0.1 / s) / 0.05,
                    )
                };
                let n = want.iter().map(|x| x * x).sum::<f64>().sqrt();
                let err = (0..3).map(|k| (u[k] - want[k]).powi(2)).sum::<f64>().sqrt() / n;
                worst = worst.max(err);
                assert!(err < 1e-8, "mu {mu}, s {s}, b {bfrac}: {err:e}");
                let c = e.counts();
                assert_eq!(
                    (c.touches, c.exact, c.interrupted, c.refused, c.ticks),
                    (1, 1, 0, 0, 0),
                    "mu {mu}, s {s}, b {bfrac}: {c:?}"
                );
                let mo = mom(&q);
                assert!(mo.iter().all(|x| x.abs() < 1e-15), "{mo:?}");
            }
        }
    }
    eprintln!("worst relative error of the outgoing relative velocity: {worst:e}");
}

/// Every pair closer than r2 (less a rounding allowance) by brute force.
fn overlapping_pairs(p: &Particles, b: SimBox, r2: f64) -> Vec<(usize, usize)> {
    let n = p.len();
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let (a, c) = (p.pos(i), p.pos(j));
            let d2: f64 = (0..3).map(|k| b.min_image(c[k] - a[k]).powi(2)).sum();
            if d2 < (r2 - 1e-9) * (r2 - 1e-9) {
                out.push((i, j));
            }
        }
    }
    out
}

#[test]
fn a_cold_gas_keeps_momentum_and_its_energy_balance_and_no_free_particles_overlap() {
    let (p, b) = cold(3000, 0.002, 5);
    let m = model(0.1);
    let mut e = Edmd::new(&p, b, m, DT, 0).unwrap();
    let e0 = balance(&e);
    let p0 = mom(&e.particles());
    let mut n = 0;
    for _ in 0..20 {
        n += 4000;
        e.advance(n).unwrap();
        let q = e.particles();
        let busy = e.busy();
        for (i, j) in overlapping_pairs(&q, b, m.r2) {
            assert!(
                busy[i] && busy[j],
                "free particles {i} and {j} inside each other's shell at t = {}",
                e.t()
            );
        }
        let pm = mom(&q);
        for k in 0..3 {
            assert!(
                (pm[k] - p0[k]).abs() < 1e-11,
                "momentum {pm:?} against {p0:?}"
            );
        }
        // The stepped clusters carry velocity Verlet's error only.
        let bal = (balance(&e) - e0) / e0;
        assert!(bal.abs() < 1e-4, "balance {bal:e} at t = {}", e.t());
    }
    let c = e.counts();
    assert!(c.exact > 1000, "{c:?}");
    // Most contacts of a cold gas are isolated pairs.
    assert!(c.interrupted + c.refused < c.exact / 5, "{c:?}");
    eprintln!("{c:?}");
}

#[test]
fn a_cold_gas_cools_as_with_the_stepped_engine() {
    // The same cold state, to t = 10: the stepped engine at the paper's dt
    // against the event-driven one. Two runs of one chaotic gas part at
    // rounding, so their temperatures agree to the gas's fluctuations
    // (N = 3000: a few %), not to the last digit; a wrong collision law or
    // missed contacts move T by far more (the cooling rate is ∝ μ).
    let (p, b) = cold(3000, 0.02, 6);
    let m = model(0.1);
    let mut st = engine(p.clone(), b, 0.1);
    let mut ev = Edmd::new(&p, b, m, DT, 0).unwrap();
    let t_start = p.temperature(1.0);
    for n in [4000u64, 10000, 20000] {
        while st.step() < n {
            st.step_once().unwrap();
        }
        ev.advance(n).unwrap();
        let ts = st.particles().temperature(1.0);
        let te = ev.particles().temperature(1.0);
        eprintln!(
            "t = {}: T stepped {ts:.6e}, event-driven {te:.6e}",
            n as f64 * DT
        );
        assert!(
            ts < 0.8 * t_start,
            "the stepped gas did not cool: {ts} from {t_start}"
        );
        assert!(
            (te / ts - 1.0).abs() < 0.03,
            "t = {}: {te} against {ts}",
            n as f64 * DT
        );
    }
}

fn bits(e: &Edmd) -> Vec<u64> {
    let p = e.particles();
    let mut out: Vec<u64> = Vec::new();
    for c in [&p.x, &p.y, &p.z, &p.vx, &p.vy, &p.vz] {
        out.extend(c.iter().map(|v| v.to_bits()));
    }
    out.push(e.energy().w_friction.to_bits());
    out
}

#[test]
fn a_state_taken_anywhere_continues_bit_identically() {
    // The queue is predicted again from the state: the run must not notice.
    // States taken at odd times, with pairs mid-contact and clusters.
    let (p, b) = cold(3000, 0.005, 7);
    let m = model(0.1);
    let mut whole = Edmd::new(&p, b, m, DT, 0).unwrap();
    whole.advance(30000).unwrap();
    let mut e = Edmd::new(&p, b, m, DT, 0).unwrap();
    let (mut with_pairs, mut with_clusters) = (0, 0);
    for stop in [3001, 7777, 12345, 20000, 26001] {
        e.advance(stop).unwrap();
        let (pairs, clustered) = e.in_contact();
        with_pairs += usize::from(pairs > 0);
        with_clusters += usize::from(clustered > 0);
        let st = e.state();
        e = Edmd::from_state(&st).unwrap();
        assert_eq!(e.state(), st, "the state survives a restore");
    }
    e.advance(30000).unwrap();
    assert!(
        with_pairs >= 4 && with_clusters >= 1,
        "{with_pairs} {with_clusters}"
    );
    assert_eq!(bits(&e), bits(&whole));
    let quiet = |e: &Edmd| grancool_md::EdmdCounts {
        events: 0,
        stale: 0,
        ..e.counts()
    };
    assert_eq!(quiet(&e), quiet(&whole));
    assert!(whole.counts().exact > 500, "{:?}", whole.counts());
}

#[test]
fn a_state_that_does_not_hold_together_is_refused() {
    let (p, b) = cold(1000, 0.005, 8);
    let mut e = Edmd::new(&p, b, model(0.1), DT, 0).unwrap();
    e.advance(2000).unwrap();
    let mut st = e.state();
    st.tp.pop();
    assert!(matches!(
        Edmd::from_state(&st),
        Err(grancool_md::EdmdError::BadState { .. })
    ));
    let mut st = e.state();
    st.role[0] = (1, 999_999);
    assert!(matches!(
        Edmd::from_state(&st),
        Err(grancool_md::EdmdError::BadState { .. })
    ));
}
