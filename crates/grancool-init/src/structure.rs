//! The particle structure factor S(k) = |Σ_j exp(i k·x_j)|² / N at the
//! box's smallest wavenumbers, k = 2π n / L with integer n: the long waves
//! of a placement (a lattice suppresses them, a random placement keeps
//! them O(0.1) at this packing, a Poisson placement at 1).
//!
//! Pure: positions in, shells out. Shell m holds the modes m ≤ |n| < m + 1,
//! one of each pair ±n (S(−k) = S(k) for real positions).

/// One shell of wavevectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shell {
    /// Shell index m: the modes with m ≤ |n| < m + 1.
    pub m: u32,
    /// Mean wavenumber |k| of its modes (1 / length unit).
    pub k: f64,
    /// Number of modes (one of each ±n).
    pub modes: usize,
    /// Mean of S over the shell's modes.
    pub s: f64,
}

/// S(k) averaged over shells 1..=`max_shell` for centres `pos` in a
/// periodic box of side `l`.
pub fn particle_sk(pos: &[[f64; 3]], l: f64, max_shell: u32) -> Vec<Shell> {
    let nmax = max_shell as i64;
    let lim = (nmax + 1) * (nmax + 1);
    // Half space: n_x > 0, or n_x = 0 and n_y > 0, or n_x = n_y = 0, n_z > 0.
    let mut modes: Vec<[i64; 3]> = Vec::new();
    for a in 0..=nmax {
        for b in -nmax..=nmax {
            for c in -nmax..=nmax {
                let n2 = a * a + b * b + c * c;
                let half = a > 0 || (a == 0 && (b > 0 || (b == 0 && c > 0)));
                if half && n2 >= 1 && n2 < lim {
                    modes.push([a, b, c]);
                }
            }
        }
    }
    let w = std::f64::consts::TAU / l;
    let width = (2 * nmax + 1) as usize;
    let mut re = vec![0.0; modes.len()];
    let mut im = vec![0.0; modes.len()];
    // Powers exp(i w n x) for n = -nmax..=nmax per axis, by recurrence from
    // one sin/cos per axis and particle.
    let mut pw = vec![[(0.0, 0.0); 3]; width];
    for r in pos {
        for axis in 0..3 {
            let (s1, c1) = (w * r[axis]).sin_cos();
            pw[nmax as usize][axis] = (1.0, 0.0);
            for j in 1..=nmax as usize {
                let (c0, s0) = pw[nmax as usize + j - 1][axis];
                let v = (c0 * c1 - s0 * s1, c0 * s1 + s0 * c1);
                pw[nmax as usize + j][axis] = v;
                pw[nmax as usize - j][axis] = (v.0, -v.1);
            }
        }
        for (q, n) in modes.iter().enumerate() {
            let (ax, ay) = pw[(n[0] + nmax) as usize][0];
            let (bx, by) = pw[(n[1] + nmax) as usize][1];
            let (cx, cy) = pw[(n[2] + nmax) as usize][2];
            let (ux, uy) = (ax * bx - ay * by, ax * by + ay * bx);
            re[q] += ux * cx - uy * cy;
            im[q] += ux * cy + uy * cx;
        }
    }
    let n = pos.len() as f64;
    let mut shells: Vec<Shell> = (1..=max_shell)
        .map(|m| Shell {
            m,
            k: 0.0,
            modes: 0,
            s: 0.0,
        })
        .collect();
    for (q, v) in modes.iter().enumerate() {
        let len = ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) as f64).sqrt();
        let m = len.floor() as usize;
        if m == 0 || m > shells.len() {
            continue;
        }
        let sh = &mut shells[m - 1];
        sh.modes += 1;
        sh.k += w * len;
        sh.s += (re[q] * re[q] + im[q] * im[q]) / n;
    }
    for sh in &mut shells {
        if sh.modes > 0 {
            sh.k /= sh.modes as f64;
            sh.s /= sh.modes as f64;
        }
    }
    shells
}

/// S(k → 0) of the equilibrium hard-sphere fluid at packing `eta`
/// (Carnahan-Starling compressibility): (1 − η)⁴ / ((1 + 2η)² + η³(η − 4)).
pub fn carnahan_starling_s0(eta: f64) -> f64 {
    (1.0 - eta).powi(4) / ((1.0 + 2.0 * eta).powi(2) + eta.powi(3) * (eta - 4.0))
}

