//! `grancool compare A.yaml B.yaml`: two pipelines' published ensembles side
//! by side (made to validate the adaptive time step against the fixed one,
//! but any two pipelines on the same base step compare).
//!
//! Reads `thermo`, `lengths` and `scaling` of both results folders; writes
//! `compare.parquet` (schema `compare/1`, docs/pipeline.md), `compare.png`
//! (T and L_v of both ensembles with their errors), `compare_diff.png` (the
//! differences in units of their combined error) and `compare.txt` into `--out` (default
//! `<data of A>/results/compare-<A>-<B>/`), and prints a summary.
//!
//! Times are matched by their base-step count (`step`), exact in both runs
//! when they share `dt` and `t_relax`. T and the kurtosis are compared at
//! the thermo rows nearest to 5 log-spaced times a decade from t = 0.1,
//! L_v at every snapshot both have.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use grancool_io::{Column, Table};
use grancool_scaling::two_sample::{Paired, Welch, paired, welch};

use crate::file::config as pipeline;
use crate::term::ui::Ui;

/// The length estimators compared (columns of the lengths table): the
/// paper's, the amplitude-free one, the masked field's and the density
/// field's 2π/⟨k⟩ of S_ρ (a results table of before it has none: skipped).
const LENGTHS: [&str; 4] = ["l_v", "l_v_norm", "l_vm", "l_rho_k"];

/// Every quantity compared: the thermo rows' two, then the lengths.
const QUANTITIES: [&str; 6] = [
    "temperature",
    "kurtosis",
    "l_v",
    "l_v_norm",
    "l_vm",
    "l_rho_k",
];

/// Per seed, per base step: a value.
type BySeed = BTreeMap<u64, BTreeMap<u64, f64>>;

struct Ensemble {
    name: String,
    /// Per mu (as bits): quantity -> seed -> step -> value.
    quantities: BTreeMap<u64, BTreeMap<&'static str, BySeed>>,
    /// step -> t.
    times: BTreeMap<u64, f64>,
    /// Per mu: per seed, worst |residual| / E0 and integration steps taken.
    runs: BTreeMap<u64, BTreeMap<u64, (f64, u64)>>,
    /// Per mu: alpha and its error from the scaling table.
    alpha: BTreeMap<u64, (f64, f64)>,
}

fn read(p: &pipeline::Pipeline) -> Result<Ensemble> {
    let dir = p.data.join("results").join(&p.name);
    let open = |n: &str| -> Result<Table> {
        let path = dir.join(format!("{n}.parquet"));
        if !path.exists() {
            bail!(
                "{}: missing; run the pipeline first (grancool run for `{}`)",
                path.display(),
                p.name
            );
        }
        Ok(Table::read(&path)?)
    };
    let mut e = Ensemble {
        name: p.name.clone(),
        quantities: BTreeMap::new(),
        times: BTreeMap::new(),
        runs: BTreeMap::new(),
        alpha: BTreeMap::new(),
    };
    let th = open("thermo")?;
    let (mu, seed, step, t) = (
        th.f64("mu")?,
        th.u64("seed")?,
        th.u64("step")?,
        th.f64("t")?,
    );
    let (temp, kurt, res) = (
        th.f64("temperature")?,
        th.f64("kurtosis")?,
        th.f64("residual")?,
    );
    let (ek, ep, w, taken) = (
        th.f64("e_kin")?,
        th.f64("e_pot")?,
        th.f64("w_friction")?,
        th.u64("n_steps")?,
    );
    let mut e0: BTreeMap<(u64, u64), f64> = BTreeMap::new();
    for k in 0..th.n_rows() {
        let m = mu[k].to_bits();
        let q = e.quantities.entry(m).or_default();
        if t[k] > 0.0 {
            q.entry("temperature")
                .or_default()
                .entry(seed[k])
                .or_default()
                .insert(step[k], temp[k]);
            q.entry("kurtosis")
                .or_default()
                .entry(seed[k])
                .or_default()
                .insert(step[k], kurt[k]);
        }
        e.times.insert(step[k], t[k]);
        let e0 = *e0
            .entry((m, seed[k]))
            .or_insert(ek[k] + ep[k] + w[k] - res[k]);
        let run = e
            .runs
            .entry(m)
            .or_default()
            .entry(seed[k])
            .or_insert((0.0, 0));
        run.0 = run.0.max(res[k].abs() / e0.abs());
        run.1 = run.1.max(taken[k]);
    }
    let le = open("lengths")?;
    let (mu, seed, step, t) = (
        le.f64("mu")?,
        le.u64("seed")?,
        le.u64("step")?,
        le.f64("t")?,
    );
    for name in LENGTHS.into_iter().filter(|n| le.has_column(n)) {
        let lv = le.f64(name)?;
        for k in 0..le.n_rows() {
            if t[k] > 0.0 && lv[k].is_finite() {
                e.quantities
                    .entry(mu[k].to_bits())
                    .or_default()
                    .entry(name)
                    .or_default()
                    .entry(seed[k])
                    .or_default()
                    .insert(step[k], lv[k]);
                e.times.insert(step[k], t[k]);
            }
        }
    }
    let sc = open("scaling")?;
    let (q, mu, v, err) = (
        sc.str("quantity")?,
        sc.f64("mu")?,
        sc.f64("value")?,
        sc.f64("error")?,
    );
    for k in 0..sc.n_rows() {
        if q[k] == "alpha" {
            e.alpha.insert(mu[k].to_bits(), (v[k], err[k]));
        }
    }
    Ok(e)
}

