//! `cargo bench -p grancool-correlate`: time of coarse-graining and of the
//! correlation analysis (ψ with 3 components and the density) at 64³ and
//! 128³, with particles at the paper's density; the baseline is one plain
//! 3D FFT of the same size, measured in the same run.

use std::time::Instant;

use grancool_coarse::coarse_grain;
use grancool_core::{Particles, SimBox};
use grancool_correlate::{analyse, fft3};
use rustfft::num_complex::Complex64;

fn main() {
    for m in [64usize, 128] {
        let l = 1.4375 * m as f64;
        let n = (0.514 * l * l * l) as usize;
        let mut p = Particles::with_capacity(n);
        let mut s = 42u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..n as u32 {
            p.push(
                k,
                [l * rnd(), l * rnd(), l * rnd()],
                [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5],
            );
        }
        let b = SimBox::new(l).unwrap();
        let t = Instant::now();
        let f = coarse_grain(&p, b, m);
        let t_coarse = t.elapsed().as_secs_f64();
        let psi: Vec<Vec<f64>> = (0..3)
            .map(|k| {
                f.psi
                    .index_axis(ndarray::Axis(0), k)
                    .iter()
                    .copied()
                    .collect()
            })
            .collect();
        let rho: Vec<f64> = f.count.iter().map(|&c| c as f64).collect();
        let t = Instant::now();
        let v = analyse(&[&psi[0], &psi[1], &psi[2]], m, l);
        let d = analyse(&[&rho], m, l);
        let t_corr = t.elapsed().as_secs_f64();
        let mut z: Vec<Complex64> = rho.iter().map(|&x| Complex64::new(x, 0.0)).collect();
        let t = Instant::now();
        fft3(&mut z, m, false);
        let t_fft = t.elapsed().as_secs_f64();
        println!(
            "{m}³ grid, N = {n}: coarse {:.3} s, correlate (psi + density) {:.3} s = {:.1} FFTs; \
             one FFT {:.4} s; L_v = {:.2}, L_rho = {:.2}",
            t_coarse,
            t_corr,
            t_corr / t_fft,
            t_fft,
            v.length.unwrap_or(f64::NAN),
            d.length.unwrap_or(f64::NAN)
        );
    }
}
