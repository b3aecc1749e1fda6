//! # grancool-correlate
//!
//! Fourth stage of the pipeline (init → md → coarse → **correlate** → scale):
//! physics §5 as pure data in, data out, for any field on a periodic M³ grid
//! with one or more components (the order parameter ψ has three, the density
//! one). The CLI's `correlate` stage reads grid files and writes the long
//! tables (`corr/1`, `struct/1`, `lengths/3`, docs/schemas.md).
//!
//! With a = L / M the cell side and N = M³ grid points:
//!
//! - C(r) = ⟨φ(R)·φ(R + r)⟩ − ⟨φ⟩·⟨φ⟩, averaged over all R, by
//!   Wiener-Khinchin: F(k) = Σ_R φ(R) e^{−ik·R} (rustfft, a 3D transform as
//!   three passes of 1D transforms, rows in parallel), C(r) = IFFT(|F|²)/N²
//!   with the k = 0 mode dropped (which subtracts the mean); then
//!   normalised to C(0) = 1.
//! - S(k) = a³ Σ_r C(r) e^{−ik·r}: the Fourier transform of the normalised C
//!   (so Σ_k S(k) / (N a³) = C(0) = 1).
//! - Spherical averages: C in shells one grid spacing wide (shell b holds
//!   |r| / a in [b − ½, b + ½), minimum-image r, |r| ≤ M a / 2), S in shells
//!   of width 2π / L (|k| L / 2π in [b − ½, b + ½), |k| ≤ π M / L). Each shell
//!   reports the mean |r| or |k| of its points, the mean value and the count.
//! - L(t): the first r at which the shell-averaged C falls to 0.5, linearly
//!   interpolated between the bracketing shells; None when C stays above.
//!   Beside it ([`Lengths`]), estimators that do not move with the amplitude
//!   of C's smooth part: C's first zero, the integral of C up to it,
//!   2π / ⟨k⟩ from S, and the 0.5 crossing of C / A, where A = C(0+) is
//!   extrapolated linearly from the first two shells past r = 0 (C(0) = 1
//!   holds the cell-to-cell noise of a few particles per cell, a nugget).
//! - [`analyse_masked`]: the correlation of a field over pairs of occupied
//!   cells only (voids are not part of the velocity field):
//!   C_m(r) = Σ_R m ψ(R)·m ψ(R+r) / Σ_R m(R) m(R+r) − |⟨ψ⟩_occ|², both sums
//!   by FFT of m ψ and of the occupancy m, normalised to C_m(0) = 1. C_m is
//!   a ratio of correlations, not positive definite: its S may dip below 0.

/// This crate's version: part of the cache key of what its stage computes.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

use std::sync::Arc;

use rayon::prelude::*;
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};

/// A spherically averaged function of |r| or |k|.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Shells {
    /// Mean |r| (units of R1) or |k| (units of 1/R1) of the shell's points.
    pub x: Vec<f64>,
    /// Mean value over the shell.
    pub y: Vec<f64>,
    /// Grid points (or modes) in the shell.
    pub count: Vec<u64>,
}

/// The length estimators of one field at one time (units of R1; None where
/// C never reaches the level, or the field is uniform).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Lengths {
    /// C = 0.5 (the paper's).
    pub half: Option<f64>,
    /// First zero of C.
    pub zero: Option<f64>,
    /// ∫ C dr from 0 to the first zero (trapezoid over the shells).
    pub integral: Option<f64>,
    /// 2π / ⟨k⟩, ⟨k⟩ = Σ n_k k S / Σ n_k S over the shells with k > 0.
    pub k_moment: Option<f64>,
    /// C / A = 0.5, A the amplitude below.
    pub norm: Option<f64>,
    /// A = C(0+), extrapolated linearly from the first two shells (r > 0).
    pub amplitude: f64,
}

