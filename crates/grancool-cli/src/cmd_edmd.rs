//! `grancool edmd`: a snapshot's late stage run by the event-driven engine
//! without a global step (grancool-md's `Edmd`: each isolated contact one
//! exact event, the rest stepped in clusters). Not yet an engine of `md`:
//! it has no thermo rows, checkpoints or relaxation; it prints what a run
//! cost and how its contacts went, and writes the final state.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use grancool_md::Edmd;
use grancool_pipeline::Ui;

#[derive(Args)]
pub(crate) struct EdmdArgs {
    /// The snapshot to start from (an md snapshot or final.parquet).
    #[arg(long)]
    input: PathBuf,
    /// Coefficient of solid friction μ of the run.
    #[arg(long)]
    mu: f64,
    /// Time units to run from the snapshot's time.
    #[arg(long)]
    time: f64,
    /// The clusters' step [default: the snapshot's dt].
    #[arg(long)]
    dt: Option<f64>,
    /// Write the final state here (a snapshot file).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub(crate) fn run(a: &EdmdArgs, ui: Ui) -> Result<()> {
    let (p, meta) = grancool_io::read_snapshot(&a.input)?;
    let dt = a.dt.unwrap_or(meta.dt);
    if !(a.time > 0.0 && a.time.is_finite()) {
        bail!(
            "--time: must be a positive number of time units, got {}",
            a.time
        );
    }
    if !(dt > 0.0 && dt.is_finite()) {
        bail!("--dt: must be positive, got {dt}");
    }
    let mut model = meta.model;
    model.mu = a.mu;
    model
        .validate()
        .map_err(|e| anyhow::anyhow!("--mu: {}", e.problem))?;
    let n0 = (meta.t / dt).round() as u64;
    let steps = (a.time / dt).round() as u64;
    let built = Instant::now();
    let mut e = Edmd::new(&p, meta.simbox, model, dt, n0)
        .with_context(|| format!("{}: cannot start the engine", a.input.display()))?;
    let build_secs = built.elapsed().as_secs_f64();
    let en0 = e.energy();
    let e0 = en0.e_kin + en0.e_pot;
    let mut pb = grancool_pipeline::progress_bar(
        "edmd",
        steps,
        "{prefix} edmd [{bar:30}] {percent}% {msg} ETA {eta} [{elapsed_precise}]",
    );
    let start = Instant::now();
    let chunk = (steps / 200).max(1);
    let mut done = 0;
    while done < steps {
        done = (done + chunk).min(steps);
        e.advance(n0 + done)?;
        let c = e.counts();
        let secs = start.elapsed().as_secs_f64().max(1e-9);
        pb.set_position_with(done, false, || {
            format!(
                "t = {:.3}, {:.3e} collisions/s, {:.2} time units/s",
                e.t(),
                (c.touches + c.joined) as f64 / secs,
                done as f64 * dt / secs
            )
        });
    }
    pb.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let c = e.counts();
    let en = e.energy();
    let collisions = c.touches + c.joined;
    let (pairs, clustered) = e.in_contact();
    ui.say(format!(
        "edmd: N = {}, t = {} to {}, mu = {}: {wall:.3} s ({build_secs:.3} s to start), {:.4} time units/s",
        p.len(),
        meta.t,
        e.t(),
        a.mu,
        a.time / wall
    ));
    ui.say(format!(
        "collisions {collisions} ({:.4e}/s, {:.3} µs each): {} solved whole, {} of them \
         interrupted into clusters, {} refused, {} begun in clusters; {} ticks, {} crossings, \
         {} events ({} stale, {} queued); now {pairs} pairs in contact, {clustered} particles in clusters",
        collisions as f64 / wall,
        1e6 * wall / collisions.max(1) as f64,
        c.exact,
        c.interrupted,
        c.refused,
        c.joined,
        c.ticks,
        c.crossings,
        c.events,
        c.stale,
        e.queue_len()
    ));
    let bal = en.e_kin + en.e_pot + en.w_friction - e0;
    ui.say(format!(
        "T {:.6e} -> {:.6e}; energy balance (E_kin + E_pot + W - E_0) / E_0 = {:.3e}",
        p.temperature(model.mass),
        e.particles().temperature(model.mass),
        bal / e0
    ));
    if let Some(out) = &a.out {
        let mut m = meta.clone();
        m.t = e.t();
        m.model = model;
        m.dt = dt;
        m.writer = format!("grancool edmd {}", env!("CARGO_PKG_VERSION"));
        grancool_io::write_snapshot(out, &e.particles(), &m)?;
        ui.say(format!("wrote {}", out.display()));
    }
    Ok(())
}
