//! The scale stage: every run's correlation tables (and thermo) read into
//! the pure ensemble analysis of grancool-scaling, whose rows become the
//! scaling table.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::formats::correlation::read_shells;
use anyhow::Result;
use grancool_io::Table;
use grancool_scaling::analysis::{AnalysisParams, Cooling, Row, Run, analyse, columns};

/// One run's inputs: its correlation folder, its thermo table (if the
/// cooling law is wanted) and its friction coefficient from the plan.
pub struct RunFiles {
    pub correlate: PathBuf,
    pub thermo: Option<PathBuf>,
    /// From the plan; None reads it from the lengths table (`grancool
    /// scale` on loose files).
    pub mu: Option<f64>,
}

/// Reads one run's correlation folder.
pub fn read_run(dir: &Path, mu: Option<f64>) -> Result<Run> {
    let l = Table::read(&dir.join("lengths.parquet"))?;
    let mu = match mu {
        Some(mu) => mu,
        None => l.f64("mu")?.first().copied().unwrap_or(f64::NAN),
    };
    let tt = l.f64("t")?;
    let mut order: Vec<usize> = (0..tt.len()).collect();
    order.sort_by(|&a, &b| tt[a].total_cmp(&tt[b]));
    let l_v = l.f64("l_v")?;
    let mut est = BTreeMap::new();
    for name in columns(|f| f.window || f.offset) {
        let col = l.f64(name)?;
        est.insert(name.to_string(), order.iter().map(|&k| col[k]).collect());
    }
    let box_l = l.f64("box_l")?.first().copied().unwrap_or(f64::NAN);
    Ok(Run {
        name: dir.display().to_string(),
        mu,
        box_l,
        cell: box_l / l.u64("m")?.first().copied().unwrap_or(0) as f64,
        t: order.iter().map(|&k| tt[k]).collect(),
        l_v: order.iter().map(|&k| l_v[k]).collect(),
        est,
        corr: read_shells(&dir.join("correlation.parquet"), "velocity", "r", "c")?,
        strc: read_shells(&dir.join("structure.parquet"), "velocity", "k", "s")?,
    })
}

/// One run's cooling curve from its thermo table.
pub fn read_cooling(path: &Path, mu: Option<f64>) -> Result<Cooling> {
    let t = Table::read(path)?;
    // Another of grancool's files is named as what it is.
    let schema = t.meta.get("grancool.schema").map(String::as_str);
    if let Some(s) = schema
        && s != crate::formats::thermo::THERMO_SCHEMA
    {
        anyhow::bail!(
            "{}: a `{s}` file, not a thermo table (`{}`, from grancool md's thermo.parquet)",
            path.display(),
            crate::formats::thermo::THERMO_SCHEMA
        );
    }
    let mu = match mu {
        Some(mu) => mu,
        None => crate::stages::md::saved_param(&t, "ensemble.mu")?
            .parse()
            .map_err(|_| anyhow::anyhow!("{}: `ensemble.mu` is not a number", path.display()))?,
    };
    Ok(Cooling {
        mu,
        t: t.f64("t")?.to_vec(),
        temperature: t.f64("temperature")?.to_vec(),
    })
}

/// One ensemble means distinct runs of one box and grid, each with finite,
/// positive lengths and distinct times: what the pipeline's plan makes
/// sure of, checked here for loose files (`grancool scale`).
fn check_ensemble(runs: &[RunFiles], data: &[Run]) -> Result<()> {
    let mut seen: Vec<(Vec<u8>, &Path)> = Vec::new();
    for r in runs {
        let path = r.correlate.join("lengths.parquet");
        let bytes = std::fs::read(&path)?;
        if let Some((_, q)) = seen.iter().find(|(b, _)| *b == bytes) {
            anyhow::bail!(
                "{} and {}: the same run twice (equal lengths tables); an ensemble counts each \
                 run once",
                q.display(),
                r.correlate.display()
            );
        }
        seen.push((bytes, &r.correlate));
    }
    let Some(first) = data.first() else {
        return Ok(());
    };
    for d in data {
        if !(d.box_l.is_finite() && d.box_l > 0.0 && d.cell.is_finite() && d.cell > 0.0) {
            anyhow::bail!(
                "{}: box side {} and cell {}: must be finite and > 0",
                d.name,
                d.box_l,
                d.cell
            );
        }
        if d.box_l != first.box_l || d.cell != first.cell {
            anyhow::bail!(
                "{} (box {}, cell {}) and {} (box {}, cell {}): one ensemble is one box and one \
                 grid; analyse each on its own",
                first.name,
                first.box_l,
                first.cell,
                d.name,
                d.box_l,
                d.cell
            );
        }
        if let Some([t, ..]) = d.t.windows(2).find(|w| w[0] == w[1]) {
            anyhow::bail!("{}: the time {t} twice", d.name);
        }
        if let Some(bad) = d.l_v.iter().find(|x| !x.is_nan() && *x <= &0.0) {
            anyhow::bail!("{}: a length L_v = {bad} (must be > 0)", d.name);
        }
    }
    Ok(())
}

/// The ensemble analysis of `runs`.
pub fn scale(runs: &[RunFiles], params: &AnalysisParams) -> Result<Vec<Row>> {
    let data: Vec<Run> = runs
        .iter()
        .map(|r| read_run(&r.correlate, r.mu))
        .collect::<Result<_>>()?;
    check_ensemble(runs, &data)?;
    let cooling: Vec<Cooling> = runs
        .iter()
        .filter_map(|r| r.thermo.as_ref().map(|t| read_cooling(t, r.mu)))
        .collect::<Result<_>>()?;
    Ok(analyse(&data, &cooling, params)?)
}
