//! `grancool report PIPELINE.yaml`: figures (PNG), `report.md` and
//! `index.html` under `<data>/results/<name>/report/`, from the results
//! tables and the cached snapshots and grids of the first member.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::formats::scaling::read_rows;
use anyhow::{Context, Result};
use grancool_io::Table;
use grancool_report::{
    Band, Cell, Chart, Layer, PowerLine, Series, chart, chart_pair, density_slices, velocity_field,
};
use grancool_scaling::analysis::{AnalysisParams, Row};
use grancool_scaling::quantity::Quantity;

use crate::cache::plan::{Stage, members, scale_key};
use crate::cache::store::{Cache, Entry, sorted_files, stage_seconds};
use crate::file::config::{self as pipeline, Pipeline};
use crate::results::publish::Inputs;
use crate::term::ui::Ui;

struct Fig {
    file: &'static str,
    caption: String,
}

/// The ensemble's friction coefficients, ascending: from the plan. The
/// tables' `mu` column, which publish writes from each member's plan value,
/// is only the key that picks a member's rows (bit-equal by construction).
fn plan_mus(p: &Pipeline) -> Vec<f64> {
    let mut mus = p.ensemble.mu.clone();
    mus.sort_by(f64::total_cmp);
    mus
}

fn headline(rows: &[Row], q: Quantity, mu: f64) -> Option<(f64, f64, String)> {
    rows.iter()
        .find(|r| r.quantity == q && r.mu == mu)
        .map(|r| {
            (
                r.value,
                r.error,
                if r.value.is_nan() {
                    r.note.clone()
                } else if r.note.is_empty() {
                    r.method.clone()
                } else {
                    format!("{}; {}", r.method, r.note)
                },
            )
        })
}

/// Draws every figure and writes the report; returns the report folder.
/// `root`: the results folder to read and write (the live one, or the one
/// the pipeline is building).
pub(crate) fn report(
    p: &Pipeline,
    yaml: &Path,
    n: usize,
    root: &Path,
    inputs: &Inputs,
    ui: Ui,
) -> Result<PathBuf> {
    let res = pipeline::results_dir_at(root, p, n);
    let out = res.join("report");
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let read = |n: &str| Table::read(&res.join(format!("{n}.parquet")));
    let lengths = read("lengths_mean")?;
    let corr = read("correlation_mean")?;
    let strc = read("structure_mean")?;
    let thermo = read("thermo")?;
    let scaling = read("scaling")?;
    let rows = read_rows(&scaling)?;
    let mut figs: Vec<Fig> = Vec::new();
    let mus = plan_mus(p);
    // Snapshots and grids of the first member; the box and the cell side.
    let Some(first) = inputs.members.first() else {
        anyhow::bail!("{}: no member has n = {n}", yaml.display());
    };
    for dir in [&first.md, &first.coarse] {
        if !dir.join("manifest.txt").exists() {
            anyhow::bail!(
                "{}: {} of {} is not in the cache (the report draws its snapshots and grids); \
                 run the pipeline first",
                yaml.display(),
                dir.display(),
                first.label
            );
        }
    }
    let md_dir = &first.md;
    let snaps = sorted_files(md_dir, "snap_")?;
    let l_box = match snaps.first() {
        Some(s) => grancool_io::read_snapshot(s)?.1.simbox.l,
        None => f64::NAN,
    };
    let m_cells = read("lengths")?.u64("m")?.first().copied().unwrap_or(0);
    let cell = l_box / m_cells as f64;
    let window = rows
        .iter()
        .find(|r| r.quantity == Quantity::Alpha)
        .map_or((0.0, f64::INFINITY), |r| r.window);

    fig_growth(&out, &lengths, (&rows, window, cell), &mus, &mut figs)?;
    fig_effective_exponent(&out, &lengths, &rows, &mus, &mut figs)?;
    fig_collapse(
        &out,
        [&lengths, &corr, &strc],
        (&rows, cell),
        &mus,
        &mut figs,
    )?;

    fig_cooling(&out, &thermo, &rows, &mus, &mut figs)?;
    fig_snapshots(&out, &snaps, (l_box, cell), &mut figs)?;
    fig_velocity_layers(&out, &first.coarse, &mut figs)?;

    write_page(
        p,
        (yaml, n, inputs),
        &out,
        &figs,
        (&rows, &mus, l_box, m_cells),
        &lengths,
        ui,
    )?;
    Ok(out)
}

/// `report.md` and `index.html`: the headline, the notes, the figures,
/// every number and what was run, in reading order.
fn write_page(
    p: &Pipeline,
    (yaml, n, inputs): (&Path, usize, &Inputs),
    out: &Path,
    figs: &[Fig],
    (rows, mus, l_box, m_cells): (&[Row], &[f64], f64, u64),
    lengths: &Table,
    ui: Ui,
) -> Result<()> {
    let (lt, lmu, lm) = (
        lengths.f64("t")?,
        lengths.f64("mu")?,
        lengths.f64("l_v_mean")?,
    );
    // report.md and index.html.
    // Sections, assembled below in reading order: headline, notes,
    // figures, every number, what was run.
    let setup = what_was_run(yaml, inputs)?;
    let mut head = String::new();
    if pipeline::sizes(p).len() > 1 {
        writeln!(head, "# grancool report: {}, N = {n}\n", p.name)?;
    } else {
        writeln!(head, "# grancool report: {}\n", p.name)?;
    }
    let cell = l_box / m_cells as f64;
    writeln!(head, "{}\n", facts(p, n, l_box, m_cells, cell, mus))?;
    writeln!(head, "## Verdict: does L_v grow as t^(1/3)?\n")?;
    writeln!(head, "{}\n", verdict_section(rows, mus, &p.analysis))?;
    head += &headline_table(rows, mus)?;
    let mut md = String::new();
    writeln!(md, "\n## Every number\n")?;
    writeln!(
        md,
        "| μ | quantity | value | error | paper / ideal | method |\n|---|---|---|---|---|---|"
    )?;
    let mut warnings = Vec::new();
    for &mu in mus {
        for (q, refv) in [
            (Quantity::Alpha, "1/3"),
            (Quantity::AlphaOf("l_v_norm"), "1/3"),
            (Quantity::AlphaOf("l_vm"), "1/3"),
            (Quantity::AlphaOf("l_vm_norm"), "1/3"),
            (Quantity::AlphaOf("l_v_zero"), "1/3"),
            (Quantity::AlphaOf("l_v_int"), "1/3"),
            (Quantity::AlphaOf("l_v_k"), "1/3"),
            (Quantity::AlphaAuto("l_v"), "1/3"),
            (Quantity::AlphaAuto("l_v_norm"), "1/3"),
            (Quantity::AlphaOffset("l_v"), "1/3"),
            (Quantity::AlphaOffset("l_v_norm"), "1/3"),
            (Quantity::AlphaSpread, "0"),
            (Quantity::AlphaCollapse, "1/3"),
            (Quantity::PorodExponent, "-6"),
            (Quantity::CollapseC, "about 1"),
            (Quantity::CollapseS, "about 1"),
            (Quantity::HaffTau, "-"),
            (Quantity::HaffTLeave, "-"),
        ] {
            if let Some((v, e, m)) = headline(rows, q, mu) {
                let fmt = |x: f64| {
                    if x.is_finite() {
                        format!("{x:.4}")
                    } else {
                        "-".into()
                    }
                };
                writeln!(
                    md,
                    "| {mu} | {q} | {} | {} | {refv} | {} |",
                    fmt(v),
                    fmt(e),
                    m.replace('|', "\\|")
                )?;
                if v.is_nan() && q != Quantity::HaffTLeave {
                    let how = rows
                        .iter()
                        .find(|r| r.quantity == q && r.mu == mu)
                        .map_or("not computed".to_string(), |r| r.method.clone());
                    warnings.push(format!("μ = {mu}: {q} {how}: {m}"));
                }
                if q == Quantity::AlphaSpread && m.contains("disagree") {
                    warnings.push(format!(
                        "μ = {mu}: the length estimators' growth exponents span {v:.3} ({}); the \
                         growth is not yet one scaling regime at this size and time",
                        m.split("; ").nth(1).unwrap_or("")
                    ));
                }
            }
        }
        let ls: Vec<f64> = (0..lt.len())
            .filter(|&k| lmu[k] == mu && lt[k] > 0.0 && lm[k].is_finite())
            .map(|k| lm[k])
            .collect();
        if let (Some(a), Some(b)) = (ls.first(), ls.last()) {
            if b / a < 3.0 {
                warnings.push(format!(
                    "μ = {mu}: L_v grew only {:.1}-fold; too short a run to pin an exponent",
                    b / a
                ));
            }
            if *b > l_box / 4.0 {
                warnings.push(format!("μ = {mu}: L_v = {b:.2} exceeds L/4 = {:.2}: the box limits the late-time growth", l_box / 4.0));
            }
        }
        let nr = rows.iter().find(|r| r.mu == mu).map_or(0, |r| r.n_runs);
        if nr < 5 {
            warnings.push(format!("μ = {mu}: {nr} runs; error bars from so few runs are rough and collapse measures use their spread"));
        }
    }
    writeln!(head, "\n## Notes\n")?;
    if warnings.is_empty() {
        writeln!(head, "None.")?;
    }
    for w in &warnings {
        writeln!(head, "- {w}")?;
    }
    writeln!(head, "\n## Figures\n")?;
    for f in figs {
        // Scaled to the page; a click opens it at full size. The data charts
        // have a vector copy beside them.
        let svg = f.file.replace(".png", ".svg");
        let csv = f.file.replace(".png", ".csv");
        let mut vector = String::new();
        if out.join(&svg).exists() {
            vector += &format!(" Vector copy: [{svg}]({svg}).");
        }
        if out.join(&csv).exists() {
            vector += &format!(" Data drawn: [{csv}]({csv}).");
        }
        writeln!(
            head,
            "[![{}]({})]({})\n\n{}{vector}\n",
            f.file, f.file, f.file, f.caption
        )?;
    }
    let md = format!("{head}{md}\n{setup}");
    grancool_io::atomic_write(&out.join("report.md"), |mut w| {
        std::io::Write::write_all(&mut w, md.as_bytes())
    })?;
    let html = html_page(&format!("grancool report: {}", p.name), &md);
    grancool_io::atomic_write(&out.join("index.html"), |mut w| {
        std::io::Write::write_all(&mut w, html.as_bytes())
    })?;
    ui.say(format!(
        "report: {} ({} figures)",
        crate::results::publish::shown_result(&out.join("report.md")),
        figs.len()
    ));
    Ok(())
}

