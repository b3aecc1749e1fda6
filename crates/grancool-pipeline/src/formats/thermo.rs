//! The thermo table (`thermo/1`, docs/schemas.md): one row per thermo
//! time of an MD run, written by the md stage and read back by a resume,
//! the extension of a finished run and the ensemble analysis.

use std::path::Path;

use grancool_md::ThermoRow;

use grancool_io::{Column, FileError, Table};

pub(crate) const THERMO_SCHEMA: &str = "thermo/1";

/// The thermo rows as a table (schema `thermo/1`).
pub(crate) fn thermo_table(rows: &[ThermoRow]) -> Table {
    let f = |g: fn(&ThermoRow) -> f64| Column::F64(rows.iter().map(g).collect());
    let u = |g: fn(&ThermoRow) -> u64| Column::U64(rows.iter().map(g).collect());
    let mut t = Table::new()
        .with("t", f(|r| r.t))
        .with("step", u(|r| r.step))
        .with("e_kin", f(|r| r.e_kin))
        .with("e_pot", f(|r| r.e_pot))
        .with("w_friction", f(|r| r.w_friction))
        .with("residual", f(|r| r.residual))
        .with("temperature", f(|r| r.temperature))
        .with("kurtosis", f(|r| r.kurtosis))
        .with("px", f(|r| r.momentum[0]))
        .with("py", f(|r| r.momentum[1]))
        .with("pz", f(|r| r.momentum[2]))
        .with("contacts", u(|r| r.contacts))
        .with("min_distance", f(|r| r.min_distance))
        .with("rebuilds", u(|r| r.rebuilds))
        .with("dt", f(|r| r.dt))
        .with("n_steps", u(|r| r.n_steps))
        .with("stuck", u(|r| r.stuck))
        .with("event_steps", u(|r| r.event_steps))
        .with("collisions", u(|r| r.collisions));
    t.set_meta("grancool.schema", THERMO_SCHEMA);
    t
}

/// Reads a thermo table back into rows.
pub(crate) fn read_thermo(path: &Path) -> Result<Vec<ThermoRow>, FileError> {
    let t = Table::read(path)?;
    let (tt, step, ek, ep, w, res, temp) = (
        t.f64("t")?,
        t.u64("step")?,
        t.f64("e_kin")?,
        t.f64("e_pot")?,
        t.f64("w_friction")?,
        t.f64("residual")?,
        t.f64("temperature")?,
    );
    let kurt = t.f64("kurtosis")?;
    let (dt, n_steps, stuck) = (t.f64("dt")?, t.u64("n_steps")?, t.u64("stuck")?);
    // Tables from before the event engine have no such column.
    let event_steps = if t.has_column("event_steps") {
        Some(t.u64("event_steps")?)
    } else {
        None
    };
    // Nor from before md counted collisions.
    let collisions = if t.has_column("collisions") {
        Some(t.u64("collisions")?)
    } else {
        None
    };
    let (px, py, pz, c, md, rb) = (
        t.f64("px")?,
        t.f64("py")?,
        t.f64("pz")?,
        t.u64("contacts")?,
        t.f64("min_distance")?,
        t.u64("rebuilds")?,
    );
    Ok((0..t.n_rows())
        .map(|k| ThermoRow {
            t: tt[k],
            step: step[k],
            e_kin: ek[k],
            e_pot: ep[k],
            w_friction: w[k],
            residual: res[k],
            temperature: temp[k],
            kurtosis: kurt[k],
            momentum: [px[k], py[k], pz[k]],
            contacts: c[k],
            min_distance: md[k],
            rebuilds: rb[k],
            dt: dt[k],
            n_steps: n_steps[k],
            stuck: stuck[k],
            event_steps: event_steps.map_or(0, |e| e[k]),
            collisions: collisions.map_or(0, |c| c[k]),
        })
        .collect())
}
