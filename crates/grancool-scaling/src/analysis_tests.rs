//! `analyse` on synthetic ensembles whose growth exponent, cooling time and
//! Porod slope are known in closed form.

use super::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The paper's cell side: lengths in cells are pinned by it.
const CELL: f64 = 1.4375;
const BOX: f64 = 200.0;
const TAU: f64 = 2.0;

/// Snapshot times, five a decade from t = 1 to about 2500.
fn times() -> Vec<f64> {
    (0..=17).map(|k| 10f64.powf(k as f64 / 5.0)).collect()
}

/// `n` runs with L(t) = l0 + a t^alpha, times a run factor and a 2 %
/// scatter per time in ln L; C(r) = 2^-(r/L)^2 (C = 1/2 at r = L) and
/// S(k) = L^3 / (1 + (k L)^6) over a flat floor (the Porod tail k^-6).
fn ensemble(n: usize, a: f64, alpha: f64, l0: f64) -> (Vec<Run>, Vec<Cooling>) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let t = times();
    let mut runs = Vec::new();
    let mut cooling = Vec::new();
    for j in 0..n {
        let f = 1.0 + 0.05 * (j as f64 - (n as f64 - 1.0) / 2.0);
        let l: Vec<f64> = t
            .iter()
            .map(|&t| (l0 + a * t.powf(alpha)) * f * (0.02 * (rng.random::<f64>() - 0.5)).exp())
            .collect();
        let mut est = BTreeMap::new();
        for name in columns(|f| f.late) {
            est.insert(name.to_string(), l.clone());
        }
        let (mut corr, mut strc) = (Vec::new(), Vec::new());
        for (k, &tk) in t.iter().enumerate() {
            for i in 1..=60 {
                let r = CELL * i as f64;
                corr.push((tk, r, 2f64.powf(-(r / l[k]).powi(2))));
            }
            for i in 1..=90 {
                let q = 2.0 * std::f64::consts::PI * i as f64 / BOX;
                strc.push((tk, q, l[k].powi(3) / (1.0 + (q * l[k]).powi(6)) + 1e-6));
            }
        }
        runs.push(Run {
            name: format!("run {j}"),
            mu: 0.1,
            box_l: BOX,
            cell: CELL,
            t: t.clone(),
            l_v: l,
            est,
            corr,
            strc,
        });
        let tc: Vec<f64> = (0..=1000).map(|k| 0.01 * k as f64).collect();
        cooling.push(Cooling {
            mu: 0.1,
            temperature: tc.iter().map(|&t| (1.0 + t / TAU).powi(-2)).collect(),
            t: tc,
        });
    }
    (runs, cooling)
}

fn params() -> AnalysisParams {
    AnalysisParams {
        t_min: 1.0,
        n_boot: 200,
        n_boot_offset: 50,
        ..AnalysisParams::default()
    }
}

fn get<'a>(rows: &'a [Row], q: &str) -> &'a Row {
    rows.iter()
        .find(|r| r.quantity.name() == q)
        .unwrap_or_else(|| panic!("no row {q}"))
}

