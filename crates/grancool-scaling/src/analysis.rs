//! The ensemble analysis of physics §6: from every run's lengths and
//! shell-averaged curves (and the cooling curves), per μ, the growth
//! exponents of every estimator, the collapse, the Porod tail, Haff's law
//! and the local exponents, as rows of the scaling table.
//!
//! Pure: runs in, rows out. The pipeline reads the files and hands over
//! (mu, seed) from its plan; every constant that changes a row is in
//! [`AnalysisParams`], which enters the scale stage's cache key.

use std::collections::BTreeMap;

use crate::quantity::Quantity;
use crate::{
    Curve, ScaleError, Series, best_collapse_exponent, collapse_quality, extrapolated_exponent,
    growth, haff_fit, local_exponent, offset_growth, porod_window, power_fit,
};

/// The estimators of each fit, from the registry
/// ([`grancool_core::estimator`]), in the lengths table's order.
pub use grancool_core::estimator::columns;

/// A length below this many grid cells is not resolved by the grid.
const MIN_CELLS: f64 = 3.0;

/// The box limits the growth beyond L = box_l / BOX_LIMIT (about L / 5.5 in
/// reference runs of this model).
const BOX_LIMIT: f64 = 5.5;

/// One result row.
#[derive(Debug, Clone)]
pub struct Row {
    pub quantity: Quantity,
    pub mu: f64,
    pub value: f64,
    pub error: f64,
    pub window: (f64, f64),
    pub method: String,
    pub note: String,
    pub n_runs: usize,
}

/// One run of the ensemble, as the analysis needs it.
#[derive(Debug, Clone)]
pub struct Run {
    /// Where it came from (named in errors).
    pub name: String,
    /// The cooling stage's friction coefficient (from the plan).
    pub mu: f64,
    /// Box side L.
    pub box_l: f64,
    /// The grid's cell side (box_l / m), the unit of resolution.
    pub cell: f64,
    /// Snapshot times, increasing.
    pub t: Vec<f64>,
    /// The paper's L_v (C = 1/2) at each time.
    pub l_v: Vec<f64>,
    /// Every estimator fitted over the window or with an offset (the
    /// registry's `window` and `offset`; columns of the lengths table) in
    /// the order of `t`.
    pub est: BTreeMap<String, Vec<f64>>,
    /// (t, r, c) of the velocity field.
    pub corr: Vec<(f64, f64, f64)>,
    /// (t, k, s) of the velocity field.
    pub strc: Vec<(f64, f64, f64)>,
}

/// One run's cooling curve, for Haff's law.
#[derive(Debug, Clone)]
pub struct Cooling {
    pub mu: f64,
    pub t: Vec<f64>,
    pub temperature: Vec<f64>,
}

/// Every choice that changes a row of the analysis: the one definition of
/// the scale stage's parameters. The pipeline file's `analysis` section
/// (serde, defaults from [`Default`]), the `grancool scale` flags (clap)
/// and the scale stage's cache key (its serialised fields) all come from
/// it, so a new field is in all three at once.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisParams {
    /// Growth-fit window start.
    #[arg(long, default_value_t = AnalysisParams::default().t_min)]
    pub t_min: f64,
    /// Growth-fit window end [default: the last time].
    #[arg(long)]
    pub t_max: Option<f64>,
    /// Porod window start, in k L_v.
    #[arg(long, default_value_t = AnalysisParams::default().porod_min)]
    pub porod_min: f64,
    /// Porod window end, in k L_v.
    #[arg(long, default_value_t = AnalysisParams::default().porod_max)]
    pub porod_max: f64,
    /// End of the Haff-law fit window.
    #[arg(long, default_value_t = AnalysisParams::default().haff_t_max)]
    pub haff_t_max: f64,
    /// Fraction of T0 by which T must leave Haff's law to mark its end.
    #[arg(long, default_value_t = AnalysisParams::default().haff_leave)]
    pub haff_leave: f64,
    /// Bootstrap resamplings of the growth fits.
    #[arg(long, default_value_t = AnalysisParams::default().n_boot)]
    pub n_boot: usize,
    /// At most this many for the L0 + A t^alpha fits (each is a nonlinear fit).
    #[arg(long, default_value_t = AnalysisParams::default().n_boot_offset)]
    pub n_boot_offset: usize,
    /// Seed of every bootstrap.
    #[arg(long, default_value_t = AnalysisParams::default().boot_seed)]
    pub boot_seed: u64,
    /// C(r / L_v) enters the collapse quality up to this r / L_v.
    #[arg(long, default_value_t = AnalysisParams::default().collapse_r_max)]
    pub collapse_r_max: f64,
    /// C(r) enters the collapse-exponent search up to this r.
    #[arg(long, default_value_t = AnalysisParams::default().collapse_exponent_r_max)]
    pub collapse_exponent_r_max: f64,
    /// Exponents tried by the collapse-exponent search over [0, 1].
    #[arg(long, default_value_t = AnalysisParams::default().collapse_exponent_points)]
    pub collapse_exponent_points: usize,
    /// The box limits the growth beyond L = box_l / box_limit.
    #[arg(long, default_value_t = AnalysisParams::default().box_limit)]
    pub box_limit: f64,
    /// The late window starts where the ensemble-mean length reaches this
    /// many cells.
    #[arg(long, default_value_t = AnalysisParams::default().min_cells)]
    pub min_cells: f64,
}

impl Default for AnalysisParams {
    fn default() -> Self {
        Self {
            t_min: 1.0,
            t_max: None,
            porod_min: 2.5,
            porod_max: 10.0,
            haff_t_max: 5.0,
            haff_leave: 0.1,
            n_boot: 1000,
            n_boot_offset: 400,
            boot_seed: 7,
            collapse_r_max: 3.0,
            collapse_exponent_r_max: 12.0,
            collapse_exponent_points: 201,
            box_limit: BOX_LIMIT,
            min_cells: MIN_CELLS,
        }
    }
}

