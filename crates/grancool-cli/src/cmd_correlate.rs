//! `grancool correlate`: C(r), S(k) and the lengths of grid files, as the
//! long tables `correlation.parquet`, `structure.parquet`, `lengths.parquet`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use grancool_pipeline::Ui;

#[derive(Args)]
pub struct CorrelateArgs {
    /// Grid files (from `grancool coarse`).
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: CorrelateArgs, ui: Ui) -> Result<()> {
    let mut tables = grancool_pipeline::stages::correlate::Tables::default();
    for input in &a.input {
        let g = grancool_io::grid::read_grid(input)?;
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
