//! `grancool init`: the initial state as a snapshot file.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use grancool_core::Model;
use grancool_init::InitParams;
use serde::Deserialize;

use grancool_pipeline::{Ui, paramfile};

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct InitArgs {
    /// YAML file with any of the keys below (flags given on the command line win).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Number of particles N.
    #[arg(long)]
    n: Option<usize>,
    /// Number density N / L³ [default: 0.514].
    #[arg(long)]
    density: Option<f64>,
    /// Seed of the ensemble member [default: 1].
    #[arg(long)]
    seed: Option<u64>,
    /// Initial speed of every particle [default: √3, T0 = 1].
    #[arg(long)]
    v0: Option<f64>,
    /// Hard-core diameter R1 [default: 1].
    #[arg(long)]
    r1: Option<f64>,
    /// Outer shell radius R2, also the smallest start distance [default: 1.1].
    #[arg(long)]
    r2: Option<f64>,
    /// Shell amplitude V0 [default: 10].
    #[arg(long)]
    v0_shell: Option<f64>,
    /// Time step recorded for the MD stage [default: 0.0005].
    #[arg(long)]
    dt: Option<f64>,
    /// Output snapshot file.
    #[arg(long)]
    out: PathBuf,
}

/// The keys of an init parameter file.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct InitFile {
    n: Option<usize>,
    density: Option<f64>,
    seed: Option<u64>,
    v0: Option<f64>,
    r1: Option<f64>,
    r2: Option<f64>,
    v0_shell: Option<f64>,
    dt: Option<f64>,
    max_sweeps: Option<usize>,
}

pub fn run(a: InitArgs, ui: Ui) -> Result<()> {
    let f: InitFile = match &a.params {
        Some(p) => paramfile::read(p)?,
        None => InitFile::default(),
    };
    let d = InitParams::default();
    let model = Model {
        r1: a.r1.or(f.r1).unwrap_or(1.0),
        r2: a.r2.or(f.r2).unwrap_or(1.1),
        v0_shell: a.v0_shell.or(f.v0_shell).unwrap_or(10.0),
        ..Model::default()
    };
    model.validate()?;
    let dt = a.dt.or(f.dt).unwrap_or(0.0005);
    grancool_core::validate_positive("dt", dt)?;
    let Some(n) = a.n.or(f.n) else {
        bail!("parameter `n`: give the number of particles with --n or in --params");
    };
    let p = InitParams {
        n,
        density: a.density.or(f.density).unwrap_or(d.density),
        seed: a.seed.or(f.seed).unwrap_or(d.seed),
        v0: a.v0.or(f.v0).unwrap_or(d.v0),
        min_distance: model.r2,
        max_sweeps: f.max_sweeps.unwrap_or(d.max_sweeps),
        ..d
    };
    grancool_pipeline::stages::init::make(&p, model, dt, &a.out, ui)
}
