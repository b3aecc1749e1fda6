//! Two ensembles of the same observable side by side: are they the same
//! within their errors? Welch's two-sample t test per time (unequal
//! variances), and the difference in units of its standard error.

use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::ScaleError;

/// Mean and standard error of one ensemble at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    pub mean: f64,
    /// Standard error of the mean, s / sqrt(n).
    pub err: f64,
    pub n: usize,
}

/// Mean, standard error (sample variance, n − 1) and count.
pub fn moments(x: &[f64]) -> Moments {
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
    } else {
        f64::NAN
    };
    Moments {
        mean,
        err: (var / n as f64).sqrt(),
        n,
    }
}

/// Welch's test of equal means.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Welch {
    pub a: Moments,
    pub b: Moments,
    /// (mean_b − mean_a) / sqrt(err_a² + err_b²): the difference in units
    /// of its standard error (Welch's t statistic).
    pub z: f64,
    /// Welch-Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p value of t with `df` degrees of freedom.
    pub p: f64,
}

/// Welch's two-sample test on the runs `a` and `b` (each at least 2).
/// Two identical constant samples give z = 0, p = 1.
pub fn welch(a: &[f64], b: &[f64]) -> Result<Welch, ScaleError> {
    for (name, x) in [("first", a), ("second", b)] {
        if x.len() < 2 {
            return Err(ScaleError::TooLittle {
                what: format!("two-sample test ({name} ensemble)"),
                need: 2,
                of: "runs".into(),
                got: x.len(),
            });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(ScaleError::NonFinite {
                name: name.to_string(),
            });
        }
    }
    let (ma, mb) = (moments(a), moments(b));
    let (va, vb) = (ma.err * ma.err, mb.err * mb.err);
    let se = (va + vb).sqrt();
    let diff = mb.mean - ma.mean;
    if se == 0.0 {
        let same = diff == 0.0;
        return Ok(Welch {
            a: ma,
            b: mb,
            z: if same {
                0.0
            } else {
                diff.signum() * f64::INFINITY
            },
            df: f64::NAN,
            p: if same { 1.0 } else { 0.0 },
        });
    }
    let df = (va + vb).powi(2) / (va * va / (ma.n - 1) as f64 + vb * vb / (mb.n - 1) as f64);
    let z = diff / se;
    let dist = StudentsT::new(0.0, 1.0, df).map_err(|cause| ScaleError::StudentT {
        what: "two-sample test",
        cause,
    })?;
    Ok(Welch {
        a: ma,
        b: mb,
        z,
        df,
        p: 2.0 * (1.0 - dist.cdf(z.abs())),
    })
}

/// The paired test of runs that share their initial states (run k of
/// `a` and of `b` from the same seed): the mean of the differences
/// b_k − a_k in units of its standard error, with n − 1 degrees of
/// freedom. It sees a systematic shift that the scatter between seeds
/// hides from [`welch`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paired {
    pub diff: Moments,
    pub z: f64,
    pub p: f64,
}

pub fn paired(a: &[f64], b: &[f64]) -> Result<Paired, ScaleError> {
    if a.len() != b.len() || a.len() < 2 {
        return Err(ScaleError::Unpaired {
            what: "paired test: needs two equal samples of at least 2",
            a: a.len(),
            b: b.len(),
        });
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let m = moments(&d);
    if m.err.is_nan() || m.err <= 0.0 {
        let same = m.mean == 0.0;
        return Ok(Paired {
            diff: m,
            z: if same {
                0.0
            } else {
                m.mean.signum() * f64::INFINITY
            },
            p: if same { 1.0 } else { 0.0 },
        });
    }
    let z = m.mean / m.err;
    let dist =
        StudentsT::new(0.0, 1.0, (d.len() - 1) as f64).map_err(|cause| ScaleError::StudentT {
            what: "paired test",
            cause,
        })?;
    Ok(Paired {
        diff: m,
        z,
        p: 2.0 * (1.0 - dist.cdf(z.abs())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_by_hand() {
        let m = moments(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m.mean, 2.5);
        // s² = 5/3, err = sqrt(5/12).
        assert!((m.err - (5.0f64 / 12.0).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn welch_against_a_textbook_case() {
        // Equal sizes and variances: df = 2n − 2, t from the pooled form.
        let a = [1.0, 2.0, 3.0, 4.0, 5.0];
        let b = [3.0, 4.0, 5.0, 6.0, 7.0];
        let w = welch(&a, &b).unwrap();
        // s² = 2.5 each, se = sqrt(2 · 2.5 / 5) = 1, t = 2, df = 8.
        assert!((w.z - 2.0).abs() < 1e-12 && (w.df - 8.0).abs() < 1e-12);
        // Two-sided p of t = 2 at 8 df is 0.0805 (tables: t_0.975(8) = 2.306
        // > 2 > t_0.95(8) = 1.860, so 0.05 < p < 0.10).
        assert!((w.p - 0.0805).abs() < 5e-4, "p {}", w.p);
    }

    #[test]
    fn welch_quantile_matches_tables() {
        // a = [-1, 1] and b = [x - 1, x + 1] (errors 1 each): df = 2 and
        // t = x / sqrt 2. Student's table: t_0.975(2) = 4.303, so p = 0.05.
        let x = 4.303 * 2f64.sqrt();
        let w = welch(&[-1.0, 1.0], &[x - 1.0, x + 1.0]).unwrap();
        assert!((w.df - 2.0).abs() < 1e-12);
        assert!((w.p - 0.05).abs() < 2e-4, "p {}", w.p);
        let same = welch(&[0.0; 3], &[0.0; 3]).unwrap();
        assert_eq!((same.z, same.p), (0.0, 1.0));
    }

    #[test]
    fn paired_sees_a_shift_that_welch_misses() {
        // Large scatter between runs, a small common shift: b = a + 0.1 + tiny noise.
        let a = [1.0, 5.0, 9.0, 13.0];
        let b = [1.11, 5.09, 9.1, 13.1];
        let w = welch(&a, &b).unwrap();
        let p = paired(&a, &b).unwrap();
        assert!(w.p > 0.9, "welch p {}", w.p);
        assert!(p.p < 1e-3, "paired p {}", p.p);
        // d = 0.11, 0.09, 0.1, 0.1: mean 0.1, s = sqrt(0.0002/3).
        assert!((p.diff.mean - 0.1).abs() < 1e-12);
        assert!((p.diff.err - (0.0002f64 / 3.0).sqrt() / 2.0).abs() < 1e-12);
        assert!(paired(&a, &b[..3]).is_err());
    }

    #[test]
    fn welch_refuses_single_runs_and_nan() {
        assert!(welch(&[1.0], &[1.0, 2.0]).is_err());
        assert!(welch(&[1.0, f64::NAN], &[1.0, 2.0]).is_err());
    }
}