/// Fewer bootstrap resamplings give no error bar worth the name.
pub const MIN_BOOT: usize = 50;
/// More resamplings cost minutes per growth fit and change the error in
/// its third digit.
pub const MAX_BOOT: usize = 100_000;

/// Fewer exponents cannot place a minimum between two neighbours.
pub const MIN_COLLAPSE_POINTS: usize = 3;
/// More cost a collapse quality each and resolve nothing the fit does not.
pub const MAX_COLLAPSE_POINTS: usize = 100_001;

/// A parameter of the analysis out of its range: the field and why.
#[derive(Debug, Clone, PartialEq)]
pub struct BadParam {
    pub field: &'static str,
    pub problem: String,
}

impl AnalysisParams {
    /// Every range the analysis needs, checked before it runs (the pipeline
    /// file and `grancool scale` alike).
    pub fn validate(&self) -> Result<(), BadParam> {
        let bad = |field, problem: String| Err(BadParam { field, problem });
        if !(self.t_min.is_finite() && self.t_min >= 0.0) {
            return bad(
                "t_min",
                format!("{} must be a finite time >= 0", self.t_min),
            );
        }
        if let Some(t_max) = self.t_max
            && !(t_max.is_finite() && t_max > self.t_min)
        {
            return bad(
                "t_max",
                format!("{t_max} must be a finite time above t_min = {}", self.t_min),
            );
        }
        for (field, v) in [
            ("porod_min", self.porod_min),
            ("porod_max", self.porod_max),
            ("haff_t_max", self.haff_t_max),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be finite and > 0"));
            }
        }
        if self.porod_min >= self.porod_max {
            return bad(
                "porod_max",
                format!(
                    "{} must be above porod_min = {} (the Porod window in k L_v)",
                    self.porod_max, self.porod_min
                ),
            );
        }
        for (field, v, what) in [
            ("collapse_r_max", self.collapse_r_max, "an r / L_v"),
            (
                "collapse_exponent_r_max",
                self.collapse_exponent_r_max,
                "an r in R1",
            ),
            ("box_limit", self.box_limit, "a divisor of the box side"),
            ("min_cells", self.min_cells, "a number of cells"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be finite and > 0 ({what})"));
            }
        }
        if self.box_limit < 1.0 {
            return bad(
                "box_limit",
                format!(
                    "{} would put the box's limit above the box side; at least 1 ({BOX_LIMIT} \
                     is the default)",
                    self.box_limit
                ),
            );
        }
        if !(self.haff_leave.is_finite() && self.haff_leave > 0.0 && self.haff_leave < 1.0) {
            return bad(
                "haff_leave",
                format!(
                    "{} must be a fraction of T0 between 0 and 1 (0.1 is the default)",
                    self.haff_leave
                ),
            );
        }
        if !(MIN_COLLAPSE_POINTS..=MAX_COLLAPSE_POINTS).contains(&self.collapse_exponent_points) {
            return bad(
                "collapse_exponent_points",
                format!(
                    "{} exponents: use {MIN_COLLAPSE_POINTS} to {MAX_COLLAPSE_POINTS} (201 is \
                     the default)",
                    self.collapse_exponent_points
                ),
            );
        }
        if !(MIN_BOOT..=MAX_BOOT).contains(&self.n_boot_offset) {
            return bad(
                "n_boot_offset",
                format!(
                    "{} resamplings: use {MIN_BOOT} to {MAX_BOOT} (400 is the default)",
                    self.n_boot_offset
                ),
            );
        }
        if !(MIN_BOOT..=MAX_BOOT).contains(&self.n_boot) {
            return bad(
                "n_boot",
                format!(
                    "{} resamplings: use {MIN_BOOT} to {MAX_BOOT} (1000 is the default)",
                    self.n_boot
                ),
            );
        }
        Ok(())
    }
}
/// The local exponent of the ensemble curve `mean` at each midpoint, with
/// the standard error over runs of each run's own local exponent (NaN where
/// some run has none there).
fn local_with_errors(t: &[f64], mean: &[f64], runs: &[Vec<f64>]) -> Vec<(f64, f64, f64)> {
    let own_all: Vec<Vec<(f64, f64)>> = runs.iter().map(|y| local_exponent(t, y)).collect();
    local_exponent(t, mean)
        .into_iter()
        .map(|(tm, v)| {
            let own: Vec<f64> = own_all
                .iter()
                .filter_map(|p| p.iter().find(|q| q.0 == tm).map(|q| q.1))
                .collect();
            let err = if own.len() == runs.len() {
                mean_err(&own).1
            } else {
                f64::NAN
            };
            (tm, v, err)
        })
        .collect()
}

fn mean_err(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, f64::NAN);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

/// Ensemble-mean curve at time t: x values shared by the runs (they are,
/// for equal grids), mean y and its standard error.
fn mean_curve(runs: &[&Run], t: f64, pick: fn(&Run) -> &Vec<(f64, f64, f64)>) -> Option<Curve> {
    let per: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| {
            pick(r)
                .iter()
                .filter(|p| p.0 == t)
                .map(|p| (p.1, p.2))
                .collect()
        })
        .collect();
    let n = per.first()?.len();
    if n == 0 || per.iter().any(|p| p.len() != n) {
        return None;
    }
    let mut c = Curve {
        x: vec![],
        y: vec![],
        dy: vec![],
    };
    for k in 0..n {
        let ys: Vec<f64> = per.iter().map(|p| p[k].1).collect();
        let (m, e) = mean_err(&ys);
        c.x.push(per[0][k].0);
        c.y.push(m);
        c.dy.push(e);
    }
    Some(c)
}

/// The row of a collapse quality: its value, or why it was not computed
/// (NaN quality: the errors needed 2 runs).
fn collapse_row(
    r: RowOf,
    quantity: Quantity,
    method: &str,
    q: Result<(f64, usize), ScaleError>,
    window: (f64, f64),
    note_err: &str,
) -> Row {
    match q {
        Ok((q, n)) if q.is_finite() => {
            r.row(quantity, q, f64::NAN, window, method, format!("{n} points"))
        }
        Ok(_) => r.row(
            quantity,
            f64::NAN,
            f64::NAN,
            window,
            "not computed",
            note_err.to_string(),
        ),
        Err(e) => r.row(
            quantity,
            f64::NAN,
            f64::NAN,
            window,
            "not computed",
            e.to_string(),
        ),
    }
}
/// The rows of one μ's ensemble: its μ and run count in every row.
#[derive(Debug, Clone, Copy)]
struct RowOf {
    mu: f64,
    nr: usize,
}