/// Values of every seed at `step`, if every seed has one.
fn at(by_seed: &BySeed, step: u64) -> Option<Vec<f64>> {
    by_seed.values().map(|s| s.get(&step).copied()).collect()
}

/// The steps of `by_seed` (of its first seed) nearest to 5 log-spaced
/// times a decade from t = 0.1.
fn log_steps(by_seed: &BySeed, times: &BTreeMap<u64, f64>) -> Vec<u64> {
    let Some(first) = by_seed.values().next() else {
        return Vec::new();
    };
    let steps: Vec<(u64, f64)> = first.keys().map(|&s| (s, times[&s])).collect();
    let Some(&(_, t_last)) = steps.last() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut k = -5;
    loop {
        let target = 10f64.powf(k as f64 / 5.0);
        if target > t_last * 1.0001 {
            break;
        }
        let best = steps.iter().min_by(|a, b| {
            (a.1.ln() - target.ln())
                .abs()
                .total_cmp(&(b.1.ln() - target.ln()).abs())
        });
        if let Some(&(s, _)) = best
            && out.last() != Some(&s)
        {
            out.push(s);
        }
        k += 1;
    }
    out
}

struct Row {
    mu: f64,
    quantity: &'static str,
    t: f64,
    step: u64,
    w: Welch,
    /// When both ensembles have the same seeds (shared initial states).
    pair: Option<Paired>,
}

