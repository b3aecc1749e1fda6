//! `grancool md`: the md stage (grancool-pipeline's `stages::md`) on one
//! snapshot, with parameters from flags and a YAML file.
//!
//! Files in `--out`:
//! - `snap_NNN.parquet`: snapshots (schema `snapshot/1`) at the scheduled
//!   times, NNN counting the schedule;
//! - `thermo.parquet`: the thermo table (schema `thermo/1`, docs/schemas.md);
//! - `checkpoint.parquet`: the last checkpoint, a snapshot plus the reference
//!   positions `xr yr zr` of the neighbour list, the run's counters and the
//!   displacement bound; a resumed run continues from it bit-identically;
//! - `final.parquet`: the final state (a checkpoint at t_end), from which
//!   `--resume` with a later `--t-end` extends a finished run;
//! - `md.done`: written last; its presence means the run finished. A folder
//!   holds one run: md refuses one that holds another run's files.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use grancool_md::{DEFAULT_MU, EngineMode, MdParams, Protocol, Scheme};
use grancool_pipeline::stages::md::MdStage;
use grancool_pipeline::{Ui, paramfile};
use serde::Deserialize;

#[derive(Args, Default)]
#[command(allow_negative_numbers = true)]
pub struct MdArgs {
    /// Input snapshot (from `grancool init`, or any valid snapshot file).
    #[arg(long)]
    pub input: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// YAML file with any of the keys below (flags win).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Friction coefficient of the cooling stage [default: 0.1].
    #[arg(long, allow_negative_numbers = true)]
    pub mu: Option<f64>,
    /// Elastic relaxation time before t = 0 [default: 50].
    #[arg(long, allow_negative_numbers = true)]
    pub t_relax: Option<f64>,
    /// End of the cooling [default: 300].
    #[arg(long, allow_negative_numbers = true)]
    pub t_end: Option<f64>,
    /// Time step [default: the input's dt]; with --dt-max, the base step.
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Longest step of the adaptive step rule, a whole multiple of dt
    /// [default: none: every step is dt, the paper's protocol].
    #[arg(long, allow_negative_numbers = true)]
    pub dt_max: Option<f64>,
    /// Steps per contact of the adaptive rule [default: 24].
    #[arg(long)]
    pub dt_steps_per_contact: Option<f64>,
    /// Steps between thermo rows [default: 200].
    #[arg(long)]
    pub thermo_every: Option<u64>,
    /// Snapshots per decade of t [default: 4].
    #[arg(long)]
    pub snapshots_per_decade: Option<u32>,
    /// Earliest logarithmic snapshot time [default: 0.1].
    #[arg(long)]
    pub snapshot_t_min: Option<f64>,
    /// Verlet skin [default: 0.2].
    #[arg(long)]
    pub skin: Option<f64>,
    /// Friction scheme: split or half-step [default: split].
    #[arg(long)]
    pub scheme: Option<String>,
    /// Integrator: stepped (every particle every step), event (only the
    /// particles in contact; free flights implicit) or auto (stepped while
    /// contacts are many, event once they are few) [default: auto].
    #[arg(long)]
    pub engine: Option<String>,
    /// Wall seconds between checkpoints [default: 60].
    #[arg(long)]
    pub checkpoint_secs: Option<f64>,
    /// Steps between checkpoints (in addition to the wall-time rule).
    #[arg(long)]
    pub checkpoint_steps: Option<u64>,
    /// Continue from the checkpoint in --out, if there is one.
    #[arg(long)]
    pub resume: bool,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct MdFile {
    mu: Option<f64>,
    t_relax: Option<f64>,
    t_end: Option<f64>,
    dt: Option<f64>,
    dt_max: Option<f64>,
    dt_steps_per_contact: Option<f64>,
    thermo_every: Option<u64>,
    snapshots_per_decade: Option<u32>,
    snapshot_t_min: Option<f64>,
    skin: Option<f64>,
    scheme: Option<String>,
    engine: Option<String>,
    checkpoint_secs: Option<f64>,
    checkpoint_steps: Option<u64>,
}

pub fn run(a: MdArgs, ui: Ui) -> Result<()> {
    let f: MdFile = match &a.params {
        Some(p) => paramfile::read(p)?,
        None => MdFile::default(),
    };
    let (p0, meta0) = grancool_io::read_snapshot(&a.input)?;
    let d = Protocol::default();
    let proto = Protocol {
        t_relax: a.t_relax.or(f.t_relax).unwrap_or(d.t_relax),
        t_end: a.t_end.or(f.t_end).unwrap_or(d.t_end),
        dt: a.dt.or(f.dt).unwrap_or(meta0.dt),
        dt_max: a.dt_max.or(f.dt_max),
        dt_steps_per_contact: a
            .dt_steps_per_contact
            .or(f.dt_steps_per_contact)
            .unwrap_or(d.dt_steps_per_contact),
        thermo_every: a.thermo_every.or(f.thermo_every).unwrap_or(d.thermo_every),
        snapshots_per_decade: a
            .snapshots_per_decade
            .or(f.snapshots_per_decade)
            .unwrap_or(d.snapshots_per_decade),
        snapshot_t_min: a
            .snapshot_t_min
            .or(f.snapshot_t_min)
            .unwrap_or(d.snapshot_t_min),
        ..d
    };
    proto.validate()?;
    // The cooling's model: the input's, with this run's mu.
    let mut model = meta0.model;
    model.mu = a.mu.or(f.mu).unwrap_or(DEFAULT_MU);
    let mut params = MdParams::new(model, proto.dt);
    params.dt_rule = proto.dt_rule()?;
    params.skin = a.skin.or(f.skin).unwrap_or(params.skin);
    if let Some(s) = a.scheme.as_deref().or(f.scheme.as_deref()) {
        params.scheme = Scheme::parse(s)?;
    }
    params.engine = EngineMode::parse(
        a.engine
            .as_deref()
            .or(f.engine.as_deref())
            .unwrap_or("auto"),
    )?;
    params.validate()?;
    let ckpt_secs = a.checkpoint_secs.or(f.checkpoint_secs).unwrap_or(60.0);
    let least = grancool_pipeline::config::MIN_CHECKPOINT_SECS;
    if !(ckpt_secs.is_finite() && ckpt_secs >= least) {
        anyhow::bail!(
            "parameter `checkpoint_secs`: {ckpt_secs} must be a finite number of seconds, at \
             least {least} (each checkpoint writes the whole state)"
        );
    }
    let ckpt_steps = a.checkpoint_steps.or(f.checkpoint_steps);
    let stage = MdStage {
        input: a.input.clone(),
        out: a.out.clone(),
        proto,
        params,
        base: meta0,
    };
    stage.execute(p0, a.resume, ckpt_secs, ckpt_steps, ui)
}
