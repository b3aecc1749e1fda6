//! `grancool study FILE.yaml`: several pipelines' published ensembles as
//! one study (issue "Studies and reports a physicist can use"). The study
//! file names the pipelines by label, the baseline, the length estimators,
//! named time windows and the systematics: pairs of pipelines that differ
//! in one thing. Reads each pipeline's `lengths.parquet` (its results
//! folder); writes into the study's folder (default `<data of the
//! baseline>/results/study-<name>/`, or `out`, relative to the study file):
//!
//! - `study.md`: the answer first (the baseline's exponent over the first
//!   window with its statistical and total error), then the tables;
//! - `exponents.csv`: every pipeline × estimator × window, the runs' fits
//!   averaged with Student-t 95 % intervals;
//! - `budget.csv`: each systematic's shift of the headline exponent, and
//!   the total;
//! - `local.png` (+ `.svg`, `.csv`): the effective exponent against t of
//!   every pipeline for the first estimator, 1/3 and 1/4 marked.
//!
//! Every file names its provenance: the study file, each pipeline's name,
//! N, box, seeds, μ and the grancool build that wrote it.

use crate::formats::cost::{CostRow, at, read_cost};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use grancool_io::Table;
use grancool_scaling::study::{self, Estimate, Run};
use serde::Deserialize;

use crate::file::config as pipeline;
use crate::term::ui::Ui;

/// The study file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    name: String,
    /// Output folder, relative to the study file.
    #[serde(default)]
    out: Option<PathBuf>,
    pipelines: Vec<Entry>,
    /// The label of the pipeline whose exponent is the answer.
    baseline: String,
    /// μ of the ensembles compared (default: the baseline's first).
    #[serde(default)]
    mu: Option<f64>,
    /// Length estimators (columns of the lengths table); the first is the
    /// headline's.
    #[serde(default = "d_estimators")]
    estimators: Vec<String>,
    /// Named windows [from, to] of t; the first is the headline's.
    windows: Vec<Window>,
    /// Pairs that differ in one thing.
    #[serde(default)]
    systematics: Vec<Systematic>,
    /// The questions the study answers, each with one number and its total
    /// error: an estimator over a named window (default: the first
    /// estimator over the first window).
    #[serde(default)]
    questions: Vec<Question>,
    /// Ensembles made from others: the same runs on several grids,
    /// extrapolated to zero cell side (usable as labels above).
    #[serde(default)]
    extrapolations: Vec<Extrapolation>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Extrapolation {
    label: String,
    /// The labels of the grids and their cell sides.
    from: Vec<GridPoint>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridPoint {
    label: String,
    cell_side: f64,
}

fn d_estimators() -> Vec<String> {
    ["l_v", "l_v_norm", "l_vm"].map(String::from).to_vec()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    label: String,
    /// The pipeline file, relative to the study file.
    file: PathBuf,
    /// Read the lengths from this folder instead of the pipeline's results
    /// (relative to the study file): its `lengths.parquet`, or every
    /// `*/lengths.parquet` below it (committed tables, one a member).
    #[serde(default)]
    results: Option<PathBuf>,
    /// μ of this pipeline's runs (default: the study's).
    #[serde(default)]
    mu: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Question {
    /// The question in words.
    ask: String,
    estimator: String,
    /// The name of a window.
    window: String,
    /// How the number is read from each run (default: `power`).
    #[serde(default)]
    model: Model,
}

/// How a question's number is read from each run over its window.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Model {
    /// The exponent of L ∝ t^α (least squares of ln L on ln t).
    #[default]
    Power,
    /// α∞ of α_eff = α∞ + b / L, the effective exponents fitted on 1 / L
    /// and read at 1 / L = 0 (`grancool_scaling::study::run_asymptotes`).
    Asymptote,
}

impl Model {
    /// Each run's number.
    fn per_run(
        self,
        runs: &[Run],
        lo: f64,
        hi: f64,
    ) -> std::result::Result<Vec<f64>, grancool_scaling::ScaleError> {
        match self {
            Model::Power => study::run_exponents(runs, lo, hi),
            Model::Asymptote => study::run_asymptotes(runs, lo, hi),
        }
    }

    fn words(self) -> &'static str {
        match self {
            Model::Power => "",
            Model::Asymptote => ", read at 1 / L = 0 from α_eff = α∞ + b / L",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Window {
    name: String,
    from: f64,
    to: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Systematic {
    /// What differs, in words.
    what: String,
    a: String,
    b: String,
}

/// One pipeline's runs of one μ.
struct Ensemble {
    label: String,
    /// The pipeline's data folder.
    data: PathBuf,
    provenance: String,
    /// estimator → runs.
    runs: Vec<(String, Vec<Run>)>,
    /// The box side of the runs (NaN where the tables do not say).
    box_l: f64,
    /// The md stage's wall seconds of each member whose committed tables
    /// carry its manifest (`md-manifest.txt` beside them).
    md_seconds: Vec<f64>,
    /// The md cost records beside them (`md-cost.csv`), one a member.
    md_costs: Vec<Vec<CostRow>>,
}

impl Ensemble {
    fn runs(&self, est: &str) -> &[Run] {
        self.runs
            .iter()
            .find(|(e, _)| e == est)
            .map_or(&[][..], |(_, r)| r.as_slice())
    }
}

fn read_ensemble(
    e: &Entry,
    base: &Path,
    mu: Option<f64>,
    estimators: &[String],
) -> Result<Ensemble> {
    let file = base.join(&e.file);
    let p = pipeline::load(&file)?;
    let (path, t) = if let Some(dir) = &e.results {
        read_lengths_dir(&base.join(dir))?
    } else {
        let path = p.data.join("results").join(&p.name).join("lengths.parquet");
        if !path.exists() {
            bail!(
                "{}: missing; run the pipeline `{}` ({}) first",
                path.display(),
                p.name,
                file.display()
            );
        }
        let t = Table::read(&path)?;
        (path, t)
    };
    let mu =
        e.mu.or(mu)
            .unwrap_or_else(|| p.ensemble.mu.first().copied().unwrap_or(f64::NAN));
    let (tm, ts, tt) = (t.f64("mu")?, t.u64("seed")?, t.f64("t")?);
    let rows: Vec<usize> = (0..t.n_rows())
        .filter(|&k| (tm[k] - mu).abs() <= 1e-12 * mu.abs().max(1.0))
        .collect();
    if rows.is_empty() {
        bail!("{}: no rows with mu = {mu}", path.display());
    }
    let mut seeds: Vec<u64> = rows.iter().map(|&k| ts[k]).collect();
    seeds.sort_unstable();
    seeds.dedup();
    let mut runs = Vec::new();
    for est in estimators {
        let l = t
            .f64(est)
            .with_context(|| format!("{}: estimator `{est}`", path.display()))?;
        let per: Vec<Run> = seeds
            .iter()
            .map(|&s| {
                let mut pts: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|&&k| ts[k] == s)
                    .map(|&k| (tt[k], l[k]))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                Run {
                    seed: s,
                    t: pts.iter().map(|p| p.0).collect(),
                    l: pts.iter().map(|p| p.1).collect(),
                }
            })
            .collect();
        runs.push((est.clone(), per));
    }
    let n = p.ensemble.n.first().copied().unwrap_or(p.init.n);
    let box_l = (n as f64 / p.init.density).cbrt();
    // The grid from the tables themselves (a variant's may not be the
    // file's).
    let box_from_table = t
        .f64("box_l")
        .ok()
        .and_then(|b| rows.first().map(|&k| b[k]));
    let grid = match (t.u64("m"), t.f64("box_l")) {
        (Ok(m), Ok(bl)) if !rows.is_empty() => {
            let (m, bl) = (m[rows[0]], bl[rows[0]]);
            format!(", grid {m}³ of cells {:.4}", bl / m as f64)
        }
        _ => String::new(),
    };
    let provenance = format!(
        "{} ({}): N = {n}, L = {box_l:.2}{grid}, mu = {mu}, seeds {:?}, t_relax {}, dt {}{}, placement {}",
        p.name,
        e.file.display(),
        seeds,
        p.protocol.t_relax,
        p.protocol.dt,
        p.protocol
            .dt_max
            .map_or(String::new(), |m| format!(", dt_max {m}")),
        p.init.placement,
    ) + &e
        .results
        .as_ref()
        .map_or(String::new(), |r| format!("; tables from {}", r.display()));
    let md_seconds = e
        .results
        .as_ref()
        .map_or_else(Vec::new, |dir| md_seconds_below(&base.join(dir), mu));
    let md_costs = e
        .results
        .as_ref()
        .map_or_else(Vec::new, |dir| md_costs_below(&base.join(dir), mu));
    Ok(Ensemble {
        label: e.label.clone(),
        data: p.data.clone(),
        provenance,
        runs,
        box_l: box_from_table.unwrap_or(f64::NAN),
        md_seconds,
        md_costs,
    })
}

/// The ensemble of an extrapolation to zero cell side, from the ensembles
/// it names (read already).
fn extrapolated(ens: &[Ensemble], x: &Extrapolation, estimators: &[String]) -> Result<Ensemble> {
    let from: Vec<(&Ensemble, f64)> = x
        .from
        .iter()
        .map(|g| {
            let e = ens.iter().find(|e| e.label == g.label).expect("checked");
            (e, g.cell_side)
        })
        .collect();
    let mut runs = Vec::new();
    for est in estimators {
        let series: Vec<(f64, &[Run])> = from.iter().map(|(e, a)| (*a, e.runs(est))).collect();
        let r = study::extrapolate_to_zero(&series)
            .with_context(|| format!("extrapolation `{}`, {est}", x.label))?;
        runs.push((est.clone(), r));
    }
    let provenance = format!(
        "L extrapolated linearly to zero cell side from {}",
        x.from
            .iter()
            .map(|g| format!("{} (cell {})", g.label, g.cell_side))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(Ensemble {
        label: x.label.clone(),
        data: from[0].0.data.clone(),
        provenance,
        runs,
        box_l: from[0].0.box_l,
        md_seconds: Vec::new(),
        md_costs: Vec::new(),
    })
}

/// The `seconds` of every `*/md-manifest.txt` below `dir` whose member has
/// this `mu` (the md stage's wall time of its last execution: a resumed
/// member counts its last part).
fn md_seconds_below(dir: &Path, mu: f64) -> Vec<f64> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path().join("md-manifest.txt")))
        .filter(|p| p.exists())
        .collect();
    paths.sort();
    paths
        .iter()
        .filter_map(|p| grancool_io::read_regular(p, 1 << 20).ok())
        .filter(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("param ensemble.mu="))
                .and_then(|v| v.trim().parse::<f64>().ok())
                .is_some_and(|m| (m - mu).abs() <= 1e-12 * mu.abs().max(1.0))
        })
        .filter_map(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("seconds "))
                .and_then(|v| v.trim().parse().ok())
        })
        .collect()
}

