//! A study's arithmetic (`grancool study`): exponents from per-run fits
//! with Student-t intervals, effective exponents against t with their
//! intervals, and an error budget from pairs of ensembles that differ in
//! one thing. Pure: runs in, numbers out.
//!
//! Few runs make Gaussian errors too narrow, so every interval here is the
//! Student-t one on n − 1 degrees of freedom of the per-run values: the
//! mean of the runs' exponents and t(0.975, n − 1) s / √n.

use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::{ScaleError, line_fit, power_fit, too_little, two_sample};

/// One run's length against time.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    pub seed: u64,
    pub t: Vec<f64>,
    pub l: Vec<f64>,
}

/// The mean of per-run values with its Student-t 95 % half-width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub mean: f64,
    /// t(0.975, n − 1) s / √n.
    pub half95: f64,
    /// The standard error s / √n.
    pub err: f64,
    pub n: usize,
}

/// The Student-t estimate of the values (at least 2, all finite).
pub fn estimate(x: &[f64]) -> Result<Estimate, ScaleError> {
    if x.len() < 2 {
        return Err(too_little("a Student-t interval", 2, "runs", x.len()));
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(ScaleError::NonFiniteRun { n: x.len() });
    }
    let m = two_sample::moments(x);
    let q = t975(x.len() - 1);
    Ok(Estimate {
        mean: m.mean,
        half95: q * m.err,
        err: m.err,
        n: m.n,
    })
}

/// [`estimate`], or for a single run its value with no interval (NaN): a
/// curve can be drawn from one run, an error cannot.
fn estimate_or_one(x: &[f64]) -> Result<Estimate, ScaleError> {
    match x {
        [v] if v.is_finite() => Ok(Estimate {
            mean: *v,
            half95: f64::NAN,
            err: f64::NAN,
            n: 1,
        }),
        _ => estimate(x),
    }
}

/// The 97.5 % quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> f64 {
    StudentsT::new(0.0, 1.0, df as f64).map_or(f64::NAN, |d| d.inverse_cdf(0.975))
}

/// Each run's exponent of L ∝ t^α fitted over t in [lo, hi].
pub fn run_exponents(runs: &[Run], lo: f64, hi: f64) -> Result<Vec<f64>, ScaleError> {
    runs.iter()
        .map(|r| {
            power_fit(&r.t, &r.l, lo, hi)
                .map(|f| f.slope)
                .map_err(|e| ScaleError::Within {
                    what: format!("seed {}", r.seed),
                    cause: Box::new(e),
                })
        })
        .collect()
}

/// Each run's asymptotic exponent under the model α_eff = α∞ + b / L: the
/// run's effective exponents d ln L / d ln t between consecutive snapshots
/// in [lo, hi] (L the pair's geometric mean) fitted by least squares on
/// 1 / L, read at 1 / L = 0. The model is an assumption: it holds for
/// L = C t^α∞ − b / α∞ (a constant offset to the length), not in general.
pub fn run_asymptotes(runs: &[Run], lo: f64, hi: f64) -> Result<Vec<f64>, ScaleError> {
    runs.iter()
        .map(|r| {
            let pts: Vec<(f64, f64)> =
                r.t.iter()
                    .zip(&r.l)
                    .filter(|(t, l)| **t >= lo && **t <= hi && **t > 0.0 && **l > 0.0)
                    .map(|(t, l)| (*t, *l))
                    .collect();
            let (inv, slope): (Vec<f64>, Vec<f64>) = pts
                .windows(2)
                .filter(|w| w[1].0 > w[0].0)
                .map(|w| {
                    let ((t0, l0), (t1, l1)) = (w[0], w[1]);
                    (1.0 / (l0 * l1).sqrt(), (l1 / l0).ln() / (t1 / t0).ln())
                })
                .unzip();
            if inv.len() < 3 {
                return Err(too_little(
                    &format!("seed {}: the asymptote over [{lo}, {hi}]", r.seed),
                    3,
                    "effective exponents",
                    inv.len(),
                ));
            }
            line_fit(&inv, &slope).map(|f| f.intercept)
        })
        .collect()
}

