//! Two-body collisions against closed forms and an independent integrator.

mod common;
use common::*;

use grancool_core::Model;
use grancool_md::{DtRule, Engine, EngineMode, MdParams, Scheme};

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

/// Engine run of a two-particle collision; returns v_1 − v_0 at the end,
/// from the event engine (the contact begins between two of its events:
/// predicted from the free flights) after checking that the stepped engine
/// gives the same to rounding.
fn engine_relative(b: f64, v: f64, mu: f64, dt: f64, scheme: Scheme, t_end: f64) -> [f64; 3] {
    let run = |engine: EngineMode| {
        // Started off the grid of steps: from a distance of exactly 2 these
        // speeds reach r2 on a step's point, where rounding decides whether
        // that step is in contact, and the two engines may see the contact
        // begin a step apart. With the adaptive rule's kinks (module
        // `turn`) the kink's impulse then lands a step later, O(K dt³) in
        // the position (2e-9 of v at v = 0.5, 7e-8 at v = 1, μ = 0.1,
        // measured): not rounding.
        let (p, bx) = two(
            20.0,
            [[9.0, 10.0, 10.0], [11.0 + 3.7e-5, 10.0 + b, 10.0]],
            [[v / 2.0, 0.0, 0.0], [-v / 2.0, 0.0, 0.0]],
        );
        let params = MdParams {
            scheme,
            engine,
            ..friction(mu, dt)
        };
        let mut e = Engine::new(p, bx, params).unwrap();
        assert_eq!(e.in_event(), engine == EngineMode::Event);
        let steps = (t_end / dt).round() as usize;
        for _ in 0..steps {
            e.step_once().unwrap();
        }
        let (v0, v1) = (vel_of(&e, 0), vel_of(&e, 1));
        [v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]]
    };
    let (stepped, event) = (run(EngineMode::Stepped), run(EngineMode::Event));
    let diff = norm([
        stepped[0] - event[0],
        stepped[1] - event[1],
        stepped[2] - event[2],
    ]);
    assert!(
        diff < 1e-9 * v,
        "b {b} v {v} mu {mu}: stepped {stepped:?}, event {event:?}"
    );
    event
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
            // At the fixed step (plain velocity Verlet, no corrections of
            // the engine's module `turn`) the friction is first order:
            // halving dt roughly halves the error.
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
    let (s, ls) = engine_relative_rule_in(EngineMode::Stepped, b, v, mu, n_c, t_end);
    let (e, le) = engine_relative_rule_in(EngineMode::Event, b, v, mu, n_c, t_end);
    let diff = norm([s[0] - e[0], s[1] - e[1], s[2] - e[2]]);
    // Strides up to 64 dt: the rounding of the two drifts reaches 1e-9.
    assert!(diff < 1e-8 * v, "b {b} v {v}: stepped {s:?}, event {e:?}");
    assert_eq!(ls, le, "the two engines took different strides");
    (e, le)
}

fn engine_relative_rule_in(
    engine: EngineMode,
    b: f64,
    v: f64,
    mu: f64,
    n_c: f64,
    t_end: f64,
) -> ([f64; 3], u64) {
    let (p, bx) = two(
        20.0,
        [[9.0, 10.0, 10.0], [11.0, 10.0 + b, 10.0]],
        [[v / 2.0, 0.0, 0.0], [-v / 2.0, 0.0, 0.0]],
    );
    let dt = 0.0005;
    let params = MdParams {
        dt_rule: Some(DtRule::new(dt, 64.0 * dt, n_c).unwrap()),
        engine,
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
    // and oblique (b = 0.3, 0.6, 0.9) against RK4. Measured 2026-12-18
    // with the default n_c = 12 (stride 7 for the cold speeds): worst
    // 1.3e-3 head on, 1.7e-3 oblique. Before the kinks and the turn of the
    // engine's module `turn`, n_c = 12 gave 2.6e-3 and 3.6e-3, and n_c = 24
    // (stride 3) 8.2e-4 and 1.3e-3; μ = 0 at n_c = 12 gave 3.0e-3 head on,
    // and 5e-5 with the kinks.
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
        longest_cold >= 6,
        "the rule should lengthen slow collisions' steps: {longest_cold}"
    );
}

#[test]
fn adaptive_step_error_shrinks_with_more_steps_per_contact() {
    // The rule's parameter is a real accuracy knob: the worst head-on error
    // over cold speeds (the grid's phase at the contact varies with v) at
    // n_c = 32 beats n_c = 8.
    let mu: f64 = 0.1;
    let worst = |n_c: f64| {
        (0..8)
            .map(|k| {
                let v = 0.02 * 1.4f64.powi(k);
                let exact = v * ((1.0 - mu) / (1.0 + mu)).sqrt();
                let (w, _) = engine_relative_rule(0.0, v, mu, n_c, 4.0 / v);
                (norm(w) - exact).abs() / exact
            })
            .fold(0.0, f64::max)
    };
    let (coarse, fine) = (worst(8.0), worst(32.0));
    assert!(
        fine < 0.5 * coarse,
        "n_c 8: {coarse:.2e}, n_c 32: {fine:.2e}"
    );
}