impl Lengths {
    /// The length of a measure of the registry ([`grancool_core::estimator`]).
    pub fn of(&self, m: grancool_core::estimator::Measure) -> Option<f64> {
        use grancool_core::estimator::Measure;
        match m {
            Measure::Half => self.half,
            Measure::Zero => self.zero,
            Measure::Integral => self.integral,
            Measure::KMoment => self.k_moment,
            Measure::Norm => self.norm,
        }
    }
}

/// Every estimator of [`Lengths`] from the shell-averaged C and S.
pub fn lengths(c: &Shells, s: &Shells) -> Lengths {
    let zero = crossing(c, 0.0);
    let integral = zero.map(|r0| {
        let mut acc = 0.0;
        for b in 1..c.x.len() {
            let (x0, y0) = (c.x[b - 1], c.y[b - 1]);
            if c.x[b] >= r0 {
                // The last piece ends at the zero: a triangle.
                acc += 0.5 * y0 * (r0 - x0);
                break;
            }
            acc += 0.5 * (y0 + c.y[b]) * (c.x[b] - x0);
        }
        acc
    });
    let (mut num, mut den) = (0.0, 0.0);
    for b in 0..s.x.len() {
        if s.x[b] > 0.0 {
            let w = s.count[b] as f64 * s.y[b];
            num += w * s.x[b];
            den += w;
        }
    }
    let k_moment = (den > 0.0 && num > 0.0).then(|| std::f64::consts::TAU * den / num);
    let amplitude = if c.x.len() >= 3 && c.x[2] > c.x[1] {
        c.y[1] + (c.y[1] - c.y[2]) * c.x[1] / (c.x[2] - c.x[1])
    } else {
        f64::NAN
    };
    let norm = (amplitude > 0.0).then(|| {
        // C / A from r = 0 (where it is 1 by construction) through the shells.
        let mut sh = Shells {
            x: vec![0.0],
            y: vec![1.0],
            count: vec![1],
        };
        for b in 1..c.x.len() {
            sh.x.push(c.x[b]);
            sh.y.push(c.y[b] / amplitude);
            sh.count.push(c.count[b]);
        }
        crossing(&sh, 0.5)
    });
    Lengths {
        half: crossing(c, 0.5),
        zero,
        integral,
        k_moment,
        norm: norm.flatten(),
        amplitude,
    }
}

/// Correlation, structure factor and length of one field.
#[derive(Debug, Clone, PartialEq)]
pub struct Analysis {
    pub c: Shells,
    pub s: Shells,
    /// Length at C = 0.5, units of R1.
    pub length: Option<f64>,
    /// Every estimator (`length` is `lengths.half`).
    pub lengths: Lengths,
    /// ⟨φ·φ⟩ − ⟨φ⟩·⟨φ⟩ before normalisation (the variance); 0 for a uniform field.
    pub c0_raw: f64,
}

#[inline]
fn idx(m: usize, i: usize, j: usize, k: usize) -> usize {
    (i * m + j) * m + k
}

/// In-place 3D FFT of an M³ array in C order (unnormalised both ways).
pub fn fft3(data: &mut Vec<Complex64>, m: usize, inverse: bool) {
    assert_eq!(data.len(), m * m * m, "fft3 wants M³ values");
    let mut planner = FftPlanner::<f64>::new();
    let fft: Arc<dyn Fft<f64>> = if inverse {
        planner.plan_fft_inverse(m)
    } else {
        planner.plan_fft_forward(m)
    };
    // Transform the last axis, then rotate the axes (i, j, k) -> (j, k, i);
    // three times over, every axis is transformed and the order restored.
    let mut tmp = vec![Complex64::new(0.0, 0.0); data.len()];
    for _ in 0..3 {
        data.par_chunks_mut(m).for_each_init(
            || vec![Complex64::new(0.0, 0.0); fft.get_inplace_scratch_len()],
            |scratch, row| fft.process_with_scratch(row, scratch),
        );
        tmp.par_chunks_mut(m * m).enumerate().for_each(|(j, slab)| {
            for k in 0..m {
                for i in 0..m {
                    slab[k * m + i] = data[idx(m, i, j, k)];
                }
            }
        });
        std::mem::swap(data, &mut tmp);
    }
}

