//! `grancool export`: snapshots as frames of a text trajectory that OVITO,
//! VMD and ase read, by the extension of `--out`:
//!
//! - `.xyz`: extended XYZ, one frame per snapshot, with the periodic box,
//!   the time (`Time`, always a float), the velocities and the particle ids.
//!   The velocities are written twice: as `vel` (OVITO, VMD) and as `masses`
//!   and `momenta`, the arrays from which ase's `get_velocities()` computes
//!   them.
//! - `.dump` or `.lammpstrj`: LAMMPS `dump custom` (`ITEM: TIME`, as
//!   `dump_modify time yes` writes it, then `TIMESTEP`, the box `pp pp pp`,
//!   and `ATOMS id type x y z vx vy vz xu yu zu`), which ase reads as
//!   `lammps-dump-text` and OVITO as a LAMMPS dump. Its ids are grancool's
//!   plus one (LAMMPS counts from 1), every particle of type 1.
//! - `.gsd`: HOOMD-blue's GSD (schema `hoomd`), which OVITO and the `gsd`
//!   Python package read: per frame the step, the box (centred on the
//!   origin, as HOOMD's), the positions shifted by −L/2, the velocities, the
//!   images (from the unwrapped positions), the diameter r1 and mass, in
//!   32-bit floats, particles sorted by id (their grancool ids in
//!   `log/particles/id`), and `log/grancool/t`, `seed` and `mu`.
//!
//! `--t-min`, `--t-max`, `--every K` and `--last K` select the frames, in
//! that order (the times from the snapshots themselves).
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
    /// Output file: .xyz (extended XYZ), .dump / .lammpstrj (LAMMPS dump custom) or .gsd (HOOMD-blue's GSD).
    #[arg(long)]
    pub out: PathBuf,
    /// Only frames at t >= T_MIN.
    #[arg(long)]
    pub t_min: Option<f64>,
    /// Only frames at t <= T_MAX.
    #[arg(long)]
    pub t_max: Option<f64>,
    /// Every K-th of the frames left (the first, the (K+1)-th, ...).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Only the last K of the frames left.
    #[arg(long)]
    pub last: Option<usize>,
}

/// The trajectory formats, by extension.
#[derive(Clone, Copy, PartialEq)]
enum Format {
    Xyz,
    LammpsDump,
    Gsd,
}

/// A float's text that reads back as a float (`12.0`, not `12`).
fn float_text(x: f64) -> String {
    format!("{x:?}")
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
    let format = match a.out.extension().and_then(|e| e.to_str()) {
        Some("xyz") => Format::Xyz,
        Some("dump" | "lammpstrj") => Format::LammpsDump,
        Some("gsd") => Format::Gsd,
        _ => bail!(
            "{}: --out writes extended XYZ (.xyz), a LAMMPS dump (.dump, .lammpstrj) or GSD (.gsd)",
            a.out.display()
        ),
    };
    let picked = pick_frames(&a, &files)?;
    let mut text = Vec::new();
    // Per id: (last wrapped position, unwrapped position).
    let mut track = Track::default();
    let mut worst: f64 = 0.0;
    let mut gsd_frames = Vec::new();
    for f in &picked {
        let (p, meta) = grancool_io::read_snapshot(f)?;
        let l = meta.simbox.l;
        if format == Format::Gsd {
            gsd_frames.push(gsd_frame(&p, &meta, &mut track, &mut worst));
            continue;
        }
        match format {
            Format::Xyz => {
                writeln!(text, "{}", p.len())?;
                writeln!(
                    text,
                    "Lattice=\"{l} 0 0 0 {l} 0 0 0 {l}\" \
                     Properties=species:S:1:pos:R:3:vel:R:3:id:I:1:unwrapped:R:3:masses:R:1:momenta:R:3 \
                     Time={} step={} seed={} mu={} pbc=\"T T T\"",
                    float_text(meta.t),
                    meta.step,
                    meta.seed,
                    meta.model.mu
                )?;
            }
            Format::LammpsDump => {
                writeln!(
                    text,
                    "ITEM: TIME\n{}\nITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{}\n\
                     ITEM: BOX BOUNDS pp pp pp\n0 {l}\n0 {l}\n0 {l}\n\
                     ITEM: ATOMS id type x y z vx vy vz xu yu zu",
                    float_text(meta.t),
                    meta.step,
                    p.len()
                )?;
            }
            Format::Gsd => unreachable!("written above"),
        }
        let m = meta.model.mass;
        for i in 0..p.len() {
            let r = p.pos(i);
            let u = unwrapped(&mut track, p.id[i], r, meta.simbox, &mut worst);
            match format {
                Format::Xyz => writeln!(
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
                )?,
                // LAMMPS ids start at 1; type 1 for every particle.
                Format::LammpsDump => writeln!(
                    text,
                    "{} 1 {} {} {} {} {} {} {} {} {}",
                    u64::from(p.id[i]) + 1,
                    r[0],
                    r[1],
                    r[2],
                    p.vx[i],
                    p.vy[i],
                    p.vz[i],
                    u[0],
                    u[1],
                    u[2]
                )?,
                Format::Gsd => unreachable!("written above"),
            }
        }
    }
    if worst > 0.25 {
        grancool_pipeline::err_line(&format!(
            "warning: some particle moved {worst:.2} of the box between two frames; its unwrapped \
             position may be off by a box"
        ));
    }
    if format == Format::Gsd {
        let app = format!("grancool {}", env!("CARGO_PKG_VERSION"));
        grancool_io::write_gsd(&a.out, &app, &gsd_frames)?;
    } else {
        grancool_io::atomic_write(&a.out, |mut w| w.write_all(&text))?;
    }
    ui.say(format!(
        "wrote {}: {} of {} frames",
        a.out.display(),
        picked.len(),
        files.len()
    ));
    Ok(())
}