/// The exponent over [lo, hi]: the runs' fits averaged, Student-t.
pub fn exponent(runs: &[Run], lo: f64, hi: f64) -> Result<Estimate, ScaleError> {
    estimate(&run_exponents(runs, lo, hi)?)
}

/// The effective exponent d ln L / d ln t between consecutive snapshots
/// that every run has (matched by time to 1e-9 relative), at the
/// geometric mean of the two times: each run's slope, averaged with its
/// Student-t interval (none for a single run).
pub fn local_exponents(runs: &[Run]) -> Result<Vec<(f64, Estimate)>, ScaleError> {
    Ok(local_exponents_with_length(runs)?
        .into_iter()
        .map(|(t, _, e)| (t, e))
        .collect())
}

/// [`local_exponents`] with the length at each pair's midpoint: the
/// geometric mean over runs and over the pair's two times (for the
/// effective exponent against 1 / L).
pub fn local_exponents_with_length(runs: &[Run]) -> Result<Vec<(f64, f64, Estimate)>, ScaleError> {
    let Some(first) = runs.first() else {
        return Err(too_little("effective exponents", 2, "runs", 0));
    };
    let at = |r: &Run, t: f64| {
        r.t.iter()
            .position(|&x| (x - t).abs() <= 1e-9 * t.abs().max(1.0))
            .map(|k| r.l[k])
    };
    let times: Vec<f64> = first
        .t
        .iter()
        .copied()
        .filter(|&t| t > 0.0 && runs.iter().all(|r| at(r, t).is_some_and(|l| l > 0.0)))
        .collect();
    let mut out = Vec::new();
    for w in times.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        if t1 <= t0 {
            continue;
        }
        let slopes: Vec<f64> = runs
            .iter()
            .map(|r| {
                let (a, b) = (at(r, t0).unwrap_or(f64::NAN), at(r, t1).unwrap_or(f64::NAN));
                (b / a).ln() / (t1 / t0).ln()
            })
            .collect();
        let ln_l: f64 = runs
            .iter()
            .map(|r| 0.5 * (at(r, t0).unwrap_or(f64::NAN) * at(r, t1).unwrap_or(f64::NAN)).ln())
            .sum::<f64>()
            / runs.len() as f64;
        out.push(((t0 * t1).sqrt(), ln_l.exp(), estimate_or_one(&slopes)?));
    }
    Ok(out)
}

/// The runs' mean length at every time they all have, with its Student-t
/// interval (none for a single run).
pub fn mean_lengths(runs: &[Run]) -> Result<Vec<(f64, Estimate)>, ScaleError> {
    let Some(first) = runs.first() else {
        return Err(too_little("mean lengths", 2, "runs", 0));
    };
    let mut out = Vec::new();
    for &t in &first.t {
        let ls: Option<Vec<f64>> = runs
            .iter()
            .map(|r| {
                r.t.iter()
                    .position(|&x| (x - t).abs() <= 1e-9 * t.abs().max(1.0))
                    .map(|q| r.l[q])
            })
            .collect();
        let Some(ls) = ls else { continue };
        if ls.iter().all(|l| l.is_finite()) {
            out.push((t, estimate_or_one(&ls)?));
        }
    }
    Ok(out)
}

/// Runs extrapolated to zero cell side: for each seed every series has,
/// at each time they all have, the intercept of L against the cell side a
/// (least squares over the series, at least 2): L(t; a → 0). `series` are
/// (a, the runs on grids of side a), the same trajectories coarse-grained
/// on each grid.
pub fn extrapolate_to_zero(series: &[(f64, &[Run])]) -> Result<Vec<Run>, ScaleError> {
    if series.len() < 2 {
        return Err(too_little(
            "an extrapolation in the cell side",
            2,
            "grids",
            series.len(),
        ));
    }
    let at = |r: &Run, t: f64| {
        r.t.iter()
            .position(|&x| (x - t).abs() <= 1e-9 * t.abs().max(1.0))
            .map(|k| r.l[k])
    };
    let mut out = Vec::new();
    for r0 in series[0].1 {
        let others: Option<Vec<(f64, &Run)>> = series
            .iter()
            .map(|(a, runs)| runs.iter().find(|r| r.seed == r0.seed).map(|r| (*a, r)))
            .collect();
        let Some(others) = others else { continue };
        let (mut t, mut l) = (Vec::new(), Vec::new());
        for &tt in &r0.t {
            let pts: Option<Vec<(f64, f64)>> = others
                .iter()
                .map(|(a, r)| at(r, tt).filter(|v| v.is_finite()).map(|v| (*a, v)))
                .collect();
            let Some(pts) = pts else { continue };
            let (xa, yl): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
            let f = line_fit(&xa, &yl)?;
            t.push(tt);
            l.push(f.intercept);
        }
        out.push(Run {
            seed: r0.seed,
            t,
            l,
        });
    }
    if out.is_empty() {
        return Err(ScaleError::NoCommonSeed);
    }
    Ok(out)
}

