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
    // (m, seed, box) of the first grid, and the times seen.
    let mut first: Option<(usize, u64, f64, &PathBuf)> = None;
    let mut times: Vec<(f64, &PathBuf)> = Vec::new();
    for input in &a.input {
        let g = grancool_pipeline::read_grid(input)?;
        // One table is one run on one grid: lengths of different cells or
        // of two runs do not mix, and each time comes once.
        match first {
            None => first = Some((g.field.m, g.seed, g.field.l, input)),
            Some((m, _, _, f)) if m != g.field.m => anyhow::bail!(
                "--input: {} is a {}³ grid and {} a {m}³ grid; correlate one grid size at a time",
                input.display(),
                g.field.m,
                f.display()
            ),
            Some((_, seed, l, f)) if seed != g.seed || l != g.field.l => anyhow::bail!(
                "--input: {} is of seed {} (box {}) and {} of seed {seed} (box {l}): one \
                 correlate is one run; correlate each run into its own folder",
                input.display(),
                g.seed,
                g.field.l,
                f.display()
            ),
            Some(_) => {}
        }
        if let Some((_, f)) = times.iter().find(|(t, _)| *t == g.t) {
            anyhow::bail!(
                "--input: {} and {} are both of t = {}; each time once",
                f.display(),
                input.display(),
                g.t
            );
        }
        times.push((g.t, input));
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
