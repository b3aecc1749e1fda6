//! # grancool-scaling
//!
//! Fifth stage of the pipeline (init → md → coarse → correlate → **scale**):
//! physics §6 as pure data in, data out. Inputs are per-run series (several runs
//! of one μ); outputs are numbers with error bars. The CLI's `scale` stage
//! reads the correlation tables and writes the results table.
//!
//! - [`growth`]: α from a least-squares fit of ln L against ln t over a time
//!   window, on the ensemble mean of ln L; its error from a bootstrap over
//!   runs; [`local_exponent`] d ln L / d ln t between successive times.
//! - [`collapse_quality`]: the Houdayer-Hartmann measure S of a family of
//!   curves y_i(x) with errors (S ≈ 1 for a collapse within errors, ≫ 1
//!   otherwise); [`best_collapse_exponent`] the α that minimises S for
//!   x = r / t^α, with the S_min + 1 rule for its error.
//! - [`power_fit`]: exponent of y ∝ x^p with its regression error (Porod).
//! - [`haff_fit`]: T(t) = T0 / (1 + t/τ)² by least squares in ln T, and the
//!   first time the data leave the law by more than a given fraction.
//! - [`offset_growth`]: L = L0 + A t^α (a finite initial length) with
//!   bootstrap errors; [`porod_window`]: the k range where S stands a decade
//!   above its large-k floor.
//! - [`compare`]: two ensembles side by side, Welch's two-sample test per
//!   time (used to validate the adaptive time step against the fixed one).

/// This crate's version: part of the cache key of what its stage computes.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

pub mod analysis;
mod growth_offset;
pub mod quantity;
pub mod study;
pub mod two_sample;

pub use growth_offset::{OffsetFit, offset_growth, offset_power_fit, porod_window};

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use thiserror::Error;

/// Why an analysis could not be done.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScaleError {
    #[error("{what}: needs at least {need} {of}, got {got}")]
    TooLittle {
        what: String,
        need: usize,
        of: String,
        got: usize,
    },
    /// The runs of one analysis were not sampled at the same times.
    #[error("{what}: the runs do not share their times")]
    TimesDiffer { what: &'static str },
    /// The runs of one μ follow different snapshot schedules.
    #[error(
        "mu = {mu}: the runs' snapshot times differ ({n_first} in {first}, {n_other} in {other}); \
         an ensemble needs one schedule"
    )]
    Schedules {
        mu: f64,
        first: String,
        n_first: usize,
        other: String,
        n_other: usize,
    },
    #[error("the analysis needs at least one run")]
    NoRuns,
    #[error("line fit: all x equal")]
    AllXEqual,
    /// A length that is missing or not positive where a fit needs it.
    #[error("{what}: L missing or not positive {at}")]
    NotPositive { what: &'static str, at: String },
    /// Curves that share no x range.
    #[error("{0}")]
    NoOverlap(&'static str),
    #[error("fit of L0 + A t^alpha failed")]
    OffsetFitFailed,
    #[error("two-sample test: the {name} ensemble has a value that is not finite")]
    NonFinite { name: String },
    #[error("a Student-t interval over {n} runs: a value is not finite")]
    NonFiniteRun { n: usize },
    /// Two samples to be paired that are not the same runs.
    #[error("{what}: {a} against {b}")]
    Unpaired {
        what: &'static str,
        a: usize,
        b: usize,
    },
    #[error("an extrapolation in the cell side: no seed is in every series")]
    NoCommonSeed,
    /// An analysis of one part (a run, a seed) failed: which, and why.
    #[error("{what}: {cause}")]
    Within {
        what: String,
        cause: Box<ScaleError>,
    },
    /// A Student-t distribution could not be made (its degrees of freedom).
    #[error("{what}: {cause}")]
    StudentT {
        what: &'static str,
        cause: statrs::distribution::StudentsTError,
    },
}

fn too_little(what: &str, need: usize, of: &str, got: usize) -> ScaleError {
    ScaleError::TooLittle {
        what: what.into(),
        need,
        of: of.into(),
        got,
    }
}

/// A straight-line fit y = a + b x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    pub intercept: f64,
    pub slope: f64,
    /// Standard error of the slope from the residuals (NaN with 2 points).
    pub slope_err: f64,
    pub n: usize,
}

