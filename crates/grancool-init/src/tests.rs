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

fn melted(n: usize, seed: u64) -> InitParams {
    InitParams {
        placement: Placement::Melted,
        ..params(n, seed)
    }
}

#[test]
fn no_pair_closer_than_r2_brute_force() {
    for seed in 0..3 {
        for p in [params(400, seed), melted(400, seed)] {
            let (parts, b) = initial_state(&p).unwrap();
            assert_eq!(parts.len(), 400);
            let d = min_dist_brute(&parts, b);
            assert!(d >= 1.1, "{}, seed {seed}: min distance {d}", p.placement);
        }
    }
}

#[test]
fn no_pair_closer_than_r2_cell_search_large() {
    let (p, b) = initial_state(&melted(60_000, 7)).unwrap();
    let d = min_dist_cells(&p, b);
    assert!(d >= 1.1, "min distance {d}");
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
    let (parts, b) = initial_state(&InitParams {
        placement: Placement::Melted,
        ..p
    })
    .unwrap();
    assert!(min_dist_brute(&parts, b) >= 1.1);
}

#[test]
fn density_is_uniform() {
    for placement in [Placement::Random, Placement::Melted] {
        uniform(placement);
    }
}

fn uniform(placement: Placement) {
    let n = 60_000;
    let (p, b) = initial_state(&InitParams {
        placement,
        ..params(n, 3)
    })
    .unwrap();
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
    let (p, b) = initial_state(&melted(n, 11)).unwrap();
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
        ..melted(n, 11)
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
    let m = initial_state(&melted(2000, 1)).unwrap().0;
    assert_eq!(m, initial_state(&melted(2000, 1)).unwrap().0);
    assert_ne!(a.x, m.x);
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

/// Plain RSA, the reference: darts uniform over the whole box, each kept if
/// no centre is closer than `d` (cells of side >= d for the look-up).
fn plain_rsa(n: usize, b: SimBox, d: f64, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let nc = (b.l / d).floor() as usize;
    let side = b.l / nc as f64;
    let mut cells: Vec<Vec<usize>> = vec![Vec::new(); nc * nc * nc];
    let cell = |r: [f64; 3]| r.map(|c| ((c / side) as usize).min(nc - 1));
    let mut pos: Vec<[f64; 3]> = Vec::with_capacity(n);
    while pos.len() < n {
        let r = [
            rng.random_range(0.0..b.l),
            rng.random_range(0.0..b.l),
            rng.random_range(0.0..b.l),
        ];
        let c = cell(r);
        let mut free = true;
        'look: for dx in 0..3 {
            for dy in 0..3 {
                for dz in 0..3 {
                    let q = [
                        (c[0] + nc + dx - 1) % nc,
                        (c[1] + nc + dy - 1) % nc,
                        (c[2] + nc + dz - 1) % nc,
                    ];
                    for &j in &cells[(q[0] * nc + q[1]) * nc + q[2]] {
                        if b.dist2(r, pos[j]) < d * d {
                            free = false;
                            break 'look;
                        }
                    }
                }
            }
        }
        if free {
            cells[(c[0] * nc + c[1]) * nc + c[2]].push(pos.len());
            pos.push(r);
        }
    }
    pos
}

/// Pairs closer than `r` per particle, by brute force.
fn pairs_within(pos: &[[f64; 3]], b: SimBox, r: f64) -> f64 {
    let mut k = 0usize;
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            if b.dist2(pos[i], pos[j]) < r * r {
                k += 1;
            }
        }
    }
    k as f64 / pos.len() as f64
}

/// Mean and standard error of a sample.
fn mean_se(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (v / n).sqrt())
}

fn positions(p: &Particles) -> Vec<[f64; 3]> {
    (0..p.len()).map(|i| p.pos(i)).collect()
}