/// A systematic: the shift of an exponent between two ensembles that
/// differ in one thing, with its standard error (Welch: unequal variances)
/// and the Student-t 95 % half-width on the Welch-Satterthwaite degrees of
/// freedom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shift {
    /// b − a.
    pub delta: f64,
    pub err: f64,
    pub half95: f64,
}

/// The shift from the runs' exponents `a` to `b`.
pub fn shift(a: &[f64], b: &[f64]) -> Result<Shift, ScaleError> {
    let w = two_sample::welch(a, b)?;
    let err = (w.a.err * w.a.err + w.b.err * w.b.err).sqrt();
    let q = StudentsT::new(0.0, 1.0, w.df.max(1.0)).map_or(f64::NAN, |d| d.inverse_cdf(0.975));
    Ok(Shift {
        delta: w.b.mean - w.a.mean,
        err,
        half95: q * err,
    })
}

/// The shift from `a` to `b` for runs paired by seed (the same initial
/// states: their difference run by run, Student-t on n − 1 degrees of
/// freedom); the runs' exponents in the same seed order.
pub fn paired_shift(a: &[f64], b: &[f64]) -> Result<Shift, ScaleError> {
    if a.len() != b.len() {
        return Err(ScaleError::Unpaired {
            what: "a paired shift needs the same runs",
            a: a.len(),
            b: b.len(),
        });
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let e = estimate(&d)?;
    Ok(Shift {
        delta: e.mean,
        err: e.err,
        half95: e.half95,
    })
}

/// Two ensembles' lengths at one time both have: their means, b's over a's
/// less one, and b − a in its errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LengthShift {
    pub t: f64,
    pub a: f64,
    pub b: f64,
    /// mean b / mean a − 1.
    pub rel: f64,
    /// (b − a) / its standard error: paired by seed where both have the
    /// same seeds in the same order, else Welch's; NaN with fewer than 2
    /// runs (or pairs).
    pub z: f64,
}

/// [`LengthShift`] at every time of a's first run that every run of both
/// has.
pub fn length_shifts(a: &[Run], b: &[Run]) -> Result<Vec<LengthShift>, ScaleError> {
    let Some(first) = a.first() else {
        return Err(too_little("a length comparison", 1, "runs", 0));
    };
    if b.is_empty() {
        return Err(too_little("a length comparison", 1, "runs", 0));
    }
    let paired = a.iter().map(|r| r.seed).eq(b.iter().map(|r| r.seed));
    let at = |runs: &[Run], t: f64| -> Option<Vec<f64>> {
        runs.iter()
            .map(|r| {
                r.t.iter()
                    .position(|&x| (x - t).abs() <= 1e-9 * t.abs().max(1.0))
                    .map(|q| r.l[q])
                    .filter(|l| l.is_finite())
            })
            .collect()
    };
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let se = |x: &[f64]| {
        if x.len() < 2 {
            return f64::NAN;
        }
        let m = mean(x);
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64 / x.len() as f64)
            .sqrt()
    };
    let mut out = Vec::new();
    for &t in &first.t {
        let (Some(la), Some(lb)) = (at(a, t), at(b, t)) else {
            continue;
        };
        let (ma, mb) = (mean(&la), mean(&lb));
        let z = if paired {
            let d: Vec<f64> = la.iter().zip(&lb).map(|(x, y)| y - x).collect();
            mean(&d) / se(&d)
        } else {
            (mb - ma) / se(&la).hypot(se(&lb))
        };
        out.push(LengthShift {
            t,
            a: ma,
            b: mb,
            rel: mb / ma - 1.0,
            z,
        });
    }
    Ok(out)
}

