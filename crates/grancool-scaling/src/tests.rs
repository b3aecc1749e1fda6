use super::*;

fn gauss(rng: &mut Xoshiro256PlusPlus) -> f64 {
    let u: f64 = rng.random_range(1e-12..1.0);
    let v: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn ensemble(runs: usize, a: f64, noise: f64, seed: u64) -> Vec<Series> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let t: Vec<f64> = (0..20).map(|k| 10f64.powf(k as f64 / 6.0)).collect();
    (0..runs)
        .map(|_| Series {
            t: t.clone(),
            y: t.iter()
                .map(|x| 0.8 * x.powf(a) * (noise * gauss(&mut rng)).exp())
                .collect(),
        })
        .collect()
}

#[test]
fn growth_recovers_the_exponent_inside_its_error_bar() {
    let mut inside = 0;
    for seed in 0..20 {
        let g = growth(&ensemble(10, 1.0 / 3.0, 0.1, seed), (1.0, 1e4), 400, seed).unwrap();
        if (g.alpha - 1.0 / 3.0).abs() < 2.0 * g.alpha_err {
            inside += 1;
        }
        assert!(g.alpha_err > 0.0 && g.alpha_err < 0.05);
    }
    // A 2-sigma bar holds about 95 % of the time.
    assert!(inside >= 16, "only {inside} of 20 inside 2 sigma");
}

#[test]
fn bootstrap_error_shrinks_with_more_runs() {
    let few = growth(&ensemble(5, 0.5, 0.2, 1), (1.0, 1e4), 500, 1).unwrap();
    let many = growth(&ensemble(80, 0.5, 0.2, 1), (1.0, 1e4), 500, 1).unwrap();
    assert!(
        many.alpha_err < 0.5 * few.alpha_err,
        "{} vs {}",
        many.alpha_err,
        few.alpha_err
    );
}

#[test]
fn growth_errors_on_too_little_data() {
    let one = ensemble(1, 0.3, 0.1, 2);
    assert!(matches!(
        growth(&one, (1.0, 1e4), 10, 0),
        Err(ScaleError::TooLittle { .. })
    ));
    let two = ensemble(2, 0.3, 0.1, 2);
    let e = growth(&two, (2.0, 3.0), 10, 0).unwrap_err();
    assert!(e.to_string().contains("needs at least 3 times"), "{e}");
    let mut gap = ensemble(3, 0.3, 0.1, 2);
    gap[1].y[10] = f64::NAN;
    assert!(
        growth(&gap, (1.0, 1e4), 10, 0)
            .unwrap_err()
            .to_string()
            .contains("L missing")
    );
    let single_time: Vec<Series> = (0..3)
        .map(|_| Series {
            t: vec![1.0],
            y: vec![1.0],
        })
        .collect();
    assert!(growth(&single_time, (0.0, 10.0), 10, 0).is_err());
}

#[test]
fn local_exponent_of_a_power_law() {
    let t: Vec<f64> = (1..10).map(|k| k as f64).collect();
    let y: Vec<f64> = t.iter().map(|x| x.powf(0.25)).collect();
    let local = local_exponent(&t, &y);
    assert_eq!(local.len(), t.len() - 1);
    for (tm, s) in local {
        assert!(tm > 1.0 && tm < 9.0);
        assert!((s - 0.25).abs() < 1e-12);
    }
}

fn master(x: f64) -> f64 {
    (-x * x).exp() * (1.0 + 0.3 * x)
}

fn curves_at(times: &[f64], a: f64, noise: f64, seed: u64, scramble: bool) -> Vec<Curve> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    times
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let len = t.powf(a) * if scramble { 1.0 + 0.3 * i as f64 } else { 1.0 };
            let x: Vec<f64> = (0..40).map(|k| 0.25 * k as f64).collect();
            let y = x
                .iter()
                .map(|r| master(r / len) + noise * gauss(&mut rng))
                .collect();
            Curve {
                x,
                y,
                dy: vec![noise; 40],
            }
        })
        .collect()
}

#[test]
fn collapse_quality_near_one_for_a_master_curve_and_large_when_scrambled() {
    let times = [10.0f64, 30.0, 100.0, 300.0];
    let a = 1.0 / 3.0;
    let scale = |cs: Vec<Curve>| -> Vec<Curve> {
        cs.into_iter()
            .zip(times)
            .map(|(c, t)| Curve {
                x: c.x.iter().map(|x| x / t.powf(a)).collect(),
                ..c
            })
            .collect()
    };
    let (good, n) = collapse_quality(&scale(curves_at(&times, a, 0.01, 1, false))).unwrap();
    assert!(n > 50);
    // Interpolation adds a little on top of the noise: S slightly above 1.
    assert!(good > 0.5 && good < 2.0, "good collapse S = {good}");
    let (bad, _) = collapse_quality(&scale(curves_at(&times, a, 0.01, 1, true))).unwrap();
    assert!(bad > 50.0, "scrambled S = {bad}");
    let (ab, err, smin) =
        best_collapse_exponent(&times, &curves_at(&times, a, 0.01, 2, false), 0.1, 0.6, 101)
            .unwrap();
    // Within three of its errors, and the error itself small: together at
    // most 0.03 from 1/3.
    assert!(err > 0.0 && err < 0.01, "error {err}");
    assert!((ab - a).abs() < 3.0 * err, "best {ab} ± {err}, S {smin}");
}

#[test]
fn porod_tail_of_k_minus_six() {
    let k: Vec<f64> = (1..60).map(|i| 0.1 * i as f64).collect();
    let s: Vec<f64> = k.iter().map(|x| 5.0 / (1.0 + x.powi(6))).collect();
    let f = power_fit(&k, &s, 3.0, 6.0).unwrap();
    assert!((f.slope + 6.0).abs() < 0.02, "{}", f.slope);
    assert!(power_fit(&k, &s, 3.0, 3.15).is_err());
}

#[test]
fn haff_law_gives_back_its_tau() {
    let t: Vec<f64> = (0..200).map(|i| 0.05 * i as f64).collect();
    let tau = 1.7;
    // Follows Haff until t = 6, then decays faster.
    let temp: Vec<f64> = t
        .iter()
        .map(|&x| 1.2 / (1.0 + x / tau).powi(2) * if x > 6.0 { (-(x - 6.0)).exp() } else { 1.0 })
        .collect();
    let h = haff_fit(&t, &temp, 5.0, 0.1).unwrap();
    assert!((h.tau - tau).abs() < 1e-3 * tau, "tau {}", h.tau);
    assert!((h.t0 - 1.2).abs() < 1e-3);
    assert!(h.rms_log_residual < 1e-6);
    let leave = h.t_leave.unwrap();
    assert!(leave > 6.0 && leave < 6.3, "leaves at {leave}");
    assert!(haff_fit(&t[..3], &temp[..3], 5.0, 0.1).is_err());
}