/// The page's last section: each member's stages with their seconds, and
/// the pipeline file.
fn what_was_run(yaml: &Path, inputs: &Inputs) -> Result<String> {
    let mut setup = String::new();
    writeln!(setup, "## What was run\n")?;
    writeln!(setup, "| member | stage | seconds |\n|---|---|---|")?;
    for m in &inputs.members {
        for (s, dir) in Stage::MEMBER
            .iter()
            .zip([&m.init, &m.md, &m.coarse, &m.correlate])
        {
            let secs = stage_seconds(dir).map_or("?".into(), |v| format!("{v:.1}"));
            writeln!(setup, "| {} | {s} | {secs} |", m.label)?;
        }
    }
    writeln!(
        setup,
        "\nPipeline file `{}`:\n\n```yaml\n{}```\n",
        yaml.display(),
        std::fs::read_to_string(yaml).unwrap_or_default()
    )?;
    Ok(setup)
}

/// A row's value with its error, else its method (why it has none).
fn value_or_why(rows: &[Row], q: Quantity, mu: f64) -> String {
    match headline(rows, q, mu) {
        Some((v, e, _)) if v.is_finite() && e.is_finite() => format!("{v:.3} ± {e:.3}"),
        Some((v, _, _)) if v.is_finite() => format!("{v:.3}"),
        Some(_) => rows
            .iter()
            .find(|r| r.quantity == q && r.mu == mu)
            .map_or("-".into(), |r| r.method.clone()),
        None => "-".into(),
    }
}

/// The headline table: one row a μ, the verdict's numbers (the late
/// windows') with the paper's beside; every other fit in the table of fits.
fn headline_table(rows: &[Row], mus: &[f64]) -> Result<String> {
    let mut head = String::new();
    writeln!(
        head,
        "## Headline
"
    )?;
    writeln!(
        head,
        "| μ | growth exponent of L_v (C = 1/2), late window | of L_v,norm (C/A = 1/2), late window | spread over estimators | Porod exponent | collapse of C | Haff tau |\n|---|---|---|---|---|---|---|"
    )?;
    // The late window's fit with its window, else the verdict's word on it.
    let late = |col: &'static str, mu: f64| {
        let q = Quantity::AlphaLate(col);
        match rows.iter().find(|r| r.quantity == q && r.mu == mu) {
            Some(r) if r.value.is_finite() => format!(
                "{} (t = {:.0}-{:.0})",
                value_or_why(rows, q, mu),
                r.window.0,
                r.window.1
            ),
            _ => rows
                .iter()
                .find(|r| r.quantity == Quantity::Verdict(col) && r.mu == mu)
                .map_or_else(|| value_or_why(rows, q, mu), |r| r.method.clone()),
        }
    };
    for &mu in mus {
        writeln!(
            head,
            "| {mu} | {} (paper: 1/3) | {} | {} | {} (paper: -6) | {} (ideal: about 1) | {} |",
            late("l_v", mu),
            late("l_v_norm", mu),
            value_or_why(rows, Quantity::AlphaSpread, mu),
            value_or_why(rows, Quantity::PorodExponent, mu),
            value_or_why(rows, Quantity::CollapseC, mu),
            value_or_why(rows, Quantity::HaffTau, mu)
        )?;
    }
    writeln!(
        head,
        "\n### Fits by window\n\nThe same power law L = A t^α over each window; only the late window answers the question (the headline).\n\n| μ | length | window | t from | t to | α |\n|---|---|---|---|---|---|"
    )?;
    for &mu in mus {
        for (col, words) in ["l_v", "l_v_norm"].map(|c| (c, grancool_core::estimator::words(c))) {
            let configured = if col == "l_v" {
                Quantity::Alpha
            } else {
                Quantity::AlphaOf("l_v_norm")
            };
            for (q, which) in [
                (Quantity::AlphaLate(col), "late (the verdict's)"),
                (Quantity::AlphaAuto(col), "from the data"),
                (configured, "configured (analysis.window)"),
            ] {
                let Some(r) = rows.iter().find(|r| r.quantity == q && r.mu == mu) else {
                    continue;
                };
                let (from, to) = if r.value.is_finite() {
                    (format!("{:.1}", r.window.0), format!("{:.1}", r.window.1))
                } else {
                    ("-".into(), "-".into())
                };
                writeln!(
                    head,
                    "| {mu} | {words} | {which} | {from} | {to} | {} |",
                    value_or_why(rows, q, mu)
                )?;
            }
        }
    }
    Ok(head)
}