/// The cost records (`*/md-cost.csv`) below `dir` of the members with this
/// `mu` (their `md-manifest.txt` beside them says).
fn md_costs_below(dir: &Path, mu: f64) -> Vec<Vec<CostRow>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut dirs: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    dirs.sort();
    dirs.iter()
        .filter(|d| {
            grancool_io::read_regular(&d.join("md-manifest.txt"), 1 << 20)
                .ok()
                .and_then(|t| {
                    t.lines()
                        .find_map(|l| l.strip_prefix("param ensemble.mu="))
                        .and_then(|v| v.trim().parse::<f64>().ok())
                })
                .is_some_and(|m| (m - mu).abs() <= 1e-12 * mu.abs().max(1.0))
        })
        .filter_map(|d| read_cost(&d.join("md-cost.csv")).ok())
        .collect()
}

/// The lengths of a folder: its `lengths.parquet`, or every
/// `*/lengths.parquet` below it stacked (in the order of the folder names).
fn read_lengths_dir(dir: &Path) -> Result<(PathBuf, Table)> {
    let one = dir.join("lengths.parquet");
    if one.exists() {
        let t = Table::read(&one)?;
        return Ok((one, t));
    }
    let mut parts: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path().join("lengths.parquet")))
        .filter(|p| p.exists())
        .collect();
    parts.sort();
    if parts.is_empty() {
        bail!(
            "{}: holds no lengths.parquet, nor folders with one",
            dir.display()
        );
    }
    let tables = parts
        .iter()
        .map(|p| Table::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((dir.to_path_buf(), Table::concat(tables, dir)?))
}

