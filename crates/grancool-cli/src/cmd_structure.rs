//! `grancool structure`: the long waves of snapshots, the particle structure
//! factor at the box's smallest wavenumbers and the void fraction of the
//! grid (how far a placement or a relaxation is from the fluid's), beside
//! Carnahan-Starling's S(0) for hard spheres of R2 and of the shell's
//! Barker-Henderson diameter at the snapshot's temperature. `--by-time`
//! averages the files of each time (the seeds of an ensemble).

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
    /// One row per time: the mean over the files of that time, ± its
    /// standard error where there are two or more.
    #[arg(long)]
    by_time: bool,
}

/// What one snapshot's row holds.
struct Measured {
    t: f64,
    voids: f64,
    /// (S, modes) per shell.
    s: Vec<(f64, usize)>,
    temp: f64,
    cs_d: (f64, f64, f64),
    cs_bh: (f64, f64, f64),
}

fn measure(a: &StructureArgs, path: &std::path::Path) -> Result<(Measured, usize, f64)> {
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
    Ok((
        Measured {
            t: meta.t,
            voids,
            s: shells.iter().map(|s| (s.s, s.modes)).collect(),
            temp,
            cs_d: (carnahan_starling_s0(eta(d)), d, eta(d)),
            cs_bh: (carnahan_starling_s0(eta(d_bh)), d_bh, eta(d_bh)),
        },
        p.len(),
        l,
    ))
}

/// Mean and standard error (NaN for one value).
fn mean_se(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    if x.len() < 2 {
        return (m, f64::NAN);
    }
    let v = x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (v / n).sqrt())
}

fn shown((m, se): (f64, f64), digits: usize) -> String {
    if se.is_nan() {
        format!("{m:.digits$}")
    } else {
        format!("{m:.digits$} ± {se:.digits$}")
    }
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
    let first = if a.by_time { "files" } else { "file" };
    let mut head = format!("| {first} | t | N | L | voids |");
    let mut rule = String::from("|---|---|---|---|---|");
    for m in 1..=a.shells {
        head.push_str(&format!(" S, shell {m} |"));
        rule.push_str("---|");
    }
    head.push_str(" T | CS S(0), hard spheres of d | CS S(0), d_BH(T) |");
    rule.push_str("---|---|---|");
    ui.say(head);
    ui.say(rule);
    // (label, t, N, L, rows), in the order of first appearance.
    let mut groups: Vec<(String, f64, usize, f64, Vec<Measured>)> = Vec::new();
    for path in &a.input {
        let (row, n, l) = measure(&a, path)?;
        let name = path.display().to_string();
        match groups.iter_mut().find(|g| a.by_time && g.1 == row.t) {
            Some(g) => {
                if g.2 != n || g.3 != l {
                    bail!(
                        "{name}: N = {n}, L = {l}, but {} has N = {}, L = {}",
                        g.0,
                        g.2,
                        g.3
                    );
                }
                g.4.push(row);
            }
            None => groups.push((name, row.t, n, l, vec![row])),
        }
    }
    for (name, t, n, l, rows) in &groups {
        let col = |f: &dyn Fn(&Measured) -> f64| mean_se(&rows.iter().map(f).collect::<Vec<_>>());
        let label = if a.by_time {
            format!("{} ({name}, ...)", rows.len())
        } else {
            name.clone()
        };
        let mut line = format!(
            "| {label} | {t:.4} | {n} | {l:.4} | {} |",
            shown(col(&|r| r.voids), 5)
        );
        for k in 0..a.shells as usize {
            line.push_str(&format!(
                " {} ({} modes) |",
                shown(col(&|r| r.s[k].0), 4),
                rows[0].s[k].1
            ));
        }
        let (cs, d, eta) = rows[0].cs_d;
        let (bh, d_bh, eta_bh) = rows[0].cs_bh;
        line.push_str(&format!(
            " {} | {cs:.4} (d = {d}, η = {eta:.3}) | {bh:.4} (d = {d_bh:.4}, η = {eta_bh:.3}) |",
            shown(col(&|r| r.temp), 4)
        ));
        ui.say(line);
    }
    Ok(())
}
