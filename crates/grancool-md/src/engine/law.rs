//! The friction law of physics §1 for one contact over one sub-step: the
//! one definition that the stepped engine's kernel and the event engine
//! both call (a new friction law is written here alone).
//!
//! Coulomb friction along the relative velocity, |F_f| = μ |F_n|, as an
//! impulse over the sub-step `h`, capped at the stick limit (it never
//! reverses the pair's relative velocity; the cap is shared among the
//! contacts of both particles); an isolated pair's turning step takes the
//! kick-friction flow of module `turn` instead.

use super::turn::turn_friction;

/// What one contact's friction does in a sub-step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Friction {
    /// The velocity change particle i loses and j gains: v_i −= w,
    /// v_j += w (equal masses).
    pub(super) w: [f64; 3],
    /// 1 where the pair comes to rest relative to each other (the cap binds,
    /// the turn's flow stops, or it was at rest), else 0.
    pub(super) stuck: usize,
}

/// The friction of a contact with relative velocity `vr` = v_i − v_j, unit
/// normal `n` (from i to j) and normal force `f` (> 0), over a sub-step `h`.
/// `shared` is the contacts of i and j together (the cap's share), `turn`
/// whether the turning-step flow applies (the split scheme's corrections
/// on an isolated pair: both particles in this contact only).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(super) fn contact_friction(
    vr: [f64; 3],
    n: [f64; 3],
    f: f64,
    m: f64,
    mu: f64,
    h: f64,
    shared: u32,
    turn: bool,
) -> Friction {
    let s = (vr[0] * vr[0] + vr[1] * vr[1] + vr[2] * vr[2]).sqrt();
    if s == 0.0 {
        return Friction {
            w: [0.0; 3],
            stuck: 1,
        };
    }
    if turn && let Some((dw, rest)) = turn_friction(vr, n, 2.0 * f / m, mu, h) {
        return Friction {
            w: dw.map(|d| -0.5 * d),
            stuck: usize::from(rest),
        };
    }
    let cap = m * s / f64::from(shared);
    let slide = mu * f * h;
    let jm = slide.min(cap) / (m * s);
    Friction {
        w: vr.map(|r| jm * r),
        stuck: usize::from(slide >= cap),
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    #[test]
    fn sliding_takes_coulombs_impulse_and_the_cap_stops_exactly() {
        let (m, mu, f, h) = (1.0, 0.1, 50.0, 1e-3);
        let vr = [0.3, -0.4, 1.2];
        let s = 1.3;
        let n = [0.0, 0.0, 1.0];
        // Sliding: each particle takes mu |F_n| h along -vr (i) and +vr (j).
        let fr = contact_friction(vr, n, f, m, mu, h, 2, false);
        let w = (fr.w[0].powi(2) + fr.w[1].powi(2) + fr.w[2].powi(2)).sqrt();
        assert!((w - mu * f * h / m).abs() < 1e-15, "{w}");
        for k in 0..3 {
            assert!((fr.w[k] / w - vr[k] / s).abs() < 1e-15);
        }
        assert_eq!(fr.stuck, 0);
        // A step's impulse past the stick limit: the pair stops, no reversal.
        let fr = contact_friction(vr, n, f, m, mu, 1.0, 2, false);
        assert_eq!(fr.stuck, 1);
        for k in 0..3 {
            assert!((vr[k] - 2.0 * fr.w[k]).abs() < 1e-15, "{:?}", fr.w);
        }
        // Shared among 4 contacts: a quarter of the stop each, never more.
        let fr = contact_friction(vr, n, f, m, mu, 1.0, 4, false);
        for k in 0..3 {
            assert!((vr[k] - 2.0 * fr.w[k] - 0.5 * vr[k]).abs() < 1e-15);
        }
        // At rest relative to each other: nothing, counted as stuck.
        let fr = contact_friction([0.0; 3], n, f, m, mu, h, 2, true);
        assert_eq!((fr.w, fr.stuck), ([0.0; 3], 1));
    }

    #[test]
    fn friction_never_adds_energy_nor_reverses_the_relative_velocity() {
        // Random cases, turn flow included: |vr'| <= |vr| and vr' . vr >= 0.
        let mut x: u64 = 99;
        let mut u = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..20000 {
            let vr = [u(), u(), u()];
            let mut n = [u(), u(), u()];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            n = n.map(|c| c / l);
            let f = 100.0 * (u() + 0.5);
            let h = 1e-3 * (u() + 0.5);
            let turn = u() > 0.0;
            let fr = contact_friction(vr, n, f, 1.0, 0.3, h, 2, turn);
            let after: Vec<f64> = (0..3).map(|k| vr[k] - 2.0 * fr.w[k]).collect();
            let s0: f64 = vr.iter().map(|a| a * a).sum();
            let s1: f64 = after.iter().map(|a| a * a).sum();
            let dot: f64 = (0..3).map(|k| vr[k] * after[k]).sum();
            assert!(s1 <= s0 * (1.0 + 1e-12), "{vr:?} {after:?}");
            assert!(dot >= -1e-15, "reversed: {vr:?} {after:?}");
        }
    }
}
