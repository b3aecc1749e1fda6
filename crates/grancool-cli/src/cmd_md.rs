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
use grancool_md::{DEFAULT_MU, Protocol};
use grancool_pipeline::Layers;
use grancool_pipeline::Ui;
use grancool_pipeline::stages::md::MdStage;
use serde::{Deserialize, Serialize};

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub(crate) struct MdArgs {
    /// Input snapshot (from `grancool init`, or any valid snapshot file).
    #[arg(long)]
    pub input: PathBuf,
    /// Print the thermo table on stdout as it runs, every K-th row
    /// (`--thermo` alone: every row): the table thermo.log keeps.
    #[arg(long, value_name = "K", num_args = 0..=1, default_value_t = 0, default_missing_value = "1")]
    pub thermo: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// YAML file with any of the keys below (flags given on the command line win).
    #[arg(long)]
    pub params: Option<PathBuf>,
    #[command(flatten)]
    pub run: MdRun,
    /// The protocol: the pipeline file's `protocol` keys (docs/pipeline.md).
    #[command(flatten)]
    pub protocol: Protocol,
    /// Continue from the checkpoint in --out, if there is one.
    #[arg(long)]
    pub resume: bool,
}

/// This command's own keys besides the protocol's (in a pipeline, mu is
/// the ensemble's axis).
#[derive(Args, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct MdRun {
    /// Friction coefficient of the cooling stage.
    #[arg(long, default_value_t = DEFAULT_MU)]
    pub mu: f64,
    /// Steps between checkpoints (in addition to the wall-time rule).
    #[arg(long)]
    pub checkpoint_steps: Option<u64>,
}

impl Default for MdRun {
    fn default() -> Self {
        Self {
            mu: DEFAULT_MU,
            checkpoint_steps: None,
        }
    }
}

pub(crate) fn run(a: MdArgs, given: &[String], ui: Ui) -> Result<()> {
    let mut layers = Layers::new(a.params.as_deref(), given.to_vec())?;
    let extra: MdRun = layers.apply(&a.run)?;
    let dt_set = layers.has("dt");
    let mut proto: Protocol = layers.apply(&a.protocol)?;
    layers.finish()?;
    let (p0, meta0) = grancool_io::read_snapshot(&a.input)?;
    // md alone takes its step from the input unless told.
    if !dt_set {
        proto.dt = meta0.dt;
    }
    proto.validate()?;
    proto.check_length(grancool_pipeline::allow_long_runs())?;
    // The cooling's model: the input's, with this run's mu.
    let mut model = meta0.model;
    model.mu = extra.mu;
    let params = proto.md_params(model)?;
    params.validate()?;
    let ckpt_secs = proto.checkpoint_secs;
    let stage = MdStage {
        input: a.input.clone(),
        out: a.out.clone(),
        proto,
        params,
        input_sha: grancool_pipeline::stages::md::input_fingerprint(&p0),
        base: meta0,
    };
    stage.execute(p0, a.resume, ckpt_secs, extra.checkpoint_steps, ui)
}