/// A series' label: the pipeline and its runs.
fn runs_label(label: &str, n: usize) -> String {
    if n == 1 {
        format!("{label} (1 run, no interval)")
    } else {
        format!("{label} ({n} runs)")
    }
}

fn fmt_est(e: &Estimate) -> String {
    format!("{:.3} ± {:.3} (n = {})", e.mean, e.half95, e.n)
}

/// Runs the study of `file`.
pub fn run(file: &Path, out: Option<PathBuf>, ui: Ui) -> Result<()> {
    let text = grancool_io::read_regular(file, 1 << 20)?;
    let s: StudyFile = crate::file::paramfile::parse(file, &text)?;
    let base = file.parent().unwrap_or(Path::new("."));
    check(&s, file)?;
    let mut ens: Vec<Ensemble> = s
        .pipelines
        .iter()
        .map(|e| read_ensemble(e, base, s.mu, &s.estimators))
        .collect::<Result<_>>()?;
    for x in &s.extrapolations {
        let made = extrapolated(&ens, x, &s.estimators)?;
        ens.push(made);
    }
    let get = |l: &str| ens.iter().find(|e| e.label == l).expect("checked");
    let baseline = get(&s.baseline);
    let out = out
        .or_else(|| s.out.as_ref().map(|o| base.join(o)))
        .unwrap_or_else(|| {
            baseline
                .data
                .join("results")
                .join(format!("study-{}", s.name))
        });
    let prov = provenance(file, &ens);
    let (csv, rows_md) = exponents(&ens, &s, &prov);
    let (est0, w0) = (&s.estimators[0], &s.windows[0]);
    let mut answers = Vec::new();
    let mut budget = prov.clone();
    budget += "question,source,what,a,b,delta,err,half95,counted\n";
    for (k, (ask, est, w, model)) in questions(&s).into_iter().enumerate() {
        let head = model
            .per_run(baseline.runs(est), w.from, w.to)
            .and_then(|v| study::estimate(&v))
            .with_context(|| format!("the headline: `{}`, {est}, window `{}`", s.baseline, w.name));
        // The first question must be answerable; a later one says why not.
        let head = match head {
            Ok(h) => h,
            Err(e) if k > 0 => {
                answers.push(Answer {
                    ask,
                    est,
                    w,
                    model,
                    got: Err(format!("{e:#}")),
                });
                continue;
            }
            Err(e) => return Err(e),
        };
        let (csv_rows, budget_md, tot, n_sys) = error_budget(&ens, &s, (est, w, model), &head);
        for l in csv_rows.lines() {
            let _ = writeln!(budget, "{},{l}", ask.replace(',', ";"));
        }
        answers.push(Answer {
            ask,
            est,
            w,
            model,
            got: Ok((head, budget_md, tot, n_sys)),
        });
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let local_csv = local_figure(&ens, (est0, w0.from), &out, &prov)?;
    let (cost_md, cost_csv, dec_csv) = cost_tables(&ens, &prov);
    let (pairs_md, pairs_csv) = length_comparisons(&ens, &s, &prov);
    let (offset_md, offset_csv) = offset_fits(&ens, &s, &prov);
    let cost_md = format!("{offset_md}{pairs_md}{cost_md}");
    let md = page(&s, &answers, [&rows_md, &cost_md], &prov);
    for (name, body) in [
        ("study.md", md.as_str()),
        ("exponents.csv", csv.as_str()),
        ("budget.csv", budget.as_str()),
        ("local_exponents.csv", local_csv.as_str()),
        ("cost.csv", cost_csv.as_str()),
        ("length_shifts.csv", pairs_csv.as_str()),
        ("offset_fits.csv", offset_csv.as_str()),
        ("cost_per_decade.csv", &format!("{prov}{dec_csv}")),
    ] {
        if name == "cost_per_decade.csv" && dec_csv.is_empty() {
            continue;
        }
        grancool_io::atomic_write(&out.join(name), |mut w| {
            std::io::Write::write_all(&mut w, body.as_bytes())
        })?;
    }
    if !ui.quiet {
        for a in &answers {
            crate::term::ui::out(&format!("study {}: {}\n", s.name, a.line(&s.baseline)));
        }
    }
    ui.say(format!("study in {}", out.display()));
    Ok(())
}

/// The study file's own consistency: windows, estimators, labels.
fn check(s: &StudyFile, file: &Path) -> Result<()> {
    if s.windows.is_empty() {
        bail!("{}: `windows`: name at least one window", file.display());
    }
    for w in &s.windows {
        if !(w.from > 0.0 && w.to > w.from) {
            bail!(
                "{}: `windows`: `{}` must have 0 < from < to, got [{}, {}]",
                file.display(),
                w.name,
                w.from,
                w.to
            );
        }
    }
    if s.estimators.is_empty() {
        bail!("{}: `estimators`: name at least one", file.display());
    }
    for q in &s.questions {
        if !s.estimators.contains(&q.estimator) {
            bail!(
                "{}: `questions`: `{}` asks of {}, which is not one of `estimators` ({})",
                file.display(),
                q.ask,
                q.estimator,
                s.estimators.join(", ")
            );
        }
        if !s.windows.iter().any(|w| w.name == q.window) {
            bail!(
                "{}: `questions`: `{}` asks over window `{}`, which `windows` does not name",
                file.display(),
                q.ask,
                q.window
            );
        }
    }
    let label_ok = |l: &str| {
        s.pipelines.iter().any(|p| p.label == l) || s.extrapolations.iter().any(|x| x.label == l)
    };
    for x in &s.extrapolations {
        for g in &x.from {
            if !s.pipelines.iter().any(|p| p.label == g.label) {
                bail!(
                    "{}: `extrapolations`: `{}` of `{}` is not the label of a pipeline",
                    file.display(),
                    g.label,
                    x.label
                );
            }
            if g.cell_side.is_nan() || g.cell_side <= 0.0 {
                bail!(
                    "{}: `extrapolations`: `{}` needs a cell_side > 0, got {}",
                    file.display(),
                    g.label,
                    g.cell_side
                );
            }
        }
    }
    for (field, l) in std::iter::once(("baseline", &s.baseline)).chain(
        s.systematics
            .iter()
            .flat_map(|x| [("systematics", &x.a), ("systematics", &x.b)]),
    ) {
        if !label_ok(l) {
            bail!(
                "{}: `{field}`: `{l}` is not the label of a pipeline (labels: {})",
                file.display(),
                s.pipelines
                    .iter()
                    .map(|p| p.label.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    Ok(())
}

/// Every pipeline × estimator × window's exponent: the CSV and the
/// Markdown rows.
fn exponents(ens: &[Ensemble], s: &StudyFile, prov: &str) -> (String, String) {
    // Exponents: every pipeline, estimator, window; beside the per-run fits
    // with Student-t, the ensemble mean's fit with a bootstrap over runs
    // (the analysis's way, which few runs make too narrow).
    let mut csv = prov.to_string();
    csv += "pipeline,estimator,window,t_from,t_to,alpha,half95,err,n,alpha_mean_fit,boot_sd\n";
    let mut rows_md = String::new();
    for e in ens {
        for est in &s.estimators {
            for w in &s.windows {
                let series: Vec<grancool_scaling::Series> = e
                    .runs(est)
                    .iter()
                    .map(|r| grancool_scaling::Series {
                        t: r.t.clone(),
                        y: r.l.clone(),
                    })
                    .collect();
                let boot = grancool_scaling::growth(&series, (w.from, w.to), BOOTSTRAPS, 7).ok();
                let (bm, bs) = boot
                    .as_ref()
                    .map_or((f64::NAN, f64::NAN), |g| (g.alpha, g.alpha_err));
                match study::exponent(e.runs(est), w.from, w.to) {
                    Ok(a) => {
                        let _ = writeln!(
                            csv,
                            "{},{est},{},{},{},{},{},{},{},{bm},{bs}",
                            e.label, w.name, w.from, w.to, a.mean, a.half95, a.err, a.n
                        );
                        let boot_md = if bm.is_finite() {
                            format!("{bm:.3} ± {bs:.3}")
                        } else {
                            "-".into()
                        };
                        let _ = writeln!(
                            rows_md,
                            "| {} | {est} | {} ({}-{}) | {} | {boot_md} |",
                            e.label,
                            w.name,
                            w.from,
                            w.to,
                            fmt_est(&a)
                        );
                    }
                    Err(err) => {
                        let _ = writeln!(
                            rows_md,
                            "| {} | {est} | {} ({}-{}) | not measurable: {err} | |",
                            e.label, w.name, w.from, w.to
                        );
                    }
                }
            }
        }
    }
    (csv, rows_md)
}

/// Resamplings of the runs for the bootstrap column (fixed seed 7).
const BOOTSTRAPS: usize = 1000;

/// The headline's error budget: the CSV, the Markdown table, the total
/// and the systematics counted.
fn error_budget(
    ens: &[Ensemble],
    s: &StudyFile,
    (est0, w0, model): (&str, &Window, Model),
    head: &Estimate,
) -> (String, String, f64, usize) {
    let get = |l: &str| ens.iter().find(|e| e.label == l).expect("checked");
    let mut budget = String::new();
    let _ = writeln!(
        budget,
        "statistical,runs of {},{},{},{},{},{},{}",
        s.baseline, s.baseline, s.baseline, 0.0, head.err, head.half95, head.half95
    );
    let mut budget_md = format!(
        "| source | pair | shift of α | its error (95 %) | counted |\n|---|---|---|---|---|\n| statistical | {} runs of `{}` | – | ± {:.3} | {:.3} |\n",
        head.n, s.baseline, head.half95, head.half95
    );
    let mut shifts = Vec::new();
    for x in &s.systematics {
        let (a, b) = (get(&x.a), get(&x.b));
        let ra = model.per_run(a.runs(est0), w0.from, w0.to);
        let rb = model.per_run(b.runs(est0), w0.from, w0.to);
        let seeds = |e: &Ensemble| e.runs(est0).iter().map(|r| r.seed).collect::<Vec<_>>();
        let same_seeds = seeds(a) == seeds(b);
        // The same seeds start from the same states: paired.
        let sh = match (ra, rb) {
            (Ok(ra), Ok(rb)) if same_seeds => study::paired_shift(&ra, &rb),
            (Ok(ra), Ok(rb)) => study::shift(&ra, &rb),
            (Err(e), _) | (_, Err(e)) => Err(e),
        };
        match sh {
            Ok(sh) => {
                // What the pair can exclude: its shift, or its error where
                // the shift is smaller (an unresolved systematic is bounded,
                // not zero).
                shifts.push(sh.delta.abs().max(sh.half95));
                let _ = writeln!(
                    budget,
                    "systematic,{},{},{},{},{},{},{}",
                    x.what.replace(',', ";"),
                    x.a,
                    x.b,
                    sh.delta,
                    sh.err,
                    sh.half95,
                    sh.delta.abs().max(sh.half95)
                );
                let _ = writeln!(
                    budget_md,
                    "| {} | `{}` → `{}`{} | {:+.3} | ± {:.3} | {:.3} |",
                    x.what,
                    x.a,
                    x.b,
                    if same_seeds { ", paired by seed" } else { "" },
                    sh.delta,
                    sh.half95,
                    sh.delta.abs().max(sh.half95)
                );
            }
            Err(e) => {
                let _ = writeln!(
                    budget_md,
                    "| {} | `{}` → `{}` | not measurable: {e} | | |",
                    x.what, x.a, x.b
                );
            }
        }
    }
    let tot = study::total(head.half95, &shifts);
    let _ = writeln!(budget, "total,quadrature,,,,,,{tot}");
    let _ = writeln!(
        budget_md,
        "| **total** | in quadrature | | | **{tot:.3}** |"
    );
    (budget, budget_md, tot, shifts.len())
}

/// The effective exponents of `est0` against t for every pipeline: the
/// figure (`local.png`, `.svg`, `.csv`) and the full table's CSV.
fn local_figure(
    ens: &[Ensemble],
    (est0, t_from): (&str, f64),
    out: &Path,
    prov: &str,
) -> Result<String> {
    // Effective exponents of the first estimator, against t and against
    // 1 / L (the length at each pair's midpoint).
    let (mut by_t, mut by_l) = (Vec::new(), Vec::new());
    let mut local_csv = prov.to_string();
    local_csv += "pipeline,estimator,t,l,alpha_eff,half95,n\n";
    for e in ens {
        let Ok(loc) = study::local_exponents_with_length(e.runs(est0)) else {
            continue;
        };
        for (t, l, a) in &loc {
            let _ = writeln!(
                local_csv,
                "{},{est0},{t},{l},{},{},{}",
                e.label, a.mean, a.half95, a.n
            );
        }
        let label = runs_label(&e.label, loc.first().map_or(0, |l| l.2.n));
        by_t.push(grancool_report::Series {
            label: label.clone(),
            points: loc.iter().map(|(t, _, a)| (*t, a.mean)).collect(),
            errors: loc.iter().map(|(_, _, a)| a.half95).collect(),
            line_only: false,
        });
        // Against 1 / L from the first window's start and L >= 1 R1 only:
        // the early, sub-cell lengths would squeeze the rest to the axis.
        let late: Vec<&(f64, f64, Estimate)> = loc
            .iter()
            .filter(|(t, l, _)| *t >= t_from && *l >= 1.0)
            .collect();
        by_l.push(grancool_report::Series {
            label,
            points: late.iter().map(|(_, l, a)| (1.0 / l, a.mean)).collect(),
            errors: late.iter().map(|(_, _, a)| a.half95).collect(),
            line_only: false,
        });
    }
    let lines = [
        grancool_report::PowerLine {
            label: "1/3 (the paper's)".into(),
            prefactor: 1.0 / 3.0,
            exponent: 0.0,
            x_range: None,
            colour: None,
        },
        grancool_report::PowerLine {
            label: "1/4".into(),
            prefactor: 0.25,
            exponent: 0.0,
            x_range: None,
            colour: None,
        },
    ];
    let title = format!("effective exponent of {est0}");
    let chart = grancool_report::Chart {
        title: &title,
        x_label: "t (R1 sqrt(m / T0))",
        y_label: "d ln L / d ln t (95 % Student-t)",
        log_x: true,
        log_y: false,
        series: &by_t,
        lines: &lines,
        bands: &[],
        join: true,
        x_max: None,
        y_span: Some((0.0, 0.6)),
        x_span: None,
    };
    grancool_report::chart(&out.join("local.png"), &chart)?;
    let title = format!("effective exponent of {est0} against 1 / L (t >= {t_from}, L >= 1)");
    let chart = grancool_report::Chart {
        title: &title,
        x_label: "1 / L (1 / R1)",
        series: &by_l,
        log_x: false,
        ..chart
    };
    grancool_report::chart(&out.join("local_vs_length.png"), &chart)?;
    // The same against L / L_box, where a box's curve leaving the others
    // shows the box acting; and the lengths themselves.
    let (mut by_box, mut lengths) = (Vec::new(), Vec::new());
    for e in ens {
        let runs = e.runs(est0);
        if let Ok(loc) = study::local_exponents_with_length(runs)
            && e.box_l.is_finite()
        {
            let late: Vec<&(f64, f64, Estimate)> = loc
                .iter()
                .filter(|(t, l, _)| *t >= t_from && *l >= 1.0)
                .collect();
            by_box.push(grancool_report::Series {
                label: format!("{} (L = {:.0})", e.label, e.box_l),
                points: late.iter().map(|(_, l, a)| (l / e.box_l, a.mean)).collect(),
                errors: late.iter().map(|(_, _, a)| a.half95).collect(),
                line_only: false,
            });
        }
        if let Ok(m) = study::mean_lengths(runs) {
            // Lengths below half a core diameter resolve nothing (an
            // extrapolation to zero cell side gives them at early times).
            let pos: Vec<&(f64, Estimate)> = m
                .iter()
                .filter(|(t, a)| *t > 0.0 && a.mean >= 0.5)
                .collect();
            lengths.push(grancool_report::Series {
                label: runs_label(&e.label, pos.first().map_or(0, |p| p.1.n)),
                points: pos.iter().map(|(t, a)| (*t, a.mean)).collect(),
                errors: pos.iter().map(|(_, a)| a.half95).collect(),
                line_only: false,
            });
        }
    }
    let title = format!("effective exponent of {est0} against L / L_box (t >= {t_from}, L >= 1)");
    let chart = grancool_report::Chart {
        title: &title,
        x_label: "L / L_box",
        series: &by_box,
        ..chart
    };
    grancool_report::chart(&out.join("local_vs_box.png"), &chart)?;
    let title = format!("{est0} against t, mean over runs (95 % Student-t; L >= 0.5)");
    let third = [grancool_report::PowerLine {
        label: "t^(1/3) for the eye".into(),
        prefactor: lengths
            .first()
            .and_then(|s| s.points.iter().find(|p| p.0 >= t_from))
            .map_or(1.0, |p| p.1 / p.0.powf(1.0 / 3.0)),
        exponent: 1.0 / 3.0,
        x_range: Some((t_from, f64::INFINITY)),
        colour: None,
    }];
    let chart = grancool_report::Chart {
        title: &title,
        x_label: "t (R1 sqrt(m / T0))",
        y_label: "L (R1)",
        log_x: true,
        log_y: true,
        series: &lengths,
        lines: &third,
        y_span: None,
        ..chart
    };
    grancool_report::chart(&out.join("lengths.png"), &chart)?;
    Ok(local_csv)
}

/// The md stage's cost of each pipeline whose tables carry manifests: the
/// Markdown table (with the cost per decade), its CSV and the per-decade CSV.
fn cost_tables(ens: &[Ensemble], prov: &str) -> (String, String, String) {
    let mut csv = prov.to_string();
    csv += "pipeline,members,md_seconds_mean,md_seconds_min,md_seconds_max,md_seconds_total\n";
    let mut md = String::new();
    for e in ens.iter().filter(|e| !e.md_seconds.is_empty()) {
        let v = &e.md_seconds;
        let total: f64 = v.iter().sum();
        let (lo, hi) = (
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(0.0, f64::max),
        );
        let mean = total / v.len() as f64;
        let _ = writeln!(csv, "{},{},{mean},{lo},{hi},{total}", e.label, v.len());
        let _ = writeln!(
            md,
            "| {} | {} | {:.0} | {:.0}-{:.0} | {:.1} |",
            e.label,
            v.len(),
            mean,
            lo,
            hi,
            total / 3600.0
        );
    }
    let (dec_md, dec_csv) = decade_costs(ens);
    if !md.is_empty() {
        md = format!(
            "{dec_md}\n## Cost\n\nThe md stage's wall seconds per member, from the manifests beside \
             the committed tables (the last execution of each: a resumed member counts its last \
             part only; the machine's other work is in them too).\n\n| pipeline | members | mean s \
             | range s | total h |\n|---|---|---|---|---|\n{md}"
        );
    }
    (md, csv, dec_csv)
}

/// The correction to scaling of each question: L = L0 + A t^α fitted to
/// each run of every pipeline over the question's window (L0 ≥ 0, profiled;
/// `grancool_scaling::offset_power_fit`), α and L0 averaged over runs with
/// Student-t intervals; the Markdown table, and the CSV of every run's fit
/// and its residuals at each time.
fn offset_fits(ens: &[Ensemble], s: &StudyFile, prov: &str) -> (String, String) {
    let mut csv = format!("{prov}question,pipeline,seed,t,l,fit,residual_rel,l0,alpha\n");
    let mut md = String::new();
    for (ask, est, w, _) in questions(s) {
        for e in ens {
            let mut fits = Vec::new();
            for r in e.runs(est) {
                let (t, l): (Vec<f64>, Vec<f64>) =
                    r.t.iter()
                        .zip(&r.l)
                        .filter(|(t, l)| **t >= w.from && **t <= w.to && l.is_finite())
                        .map(|(t, l)| (*t, *l))
                        .unzip();
                let Ok(f) = grancool_scaling::offset_power_fit(&t, &l) else {
                    continue;
                };
                for (t, l) in t.iter().zip(&l) {
                    let fit = f.l0 + f.amplitude * t.powf(f.alpha);
                    let _ = writeln!(
                        csv,
                        "{},{},{},{t},{l},{fit},{},{},{}",
                        ask.replace(',', ";"),
                        e.label,
                        r.seed,
                        l / fit - 1.0,
                        f.l0,
                        f.alpha
                    );
                }
                fits.push(f);
            }
            let alphas: Vec<f64> = fits.iter().map(|f| f.alpha).collect();
            let l0s: Vec<f64> = fits.iter().map(|f| f.l0).collect();
            let (Ok(a), Ok(l0)) = (study::estimate(&alphas), study::estimate(&l0s)) else {
                continue;
            };
            let rms = fits.iter().map(|f| f.rms_rel).fold(0.0, f64::max);
            let _ = writeln!(
                md,
                "| {} | {} | {est} | {}-{} | {:.3} ± {:.3} | {:.2} ± {:.2} | {:.1} % | {} |",
                if ask.is_empty() { "-" } else { ask.as_str() },
                e.label,
                w.from,
                w.to,
                a.mean,
                a.half95,
                l0.mean,
                l0.half95,
                100.0 * rms,
                a.n
            );
        }
    }
    if !md.is_empty() {
        md = format!(
            "\n## Corrections to scaling\n\nL = L0 + A t^α fitted to each run over each question's \
             window (L0 profiled in [0, min L)), α and L0 averaged over the runs (Student-t 95 %); \
             the largest run's rms residual relative to L; every run's fit and residuals at each \
             time in `offset_fits.csv`. A finite L0 takes up an initial length the pure power law \
             reads as a smaller exponent.\n\n| question | pipeline | estimator | window | α | L0 \
             (R1) | worst rms residual | runs |\n|---|---|---|---|---|---|---|---|\n{md}"
        );
    }
    (md, csv)
}

/// Each systematic pair's lengths compared at every time both have, for
/// every estimator: the CSV of every row, and a Markdown table with one
/// line a pair and estimator (the times, how many lie more than 2 and 3
/// errors apart, the largest relative difference and where).
fn length_comparisons(ens: &[Ensemble], s: &StudyFile, prov: &str) -> (String, String) {
    let get = |l: &str| ens.iter().find(|e| e.label == l).expect("checked");
    let mut csv = format!("{prov}what,a,b,estimator,t,mean_a,mean_b,rel,z\n");
    let mut md = String::new();
    for x in &s.systematics {
        let (a, b) = (get(&x.a), get(&x.b));
        for est in &s.estimators {
            let Ok(rows) = study::length_shifts(a.runs(est), b.runs(est)) else {
                continue;
            };
            if rows.is_empty() {
                continue;
            }
            for r in &rows {
                let _ = writeln!(
                    csv,
                    "{},{},{},{est},{},{},{},{},{}",
                    x.what.replace(',', ";"),
                    x.a,
                    x.b,
                    r.t,
                    r.a,
                    r.b,
                    r.rel,
                    r.z
                );
            }
            let count = |k: f64| rows.iter().filter(|r| r.z.abs() > k).count();
            let worst = rows
                .iter()
                .max_by(|p, q| p.rel.abs().total_cmp(&q.rel.abs()))
                .expect("rows");
            let tt = |t: f64| {
                if t >= 10.0 {
                    format!("{t:.0}")
                } else {
                    format!("{t:.3}")
                }
            };
            let z = if worst.z.is_finite() {
                format!("{:+.1} errors", worst.z)
            } else {
                "no error: a single run".into()
            };
            let _ = writeln!(
                md,
                "| {} | `{}` → `{}` | {est} | {}-{} ({}) | {} | {} | {:+.1} % at t = {} ({z}) |",
                x.what,
                x.a,
                x.b,
                tt(rows[0].t),
                tt(rows[rows.len() - 1].t),
                rows.len(),
                count(2.0),
                count(3.0),
                100.0 * worst.rel,
                tt(worst.t)
            );
        }
    }
    if !md.is_empty() {
        md = format!(
            "\n## Lengths by pair\n\nEach pair's mean lengths at every time both have \
             (`length_shifts.csv`: b / a − 1 and b − a in its errors, paired by seed where the \
             seeds agree, else Welch's): how many times lie more than 2 and 3 errors apart, and \
             the largest relative difference.\n\n| pair | labels | estimator | t (times) | > 2 \
             errors | > 3 errors | largest difference |\n|---|---|---|---|---|---|---|\n{md}"
        );
    }
    (md, csv)
}

/// The md cost per decade of t of each pipeline whose members carry cost
/// records: the relaxation, then t = 0-1, 1-10, ... (the last up to where
/// every record reaches): wall seconds and collisions a member (means over
/// the members), and the wall time a collision. Markdown and CSV rows.
fn decade_costs(ens: &[Ensemble]) -> (String, String) {
    let groups: Vec<(&str, &[Vec<CostRow>])> = ens
        .iter()
        .map(|e| (e.label.as_str(), e.md_costs.as_slice()))
        .collect();
    decade_table(&groups)
}

/// `grancool cost`: the cost per decade of t of md folders (each its own
/// row group, labelled by the folder), from their `cost.csv` (or a study
/// member's `md-cost.csv`).
pub fn cost_report(dirs: &[PathBuf]) -> Result<String> {
    let mut recs = Vec::new();
    for d in dirs {
        // An md folder's record, or a study member's copy of it.
        let path = [crate::formats::cost::COST_FILE, "md-cost.csv"]
            .iter()
            .map(|f| d.join(f))
            .find(|p| p.exists())
            .unwrap_or_else(|| d.join(crate::formats::cost::COST_FILE));
        let r = read_cost(&path).with_context(|| {
            format!(
                "{}: no cost record of an md run (md writes cost.csv since 2026-12-24)",
                d.display()
            )
        })?;
        if r.len() < 2 {
            bail!(
                "{}: a cost record of {} row; it needs 2",
                path.display(),
                r.len()
            );
        }
        recs.push((d.display().to_string(), vec![r]));
    }
    let groups: Vec<(&str, &[Vec<CostRow>])> = recs
        .iter()
        .map(|(l, r)| (l.as_str(), r.as_slice()))
        .collect();
    let (md, _) = decade_table(&groups);
    Ok(md
        .replace(
            "From the md cost records beside the committed tables (`md-cost.csv`: ",
            "From each md folder's cost record (`cost.csv`: ",
        )
        .replace(" and averaged over the members that carry one", "")
        .replace("| pipeline | members |", "| md folder | records |"))
}

/// [`decade_costs`] of labelled groups of cost records.
pub(crate) fn decade_table(groups: &[(&str, &[Vec<CostRow>])]) -> (String, String) {
    let mut csv = String::new();
    let mut md = String::new();
    for &(label, recs) in groups.iter().filter(|g| !g.1.is_empty()) {
        let start = recs
            .iter()
            .map(|r| r[0].t)
            .fold(f64::NEG_INFINITY, f64::max);
        let end = recs
            .iter()
            .map(|r| r[r.len() - 1].t)
            .fold(f64::INFINITY, f64::min);
        let mut bounds = vec![start];
        if start < 0.0 {
            bounds.push(0.0);
        }
        let mut b = 1.0;
        while b < end {
            if b > start {
                bounds.push(b);
            }
            b *= 10.0;
        }
        bounds.push(end);
        for w in bounds.windows(2).filter(|w| w[1] > w[0]) {
            let (lo, hi) = (w[0], w[1]);
            let of = |f: fn(&CostRow) -> f64| {
                let v: Vec<f64> = recs
                    .iter()
                    .filter_map(|r| Some(at(r, hi, f)? - at(r, lo, f)?))
                    .collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            let (wall, coll) = (of(|r| r.wall_s), of(|r| r.collisions as f64));
            let per = if coll > 0.0 {
                1e6 * wall / coll
            } else {
                f64::NAN
            };
            let _ = writeln!(
                csv,
                "{label},{},decade,{lo},{hi},{wall},{coll},{per}",
                recs.len()
            );
            let _ = writeln!(
                md,
                "| {label} | {} | {lo}-{hi} | {} | {coll:.3e} | {per:.2} |",
                recs.len(),
                if wall >= 100.0 {
                    format!("{wall:.0}")
                } else {
                    format!("{wall:.2}")
                }
            );
        }
    }
    if !md.is_empty() {
        md = format!(
            "\n## Cost per decade of t\n\nFrom the md cost records beside the committed tables \
             (`md-cost.csv`: wall seconds and collisions counted at each snapshot, docs/schemas.md), \
             each read at the decade's ends (linear in t between its rows) and averaged over the \
             members that carry one; negative t is the elastic relaxation. The machine's other \
             work is in the wall times.\n\n| pipeline | members | t | wall s a member | \
             collisions a member | µs a collision |\n|---|---|---|---|---|---|\n{md}"
        );
        csv = format!(
            "pipeline,members,row,t_from,t_to,wall_seconds,collisions,us_per_collision\n{csv}"
        );
    }
    (md, csv)
}

/// The study page: the answer first, then the budget, the exponents, the
/// A question of the study and its answer: the estimate with its budget
/// (Markdown), total and count of systematics, or why there is none.
struct Answer<'s> {
    ask: String,
    est: &'s str,
    w: &'s Window,
    model: Model,
    got: std::result::Result<(Estimate, String, f64, usize), String>,
}

impl Answer<'_> {
    /// The answer in one line (Markdown bold where there is a number).
    fn line(&self, baseline: &str) -> String {
        let what = format!(
            "{} ∝ t^α over t = {}-{} (window `{}`{}), pipeline `{baseline}`",
            self.est,
            self.w.from,
            self.w.to,
            self.w.name,
            self.model.words()
        );
        let ask = if self.ask.is_empty() {
            String::new()
        } else {
            format!("{}: ", self.ask)
        };
        match &self.got {
            Ok((h, _, tot, n_sys)) => format!(
                "{ask}**{what}: α = {:.3} ± {:.3} (statistical, Student-t 95 % over {} runs) ± \
                 {tot:.3} total** with the {n_sys} systematic{} of its budget in quadrature",
                h.mean,
                h.half95,
                h.n,
                if *n_sys == 1 { "" } else { "s" }
            ),
            Err(e) => format!("{ask}{what}: not measurable: {e}"),
        }
    }
}

/// The questions of a study file, as (words, estimator, window); the
/// first estimator over the first window when it names none.
fn questions(s: &StudyFile) -> Vec<(String, &str, &Window, Model)> {
    if s.questions.is_empty() {
        return vec![(
            String::new(),
            s.estimators[0].as_str(),
            &s.windows[0],
            Model::Power,
        )];
    }
    s.questions
        .iter()
        .map(|q| {
            let w = s
                .windows
                .iter()
                .find(|w| w.name == q.window)
                .expect("checked");
            (q.ask.clone(), q.estimator.as_str(), w, q.model)
        })
        .collect()
}

/// The study page: the answers first, then the budgets, the exponents,
/// the figures and the provenance.
fn page(
    s: &StudyFile,
    answers: &[Answer<'_>],
    [rows_md, cost_md]: [&str; 2],
    prov: &str,
) -> String {
    let mut md = format!("# Study `{}`\n\n", s.name);
    for a in answers {
        let _ = writeln!(md, "{}.\n", a.line(&s.baseline));
    }
    md += "Each an effective exponent over its window, not an asymptote.\n\n";
    md += "## Error budget\n\nEach systematic is the shift of the answer's exponent between two \
           pipelines that differ in that alone: paired by seed where both ran the same seeds \
           (the same initial states; Student-t 95 % of the per-seed differences), else Welch's \
           (Student-t on its Welch-Satterthwaite degrees of freedom). It is counted as its shift, or as its error \
           where the shift is smaller (a pair bounds what it does not resolve); the total adds \
           the statistical half-width and the counted systematics in quadrature.\n\n";
    for a in answers {
        if let Ok((_, budget_md, _, _)) = &a.got {
            if answers.len() > 1 {
                let _ = writeln!(
                    md,
                    "### {}{} over t = {}-{}\n",
                    if a.ask.is_empty() {
                        String::new()
                    } else {
                        format!("{}: ", a.ask)
                    },
                    a.est,
                    a.w.from,
                    a.w.to
                );
            }
            md += budget_md;
            md += "\n";
        }
    }
    md += "\n## Exponents\n\nEach run's log-log fit over the window, averaged; ± the Student-t \
           95 % half-width on n − 1 degrees of freedom. Beside it, the fit of the mean ln L over \
           runs with the standard deviation of 1000 bootstrap resamplings of the runs (the \
           analysis's error, which few runs make too narrow).\n\n| pipeline | estimator | window | \
           α (per-run fits, Student-t 95 %) | α of the mean ± bootstrap sd |\n|---|---|---|---|---|\n";
    md += rows_md;
    md += "\n## Effective exponents\n\n![effective exponent](local.png)\n\n\
           ![against 1 / L](local_vs_length.png)\n\nd ln L / d ln t of each run between \
           consecutive snapshots, averaged (Student-t 95 %), against t and against 1 / L (L the \
           geometric mean over runs at the pair's midpoint, from the first window's start and \
           L >= 1 R1: an asymptote is where a curve meets \
           1 / L = 0, read only where neither the grid nor the box acts); data in \
           `local_exponents.csv` (and what is drawn in `local.csv`, `local_vs_length.csv`).\n\n\
           ![against L / L_box](local_vs_box.png)\n\nThe same against L / L_box: where a box's \
           curve leaves the others at the same L / L_box, the box limits the growth.\n\n\
           ![lengths](lengths.png)\n\nThe lengths themselves, each pipeline's mean over its \
           runs with its Student-t 95 % interval.\n\n";
    md += cost_md;
    md += "\n## Provenance\n\n";
    for l in prov.lines() {
        let _ = writeln!(md, "- {}", l.trim_start_matches("# "));
    }
    md
}

/// The provenance lines of every file: the study file, the build, each
/// pipeline.
fn provenance(file: &Path, ens: &[Ensemble]) -> String {
    let mut s = format!(
        "# `grancool study {}` by grancool {} (commit {}), {} UTC\n",
        file.display(),
        env!("CARGO_PKG_VERSION"),
        env!("GRANCOOL_COMMIT"),
        super::page::utc_now()
    );
    for e in ens {
        let _ = writeln!(s, "# {}: {}", e.label, e.provenance);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(rows: &[(f64, f64, u64)]) -> Vec<CostRow> {
        rows.iter()
            .map(|&(t, wall_s, collisions)| CostRow {
                t,
                step: 0,
                wall_s,
                n_steps: 0,
                event_steps: 0,
                collisions,
                contacts: 0,
            })
            .collect()
    }

    /// Each decade's cost is read at its ends from every member's record
    /// and averaged; the last decade stops where the shortest record does.
    #[test]
    fn the_cost_per_decade_reads_each_record_at_the_decades_ends() {
        let a = rec(&[
            (-10.0, 0.0, 0),
            (0.0, 10.0, 100),
            (1.0, 12.0, 200),
            (10.0, 20.0, 1000),
            (100.0, 25.0, 1500),
        ]);
        // The second member twice as slow, and ending at t = 50.
        let b = rec(&[
            (-10.0, 0.0, 0),
            (0.0, 20.0, 100),
            (1.0, 24.0, 200),
            (10.0, 40.0, 1000),
            (50.0, 45.0, 1250),
        ]);
        let e = Ensemble {
            label: "x".into(),
            data: PathBuf::new(),
            provenance: String::new(),
            runs: Vec::new(),
            box_l: f64::NAN,
            md_seconds: Vec::new(),
            md_costs: vec![a, b],
        };
        let (md, csv) = decade_costs(&[e]);
        let rows: Vec<Vec<f64>> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').skip(3).map(|x| x.parse().unwrap()).collect())
            .collect();
        // from, to, wall, collisions, µs a collision.
        let want = [
            [-10.0, 0.0, 15.0, 100.0, 1.5e5],
            [0.0, 1.0, 3.0, 100.0, 3e4],
            [1.0, 10.0, 12.0, 800.0, 1.5e4],
            // a at t = 50: 20 + 5 (40 / 90) = 22.22, collisions 1222.2.
            [
                10.0,
                50.0,
                0.5 * (20.0 / 9.0 + 5.0),
                0.5 * (2000.0 / 9.0 + 250.0),
                f64::NAN,
            ],
        ];
        assert_eq!(rows.len(), want.len(), "{csv}");
        for (r, w) in rows.iter().zip(&want) {
            for k in 0..4 {
                assert!(
                    (r[k] - w[k]).abs() < 1e-9 * w[k].abs().max(1.0),
                    "{r:?} against {w:?}"
                );
            }
            if w[4].is_finite() {
                assert!((r[4] - w[4]).abs() < 1e-6 * w[4], "{r:?}");
            }
        }
        assert!(
            md.contains("| x | 2 | 1-10 | 12.00 | 8.000e2 | 15000.00 |"),
            "{md}"
        );
    }
}