/// Fig. 3: L_v(t) with its fits and t^(1/3) through it, the local exponent
/// below; Fig. 3b: the other length estimators of the first μ.
fn fig_growth(
    out: &Path,
    lengths: &Table,
    (rows, window, cell): (&[Row], (f64, f64), f64),
    mus: &[f64],
    figs: &mut Vec<Fig>,
) -> Result<()> {
    let (mut growth, lines, local) = growth_series(lengths, rows, mus, window)?;
    // The paper's L_v in Fig. 3 with its fits; the other estimators (of the
    // first mu) in Fig. 3b, each in its own colour.
    let others: Vec<Series> = growth.split_off(mus.len().min(growth.len()));
    let (lines_norm, lines): (Vec<PowerLine>, Vec<PowerLine>) = lines
        .into_iter()
        .partition(|l| l.label.starts_with("L_v,norm, t = "));
    let lines_norm: Vec<PowerLine> = lines_norm
        .into_iter()
        .map(|l| PowerLine {
            colour: Some(0),
            ..l
        })
        .collect();
    // The verdict's window, shaded in both panels (none where it is empty).
    let late: Vec<Band> = rows
        .iter()
        .find(|r| {
            r.quantity == Quantity::AlphaLate("l_v")
                && mus.first() == Some(&r.mu)
                && r.value.is_finite()
        })
        .map(|r| {
            Band::X(
                r.window.0,
                r.window.1,
                format!(
                    "late window t = {:.0}..{:.0} (the verdict's)",
                    r.window.0, r.window.1
                ),
            )
        })
        .into_iter()
        .collect();
    let mut growth_bands = late.clone();
    growth_bands.push(Band::Y(
        0.0,
        cell,
        format!("below one cell ({cell:.3}): unresolved"),
    ));
    chart_pair(
        &out.join("fig3_growth.png"),
        &Chart {
            title: "L_v (C = 1/2), ensemble mean ± standard error",
            x_label: "t (R1 √(m / T0))",
            y_label: "L_v / R1",
            log_x: true,
            log_y: true,
            series: &growth,
            lines: &lines,
            bands: &growth_bands,
            ..Default::default()
        },
        &Chart {
            title: "local exponents (± error over runs)",
            x_label: "t (R1 √(m / T0))",
            y_label: "exponent",
            log_x: true,
            series: &local,
            lines: &exponent_marks(),
            bands: &late,
            join: true,
            ..Default::default()
        },
    )?;
    figs.push(Fig { file: "fig3_growth.png", caption: "Fig. 3: L_v(t) (C = 1/2, the paper's) on log-log axes, ensemble means with standard errors; the verdict's power law over the late window (shaded, where the data have one; the report's headline number), the power law over the window from the data (in the series' colour), and t^(1/3) (the paper's law) drawn through the data where the late window starts (3 cells); the grey band is below one cell. Fits over other windows are in the table of fits. Below: the local exponents of L_v and of L_v,norm − L0 (L0 from the offset fit) with their errors over runs, and the exponents 1/3 (the paper's) and 1/4 as horizontal lines.".into() });
    if !others.is_empty() {
        chart(
            &out.join("fig3b_estimators.png"),
            &Chart {
                title: "the other length estimators, ensemble mean ± standard error",
                x_label: "t (R1 √(m / T0))",
                y_label: "L / R1",
                log_x: true,
                log_y: true,
                series: &others,
                lines: &lines_norm,
                bands: &growth_bands,
                ..Default::default()
            },
        )?;
        figs.push(Fig { file: "fig3b_estimators.png", caption: format!("Fig. 3b: for μ = {}, the other length estimators (amplitude-normalised, masked, first zero, integral, 2π/⟨k⟩) on log-log axes, ensemble means with standard errors, and the power law of L_v,norm over the window from the data; the shaded band is below one cell.", mus.first().copied().unwrap_or(f64::NAN)) });
    }

    Ok(())
}

/// Fig. 3's data: each μ's L_v(t) (then the other estimators of the first
/// μ), the power laws fitted and t^(1/3) through the data, and the local
/// exponents.
fn growth_series(
    lengths: &Table,
    rows: &[Row],
    mus: &[f64],
    window: (f64, f64),
) -> Result<(Vec<Series>, Vec<PowerLine>, Vec<Series>)> {
    // Fig. 3: L_v(t) with the fit and t^(1/3), local exponent below.
    let (lt, lmu, lm, le) = (
        lengths.f64("t")?,
        lengths.f64("mu")?,
        lengths.f64("l_v_mean")?,
        lengths.f64("l_v_err")?,
    );
    let mut growth = Vec::new();
    let mut lines = Vec::new();
    let mut local = Vec::new();
    for &mu in mus {
        let idx: Vec<usize> = (0..lt.len())
            .filter(|&k| lmu[k] == mu && lt[k] > 0.0)
            .collect();
        growth.push(Series {
            label: format!("L_v (C = 1/2), μ = {mu}"),
            points: idx.iter().map(|&k| (lt[k], lm[k])).collect(),
            errors: idx.iter().map(|&k| le[k]).collect(),
            ..Default::default()
        });
        local.push(Series {
            label: format!("d ln L_v / d ln t, μ = {mu}"),
            points: rows
                .iter()
                .filter(|r| r.quantity == Quantity::LocalAlpha && r.mu == mu)
                .map(|r| (r.window.0, r.value))
                .collect(),
            errors: rows
                .iter()
                .filter(|r| r.quantity == Quantity::LocalAlpha && r.mu == mu)
                .map(|r| r.error)
                .collect(),
            ..Default::default()
        });
        // The verdict's fit: the late window's power law, the one number
        // the report answers with.
        if let Some(r) = rows
            .iter()
            .find(|r| r.quantity == Quantity::AlphaLate("l_v") && r.mu == mu)
            .filter(|r| r.value.is_finite())
        {
            let inw: Vec<(f64, f64)> = idx
                .iter()
                .filter(|&&k| lt[k] >= r.window.0 && lt[k] <= r.window.1 && lm[k] > 0.0)
                .map(|&k| (lt[k], lm[k]))
                .collect();
            lines.push(PowerLine {
                label: format!(
                    "verdict's fit of L_v, μ = {mu}, late window t = {:.0}-{:.0}: α = {:.3} ± {:.3}",
                    r.window.0, r.window.1, r.value, r.error
                ),
                prefactor: prefactor_through(&inw, r.value),
                exponent: r.value,
                x_range: Some(r.window),
                ..Default::default()
            });
        }
    }
    // The other length estimators of the first mu: where they disagree,
    // the growth is not yet a scaling regime.
    if let Some(&mu) = mus.first() {
        for (col, label) in ["l_v_norm", "l_vm", "l_v_zero", "l_v_int", "l_v_k"]
            .map(|c| (c, grancool_core::estimator::words(c)))
        {
            let (Ok(m), Ok(e)) = (
                lengths.f64(&format!("{col}_mean")),
                lengths.f64(&format!("{col}_err")),
            ) else {
                continue;
            };
            let idx: Vec<usize> = (0..lt.len())
                .filter(|&k| lmu[k] == mu && lt[k] > 0.0 && m[k].is_finite())
                .collect();
            growth.push(Series {
                label: format!("{label}, μ = {mu}"),
                points: idx.iter().map(|&k| (lt[k], m[k])).collect(),
                errors: idx.iter().map(|&k| e[k]).collect(),
                ..Default::default()
            });
        }
    }
    first_mu_extras(lengths, rows, mus, (&mut lines, &mut local))?;
    // t^(1/3) through the paper's L_v where its late window starts (else
    // where the fit window does), drawn from there on.
    let start = rows
        .iter()
        .find(|r| r.quantity == Quantity::AlphaLate("l_v") && r.value.is_finite())
        .map_or(window.0, |r| r.window.0);
    let through = growth.first().and_then(|s| {
        s.points
            .iter()
            .filter(|p| p.0 > 0.0 && p.1 > 0.0)
            .min_by(|a, b| {
                (a.0.ln() - start.ln())
                    .abs()
                    .total_cmp(&(b.0.ln() - start.ln()).abs())
            })
            .copied()
    });
    if let Some((t0, l0)) = through {
        lines.push(PowerLine {
            label: format!("t^(1/3) (the paper's law) through L_v at t = {t0:.3}"),
            prefactor: l0 / t0.powf(1.0 / 3.0),
            exponent: 1.0 / 3.0,
            x_range: Some((t0, f64::INFINITY)),
            ..Default::default()
        });
    }
    Ok((growth, lines, local))
}

