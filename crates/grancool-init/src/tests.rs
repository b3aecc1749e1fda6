use super::*;

fn params(n: usize, seed: u64) -> InitParams {
    InitParams {
        n,
        seed,
        ..InitParams::default()
    }
}

/// Smallest minimum-image distance over all pairs, by brute force.
fn min_dist_brute(p: &Particles, b: SimBox) -> f64 {
    let mut m = f64::INFINITY;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            m = m.min(b.dist2(p.pos(i), p.pos(j)));
        }
    }
    m.sqrt()
}

/// Smallest distance by an independent cell search (cells of side >= 2).
fn min_dist_cells(p: &Particles, b: SimBox) -> f64 {
    let nc = (b.l / 2.0).floor() as usize;
    let side = b.l / nc as f64;
    let mut cells = vec![Vec::new(); nc * nc * nc];
    let cell = |r: [f64; 3]| r.map(|c| ((c / side) as usize).min(nc - 1));
    for i in 0..p.len() {
        let c = cell(p.pos(i));
        cells[(c[0] * nc + c[1]) * nc + c[2]].push(i);
    }
    let mut m = f64::INFINITY;
    for i in 0..p.len() {
        let c = cell(p.pos(i));
        for dx in 0..3 {
            for dy in 0..3 {
                for dz in 0..3 {
                    let q = [
                        (c[0] + nc + dx - 1) % nc,
                        (c[1] + nc + dy - 1) % nc,
                        (c[2] + nc + dz - 1) % nc,
                    ];
                    for &j in &cells[(q[0] * nc + q[1]) * nc + q[2]] {
                        if j != i {
                            m = m.min(b.dist2(p.pos(i), p.pos(j)));
                        }
                    }
                }
            }
        }
    }
    m.sqrt()
}

#[test]
fn no_pair_closer_than_r2_brute_force() {
    for seed in 0..3 {
        let (p, b) = initial_state(&params(400, seed)).unwrap();
        assert_eq!(p.len(), 400);
        let d = min_dist_brute(&p, b);
        assert!(d >= 1.1, "seed {seed}: min distance {d}");
    }
}

#[test]
fn no_pair_closer_than_r2_cell_search_large() {
    let (p, b) = initial_state(&params(60_000, 7)).unwrap();
    let d = min_dist_cells(&p, b);
    assert!(d >= 1.1, "min distance {d}");
    // The check itself must see close pairs: a shifted copy of a particle.
    let mut q = p.clone();
    q.x[1] = b.wrap(q.x[0] + 1.09);
    q.y[1] = q.y[0];
    q.z[1] = q.z[0];
    assert!(min_dist_cells(&q, b) < 1.1);
}

#[test]
fn tiny_boxes_use_pairwise_checks() {
    let p = InitParams {
        n: 8,
        density: 0.3,
        ..InitParams::default()
    };
    let (parts, b) = initial_state(&p).unwrap();
    assert!(b.l < 3.0 * 1.1 * 1.2);
    assert!(min_dist_brute(&parts, b) >= 1.1);
}

#[test]
fn density_is_uniform() {
    let n = 60_000;
    let (p, b) = initial_state(&params(n, 3)).unwrap();
    // Chi-square of counts in 4³ cells. A hard-sphere fluid is sub-Poissonian
    // (S(0) ≈ 0.06 at this packing), so the statistic is bounded above by the
    // chi²(63) quantile at p = 0.001 (about 103); a density gradient of a few
    // percent already exceeds it.
    let m = 4;
    let mut counts = vec![0f64; m * m * m];
    for i in 0..n {
        let c = p.pos(i).map(|x| ((x / b.l * m as f64) as usize).min(m - 1));
        counts[(c[0] * m + c[1]) * m + c[2]] += 1.0;
    }
    let e = n as f64 / counts.len() as f64;
    let chi2: f64 = counts.iter().map(|c| (c - e).powi(2) / e).sum();
    assert!(chi2 < 103.0, "chi2 = {chi2}");
    // Kolmogorov-Smirnov of each coordinate against U(0, L), alpha = 0.001.
    for col in [&p.x, &p.y, &p.z] {
        let mut s = col.clone();
        s.sort_by(f64::total_cmp);
        let dmax = s
            .iter()
            .enumerate()
            .map(|(k, &x)| {
                let f = x / b.l;
                (f - k as f64 / n as f64)
                    .abs()
                    .max(((k + 1) as f64 / n as f64 - f).abs())
            })
            .fold(0.0, f64::max);
        assert!(dmax < 1.95 / (n as f64).sqrt(), "KS D = {dmax}");
    }
}

