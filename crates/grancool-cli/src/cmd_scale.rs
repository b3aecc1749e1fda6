//! `grancool scale`: the headline numbers of physics §6 from the correlation
//! tables of an ensemble (and its thermo tables), per μ, as one results
//! table (`scaling/1`) and a summary on stdout.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use grancool_pipeline::Ui;
use grancool_pipeline::stages::scale::{RunFiles, scale};
use grancool_scaling::analysis::{AnalysisParams, summary};

#[derive(Args, Clone)]
#[command(allow_negative_numbers = true)]
pub(crate) struct ScaleArgs {
    /// Correlation folders (from `grancool correlate`), one per run.
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Thermo tables (from `grancool md`), one per run, for the cooling law.
    #[arg(long, num_args = 0..)]
    pub thermo: Vec<PathBuf>,
    /// Output results table.
    #[arg(long)]
    pub out: PathBuf,
    /// The analysis: the pipeline file's `analysis` keys (docs/pipeline.md).
    #[command(flatten)]
    pub params: AnalysisParams,
}

pub(crate) fn run(a: ScaleArgs, ui: Ui) -> Result<()> {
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
    let params = a.params;
    params
        .validate()
        .map_err(|e| anyhow::anyhow!("--{}: {}", e.field.replace('_', "-"), e.problem))?;
    let rows = scale(&runs, &params)?;
    grancool_pipeline::rows_table(&rows).write(&a.out)?;
    if !ui.quiet {
        grancool_pipeline::out(&summary(&rows));
        grancool_pipeline::out(&format!("wrote {}\n", a.out.display()));
    }
    Ok(())
}

/// One file given twice would count one run twice and shrink the errors.
pub(crate) fn refuse_twice(flag: &str, paths: &[PathBuf]) -> Result<()> {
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
