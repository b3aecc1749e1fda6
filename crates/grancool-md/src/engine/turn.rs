//! The friction of a binary contact in the step where its normal relative
//! velocity reverses (the split scheme's second order across the turn).
//!
//! In the split scheme a contact's velocity update at step k is the
//! symmetric kick A(h/2) B(h) A(h/2) around the point x_k: the normal
//! impulse h F_k in two halves and the friction flow B between them, which
//! shrinks the relative velocity w along itself by μ (2 F / m) h (to zero
//! at most: the stick limit). That splitting is second order while w keeps
//! its direction, but the friction's direction jumps where the normal part
//! of w changes sign, and in the step that contains the turn the whole
//! friction impulse takes one side's sign: an error of order μ (2 F / m) h
//! per collision, first order in the step. Measured on the two-body
//! collisions of `tests/collisions.rs` (head on, μ = 0.1, cold speeds
//! 0.02-0.2), 2026-12-17: 9.7e-4 at 24 steps per contact and 2.8e-3 at 12.
//!
//! For a contact that is each particle's only one, the pair's relative
//! velocity over that one impulse obeys dw/dτ = −a n − μ a ŵ (a = 2 F / m,
//! τ ∈ [0, h], the force and the normal held at x_k as velocity Verlet
//! holds them). Where the normal part reverses within the impulse, this
//! flow is integrated in [`TURN_SUBSTEPS`] symmetric sub-steps, each with
//! B exact, and the friction's share of the result replaces B(h): the
//! turn's error shrinks by the sub-step count, and every other step keeps
//! the plain B(h) unchanged. Both engines call [`turn_friction`], so they
//! stay equal to rounding.
//!
//! The kinks ([`kink_impulse`]) are the other half. Both apply only in a
//! step longer than the base step (`Engine::corrected`): a step of dt
//! stays the paper's plain velocity Verlet.

use grancool_core::Model;

/// Per chunk of particles, the kinks found in a step, in the contacts'
/// order: (i, j, the velocity change of j, the energy friction removes).
pub(super) type Kinks = Vec<Vec<(u32, u32, [f64; 3], f64)>>;

/// Sub-steps of the kick-friction flow in a turning step.
pub(super) const TURN_SUBSTEPS: u32 = 16;

/// The friction's change of w = v_i − v_j in a step of length `h` whose
/// second half-kick has been applied (`w_mid`), for a binary contact with
/// unit normal `n` (from i to j) and normal acceleration `a` = 2 F / m of
/// the relative coordinate: `None` unless the normal part of w reverses
/// within the step's impulse (then the plain friction flow is exact to the
/// splitting's order), else the change and whether w came to rest.
#[inline]
pub(super) fn turn_friction(
    w_mid: [f64; 3],
    n: [f64; 3],
    a: f64,
    mu: f64,
    h: f64,
) -> Option<([f64; 3], bool)> {
    // w before the impulse: the second half-kick moved it by −(h/2) a n.
    let w0: [f64; 3] = std::array::from_fn(|q| w_mid[q] + 0.5 * h * a * n[q]);
    let un = w0[0] * n[0] + w0[1] * n[1] + w0[2] * n[2];
    // Approaching (w·n > 0) at the start, and stopped by the impulse with
    // its friction, h a (1 + μ) at most: the turn may lie inside.
    if !(un > 0.0 && un < h * a * (1.0 + mu)) {
        return None;
    }
    let d = h / f64::from(TURN_SUBSTEPS);
    let half = 0.5 * d * a;
    let shrink = mu * a * d;
    let mut w = w0;
    let mut rest = false;
    for _ in 0..TURN_SUBSTEPS {
        for q in 0..3 {
            w[q] -= half * n[q];
        }
        let s = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        if shrink >= s {
            w = [0.0; 3];
            rest = true;
        } else {
            let k = 1.0 - shrink / s;
            w = w.map(|c| c * k);
        }
        for q in 0..3 {
            w[q] -= half * n[q];
        }
    }
    // The friction's share: the flow's end less the plain normal impulse.
    Some((std::array::from_fn(|q| w[q] - (w0[q] - h * a * n[q])), rest))
}

