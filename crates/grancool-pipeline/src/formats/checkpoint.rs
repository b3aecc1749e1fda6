//! The MD checkpoint (`checkpoint.parquet`, and `final.parquet` at the end
//! of a run): a snapshot (`snapshot/1`, with the run's protocol keys) plus
//! the neighbour list's reference positions `xr yr zr` and the engine's
//! counters as `md.*` keys, from which a run continues bit-identically.
//! While the event engine runs, the particles' free flights come as well:
//! `xs ys zs` (each position at its stamp step) and `stamp`; the snapshot columns `x y z` hold the positions at the
//! checkpoint's step, as in every snapshot.

use grancool_core::RunMeta;
use grancool_md::{EngineState, Flight};

use grancool_io::{Column, FileError, Table, snapshot_from_table, snapshot_table};

/// The name, in an md run folder, of the state at the end of the
/// relaxation, in this layout (`stages::md`).
pub const RELAXED_FILE: &str = "relaxed.parquet";

/// The engine's state as a checkpoint table, with the snapshot keys of `meta`.
pub(crate) fn checkpoint_table(state: EngineState, meta: &RunMeta) -> Table {
    let mut t = snapshot_table(&state.particles, meta);
    let [xr, yr, zr] = state.x_ref;
    t.push("xr", Column::F64(xr));
    t.push("yr", Column::F64(yr));
    t.push("zr", Column::F64(zr));
    t.set_meta("md.w_friction", state.w_friction);
    t.set_meta("md.e0", state.e0);
    t.set_meta("md.n_rebuilds", state.n_rebuilds);
    t.set_meta("md.disp_bound", state.disp_bound);
    t.set_meta("md.n_steps", state.n_steps);
    t.set_meta("md.dt_level", state.dt_level);
    t.set_meta("md.event_steps", state.event_steps);
    if let Some(f) = state.flight {
        let [xs, ys, zs] = f.x0;
        t.push("xs", Column::F64(xs));
        t.push("ys", Column::F64(ys));
        t.push("zs", Column::F64(zs));
        t.push("stamp", Column::U64(f.stamp));
    }
    t
}

/// The engine's state and the snapshot keys of a checkpoint table.
pub(crate) fn checkpoint_state(t: &Table) -> Result<(EngineState, RunMeta), FileError> {
    let (particles, meta) = snapshot_from_table(t)?;
    let state = EngineState {
        particles,
        x_ref: [
            t.f64("xr")?.to_vec(),
            t.f64("yr")?.to_vec(),
            t.f64("zr")?.to_vec(),
        ],
        step: meta.step,
        n_steps: t.meta_parse("md.n_steps")?,
        dt_level: t.meta_parse("md.dt_level")?,
        w_friction: t.meta_parse("md.w_friction")?,
        e0: t.meta_parse("md.e0")?,
        n_rebuilds: t.meta_parse("md.n_rebuilds")?,
        disp_bound: t.meta_parse("md.disp_bound")?,
        // Checkpoints from before the event engine have neither.
        event_steps: if t.meta_str("md.event_steps").is_ok() {
            t.meta_parse("md.event_steps")?
        } else {
            0
        },
        flight: if t.has_column("stamp") {
            Some(Flight {
                x0: [
                    t.f64("xs")?.to_vec(),
                    t.f64("ys")?.to_vec(),
                    t.f64("zs")?.to_vec(),
                ],
                stamp: t.u64("stamp")?.to_vec(),
            })
        } else {
            None
        },
    };
    Ok((state, meta))
}