/// The prefactor A of A t^alpha through points (t, L) in the least-squares
/// sense of ln L (1 without points).
fn prefactor_through(points: &[(f64, f64)], alpha: f64) -> f64 {
    (points
        .iter()
        .map(|&(t, l)| l.ln() - alpha * t.ln())
        .sum::<f64>()
        / points.len().max(1) as f64)
        .exp()
}

/// For the first μ: the local exponent of L_v,norm − L0 (into `local`),
/// and the power laws over the windows from the data, in their series'
/// colours (into `lines`).
fn first_mu_extras(
    lengths: &Table,
    rows: &[Row],
    mus: &[f64],
    (lines, local): (&mut Vec<PowerLine>, &mut Vec<Series>),
) -> Result<()> {
    let (lt, lmu) = (lengths.f64("t")?, lengths.f64("mu")?);
    // For the first mu: the local exponent of L_v,norm - L0 below, and the
    // power laws over the windows from the data, in their series' colours.
    if let Some(&mu) = mus.first() {
        let rs: Vec<&Row> = rows
            .iter()
            .filter(|r| r.quantity == Quantity::LocalAlphaOffsetLvNorm && r.mu == mu)
            .collect();
        if !rs.is_empty() {
            local.push(Series {
                label: format!("d ln(L_v,norm − L0) / d ln t, μ = {mu}"),
                points: rs.iter().map(|r| (r.window.0, r.value)).collect(),
                errors: rs.iter().map(|r| r.error).collect(),
                line_only: false,
            });
        }
        for (q, col, colour, words) in [
            (Quantity::AlphaAuto("l_v"), "l_v_mean", 0, "L_v"),
            (
                Quantity::AlphaAuto("l_v_norm"),
                "l_v_norm_mean",
                mus.len(),
                "L_v,norm",
            ),
        ] {
            let (Some(r), Ok(m)) = (
                rows.iter()
                    .find(|r| r.quantity == q && r.mu == mu && r.value.is_finite()),
                lengths.f64(col),
            ) else {
                continue;
            };
            let inw: Vec<(f64, f64)> = (0..lt.len())
                .filter(|&k| {
                    lmu[k] == mu && lt[k] >= r.window.0 && lt[k] <= r.window.1 && m[k] > 0.0
                })
                .map(|k| (lt[k], m[k]))
                .collect();
            let a = prefactor_through(&inw, r.value);
            lines.push(PowerLine {
                label: format!(
                    "{words}, t = {:.1}-{:.1} (from the data): α = {:.3} ± {:.3}",
                    r.window.0, r.window.1, r.value, r.error
                ),
                prefactor: a,
                exponent: r.value,
                x_range: Some(r.window),
                colour: Some(colour),
            });
        }
    }
    Ok(())
}

/// Fig. 5: the effective exponent against 1 / L over each late window,
/// with its straight-line extrapolation to 1 / L = 0.
fn fig_effective_exponent(
    out: &Path,
    lengths: &Table,
    rows: &[Row],
    mus: &[f64],
    figs: &mut Vec<Fig>,
) -> Result<()> {
    let (lt, lmu) = (lengths.f64("t")?, lengths.f64("mu")?);
    // Fig. 5: the effective exponent against 1 / L over each late window,
    // with its straight-line extrapolation to 1 / L = 0.
    let mut eff = Vec::new();
    let mut x_hi: f64 = 0.0;
    for &mu in mus {
        for (col, label) in [("l_v", "L_v"), ("l_v_norm", "L_v,norm")] {
            let late = rows
                .iter()
                .find(|r| r.mu == mu && r.quantity == Quantity::AlphaLate(col));
            let Some(late) = late.filter(|r| r.value.is_finite()) else {
                continue;
            };
            let Ok(m) = lengths.f64(&format!("{col}_mean")) else {
                continue;
            };
            let idx: Vec<usize> = (0..lt.len())
                .filter(|&k| {
                    lmu[k] == mu && lt[k] >= late.window.0 && lt[k] <= late.window.1 && m[k] > 0.0
                })
                .collect();
            let points: Vec<(f64, f64)> = idx
                .windows(2)
                .map(|w| {
                    let (a, b) = (w[0], w[1]);
                    (
                        (m[a] * m[b]).sqrt().recip(),
                        (m[b] / m[a]).ln() / (lt[b] / lt[a]).ln(),
                    )
                })
                .collect();
            x_hi = points.iter().map(|p| p.0).fold(x_hi, f64::max);
            eff.push(Series {
                label: format!("{label}, μ = {mu}"),
                points,
                ..Default::default()
            });
            let inf = rows
                .iter()
                .find(|r| r.mu == mu && r.quantity == Quantity::AlphaInf(col));
            let slope = rows
                .iter()
                .find(|r| r.mu == mu && r.quantity == Quantity::AlphaInfSlope(col));
            if let (Some(a), Some(b)) = (inf, slope)
                && a.value.is_finite()
                && b.value.is_finite()
            {
                let x1 = 1.1
                    * eff
                        .last()
                        .map_or(0.0, |s| s.points.iter().map(|p| p.0).fold(0.0, f64::max));
                eff.push(Series {
                    label: format!(
                        "{label}, μ = {mu}: extrapolated {:.3} ± {:.3}",
                        a.value, a.error
                    ),
                    points: vec![(0.0, a.value), (x1, a.value + b.value * x1)],
                    line_only: true,
                    ..Default::default()
                });
            }
        }
    }
    if !eff.is_empty() {
        let x1 = 1.15 * x_hi;
        eff.push(Series {
            label: "1/3 (the paper's exponent)".into(),
            points: vec![(0.0, 1.0 / 3.0), (x1, 1.0 / 3.0)],
            line_only: true,
            ..Default::default()
        });
        chart(
            &out.join("fig5_effective_exponent.png"),
            &Chart {
                title: "effective exponent against 1 / L over the late window",
                x_label: "1 / L (1 / R1)",
                y_label: "d ln L / d ln t",
                series: &eff,
                join: true,
                ..Default::default()
            },
        )?;
        figs.push(Fig { file: "fig5_effective_exponent.png", caption: "Fig. 5: the effective exponent d ln L / d ln t between successive snapshots of each length's late window (its ensemble mean from 3 cells to L / 5.5), against 1 / L at the pair's midpoint (arithmetic ensemble means), with the straight line fitted to the local exponents of the geometric ensemble mean and its value at 1 / L = 0 (the scaling table's alpha_inf rows), and 1/3.".into() });
    }

    Ok(())
}