impl RowOf {
    fn row(self, q: Quantity, v: f64, e: f64, w: (f64, f64), m: &str, note: String) -> Row {
        Row {
            quantity: q,
            mu: self.mu,
            value: v,
            error: e,
            window: w,
            method: m.into(),
            note,
            n_runs: self.nr,
        }
    }

    /// A row that could not be computed, with the reason.
    fn skip(self, q: Quantity, w: (f64, f64), why: String) -> Row {
        self.row(q, f64::NAN, f64::NAN, w, "not computed", why)
    }
}

/// The rows of the scaling table for an ensemble: `runs` (any number of
/// μ, grouped here) and their cooling curves.
pub fn analyse(
    runs: &[Run],
    cooling: &[Cooling],
    a: &AnalysisParams,
) -> Result<Vec<Row>, ScaleError> {
    if runs.is_empty() {
        return Err(ScaleError::NoRuns);
    }
    let mut mus: Vec<f64> = runs.iter().map(|r| r.mu).collect();
    mus.sort_by(f64::total_cmp);
    mus.dedup();
    let mut rows = Vec::new();
    for &mu in &mus {
        let mu = &mu;
        let runs: Vec<&Run> = runs.iter().filter(|r| r.mu == *mu).collect();
        let th: Vec<&Cooling> = cooling.iter().filter(|c| c.mu == *mu).collect();
        let nr = runs.len();
        let r = RowOf { mu: *mu, nr };
        let t_all = runs[0].t.clone();
        // Everything below indexes every run by the first run's times.
        if let Some(k) = runs.iter().position(|r| r.t != t_all) {
            return Err(ScaleError::Schedules {
                mu: *mu,
                first: runs[0].name.clone(),
                n_first: t_all.len(),
                other: runs[k].name.clone(),
                n_other: runs[k].t.len(),
            });
        }
        let t_max = a
            .t_max
            .unwrap_or_else(|| t_all.iter().copied().fold(f64::NAN, f64::max));
        let window = (a.t_min, t_max);
        let series_of = |name: &str| series_of(&runs, name);
        let series = series_of("l_v");
        match growth(&series, window, a.n_boot, a.boot_seed) {
            Ok(g) => rows.push(r.row(
                Quantity::Alpha,
                g.alpha,
                g.alpha_err,
                window,
                "least squares of mean ln L_v on ln t; error: bootstrap over runs",
                format!(
                    "{} times; regression error {:.3}",
                    g.n_times, g.alpha_fit_err
                ),
            )),
            Err(e) => rows.push(r.skip(Quantity::Alpha, window, e.to_string())),
        }
        // This μ's own (the rows of the μ before are in `rows` too).
        let alpha_lv = rows
            .iter()
            .find(|q| q.quantity == Quantity::Alpha && q.mu == *mu && q.value.is_finite())
            .map(|q| (q.value, q.error));
        rows.extend(estimator_fits(r, &runs, window, alpha_lv, a));
        let (offset_rows, l0_of) = offset_fits(r, &runs, window, a);
        rows.extend(offset_rows);
        // Ensemble-mean L_v at each time (mean of ln L over runs).
        let mean_l: Vec<f64> = (0..t_all.len())
            .map(|k| (runs.iter().map(|r| r.l_v[k].ln()).sum::<f64>() / nr as f64).exp())
            .collect();
        rows.extend(local_rows(
            r,
            &runs,
            (&t_all, &mean_l),
            l0_of.get("l_v_norm").copied(),
        ));
        // Collapse of C(r / L_v) and S L^-3 (k L_v) over the growth window.
        let times: Vec<usize> = (0..t_all.len())
            .filter(|&k| {
                t_all[k] >= window.0
                    && t_all[k] <= window.1
                    && mean_l[k].is_finite()
                    && t_all[k] > 0.0
            })
            .collect();
        let note_err = if nr < 2 {
            "needs 2 runs for error bars".to_string()
        } else {
            String::new()
        };
        rows.extend(collapse_c(
            r,
            &runs,
            (&times, &t_all, &mean_l),
            a,
            (window, &note_err),
        ));
        rows.extend(porod_rows(
            r,
            &runs,
            (&times, &t_all, &mean_l),
            a,
            (window, &note_err),
        ));
        rows.extend(cooling_rows(r, &th, a));
        let t_leave = rows
            .iter()
            .find(|r| r.quantity == Quantity::HaffTLeave && r.mu == *mu)
            .map(|r| r.value);
        rows.extend(auto_fits(r, &runs, (&t_all, window), t_leave, a));
        let (late_rows, late) = late_fits(r, &runs, (&t_all, window), a);
        rows.extend(late_rows);
        for name in verdicts() {
            let why_not = rows
                .iter()
                .find(|r| r.mu == *mu && r.quantity == Quantity::AlphaLate(name))
                .map(|r| r.note.clone())
                .unwrap_or_default();
            let v = verdict(name, late.get(name), &late, nr, &why_not);
            rows.push(r.row(
                Quantity::Verdict(name),
                v.sigmas,
                f64::NAN,
                late.get(name).map_or((f64::NAN, f64::NAN), |l| l.g.window),
                v.finding.label(),
                v.sentence,
            ));
        }
    }
    Ok(rows)
}

