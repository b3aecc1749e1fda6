//! Two-body collisions against closed forms and an independent integrator.

mod common;
use common::*;

use grancool_core::Model;
use grancool_md::{DtRule, Engine, MdParams, Scheme};

/// Relative motion of a pair: r'' = (2/m) F(|r|) (r̂ − μ ṙ/|ṙ|) inside the
/// shell (force on j from i, r = r_j − r_i), free flight outside. Classical
/// RK4 with a fixed small step `h`, written independently of the engine.
fn rk4_relative(mut r: [f64; 3], mut w: [f64; 3], mu: f64, t_end: f64, h: f64) -> [f64; 3] {
    let m = Model::default();
    let acc = |r: [f64; 3], w: [f64; 3]| -> [f64; 3] {
        let d = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        if d >= m.r2 {
            return [0.0; 3];
        }
        let f = m.force(d);
        let s = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        let mut a = [0.0; 3];
        for k in 0..3 {
            a[k] = 2.0 / m.mass * f * (r[k] / d - if s > 0.0 { mu * w[k] / s } else { 0.0 });
        }
        a
    };
    let add =
        |a: [f64; 3], b: [f64; 3], c: f64| [a[0] + c * b[0], a[1] + c * b[1], a[2] + c * b[2]];
    let steps = (t_end / h).round() as usize;
    for _ in 0..steps {
        let (k1r, k1w) = (w, acc(r, w));
        let (k2r, k2w) = (
            add(w, k1w, h / 2.0),
            acc(add(r, k1r, h / 2.0), add(w, k1w, h / 2.0)),
        );
        let (k3r, k3w) = (
            add(w, k2w, h / 2.0),
            acc(add(r, k2r, h / 2.0), add(w, k2w, h / 2.0)),
        );
        let (k4r, k4w) = (add(w, k3w, h), acc(add(r, k3r, h), add(w, k3w, h)));
        for k in 0..3 {
            r[k] += h / 6.0 * (k1r[k] + 2.0 * k2r[k] + 2.0 * k3r[k] + k4r[k]);
            w[k] += h / 6.0 * (k1w[k] + 2.0 * k2w[k] + 2.0 * k3w[k] + k4w[k]);
        }
    }
    w
}

/// The default model with friction `mu`, at step `dt`.
fn friction(mu: f64, dt: f64) -> MdParams {
    MdParams::new(
        Model {
            mu,
            ..Model::default()
        },
        dt,
    )
}