/// Fig. 4: the collapse of C and of S at several times for the first μ,
/// with the Porod line where the tail is resolved.
fn fig_collapse(
    out: &Path,
    [lengths, corr, strc]: [&Table; 3],
    (rows, cell): (&[Row], f64),
    mus: &[f64],
    figs: &mut Vec<Fig>,
) -> Result<()> {
    let (lt, lmu, lm) = (
        lengths.f64("t")?,
        lengths.f64("mu")?,
        lengths.f64("l_v_mean")?,
    );
    // Fig. 4: collapse of C and S at several times for the first mu.
    let mu0 = mus.first().copied().unwrap_or(f64::NAN);
    let lmap: Vec<(f64, f64)> = (0..lt.len())
        .filter(|&k| lmu[k] == mu0 && lt[k] > 0.0 && lm[k].is_finite())
        .map(|k| (lt[k], lm[k]))
        .collect();
    let pick: Vec<(f64, f64)> = {
        let n = lmap.len();
        let want = 5.min(n);
        (0..want)
            .map(|i| {
                lmap[if want > 1 {
                    (n - 1) - (want - 1 - i) * ((n - 1) / (want - 1).max(1)).max(1)
                } else {
                    n - 1
                }
                .min(n - 1)]
            })
            .collect()
    };
    let curves = |t: &Table,
                  x: &str,
                  y: &str,
                  scale: &dyn Fn(f64, f64, f64) -> (f64, f64)|
     -> Result<Vec<Series>> {
        let (f, tt, mm, xx, yy, ee) = (
            t.str("field")?,
            t.f64("t")?,
            t.f64("mu")?,
            t.f64(x)?,
            t.f64(&format!("{y}_mean"))?,
            t.f64(&format!("{y}_err"))?,
        );
        Ok(pick
            .iter()
            .map(|&(ti, li)| {
                let idx: Vec<usize> = (0..t.n_rows())
                    .filter(|&k| f[k] == "velocity" && tt[k] == ti && mm[k] == mu0)
                    .collect();
                Series {
                    label: format!("t = {ti:.1}, L_v = {li:.2}"),
                    points: idx.iter().map(|&k| scale(xx[k], yy[k], li)).collect(),
                    // The error scales as the value does.
                    errors: idx
                        .iter()
                        .map(|&k| {
                            let (_, v) = scale(xx[k], yy[k], li);
                            if yy[k] == 0.0 {
                                f64::NAN
                            } else {
                                ee[k] * v / yy[k]
                            }
                        })
                        .collect(),
                    line_only: false,
                }
            })
            .collect())
    };
    let cs = curves(corr, "r", "c", &|r, c, l| (r / l, c))?;
    chart(
        &out.join("fig4a_collapse_c.png"),
        &Chart {
            title: &format!("C(r, t) against r / L_v (μ = {mu0}), mean ± error"),
            x_label: "r / L_v",
            y_label: "C",
            series: &cs,
            bands: &[Band::X(
                0.0,
                3.0,
                "collapse measured over r / L_v <= 3".into(),
            )],
            join: true,
            x_max: Some(4.0),
            ..Default::default()
        },
    )?;
    let ss: Vec<Series> = curves(strc, "k", "s", &|k, s, l| (k * l, s / l.powi(3)))?;
    let l_last = pick.last().map(|&(_, l)| l);
    let (pw, porod) = porod_lines(rows, mu0, ss.last(), l_last, cell);
    chart(
        &out.join("fig4b_collapse_s.png"),
        &Chart {
            title: &format!("S(k, t) L_v⁻³ against k L_v (μ = {mu0}), mean ± error"),
            x_label: "k L_v",
            y_label: "S / L_v³",
            log_x: true,
            log_y: true,
            series: &ss,
            lines: &porod,
            bands: &[Band::X(
                pw.0,
                pw.1,
                format!("Porod window k L_v = {}..{}", pw.0, pw.1),
            )],
            join: true,
            ..Default::default()
        },
    )?;
    figs.push(Fig {
        file: "fig4a_collapse_c.png",
        caption: "Fig. 4(a): the velocity correlation C against r / L_v at several times, ensemble mean with standard errors; the shaded range is where the collapse quality is measured.".into(),
    });
    figs.push(Fig { file: "fig4b_collapse_s.png", caption: "Fig. 4(b): S L_v⁻³ against k L_v on log-log axes with the k⁻⁶ (generalized Porod) line through the last time's data at the start of the Porod window and the fitted tail where it is resolved, both drawn over the range where the last time's tail is resolved (a decade above its large-k floor, k below π over a cell) inside the window.".into() });

    Ok(())
}

/// Fig. 4(b)'s lines: the Porod window, k⁻⁶ through the last time's point
/// nearest its start and the fitted tail, both over the range where that
/// tail is resolved.
fn porod_lines(
    rows: &[Row],
    mu0: f64,
    last: Option<&Series>,
    l_last: Option<f64>,
    cell: f64,
) -> ((f64, f64), Vec<PowerLine>) {
    // The k^-6 line through the last time's point nearest the start of the
    // Porod window.
    let pw = rows
        .iter()
        .find(|r| r.quantity == Quantity::PorodExponent && r.mu == mu0)
        .map_or((2.5, 10.0), |r| r.window);
    let anchor = last.and_then(|s| {
        s.points
            .iter()
            .filter(|p| p.0 > 0.0 && p.1 > 0.0)
            .min_by(|a, b| {
                (a.0.ln() - pw.0.ln())
                    .abs()
                    .total_cmp(&(b.0.ln() - pw.0.ln()).abs())
            })
            .copied()
    });
    // Where the last time's tail is resolved (a decade above its large-k
    // floor, k below π over a cell) inside the Porod window: the lines span
    // that range, the one the fit uses.
    let resolved = l_last.zip(last).and_then(|(l_last, s)| {
        let (x, y): (Vec<f64>, Vec<f64>) = s.points.iter().copied().unzip();
        let (keep, _) =
            grancool_scaling::porod_window(&x, &y, std::f64::consts::PI / cell * l_last);
        let xs: Vec<f64> = keep
            .into_iter()
            .map(|i| x[i])
            .filter(|v| (pw.0..=pw.1).contains(v))
            .collect();
        (xs.len() >= 2).then(|| {
            (
                xs.iter().copied().fold(f64::INFINITY, f64::min),
                xs.iter().copied().fold(0.0, f64::max),
            )
        })
    });
    let span = resolved.unwrap_or(pw);
    let mut porod: Vec<PowerLine> = Vec::new();
    if let Some((x, y)) = anchor {
        porod.push(PowerLine {
            label: "k⁻⁶ (generalized Porod)".into(),
            prefactor: y * x.powi(6),
            exponent: -6.0,
            x_range: Some(span),
            ..Default::default()
        });
        if let Some((slope, err, _)) =
            headline(rows, Quantity::PorodExponent, mu0).filter(|h| h.0.is_finite())
        {
            porod.push(PowerLine {
                label: format!("fitted tail: {slope:.2} ± {err:.2}"),
                prefactor: y * x.powf(-slope),
                exponent: slope,
                x_range: Some(span),
                ..Default::default()
            });
        }
    }
    (pw, porod)
}

/// The cooling figures: T(t) per run with the Haff law over its window,
/// and the energy-balance residual per run.
fn fig_cooling(
    out: &Path,
    thermo: &Table,
    rows: &[Row],
    mus: &[f64],
    figs: &mut Vec<Fig>,
) -> Result<()> {
    // Cooling: T(t) per member with the Haff fit; energy-balance residual.
    let (tt, tmu, tseed, temp, res, ek) = (
        thermo.f64("t")?,
        thermo.f64("mu")?,
        thermo.u64("seed")?,
        thermo.f64("temperature")?,
        thermo.f64("residual")?,
        thermo.f64("e_kin")?,
    );
    let mut members: Vec<(f64, u64)> = (0..tt.len()).map(|k| (tmu[k], tseed[k])).collect();
    members.dedup();
    let mut tser = Vec::new();
    let mut rser = Vec::new();
    for &(mu, seed) in &members {
        let idx: Vec<usize> = (0..tt.len())
            .filter(|&k| tmu[k] == mu && tseed[k] == seed)
            .collect();
        let e0 = idx.first().map_or(1.0, |&k| ek[k]);
        // Thin lines, one a run: markers of several runs hide each other.
        tser.push(Series {
            label: format!("run of seed {seed}, μ = {mu}"),
            points: idx
                .iter()
                .filter(|&&k| tt[k] > 0.0)
                .map(|&k| (tt[k], temp[k]))
                .step_by(5)
                .collect(),
            errors: vec![],
            line_only: true,
        });
        rser.push(Series {
            label: format!("run of seed {seed}, μ = {mu}"),
            points: idx
                .iter()
                .map(|&k| (tt[k], res[k] / e0))
                .step_by(5)
                .collect(),
            errors: vec![],
            ..Default::default()
        });
    }
    let t_pos: Vec<f64> = tt.iter().copied().filter(|&t| t > 0.0).collect();
    let (t_lo, t_hi) = (
        t_pos.iter().copied().fold(f64::INFINITY, f64::min),
        t_pos.iter().copied().fold(0.0, f64::max),
    );
    let mut haff_w = (0.0, 0.0);
    for &mu in mus {
        if let (Some((tau, _, _)), Some((t0, _, _))) = (
            headline(rows, Quantity::HaffTau, mu),
            headline(rows, Quantity::HaffT0, mu),
        ) && tau.is_finite()
            && t_lo < t_hi
        {
            haff_w = rows
                .iter()
                .find(|r| r.quantity == Quantity::HaffTau && r.mu == mu)
                .map_or(haff_w, |r| r.window);
            let pts: Vec<(f64, f64)> = (0..60)
                .map(|i| t_lo * (t_hi / t_lo).powf(i as f64 / 59.0))
                .map(|t| (t, t0 / (1.0 + t / tau).powi(2)))
                .collect();
            tser.push(Series {
                label: format!("Haff law, μ = {mu}: τ = {tau:.3}"),
                points: pts,
                errors: vec![],
                line_only: true,
            });
        }
    }
    chart(
        &out.join("cooling.png"),
        &Chart {
            title: "T(t) per run and the Haff law T0 / (1 + t/tau)^2",
            x_label: "t (R1 √(m / T0))",
            y_label: "T / T0",
            log_x: true,
            log_y: true,
            series: &tser,
            bands: &[Band::X(
                haff_w.0,
                haff_w.1,
                format!("Haff fit window t <= {}", haff_w.1),
            )],
            ..Default::default()
        },
    )?;
    chart(
        &out.join("energy.png"),
        &Chart {
            title: "energy balance (E_kin + E_pot + W - E0) / E0",
            x_label: "t (R1 √(m / T0))",
            y_label: "relative residual",
            series: &rser,
            join: true,
            ..Default::default()
        },
    )?;
    figs.push(Fig { file: "cooling.png", caption: "Granular temperature per run (log-log, every fifth thermo row) with the Haff law fitted over the shaded homogeneous stage.".into() });
    figs.push(Fig {
        file: "energy.png",
        caption:
            "Energy-balance residual per run, relative to E0 (t < 0 is the elastic relaxation)."
                .into(),
    });

    Ok(())
}