/// The local exponents: of L_v between successive snapshots, of
/// L_v,norm − L0 (`l0_norm`, from its offset fit), and the geometric-mean
/// L_v at every time.
fn local_rows(
    r: RowOf,
    runs: &[&Run],
    (t_all, mean_l): (&[f64], &[f64]),
    l0_norm: Option<f64>,
) -> Vec<Row> {
    let mut rows = Vec::new();
    let nr = runs.len();
    let per_run: Vec<Vec<f64>> = runs.iter().map(|r| r.l_v.clone()).collect();
    for (tm, s, err) in local_with_errors(t_all, mean_l, &per_run) {
        rows.push(r.row(
            Quantity::LocalAlpha,
            s,
            err,
            (tm, tm),
            "d ln L_v / d ln t between successive snapshots; error: over runs",
            String::new(),
        ));
    }
    // The local exponent of L − L0 (L0 from the offset fit of l_v_norm),
    // on the arithmetic mean as that fit, with its error over runs.
    if let Some(l0) = l0_norm {
        let shifted: Vec<Vec<f64>> = runs
            .iter()
            .map(|r| r.est["l_v_norm"].iter().map(|l| l - l0).collect())
            .collect();
        let mean: Vec<f64> = (0..t_all.len())
            .map(|k| shifted.iter().map(|s| s[k]).sum::<f64>() / nr as f64)
            .collect();
        for (tm, v, err) in local_with_errors(t_all, &mean, &shifted) {
            rows.push(r.row(
                Quantity::LocalAlphaOffsetLvNorm,
                v,
                err,
                (tm, tm),
                "d ln(L_v,norm - L0) / d ln t between successive snapshots, L0 from alpha_offset_l_v_norm; error: over runs",
                format!("L0 {l0:.3}"),
            ));
        }
    }
    for (k, &t) in t_all.iter().enumerate() {
        rows.push(r.row(
            Quantity::LvGeomean,
            mean_l[k],
            f64::NAN,
            (t, t),
            "geometric mean over runs of L_v (C = 1/2), the L_v of the collapse; lengths_mean's \
             l_v_mean is the arithmetic mean",
            String::new(),
        ));
    }
    rows
}

/// The growth exponents of the other estimators, and their spread: when
/// they disagree, the regime is not yet scaling. `alpha_lv`: the paper's
/// L_v exponent, with its error, if it was measured.
fn estimator_fits(
    r: RowOf,
    runs: &[&Run],
    window: (f64, f64),
    alpha_lv: Option<(f64, f64)>,
    a: &AnalysisParams,
) -> Vec<Row> {
    let mut rows = Vec::new();
    // The other estimators: when they disagree, the regime is not yet
    // scaling.
    let mut alphas: Vec<(String, f64, f64)> = alpha_lv
        .map(|(v, e)| ("l_v".to_string(), v, e))
        .into_iter()
        .collect();
    for name in columns(|f| f.window) {
        let series = series_of(runs, name);
        let q = Quantity::AlphaOf(name);
        match growth(&series, window, a.n_boot, a.boot_seed) {
            Ok(g) => {
                // The spread is over the velocity field's estimators.
                if !name.starts_with("l_rho") {
                    alphas.push((name.to_string(), g.alpha, g.alpha_err));
                }
                rows.push(r.row(
                    q,
                    g.alpha,
                    g.alpha_err,
                    window,
                    &format!("as alpha, on {name}"),
                    format!("{} times", g.n_times),
                ));
            }
            Err(e) => rows.push(r.skip(q, window, e.to_string())),
        }
    }
    if alphas.len() >= 2 {
        let lo = alphas.iter().min_by(|x, y| x.1.total_cmp(&y.1)).unwrap();
        let hi = alphas.iter().max_by(|x, y| x.1.total_cmp(&y.1)).unwrap();
        let err = alphas
            .iter()
            .map(|x| x.2)
            .filter(|e| e.is_finite())
            .fold(0.0, f64::max);
        let spread = hi.1 - lo.1;
        rows.push(r.row(
            Quantity::AlphaSpread,
            spread,
            f64::NAN,
            window,
            "largest minus smallest growth exponent over the velocity field's length estimators",
            format!(
                "{} ({:.3}) to {} ({:.3}) over {} estimators; {}",
                lo.0,
                lo.1,
                hi.0,
                hi.1,
                alphas.len(),
                if spread > 2.0 * err {
                    "they disagree beyond twice the largest error: no common scaling regime"
                } else {
                    "within twice the largest error"
                }
            ),
        ));
    }
    rows
}

/// L = L0 + A t^α on the ensemble means of the offset fits' estimators,
/// with each fit's L0.
fn offset_fits(
    r: RowOf,
    runs: &[&Run],
    window: (f64, f64),
    a: &AnalysisParams,
) -> (Vec<Row>, BTreeMap<&'static str, f64>) {
    let mut rows = Vec::new();
    let mut l0_of: BTreeMap<&str, f64> = BTreeMap::new();
    for name in columns(|f| f.offset) {
        let series = series_of(runs, name);
        let q = Quantity::AlphaOffset(name);
        match offset_growth(&series, window, a.n_boot.min(a.n_boot_offset), a.boot_seed) {
            Ok((f, l0_err, al_err)) => {
                l0_of.insert(name, f.l0);
                rows.push(r.row(
            q,
                f.alpha,
                al_err,
                window,
                &format!("least squares of {name} = L0 + A t^alpha on the ensemble mean; error: bootstrap over runs"),
                format!(
                    "L0 {:.3} ± {:.3}, A {:.3}, rms residual {:.1} % of L, {} times",
                    f.l0,
                    l0_err,
                    f.amplitude,
                    100.0 * f.rms_rel,
                    f.n
                ),
            ));
            }
            Err(e) => rows.push(r.skip(q, window, e.to_string())),
        }
    }
    (rows, l0_of)
}

