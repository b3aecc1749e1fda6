//! Growth with a finite initial length, L(t) = L0 + A t^α, as in
//! phase-ordering studies, and the Porod fit window from the data.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::{ScaleError, Series, line_fit, too_little};

/// A fit of L = L0 + A t^α.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetFit {
    pub l0: f64,
    pub amplitude: f64,
    pub alpha: f64,
    /// Root-mean-square residual in L, relative to the mean L.
    pub rms_rel: f64,
    pub n: usize,
}

/// Least squares of L = L0 + A t^α over the points (t > 0, L finite):
/// profiled over L0 on a grid of 400 values in [0, 0.995 min L] (for each,
/// ln(L − L0) on ln t by least squares), the best refined by bisection of
/// the grid step. Needs 4 points.
pub fn offset_power_fit(t: &[f64], l: &[f64]) -> Result<OffsetFit, ScaleError> {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(l)
        .filter(|(a, b)| **a > 0.0 && b.is_finite() && **b > 0.0)
        .map(|(a, b)| (*a, *b))
        .collect();
    if pts.len() < 4 {
        return Err(too_little("fit of L0 + A t^alpha", 4, "points", pts.len()));
    }
    let lmin = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let lt: Vec<f64> = pts.iter().map(|p| p.0.ln()).collect();
    let cost = |l0: f64| -> Option<(f64, f64, f64)> {
        let ly: Vec<f64> = pts.iter().map(|p| (p.1 - l0).ln()).collect();
        let f = line_fit(&lt, &ly).ok()?;
        let a = f.intercept.exp();
        let ss: f64 = pts
            .iter()
            .map(|p| (p.1 - l0 - a * p.0.powf(f.slope)).powi(2))
            .sum();
        Some((ss, a, f.slope))
    };
    let hi = 0.995 * lmin;
    let steps = 400;
    let mut best = (f64::INFINITY, 0.0);
    for k in 0..=steps {
        let l0 = hi * k as f64 / steps as f64;
        if let Some((ss, _, _)) = cost(l0)
            && ss < best.0
        {
            best = (ss, l0);
        }
    }
    // Refine around the best grid point (golden-section-like shrinking).
    let (mut lo_b, mut hi_b) = (
        (best.1 - hi / steps as f64).max(0.0),
        (best.1 + hi / steps as f64).min(hi),
    );
    for _ in 0..60 {
        let (m1, m2) = (lo_b + (hi_b - lo_b) / 3.0, hi_b - (hi_b - lo_b) / 3.0);
        let (c1, c2) = (
            cost(m1).map_or(f64::INFINITY, |c| c.0),
            cost(m2).map_or(f64::INFINITY, |c| c.0),
        );
        if c1 < c2 { hi_b = m2 } else { lo_b = m1 }
    }
    let l0 = 0.5 * (lo_b + hi_b);
    let (ss, amplitude, alpha) = cost(l0).ok_or(ScaleError::OffsetFitFailed)?;
    let mean = pts.iter().map(|p| p.1).sum::<f64>() / pts.len() as f64;
    Ok(OffsetFit {
        l0,
        amplitude,
        alpha,
        rms_rel: (ss / pts.len() as f64).sqrt() / mean,
        n: pts.len(),
    })
}

/// [`offset_power_fit`] of the ensemble mean L over the window's times,
/// with bootstrap standard deviations over runs of (L0, α).
pub fn offset_growth(
    runs: &[Series],
    window: (f64, f64),
    n_boot: usize,
    seed: u64,
) -> Result<(OffsetFit, f64, f64), ScaleError> {
    if runs.len() < 2 {
        return Err(too_little(
            "offset growth fit with errors",
            2,
            "runs",
            runs.len(),
        ));
    }
    let t = &runs[0].t;
    if runs.iter().any(|r| r.t != *t || r.y.len() != t.len()) {
        return Err(ScaleError::TimesDiffer {
            what: "offset growth fit",
        });
    }
    let idx: Vec<usize> = (0..t.len())
        .filter(|&k| t[k] >= window.0 && t[k] <= window.1 && t[k] > 0.0)
        .collect();
    let tw: Vec<f64> = idx.iter().map(|&k| t[k]).collect();
    let mean = |pick: &[&Series]| -> Vec<f64> {
        idx.iter()
            .map(|&k| pick.iter().map(|r| r.y[k]).sum::<f64>() / pick.len() as f64)
            .collect()
    };
    let all: Vec<&Series> = runs.iter().collect();
    let fit = offset_power_fit(&tw, &mean(&all))?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let (mut l0s, mut als) = (Vec::new(), Vec::new());
    for _ in 0..n_boot {
        let pick: Vec<&Series> = (0..runs.len())
            .map(|_| &runs[rng.random_range(0..runs.len())])
            .collect();
        if let Ok(f) = offset_power_fit(&tw, &mean(&pick)) {
            l0s.push(f.l0);
            als.push(f.alpha);
        }
    }
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt()
    };
    Ok((fit, sd(&l0s), sd(&als)))
}

