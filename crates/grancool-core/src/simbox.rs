//! The cubic periodic box.

use crate::ParamError;

/// A cubic box of side `l` with periodic boundaries; coordinates in [0, l).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimBox {
    pub l: f64,
}

impl SimBox {
    pub fn new(l: f64) -> Result<Self, ParamError> {
        crate::validate_positive("l", l)?;
        Ok(Self { l })
    }

    /// Box side for `n` particles at number density `density`.
    pub fn for_density(n: usize, density: f64) -> Result<Self, ParamError> {
        crate::validate_positive("density", density)?;
        if n == 0 {
            return Err(ParamError::new("n", "must be at least 1"));
        }
        Self::new((n as f64 / density).cbrt())
    }

    pub fn volume(&self) -> f64 {
        self.l * self.l * self.l
    }

    /// Minimum-image component of a separation. Exactly antisymmetric:
    /// `min_image(-d) == -min_image(d)`, which keeps Newton's third law exact.
    #[inline]
    pub fn min_image(&self, d: f64) -> f64 {
        min_image(d, self.l, 0.5 * self.l)
    }

    /// Wraps a coordinate into [0, l) (valid for |x| < 2 l).
    #[inline]
    pub fn wrap(&self, x: f64) -> f64 {
        // Selects rather than jumps: the MD drift calls this 3 times a
        // particle-step.
        let down = if x >= self.l { self.l } else { 0.0 };
        let up = if x < 0.0 { self.l } else { 0.0 };
        let y = x - down + up;
        // x = -tiny gives y = l after rounding; keep the half-open interval.
        if y >= self.l { 0.0 } else { y }
    }

    /// Minimum-image distance squared between two points.
    #[inline]
    pub fn dist2(&self, a: [f64; 3], b: [f64; 3]) -> f64 {
        let dx = self.min_image(b[0] - a[0]);
        let dy = self.min_image(b[1] - a[1]);
        let dz = self.min_image(b[2] - a[2]);
        dx * dx + dy * dy + dz * dz
    }
}

/// [`SimBox::min_image`] for a box side `l` and `half` = l / 2 given once:
/// branch-free (selects, not jumps), as the engine's list and force loops
/// call it three times a pair.
// The engine's hot loops must inline it across the crate boundary.
#[allow(clippy::inline_always)]
#[inline(always)]
pub fn min_image(d: f64, l: f64, half: f64) -> f64 {
    let up = if d > half { l } else { 0.0 };
    let down = if d < -half { l } else { 0.0 };
    d - up + down
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_image_is_antisymmetric_and_short() {
        let b = SimBox::new(10.0).unwrap();
        for &d in &[0.0, 1.0, 4.9, 5.1, 9.9, -3.0, -7.5] {
            let m = b.min_image(d);
            assert_eq!(b.min_image(-d), -m);
            assert!(m.abs() <= 5.0, "{d} -> {m}");
            assert!(((d - m) / 10.0 - ((d - m) / 10.0).round()).abs() < 1e-12);
        }
    }

    #[test]
    fn wrap_stays_half_open() {
        let b = SimBox::new(3.0).unwrap();
        assert_eq!(b.wrap(3.0), 0.0);
        assert_eq!(b.wrap(-1e-300), 0.0);
        assert!((b.wrap(-0.5) - 2.5).abs() < 1e-15);
        assert!((b.wrap(3.25) - 0.25).abs() < 1e-15);
    }

    #[test]
    fn density_box() {
        let b = SimBox::for_density(400_000, 0.514).unwrap();
        assert!(
            (b.l.powi(3) * 0.514 - 400_000.0).abs() < 1e-6 && (b.l - 92.0).abs() < 0.05,
            "{}",
            b.l
        );
        assert!(SimBox::for_density(0, 0.5).is_err());
        assert_eq!(SimBox::for_density(10, -1.0).unwrap_err().field, "density");
    }
}
