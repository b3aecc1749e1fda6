use super::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

fn random_field(m: usize, comps: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..comps)
        .map(|_| {
            (0..m * m * m)
                .map(|_| rng.random_range(-1.0..1.0) + 0.3)
                .collect()
        })
        .collect()
}

/// C(r) by the double sum over all pairs of grid points, normalised.
fn brute_c(f: &[Vec<f64>], m: usize) -> Vec<f64> {
    let n = m * m * m;
    let mean: Vec<f64> = f.iter().map(|c| c.iter().sum::<f64>() / n as f64).collect();
    let mut c = vec![0.0; n];
    for di in 0..m {
        for dj in 0..m {
            for dk in 0..m {
                let mut s = 0.0;
                for i in 0..m {
                    for j in 0..m {
                        for k in 0..m {
                            let (p, q) = (
                                idx(m, i, j, k),
                                idx(m, (i + di) % m, (j + dj) % m, (k + dk) % m),
                            );
                            for comp in f {
                                s += comp[p] * comp[q];
                            }
                        }
                    }
                }
                let mm: f64 = mean.iter().map(|x| x * x).sum();
                c[idx(m, di, dj, dk)] = s / n as f64 - mm;
            }
        }
    }
    let c0 = c[0];
    c.iter().map(|x| x / c0).collect()
}

/// S(k) = a³ Σ_r C(r) e^{-ik·r} by the direct sum.
fn brute_s(c: &[f64], m: usize, l: f64) -> Vec<f64> {
    let a = l / m as f64;
    let mut s = vec![0.0; m * m * m];
    let w = std::f64::consts::TAU / m as f64;
    for p in 0..m {
        for q in 0..m {
            for r in 0..m {
                let mut re = 0.0;
                for i in 0..m {
                    for j in 0..m {
                        for k in 0..m {
                            re += c[idx(m, i, j, k)] * (w * (p * i + q * j + r * k) as f64).cos();
                        }
                    }
                }
                s[idx(m, p, q, r)] = a * a * a * re;
            }
        }
    }
    s
}

#[test]
fn fft_correlation_equals_brute_force() {
    for (m, comps) in [(6, 3), (8, 1), (5, 2)] {
        let f = random_field(m, comps, m as u64);
        let refs: Vec<&[f64]> = f.iter().map(std::vec::Vec::as_slice).collect();
        let l = 1.4375 * m as f64;
        let (c, s, _) = correlate_3d(&refs, m, l);
        let cb = brute_c(&f, m);
        assert_eq!(c[0], 1.0);
        for p in 0..c.len() {
            assert!(
                (c[p] - cb[p]).abs() < 1e-12,
                "m {m} C[{p}]: fft {} brute {}",
                c[p],
                cb[p]
            );
        }
        let sb = brute_s(&cb, m, l);
        for p in 0..s.len() {
            assert!(
                (s[p] - sb[p]).abs() < 1e-10 * sb[p].abs().max(1.0),
                "m {m} S[{p}]: fft {} brute {}",
                s[p],
                sb[p]
            );
        }
        // Parseval: Σ_k S(k) / (N a³) = C(0) = 1.
        let a = l / m as f64;
        let total: f64 = s.iter().sum::<f64>() / ((m * m * m) as f64 * a * a * a);
        assert!((total - 1.0).abs() < 1e-12, "Parseval {total}");
    }
}

#[test]
fn fft_round_trip_and_single_mode() {
    let m = 8;
    let f = random_field(m, 1, 3).remove(0);
    let mut z: Vec<Complex64> = f.iter().map(|&v| Complex64::new(v, 0.0)).collect();
    fft3(&mut z, m, false);
    fft3(&mut z, m, true);
    for (a, b) in f.iter().zip(&z) {
        assert!((a - b.re / 512.0).abs() < 1e-13);
    }
    // cos(2π x/M) along x only: all power at k = (±1, 0, 0).
    let mut z: Vec<Complex64> = (0..512)
        .map(|p| Complex64::new((std::f64::consts::TAU * (p / 64) as f64 / 8.0).cos(), 0.0))
        .collect();
    fft3(&mut z, m, false);
    for (p, v) in z.iter().enumerate() {
        let expect = if p == idx(m, 1, 0, 0) || p == idx(m, 7, 0, 0) {
            256.0
        } else {
            0.0
        };
        assert!((v.norm() - expect).abs() < 1e-9, "mode {p}: {}", v.norm());
    }
}