/// Ordinary least squares.
pub fn line_fit(x: &[f64], y: &[f64]) -> Result<Line, ScaleError> {
    let n = x.len();
    if n < 2 {
        return Err(too_little("line fit", 2, "points", n));
    }
    let mx = x.iter().sum::<f64>() / n as f64;
    let my = y.iter().sum::<f64>() / n as f64;
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    if sxx <= 0.0 {
        return Err(ScaleError::AllXEqual);
    }
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let ss: f64 = x
        .iter()
        .zip(y)
        .map(|(a, b)| (b - intercept - slope * a).powi(2))
        .sum();
    let slope_err = if n > 2 {
        (ss / (n - 2) as f64 / sxx).sqrt()
    } else {
        f64::NAN
    };
    Ok(Line {
        intercept,
        slope,
        slope_err,
        n,
    })
}

/// y ∝ x^p fitted in log-log over points with x in [lo, hi] (positive y).
pub fn power_fit(x: &[f64], y: &[f64], lo: f64, hi: f64) -> Result<Line, ScaleError> {
    let (lx, ly): (Vec<f64>, Vec<f64>) = x
        .iter()
        .zip(y)
        .filter(|(a, b)| **a >= lo && **a <= hi && **a > 0.0 && **b > 0.0 && b.is_finite())
        .map(|(a, b)| (a.ln(), b.ln()))
        .unzip();
    if lx.len() < 3 {
        return Err(too_little(
            &format!("power fit over [{lo}, {hi}]"),
            3,
            "points",
            lx.len(),
        ));
    }
    line_fit(&lx, &ly)
}

/// One run's L(t).
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub t: Vec<f64>,
    pub y: Vec<f64>,
}

/// Growth exponent of an ensemble.
#[derive(Debug, Clone, PartialEq)]
pub struct Growth {
    /// Slope of the mean ln L against ln t.
    pub alpha: f64,
    /// Bootstrap standard deviation over runs.
    pub alpha_err: f64,
    /// The regression error of the same fit (for comparison).
    pub alpha_fit_err: f64,
    pub window: (f64, f64),
    /// Times in the window.
    pub n_times: usize,
    pub n_runs: usize,
}

/// Mean over runs of ln y at the window's times; runs must share the times.
fn mean_log(runs: &[&Series], idx: &[usize]) -> Vec<f64> {
    idx.iter()
        .map(|&k| runs.iter().map(|r| r.y[k].ln()).sum::<f64>() / runs.len() as f64)
        .collect()
}