#[test]
fn starting_lattice_is_melted() {
    // |Σ exp(i G·r)|² / N at the starting lattice's Bragg vector: about N for
    // the lattice, O(1) for a fluid.
    let n = 30_000;
    let (p, b) = initial_state(&params(n, 11)).unwrap();
    let m = (n as f64).cbrt().ceil();
    let g = std::f64::consts::TAU * m / b.l;
    for col in [&p.x, &p.y, &p.z] {
        let (c, s) = col.iter().fold((0.0, 0.0), |(c, s), &x| {
            (c + (g * x).cos(), s + (g * x).sin())
        });
        let sg = (c * c + s * s) / n as f64;
        assert!(sg < 20.0, "Bragg intensity {sg}");
    }
    // With no sweeps the lattice is still there, so the check can fail.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let (p0, melt) = place(n, b, 1.1, 0, f64::INFINITY, &mut rng, &mut |_| {}).unwrap();
    assert_eq!(melt.sweeps, 0);
    let (c, s) = p0.iter().fold((0.0, 0.0), |(c, s), r| {
        (c + (g * r[0]).cos(), s + (g * r[0]).sin())
    });
    assert!((c * c + s * s) / n as f64 > 1000.0);
    // A sweep budget too small to melt is an error, not a silent lattice.
    let short = InitParams {
        max_sweeps: 3,
        ..params(n, 11)
    };
    assert_eq!(initial_state(&short).unwrap_err().field, "max_sweeps");
}

#[test]
fn momentum_vanishes_and_speeds_start_equal() {
    let n = 20_000;
    let (p, _) = initial_state(&params(n, 5)).unwrap();
    let m = p.momentum(1.0);
    let pn = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt() / n as f64;
    assert!(pn < 1e-12, "|P|/N = {pn}");

    let v0 = 3f64.sqrt();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    let v = equal_speed_velocities(n, v0, &mut rng);
    for a in &v {
        let s = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        assert!((s - v0).abs() < 1e-14, "speed {s}");
    }
    // Directions uniform on the sphere: <c_k> = 0 and <c_k²> = 1/3, each
    // within 5 standard errors.
    for k in 0..3 {
        let c: Vec<f64> = v.iter().map(|a| a[k] / v0).collect();
        let mean = c.iter().sum::<f64>() / n as f64;
        let m2 = c.iter().map(|x| x * x).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 5.0 * (1.0 / 3.0 / n as f64).sqrt(),
            "mean {mean}"
        );
        assert!(
            (m2 - 1.0 / 3.0).abs() < 5.0 * (4.0 / 45.0 / n as f64).sqrt(),
            "m2 {m2}"
        );
    }
}

#[test]
fn deterministic_for_a_seed() {
    let a = initial_state(&params(2000, 1)).unwrap().0;
    let b = initial_state(&params(2000, 1)).unwrap().0;
    let c = initial_state(&params(2000, 2)).unwrap().0;
    assert_eq!(a, b);
    assert_ne!(a.x, c.x);
}

#[test]
fn impossible_inputs_are_errors() {
    assert_eq!(initial_state(&params(0, 1)).unwrap_err().field, "n");
    let dense = InitParams {
        density: 0.8,
        ..params(1000, 1)
    };
    let e = initial_state(&dense).unwrap_err();
    assert_eq!(e.field, "density");
    assert!(e.problem.contains("freezing"), "{}", e.problem);
    for (field, p) in [
        (
            "v0",
            InitParams {
                v0: -1.0,
                ..params(10, 1)
            },
        ),
        (
            "density",
            InitParams {
                density: 0.0,
                ..params(10, 1)
            },
        ),
        (
            "min_distance",
            InitParams {
                min_distance: f64::NAN,
                ..params(10, 1)
            },
        ),
    ] {
        assert_eq!(initial_state(&p).unwrap_err().field, field);
    }
}