/// Fig. 1 (a slab of particle centres at four times) and the velocity
/// distribution at the first and last of them, from the first member's
/// snapshots.
fn fig_snapshots(
    out: &Path,
    snaps: &[PathBuf],
    (l_box, cell): (f64, f64),
    figs: &mut Vec<Fig>,
) -> Result<()> {
    let mut chosen: Vec<PathBuf> = Vec::new();
    if !snaps.is_empty() {
        let n = snaps.len();
        for f in [0.0, 0.5, 0.8, 1.0] {
            let k = ((n - 1) as f64 * f).round() as usize;
            if !chosen.contains(&snaps[k]) {
                chosen.push(snaps[k].clone());
            }
        }
    }
    let mut panels = Vec::new();
    let mut dist = Vec::new();
    for (k, s) in chosen.iter().enumerate() {
        let (parts, meta) = grancool_io::read_snapshot(s)?;
        // Two cells thick, about 2 N a / L particles: enough to see clusters.
        let (z0, z1) = (0.5 * l_box - cell, 0.5 * l_box + cell);
        panels.push((
            format!("t = {:.2}", meta.t),
            (0..parts.len())
                .filter(|&i| parts.z[i] > z0 && parts.z[i] < z1)
                .map(|i| (parts.x[i], parts.y[i]))
                .collect(),
        ));
        if k == 0 || k + 1 == chosen.len() {
            let t = parts.temperature(meta.model.mass);
            let sd = t.sqrt();
            let bins = 40;
            let mut h = vec![0.0; bins];
            let total = 3 * parts.len();
            for c in [&parts.vx, &parts.vy, &parts.vz] {
                for v in c {
                    let z = v / sd;
                    let b = ((z + 5.0) / 10.0 * bins as f64).floor();
                    if b >= 0.0 && (b as usize) < bins {
                        h[b as usize] += 1.0;
                    }
                }
            }
            let w = 10.0 / bins as f64;
            dist.push(Series {
                label: format!("t = {:.2} (T = {t:.2e})", meta.t),
                points: (0..bins)
                    .map(|b| (-5.0 + (b as f64 + 0.5) * w, h[b] / (total as f64 * w)))
                    .collect(),
                errors: vec![],
                line_only: false,
            });
        }
    }
    let gauss: Vec<(f64, f64)> = (0..101)
        .map(|i| -5.0 + 0.1 * i as f64)
        .map(|z| (z, (-z * z / 2.0).exp() / (std::f64::consts::TAU).sqrt()))
        .collect();
    dist.push(Series {
        label: "Maxwell-Boltzmann".into(),
        points: gauss,
        errors: vec![],
        line_only: true,
    });
    chart(
        &out.join("velocity_distribution.png"),
        &Chart {
            title: "velocity components v_k / √T",
            x_label: "v / √T",
            y_label: "probability density",
            log_y: true,
            series: &dist,
            ..Default::default()
        },
    )?;
    figs.push(Fig { file: "velocity_distribution.png", caption: "Distribution of the velocity components at t = 0 and at the last snapshot (first member), against the Maxwell-Boltzmann Gaussian.".into() });
    density_slices(&out.join("fig1_density.png"), l_box, &panels)?;
    figs.insert(0, Fig { file: "fig1_density.png", caption: format!("Fig. 1: particle centres with z in ({:.2}, {:.2}) (a slab two cells thick at L/2; the paper's slab, 0.013 L thick, holds too few particles in a small box) at four times, first member.", 0.5 * l_box - cell, 0.5 * l_box + cell) });
    Ok(())
}

