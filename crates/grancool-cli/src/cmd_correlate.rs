//! `grancool correlate`: C(r), S(k) and the lengths of grid files, as the
//! long tables `correlation.parquet`, `structure.parquet`, `lengths.parquet`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use grancool_pipeline::Ui;

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub(crate) struct CorrelateArgs {
    /// Grid files (from `grancool coarse`).
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

pub(crate) fn run(a: CorrelateArgs, ui: Ui) -> Result<()> {
    crate::cmd_scale::refuse_twice("--input", &a.input)?;
    let mut tables = grancool_pipeline::stages::correlate::Tables::default();
    let mut first: Option<(usize, &PathBuf)> = None;
    for input in &a.input {
        let g = grancool_pipeline::read_grid(input)?;
        // One table is one grid: lengths of different cells do not mix.
        match first {
            None => first = Some((g.field.m, input)),
            Some((m, f)) if m != g.field.m => anyhow::bail!(
                "--input: {} is a {}³ grid and {} a {m}³ grid; correlate one grid size at a time",
                input.display(),
                g.field.m,
                f.display()
            ),
            Some(_) => {}
        }
        tables.add(&g);
    }
    tables.write(&a.out)?;
    ui.say(format!(
        "wrote correlation, structure and lengths of {} grids to {}",
        a.input.len(),
        a.out.display()
    ));
    Ok(())
}