pub fn run(a: &Path, b: &Path, out: Option<PathBuf>, ui: Ui) -> Result<()> {
    let (pa, pb) = (pipeline::load(a)?, pipeline::load(b)?);
    for (key, va, vb) in [
        ("protocol.dt", pa.protocol.dt, pb.protocol.dt),
        ("protocol.t_relax", pa.protocol.t_relax, pb.protocol.t_relax),
    ] {
        if va != vb {
            bail!(
                "{} and {}: `{key}` is {va} in one and {vb} in the other; times match only on a \
                 common base step",
                a.display(),
                b.display()
            );
        }
    }
    let (ea, eb) = (read(&pa)?, read(&pb)?);
    // Members with the same md entry share their trajectory: the two
    // ensembles are then not independent, and only the paired tests hold.
    let (ma, mb) = (
        crate::cache::plan::members(&pa)?,
        crate::cache::plan::members(&pb)?,
    );
    let md_a: std::collections::BTreeSet<&str> = ma
        .iter()
        .map(|m| m.key(crate::cache::plan::Stage::Md))
        .collect();
    let shared = mb
        .iter()
        .filter(|m| md_a.contains(m.key(crate::cache::plan::Stage::Md)))
        .count();
    let differ = differing_keys(&pa, &pb, &ma, &mb);
    let out = out.unwrap_or_else(|| {
        pa.data
            .join("results")
            .join(format!("compare-{}-{}", ea.name, eb.name))
    });
    let rows = compare_rows(&ea, &eb)?;
    if rows.is_empty() {
        bail!(
            "{} and {}: no mu and time in common to compare",
            a.display(),
            b.display()
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    write_table(&rows, &ea, &eb, &out)?;
    let text = summary(&ea, &eb, &rows, &differ, shared);
    figure(&out.join("compare.png"), &rows, &ea.name, &eb.name)?;
    grancool_io::atomic_write(&out.join("compare.txt"), |mut w| {
        std::io::Write::write_all(&mut w, text.as_bytes())
    })?;
    if !ui.quiet {
        crate::term::ui::out(&text);
    }
    ui.say(format!("comparison in {}", out.display()));
    Ok(())
}

/// Every quantity at every time both ensembles have, per μ: Welch's test,
/// and the paired one where the seeds agree.
fn compare_rows(ea: &Ensemble, eb: &Ensemble) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for (&mu_bits, qa) in &ea.quantities {
        let Some(qb) = eb.quantities.get(&mu_bits) else {
            continue;
        };
        let mu = f64::from_bits(mu_bits);
        for quantity in QUANTITIES {
            let (Some(sa), Some(sb)) = (qa.get(quantity), qb.get(quantity)) else {
                continue;
            };
            let steps: Vec<u64> = if quantity.starts_with("l_") {
                sa.values()
                    .next()
                    .map(|s| s.keys().copied().collect())
                    .unwrap_or_default()
            } else {
                log_steps(sa, &ea.times)
            };
            for step in steps {
                let (Some(xa), Some(xb)) = (at(sa, step), at(sb, step)) else {
                    continue;
                };
                let w = welch(&xa, &xb).with_context(|| {
                    format!("{quantity} at t = {} (mu = {mu})", ea.times[&step])
                })?;
                let same_seeds = sa.keys().eq(sb.keys());
                let pair = if same_seeds {
                    Some(paired(&xa, &xb).with_context(|| {
                        format!("{quantity} at t = {} (mu = {mu})", ea.times[&step])
                    })?)
                } else {
                    None
                };
                rows.push(Row {
                    mu,
                    quantity,
                    t: ea.times[&step],
                    step,
                    w,
                    pair,
                });
            }
        }
    }
    Ok(rows)
}

/// `compare.parquet` (schema `compare/1`).
fn write_table(rows: &[Row], ea: &Ensemble, eb: &Ensemble, out: &Path) -> Result<()> {
    let f = |g: fn(&Row) -> f64| Column::F64(rows.iter().map(g).collect());
    let u = |g: fn(&Row) -> u64| Column::U64(rows.iter().map(g).collect());
    let mut t = Table::new()
        .with("mu", f(|r| r.mu))
        .with(
            "quantity",
            Column::Str(rows.iter().map(|r| r.quantity.to_string()).collect()),
        )
        .with("t", f(|r| r.t))
        .with("step", u(|r| r.step))
        .with("mean_a", f(|r| r.w.a.mean))
        .with("err_a", f(|r| r.w.a.err))
        .with("n_a", u(|r| r.w.a.n as u64))
        .with("mean_b", f(|r| r.w.b.mean))
        .with("err_b", f(|r| r.w.b.err))
        .with("n_b", u(|r| r.w.b.n as u64))
        .with("z", f(|r| r.w.z))
        .with("df", f(|r| r.w.df))
        .with("p", f(|r| r.w.p))
        .with("z_paired", f(|r| r.pair.map_or(f64::NAN, |p| p.z)))
        .with("p_paired", f(|r| r.pair.map_or(f64::NAN, |p| p.p)));
    t.set_meta("grancool.schema", "compare/1");
    t.set_meta("a", &ea.name);
    t.set_meta("b", &eb.name);
    t.write(&out.join("compare.parquet"))?;
    Ok(())
}

/// The comparison in words: the keys that differ, the steps and
/// residuals, each quantity's largest differences, α.
fn summary(
    ea: &Ensemble,
    eb: &Ensemble,
    rows: &[Row],
    differ: &[(String, String, String)],
    shared: usize,
) -> String {
    let mut text = format!("compare a = {} with b = {}\n", ea.name, eb.name);
    if differ.is_empty() {
        text += "the two pipelines differ in no key of their stages\n";
    } else {
        text += "keys that differ (a -> b):\n";
        for (k, va, vb) in differ {
            text += &format!("  {k}: {va} -> {vb}\n");
        }
    }
    if shared > 0 {
        text += &format!(
            "{shared} members of b share their md entry (the same trajectory) with a member of a: \
             the ensembles are not independent, so only the paired tests are reported\n"
        );
    }
    for (&mu_bits, runs_a) in &ea.runs {
        let mu = f64::from_bits(mu_bits);
        let Some(runs_b) = eb.runs.get(&mu_bits) else {
            continue;
        };
        let mean = |r: &BTreeMap<u64, (f64, u64)>, g: fn(&(f64, u64)) -> f64| {
            r.values().map(g).sum::<f64>() / r.len() as f64
        };
        let worst = |r: &BTreeMap<u64, (f64, u64)>| r.values().map(|v| v.0).fold(0.0, f64::max);
        text += &format!(
            "mu = {mu}: integration steps per run a {:.0}, b {:.0} (b/a = {:.3}); worst energy \
             residual / E0 a {:.2e}, b {:.2e} (b/a = {:.2})\n",
            mean(runs_a, |v| v.1 as f64),
            mean(runs_b, |v| v.1 as f64),
            mean(runs_b, |v| v.1 as f64) / mean(runs_a, |v| v.1 as f64),
            worst(runs_a),
            worst(runs_b),
            worst(runs_b) / worst(runs_a)
        );
        for quantity in QUANTITIES {
            let rs: Vec<&Row> = rows
                .iter()
                .filter(|r| r.quantity == quantity && r.mu.to_bits() == mu_bits)
                .collect();
            let Some(max) = rs.iter().max_by(|x, y| x.w.z.abs().total_cmp(&y.w.z.abs())) else {
                continue;
            };
            let below = rs.iter().filter(|r| r.w.p < 0.05).count();
            if shared == 0 {
                text += &format!(
                    "  {quantity}: {} times, largest |difference| {:.2} errors (t = {:.3}), \
                     {below} with p < 0.05 (chance alone: {:.1})\n",
                    rs.len(),
                    max.w.z.abs(),
                    max.t,
                    0.05 * rs.len() as f64
                );
            } else {
                text += &format!("  {quantity}: {} times\n", rs.len());
            }
            let pairs: Vec<(&Row, Paired)> =
                rs.iter().filter_map(|r| r.pair.map(|p| (*r, p))).collect();
            if let Some((r, p)) = pairs
                .iter()
                .max_by(|x, y| x.1.z.abs().total_cmp(&y.1.z.abs()))
            {
                let below = pairs.iter().filter(|x| x.1.p < 0.05).count();
                text += &format!(
                    "    paired by seed: largest |mean difference| {:.2} of its error (t = {:.3}), \
                     {below} with p < 0.05\n",
                    p.z.abs(),
                    r.t
                );
            }
        }
        if let (Some(&(va, sa)), Some(&(vb, sb))) = (ea.alpha.get(&mu_bits), eb.alpha.get(&mu_bits))
        {
            if shared == 0 {
                text += &format!(
                    "  alpha: a {va:.3} ± {sa:.3}, b {vb:.3} ± {sb:.3}, difference {:.2} errors\n",
                    (vb - va) / (sa * sa + sb * sb).sqrt()
                );
            } else {
                text += &format!(
                    "  alpha: a {va:.3} ± {sa:.3}, b {vb:.3} ± {sb:.3}, difference {:.3} (the \
                     errors are not independent: shared trajectories)\n",
                    vb - va
                );
            }
        }
    }
    text
}

/// Every stage parameter (of each pipeline's first member) and analysis
/// key whose value differs, as (key, a, b); a key one of them lacks shows
/// as "-".
fn differing_keys(
    pa: &pipeline::Pipeline,
    pb: &pipeline::Pipeline,
    ma: &[crate::cache::plan::Member],
    mb: &[crate::cache::plan::Member],
) -> Vec<(String, String, String)> {
    let params = |p: &pipeline::Pipeline, m: Option<&crate::cache::plan::Member>| {
        let mut v: BTreeMap<String, String> = BTreeMap::new();
        if let Some(m) = m {
            for s in crate::cache::plan::Stage::MEMBER {
                v.extend(crate::cache::plan::own_params(p, m, s));
            }
        }
        v.extend(crate::cache::plan::scale_params(p));
        // The ensembles' lists, not the first members' own mu and seed.
        v.insert("ensemble.mu".into(), format!("{:?}", p.ensemble.mu));
        v.insert("ensemble.seeds".into(), format!("{:?}", p.ensemble.seeds));
        v
    };
    let (a, b) = (params(pa, ma.first()), params(pb, mb.first()));
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter_map(|k| {
            let (va, vb) = (a.get(k), b.get(k));
            (va != vb).then(|| {
                (
                    k.clone(),
                    va.cloned().unwrap_or_else(|| "-".into()),
                    vb.cloned().unwrap_or_else(|| "-".into()),
                )
            })
        })
        .collect()
}

fn figure(path: &Path, rows: &[Row], a: &str, b: &str) -> Result<()> {
    use grancool_report::{Chart, Series};
    let series = |quantity: &str| -> Vec<Series> {
        let mut out = Vec::new();
        for (name, pick) in [(a, 0), (b, 1)] {
            let name = format!("{name} {quantity}");
            let rs: Vec<&Row> = rows.iter().filter(|r| r.quantity == quantity).collect();
            let m = |r: &Row| if pick == 0 { r.w.a } else { r.w.b };
            out.push(Series {
                label: name,
                points: rs.iter().map(|r| (r.t, m(r).mean)).collect(),
                errors: rs.iter().map(|r| m(r).err).collect(),
                ..Default::default()
            });
        }
        out
    };
    let st = series("temperature");
    let sl = [series("l_v"), series("l_v_norm")].concat();
    let top = Chart {
        title: "temperature, both ensembles (mean ± standard error)",
        x_label: "t (R1 √(m / T0))",
        y_label: "T / T0",
        log_x: true,
        log_y: true,
        series: &st,
        lines: &[],
        join: true,
        ..Default::default()
    };
    let bottom = Chart {
        title: "L_v (C = 1/2) and L_v,norm (C / A = 1/2), both ensembles",
        x_label: "t (R1 √(m / T0))",
        y_label: "L / R1",
        log_x: true,
        log_y: true,
        series: &sl,
        lines: &[],
        join: true,
        ..Default::default()
    };
    grancool_report::chart_pair(path, &top, &bottom)?;
    // The differences in units of their combined standard error (Welch's
    // t), with the band of two errors.
    let diff: Vec<Series> = QUANTITIES
        .iter()
        .map(|q| Series {
            label: q.to_string(),
            points: rows
                .iter()
                .filter(|r| r.quantity == *q && r.w.z.is_finite())
                .map(|r| (r.t, r.w.z))
                .collect(),
            ..Default::default()
        })
        .collect();
    grancool_report::chart(
        &path.with_file_name("compare_diff.png"),
        &Chart {
            title: &format!("({b} - {a}) in units of the combined standard error"),
            x_label: "t (R1 √(m / T0))",
            y_label: "difference / combined standard error",
            log_x: true,
            series: &diff,
            bands: &[grancool_report::Band::Y(
                -2.0,
                2.0,
                "within two errors".into(),
            )],
            join: true,
            y_span: Some((-2.5, 2.5)),
            ..Default::default()
        },
    )?;
    Ok(())
}
