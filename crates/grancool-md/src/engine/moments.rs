//! Running sums of the velocity moments (issue #38 item 5: thermo rows in
//! O(1) late): Σ v_k, Σ v_k², Σ v_k⁴ (k = x, y, z) kept exactly, in fixed
//! point, so that adding a particle's new velocity and taking its old one
//! away never drifts and the order of the updates (and the thread count)
//! cannot show in the result: the running sums equal a recount bit for
//! bit, and a restored run's sums are the uninterrupted run's.
//!
//! A term is its f64 value times 2^80 (a power of two scales without
//! rounding), rounded to the nearest integer. 2^80 resolves v⁴ at T = 1e-7
//! (about 1e-14, t ≈ 10⁴) to about 1e-10 of itself, unbiased, so a sum of
//! many such terms to better than that; terms below 2^20 (|v| < 32,
//! which a gas started at T = 1 never reaches: P(|v_k| > 32) ≈ e^-512)
//! keep the sum of 2^27 particles (1.3e8) inside an i128 (2^20 · 2^80 ·
//! 2^27 = 2^127). A term outside that range (a NaN, a blown-up run) makes
//! the sums unrepresentable: the engine then sums in f64 as before (which
//! shows the NaN) until the next recount.

use grancool_core::Particles;
use rayon::prelude::*;

/// 2^80: the fixed point's scale.
const SCALE: f64 = 1_208_925_819_614_629_174_706_176.0;
/// Largest |term| taken (2^20).
const LIMIT: f64 = 1_048_576.0;

/// Σ v_k (0..3), Σ v_k² (3..6), Σ v_k⁴ (6..9), in units of 2^-80.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct MomentSums(pub(super) [i128; 9]);

/// x · 2^80 rounded to the nearest integer, half away from zero (what
/// `(x * SCALE).round() as i128` gives, exactly) from x's bits: the float
/// to i128 conversion is a library call, about half of a late thermo row's
/// 1.4 ms at N = 400000 (0.68 ms without it).
#[inline]
fn fixed(x: f64) -> Option<i128> {
    if x.is_nan() || x.abs() >= LIMIT {
        return None;
    }
    let bits = x.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32;
    if exp == 0 {
        // Zero or subnormal: below 2^-1022, 0 at this scale.
        return Some(0);
    }
    // |x| = mant · 2^(exp − 1075), so |x| · 2^80 = mant · 2^shift.
    let mant = (bits & ((1u64 << 52) - 1)) | (1u64 << 52);
    let shift = exp - 1075 + 80;
    let mag: i128 = if shift >= 0 {
        i128::from(mant) << shift
    } else if shift > -64 {
        i128::from(((mant >> (-shift - 1)) + 1) >> 1)
    } else {
        0
    };
    Some(if bits >> 63 == 1 { -mag } else { mag })
}

impl MomentSums {
    /// One velocity's nine terms (None: not representable).
    #[inline]
    pub(super) fn terms(v: [f64; 3]) -> Option<[i128; 9]> {
        let mut t = [0i128; 9];
        for k in 0..3 {
            t[k] = fixed(v[k])?;
            t[3 + k] = fixed(v[k] * v[k])?;
            t[6 + k] = fixed(v[k].powi(4))?;
        }
        Some(t)
    }

    /// The sums over every particle's velocity in the engine's arrays.
    pub(super) fn of(p: &Particles) -> Option<Self> {
        (0..p.len())
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| Self::terms([p.vx[i], p.vy[i], p.vz[i]]).map(Self))
            .try_reduce(Self::default, |a, b| Some(a.plus(&b)))
    }

    #[must_use]
    pub(super) fn plus(mut self, o: &Self) -> Self {
        for (a, b) in self.0.iter_mut().zip(o.0) {
            *a += b;
        }
        self
    }

    /// One particle's velocity changed from `old` to `new` (false: not
    /// representable; the sums are then to be dropped).
    #[inline]
    #[must_use]
    pub(super) fn replace(&mut self, old: [f64; 3], new: [f64; 3]) -> bool {
        let (Some(o), Some(n)) = (Self::terms(old), Self::terms(new)) else {
            return false;
        };
        for k in 0..9 {
            self.0[k] += n[k] - o[k];
        }
        true
    }

    /// The sums as f64 (each rounded once).
    pub(super) fn to_f64(self) -> [f64; 9] {
        self.0.map(|s| s as f64 / SCALE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn updates_in_any_order_equal_a_recount_and_f64_sums_to_rounding() {
        // 1000 velocities changed 20000 times in a pseudo-random order: the
        // running sums equal the recount exactly; against a plain f64 sum
        // of the same terms they agree to rounding.
        let n = 1000;
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut p = Particles::with_capacity(n);
        for i in 0..n {
            p.push(i as u32, [0.0; 3], [next(), next(), next()]);
        }
        let mut s = MomentSums::of(&p).unwrap();
        for _ in 0..20000 {
            let i = ((next() + 0.5) * n as f64) as usize % n;
            let old = [p.vx[i], p.vy[i], p.vz[i]];
            let new = [next() * 1e-2, next() * 2.0, next()];
            (p.vx[i], p.vy[i], p.vz[i]) = (new[0], new[1], new[2]);
            assert!(s.replace(old, new));
        }
        assert_eq!(s, MomentSums::of(&p).unwrap());
        let f = s.to_f64();
        for k in 0..3 {
            let v: Vec<f64> = match k {
                0 => p.vx.clone(),
                1 => p.vy.clone(),
                _ => p.vz.clone(),
            };
            let (s1, s2, s4) = (
                v.iter().sum::<f64>(),
                v.iter().map(|x| x * x).sum::<f64>(),
                v.iter().map(|x| x.powi(4)).sum::<f64>(),
            );
            assert!((f[k] - s1).abs() < 1e-12, "{k}: {} {}", f[k], s1);
            assert!((f[3 + k] / s2 - 1.0).abs() < 1e-13);
            assert!((f[6 + k] / s4 - 1.0).abs() < 1e-13);
        }
    }

    #[test]
    fn the_bit_conversion_is_the_float_one() {
        // Against the plain float conversion over magnitudes 1e-30 to 1e6,
        // both signs, values at exact halves of the scale included.
        let mut x = 1e-30f64;
        while x < 1e6 {
            for y in [x, -x, x * 1.000_000_1, x * 0.999_999_9] {
                assert_eq!(fixed(y), Some((y * SCALE).round() as i128), "{y:e}");
            }
            x *= 1.37;
        }
        for k in [1.5, 2.5, -0.5, 3.5, 1.0] {
            let y = k / SCALE;
            assert_eq!(fixed(y), Some((y * SCALE).round() as i128), "{y:e}");
        }
        assert_eq!(fixed(0.0), Some(0));
        assert_eq!(fixed(-0.0), Some(0));
        assert_eq!(fixed(f64::MIN_POSITIVE / 4.0), Some(0));
    }

    #[test]
    fn a_term_out_of_range_refuses_the_sums() {
        assert!(MomentSums::terms([f64::NAN, 0.0, 0.0]).is_none());
        assert!(MomentSums::terms([0.0, 40.0, 0.0]).is_none());
        let mut s = MomentSums::default();
        assert!(!s.replace([0.0; 3], [f64::INFINITY, 0.0, 0.0]));
        assert!(MomentSums::terms([30.0, -2.0, 1e-9]).is_some());
    }
}
