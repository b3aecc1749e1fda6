//! The exact contact against independent references: a classical RK4 in
//! three dimensions at a step of 1e-6 of the contact's scale (its own
//! crossing search), the head-on contact's closed form, and the energy
//! balance.
#![allow(clippy::needless_range_loop)]

use grancool_core::Model;
use grancool_md::exact::{Refused, contact, solve};

fn model(mu: f64) -> Model {
    Model {
        mu,
        ..Model::default()
    }
}

fn rhs(m: &Model, y: &[f64; 7]) -> [f64; 7] {
    let d = [y[0], y[1], y[2]];
    let u = [y[3], y[4], y[5]];
    let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let s = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    // The analytic continuation of the force past r2 (the crossing search
    // steps over it by less than one step).
    let b = r - m.r1;
    let f = 2.0 * m.v0_shell * (m.r2 - r) * (m.r2 - m.r1) / (b * b * b);
    let a = 2.0 * f / m.mass;
    let mut out = [0.0; 7];
    for k in 0..3 {
        out[k] = u[k];
        out[3 + k] = a * (d[k] / r - m.mu * u[k] / s);
    }
    out[6] = m.mu * f * s;
    out
}

fn rk4(m: &Model, y: &[f64; 7], h: f64) -> [f64; 7] {
    let add = |a: &[f64; 7], b: &[f64; 7], c: f64| -> [f64; 7] {
        std::array::from_fn(|k| a[k] + c * b[k])
    };
    let k1 = rhs(m, y);
    let k2 = rhs(m, &add(y, &k1, 0.5 * h));
    let k3 = rhs(m, &add(y, &k2, 0.5 * h));
    let k4 = rhs(m, &add(y, &k3, h));
    std::array::from_fn(|k| y[k] + h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]))
}

