//! The init stage: the initial state of physics §3 (steps 1-2) into one
//! snapshot file.

use std::time::Instant;

use anyhow::Result;
use grancool_core::{Model, RunMeta};
use grancool_init::{InitParams, Placed, Placement, initial_state_with_progress};

use crate::term::progress;
use crate::term::ui::Ui;

/// Makes the initial state of `p` and writes it to `out`.
/// What the melt holds per particle, generously (bytes).
const INIT_BYTES_PER_PARTICLE: u64 = 160;

pub fn make(p: &InitParams, model: Model, dt: f64, out: &std::path::Path, ui: Ui) -> Result<()> {
    // Refused before the first allocation that grows with N: positions,
    // velocities, the lattice and the cell lists of the melt.
    let need = (p.n as u64).saturating_mul(INIT_BYTES_PER_PARTICLE);
    if let Some(avail) = crate::file::config::available_memory()
        && need > avail
    {
        anyhow::bail!(
            "`n`: N = {} needs about {:.1} GB to initialise, and this machine has {:.1} GB \
             available",
            p.n,
            need as f64 / 1e9,
            avail as f64 / 1e9
        );
    }
    let start = Instant::now();
    let mut pb = match p.placement {
        Placement::Random => progress::bar(
            "init",
            p.n as u64,
            "{prefix} init {wide_bar} {pos}/{len} centres placed, {msg} [{elapsed_precise}, ETA {eta}]",
        ),
        Placement::Melted => progress::bar(
            "init",
            p.max_sweeps as u64,
            "{prefix} init {spinner} melting the lattice: sweep {pos} of at most {len}, {msg} [{elapsed_precise}]",
        ),
    };
    let (parts, simbox, placed) = initial_state_with_progress(p, &mut |m| match m {
        Placed::Inserted(i) => {
            pb.set_position(i.placed as u64);
            pb.set_message(format!("{} darts", i.attempts));
        }
        Placed::Melted(m) => {
            pb.set_position(m.sweeps as u64);
            pb.set_message(format!(
                "Bragg intensity {:.1} (melted below {})",
                m.bragg, p.melt_bragg
            ));
        }
    })?;
    pb.finish_and_clear();
    let mut meta = RunMeta::new(simbox, p.seed, model, dt, "grancool init");
    meta.extra.insert("init.v0".into(), p.v0.to_string());
    meta.extra
        .insert("init.density".into(), p.density.to_string());
    meta.extra
        .insert("init.placement".into(), p.placement.to_string());
    let how = match placed {
        Placed::Inserted(i) => {
            meta.extra
                .insert("init.attempts".into(), i.attempts.to_string());
            format!(
                "random sequential addition, {:.1} darts a particle",
                i.attempts as f64 / p.n as f64
            )
        }
        Placed::Melted(m) => {
            meta.extra
                .insert("init.mc_sweeps".into(), m.sweeps.to_string());
            meta.extra.insert("init.bragg".into(), m.bragg.to_string());
            format!("{} melting sweeps (Bragg {:.2})", m.sweeps, m.bragg)
        }
    };
    grancool_io::write_snapshot(out, &parts, &meta)?;
    ui.outcome(format!(
        "wrote {}: N = {}, L = {:.4}, T = {:.4}, {how}, {:.2} s",
        crate::term::ui::shown(out),
        parts.len(),
        simbox.l,
        parts.temperature(model.mass),
        start.elapsed().as_secs_f64()
    ));
    Ok(())
}