#[test]
fn shell_average_of_radial_function() {
    let m = 16;
    let mut v = vec![0.0; m * m * m];
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                let (a, b, c) = (signed(i, m), signed(j, m), signed(k, m));
                v[idx(m, i, j, k)] = ((a * a + b * b + c * c) as f64).sqrt();
            }
        }
    }
    let sh = shell_average(&v, m, 2.0);
    assert_eq!(sh.x[0], 0.0);
    assert_eq!(sh.count[0], 1);
    assert_eq!(sh.count[1], 6 + 12); // |n| = 1 and sqrt 2 (1.41 < 1.5)
    for b in 0..sh.x.len() {
        // The value is |n|, and x = |n| * unit.
        assert!((sh.x[b] - 2.0 * sh.y[b]).abs() < 1e-12);
        assert!((sh.y[b] - b as f64).abs() <= 0.5);
    }
}

/// Uniform domains of side d (in cells): ψ constant in each cubic block,
/// random unit vectors between blocks.
fn domains(m: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let nb = m / d;
    let dirs: Vec<[f64; 3]> = (0..nb * nb * nb)
        .map(|_| {
            let z: f64 = rng.random_range(-1.0..1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let s = (1.0 - z * z).sqrt();
            [s * phi.cos(), s * phi.sin(), z]
        })
        .collect();
    (0..3)
        .map(|c| {
            let mut v = vec![0.0; m * m * m];
            for i in 0..m {
                for j in 0..m {
                    for k in 0..m {
                        v[idx(m, i, j, k)] = dirs[((i / d) * nb + j / d) * nb + k / d][c];
                    }
                }
            }
            v
        })
        .collect()
}

/// Where the spherical average of Π_k (1 − |r n_k| / D) (the correlation of
/// random cubic domains of side D, in grid units) falls to 0.5, by
/// quadrature over directions and bisection.
fn half_of_cubic_domains(d: f64) -> f64 {
    let avg = |r: f64| {
        let (mut s, mut w) = (0.0, 0.0);
        let nt = 200;
        for a in 0..nt {
            let ct = -1.0 + (a as f64 + 0.5) * 2.0 / nt as f64;
            for b in 0..nt {
                let ph = (b as f64 + 0.5) * std::f64::consts::TAU / nt as f64;
                let st = (1.0 - ct * ct).sqrt();
                let n = [st * ph.cos(), st * ph.sin(), ct];
                s += n
                    .iter()
                    .map(|c| (1.0 - (r * c).abs() / d).max(0.0))
                    .product::<f64>();
                w += 1.0;
            }
        }
        s / w
    };
    let (mut lo, mut hi) = (0.0, d);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if avg(mid) > 0.5 { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

#[test]
fn lengths_are_in_r1_on_the_papers_cell_side() {
    // The same domains (side 16 cells) on a grid of cell side 1.4375 (the
    // paper's 64³ grid): the length is 1.4375 times the one in cells, two
    // ways: against the quadrature, within 10 % either side, and every
    // estimator against the same field on unit cells, exactly.
    let (m, d, cell) = (64, 16usize, 1.4375);
    let f = domains(m, d, 5);
    let refs: Vec<&[f64]> = f.iter().map(std::vec::Vec::as_slice).collect();
    let unit = analyse(&refs, m, m as f64).lengths;
    let paper = analyse(&refs, m, cell * m as f64).lengths;
    let expect = cell * half_of_cubic_domains(d as f64);
    let got = paper.half.unwrap();
    assert!(
        got > 0.9 * expect && got < 1.1 * expect,
        "L = {got} R1, expected {expect} R1 (cell {cell})"
    );
    for (name, a, b) in [
        ("half", unit.half, paper.half),
        ("zero", unit.zero, paper.zero),
        ("integral", unit.integral, paper.integral),
        ("k_moment", unit.k_moment, paper.k_moment),
        ("norm", unit.norm, paper.norm),
    ] {
        let (a, b) = (a.unwrap_or_else(|| panic!("{name}")), b.unwrap());
        assert!(
            (b / a - cell).abs() < 1e-9,
            "{name}: {b} R1 against {a} cells"
        );
    }
    // The amplitude is a pure number.
    assert!((paper.amplitude - unit.amplitude).abs() < 1e-12);
}

#[test]
fn domains_of_known_size_give_the_known_length() {
    // For random cubic domains of side D the correlation along a direction
    // is the probability that both points share a block: for a displacement
    // r (grid units) along one axis, 1 − r/D; averaged over directions
    // C(r) = Π_axes (1 − |r_k|/D). C = 0.5 at |r| = D/2 along an axis and a
    // bit less on average: the spherical average of Π(1 − |r_k|/D) crosses
    // 0.5 near 0.40 D (computed below by quadrature, independently of the FFT).
    let m = 64;
    for d in [8usize, 16] {
        let mut acc = Vec::new();
        for seed in 0..3 {
            let f = domains(m, d, seed);
            let refs: Vec<&[f64]> = f.iter().map(std::vec::Vec::as_slice).collect();
            acc.push(analyse(&refs, m, m as f64).length.unwrap());
        }
        let got = acc.iter().sum::<f64>() / acc.len() as f64;
        let expect = half_of_cubic_domains(d as f64);
        assert!(
            (got - expect).abs() < 0.1 * expect,
            "D = {d}: L = {got}, expected {expect}"
        );
    }
}

#[test]
fn uncorrelated_field_has_length_below_one_cell() {
    let m = 32;
    let f = random_field(m, 3, 77);
    let refs: Vec<&[f64]> = f.iter().map(std::vec::Vec::as_slice).collect();
    let a = analyse(&refs, m, 1.4375 * m as f64);
    let len = a.length.unwrap();
    assert!(len < 1.4375, "L = {len}");
    assert!(a.c.y[1].abs() < 0.05);
}

#[test]
fn uniform_field_has_no_length() {
    let m = 8;
    let f = vec![vec![0.5; 512]; 3];
    let refs: Vec<&[f64]> = f.iter().map(std::vec::Vec::as_slice).collect();
    let a = analyse(&refs, m, 8.0);
    assert_eq!(a.c0_raw, 0.0);
    assert_eq!(a.length, None);
}

/// C_m(r) by the double sum over pairs of occupied cells.
fn brute_masked(f: &[Vec<f64>], mask: &[bool], m: usize) -> Vec<f64> {
    let n = m * m * m;
    let occ = mask.iter().filter(|&&b| b).count() as f64;
    let mean2: f64 = f
        .iter()
        .map(|c| {
            let s: f64 = c
                .iter()
                .zip(mask)
                .filter(|(_, b)| **b)
                .map(|(v, _)| v)
                .sum();
            (s / occ).powi(2)
        })
        .sum();
    let mut c = vec![0.0; n];
    for di in 0..m {
        for dj in 0..m {
            for dk in 0..m {
                let (mut s, mut pairs) = (0.0, 0.0);
                for i in 0..m {
                    for j in 0..m {
                        for k in 0..m {
                            let (p, q) = (
                                idx(m, i, j, k),
                                idx(m, (i + di) % m, (j + dj) % m, (k + dk) % m),
                            );
                            if mask[p] && mask[q] {
                                pairs += 1.0;
                                for comp in f {
                                    s += comp[p] * comp[q];
                                }
                            }
                        }
                    }
                }
                c[idx(m, di, dj, dk)] = if pairs > 0.0 { s / pairs - mean2 } else { 0.0 };
            }
        }
    }
    let c0 = c[0];
    c.iter().map(|x| x / c0).collect()
}

#[test]
fn masked_correlation_equals_the_double_sum() {
    let m = 6;
    let f = random_field(m, 3, 11);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let mask: Vec<bool> = (0..m * m * m)
        .map(|_| rng.random_range(0.0..1.0) > 0.3)
        .collect();
    let refs: Vec<&[f64]> = f.iter().map(std::vec::Vec::as_slice).collect();
    let (c, s, _) = correlate_3d_masked(&refs, &mask, m, 9.0);
    let want = brute_masked(&f, &mask, m);
    for (a, b) in c.iter().zip(&want) {
        assert!((a - b).abs() < 1e-10, "{a} vs {b}");
    }
    let ws = brute_s(&want, m, 9.0);
    for (a, b) in s.iter().zip(&ws) {
        assert!((a - b).abs() < 1e-9, "S {a} vs {b}");
    }
    // A full mask is the plain correlation.
    let full = vec![true; m * m * m];
    let (cf, _, _) = correlate_3d_masked(&refs, &full, m, 9.0);
    let (cp, _, _) = correlate_3d(&refs, m, 9.0);
    for (a, b) in cf.iter().zip(&cp) {
        assert!((a - b).abs() < 1e-10);
    }
}

/// A unit-vector field with one length scale: the direction of a smooth
/// Gaussian-filtered random vector field (filter width `w` cells).
fn smooth_unit_field(m: usize, w: f64, seed: u64) -> Vec<Vec<f64>> {
    let n = m * m * m;
    let raw = random_field(m, 3, seed);
    let mut out = Vec::new();
    for comp in &raw {
        let mut f: Vec<Complex64> = comp.iter().map(|&v| Complex64::new(v, 0.0)).collect();
        fft3(&mut f, m, false);
        for i in 0..m {
            for j in 0..m {
                for k in 0..m {
                    let q2 = [i, j, k]
                        .iter()
                        .map(|&a| (std::f64::consts::TAU * signed(a, m) as f64 / m as f64).powi(2))
                        .sum::<f64>();
                    f[idx(m, i, j, k)] *= (-0.5 * q2 * w * w).exp();
                }
            }
        }
        fft3(&mut f, m, true);
        out.push(f.iter().map(|z| z.re / n as f64).collect::<Vec<f64>>());
    }
    for p in 0..n {
        let norm = (0..3).map(|c| out[c][p].powi(2)).sum::<f64>().sqrt();
        for c in &mut out {
            c[p] /= norm;
        }
    }
    out
}

#[test]
fn masked_length_ignores_voids_that_shift_the_plain_one() {
    // 30 % of the cells emptied (ψ = 0): the paper's C drops by the void
    // fraction at every r > 0, so its C = 0.5 length shrinks; the masked C
    // keeps the unemptied field's length within 5 %.
    let (m, l) = (32, 46.0);
    let f = smooth_unit_field(m, 2.5, 3);
    let refs: Vec<&[f64]> = f.iter().map(std::vec::Vec::as_slice).collect();
    let full = analyse(&refs, m, l).length.unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    let mask: Vec<bool> = (0..m * m * m)
        .map(|_| rng.random_range(0.0..1.0) >= 0.3)
        .collect();
    let voided: Vec<Vec<f64>> = f
        .iter()
        .map(|c| {
            c.iter()
                .zip(&mask)
                .map(|(&v, &b)| if b { v } else { 0.0 })
                .collect()
        })
        .collect();
    let vrefs: Vec<&[f64]> = voided.iter().map(std::vec::Vec::as_slice).collect();
    let plain = analyse(&vrefs, m, l).length.unwrap();
    let masked = analyse_masked(&vrefs, &mask, m, l).length.unwrap();
    eprintln!("L: unemptied {full:.3}, plain with voids {plain:.3}, masked {masked:.3}");
    assert!(
        (masked - full).abs() < 0.05 * full,
        "masked {masked} vs {full}"
    );
    assert!(
        (plain - full).abs() > 0.1 * full,
        "voids should move the plain length: {plain} vs {full}"
    );
}

#[test]
fn estimators_of_an_exponential_correlation() {
    // C(r) = A e^{−r/ξ} for r > 0 with a nugget (C(0) = 1 > A): closed forms
    // for every estimator but the zero (never reached: None).
    let (a, xi) = (0.6, 3.0);
    let x: Vec<f64> = (0..40).map(|b| 0.25 * b as f64).collect();
    let y: Vec<f64> = x
        .iter()
        .map(|&r| if r == 0.0 { 1.0 } else { a * (-r / xi).exp() })
        .collect();
    let c = Shells {
        count: vec![1; x.len()],
        x: x.clone(),
        y,
    };
    let s = Shells::default();
    let e = lengths(&c, &s);
    // The first two shells' line, back to 0: within 1 % of A (curvature).
    assert!(
        (e.amplitude - a).abs() < 0.01 * a,
        "amplitude {}",
        e.amplitude
    );
    // C / A = 0.5 at ξ ln 2, moved by the amplitude's error only.
    let want = xi * 2f64.ln();
    assert!(
        (e.norm.unwrap() - want).abs() < 0.03 * want,
        "norm {:?} vs {want}",
        e.norm
    );
    // C = 0.5 at ξ ln(A / 0.5): amplitude-dependent.
    let want_half = xi * (a / 0.5f64).ln();
    assert!(
        (e.half.unwrap() - want_half).abs() < 0.02,
        "half {:?}",
        e.half
    );
    assert_eq!(e.zero, None);
    assert_eq!(e.integral, None);
}

#[test]
fn zero_integral_and_k_moment_by_hand() {
    // C = 1 − r / 4 on shells 0..6 (zero at r = 4): ∫ = 2.
    let x: Vec<f64> = (0..7).map(|b| b as f64).collect();
    let c = Shells {
        y: x.iter().map(|r| 1.0 - r / 4.0).collect(),
        count: vec![1; 7],
        x,
    };
    // S on three shells, the k = 0 one left out of the moment.
    let s = Shells {
        x: vec![0.0, 0.5, 1.0],
        y: vec![9.0, 2.0, 1.0],
        count: vec![1, 6, 12],
    };
    let e = lengths(&c, &s);
    assert!((e.zero.unwrap() - 4.0).abs() < 1e-12);
    assert!((e.integral.unwrap() - 2.0).abs() < 1e-12);
    // ⟨k⟩ = (6·2·0.5 + 12·1·1) / (6·2 + 12·1) = 18 / 24, k = 0 left out.
    let want = std::f64::consts::TAU * 24.0 / 18.0;
    assert!((e.k_moment.unwrap() - want).abs() < 1e-12);
}