/// The Porod window of one ensemble-mean S(k): the shells with k ≤ k_cut
/// (2π over two cells) whose S stands at least a decade above the large-k
/// floor, taken as the mean S of the shells above 0.8 k_max (a field
/// without structure on the grid has a flat S there). Returns the indices
/// of the kept shells and the floor.
pub fn porod_window(k: &[f64], s: &[f64], k_cut: f64) -> (Vec<usize>, f64) {
    let kmax = k.iter().copied().fold(0.0, f64::max);
    let tail: Vec<f64> = (0..k.len())
        .filter(|&i| k[i] > 0.8 * kmax && s[i].is_finite())
        .map(|i| s[i])
        .collect();
    let floor = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    let keep = (0..k.len())
        .filter(|&i| k[i] > 0.0 && k[i] <= k_cut && s[i] >= 10.0 * floor && s[i].is_finite())
        .collect();
    (keep, floor)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_fit_recovers_known_parameters() {
        let t: Vec<f64> = (0..20).map(|k| 10.0 * 1.2f64.powi(k)).collect();
        let l: Vec<f64> = t.iter().map(|&x| 0.9 + 0.4 * x.powf(1.0 / 3.0)).collect();
        let f = offset_power_fit(&t, &l).unwrap();
        assert!((f.l0 - 0.9).abs() < 1e-3, "{f:?}");
        assert!((f.alpha - 1.0 / 3.0).abs() < 1e-3, "{f:?}");
        assert!((f.amplitude - 0.4).abs() < 2e-3, "{f:?}");
        assert!(f.rms_rel < 1e-5);
        // A pure power law has L0 = 0 within the grid step.
        let p: Vec<f64> = t.iter().map(|&x| 0.5 * x.powf(0.45)).collect();
        let g = offset_power_fit(&t, &p).unwrap();
        assert!(g.l0 < 0.01 && (g.alpha - 0.45).abs() < 2e-3, "{g:?}");
    }

    #[test]
    fn offset_growth_errors_shrink_with_less_noise() {
        let t: Vec<f64> = (0..12).map(|k| 10.0 * 1.3f64.powi(k)).collect();
        let runs = |noise: f64| -> Vec<Series> {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
            (0..6)
                .map(|_| Series {
                    t: t.clone(),
                    y: t.iter()
                        .map(|&x| {
                            (0.9 + 0.4 * x.powf(1.0 / 3.0))
                                * (1.0 + noise * rng.random_range(-1.0..1.0))
                        })
                        .collect(),
                })
                .collect()
        };
        let (_, _, e_big) = offset_growth(&runs(0.05), (0.0, 1e9), 200, 1).unwrap();
        let (f, _, e_small) = offset_growth(&runs(0.005), (0.0, 1e9), 200, 1).unwrap();
        assert!(e_small < 0.5 * e_big, "{e_small} vs {e_big}");
        assert!((f.alpha - 1.0 / 3.0).abs() < 0.05, "{f:?}");
    }

    #[test]
    fn porod_window_keeps_a_decade_above_the_floor() {
        // S = k^-4 above a floor of 1e-3 at large k.
        let k: Vec<f64> = (1..=40).map(|i| 0.1 * i as f64).collect();
        let s: Vec<f64> = k.iter().map(|&x| x.powi(-4) + 1e-3).collect();
        let (keep, floor) = porod_window(&k, &s, 3.0);
        assert!(floor > 1e-3 && floor < 1.5e-2, "floor {floor}");
        for &i in &keep {
            assert!(s[i] >= 10.0 * floor && k[i] <= 3.0);
        }
        // Every shell below k_cut that stands a decade above is kept.
        let want = (0..k.len())
            .filter(|&i| k[i] <= 3.0 && s[i] >= 10.0 * floor)
            .count();
        assert_eq!(keep.len(), want);
        // A flat S has nothing resolved.
        let (none, _) = porod_window(&k, &vec![2.0; k.len()], 3.0);
        assert!(none.is_empty());
    }
}