/// Engine run of a two-particle collision; returns v_1 − v_0 at the end.
fn engine_relative(b: f64, v: f64, mu: f64, dt: f64, scheme: Scheme, t_end: f64) -> [f64; 3] {
    let (p, bx) = two(
        20.0,
        [[9.0, 10.0, 10.0], [11.0, 10.0 + b, 10.0]],
        [[v / 2.0, 0.0, 0.0], [-v / 2.0, 0.0, 0.0]],
    );
    let params = MdParams {
        scheme,
        ..friction(mu, dt)
    };
    let mut e = Engine::new(p, bx, params).unwrap();
    let steps = (t_end / dt).round() as usize;
    for _ in 0..steps {
        e.step_once().unwrap();
    }
    let (v0, v1) = (vel_of(&e, 0), vel_of(&e, 1));
    [v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

#[test]
fn head_on_elastic_returns_the_incoming_speed() {
    // Velocity Verlet leaves an O(dt²) energy error after the collision.
    for v in [0.5, 2.0, 5.0] {
        let errs: Vec<f64> = [0.0005, 0.00025]
            .iter()
            .map(|&dt| {
                let w = engine_relative(0.0, v, 0.0, dt, Scheme::Split, 4.0 / v);
                assert!(w[0] > 0.0, "particles must have bounced");
                (norm(w) - v).abs() / v
            })
            .collect();
        assert!(errs[0] < 2e-4, "v = {v}: relative speed error {}", errs[0]);
        // Measured ratio 2.6 at v = 0.5: the kink of V'' at r2 spoils pure dt².
        assert!(
            errs[1] < errs[0] / 2.0 || errs[0] < 1e-9,
            "no convergence: {errs:?}"
        );
    }
}

#[test]
fn head_on_with_friction_matches_closed_form_and_rk4() {
    // Head on, v_rel stays along the normal: approach conserves
    // KE + (1 + mu) V, separation KE + (1 − mu) V, so the speed ratio is
    // sqrt((1 − mu) / (1 + mu)).
    for &mu in &[0.1f64, 0.3] {
        for &v in &[1.0, 3.0] {
            let exact = v * ((1.0 - mu) / (1.0 + mu)).sqrt();
            let rk = norm(rk4_relative(
                [2.0, 0.0, 0.0],
                [-v, 0.0, 0.0],
                mu,
                4.0 / v,
                1e-6,
            ));
            assert!(
                (rk - exact).abs() < 1e-6 * v,
                "rk4 {rk} vs closed form {exact}"
            );
            let mut errs = Vec::new();
            for dt in [0.0005, 0.00025] {
                let w = engine_relative(0.0, v, mu, dt, Scheme::Split, 4.0 / v);
                errs.push((norm(w) - exact).abs() / exact);
            }
            assert!(errs[0] < 2e-3, "mu {mu} v {v}: relative error {}", errs[0]);
            // First order in the friction: halving dt roughly halves the error.
            assert!(
                errs[1] < 0.7 * errs[0] || errs[0] < 1e-6,
                "no convergence: {errs:?}"
            );
        }
    }
}

#[test]
fn oblique_collision_matches_rk4() {
    for &(b, mu) in &[(0.5, 0.1), (0.9, 0.15), (0.3, 0.5)] {
        let v = 2.0;
        // r = r_1 − r_0 and its rate, as in the engine run.
        let rk = rk4_relative([2.0, b, 0.0], [-v, 0.0, 0.0], mu, 3.0, 1e-6);
        let w = engine_relative(b, v, mu, 0.0005, Scheme::Split, 3.0);
        let err = norm([w[0] - rk[0], w[1] - rk[1], w[2] - rk[2]]) / norm(rk);
        assert!(norm(rk) < v, "friction must slow the pair");
        assert!(
            err < 3e-3,
            "b {b} mu {mu}: engine {w:?} rk4 {rk:?} ({err:.2e})"
        );
        let w2 = engine_relative(b, v, mu, 0.0005, Scheme::HalfStep, 3.0);
        let err2 = norm([w2[0] - rk[0], w2[1] - rk[1], w2[2] - rk[2]]) / norm(rk);
        assert!(err2 < 3e-3, "half-step scheme: {err2:.2e}");
    }
}

/// Engine run of a two-particle collision with the adaptive step rule
/// (each step takes the stride the rule asks for, up to 64 base steps);
/// returns v_1 − v_0 at the end and the longest stride taken.
fn engine_relative_rule(b: f64, v: f64, mu: f64, n_c: f64, t_end: f64) -> ([f64; 3], u64) {
    let (p, bx) = two(
        20.0,
        [[9.0, 10.0, 10.0], [11.0, 10.0 + b, 10.0]],
        [[v / 2.0, 0.0, 0.0], [-v / 2.0, 0.0, 0.0]],
    );
    let dt = 0.0005;
    let params = MdParams {
        dt_rule: Some(DtRule::new(dt, 64.0 * dt, n_c).unwrap()),
        ..friction(mu, dt)
    };
    let mut e = Engine::new(p, bx, params).unwrap();
    let total = (t_end / dt).round() as u64;
    let mut longest = 0;
    while e.step() < total {
        let s = e.dt_level().min(total - e.step());
        e.step_by(s).unwrap();
        longest = longest.max(s);
    }
    let (v0, v1) = (vel_of(&e, 0), vel_of(&e, 1));
    ([v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]], longest)
}

#[test]
fn adaptive_step_keeps_two_body_collisions_within_2e3() {
    // At the longest step the rule allows for each speed (a cold gas's
    // 0.02 to a hot gas's 3, 16 speeds), head on against the closed form
    // and oblique (b = 0.3, 0.6, 0.9) against RK4. Measured with the
    // default n_c = 24: worst 9.3e-4 head on, 1.1e-3 oblique (the fixed
    // step itself reaches 1.0e-3 for b = 0.9 at v = 1).
    let mu: f64 = 0.1;
    let n_c = grancool_md::DEFAULT_STEPS_PER_CONTACT;
    let mut longest_cold = 0;
    for k in 0..16 {
        let v = 0.02 * 1.4f64.powi(k);
        let exact = v * ((1.0 - mu) / (1.0 + mu)).sqrt();
        let (w, longest) = engine_relative_rule(0.0, v, mu, n_c, 4.0 / v);
        let err = (norm(w) - exact).abs() / exact;
        assert!(
            err < 2e-3,
            "v {v}: head-on error {err:.2e} at stride {longest}"
        );
        if v < 0.3 {
            longest_cold = longest_cold.max(longest);
        }
        for b in [0.3, 0.6, 0.9] {
            let rk = rk4_relative(
                [2.0, b, 0.0],
                [-v, 0.0, 0.0],
                mu,
                6.0 / v,
                2e-5 / v.max(1.0),
            );
            let (w, longest) = engine_relative_rule(b, v, mu, n_c, 6.0 / v);
            let err = norm([w[0] - rk[0], w[1] - rk[1], w[2] - rk[2]]) / norm(rk);
            assert!(
                err < 2e-3,
                "b {b} v {v}: error {err:.2e} against RK4 at stride {longest}"
            );
        }
    }
    assert!(
        longest_cold >= 3,
        "the rule should lengthen slow collisions' steps: {longest_cold}"
    );
}

#[test]
fn adaptive_step_error_shrinks_with_more_steps_per_contact() {
    // The rule's parameter is a real accuracy knob: n_c = 48 beats n_c = 12.
    let (mu, v): (f64, f64) = (0.1, 0.2);
    let exact = v * ((1.0 - mu) / (1.0 + mu)).sqrt();
    let err = |n_c: f64| {
        let (w, _) = engine_relative_rule(0.0, v, mu, n_c, 4.0 / v);
        (norm(w) - exact).abs() / exact
    };
    let (coarse, fine) = (err(12.0), err(48.0));
    assert!(
        fine < 0.5 * coarse,
        "n_c 12: {coarse:.2e}, n_c 48: {fine:.2e}"
    );
}