/// Fig. 2: the middle grid layer's coarse-grained velocity at three times,
/// from the first member's grids in `coarse`.
fn fig_velocity_layers(out: &Path, coarse: &Path, figs: &mut Vec<Fig>) -> Result<()> {
    let grids = sorted_files(coarse, "grid_")?;
    // Fig. 2 at three times: the middle layer of the grids at about half,
    // four fifths and all of the log-spaced schedule.
    let mut picked: Vec<&PathBuf> = Vec::new();
    for frac in [0.5, 0.8, 1.0] {
        if let Some(g) = grids.get(((grids.len().max(1) - 1) as f64 * frac).round() as usize)
            && !picked.contains(&g)
        {
            picked.push(g);
        }
    }
    let mut layers = Vec::new();
    let (mut m_grid, mut side) = (0, 1.0);
    for g in picked {
        let gf = crate::formats::grid::read_grid(g)?;
        let f = &gf.field;
        let kz = f.m / 2;
        m_grid = f.m;
        side = f.l / f.m as f64;
        let cells: Vec<Cell> = (0..f.m)
            .flat_map(|ix| (0..f.m).map(move |iy| (ix, iy)))
            .map(|(ix, iy)| {
                let u = [
                    f.u[(0, ix, iy, kz)],
                    f.u[(1, ix, iy, kz)],
                    f.u[(2, ix, iy, kz)],
                ];
                Cell {
                    ix,
                    iy,
                    ux: u[0],
                    uy: u[1],
                    speed: (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt(),
                    empty: f.count[(ix, iy, kz)] == 0,
                }
            })
            .collect();
        layers.push(Layer {
            title: format!(
                "t = {:.1}, layer z = {:.1} to {:.1}",
                gf.t,
                kz as f64 * side,
                (kz + 1) as f64 * side
            ),
            cells,
        });
    }
    if !layers.is_empty() {
        velocity_field(&out.join("fig2_velocity.png"), &layers, m_grid, side)?;
        figs.insert(1, Fig { file: "fig2_velocity.png", caption: format!("Fig. 2: the coarse-grained velocity of the middle grid layer ({m_grid}² cells of side {side:.3}) at three times, first member: arrows along the x-y direction of each cell's mean velocity, grey for its magnitude on one logarithmic scale for the three panels (relative to the figure's fastest cell, over three decades; darker is slower), voids white.") });
    }

    Ok(())
}

/// The run's facts, under the report's title.
fn facts(p: &Pipeline, n: usize, l_box: f64, m: u64, cell: f64, mus: &[f64]) -> String {
    let list = |v: Vec<String>| v.join(", ");
    format!(
        "N = {n}, L = {l_box:.2}, density {}; grid {m}³ of cells {cell:.4}; μ = {}; seeds {}; \
         relaxed for t = {}, then cooled to t = {} ({} engine); grancool {} (built on commit {}); \
         report written {} (UTC). Units: lengths (r, L, L_v) in core diameters R1, t in R1 √(m / T₀), \
         T in units of the initial temperature T₀ = 1 (docs/physics.md, Units).",
        p.init.density,
        list(mus.iter().map(ToString::to_string).collect()),
        list(p.ensemble.seeds.iter().map(ToString::to_string).collect()),
        p.protocol.t_relax,
        p.protocol.t_end,
        p.protocol.engine,
        env!("CARGO_PKG_VERSION"),
        env!("GRANCOOL_COMMIT"),
        utc_now(),
    )
}

/// The verdict rows of the scaling table as a list, led by one sentence
/// over all of them.
fn verdict_section(rows: &[Row], mus: &[f64], a: &AnalysisParams) -> String {
    let mut lines = Vec::new();
    let mut found = Vec::new();
    for &mu in mus {
        for name in grancool_scaling::analysis::verdicts() {
            let q = Quantity::Verdict(name);
            if let Some(r) = rows.iter().find(|r| r.mu == mu && r.quantity == q) {
                found.push((name, r.method.as_str()));
                let label = grancool_core::estimator::words(name);
                lines.push(format!("- μ = {mu}, {label}: **{}**: {}", r.method, r.note));
            }
        }
    }
    if lines.is_empty() {
        return "No verdict rows in the scaling table (it was made by an older grancool: \
                rerun the scale stage)."
            .into();
    }
    let of = |name: &str, what: &str| found.iter().filter(|f| f.0 == name && f.1 == what).count();
    let n_lv = found.iter().filter(|f| f.0 == "l_v").count();
    let lead = if of("l_v", "consistent with 1/3") == n_lv {
        "The data support L_v ∝ t^(1/3) for every μ, over the late window below."
    } else if of("l_v", "inconsistent with 1/3") == n_lv {
        "The data contradict L_v ∝ t^(1/3) for every μ, over the late window below."
    } else if of("l_v", "not measurable here") == n_lv {
        "Still open: no μ gives a measurable late growth exponent of L_v here."
    } else {
        "Mixed: the μ differ in what they say about L_v ∝ t^(1/3)."
    };
    format!(
        "{lead} The late window of each length: from analysis.t_min, the times at which its \
         ensemble mean is at least {} grid cells (analysis.min_cells) and at most L / {} \
         (analysis.box_limit); the error is the larger of the bootstrap over runs and the \
         regression error; consistent means within {} errors of 1/3.\n\n{}",
        a.min_cells,
        a.box_limit,
        grancool_scaling::analysis::CONSISTENT_WITHIN,
        lines.join("\n")
    )
}

/// Today's date and time in UTC, `YYYY-MM-DD HH:MM`.
pub(crate) fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    // Civil from days (H. Hinnant's algorithm).
    let z = days + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}",
        rem / 3600,
        rem % 3600 / 60
    )
}

/// A self-contained HTML page of the report's markdown (CommonMark with
/// tables, by pulldown-cmark): no external resources, figures scaled to the
/// page's width (a click opens one at full size).
fn html_page(title: &str, md: &str) -> String {
    use pulldown_cmark::{Event, Options, Parser, html};
    let mut body = String::new();
    // Text like "<k>" is text, never markup: raw HTML is shown as typed.
    let events = Parser::new_ext(md, Options::ENABLE_TABLES).map(|e| match e {
        Event::Html(s) | Event::InlineHtml(s) => Event::Text(s),
        e => e,
    });
    html::push_html(&mut body, events);
    let esc = title.replace('&', "&amp;").replace('<', "&lt;");
    format!(
        "<!doctype html>\n<html lang=en><head><meta charset=utf-8>\
         <meta name=viewport content=\"width=device-width, initial-scale=1\"><title>{esc}</title>\n<style>\n\
         body {{ font-family: sans-serif; max-width: 1200px; margin: 1em auto; padding: 0 1em; line-height: 1.4 }}\n\
         table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; display: block; overflow-x: auto; max-width: 100% }}\n\
         th, td {{ border: 1px solid #999; padding: 0.25em 0.6em; text-align: left; vertical-align: top }}\n\
         th {{ background: #eee }}\n\
         td {{ max-width: 40em }}\n\
         img {{ max-width: 100%; height: auto; display: block }}\n\
         pre {{ background: #f6f6f6; padding: 0.5em; overflow-x: auto }}\n\
         </style></head><body>\n{body}</body></html>\n"
    )
}

/// The exponents a local-exponent panel is read against: 1/3 (the paper's
/// law) and 1/4, as horizontal lines (a x^0).
fn exponent_marks() -> [PowerLine; 2] {
    [
        PowerLine {
            label: "1/3 (the paper's law)".into(),
            prefactor: 1.0 / 3.0,
            exponent: 0.0,
            ..Default::default()
        },
        PowerLine {
            label: "1/4".into(),
            prefactor: 0.25,
            exponent: 0.0,
            ..Default::default()
        },
    ]
}