/// The normal impulse that velocity Verlet misses where a pair crosses
/// r2 within a step (the kink of V'' there), on each particle, repulsive:
/// from `d` = x_j − x_i now and the drift's relative velocity `u` = v_j −
/// v_i over the step of length `h`, for a pair inside r2 at one end of the
/// step and outside at the other (else 0). Near r2 the force grows as
/// k_s δ (k_s = 2 V0 / (r2 − r1)², δ = r2 − r), so along the flight it is
/// K (t − t_c) after the crossing, K = k_s times the normal speed there.
/// With the kicks at the steps' points, the half-cells around them see
/// ½ K (s − h/2)² less impulse than that ramp gives, s being the time
/// between the crossing and the point inside, whichever side of the half
/// step it falls (the same at the exit, by time reversal).
#[inline]
pub(super) fn kink_impulse(d: [f64; 3], u: [f64; 3], h: f64, r2: f64, k_s: f64) -> f64 {
    // Separation at the step's start, and |p + τ u|² = r2² for τ in [0, h].
    let p: [f64; 3] = std::array::from_fn(|q| d[q] - h * u[q]);
    let a = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    let b = p[0] * u[0] + p[1] * u[1] + p[2] * u[2];
    let c0 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - r2 * r2;
    let c1 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - r2 * r2;
    let disc = b * b - a * c0;
    if a == 0.0 || disc < 0.0 || (c0 < 0.0) == (c1 < 0.0) {
        return 0.0;
    }
    let root = disc.sqrt();
    // Entering: the earlier root, s after it; leaving: the later, s before.
    let (tau, s) = if c0 >= 0.0 {
        let t = (-b - root) / a;
        (t, h - t)
    } else {
        let t = (-b + root) / a;
        (t, t)
    };
    if !(0.0..=h).contains(&tau) {
        return 0.0;
    }
    let vn = (b + tau * a).abs() / r2;
    let e = s - 0.5 * h;
    0.5 * k_s * vn * e * e
}

/// [`kink_impulse`] as the velocity change of j (i takes the opposite),
/// with the friction μ of the missed impulse along v_i − v_j, and the
/// kinetic energy that friction removes (for the energy balance); `None`
/// where the pair did not cross r2 in the step.
#[inline]
pub(super) fn kink_dv(
    d: [f64; 3],
    u: [f64; 3],
    h: f64,
    model: &Model,
    mu: f64,
) -> Option<([f64; 3], f64)> {
    let w = model.r2 - model.r1;
    let k_s = 2.0 * model.v0_shell / (w * w);
    let jn = kink_impulse(d, u, h, model.r2, k_s);
    if jn == 0.0 {
        return None;
    }
    let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let s = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    let fr = if s > 0.0 { mu / s } else { 0.0 };
    let m = model.mass;
    let g = std::array::from_fn(|q| jn / m * (d[q] / r - fr * u[q]));
    // m (δ·u + |δ|²) for the friction part δ = −(μ jn / m) û.
    let f = if s > 0.0 { mu * jn / m } else { 0.0 };
    Some((g, m * (f * s - f * f)))
}