/// α with a bootstrap error from `n_boot` resamplings of the runs.
pub fn growth(
    runs: &[Series],
    window: (f64, f64),
    n_boot: usize,
    seed: u64,
) -> Result<Growth, ScaleError> {
    if runs.len() < 2 {
        return Err(too_little(
            "growth exponent with a bootstrap error",
            2,
            "runs",
            runs.len(),
        ));
    }
    let t = &runs[0].t;
    if runs.iter().any(|r| r.t != *t || r.y.len() != t.len()) {
        return Err(ScaleError::TimesDiffer {
            what: "growth exponent",
        });
    }
    if t.len() < 2 {
        return Err(too_little("growth exponent", 2, "times", t.len()));
    }
    let idx: Vec<usize> = (0..t.len())
        .filter(|&k| t[k] >= window.0 && t[k] <= window.1 && t[k] > 0.0)
        .collect();
    if idx.len() < 3 {
        return Err(too_little(
            &format!("growth fit over t in [{}, {}]", window.0, window.1),
            3,
            "times",
            idx.len(),
        ));
    }
    for r in runs {
        for &k in &idx {
            if !(r.y[k] > 0.0 && r.y[k].is_finite()) {
                return Err(ScaleError::NotPositive {
                    what: "growth exponent",
                    at: format!("at t = {} (C never fell to 0.5?)", t[k]),
                });
            }
        }
    }
    let lt: Vec<f64> = idx.iter().map(|&k| t[k].ln()).collect();
    let all: Vec<&Series> = runs.iter().collect();
    let fit = line_fit(&lt, &mean_log(&all, &idx))?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut boots = Vec::with_capacity(n_boot);
    for _ in 0..n_boot {
        let pick: Vec<&Series> = (0..runs.len())
            .map(|_| &runs[rng.random_range(0..runs.len())])
            .collect();
        boots.push(line_fit(&lt, &mean_log(&pick, &idx))?.slope);
    }
    let mb = boots.iter().sum::<f64>() / boots.len().max(1) as f64;
    let var = boots.iter().map(|b| (b - mb).powi(2)).sum::<f64>() / (boots.len().max(2) - 1) as f64;
    Ok(Growth {
        alpha: fit.slope,
        alpha_err: var.sqrt(),
        alpha_fit_err: fit.slope_err,
        window,
        n_times: idx.len(),
        n_runs: runs.len(),
    })
}

/// The growth exponent extrapolated to infinite length, as phase-ordering
/// studies correct for scaling: the local exponent of the ensemble-mean
/// ln L between successive times in `window`, fitted as a straight line
/// against 1 / L (L at the pair's midpoint, the geometric mean), and read at
/// 1 / L = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Extrapolated {
    /// The intercept: α at 1 / L = 0.
    pub alpha_inf: f64,
    /// Bootstrap standard deviation over runs.
    pub alpha_inf_err: f64,
    /// The slope of the local exponent against 1 / L.
    pub slope: f64,
    /// Local exponents in the fit.
    pub n_points: usize,
}

fn local_vs_inverse_length(lt: &[f64], ml: &[f64]) -> (Vec<f64>, Vec<f64>) {
    (1..lt.len())
        .map(|k| {
            (
                (-(ml[k] + ml[k - 1]) / 2.0).exp(),
                (ml[k] - ml[k - 1]) / (lt[k] - lt[k - 1]),
            )
        })
        .unzip()
}

/// [`Extrapolated`] with a bootstrap error from `n_boot` resamplings of the
/// runs; needs at least 4 times in the window (3 local exponents).
pub fn extrapolated_exponent(
    runs: &[Series],
    window: (f64, f64),
    n_boot: usize,
    seed: u64,
) -> Result<Extrapolated, ScaleError> {
    if runs.len() < 2 {
        return Err(too_little(
            "extrapolated exponent with a bootstrap error",
            2,
            "runs",
            runs.len(),
        ));
    }
    let t = &runs[0].t;
    if runs.iter().any(|r| r.t != *t || r.y.len() != t.len()) {
        return Err(ScaleError::TimesDiffer {
            what: "extrapolated exponent",
        });
    }
    let idx: Vec<usize> = (0..t.len())
        .filter(|&k| t[k] >= window.0 && t[k] <= window.1 && t[k] > 0.0)
        .collect();
    if idx.len() < 4 {
        return Err(too_little(
            &format!(
                "local exponents against 1/L over t in [{}, {}]",
                window.0, window.1
            ),
            4,
            "times",
            idx.len(),
        ));
    }
    if runs
        .iter()
        .any(|r| idx.iter().any(|&k| !(r.y[k] > 0.0 && r.y[k].is_finite())))
    {
        return Err(ScaleError::NotPositive {
            what: "extrapolated exponent",
            at: "in the window".into(),
        });
    }
    let lt: Vec<f64> = idx.iter().map(|&k| t[k].ln()).collect();
    let all: Vec<&Series> = runs.iter().collect();
    let (x, y) = local_vs_inverse_length(&lt, &mean_log(&all, &idx));
    let fit = line_fit(&x, &y)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut boots = Vec::with_capacity(n_boot);
    for _ in 0..n_boot {
        let pick: Vec<&Series> = (0..runs.len())
            .map(|_| &runs[rng.random_range(0..runs.len())])
            .collect();
        let (x, y) = local_vs_inverse_length(&lt, &mean_log(&pick, &idx));
        // A resample whose lengths all coincide has no spread in 1 / L.
        if let Ok(f) = line_fit(&x, &y) {
            boots.push(f.intercept);
        }
    }
    let mb = boots.iter().sum::<f64>() / boots.len().max(1) as f64;
    let var = boots.iter().map(|b| (b - mb).powi(2)).sum::<f64>() / (boots.len().max(2) - 1) as f64;
    Ok(Extrapolated {
        alpha_inf: fit.intercept,
        alpha_inf_err: if boots.len() >= 2 {
            var.sqrt()
        } else {
            f64::NAN
        },
        slope: fit.slope,
        n_points: x.len(),
    })
}