/// The full 3D correlation (normalised, C(0) = 1) and structure factor of a
/// field given as components, each M³ values in C order. Returns (C, S, the
/// raw variance). A uniform field (zero variance) gives C = S = 0.
pub fn correlate_3d(components: &[&[f64]], m: usize, l: f64) -> (Vec<f64>, Vec<f64>, f64) {
    let n = m * m * m;
    let mut power = vec![0.0; n];
    for comp in components {
        assert_eq!(comp.len(), n, "component of the wrong size");
        let mut f: Vec<Complex64> = comp.iter().map(|&v| Complex64::new(v, 0.0)).collect();
        fft3(&mut f, m, false);
        power
            .par_iter_mut()
            .zip(&f)
            .for_each(|(p, z)| *p += z.norm_sqr());
    }
    // Dropping k = 0 subtracts <φ>·<φ>.
    power[0] = 0.0;
    let mut c: Vec<Complex64> = power.iter().map(|&p| Complex64::new(p, 0.0)).collect();
    fft3(&mut c, m, true);
    let nn = (n as f64) * (n as f64);
    let c0_raw = c[0].re / nn;
    if c0_raw <= 0.0 {
        return (vec![0.0; n], vec![0.0; n], 0.0);
    }
    let a = l / m as f64;
    let c_norm: Vec<f64> = c.iter().map(|z| z.re / nn / c0_raw).collect();
    // S(k) = a³ Σ_r C(r) e^{-ik·r} = a³ |F(k)|² / (N c0_raw).
    let s: Vec<f64> = power
        .iter()
        .map(|&p| a * a * a * p / (n as f64 * c0_raw))
        .collect();
    (c_norm, s, c0_raw)
}

/// Signed minimum-image index in (−M/2, M/2].
#[inline]
fn signed(i: usize, m: usize) -> i64 {
    let i = i as i64;
    if i > m as i64 / 2 { i - m as i64 } else { i }
}

/// Spherical average of an M³ array over shells of width `unit` in the
/// length |n| · `unit` of the signed index vector n, up to |n| ≤ M / 2.
pub fn shell_average(values: &[f64], m: usize, unit: f64) -> Shells {
    let nb = m / 2 + 1;
    let (mut sx, mut sy, mut cnt) = (vec![0.0; nb], vec![0.0; nb], vec![0u64; nb]);
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                let (a, b, c) = (signed(i, m), signed(j, m), signed(k, m));
                let len = ((a * a + b * b + c * c) as f64).sqrt();
                let bin = (len + 0.5).floor() as usize;
                if len > (m / 2) as f64 || bin >= nb {
                    continue;
                }
                sx[bin] += len * unit;
                sy[bin] += values[idx(m, i, j, k)];
                cnt[bin] += 1;
            }
        }
    }
    let mut out = Shells::default();
    for b in 0..nb {
        if cnt[b] > 0 {
            out.x.push(sx[b] / cnt[b] as f64);
            out.y.push(sy[b] / cnt[b] as f64);
            out.count.push(cnt[b]);
        }
    }
    out
}

/// First x at which y falls to `level`, by linear interpolation.
pub fn crossing(sh: &Shells, level: f64) -> Option<f64> {
    for b in 1..sh.y.len() {
        if sh.y[b] <= level && sh.y[b - 1] > level {
            let (x0, x1, y0, y1) = (sh.x[b - 1], sh.x[b], sh.y[b - 1], sh.y[b]);
            return Some(x0 + (level - y0) * (x1 - x0) / (y1 - y0));
        }
    }
    None
}

/// Correlation, structure factor and length of a field on an M³ grid of a
/// periodic box of side `l`.
pub fn analyse(components: &[&[f64]], m: usize, l: f64) -> Analysis {
    let (c3, s3, c0_raw) = correlate_3d(components, m, l);
    let a = l / m as f64;
    let c = shell_average(&c3, m, a);
    let s = shell_average(&s3, m, std::f64::consts::TAU / l);
    finish(c, s, c0_raw)
}

