//! The MD checkpoint (`checkpoint.parquet`, and `final.parquet` at the end
//! of a run): a snapshot (`snapshot/1`, with the run's protocol keys) plus
//! the neighbour list's reference positions `xr yr zr` and the engine's
//! counters as `md.*` keys, from which a run continues bit-identically.

use grancool_core::RunMeta;
use grancool_md::EngineState;

use crate::{Column, FileError, Table, snapshot_from_table, snapshot_table};

/// The engine's state as a checkpoint table, with the snapshot keys of `meta`.
pub fn checkpoint_table(state: EngineState, meta: &RunMeta) -> Table {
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
    t
}

/// The engine's state and the snapshot keys of a checkpoint table.
pub fn checkpoint_state(t: &Table) -> Result<(EngineState, RunMeta), FileError> {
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
    };
    Ok((state, meta))
}