/// d ln y / d ln t between successive positive points: (t_mid, slope).
pub fn local_exponent(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    (1..t.len())
        .filter(|&k| t[k - 1] > 0.0 && y[k - 1] > 0.0 && y[k] > 0.0 && t[k] > t[k - 1])
        .map(|k| {
            (
                (t[k] * t[k - 1]).sqrt(),
                (y[k] / y[k - 1]).ln() / (t[k] / t[k - 1]).ln(),
            )
        })
        .collect()
}

/// One curve of a collapse: x (already scaled), y and the error of y.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub dy: Vec<f64>,
}

/// Linear interpolation of a curve with ascending x; None outside its range.
fn interp(c: &Curve, x: f64) -> Option<(f64, f64)> {
    let k = c.x.partition_point(|&v| v < x);
    if k == 0 || k >= c.x.len() {
        return if k < c.x.len() && c.x[k] == x {
            Some((c.y[k], c.dy[k]))
        } else {
            None
        };
    }
    let (x0, x1) = (c.x[k - 1], c.x[k]);
    let w = (x - x0) / (x1 - x0);
    Some((
        c.y[k - 1] + w * (c.y[k] - c.y[k - 1]),
        c.dy[k - 1] + w * (c.dy[k] - c.dy[k - 1]),
    ))
}

/// Houdayer-Hartmann quality of a collapse: for every point of every curve,
/// the mean Y of the other curves interpolated at its x (where at least one
/// other covers it), and S = mean of (y − Y)² / (dy² + dY²), with dY² the
/// variance of that mean. S ≈ 1 when the curves agree within their errors.
pub fn collapse_quality(curves: &[Curve]) -> Result<(f64, usize), ScaleError> {
    if curves.len() < 2 {
        return Err(too_little("collapse quality", 2, "curves", curves.len()));
    }
    let mut sum = 0.0;
    let mut n = 0usize;
    for (i, c) in curves.iter().enumerate() {
        for p in 0..c.x.len() {
            let others: Vec<(f64, f64)> = curves
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .filter_map(|(_, o)| interp(o, c.x[p]))
                .collect();
            if others.is_empty() {
                continue;
            }
            let m = others.len() as f64;
            let ym = others.iter().map(|o| o.0).sum::<f64>() / m;
            let dy2 = others.iter().map(|o| o.1 * o.1).sum::<f64>() / (m * m);
            let denom = c.dy[p] * c.dy[p] + dy2;
            if denom > 0.0 {
                sum += (c.y[p] - ym).powi(2) / denom;
                n += 1;
            }
        }
    }
    if n == 0 {
        return Err(ScaleError::NoOverlap(
            "collapse quality: the curves do not overlap in x",
        ));
    }
    Ok((sum / n as f64, n))
}