fn finish(c: Shells, s: Shells, c0_raw: f64) -> Analysis {
    let lengths = if c0_raw > 0.0 {
        lengths(&c, &s)
    } else {
        Lengths::default()
    };
    Analysis {
        c,
        s,
        length: lengths.half,
        lengths,
        c0_raw,
    }
}

/// The full 3D masked correlation (normalised, C_m(0) = 1) and its
/// structure factor: pairs of cells with `mask` true only. Returns (C_m,
/// S_m, the raw variance over occupied cells). Separations that no pair
/// of occupied cells has get C_m = 0.
pub fn correlate_3d_masked(
    components: &[&[f64]],
    mask: &[bool],
    m: usize,
    l: f64,
) -> (Vec<f64>, Vec<f64>, f64) {
    let n = m * m * m;
    assert_eq!(mask.len(), n, "mask of the wrong size");
    let occupied = mask.iter().filter(|&&b| b).count() as f64;
    let zero = || (vec![0.0; n], vec![0.0; n], 0.0);
    if occupied == 0.0 {
        return zero();
    }
    // Σ_R f(R) g(R + r) = IFFT(conj F · G) / N (unnormalised transforms).
    let autocorr = |f: Vec<Complex64>| -> Vec<f64> {
        let mut f = f;
        fft3(&mut f, m, false);
        let mut p: Vec<Complex64> = f
            .iter()
            .map(|z| Complex64::new(z.norm_sqr(), 0.0))
            .collect();
        fft3(&mut p, m, true);
        p.iter().map(|z| z.re / n as f64).collect()
    };
    let pairs = autocorr(
        mask.iter()
            .map(|&b| Complex64::new(if b { 1.0 } else { 0.0 }, 0.0))
            .collect(),
    );
    let mut num = vec![0.0; n];
    let mut mean2 = 0.0;
    for comp in components {
        assert_eq!(comp.len(), n, "component of the wrong size");
        let masked: Vec<f64> = comp
            .iter()
            .zip(mask)
            .map(|(&v, &b)| if b { v } else { 0.0 })
            .collect();
        let mean = masked.iter().sum::<f64>() / occupied;
        mean2 += mean * mean;
        let a = autocorr(masked.iter().map(|&v| Complex64::new(v, 0.0)).collect());
        num.iter_mut().zip(&a).for_each(|(x, y)| *x += y);
    }
    // Half a pair: fewer than one pair of occupied cells at that r.
    let raw: Vec<f64> = num
        .iter()
        .zip(&pairs)
        .map(|(&s, &p)| if p > 0.5 { s / p - mean2 } else { 0.0 })
        .collect();
    let c0_raw = raw[0];
    if c0_raw <= 0.0 {
        return zero();
    }
    let c: Vec<f64> = raw.iter().map(|v| v / c0_raw).collect();
    // S = a³ Σ_r C(r) e^{−ik·r}; C is real and even, so S is real.
    let a = l / m as f64;
    let mut f: Vec<Complex64> = c.iter().map(|&v| Complex64::new(v, 0.0)).collect();
    fft3(&mut f, m, false);
    let s = f.iter().map(|z| a * a * a * z.re).collect();
    (c, s, c0_raw)
}

/// [`analyse`] for the masked correlation (pairs of occupied cells only).
pub fn analyse_masked(components: &[&[f64]], mask: &[bool], m: usize, l: f64) -> Analysis {
    let (c3, s3, c0_raw) = correlate_3d_masked(components, mask, m, l);
    let a = l / m as f64;
    let c = shell_average(&c3, m, a);
    let s = shell_average(&s3, m, std::f64::consts::TAU / l);
    finish(c, s, c0_raw)
}

#[cfg(test)]
mod tests;
