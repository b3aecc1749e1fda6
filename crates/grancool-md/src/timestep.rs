//! The adaptive time step (opt-in): a pure rule from the stiffest collision
//! a step can meet to a step length, in whole multiples of the base step.
//!
//! ## Why a contact sets the step
//! Inside the shell a pair's relative coordinate moves in V(r) with the
//! reduced mass m/2. With a = r − r1 and w = r2 − r1,
//! V = V0 (w/a − 1)², and its curvature is
//! V''(a) = 2 V0 w (3w − 2a) / a⁴: 2 V0 / w² = 2000 at the shell's edge (a
//! harmonic contact of duration t_c = π / ω = 0.050), growing without bound
//! towards the core. A pair whose normal motion carries the energy E (its
//! potential plus the kinetic energy of the normal relative velocity) turns
//! at V = E, that is a = w / (1 + sqrt(E / V0)), where ω² = 2 V''(a) / m is
//! largest. Velocity Verlet resolves the collision when dt is a small part
//! of π / ω.
//!
//! ## The rule
//! E_max is the largest of: every current contact's E, and the energy of the
//! worst contact that can start within the next step, two particles at the
//! fastest speed meeting head on (m/4 (2 v_max)² = m v_max²). Then
//!
//! ```text
//! dt_allowed = π / (n_c ω(E_max)),   stride* = floor(dt_allowed / dt0), clamped to 1..=max_stride
//! ```
//!
//! where dt0 is the base step (the paper's 0.0005) and n_c the steps per
//! contact. The rule never goes below dt0: it only lengthens. The stride
//! falls at once to stride* when a stiffer collision appears, and rises one
//! step at a time, only when dt_allowed exceeds the next stride by 10 %
//! (hysteresis: no flicker at a boundary). Strides are whole multiples of
//! dt0, so every time is an exact multiple of dt0 and the protocol lands on
//! each snapshot and thermo time exactly.

use grancool_core::{Model, ParamError};

/// Headroom dt_allowed must have over the next stride before it is taken.
pub const RAISE_MARGIN: f64 = 1.1;

/// Parameters of the adaptive step rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DtRule {
    /// Largest step, as a multiple of the base step (dt_max / dt0).
    pub max_stride: u64,
    /// Steps per contact n_c: dt ≤ π / (n_c ω) at the stiffest collision.
    pub steps_per_contact: f64,
}

impl DtRule {
    /// The rule for a base step `dt` and a largest step `dt_max` (a whole
    /// multiple of `dt` within 1e-9, so that times stay on the base grid).
    pub fn new(dt: f64, dt_max: f64, steps_per_contact: f64) -> Result<Self, ParamError> {
        if !dt_max.is_finite() || dt_max < dt {
            return Err(ParamError::new(
                "dt_max",
                format!("must be finite and at least dt = {dt}, got {dt_max}"),
            ));
        }
        let k = dt_max / dt;
        if (k - k.round()).abs() > 1e-9 * k {
            return Err(ParamError::new(
                "dt_max",
                format!("must be a whole multiple of dt = {dt}, got {dt_max} ({k:.4} dt)"),
            ));
        }
        let rule = Self {
            max_stride: k.round() as u64,
            steps_per_contact,
        };
        rule.validate()?;
        Ok(rule)
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        if self.max_stride == 0 || self.max_stride > 1 << 20 {
            return Err(ParamError::new(
                "dt_max",
                format!(
                    "must be 1 to 2^20 base steps, got {} base steps",
                    self.max_stride
                ),
            ));
        }
        if !self.steps_per_contact.is_finite() || self.steps_per_contact < 4.0 {
            return Err(ParamError::new(
                "dt_steps_per_contact",
                format!("must be at least 4, got {}", self.steps_per_contact),
            ));
        }
        Ok(())
    }

    /// dt_allowed in units of the base step `dt0`.
    pub fn allowed_stride(&self, model: &Model, dt0: f64, e_max: f64) -> f64 {
        std::f64::consts::PI / (self.steps_per_contact * omega_at(model, e_max) * dt0)
    }

    /// The stride after `level`, given dt_allowed in base steps (see the
    /// module docs). NaN (a broken state) falls to 1.
    pub fn next_level(&self, level: u64, allowed: f64) -> u64 {
        let target = if allowed.is_nan() {
            1
        } else {
            (allowed.floor().max(1.0) as u64).min(self.max_stride)
        };
        if target < level {
            target
        } else if level < self.max_stride && allowed >= (level + 1) as f64 * RAISE_MARGIN {
            level + 1
        } else {
            level.max(1)
        }
    }
}