/// The exponent α in [lo, hi] for which curves y_i(r / t_i^α) collapse best,
/// and its error by the S_min + 1 rule (half the width of the α range where
/// S ≤ S_min + 1, found on a grid of `steps` values).
pub fn best_collapse_exponent(
    times: &[f64],
    raw: &[Curve],
    lo: f64,
    hi: f64,
    steps: usize,
) -> Result<(f64, f64, f64), ScaleError> {
    let steps = steps.max(3);
    let scores: Vec<(f64, f64)> = (0..steps)
        .map(|s| {
            let a = lo + (hi - lo) * s as f64 / (steps - 1) as f64;
            let curves: Vec<Curve> = raw
                .iter()
                .zip(times)
                .map(|(c, &t)| Curve {
                    x: c.x.iter().map(|x| x / t.powf(a)).collect(),
                    ..c.clone()
                })
                .collect();
            (a, collapse_quality(&curves).map_or(f64::INFINITY, |q| q.0))
        })
        .collect();
    let (a_best, s_min) =
        scores.iter().copied().fold(
            (f64::NAN, f64::INFINITY),
            |b, s| if s.1 < b.1 { s } else { b },
        );
    if !s_min.is_finite() {
        return Err(ScaleError::NoOverlap(
            "best collapse: no exponent gives overlapping curves",
        ));
    }
    let inside: Vec<f64> = scores
        .iter()
        .filter(|s| s.1 <= s_min + 1.0)
        .map(|s| s.0)
        .collect();
    let half = 0.5
        * (inside.iter().copied().fold(f64::MIN, f64::max)
            - inside.iter().copied().fold(f64::MAX, f64::min));
    let step = (hi - lo) / (steps - 1) as f64;
    Ok((a_best, half.max(0.5 * step), s_min))
}

/// The Haff-law fit of T(t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Haff {
    pub t0: f64,
    pub tau: f64,
    /// RMS of ln T − ln T_fit over the fit window.
    pub rms_log_residual: f64,
    /// First time (after the window) where |T / T_fit − 1| exceeds the
    /// tolerance; None if the data never leave the law.
    pub t_leave: Option<f64>,
    pub n: usize,
}

/// Fits T(t) = T0 / (1 + t/τ)² over 0 ≤ t ≤ `t_fit` (least squares in ln T,
/// T0 free, τ by golden section in ln τ) and finds where the data leave it
/// by more than `tol` (a fraction).
pub fn haff_fit(t: &[f64], temp: &[f64], t_fit: f64, tol: f64) -> Result<Haff, ScaleError> {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(temp)
        .filter(|(a, b)| **a >= 0.0 && **a <= t_fit && **b > 0.0)
        .map(|(a, b)| (*a, b.ln()))
        .collect();
    if pts.len() < 4 {
        return Err(too_little(
            &format!("Haff fit over t in [0, {t_fit}]"),
            4,
            "points",
            pts.len(),
        ));
    }
    let cost = |ltau: f64| {
        let tau = ltau.exp();
        let g: Vec<f64> = pts
            .iter()
            .map(|(a, lt)| lt + 2.0 * (1.0 + a / tau).ln())
            .collect();
        let lt0 = g.iter().sum::<f64>() / g.len() as f64;
        (g.iter().map(|v| (v - lt0).powi(2)).sum::<f64>(), lt0)
    };
    let (mut a, mut b) = ((1e-4f64).ln(), (1e6f64).ln());
    let r = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..200 {
        let c = b - r * (b - a);
        let d = a + r * (b - a);
        if cost(c).0 < cost(d).0 { b = d } else { a = c }
    }
    let ltau = 0.5 * (a + b);
    let (ss, lt0) = cost(ltau);
    let (tau, t0) = (ltau.exp(), lt0.exp());
    let t_leave = t
        .iter()
        .zip(temp)
        .filter(|(a, _)| **a > 0.0)
        .find(|(a, b)| (**b / (t0 / (1.0 + **a / tau).powi(2)) - 1.0).abs() > tol)
        .map(|(a, _)| *a);
    Ok(Haff {
        t0,
        tau,
        rms_log_residual: (ss / pts.len() as f64).sqrt(),
        t_leave,
        n: pts.len(),
    })
}

#[cfg(test)]
mod tests;