/// Mean S over shells 1..=3.
fn long_waves(pos: &[[f64; 3]], l: f64) -> f64 {
    let sh = structure::particle_sk(pos, l, 3);
    sh.iter().map(|s| s.s * s.modes as f64).sum::<f64>()
        / sh.iter().map(|s| s.modes as f64).sum::<f64>()
}

#[test]
fn fast_rsa_has_the_distribution_of_plain_rsa() {
    // The near-contact shell [d, 1.1 d) and the long waves, over 16 seeds
    // each, must agree within 4 standard errors of their difference.
    let (n, d) = (1500, 1.1);
    let b = SimBox::for_density(n, 0.514).unwrap();
    let (mut fast_c, mut plain_c, mut fast_s, mut plain_s) = (vec![], vec![], vec![], vec![]);
    for seed in 0..16 {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1000 + seed);
        let (f, ins) = place_random(n, b, d, &mut rng, &mut |_| {}).unwrap();
        // Most of the filling is left to the cells, the part under test.
        assert!(ins.cells_from < n * 9 / 10, "{ins:?}");
        let p = plain_rsa(n, b, d, 2000 + seed);
        fast_c.push(pairs_within(&f, b, 1.1 * d));
        plain_c.push(pairs_within(&p, b, 1.1 * d));
        fast_s.push(long_waves(&f, b.l));
        plain_s.push(long_waves(&p, b.l));
    }
    for (what, a, c) in [
        ("near-contact pairs", &fast_c, &plain_c),
        ("S(k) at shells 1-3", &fast_s, &plain_s),
    ] {
        let (ma, sa) = mean_se(a);
        let (mc, sc) = mean_se(c);
        let z = (ma - mc) / sa.hypot(sc);
        assert!(
            z.abs() < 4.0,
            "{what}: fast {ma} ± {sa}, plain {mc} ± {sc} (z = {z:.2})"
        );
    }
}

#[test]
fn random_placement_has_the_long_waves_of_a_fluid() {
    // S(k) at the smallest shells, over 4 seeds: within 2x of the
    // Carnahan-Starling S(0) at the placement's packing (0.061 at 0.358).
    // A lattice has none, so the check can fail: the full 27³ lattice the
    // melt starts from, before its first sweep. (The melt restores them in
    // a box this small; at N = 400000 the melted placement's are 0.02,
    // docs/study/relaxation.md.)
    let n = 27 * 27 * 27;
    let mut rnd = vec![];
    for seed in 1..=4 {
        let (p, b) = initial_state(&params(n, seed)).unwrap();
        rnd.push(long_waves(&positions(&p), b.l));
    }
    let (r, se) = mean_se(&rnd);
    let cs = structure::carnahan_starling_s0(params(n, 1).packing());
    assert!(
        r > 0.5 * cs && r < 2.0 * cs,
        "random S = {r} ± {se}, Carnahan-Starling {cs}"
    );
    let b = SimBox::for_density(n, 0.514).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let (lat, _) = place(n, b, 1.1, 0, f64::INFINITY, &mut rng, &mut |_| {}).unwrap();
    let s = long_waves(&lat, b.l);
    assert!(s < 0.5 * cs, "lattice S = {s}");
}

#[test]
fn packings_past_the_rsa_limit_are_refused() {
    // Packing 0.45: a fluid exists (melted), random addition cannot get there.
    let p = InitParams {
        density: 0.45 * 6.0 / (std::f64::consts::PI * 1.1f64.powi(3)),
        ..params(2000, 1)
    };
    let e = initial_state(&p).unwrap_err();
    assert_eq!(e.field, "density");
    assert!(
        e.problem.contains("random sequential addition"),
        "{}",
        e.problem
    );
    // Just past the limit the check is the filling itself, which must stop.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let b = SimBox::for_density(3000, 0.62).unwrap();
    let e = place_random(3000, b, 1.1, &mut rng, &mut |_| {}).unwrap_err();
    assert!(e.problem.contains("filled the box"), "{}", e.problem);
}
