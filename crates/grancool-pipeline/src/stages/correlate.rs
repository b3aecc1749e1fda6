//! The correlate stage: C(r), S(k) and every length estimator of physics §5
//! for each grid file of a run, into the three correlation tables.

use std::path::Path;

use crate::formats::correlation::{FIELDS, LengthRow, ShellRow, write_correlation};
use crate::formats::grid::GridFile;
use anyhow::Result;
use grancool_correlate::{Analysis, analyse, analyse_masked};
use ndarray::Axis;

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
        let psi_refs: Vec<&[f64]> = psi.iter().map(std::vec::Vec::as_slice).collect();
        let rho: Vec<f64> = f.count.iter().map(|&c| c as f64).collect();
        let mask: Vec<bool> = f.count.iter().map(|&c| c > 0).collect();
        let v = analyse(&psi_refs, f.m, f.l);
        let vm = analyse_masked(&psi_refs, &mask, f.m, f.l);
        let d = analyse(&[&rho], f.m, f.l);
        for (name, a) in FIELDS.iter().zip([&v, &vm, &d]) {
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
        let row = |x: f64, y: f64, count: u64| ShellRow {
            field: name.into(),
            t: g.t,
            step: g.step,
            mu: g.mu,
            seed: g.seed,
            x,
            y,
            count,
        };
        for b in 0..a.c.x.len() {
            self.corr.push(row(a.c.x[b], a.c.y[b], a.c.count[b]));
        }
        for b in 0..a.s.x.len() {
            self.strc.push(row(a.s.x[b], a.s.y[b], a.s.count[b]));
        }
    }

    pub fn write(&self, dir: &Path) -> Result<()> {
        write_correlation(dir, &self.corr, &self.strc, &self.lens)?;
        Ok(())
    }
}