fn radius(y: &[f64; 7]) -> f64 {
    (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt()
}

/// The reference: fixed RK4 steps until |d| passes r2 going out, then the
/// last step's length bisected to the crossing. Returns (duration, state).
fn reference(m: &Model, d0: [f64; 3], u0: [f64; 3], h: f64) -> (f64, [f64; 7]) {
    let mut y = [d0[0], d0[1], d0[2], u0[0], u0[1], u0[2], 0.0];
    let mut t = 0.0;
    loop {
        let next = rk4(m, &y, h);
        let rd = next[0] * next[3] + next[1] * next[4] + next[2] * next[5];
        if radius(&next) >= m.r2 && rd > 0.0 {
            let (mut lo, mut hi) = (0.0, h);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                if radius(&rk4(m, &y, mid)) < m.r2 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return (t + lo, rk4(m, &y, lo));
        }
        y = next;
        t += h;
        assert!(t < 10.0, "the reference contact does not end");
    }
}

/// A contact entering at |d| = r2 with relative speed `s` and impact
/// parameter `b` (as a fraction of r2), in a tilted frame.
fn entering(m: &Model, s: f64, b: f64) -> ([f64; 3], [f64; 3]) {
    let (c, sn) = ((1.0 - b * b).sqrt(), b);
    // In the frame (e1, e2): d = r2 e1, u = s (−c e1 + sn e2).
    let e1 = [0.6, 0.0, 0.8];
    let e2 = [0.0, 1.0, 0.0];
    let d = e1.map(|x| x * m.r2);
    let u: [f64; 3] = std::array::from_fn(|k| s * (-c * e1[k] + sn * e2[k]));
    (d, u)
}

fn rel_err(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let n = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt() / n
}

#[test]
fn oblique_contacts_agree_with_a_fine_rk4_to_1e_9() {
    let mut worst: f64 = 0.0;
    for mu in [0.0, 0.1, 0.15, 0.3] {
        let m = model(mu);
        for s in [0.02, 0.06, 0.2, 1.0, 3.0] {
            for b in [0.05, 0.45, 0.9] {
                let (d0, u0) = entering(&m, s, b);
                let out = contact(&m, d0, u0).expect("solved");
                // Steps of 2e-7 of the contact's natural time (0.05) or of
                // the flight across the shell, whichever is shorter.
                let h = 1e-6 * (0.05f64).min(0.1 / s);
                let (tau, y) = reference(&m, d0, u0, h);
                let e = rel_err(&out.u, &[y[3], y[4], y[5]]);
                worst = worst.max(e);
                assert!(e < 1e-9, "mu {mu}, s {s}, b {b}: |du|/|u| = {e:e}");
                assert!(
                    (out.t - tau).abs() < 1e-9 * tau,
                    "mu {mu}, s {s}, b {b}: duration {} against {tau}",
                    out.t
                );
                assert!(rel_err(&out.d, &[y[0], y[1], y[2]]) < 1e-9);
                assert!((out.w_friction - y[6]).abs() <= 1e-9 * 0.25 * s * s + 1e-300);
            }
        }
    }
    eprintln!("worst relative error of the outgoing relative velocity: {worst:e}");
}

#[test]
fn head_on_contacts_match_the_closed_form() {
    // On the line, p dp/dr = (2 F / m)(1 ± μ): going in, (1 + μ); going
    // out, (1 − μ); so |u_out| / |u_in| = sqrt((1 − μ) / (1 + μ)) exactly,
    // and the friction took the rest of the kinetic energy.
    for mu in [0.0, 0.1, 0.15, 0.3, 0.6] {
        let m = model(mu);
        for s in [0.02, 0.2, 1.0, 3.0] {
            let (d0, u0) = entering(&m, s, 0.0);
            let out = contact(&m, d0, u0).expect("solved");
            let s_out = (out.u[0].powi(2) + out.u[1].powi(2) + out.u[2].powi(2)).sqrt();
            let want = s * ((1.0 - mu) / (1.0 + mu)).sqrt();
            assert!(
                (s_out - want).abs() < 1e-10 * s,
                "mu {mu}, s {s}: {s_out} against {want}"
            );
            // Straight back out along d0.
            let dn = (out.d[0].powi(2) + out.d[1].powi(2) + out.d[2].powi(2)).sqrt();
            // The exit is found to a tenth of the integration's tolerance.
            assert!((dn - m.r2).abs() < 2e-12 * m.r2);
            for k in 0..3 {
                assert!((out.u[k] / s_out - d0[k] / m.r2).abs() < 1e-12);
            }
            let w = 0.25 * m.mass * (s * s - s_out * s_out);
            assert!(
                (out.w_friction - w).abs() < 1e-10 * 0.25 * s * s,
                "mu {mu}, s {s}"
            );
        }
    }
}

#[test]
fn the_energy_balance_closes_and_elastic_contacts_keep_their_speed() {
    // W' is integrated with the motion: (m / 4)|u|² + W at the exit equals
    // the kinetic energy at the entry (V(r2) = 0) to round-off.
    for mu in [0.0, 0.1, 0.3] {
        let m = model(mu);
        for s in [0.02, 0.2, 3.0] {
            for b in [0.0, 1e-9, 1e-4, 0.3, 0.7, 0.99] {
                let (d0, u0) = entering(&m, s, b);
                let out = contact(&m, d0, u0).expect("solved");
                let s2 = out.u.iter().map(|x| x * x).sum::<f64>();
                let e_in = 0.25 * m.mass * s * s;
                let e_out = 0.25 * m.mass * s2 + out.w_friction;
                assert!((e_out - e_in).abs() < 1e-10 * e_in, "mu {mu}, s {s}, b {b}");
                assert!(out.w_friction >= 0.0);
                let dn = out.d.iter().map(|x| x * x).sum::<f64>().sqrt();
                assert!((dn - m.r2).abs() < 2e-12 * m.r2, "ends on the edge: {dn}");
                let rd: f64 = (0..3).map(|k| out.d[k] * out.u[k]).sum();
                assert!(rd > 0.0, "going out");
            }
        }
    }
}

#[test]
fn a_time_inside_the_contact_lies_on_its_path() {
    let m = model(0.1);
    let (d0, u0) = entering(&m, 0.2, 0.45);
    let whole = contact(&m, d0, u0).expect("solved");
    for frac in [0.1, 0.5, 0.9] {
        let t = frac * whole.t;
        let part = solve(&m, d0, u0, t).expect("solved");
        assert_eq!(part.t, t);
        let r = part.d.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!(r < m.r2 && r > m.r1, "inside the shell: {r}");
        let h = 1e-6 * 0.05;
        let mut y = [d0[0], d0[1], d0[2], u0[0], u0[1], u0[2], 0.0];
        let n = (t / h).floor() as usize;
        for _ in 0..n {
            y = rk4(&m, &y, h);
        }
        y = rk4(&m, &y, t - n as f64 * h);
        assert!(rel_err(&part.u, &[y[3], y[4], y[5]]) < 1e-9);
        assert!(rel_err(&part.d, &[y[0], y[1], y[2]]) < 1e-9);
    }
    // The stored path gives the same states (one short step from its
    // nearest point).
    let (_, path) = grancool_md::exact::contact_path(&m, d0, u0).expect("solved");
    for frac in [0.0, 0.1, 0.5, 0.9, 1.0] {
        let t = frac * whole.t;
        let a = path.at(t);
        let b = solve(&m, d0, u0, t).expect("solved");
        assert!(rel_err(&a.u, &b.u) < 1e-10, "{frac}");
        assert!(rel_err(&a.d, &b.d) < 1e-10, "{frac}");
    }
    // Past the end: the end.
    let past = solve(&m, d0, u0, 2.0 * whole.t).expect("solved");
    assert_eq!(past, whole);
}

#[test]
fn contacts_it_cannot_take_are_refused() {
    let m = model(0.1);
    let (d0, u0) = entering(&m, 0.2, 0.3);
    assert_eq!(contact(&m, d0, u0.map(|x| -x)), Err(Refused::NotEntering));
    assert_eq!(contact(&model(1.0), d0, u0), Err(Refused::Sticky));
    assert_eq!(contact(&m, d0, [f64::NAN; 3]), Err(Refused::NotEntering));
}
