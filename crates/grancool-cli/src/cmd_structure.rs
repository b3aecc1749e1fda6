//! `grancool structure`: the long waves of snapshots, the particle structure
//! factor at the box's smallest wavenumbers and the void fraction of the
//! grid (how far a placement or a relaxation is from the fluid's).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use grancool_init::structure::{barker_henderson_diameter, carnahan_starling_s0, particle_sk};
use grancool_pipeline::Ui;

#[derive(Args)]
pub(crate) struct StructureArgs {
    /// Snapshot files (init, relaxed, md snapshots).
    #[arg(long, num_args = 1.., required = true)]
    input: Vec<PathBuf>,
    /// Shells m = 1..=SHELLS, each the modes m <= |n| < m + 1 of k = 2π n / L.
    #[arg(long, default_value_t = 4)]
    shells: u32,
    /// Cells a side of the grid the void fraction is counted on (the
    /// paper's 64).
    #[arg(long, default_value_t = 64)]
    m: usize,
    /// Diameter of the first Carnahan-Starling reference S(0) [default: the
    /// snapshot's R2, the placement's smallest distance]; the second is at
    /// the shell's Barker-Henderson diameter at the snapshot's temperature.
    #[arg(long)]
    diameter: Option<f64>,
}

pub(crate) fn run(a: StructureArgs, ui: Ui) -> Result<()> {
    if !(1..=16).contains(&a.shells) {
        bail!("--shells: must be 1 to 16, got {}", a.shells);
    }
    if !(1..=1024).contains(&a.m) {
        bail!("--m: must be 1 to 1024, got {}", a.m);
    }
    if let Some(d) = a.diameter {
        grancool_core::validate_positive("diameter", d)?;
    }
    let mut head = String::from("| file | t | N | L | voids |");
    let mut rule = String::from("|---|---|---|---|---|");
    for m in 1..=a.shells {
        head.push_str(&format!(" S, shell {m} |"));
        rule.push_str("---|");
    }
    head.push_str(" T | CS S(0), hard spheres of d | CS S(0), d_BH(T) |");
    rule.push_str("---|---|---|");
    ui.say(head);
    ui.say(rule);
    for path in &a.input {
        let (p, meta) = grancool_io::read_snapshot(path)?;
        let l = meta.simbox.l;
        let pos: Vec<[f64; 3]> = (0..p.len()).map(|i| p.pos(i)).collect();
        let shells = particle_sk(&pos, l, a.shells);
        let mut occupied = vec![false; a.m * a.m * a.m];
        for r in &pos {
            let c = r.map(|x| ((x / l * a.m as f64) as usize).min(a.m - 1));
            occupied[(c[0] * a.m + c[1]) * a.m + c[2]] = true;
        }
        let voids = occupied.iter().filter(|&&o| !o).count() as f64 / occupied.len() as f64;
        let d = a.diameter.unwrap_or(meta.model.r2);
        let rho = p.len() as f64 / meta.simbox.volume();
        let eta = |d: f64| rho * std::f64::consts::PI * d.powi(3) / 6.0;
        let temp = p.temperature(meta.model.mass);
        let m = meta.model;
        let d_bh = barker_henderson_diameter(m.r1, m.r2, m.v0_shell, temp);
        let mut row = format!(
            "| {} | {:.4} | {} | {l:.4} | {voids:.5} |",
            path.display(),
            meta.t,
            p.len()
        );
        for s in &shells {
            row.push_str(&format!(" {:.4} ({} modes) |", s.s, s.modes));
        }
        row.push_str(&format!(
            " {temp:.4} | {:.4} (d = {d}, η = {:.3}) | {:.4} (d = {d_bh:.4}, η = {:.3}) |",
            carnahan_starling_s0(eta(d)),
            eta(d),
            carnahan_starling_s0(eta(d_bh)),
            eta(d_bh)
        ));
        ui.say(row);
    }
    Ok(())
}