/// The collapse of C(r / L_v) over the growth window's times, and the
/// exponent that collapses C(r / t^α) best.
fn collapse_c(
    r: RowOf,
    refs: &[&Run],
    (times, t_all, mean_l): (&[usize], &[f64], &[f64]),
    a: &AnalysisParams,
    (window, note_err): ((f64, f64), &str),
) -> Vec<Row> {
    let mut rows = Vec::new();
    let nr = refs.len();
    let c_curves: Vec<(f64, Curve)> = times
        .iter()
        .filter_map(|&k| mean_curve(refs, t_all[k], |r| &r.corr).map(|c| (k, c)))
        .map(|(k, c)| (mean_l[k], c))
        .collect();
    let scaled_c: Vec<Curve> = c_curves
        .iter()
        .map(|(l, c)| {
            let keep: Vec<usize> = (0..c.x.len())
                .filter(|&i| c.x[i] / l <= a.collapse_r_max)
                .collect();
            Curve {
                x: keep.iter().map(|&i| c.x[i] / l).collect(),
                y: keep.iter().map(|&i| c.y[i]).collect(),
                dy: keep.iter().map(|&i| c.dy[i]).collect(),
            }
        })
        .collect();
    rows.push(collapse_row(
        r,
        Quantity::CollapseC,
        &format!(
            "Houdayer-Hartmann S of C(r/L_v), r/L_v <= {}",
            a.collapse_r_max
        ),
        collapse_quality(&scaled_c),
        window,
        note_err,
    ));
    let raw_c: Vec<Curve> = c_curves
        .iter()
        .map(|(_, c)| {
            let keep: Vec<usize> = (0..c.x.len())
                .filter(|&i| c.x[i] <= a.collapse_exponent_r_max)
                .collect();
            Curve {
                x: keep.iter().map(|&i| c.x[i]).collect(),
                y: keep.iter().map(|&i| c.y[i]).collect(),
                dy: keep.iter().map(|&i| c.dy[i]).collect(),
            }
        })
        .collect();
    let ctimes: Vec<f64> = times.iter().map(|&k| t_all[k]).collect();
    if nr >= 2 && raw_c.len() == ctimes.len() {
        match best_collapse_exponent(&ctimes, &raw_c, 0.0, 1.0, a.collapse_exponent_points) {
            Ok((ab, err, smin)) => rows.push(r.row(
                Quantity::AlphaCollapse,
                ab,
                err,
                window,
                "alpha minimising Houdayer-Hartmann S of C(r / t^alpha); error: S_min + 1 rule",
                format!("S_min {smin:.2}"),
            )),
            Err(e) => rows.push(r.skip(Quantity::AlphaCollapse, window, e.to_string())),
        }
    } else {
        rows.push(r.skip(Quantity::AlphaCollapse, window, note_err.to_string()));
    }
    rows
}

/// Growth over a window from the data: after T leaves Haff's law (the
/// homogeneous stage ends, `t_leave`) and while the ensemble-mean length
/// stays below the box limit.
fn auto_fits(
    r: RowOf,
    runs: &[&Run],
    (t_all, window): (&[f64], (f64, f64)),
    t_leave: Option<f64>,
    a: &AnalysisParams,
) -> Vec<Row> {
    let mut rows = Vec::new();
    let nr = runs.len();
    let box_l = runs[0].box_l;
    for name in columns(|f| f.auto) {
        let q = Quantity::AlphaAuto(name);
        let series = series_of(runs, name);
        let lo = a
            .t_min
            .max(t_leave.filter(|v| v.is_finite()).unwrap_or(a.t_min));
        let cap = box_l / a.box_limit;
        // The last time before the mean first reaches the box limit.
        let mut hi = lo;
        for (k, &t) in t_all.iter().enumerate() {
            let mean = series.iter().map(|s| s.y[k]).sum::<f64>() / nr as f64;
            if t < lo {
                continue;
            }
            if mean.is_nan() || mean >= cap || t > window.1 {
                break;
            }
            hi = t;
        }
        let w = (lo, hi);
        match growth(&series, w, a.n_boot, a.boot_seed) {
            Ok(g) => rows.push(r.row(
                q,
                g.alpha,
                g.alpha_err,
                w,
                &format!("as alpha, on {name}, over a window from the data"),
                format!(
                    "t = {lo:.3}..{hi:.3}: from T leaving Haff's law (t = {}) to the last time \
                     with mean {name} below L / {} = {cap:.2}; {} times",
                    t_leave.map_or("?".into(), |v| format!("{v:.3}")),
                    a.box_limit,
                    g.n_times
                ),
            )),
            Err(e) => rows.push(r.skip(
                q,
                w,
                format!("window t = {lo:.3}..{hi:.3} (from the data): {e}"),
            )),
        }
    }
    rows
}

/// One estimator's L(t) in every run.
fn series_of(runs: &[&Run], name: &str) -> Vec<Series> {
    runs.iter()
        .map(|r| Series {
            t: r.t.clone(),
            y: if name == "l_v" {
                r.l_v.clone()
            } else {
                r.est[name].clone()
            },
        })
        .collect()
}