/// The total error of a budget: the statistical half-width and every
/// systematic shift in quadrature (a shift is counted whole, however
/// well it is resolved: the budget does not subtract what chance may
/// have put into it).
pub fn total(stat: f64, shifts: &[f64]) -> f64 {
    (stat * stat + shifts.iter().map(|s| s * s).sum::<f64>()).sqrt()
}

#[cfg(test)]
mod tests {

    /// L = C t^a − b / a has α_eff = a + b / L exactly: the fit on 1 / L
    /// reads a at 1 / L = 0 (to the finite differences' error).
    #[test]
    fn the_asymptote_of_a_length_with_an_offset_is_its_exponent() {
        let (a, b) = (1.0 / 3.0, 0.8);
        let runs: Vec<Run> = [1.0, 1.3]
            .iter()
            .enumerate()
            .map(|(k, &c)| {
                let t: Vec<f64> = (0..60)
                    .map(|i| 10f64.powf(2.0 + 0.025 * i as f64))
                    .collect();
                let l = t.iter().map(|&x| c * x.powf(a) - b / a).collect();
                Run {
                    seed: k as u64,
                    t,
                    l,
                }
            })
            .collect();
        let got = run_asymptotes(&runs, 100.0, 3000.0).unwrap();
        for g in &got {
            assert!((g - a).abs() < 2e-3, "{got:?}");
        }
        // The pure power law of the same runs misses it by the offset's pull.
        let plain = run_exponents(&runs, 100.0, 3000.0).unwrap();
        assert!(plain.iter().all(|p| (p - a).abs() > 0.02), "{plain:?}");
        assert!(run_asymptotes(&runs, 100.0, 110.0).is_err());
    }

    /// Paired by seed: the per-seed differences' mean over their standard
    /// error; other seeds: Welch's; times that not every run has are left.
    #[test]
    fn length_shifts_part_each_time_by_its_errors() {
        let run = |seed, l: [f64; 3]| Run {
            seed,
            t: vec![1.0, 2.0, 3.0],
            l: l.to_vec(),
        };
        let a = [run(1, [1.0, 2.0, 3.0]), run(2, [1.2, 2.2, 3.2])];
        let mut b = [run(1, [1.1, 2.3, 3.0]), run(2, [1.3, 2.3, 3.4])];
        b[1].t[2] = 3.5;
        let s = length_shifts(&a, &b).unwrap();
        assert_eq!(s.len(), 2);
        // t = 1: differences 0.1, 0.1: no spread, z infinite.
        assert!((s[0].rel - (1.2 / 1.1 - 1.0)).abs() < 1e-12 && s[0].z > 1e6);
        // t = 2: differences 0.3, 0.1: mean 0.2, se 0.1.
        assert!((s[1].z - 2.0).abs() < 1e-9, "{:?}", s[1]);
        // Welch with other seeds: (2.3 - 2.1) / hypot(0.1, 0.0) = 2 at t = 2.
        let b2 = [run(3, [1.1, 2.3, 3.0]), run(4, [1.3, 2.3, 3.4])];
        let w = length_shifts(&a, &b2).unwrap();
        assert!((w[1].z - 2.0).abs() < 1e-9, "{:?}", w[1]);
        assert!((w[0].z - 0.1 / 0.02f64.sqrt()).abs() < 1e-9, "{:?}", w[0]);
    }
    use super::*;

    fn runs(alphas: &[f64]) -> Vec<Run> {
        alphas
            .iter()
            .enumerate()
            .map(|(k, &a)| {
                let t: Vec<f64> = (0..12).map(|i| 10f64.powf(0.25 * i as f64)).collect();
                let l = t
                    .iter()
                    .map(|&x| (1.0 + 0.1 * k as f64) * x.powf(a))
                    .collect();
                Run {
                    seed: k as u64 + 1,
                    t,
                    l,
                }
            })
            .collect()
    }