/// Many-body relative dynamics of the contact model (shell force and
/// sliding friction μ |F_n| along each pair's relative velocity), classical
/// RK4 with a small step, written independently of the engine (no stick cap:
/// the sliding contacts below never reach it).
fn rk4_many(
    mut x: Vec<[f64; 3]>,
    mut v: Vec<[f64; 3]>,
    mu: f64,
    t_end: f64,
    h: f64,
) -> Vec<[f64; 3]> {
    let m = Model::default();
    let acc = |x: &[[f64; 3]], v: &[[f64; 3]]| -> Vec<[f64; 3]> {
        let mut a = vec![[0.0; 3]; x.len()];
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                let d: [f64; 3] = std::array::from_fn(|k| x[j][k] - x[i][k]);
                let r = norm(d);
                if r >= m.r2 {
                    continue;
                }
                let f = m.force(r);
                let w: [f64; 3] = std::array::from_fn(|k| v[j][k] - v[i][k]);
                let s = norm(w);
                for k in 0..3 {
                    // On j: the normal push along d, friction against w.
                    let fj = f * d[k] / r - if s > 0.0 { mu * f * w[k] / s } else { 0.0 };
                    a[j][k] += fj / m.mass;
                    a[i][k] -= fj / m.mass;
                }
            }
        }
        a
    };
    let n = x.len();
    let steps = (t_end / h).round() as usize;
    let shift = |y: &[[f64; 3]], dy: &[[f64; 3]], c: f64| -> Vec<[f64; 3]> {
        (0..y.len())
            .map(|i| std::array::from_fn(|k| y[i][k] + c * dy[i][k]))
            .collect()
    };
    for _ in 0..steps {
        let k1x = v.clone();
        let k1v = acc(&x, &v);
        let (x2, v2) = (shift(&x, &k1x, h / 2.0), shift(&v, &k1v, h / 2.0));
        let k2x = v2.clone();
        let k2v = acc(&x2, &v2);
        let (x3, v3) = (shift(&x, &k2x, h / 2.0), shift(&v, &k2v, h / 2.0));
        let k3x = v3.clone();
        let k3v = acc(&x3, &v3);
        let (x4, v4) = (shift(&x, &k3x, h), shift(&v, &k3v, h));
        let k4x = v4;
        let k4v = acc(&x4, &shift(&v, &k3v, h));
        for i in 0..n {
            for k in 0..3 {
                x[i][k] += h / 6.0 * (k1x[i][k] + 2.0 * k2x[i][k] + 2.0 * k3x[i][k] + k4x[i][k]);
                v[i][k] += h / 6.0 * (k1v[i][k] + 2.0 * k2v[i][k] + 2.0 * k3v[i][k] + k4v[i][k]);
            }
        }
    }
    v
}

#[test]
fn a_third_particle_arriving_at_a_pair_in_contact_matches_rk4() {
    // A slow head-on pair (long contact) hit during its contact by a fast
    // third particle from the side: each engine against RK4 of the three
    // bodies, and the event engine, which integrates only the contacted
    // particles and predicts the third one's arrival, against the stepped.
    let mu = 0.1;
    // The pair touches at t = 0.01 for about 0.05 (half a period of the
    // shell, omega = 63); the third particle
    // reaches particle 1 at about t = 0.03.
    let x0 = vec![
        [9.45, 10.0, 10.0],
        [10.551, 10.0, 10.0],
        [10.4, 11.133, 10.05],
    ];
    let v0 = vec![[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0], [0.0, -1.5, 0.0]];
    let t_end = 3.0;
    let rk = rk4_many(x0.clone(), v0.clone(), mu, t_end, 2e-6);
    let dt = 0.0005;
    let mut got = Vec::new();
    for engine in [EngineMode::Stepped, EngineMode::Event] {
        let mut p = grancool_core::Particles::default();
        for k in 0..3 {
            p.push(k as u32, x0[k], v0[k]);
        }
        let params = MdParams {
            engine,
            ..friction(mu, dt)
        };
        let mut e = Engine::new(p, grancool_core::SimBox::new(20.0).unwrap(), params).unwrap();
        let mut most = 0;
        for _ in 0..(t_end / dt).round() as usize {
            e.step_once().unwrap();
            most = most.max(e.n_contacts());
        }
        assert!(
            most >= 2,
            "{engine:?}: the third particle never joined ({most} contacts)"
        );
        let v: Vec<[f64; 3]> = (0..3).map(|id| vel_of(&e, id)).collect();
        for id in 0..3 {
            let d: [f64; 3] = std::array::from_fn(|k| v[id][k] - rk[id][k]);
            assert!(
                norm(d) < 3e-3 * 1.5,
                "{engine:?}, particle {id}: {:?} against RK4 {:?}",
                v[id],
                rk[id]
            );
        }
        got.push(v);
    }
    for (id, (a, b)) in got[0].iter().zip(&got[1]).enumerate() {
        let d: [f64; 3] = std::array::from_fn(|k| a[k] - b[k]);
        assert!(
            norm(d) < 1e-9,
            "particle {id}: stepped and event differ by {}",
            norm(d)
        );
    }
}