/// Each estimator's late window and its fits: the exponent there and,
/// for some, its extrapolation to 1 / L = 0.
fn late_fits(
    r: RowOf,
    runs: &[&Run],
    (t_all, window): (&[f64], (f64, f64)),
    a: &AnalysisParams,
) -> (Vec<Row>, BTreeMap<&'static str, Late>) {
    let mut rows = Vec::new();
    let series_of = |name: &str| series_of(runs, name);
    let box_l = runs[0].box_l;
    // The late window of each estimator: from t_min, the times at which
    // its ensemble mean is resolved by the grid (at least min_cells
    // cells) and not yet limited by the box (at most L / box_limit).
    let cell = runs[0].cell;
    let mut late: BTreeMap<&str, Late> = BTreeMap::new();
    for name in columns(|f| f.late) {
        let series = series_of(name);
        let q = Quantity::AlphaLate(name);
        let (lo_l, hi_l) = (a.min_cells * cell, box_l / a.box_limit);
        let w = late_window(t_all, &series, window, lo_l, hi_l);
        let Some((w, l_range)) = w else {
            rows.push(r.skip(
                q,
                (f64::NAN, f64::NAN),
                format!(
                    "mean {name} never lies between {} cells ({lo_l:.2}) and L / {} \
                     ({hi_l:.2}) for t in [{}, {}]",
                    a.min_cells, a.box_limit, window.0, window.1
                ),
            ));
            continue;
        };
        let cells = |l: f64| l / cell;
        match growth(&series, w, a.n_boot, a.boot_seed) {
            Ok(g) => rows.push(r.row(
            q,
                {
                    late.insert(
                        name,
                        Late {
                            g: g.clone(),
                            cells: (cells(l_range.0), cells(l_range.1)),
                            inf: None,
                        },
                    );
                    g.alpha
                },
                g.alpha_err,
                w,
                &format!(
                    "as alpha, on {name}, over the times its mean lies between {} cells and                          L / {}",
                    a.min_cells, a.box_limit
                ),
                format!(
                    "L = {:.2}..{:.2} ({:.1}..{:.1} cells of {cell:.4}); {} times;                          regression error {:.3}",
                    l_range.0,
                    l_range.1,
                    cells(l_range.0),
                    cells(l_range.1),
                    g.n_times,
                    g.alpha_fit_err
                ),
            )),
            Err(e) => rows.push(r.skip(q, w, format!("late window: {e}"))),
        }
        if columns(|f| f.extrapolated).contains(&name) {
            let q = Quantity::AlphaInf(name);
            match extrapolated_exponent(&series, w, a.n_boot, a.boot_seed) {
                Ok(x) => {
                    if let Some(l) = late.get_mut(name) {
                        l.inf = Some((x.alpha_inf, x.alpha_inf_err));
                    }
                    rows.push(r.row(
                        q,
                        x.alpha_inf,
                        x.alpha_inf_err,
                        w,
                        &format!(
                            "d ln {name} / d ln t between successive times of the late \
                             window, fitted linearly against 1 / L and read at 1 / L = 0; \
                             error: bootstrap over runs"
                        ),
                        format!(
                            "slope {:.3} against 1 / L; {} local exponents",
                            x.slope, x.n_points
                        ),
                    ));
                    rows.push(r.row(
                        Quantity::AlphaInfSlope(name),
                        x.slope,
                        f64::NAN,
                        w,
                        "the slope of that line: d(local exponent) / d(1 / L)",
                        String::new(),
                    ));
                }
                Err(e) => rows.push(r.skip(q, w, format!("late window: {e}"))),
            }
        }
    }
    (rows, late)
}

/// The Porod tail's rows: S L⁻³ against k L pooled over the window's times
/// where resolved, its fitted exponent, and the collapse of S.
fn porod_rows(
    r: RowOf,
    refs: &[&Run],
    (times, t_all, mean_l): (&[usize], &[f64], &[f64]),
    a: &AnalysisParams,
    (window, note_err): ((f64, f64), &str),
) -> Vec<Row> {
    let runs = refs;
    let mut rows = Vec::new();
    // Porod tail: pooled (k L, S / L³) over the window's times, only
    // where S stands a decade above its large-k floor and k is below
    // 2π over two cells.
    let (mut px, mut py) = (Vec::new(), Vec::new());
    let mut s_curves = Vec::new();
    let cell = runs[0]
        .corr
        .iter()
        .map(|p| p.1)
        .filter(|&r| r > 0.0)
        .fold(f64::INFINITY, f64::min);
    let k_cut = std::f64::consts::PI / cell;
    let (mut most_shells, mut floor_last) = (0usize, f64::NAN);
    for &k in times {
        if let Some(c) = mean_curve(refs, t_all[k], |r| &r.strc) {
            let l = mean_l[k];
            let keep: Vec<usize> = (0..c.x.len())
                .filter(|&i| c.x[i] > 0.0 && c.y[i] > 0.0)
                .collect();
            let (resolved, floor) = porod_window(&c.x, &c.y, k_cut);
            let in_window: Vec<usize> = resolved
                .into_iter()
                .filter(|&i| (a.porod_min..=a.porod_max).contains(&(c.x[i] * l)))
                .collect();
            most_shells = most_shells.max(in_window.len());
            floor_last = floor;
            for &i in &in_window {
                px.push(c.x[i] * l);
                py.push(c.y[i] / l.powi(3));
            }
            s_curves.push(Curve {
                x: keep.iter().map(|&i| (c.x[i] * l).ln()).collect(),
                y: keep.iter().map(|&i| (c.y[i] / l.powi(3)).ln()).collect(),
                dy: keep.iter().map(|&i| c.dy[i] / c.y[i]).collect(),
            });
        }
    }
    let pw = (a.porod_min, a.porod_max);
    if most_shells < 5 {
        rows.push(r.row(
            Quantity::PorodExponent,
            f64::NAN,
            f64::NAN,
            pw,
            "not resolved",
            format!(
                "at most {most_shells} shells of S per time lie a decade above the large-k \
                 floor ({floor_last:.3} at the last time), below k = pi / a = {k_cut:.3} and in \
                 k L_v {}..{}; 5 needed",
                pw.0, pw.1
            ),
        ));
    } else {
        match power_fit(&px, &py, pw.0, pw.1) {
            Ok(f) => rows.push(r.row(
                Quantity::PorodExponent,
                f.slope,
                f.slope_err,
                pw,
                "log-log fit of S L_v^-3 against k L_v where S is a decade above its large-k \
                 floor and k <= pi / a (window in k L_v); generalized Porod: -6",
                format!("{} points, at most {most_shells} shells a time", f.n),
            )),
            Err(e) => rows.push(r.skip(Quantity::PorodExponent, pw, e.to_string())),
        }
    }
    rows.push(collapse_row(
        r,
        Quantity::CollapseS,
        "Houdayer-Hartmann S of ln(S L^-3) against ln(k L_v)",
        collapse_quality(&s_curves),
        window,
        note_err,
    ));
    rows
}

