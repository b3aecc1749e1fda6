//! `grancool export`: snapshots as extended XYZ, the text format OVITO, VMD
//! and ase read: one frame per snapshot, with the periodic box, the time,
//! the velocities and the particle ids.
//!
//! Either `--input SNAP...` (snapshot files, in the order given) or a
//! pipeline and a member (`PIPELINE.yaml --member mu=0.1,seed=1`, and
//! `n=N` for a pipeline with several sizes): that member's cached
//! snapshots, in time order.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;

use crate::{Ui, pipeline};

#[derive(Args)]
pub struct ExportArgs {
    /// A pipeline YAML file, with --member.
    pub pipeline: Option<PathBuf>,
    /// The member of the pipeline: `mu=0.1,seed=1` (and `n=N` with several sizes).
    #[arg(long)]
    pub member: Option<String>,
    /// Snapshot files instead of a pipeline member.
    #[arg(long, num_args = 1..)]
    pub input: Vec<PathBuf>,
    /// Output file (.xyz).
    #[arg(long)]
    pub out: PathBuf,
}

/// The snapshot files of a pipeline's member given as `mu=..,seed=..`.
fn member_snapshots(yaml: &std::path::Path, spec: &str) -> Result<Vec<PathBuf>> {
    let p = pipeline::load(yaml)?;
    let members = pipeline::members(&p)?;
    let picked = pipeline::select(&members, spec)
        .with_context(|| format!("{}: --member", yaml.display()))?;
    let m = picked[0];
    let cache = pipeline::Cache::new(&p.data);
    if cache.check("md", &m.keys["md"]) != pipeline::Entry::Fresh {
        bail!(
            "{}: md of {} is not cached; run the pipeline first",
            yaml.display(),
            m.label()
        );
    }
    pipeline::sorted_files(&cache.dir("md", &m.keys["md"]), "snap_")
}

pub fn run(a: ExportArgs, ui: Ui) -> Result<()> {
    let files = match (&a.pipeline, &a.member, a.input.is_empty()) {
        (Some(y), Some(spec), true) => member_snapshots(y, spec)?,
        (None, None, false) => a.input.clone(),
        _ => bail!("give either PIPELINE.yaml with --member, or --input SNAPSHOT..."),
    };
    if a.out.extension().is_none_or(|e| e != "xyz") {
        bail!("{}: --out writes extended XYZ (.xyz) only", a.out.display());
    }
    let mut text = Vec::new();
    for f in &files {
        let (p, meta) = grancool_io::read_snapshot(f)?;
        let l = meta.simbox.l;
        writeln!(text, "{}", p.len())?;
        writeln!(
            text,
            "Lattice=\"{l} 0 0 0 {l} 0 0 0 {l}\" Properties=species:S:1:pos:R:3:vel:R:3:id:I:1 \
             Time={} step={} seed={} mu={} pbc=\"T T T\"",
            meta.t, meta.step, meta.seed, meta.model.mu
        )?;
        for i in 0..p.len() {
            writeln!(
                text,
                "X {} {} {} {} {} {} {}",
                p.x[i], p.y[i], p.z[i], p.vx[i], p.vy[i], p.vz[i], p.id[i]
            )?;
        }
    }
    grancool_io::atomic_write(&a.out, |mut w| {
        w.write_all(&text).map_err(|e| e.to_string())
    })?;
    ui.say(format!("wrote {}: {} frames", a.out.display(), files.len()));
    Ok(())
}