#[test]
fn analyse_recovers_alpha_the_cooling_time_and_the_porod_slope() {
    let (runs, cooling) = ensemble(6, 3.0, 1.0 / 3.0, 0.0);
    let rows = analyse(&runs, &cooling, &params()).unwrap();
    for q in ["alpha", "alpha_late_l_v", "alpha_late_l_v_norm"] {
        let r = get(&rows, q);
        assert_eq!(r.n_runs, 6);
        assert!(r.error > 0.0 && r.error < 0.01, "{q}: {r:?}");
        assert!(
            (r.value - 1.0 / 3.0).abs() < 4.0 * r.error,
            "{q}: {} ± {}",
            r.value,
            r.error
        );
    }
    // The late window: mean L from 3 cells to L / 5.5, in the data's times.
    let late = get(&rows, "alpha_late_l_v");
    let t = times();
    let mean = |k: usize| runs.iter().map(|r| r.l_v[k]).sum::<f64>() / 6.0;
    let first = (0..t.len()).find(|&k| mean(k) >= 3.0 * CELL).unwrap();
    let last = (first..t.len())
        .take_while(|&k| mean(k) <= BOX / 5.5)
        .last()
        .unwrap();
    assert!(
        first > 0 && last + 1 < t.len(),
        "the window must cut both ends"
    );
    assert_eq!(late.window, (t[first], t[last]));
    let haff = get(&rows, "haff_tau");
    assert!((haff.value - TAU).abs() < 0.01 * TAU, "{haff:?}");
    let porod = get(&rows, "porod_exponent");
    assert!((porod.value + 6.0).abs() < 0.1, "{porod:?}");
    let v = get(&rows, "verdict_l_v");
    assert_eq!(v.method, Finding::Consistent.label(), "{v:?}");
    assert!(v.value.abs() < 2.0);
    let inf = get(&rows, "alpha_inf_l_v");
    assert!(
        (inf.value - 1.0 / 3.0).abs() < 4.0 * inf.error + 0.01,
        "{inf:?}"
    );
}

#[test]
fn a_faster_growth_is_found_inconsistent_with_one_third() {
    let (runs, cooling) = ensemble(6, 1.0, 0.5, 0.0);
    let rows = analyse(&runs, &cooling, &params()).unwrap();
    let late = get(&rows, "alpha_late_l_v");
    assert!((late.value - 0.5).abs() < 4.0 * late.error, "{late:?}");
    let v = get(&rows, "verdict_l_v");
    assert_eq!(v.method, Finding::Inconsistent.label(), "{v:?}");
    assert!(v.value > 3.0, "{v:?}");
    assert!(v.note.contains("inconsistent with 1/3 by"), "{}", v.note);
}

#[test]
fn lengths_below_three_cells_or_too_few_runs_are_not_measurable() {
    // L stays below 3 cells (4.31) at every time.
    let (runs, cooling) = ensemble(4, 0.3, 1.0 / 3.0, 0.0);
    let rows = analyse(&runs, &cooling, &params()).unwrap();
    let v = get(&rows, "verdict_l_v");
    assert_eq!(v.method, Finding::NotMeasurable.label(), "{v:?}");
    assert!(v.note.contains("3 cells (4.31)"), "{}", v.note);
    assert!(v.value.is_nan());
    for n in [1, 3] {
        let (few, cooling) = ensemble(n, 3.0, 1.0 / 3.0, 0.0);
        let rows = analyse(&few, &cooling, &params()).unwrap();
        let v = get(&rows, "verdict_l_v");
        assert_eq!(v.method, Finding::NotMeasurable.label());
        assert!(v.note.contains("needs at least 4"), "{}", v.note);
    }
}

#[test]
fn the_extrapolation_to_infinite_length_removes_an_offset() {
    // L = L0 + A t^(1/3): the local exponent is (1/3)(1 - L0 / L), a line
    // in 1 / L through 1/3 at 1 / L = 0.
    let (runs, cooling) = ensemble(6, 2.0, 1.0 / 3.0, 3.0);
    let rows = analyse(&runs, &cooling, &params()).unwrap();
    let late = get(&rows, "alpha_late_l_v");
    let inf = get(&rows, "alpha_inf_l_v");
    assert!(
        late.value < 0.3,
        "the offset biases the plain fit: {late:?}"
    );
    assert!((inf.value - 1.0 / 3.0).abs() < 0.03, "{inf:?}");
    assert!(inf.error > 0.0 && inf.error < 0.05, "{inf:?}");
}

