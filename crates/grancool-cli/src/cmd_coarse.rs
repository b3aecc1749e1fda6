//! `grancool coarse`: snapshots onto the M³ grid (schema `grid/1`).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use grancool_coarse::GridParams;
use grancool_pipeline::Ui;

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub(crate) struct CoarseArgs {
    /// Snapshot files.
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Output: a file for one input, a folder for several.
    #[arg(long)]
    pub out: PathBuf,
    /// The grid: the pipeline file's `grid` keys.
    #[command(flatten)]
    pub grid: GridParams,
}

pub(crate) fn run(a: CoarseArgs, ui: Ui) -> Result<()> {
    if a.grid.m.is_some_and(|m| m < 4) {
        bail!(
            "parameter `grid`: {} cells a side; at least 4 (a smaller grid has no shells to \
             correlate)",
            a.grid.m.unwrap_or(0)
        );
    }
    grancool_core::validate_positive("cell_side", a.grid.cell_side)?;
    let single = a.input.len() == 1 && a.out.extension().is_some_and(|e| e == "parquet");
    // Into one folder, two inputs of one name would write one grid over
    // the other.
    if !single {
        crate::cmd_scale::refuse_twice("--input", &a.input)?;
        for (k, p) in a.input.iter().enumerate() {
            if let Some(q) = a.input[..k].iter().find(|q| q.file_name() == p.file_name()) {
                bail!(
                    "--input: {} and {} have one file name, so their grids would be one file in \
                     {}; coarse-grain them into separate folders",
                    q.display(),
                    p.display(),
                    a.out.display()
                );
            }
        }
    }
    for input in &a.input {
        let out = if single {
            a.out.clone()
        } else {
            a.out
                .join(input.file_name().map_or("grid.parquet".into(), |n| {
                    n.to_string_lossy().replace("snap_", "grid_")
                }))
        };
        let (m, n_void) = grancool_pipeline::stages::coarse::coarse_file(
            input,
            &out,
            a.grid.m,
            a.grid.cell_side,
        )?;
        ui.say(format!(
            "wrote {}: {m}³ grid, {n_void} empty cells",
            out.display()
        ));
    }
    Ok(())
}
