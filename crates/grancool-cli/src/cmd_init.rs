//! `grancool init`: the initial state as a snapshot file.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use grancool_core::Model;
use grancool_init::InitParams;
use grancool_md::Protocol;
use serde::{Deserialize, Serialize};

use grancool_pipeline::Layers;
use grancool_pipeline::Ui;

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub(crate) struct InitArgs {
    /// YAML file with any of the keys below (flags given on the command line win).
    #[arg(long)]
    params: Option<PathBuf>,
    /// The placement: the pipeline file's `init` keys.
    #[command(flatten)]
    init: InitParams,
    /// The model: the pipeline file's `model` keys.
    #[command(flatten)]
    model: Model,
    #[command(flatten)]
    run: InitRun,
    /// Output snapshot file.
    #[arg(long)]
    out: PathBuf,
}

/// This command's own keys (in a pipeline: `ensemble.seeds`, `protocol.dt`).
#[derive(Args, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct InitRun {
    /// Seed of the ensemble member.
    #[arg(long, default_value_t = InitParams::default().seed)]
    seed: u64,
    /// Time step recorded for the MD stage.
    #[arg(long, default_value_t = Protocol::default().dt)]
    dt: f64,
}

impl Default for InitRun {
    fn default() -> Self {
        Self {
            seed: InitParams::default().seed,
            dt: Protocol::default().dt,
        }
    }
}

pub(crate) fn run(a: InitArgs, given: &[String], ui: Ui) -> Result<()> {
    let mut layers = Layers::new(a.params.as_deref(), given.to_vec())?;
    if !layers.has("n") {
        bail!("parameter `n`: give the number of particles with --n or in --params");
    }
    let model: Model = layers.apply(&a.model)?;
    let run: InitRun = layers.apply(&a.run)?;
    let init: InitParams = layers.apply(&a.init)?;
    layers.finish()?;
    model.validate()?;
    grancool_core::validate_positive("dt", run.dt)?;
    let p = InitParams {
        seed: run.seed,
        min_distance: model.r2,
        ..init
    };
    grancool_pipeline::stages::init::make(&p, model, run.dt, &a.out, ui)
}