/// The cooling law's rows: Haff's law fitted to the runs' mean T(t).
fn cooling_rows(r: RowOf, th: &[&Cooling], a: &AnalysisParams) -> Vec<Row> {
    let mut rows = Vec::new();
    // Cooling law.
    if !th.is_empty() {
        let t = &th[0].t;
        if th.iter().all(|c| &c.t == t) {
            let temp: Vec<f64> = (0..t.len())
                .map(|k| th.iter().map(|c| c.temperature[k]).sum::<f64>() / th.len() as f64)
                .collect();
            let hw = (0.0, a.haff_t_max);
            match haff_fit(t, &temp, a.haff_t_max, a.haff_leave) {
                Ok(h) => {
                    rows.push(r.row(
                        Quantity::HaffTau,
                        h.tau,
                        f64::NAN,
                        hw,
                        "least squares of ln T = ln T0 - 2 ln(1 + t/tau)",
                        format!("T0 {:.4}, rms log residual {:.3}", h.t0, h.rms_log_residual),
                    ));
                    rows.push(r.row(
                        Quantity::HaffT0,
                        h.t0,
                        f64::NAN,
                        hw,
                        "same fit",
                        String::new(),
                    ));
                    rows.push(r.row(
                        Quantity::HaffTLeave,
                        h.t_leave.unwrap_or(f64::NAN),
                        f64::NAN,
                        hw,
                        "first t where |T/T_Haff - 1| > 0.1",
                        if h.t_leave.is_none() {
                            "never leaves".into()
                        } else {
                            String::new()
                        },
                    ));
                }
                Err(e) => rows.push(r.skip(Quantity::HaffTau, hw, e.to_string())),
            }
        }
    }
    rows
}

/// The estimators whose late growth exponent gets a verdict on 1/3: the
/// paper's L_v and the amplitude-free L_v,norm (the registry's `verdict`).
pub fn verdicts() -> Vec<&'static str> {
    columns(|f| f.verdict)
}

/// The exponent the paper claims for L_v.
pub const PAPER_ALPHA: f64 = 1.0 / 3.0;

/// A verdict needs this many runs: the paper's protocol asks for at
/// least 4 seeds per μ.
const MIN_VERDICT_RUNS: usize = 4;

/// Agreement within this many errors counts as consistent.
pub const CONSISTENT_WITHIN: f64 = 2.0;

/// One estimator's late fit, as the verdict needs it.
#[derive(Debug, Clone)]
struct Late {
    g: crate::Growth,
    /// The ensemble-mean length at the window's ends, in cells.
    cells: (f64, f64),
    /// The exponent extrapolated to 1 / L = 0, with its error.
    inf: Option<(f64, f64)>,
}

/// What the data say about α = 1/3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Finding {
    /// Within [`CONSISTENT_WITHIN`] errors of 1/3.
    Consistent,
    /// Further than that from 1/3.
    Inconsistent,
    /// No exponent to compare (too few runs or times, lengths below the
    /// grid, or no common regime).
    NotMeasurable,
}

impl Finding {
    /// The word written in the scaling table's `method` column.
    pub fn label(self) -> &'static str {
        match self {
            Finding::Consistent => "consistent with 1/3",
            Finding::Inconsistent => "inconsistent with 1/3",
            Finding::NotMeasurable => "not measurable here",
        }
    }
}

/// A verdict: the finding, (α − 1/3) in errors (NaN when not measurable)
/// and the sentence that says it with its numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub finding: Finding,
    pub sigmas: f64,
    pub sentence: String,
}

fn verdict(
    name: &str,
    own: Option<&Late>,
    all: &BTreeMap<&str, Late>,
    n_runs: usize,
    why_not: &str,
) -> Verdict {
    let not = |why: String| Verdict {
        finding: Finding::NotMeasurable,
        sigmas: f64::NAN,
        sentence: why,
    };
    if n_runs < MIN_VERDICT_RUNS {
        return not(format!(
            "{n_runs} run{}; a verdict needs at least {MIN_VERDICT_RUNS} (a bootstrap over fewer \
             runs has too few distinct resamples to trust its error)",
            if n_runs == 1 { "" } else { "s" }
        ));
    }
    let Some(l) = own else {
        return not(if why_not.is_empty() {
            "no late window".into()
        } else {
            why_not.into()
        });
    };
    // The larger of the two errors: the bootstrap over few runs can be
    // smaller than the scatter of the points about the line.
    let err = if l.g.alpha_fit_err.is_finite() {
        l.g.alpha_err.max(l.g.alpha_fit_err)
    } else {
        l.g.alpha_err
    };
    if !(err.is_finite() && err > 0.0) {
        return not("the fit has no finite error".into());
    }
    let facts = format!(
        "α = {:.3} ± {err:.3} (bootstrap over {} runs {:.3}, regression {:.3}) over t = {}..{} \
         ({} times, L from {:.1} to {:.1} cells)",
        l.g.alpha,
        n_runs,
        l.g.alpha_err,
        l.g.alpha_fit_err,
        short(l.g.window.0),
        short(l.g.window.1),
        l.g.n_times,
        l.cells.0,
        l.cells.1,
    );
    if l.cells.1 / l.cells.0 < 1.5 {
        return not(format!(
            "{facts}: the length grows only {:.2}-fold inside the window",
            l.cells.1 / l.cells.0
        ));
    }
    let sigmas = (l.g.alpha - PAPER_ALPHA) / err;
    // A common regime: the paper's L_v and the amplitude-free length grow
    // alike. When they differ and do not even fall on the same side of 1/3,
    // the data hold no one exponent to test.
    let mut others = Vec::new();
    for (o, x) in verdicts()
        .iter()
        .filter(|o| **o != name)
        .filter_map(|o| all.get(o).map(|x| (o, x)))
    {
        let ex = x.g.alpha_err.max(x.g.alpha_fit_err);
        if (x.g.alpha - l.g.alpha).abs() <= CONSISTENT_WITHIN * err.max(ex) {
            continue;
        }
        let sx = (x.g.alpha - PAPER_ALPHA) / ex;
        let same_side = sx.abs() > CONSISTENT_WITHIN
            && sigmas.abs() > CONSISTENT_WITHIN
            && sx.signum() == sigmas.signum();
        if !same_side {
            return not(format!(
                "{facts}, but {o} gives {:.3} ± {ex:.3} over t = {}..{}: no common scaling \
                 regime",
                x.g.alpha,
                short(x.g.window.0),
                short(x.g.window.1)
            ));
        }
        others.push(format!(
            "{o} gives {:.3} ± {ex:.3} over t = {}..{}, also {} 1/3",
            x.g.alpha,
            short(x.g.window.0),
            short(x.g.window.1),
            if sx < 0.0 { "below" } else { "above" }
        ));
    }
    let inf = l.inf.map_or(String::new(), |(v, e)| {
        format!("; extrapolated to 1/L = 0: {v:.3} ± {e:.3}")
    });
    let finding = if sigmas.abs() <= CONSISTENT_WITHIN {
        Finding::Consistent
    } else {
        Finding::Inconsistent
    };
    let how = match finding {
        Finding::Consistent => format!("consistent with 1/3 ({sigmas:+.1} errors)"),
        _ => format!("inconsistent with 1/3 by {:.1} errors", sigmas.abs()),
    };
    let others = if others.is_empty() {
        String::new()
    } else {
        format!(" ({})", others.join("; "))
    };
    Verdict {
        finding,
        sigmas,
        sentence: format!("{facts}: {how}{inf}{others}."),
    }
}

