//! `grancool export`: snapshots as extended XYZ, the text format OVITO, VMD
//! and ase read: one frame per snapshot, with the periodic box, the time,
//! the velocities and the particle ids. The velocities are written twice:
//! as `vel` (OVITO, VMD) and as `masses` and `momenta`, the arrays from
//! which ase's `get_velocities()` computes them.
//!
//! Either `--input SNAP...` (snapshot files, in the order given) or a
//! pipeline and a member (`PIPELINE.yaml --member mu=0.1,seed=1`, and
//! `n=N` for a pipeline with several sizes): that member's cached
//! snapshots, in time order.
//!
//! Each frame also carries `unwrapped` positions: the first frame's wrapped
//! ones plus, frame after frame, each particle's minimum-image displacement
//! (matched by id), so a mean-square displacement can be taken from them.
//! That is exact while no particle moves half a box between two frames; a
//! larger step is reported (and is then ambiguous).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;

use grancool_pipeline::select;
use grancool_pipeline::{Cache, Entry, Stage, Ui, load, members, sorted_files};

#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub(crate) struct ExportArgs {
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
    let p = load(yaml)?;
    let members = members(&p)?;
    let picked = select(&members, spec).with_context(|| format!("{}: --member", yaml.display()))?;
    let m = picked[0];
    let cache = Cache::new(&p.data);
    if cache.check(Stage::Md, m.key(Stage::Md)) != Entry::Fresh {
        bail!(
            "{}: md of {} is not cached; run the pipeline first",
            yaml.display(),
            m.label()
        );
    }
    sorted_files(&cache.dir(Stage::Md, m.key(Stage::Md)), "snap_")
}

pub(crate) fn run(a: ExportArgs, ui: Ui) -> Result<()> {
    let files = match (&a.pipeline, &a.member, a.input.is_empty()) {
        (Some(y), Some(spec), true) => member_snapshots(y, spec)?,
        (None, None, false) => a.input.clone(),
        _ => bail!("give either PIPELINE.yaml with --member, or --input SNAPSHOT..."),
    };
    if a.out.extension().is_none_or(|e| e != "xyz") {
        bail!("{}: --out writes extended XYZ (.xyz) only", a.out.display());
    }
    let mut text = Vec::new();
    // Per id: (last wrapped position, unwrapped position).
    let mut track: std::collections::HashMap<u32, ([f64; 3], [f64; 3])> =
        std::collections::HashMap::default();
    let mut worst: f64 = 0.0;
    for f in &files {
        let (p, meta) = grancool_io::read_snapshot(f)?;
        let l = meta.simbox.l;
        writeln!(text, "{}", p.len())?;
        writeln!(
            text,
            "Lattice=\"{l} 0 0 0 {l} 0 0 0 {l}\" \
             Properties=species:S:1:pos:R:3:vel:R:3:id:I:1:unwrapped:R:3:masses:R:1:momenta:R:3 \
             Time={} step={} seed={} mu={} pbc=\"T T T\"",
            meta.t, meta.step, meta.seed, meta.model.mu
        )?;
        let m = meta.model.mass;
        for i in 0..p.len() {
            let r = p.pos(i);
            let u = match track.get(&p.id[i]) {
                Some((prev, u)) => {
                    let mut d = [0.0; 3];
                    for q in 0..3 {
                        d[q] = meta.simbox.min_image(r[q] - prev[q]);
                        worst = worst.max(d[q].abs() / l);
                    }
                    [u[0] + d[0], u[1] + d[1], u[2] + d[2]]
                }
                None => r,
            };
            track.insert(p.id[i], (r, u));
            writeln!(
                text,
                "X {} {} {} {} {} {} {} {} {} {} {m} {} {} {}",
                r[0],
                r[1],
                r[2],
                p.vx[i],
                p.vy[i],
                p.vz[i],
                p.id[i],
                u[0],
                u[1],
                u[2],
                m * p.vx[i],
                m * p.vy[i],
                m * p.vz[i]
            )?;
        }
    }
    if worst > 0.25 {
        grancool_pipeline::err_line(&format!(
            "warning: some particle moved {worst:.2} of the box between two frames; its unwrapped \
             position may be off by a box"
        ));
    }
    grancool_io::atomic_write(&a.out, |mut w| w.write_all(&text))?;
    ui.say(format!("wrote {}: {} frames", a.out.display(), files.len()));
    Ok(())
}