    #[test]
    fn the_interval_is_students_and_the_fits_recover_exact_powers() {
        // t(0.975, 7) = 2.3646 (tables); (3, 2.447 for 6; 12.706 for 1).
        assert!((t975(7) - 2.3646).abs() < 1e-4);
        assert!((t975(1) - 12.706).abs() < 1e-3);
        let e = estimate(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        // s = 1.29099, err = 0.645497, t(0.975, 3) = 3.18245.
        assert!((e.mean - 2.5).abs() < 1e-12);
        assert!((e.err - 0.645_497).abs() < 1e-6);
        assert!((e.half95 - 3.182_45 * 0.645_497).abs() < 1e-4);
        assert!(estimate(&[1.0]).is_err());
        // Exact powers, prefactors differing by run: every fit is the power.
        let rs = runs(&[0.3, 0.3, 0.3]);
        let a = exponent(&rs, 1.0, 100.0).unwrap();
        assert!((a.mean - 0.3).abs() < 1e-12 && a.half95 < 1e-12);
        for (t, e) in local_exponents(&rs).unwrap() {
            assert!(t > 0.0 && (e.mean - 0.3).abs() < 1e-12);
        }
        let m = mean_lengths(&rs).unwrap();
        assert_eq!(m.len(), 12);
        assert!(
            (m[4].1.mean - 1.1 * 10f64.powf(0.3)).abs() < 1e-9,
            "{:?}",
            m[4]
        );
        // The midpoint's length: the geometric mean of the runs' (prefactors
        // 1, 1.1, 1.2) at the geometric mean of the two times.
        let g = (1.0f64 * 1.1 * 1.2).cbrt();
        for (t, l, _) in local_exponents_with_length(&rs).unwrap() {
            assert!((l - g * t.powf(0.3)).abs() < 1e-9 * l, "{t} {l}");
        }
    }

    #[test]
    fn a_shift_is_the_difference_of_means_with_welchs_error() {
        let a = [0.30, 0.32, 0.31, 0.29];
        let b = [0.26, 0.27, 0.25, 0.28];
        let s = shift(&a, &b).unwrap();
        let (ma, mb) = (0.305, 0.265);
        assert!((s.delta - (mb - ma)).abs() < 1e-12);
        let ea = two_sample::moments(&a).err;
        let eb = two_sample::moments(&b).err;
        assert!((s.err - (ea * ea + eb * eb).sqrt()).abs() < 1e-12);
        assert!(s.half95 > 2.0 * s.err);
        assert!((total(0.03, &[0.04]) - 0.05).abs() < 1e-12);
        // Paired: a common run-to-run spread cancels.
        let p = paired_shift(&a, &[0.27, 0.29, 0.28, 0.26]).unwrap();
        assert!((p.delta + 0.03).abs() < 1e-12 && p.err < 1e-12);
        assert!(paired_shift(&a, &b[..3]).is_err());
        // L = L0 + c a on every grid: the extrapolation gives L0 exactly.
        let grid = |a: f64| -> Vec<Run> {
            runs(&[0.3, 0.3])
                .into_iter()
                .map(|mut r| {
                    r.l = r.l.iter().map(|l| l + 0.7 * a).collect();
                    r
                })
                .collect()
        };
        let (g1, g2, g3) = (grid(1.15), grid(1.44), grid(2.87));
        let z = extrapolate_to_zero(&[(1.15, &g1), (1.44, &g2), (2.87, &g3)]).unwrap();
        let want = runs(&[0.3, 0.3]);
        for (a, b) in z.iter().zip(&want) {
            for (x, y) in a.l.iter().zip(&b.l) {
                assert!((x - y).abs() < 1e-9 * y, "{x} {y}");
            }
        }
        assert!(extrapolate_to_zero(&[(1.0, &g1)]).is_err());
        // Runs with different exponents: the local exponents see them.
        let rs = runs(&[0.2, 0.4]);
        let l = local_exponents(&rs).unwrap();
        assert!(
            l.iter()
                .all(|(_, e)| (e.mean - 0.3).abs() < 1e-12 && e.n == 2)
        );
    }
}