/// The Barker-Henderson diameter of the soft shell at temperature `t`
/// (k_B = 1): d = R1 + ∫_{R1}^{R2} (1 − exp(−V(r) / T)) dr with
/// V = V0 (r − R2)² / (r − R1)² (physics §1), the hard-sphere diameter that
/// stands for the shell in the fluid's structure (Simpson's rule, 2000
/// intervals; the integrand runs from 1 at R1 to 0 at R2).
pub fn barker_henderson_diameter(r1: f64, r2: f64, v0: f64, t: f64) -> f64 {
    let w = r2 - r1;
    let f = |r: f64| {
        if r <= r1 {
            1.0
        } else {
            1.0 - (-v0 * (r - r2).powi(2) / ((r - r1).powi(2) * t)).exp()
        }
    };
    let n = 2000;
    let h = w / n as f64;
    let mut sum = f(r1) + f(r2);
    for k in 1..n {
        let r = r1 + h * k as f64;
        sum += if k % 2 == 1 { 4.0 } else { 2.0 } * f(r);
    }
    r1 + sum * h / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same sums, each mode's phase from its own sin and cos.
    fn brute(pos: &[[f64; 3]], l: f64, n: [i64; 3]) -> f64 {
        let w = std::f64::consts::TAU / l;
        let (mut c, mut s) = (0.0, 0.0);
        for r in pos {
            let ph = w * (n[0] as f64 * r[0] + n[1] as f64 * r[1] + n[2] as f64 * r[2]);
            c += ph.cos();
            s += ph.sin();
        }
        (c * c + s * s) / pos.len() as f64
    }

    #[test]
    fn shells_equal_the_direct_sums() {
        let l = 7.3;
        let pos: Vec<[f64; 3]> = (0..500)
            .map(|i| {
                let f = i as f64;
                [
                    (f * 0.618_034).fract() * l,
                    (f * 0.414_214).fract() * l,
                    (f * 0.732_051).fract() * l,
                ]
            })
            .collect();
        let shells = particle_sk(&pos, l, 2);
        // Shell 1 (1 ≤ |n| < 2): |n|² = 1, 2, 3: 3 + 6 + 4 = 13 half-space modes.
        assert_eq!(shells[0].modes, 13);
        let mut want = 0.0;
        let mut count = 0;
        for a in -2i64..=2 {
            for b in -2i64..=2 {
                for c in -2i64..=2 {
                    let n2 = a * a + b * b + c * c;
                    if (1..4).contains(&n2) {
                        want += brute(&pos, l, [a, b, c]);
                        count += 1;
                    }
                }
            }
        }
        // Over both halves ±n: the same mean.
        assert_eq!(count, 26);
        want /= count as f64;
        assert!(
            (shells[0].s - want).abs() < 1e-9 * want.max(1.0),
            "{} against {want}",
            shells[0].s
        );
    }

    #[test]
    fn a_lattice_has_no_long_waves_and_poisson_has_one() {
        let m = 10;
        let l = 10.0;
        let mut lat = Vec::new();
        for i in 0..m {
            for j in 0..m {
                for k in 0..m {
                    lat.push([i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5]);
                }
            }
        }
        for sh in particle_sk(&lat, l, 4) {
            assert!(sh.s < 1e-20, "lattice shell {}: {}", sh.m, sh.s);
        }
        // Poisson points (a fixed LCG, independent of the crate's RNG):
        // S = 1 on average, ±1/sqrt(modes) per shell, 20 boxes.
        let mut x: u64 = 12345;
        let mut u = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut mean = 0.0;
        let mut modes = 0;
        for _ in 0..20 {
            let p: Vec<[f64; 3]> = (0..2000).map(|_| [u() * l, u() * l, u() * l]).collect();
            for sh in particle_sk(&p, l, 3) {
                mean += sh.s * sh.modes as f64;
                modes += sh.modes;
            }
        }
        mean /= modes as f64;
        assert!(
            (mean - 1.0).abs() < 5.0 / (modes as f64).sqrt(),
            "Poisson S = {mean} over {modes} modes"
        );
    }

    #[test]
    fn barker_henderson_runs_from_the_core_to_the_shell() {
        // Cold: the shell is a hard wall at R2; hot: only the core is.
        let (r1, r2, v0) = (1.0, 1.1, 10.0);
        assert!((barker_henderson_diameter(r1, r2, v0, 1e-6) - r2).abs() < 1e-3);
        assert!((barker_henderson_diameter(r1, r2, v0, 1e6) - r1).abs() < 2e-3);
        // V = T where (r - R2)/(r - R1) = sqrt(T / V0): at T = V0 / 4 the
        // midpoint; the diameter lies between the core and the shell, and
        // falls as T rises.
        let (a, b) = (
            barker_henderson_diameter(r1, r2, v0, 0.5),
            barker_henderson_diameter(r1, r2, v0, 2.0),
        );
        assert!(r1 < b && b < a && a < r2, "{a} {b}");
    }

    #[test]
    fn carnahan_starling_limits() {
        assert_eq!(carnahan_starling_s0(0.0), 1.0);
        // The virial expansion: S(0) = 1 - 8 eta + O(eta^2).
        let e = 1e-4;
        assert!((carnahan_starling_s0(e) - (1.0 - 8.0 * e)).abs() < 1e-6);
    }
}