pub fn run(yaml: &Path, sets: &[String], n: Option<usize>, ui: Ui) -> Result<()> {
    let p = pipeline::load_with(yaml, sets)?;
    let all = pipeline::sizes(&p);
    match n {
        Some(n) if !all.contains(&n) => anyhow::bail!(
            "--n {n}: the pipeline's sizes are {}",
            all.iter()
                .map(std::string::ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Some(n) => report(
            &p,
            yaml,
            n,
            &pipeline::results_root(&p),
            &inputs_of(&p, n)?,
            ui,
        )
        .map(|_| ()),
        None => {
            let root = pipeline::results_root(&p);
            for &n in &all {
                report(&p, yaml, n, &root, &inputs_of(&p, n)?, ui)?;
            }
            if all.len() > 1 {
                sizes_report(&p, &root, ui)?;
            }
            Ok(())
        }
    }
}

/// The cache files of the members of size `n`, as publish recorded them.
fn inputs_of(p: &Pipeline, n: usize) -> Result<Inputs> {
    let all = members(p)?;
    let ms: Vec<&crate::cache::plan::Member> = all.iter().filter(|m| m.n == n).collect();
    let cache = Cache::new(&p.data);
    let inputs = Inputs::of(&cache, &ms, &scale_key(p, &ms));
    if let Some(m) = ms.first()
        && cache.check(Stage::Md, m.key(Stage::Md)) != Entry::Fresh
    {
        anyhow::bail!(
            "md of {} is not in the cache (the report draws its snapshots and grids); run the \
             pipeline first",
            m.label()
        );
    }
    Ok(inputs)
}

/// One size's published lengths: (t, mean, error) of an estimator, t > 0.
fn size_curve(p: &Pipeline, root: &Path, n: usize, col: &str) -> Result<Vec<(f64, f64, f64)>> {
    let t = Table::read(&pipeline::results_dir_at(root, p, n).join("lengths_mean.parquet"))?;
    let (tt, m, e) = (
        t.f64("t")?,
        t.f64(&format!("{col}_mean"))?,
        t.f64(&format!("{col}_err"))?,
    );
    Ok((0..tt.len())
        .filter(|&k| tt[k] > 0.0 && m[k].is_finite())
        .map(|k| (tt[k], m[k], e[k]))
        .collect())
}

/// The box sizes side by side, under `results/<name>/sizes/`: L_v(t) and
/// L_v,norm(t) per size with the box limits, a table of the growth
/// exponents per size and where each smaller box leaves the largest box's
/// curve (the first time their means differ by more than two combined
/// errors).
pub(crate) fn sizes_report(p: &Pipeline, root: &Path, ui: Ui) -> Result<PathBuf> {
    let out = root.join("sizes");
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut all = pipeline::sizes(p);
    all.sort_unstable();
    let largest = *all.last().unwrap_or(&0);
    let box_side = |n: usize| -> Result<f64> {
        let t = Table::read(&pipeline::results_dir_at(root, p, n).join("lengths.parquet"))?;
        Ok(t.f64("box_l")?.first().copied().unwrap_or(f64::NAN))
    };
    let mut md = format!("# grancool sizes: {}\n\n", p.name);
    let mut panels = Vec::new();
    for (col, what) in ["l_v", "l_v_norm"].map(|c| (c, grancool_core::estimator::words(c))) {
        let mut series = Vec::new();
        let mut lines = Vec::new();
        for (k, &n) in all.iter().enumerate() {
            let c = size_curve(p, root, n, col)?;
            series.push(Series {
                label: format!("N = {n}"),
                points: c.iter().map(|x| (x.0, x.1)).collect(),
                errors: c.iter().map(|x| x.2).collect(),
                ..Default::default()
            });
            let l = box_side(n)?;
            lines.push(PowerLine {
                label: format!("L / 5.5 = {:.2} (N = {n})", l / 5.5),
                prefactor: l / 5.5,
                exponent: 0.0,
                x_range: None,
                colour: Some(k),
            });
        }
        panels.push((format!("{what} per box size, mean ± error"), series, lines));
    }
    chart_pair(
        &out.join("sizes.png"),
        &Chart {
            title: &panels[0].0,
            x_label: "t (R1 √(m / T0))",
            y_label: "L_v / R1",
            log_x: true,
            log_y: true,
            series: &panels[0].1,
            lines: &panels[0].2,
            ..Default::default()
        },
        &Chart {
            title: &panels[1].0,
            x_label: "t (R1 √(m / T0))",
            y_label: "L_v,norm / R1",
            log_x: true,
            log_y: true,
            series: &panels[1].1,
            lines: &panels[1].2,
            ..Default::default()
        },
    )?;
    writeln!(
        md,
        "| N | L | runs | alpha of L_v | L_v, window from the data | L_v,norm | L_v,norm, window from the data | 2π/⟨k⟩ | spread | L_v,norm leaves the N = {largest} curve for good at |\n|---|---|---|---|---|---|---|---|---|---|"
    )?;
    let big = size_curve(p, root, largest, "l_v_norm")?;
    for &n in &all {
        let rows = read_rows(&Table::read(
            &pipeline::results_dir_at(root, p, n).join("scaling.parquet"),
        )?)?;
        let pm = |q: Quantity| {
            rows.iter()
                .find(|r| r.quantity == q)
                .map_or("-".to_string(), |r| {
                    if !r.value.is_finite() {
                        r.method.clone()
                    } else if r.error.is_finite() {
                        format!("{:.3} ± {:.3}", r.value, r.error)
                    } else {
                        format!("{:.3}", r.value)
                    }
                })
        };
        let win = |q: Quantity| {
            rows.iter()
                .find(|r| r.quantity == q && r.value.is_finite())
                .map_or(String::new(), |r| {
                    format!(" (t = {:.1}-{:.1})", r.window.0, r.window.1)
                })
        };
        let leaves = if n == largest {
            "-".to_string()
        } else {
            // The first time from which the two stay more than two
            // combined errors apart up to the end.
            let c = size_curve(p, root, n, "l_v_norm")?;
            let apart: Vec<(f64, bool)> = c
                .iter()
                .filter_map(|x| {
                    big.iter()
                        .find(|b| b.0 == x.0)
                        .map(|b| (x.0, (x.1 - b.1).abs() > 2.0 * x.2.hypot(b.2)))
                })
                .collect();
            let from = apart.iter().rposition(|a| !a.1).map_or(0, |k| k + 1);
            apart
                .get(from)
                .map_or("not by the last time".to_string(), |a| {
                    format!("t = {:.1}", a.0)
                })
        };
        let nr = rows.first().map_or(0, |r| r.n_runs);
        writeln!(
            md,
            "| {n} | {:.1} | {nr} | {} | {}{} | {} | {}{} | {} | {} | {leaves} |",
            box_side(n)?,
            pm(Quantity::Alpha),
            pm(Quantity::AlphaAuto("l_v")),
            win(Quantity::AlphaAuto("l_v")),
            pm(Quantity::AlphaOf("l_v_norm")),
            pm(Quantity::AlphaAuto("l_v_norm")),
            win(Quantity::AlphaAuto("l_v_norm")),
            pm(Quantity::AlphaOf("l_v_k")),
            pm(Quantity::AlphaSpread),
        )?;
    }
    writeln!(
        md,
        "\n![sizes.png](sizes.png)\n\nL_v and L_v,norm against t per box size (ensemble means with standard errors), with each box's limit L / 5.5. Each size's full report: `../n<N>/report/index.html`.\n"
    )?;
    grancool_io::atomic_write(&out.join("sizes.md"), |mut w| {
        std::io::Write::write_all(&mut w, md.as_bytes())
    })?;
    let html = html_page(&format!("grancool sizes: {}", p.name), &md);
    grancool_io::atomic_write(&out.join("index.html"), |mut w| {
        std::io::Write::write_all(&mut w, html.as_bytes())
    })?;
    ui.say(format!(
        "sizes: {}",
        crate::results::publish::shown_result(&out.join("sizes.md"))
    ));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use grancool_io::Column;

    fn row(quantity: Quantity, value: f64, window: (f64, f64)) -> Row {
        Row {
            quantity,
            mu: 0.1,
            value,
            error: 0.01,
            window,
            method: "fit".into(),
            note: String::new(),
            n_runs: 4,
        }
    }

    /// Fig. 3 draws the verdict's fit over its late window, through the
    /// data, and the configured window's fit nowhere (it is in the table).
    #[test]
    fn fig3_draws_the_verdicts_fit_through_the_data_and_not_the_configured_one() {
        let t: Vec<f64> = (0..12).map(|k| 10f64.powf(0.25 * k as f64)).collect();
        let l: Vec<f64> = t.iter().map(|t| 1.7 * t.powf(0.3)).collect();
        let n = t.len();
        let lengths = Table::new()
            .with("t", Column::F64(t))
            .with("mu", Column::F64(vec![0.1; n]))
            .with("l_v_mean", Column::F64(l))
            .with("l_v_err", Column::F64(vec![0.01; n]));
        let rows = [
            row(Quantity::Alpha, 0.45, (1.0, 300.0)),
            row(Quantity::AlphaLate("l_v"), 0.3, (31.6, 300.0)),
        ];
        let (_, lines, _) = growth_series(&lengths, &rows, &[0.1], (1.0, 300.0)).unwrap();
        let verdict: Vec<&PowerLine> = lines
            .iter()
            .filter(|l| l.label.starts_with("verdict's fit"))
            .collect();
        assert_eq!(verdict.len(), 1, "{lines:?}");
        let v = verdict[0];
        assert_eq!((v.exponent, v.x_range), (0.3, Some((31.6, 300.0))));
        assert!((v.prefactor - 1.7).abs() < 1e-9, "{}", v.prefactor);
        assert!(lines.iter().all(|l| l.exponent != 0.45), "{lines:?}");
        // t^(1/3) starts where the late window does.
        let third = lines.iter().find(|l| l.exponent == 1.0 / 3.0).unwrap();
        assert!((third.x_range.unwrap().0 - 31.62).abs() < 0.01);
        // The headline quotes the late window, the table every window.
        let head = headline_table(&rows, &[0.1]).unwrap();
        let first = head.lines().find(|l| l.starts_with("| 0.1 |")).unwrap();
        assert!(first.contains("0.300 ± 0.010 (t = 32-300)"), "{head}");
        assert!(head.contains("| configured (analysis.window) | 1.0 | 300.0 | 0.450 ± 0.010 |"));
    }
}