/// The files that become frames: all, or (with a selection) those the
/// flags pick by the snapshots' own times, read once for them first.
fn pick_frames<'f>(a: &ExportArgs, files: &'f [PathBuf]) -> Result<Vec<&'f PathBuf>> {
    for (flag, v) in [("--t-min", a.t_min), ("--t-max", a.t_max)] {
        if v.is_some_and(|t| !t.is_finite()) {
            bail!("{flag}: must be a finite time");
        }
    }
    if a.every == 0 {
        bail!("--every: at least 1 (every frame)");
    }
    if a.last == Some(0) {
        bail!("--last: at least 1 frame");
    }
    // Which files become frames: all, or (with a selection) those the flags
    // pick by the snapshots' own times, read once for them first. Frames
    // are then read one at a time: memory holds one snapshot.
    let selecting = a.t_min.is_some() || a.t_max.is_some() || a.every > 1 || a.last.is_some();
    let mut picked: Vec<&PathBuf> = files.iter().collect();
    if selecting {
        let mut kept = Vec::with_capacity(files.len());
        for f in files {
            let t = grancool_io::read_snapshot(f)?.1.t;
            if a.t_min.is_none_or(|lo| t >= lo) && a.t_max.is_none_or(|hi| t <= hi) {
                kept.push(f);
            }
        }
        picked = kept.into_iter().step_by(a.every).collect();
        if let Some(k) = a.last {
            picked.drain(..picked.len().saturating_sub(k));
        }
    }
    if picked.is_empty() {
        bail!(
            "no frame left of {} snapshots after --t-min, --t-max, --every and --last",
            files.len()
        );
    }
    Ok(picked)
}

/// Per id: (last wrapped position, unwrapped position).
type Track = std::collections::HashMap<u32, ([f64; 3], [f64; 3])>;

/// Particle `id`'s unwrapped position at wrapped `r`: its last one plus
/// the minimum-image displacement since (`r` itself at its first frame);
/// `worst` keeps the largest displacement a component made, in boxes.
fn unwrapped(
    track: &mut Track,
    id: u32,
    r: [f64; 3],
    simbox: grancool_core::SimBox,
    worst: &mut f64,
) -> [f64; 3] {
    let u = match track.get(&id) {
        Some((prev, u)) => {
            let mut d = [0.0f64; 3];
            for q in 0..3 {
                d[q] = simbox.min_image(r[q] - prev[q]);
                *worst = worst.max(d[q].abs() / simbox.l);
            }
            [u[0] + d[0], u[1] + d[1], u[2] + d[2]]
        }
        None => r,
    };
    track.insert(id, (r, u));
    u
}

/// One snapshot as a GSD frame of the hoomd schema (module docs), the
/// unwrapped positions carried in `track` as the text formats carry them.
fn gsd_frame(
    p: &grancool_core::Particles,
    meta: &grancool_core::RunMeta,
    track: &mut Track,
    worst: &mut f64,
) -> Vec<grancool_io::GsdChunk> {
    use grancool_io::{GsdChunk, GsdData};
    let l = meta.simbox.l;
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by_key(|&i| p.id[i]);
    let (mut pos, mut vel, mut image) = (Vec::new(), Vec::new(), Vec::new());
    for &i in &order {
        let r = p.pos(i);
        let u = unwrapped(track, p.id[i], r, meta.simbox, worst);
        for q in 0..3 {
            pos.push((r[q] - 0.5 * l) as f32);
            image.push(((u[q] - r[q]) / l).round() as i32);
        }
        vel.extend([p.vx[i] as f32, p.vy[i] as f32, p.vz[i] as f32]);
    }
    let n = p.len();
    let c = |name: &str, m: u32, data: GsdData| GsdChunk {
        name: name.into(),
        m,
        data,
    };
    vec![
        c("configuration/step", 1, GsdData::U64(vec![meta.step])),
        c("configuration/dimensions", 1, GsdData::U8(vec![3])),
        c(
            "configuration/box",
            1,
            GsdData::F32(vec![l as f32, l as f32, l as f32, 0.0, 0.0, 0.0]),
        ),
        c("particles/N", 1, GsdData::U32(vec![n as u32])),
        c("particles/position", 3, GsdData::F32(pos)),
        c("particles/velocity", 3, GsdData::F32(vel)),
        c("particles/image", 3, GsdData::I32(image)),
        c(
            "particles/diameter",
            1,
            GsdData::F32(vec![meta.model.r1 as f32; n]),
        ),
        c(
            "particles/mass",
            1,
            GsdData::F32(vec![meta.model.mass as f32; n]),
        ),
        c(
            "log/particles/id",
            1,
            GsdData::U32(order.iter().map(|&i| p.id[i]).collect()),
        ),
        c("log/grancool/t", 1, GsdData::F64(vec![meta.t])),
        c("log/grancool/seed", 1, GsdData::U64(vec![meta.seed])),
        c("log/grancool/mu", 1, GsdData::F64(vec![meta.model.mu])),
    ]
}