/// A time as the report writes it: 3 significant figures.
fn short(t: f64) -> String {
    if t >= 100.0 {
        format!("{t:.0}")
    } else if t >= 10.0 {
        format!("{t:.1}")
    } else {
        format!("{t:.2}")
    }
}

/// The first contiguous stretch of times in `window` at which the ensemble
/// mean of `series` lies in [lo, hi]: its (t_first, t_last) and the mean
/// lengths there.
fn late_window(
    t: &[f64],
    series: &[Series],
    window: (f64, f64),
    lo: f64,
    hi: f64,
) -> Option<((f64, f64), (f64, f64))> {
    let n = series.len() as f64;
    let mut found: Option<((f64, f64), (f64, f64))> = None;
    for (k, &tk) in t.iter().enumerate() {
        if tk < window.0 || tk > window.1 {
            continue;
        }
        let mean = series.iter().map(|s| s.y[k]).sum::<f64>() / n;
        let inside = mean >= lo && mean <= hi;
        match (&mut found, inside) {
            (None, true) => found = Some(((tk, tk), (mean, mean))),
            (Some((w, l)), true) => {
                w.1 = tk;
                l.1 = mean;
            }
            (Some(_), false) => break,
            (None, false) => {}
        }
    }
    found
}
pub fn summary(rows: &[Row]) -> String {
    use Quantity as Q;
    let mut out = String::new();
    for r in rows
        .iter()
        .filter(|r| {
            !matches!(
                r.quantity,
                Q::LocalAlpha | Q::LocalAlphaOffsetLvNorm | Q::LvGeomean
            )
        })
        .filter(|r| {
            // The other estimators' rows where they have a value; the late
            // window's headline lengths always.
            let extra = matches!(
                r.quantity,
                Q::AlphaOf(_) | Q::AlphaLate(_) | Q::AlphaInf(_) | Q::AlphaInfSlope(_)
            );
            let headline = matches!(r.quantity, Q::AlphaLate("l_v" | "l_v_norm"));
            !extra || headline || r.value.is_finite()
        })
    {
        let paper = match r.quantity {
            Q::Alpha
            | Q::AlphaOf(_)
            | Q::AlphaLate(_)
            | Q::AlphaInf(_)
            | Q::AlphaOffset(_)
            | Q::AlphaAuto(_)
            | Q::AlphaCollapse => " (paper: 1/3)",
            Q::PorodExponent => " (generalized Porod: -6)",
            Q::CollapseC | Q::CollapseS => " (ideal: about 1)",
            _ => "",
        };
        if r.value.is_nan() && r.quantity != Quantity::HaffTLeave {
            out.push_str(&format!(
                "mu {:<5} {:<15} {}: {}\n",
                r.mu, r.quantity, r.method, r.note
            ));
        } else if r.error.is_finite() {
            out.push_str(&format!(
                "mu {:<5} {:<15} {:9.4} ± {:.4}{paper}  [window {:.3}..{:.3}, {} runs]\n",
                r.mu, r.quantity, r.value, r.error, r.window.0, r.window.1, r.n_runs
            ));
        } else {
            out.push_str(&format!(
                "mu {:<5} {:<15} {:9.4}{paper}  [window {:.3}..{:.3}, {} runs] {}\n",
                r.mu, r.quantity, r.value, r.window.0, r.window.1, r.n_runs, r.note
            ));
        }
    }
    out
}

/// The answer in a few lines per μ, for a terminal: the verdicts on 1/3
/// (the late windows of L_v and L_v,norm), the paper's L_v exponent over
/// the configured window, and the Haff time; everything else is in the
/// results table and the report ([`summary`] has every row).
pub fn headline(rows: &[Row]) -> String {
    use Quantity as Q;
    let mut mus: Vec<f64> = Vec::new();
    for r in rows {
        if !mus.contains(&r.mu) {
            mus.push(r.mu);
        }
    }
    let mut out = String::new();
    for mu in mus {
        let of = |q: Q| rows.iter().find(|r| r.mu == mu && r.quantity == q);
        for name in verdicts() {
            if let Some(r) = of(Q::Verdict(name)) {
                let label = if name == "l_v" { "L_v" } else { "L_v,norm" };
                out.push_str(&format!(
                    "mu {mu}: verdict on 1/3 ({label}): {}: {}\n",
                    r.method, r.note
                ));
            }
        }
        if let Some(r) = of(Q::Alpha) {
            out.push_str(&format!(
                "mu {mu}: L_v ~ t^({:.3} ± {:.3}) over t = {}..{} ({} runs; an effective \
                 exponent, the configured window)\n",
                r.value, r.error, r.window.0, r.window.1, r.n_runs
            ));
        }
        if let Some(r) = of(Q::HaffTau)
            && r.value.is_finite()
        {
            out.push_str(&format!(
                "mu {mu}: Haff's law T0 / (1 + t / tau)^2 with tau = {:.4} over t = {}..{}\n",
                r.value, r.window.0, r.window.1
            ));
        }
    }
    out
}

#[cfg(test)]
#[path = "analysis_tests.rs"]
mod tests;