#[test]
fn estimators_on_both_sides_of_one_third_leave_it_open() {
    // L_v grows as t^0.5 and L_v,norm as t^(1/3): no one exponent to test.
    let (mut runs, cooling) = ensemble(6, 1.0, 0.5, 0.0);
    for r in &mut runs {
        let norm: Vec<f64> = r.l_v.iter().map(|l| 2.0 * l.powf(2.0 / 3.0)).collect();
        r.est.insert("l_v_norm".into(), norm);
    }
    let rows = analyse(&runs, &cooling, &params()).unwrap();
    let v = get(&rows, "verdict_l_v");
    assert_eq!(v.method, Finding::NotMeasurable.label(), "{v:?}");
    assert!(v.note.contains("no common scaling regime"), "{}", v.note);
    // Both below 1/3 (0.25 and 0.2): inconsistent, and each names the other.
    let (mut runs, cooling) = ensemble(6, 2.0, 0.25, 0.0);
    for r in &mut runs {
        let norm: Vec<f64> = r.l_v.iter().map(|l| 2.0 * l.powf(0.8)).collect();
        r.est.insert("l_v_norm".into(), norm);
    }
    let rows = analyse(&runs, &cooling, &params()).unwrap();
    for (q, other) in [
        ("verdict_l_v", "l_v_norm gives"),
        ("verdict_l_v_norm", "l_v gives"),
    ] {
        let v = get(&rows, q);
        assert_eq!(v.method, Finding::Inconsistent.label(), "{v:?}");
        assert!(v.value < -2.0, "{v:?}");
        assert!(
            v.note.contains(other) && v.note.contains("also below 1/3"),
            "{}",
            v.note
        );
    }
}

#[test]
fn the_summary_shows_the_headline_rows_and_labels_exponents_only() {
    let row = |quantity, value: f64| Row {
        quantity,
        mu: 0.1,
        value,
        error: 0.01,
        window: (1.0, 2.0),
        method: "m".into(),
        note: "why".into(),
        n_runs: 2,
    };
    let rows = [
        row(Quantity::Alpha, 0.3),
        row(Quantity::LocalAlpha, 0.4),
        row(Quantity::AlphaOf("l_vm"), f64::NAN),
        row(Quantity::AlphaLate("l_v"), f64::NAN),
        row(Quantity::AlphaInfSlope("l_v"), 2.0),
        row(Quantity::PorodExponent, -5.0),
    ];
    let s = summary(&rows);
    let line = |q: &str| s.lines().find(|l| l.split_whitespace().nth(2) == Some(q));
    assert!(line("alpha").unwrap().contains("(paper: 1/3)"), "{s}");
    assert!(line("local_alpha").is_none(), "{s}");
    assert!(
        line("alpha_l_vm").is_none(),
        "an extra estimator without a value: {s}"
    );
    assert!(line("alpha_late_l_v").unwrap().contains("why"), "{s}");
    assert!(
        !line("alpha_inf_slope_l_v").unwrap().contains("paper"),
        "{s}"
    );
    assert!(line("porod_exponent").unwrap().contains("-6"), "{s}");
}

#[test]
fn each_mu_spreads_its_own_estimators_only() {
    // Two μ with exponents far apart, every estimator alike within a μ:
    // each μ's spread is zero (up to the scatter). Before, the second μ's
    // spread took in the first μ's L_v exponent too.
    let (mut runs, mut cooling) = ensemble(4, 0.5, 0.25, 0.0);
    let (runs2, cooling2) = ensemble(4, 0.5, 0.45, 0.0);
    for mut r in runs2 {
        r.mu = 0.2;
        runs.push(r);
    }
    for mut c in cooling2 {
        c.mu = 0.2;
        cooling.push(c);
    }
    let rows = analyse(&runs, &cooling, &params()).unwrap();
    for mu in [0.1, 0.2] {
        let s = rows
            .iter()
            .find(|r| r.quantity == Quantity::AlphaSpread && r.mu == mu)
            .unwrap_or_else(|| panic!("no spread for mu {mu}"));
        assert!(s.value < 0.02, "mu {mu}: spread {} ({})", s.value, s.note);
    }
}