/// The widest a pair's distance can change in a step of length `h` whose
/// fastest speed is `vmax`, with room for rounding: only pairs within it of
/// r2 can have crossed.
#[inline]
pub(super) fn kink_reach(h: f64, vmax: f64) -> f64 {
    2.0 * h * vmax * (1.0 + 1e-9) + 1e-12
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_on_turn_matches_the_exact_one_dimensional_flow() {
        // Along the normal only: du/dτ = −a (1 + μ) while u > 0 and
        // −a (1 − μ) after, so u(h) = −a (1 − μ) (h − u0 / (a (1 + μ))).
        let (a, mu, h) = (3.0, 0.1, 0.01);
        for frac in [0.05, 0.3, 0.6, 0.95] {
            let u0 = frac * a * h;
            let exact = -a * (1.0 - mu) * (h - u0 / (a * (1.0 + mu)));
            let n = [1.0, 0.0, 0.0];
            let w_mid = [u0 - 0.5 * h * a, 0.0, 0.0];
            let (dw, rest) = turn_friction(w_mid, n, a, mu, h).expect("a turn");
            let got = u0 - h * a + dw[0];
            // Sub-steps of h / 16 bound the turn's error by about μ a h / 16.
            assert!(
                (got - exact).abs() < mu * a * h / 16.0,
                "u0 {u0}: {got} against {exact}"
            );
            // In one dimension w passes through zero within a sub-step.
            let _ = rest;
            assert!(dw[1] == 0.0 && dw[2] == 0.0);
        }
    }

    #[test]
    fn kink_impulse_is_what_the_point_kicks_miss_of_a_ramp() {
        // A pair flying straight at normal speed vn crosses r2 at t_c; the
        // force k_s vn (t − t_c)⁺ over the half-cells around the points,
        // by fine quadrature, against the kicks h F(t_k) at the points.
        let (r2, k_s, h, vn) = (1.1, 2000.0, 0.004, 0.05);
        for s in [0.0001, 0.3, 0.5, 0.7, 0.999] {
            let s = s * h;
            // Entering: the point inside at t = 0, the crossing s before.
            let t_c = -s;
            let d = [r2 - vn * s, 0.0, 0.0];
            let u = [-vn, 0.0, 0.0];
            let got = kink_impulse(d, u, h, r2, k_s);
            let ramp = |t: f64| k_s * vn * (t - t_c).max(0.0);
            let fine = 200_000;
            let (lo, hi) = (-1.5 * h, 3.5 * h);
            let dt = (hi - lo) / fine as f64;
            let exact: f64 = (0..fine)
                .map(|q| ramp(lo + (q as f64 + 0.5) * dt) * dt)
                .sum();
            // The points −1..=3 and their cells, [−1.5 h, 3.5 h] in all.
            let kicks: f64 = (-1..=3).map(|k| h * ramp(k as f64 * h)).sum();
            let missed = exact - kicks;
            assert!(
                (got - missed).abs() < 1e-6 * missed.abs().max(1e-12) + 1e-14,
                "s/h {}: {got:e} against {missed:e}",
                s / h
            );
        }
    }

    #[test]
    fn kink_impulse_is_zero_without_a_crossing() {
        let (r2, k_s, h) = (1.1, 2000.0, 0.004);
        // Inside at both ends, outside at both ends.
        assert_eq!(
            kink_impulse([1.05, 0.0, 0.0], [-0.1, 0.0, 0.0], h, r2, k_s),
            0.0
        );
        assert_eq!(
            kink_impulse([1.5, 0.0, 0.0], [-0.1, 0.0, 0.0], h, r2, k_s),
            0.0
        );
        // Leaving: the same formula by time reversal.
        let e = kink_impulse([1.1 + 0.1 * 0.3 * h, 0.0, 0.0], [0.1, 0.0, 0.0], h, r2, k_s);
        let want = 0.5 * k_s * 0.1 * (0.7 * h - 0.5 * h).powi(2);
        assert!((e - want).abs() < 1e-9 * want, "{e} against {want}");
    }

    #[test]
    fn no_turn_no_change_of_scheme() {
        let n = [0.0, 1.0, 0.0];
        // Still approaching after the impulse, and receding before it.
        assert!(turn_friction([0.0, 0.5, 0.1], n, 1.0, 0.1, 0.01).is_none());
        assert!(turn_friction([0.0, -0.5, 0.1], n, 1.0, 0.1, 0.01).is_none());
    }

    #[test]
    fn friction_only_removes_energy_and_keeps_the_normal_impulse_sign() {
        let n = [0.6, 0.8, 0.0];
        let (a, mu, h) = (2.0, 0.3, 0.02);
        let w_mid = [0.01, 0.0, 0.02];
        let (dw, _) = turn_friction(w_mid, n, a, mu, h).expect("a turn");
        // Friction opposes motion: the flow's end is slower than without it.
        let w0: [f64; 3] = std::array::from_fn(|q| w_mid[q] + 0.5 * h * a * n[q]);
        let plain: [f64; 3] = std::array::from_fn(|q| w0[q] - h * a * n[q]);
        let end: [f64; 3] = std::array::from_fn(|q| plain[q] + dw[q]);
        let sq = |v: [f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        assert!(sq(end) < sq(plain));
        // Its size is bounded by μ times the normal impulse.
        assert!(sq(dw).sqrt() <= mu * a * h * (1.0 + 1e-12));
    }
}
