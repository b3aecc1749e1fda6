//! `grancool scale`: the headline numbers of physics §6 from the correlation
//! tables of an ensemble (and its thermo tables), per μ, as one results
//! table (`scaling/1`) and a summary on stdout.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use grancool_pipeline::Ui;
use grancool_pipeline::stages::scale::{RunFiles, scale};
use grancool_scaling::ensemble::{AnalysisParams, summary};

#[derive(Args, Clone)]
#[command(allow_negative_numbers = true)]
pub struct ScaleArgs {
    /// Correlation folders (from `grancool correlate`), one per run.
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Thermo tables (from `grancool md`), one per run, for the cooling law.
    #[arg(long, num_args = 0..)]
    pub thermo: Vec<PathBuf>,
    /// Output results table.
    #[arg(long)]
    pub out: PathBuf,
    /// Growth-fit window start.
    #[arg(long, default_value_t = 1.0)]
    pub t_min: f64,
    /// Growth-fit window end [default: the last time].
    #[arg(long)]
    pub t_max: Option<f64>,
    /// Porod window start, in k L_v.
    #[arg(long, default_value_t = 2.5)]
    pub porod_min: f64,
    /// Porod window end, in k L_v.
    #[arg(long, default_value_t = 10.0)]
    pub porod_max: f64,
    /// Haff-law fit window end.
    #[arg(long, default_value_t = 5.0)]
    pub haff_t_max: f64,
    /// Bootstrap resamplings.
    #[arg(long, default_value_t = 1000)]
    pub n_boot: usize,
}

pub fn run(a: ScaleArgs, ui: Ui) -> Result<()> {
    if a.input.is_empty() {
        bail!("give at least one correlation folder with --input");
    }
    if !a.thermo.is_empty() && a.thermo.len() != a.input.len() {
        bail!(
            "give one --thermo table per --input folder ({} and {}), or none",
            a.thermo.len(),
            a.input.len()
        );
    }
    refuse_twice("--input", &a.input)?;
    refuse_twice("--thermo", &a.thermo)?;
    let runs: Vec<RunFiles> = a
        .input
        .iter()
        .enumerate()
        .map(|(k, d)| RunFiles {
            correlate: d.clone(),
            thermo: a.thermo.get(k).cloned(),
            mu: None,
        })
        .collect();
    let params = AnalysisParams {
        t_min: a.t_min,
        t_max: a.t_max,
        porod_min: a.porod_min,
        porod_max: a.porod_max,
        haff_t_max: a.haff_t_max,
        n_boot: a.n_boot,
        ..AnalysisParams::default()
    };
    params
        .validate()
        .map_err(|e| anyhow::anyhow!("--{}: {}", e.field.replace('_', "-"), e.problem))?;
    let rows = scale(&runs, &params)?;
    grancool_io::scaling::rows_table(&rows).write(&a.out)?;
    if !ui.quiet {
        grancool_pipeline::out(&summary(&rows));
        grancool_pipeline::out(&format!("wrote {}\n", a.out.display()));
    }
    Ok(())
}

/// One file given twice would count one run twice and shrink the errors.
pub fn refuse_twice(flag: &str, paths: &[PathBuf]) -> Result<()> {
    let key = |p: &PathBuf| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
    for (k, p) in paths.iter().enumerate() {
        if let Some(q) = paths[..k].iter().find(|q| key(q) == key(p)) {
            bail!(
                "{flag}: {} and {} are the same file; each run once",
                q.display(),
                p.display()
            );
        }
    }
    Ok(())
}
