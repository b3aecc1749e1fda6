//! `grancool correlate`: C(r), S(k) and the lengths of grid files, as the
//! long tables `correlation.parquet`, `structure.parquet`, `lengths.parquet`.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;
use grancool_correlate::{Analysis, Lengths, analyse, analyse_masked};
use grancool_io::{Column, Table};
use ndarray::Axis;

use crate::Ui;
use crate::cmd_coarse::{GridFile, read_grid};

#[derive(Args)]
pub struct CorrelateArgs {
    /// Grid files (from `grancool coarse`).
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

/// (field, t, step, mu, seed, r or k, c or s, count).
type ShellRow = (String, f64, u64, f64, u64, f64, f64, u64);
/// One row of the lengths table: a snapshot's estimators of each field.
struct LengthRow {
    t: f64,
    step: u64,
    mu: f64,
    seed: u64,
    /// velocity (ψ, voids as 0: the paper's), velocity_masked, density.
    fields: [Lengths; 3],
    n_void: u64,
    void_fraction: f64,
    m: u64,
    /// Box side L.
    box_l: f64,
}

/// The lengths table's schema; part of the correlate stage's cache key, so
/// a new schema recomputes the stage without rerunning md.
pub const LENGTHS_SCHEMA: &str = "lengths/3";

/// Column prefixes of the three fields in the lengths table.
const PREFIX: [&str; 3] = ["v", "vm", "rho"];

/// Rows of the three tables, accumulated over grid files.
#[derive(Default)]
pub struct Tables {
    corr: Vec<ShellRow>,
    strc: Vec<ShellRow>,
    lens: Vec<LengthRow>,
}

impl Tables {
    pub fn add(&mut self, g: &GridFile) {
        let f = &g.field;
        let psi: Vec<Vec<f64>> = (0..3)
            .map(|k| f.psi.index_axis(Axis(0), k).iter().copied().collect())
            .collect();
        let psi_refs: Vec<&[f64]> = psi.iter().map(|v| v.as_slice()).collect();
        let rho: Vec<f64> = f.count.iter().map(|&c| c as f64).collect();
        let mask: Vec<bool> = f.count.iter().map(|&c| c > 0).collect();
        let v = analyse(&psi_refs, f.m, f.l);
        let vm = analyse_masked(&psi_refs, &mask, f.m, f.l);
        let d = analyse(&[&rho], f.m, f.l);
        for (name, a) in [("velocity", &v), ("velocity_masked", &vm), ("density", &d)] {
            self.push(name, g, a);
        }
        self.lens.push(LengthRow {
            t: g.t,
            step: g.step,
            mu: g.mu,
            seed: g.seed,
            fields: [v.lengths, vm.lengths, d.lengths],
            n_void: f.n_void() as u64,
            void_fraction: f.n_void() as f64 / mask.len() as f64,
            m: f.m as u64,
            box_l: f.l,
        });
    }

    fn push(&mut self, name: &str, g: &GridFile, a: &Analysis) {
        for b in 0..a.c.x.len() {
            self.corr.push((
                name.into(),
                g.t,
                g.step,
                g.mu,
                g.seed,
                a.c.x[b],
                a.c.y[b],
                a.c.count[b],
            ));
        }
        for b in 0..a.s.x.len() {
            self.strc.push((
                name.into(),
                g.t,
                g.step,
                g.mu,
                g.seed,
                a.s.x[b],
                a.s.y[b],
                a.s.count[b],
            ));
        }
    }

    pub fn write(&self, dir: &Path) -> Result<()> {
        let long = |rows: &[ShellRow], x: &str, y: &str, schema: &str| {
            let mut t = Table::new()
                .with(
                    "field",
                    Column::Str(rows.iter().map(|r| r.0.clone()).collect()),
                )
                .with("t", Column::F64(rows.iter().map(|r| r.1).collect()))
                .with("step", Column::U64(rows.iter().map(|r| r.2).collect()))
                .with("mu", Column::F64(rows.iter().map(|r| r.3).collect()))
                .with("seed", Column::U64(rows.iter().map(|r| r.4).collect()))
                .with(x, Column::F64(rows.iter().map(|r| r.5).collect()))
                .with(y, Column::F64(rows.iter().map(|r| r.6).collect()))
                .with("count", Column::U64(rows.iter().map(|r| r.7).collect()));
            t.set_meta("grancool.schema", schema);
            t
        };
        long(&self.corr, "r", "c", "corr/1").write(&dir.join("correlation.parquet"))?;
        long(&self.strc, "k", "s", "struct/1").write(&dir.join("structure.parquet"))?;
        let l = &self.lens;
        let f = |g: &dyn Fn(&LengthRow) -> f64| Column::F64(l.iter().map(g).collect());
        let mut t = Table::new()
            .with("t", f(&|r| r.t))
            .with("step", Column::U64(l.iter().map(|r| r.step).collect()))
            .with("mu", f(&|r| r.mu))
            .with("seed", Column::U64(l.iter().map(|r| r.seed).collect()));
        let nan = |x: Option<f64>| x.unwrap_or(f64::NAN);
        for (k, p) in PREFIX.iter().enumerate() {
            t.push(&format!("l_{p}"), f(&|r| nan(r.fields[k].half)));
            t.push(&format!("l_{p}_zero"), f(&|r| nan(r.fields[k].zero)));
            t.push(&format!("l_{p}_int"), f(&|r| nan(r.fields[k].integral)));
            t.push(&format!("l_{p}_k"), f(&|r| nan(r.fields[k].k_moment)));
            t.push(&format!("l_{p}_norm"), f(&|r| nan(r.fields[k].norm)));
            t.push(&format!("amp_{p}"), f(&|r| r.fields[k].amplitude));
        }
        t.push("n_void", Column::U64(l.iter().map(|r| r.n_void).collect()));
        t.push("void_fraction", f(&|r| r.void_fraction));
        t.push("m", Column::U64(l.iter().map(|r| r.m).collect()));
        t.push("box_l", f(&|r| r.box_l));
        t.set_meta("grancool.schema", LENGTHS_SCHEMA);
        t.write(&dir.join("lengths.parquet"))?;
        Ok(())
    }
}

pub fn run(a: CorrelateArgs, ui: Ui) -> Result<()> {
    let mut tables = Tables::default();
    for input in &a.input {
        let g = read_grid(input)?;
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