/// Angular frequency of the relative motion at the turning point of a pair
/// whose normal motion carries the energy `e` (≥ 0): ω² = 2 V''(a) / m at
/// a = w / (1 + sqrt(e / V0)).
pub fn omega_at(model: &Model, e: f64) -> f64 {
    let w = model.r2 - model.r1;
    let a = w / (1.0 + (e.max(0.0) / model.v0_shell).sqrt());
    let curv = 2.0 * model.v0_shell * w * (3.0 * w - 2.0 * a) / a.powi(4);
    (2.0 * curv / model.mass).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn omega_is_the_harmonic_one_for_a_grazing_contact() {
        let m = Model::default();
        // k = 2 V0 / w² = 2000, reduced mass 1/2: ω = sqrt(4000).
        let w0 = omega_at(&m, 0.0);
        assert!((w0 - 4000f64.sqrt()).abs() < 1e-9, "{w0}");
        // t_c = π / ω = 0.0497.
        assert!((std::f64::consts::PI / w0 - 0.0497).abs() < 1e-4);
    }

    #[test]
    fn omega_matches_a_numerical_second_derivative_at_the_turning_point() {
        let m = Model::default();
        for e in [0.01, 0.3, 2.0, 20.0] {
            // Turning point by bisection on V(r) = e, independent of the
            // closed form.
            let (mut lo, mut hi) = (m.r1 + 1e-9, m.r2);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if m.energy(mid) > e {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let r = 0.5 * (lo + hi);
            let h = 1e-6 * (r - m.r1);
            let d2 = (m.energy(r + h) - 2.0 * m.energy(r) + m.energy(r - h)) / (h * h);
            let want = (2.0 * d2 / m.mass).sqrt();
            let got = omega_at(&m, e);
            assert!((got - want).abs() < 1e-4 * want, "e {e}: {got} vs {want}");
        }
    }

    #[test]
    fn stiffer_collisions_allow_shorter_steps() {
        let m = Model::default();
        let r = DtRule::new(0.0005, 0.002, 24.0).unwrap();
        let (mut last_w, mut last_s) = (0.0, f64::INFINITY);
        for e in [0.0, 0.01, 0.1, 1.0, 10.0, 100.0] {
            let w = omega_at(&m, e);
            assert!(w.is_finite() && w > last_w, "e {e}: omega {w}");
            let s = r.allowed_stride(&m, 0.0005, e);
            assert!(s < last_s, "e {e}: stride {s} not below {last_s}");
            (last_w, last_s) = (w, s);
        }
    }

    #[test]
    fn level_falls_at_once_and_rises_one_at_a_time_with_margin() {
        let r = DtRule {
            max_stride: 8,
            steps_per_contact: 12.0,
        };
        assert_eq!(r.next_level(6, 2.5), 2, "falls straight to the target");
        assert_eq!(r.next_level(2, 7.9), 3, "rises by one");
        assert_eq!(r.next_level(3, 4.3), 3, "4.3 < 4 x 1.1: no rise");
        assert_eq!(r.next_level(3, 4.5), 4);
        assert_eq!(r.next_level(8, 100.0), 8, "capped at max_stride");
        assert_eq!(r.next_level(4, 0.3), 1, "never below the base step");
        assert_eq!(r.next_level(4, f64::NAN), 1);
        // No flicker: a value oscillating around 4 keeps the level at 3 or 4.
        let mut l = 3;
        let mut changes = 0;
        for k in 0..100 {
            let a = if k % 2 == 0 { 4.05 } else { 4.35 };
            let n = r.next_level(l, a);
            changes += (n != l) as u32;
            l = n;
        }
        assert!(changes == 0, "{changes} changes");
    }

    #[test]
    fn dt_max_must_be_a_multiple_of_dt() {
        assert_eq!(DtRule::new(0.0005, 0.002, 24.0).unwrap().max_stride, 4);
        assert!(DtRule::new(0.0005, 0.0012, 12.0).is_err());
        assert!(DtRule::new(0.0005, 0.0001, 12.0).is_err());
        assert!(DtRule::new(0.0005, 0.004, 1.0).is_err());
    }
}
