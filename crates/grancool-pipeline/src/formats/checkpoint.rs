//! The MD checkpoint (`checkpoint.parquet`, and `final.parquet` at the end
//! of a run): a snapshot (`snapshot/1`, with the run's protocol keys) plus
//! the neighbour list's reference positions `xr yr zr` and the engine's
//! counters as `md.*` keys, from which a run continues bit-identically.
//! While the event engine runs, the particles' free flights come as well:
//! `xs ys zs` (each position at its stamp step) and `stamp`; the snapshot columns `x y z` hold the positions at the
//! checkpoint's step, as in every snapshot. The pairs in exact contacts
//! (`collisions: exact`) come as the key `md.held`: one record a pair,
//! `;`-separated, each `i,j,found,stamp_i,stamp_j,` and then x_i, x_j, v_i,
//! v_j, v_cap and μ as the 64-bit patterns of the floats in hexadecimal
//! (exact), their flights before the contact.

use grancool_core::RunMeta;
use grancool_md::{EngineState, Flight, HeldRecord};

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
    // Not `md.collisions`: that key was the protocol's collision mode in
    // files before 2026-12-24 (`protocol.collisions` now), which a count
    // overwrote.
    t.set_meta("md.n_collisions", state.collisions);
    if let Some(f) = state.flight {
        let [xs, ys, zs] = f.x0;
        t.push("xs", Column::F64(xs));
        t.push("ys", Column::F64(ys));
        t.push("zs", Column::F64(zs));
        t.push("stamp", Column::U64(f.stamp));
        if !f.held.is_empty() {
            t.set_meta("md.held", held_text(&f.held));
        }
    }
    t
}

fn held_text(held: &[HeldRecord]) -> String {
    let mut out = String::new();
    for (q, r) in held.iter().enumerate() {
        if q > 0 {
            out.push(';');
        }
        out.push_str(&format!(
            "{},{},{},{},{}",
            r.i, r.j, r.found, r.stamp[0], r.stamp[1]
        ));
        let floats = r.x.iter().chain(&r.v).flatten().chain([&r.v_cap, &r.mu]);
        for x in floats {
            out.push_str(&format!(",{:x}", x.to_bits()));
        }
        out.push_str(if r.inside { ",1" } else { ",0" });
    }
    out
}

fn held_records(t: &Table) -> Result<Vec<HeldRecord>, FileError> {
    let Ok(text) = t.meta_str("md.held") else {
        return Ok(Vec::new());
    };
    let bad = |q: usize, why: &str| {
        FileError::field(t.path(), "md.held", format!("record {}: {why}", q + 1))
    };
    let mut out = Vec::new();
    for (q, rec) in text.split(';').enumerate() {
        let f: Vec<&str> = rec.split(',').collect();
        // 19 before md 0.5.4 (no holds found inside the shell).
        if f.len() != 20 && f.len() != 19 {
            return Err(bad(q, &format!("{} fields, expected 20", f.len())));
        }
        let inside = match f.get(19) {
            None | Some(&"0") => false,
            Some(&"1") => true,
            Some(_) => return Err(bad(q, "field 20 (inside) is not 0 or 1")),
        };
        let int = |k: usize| {
            f[k].parse::<u64>()
                .map_err(|_| bad(q, &format!("field {} is not an integer", k + 1)))
        };
        let float = |k: usize| {
            u64::from_str_radix(f[k], 16)
                .map(f64::from_bits)
                .map_err(|_| bad(q, &format!("field {} is not a hexadecimal float", k + 1)))
        };
        let idx = |k: usize| {
            int(k).and_then(|v| u32::try_from(v).map_err(|_| bad(q, "index out of range")))
        };
        let v3 = |k: usize| -> Result<[f64; 3], FileError> {
            Ok([float(k)?, float(k + 1)?, float(k + 2)?])
        };
        out.push(HeldRecord {
            i: idx(0)?,
            j: idx(1)?,
            found: int(2)?,
            stamp: [int(3)?, int(4)?],
            x: [v3(5)?, v3(8)?],
            v: [v3(11)?, v3(14)?],
            v_cap: float(17)?,
            mu: float(18)?,
            inside,
        });
    }
    Ok(out)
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
        // The count was `md.collisions` before 2026-12-24 (a stepped run's
        // checkpoint has no mode there); before md counted, none: from here.
        collisions: if t.meta_str("md.n_collisions").is_ok() {
            t.meta_parse("md.n_collisions")?
        } else {
            t.meta_str("md.collisions")
                .ok()
                .and_then(|c| c.parse().ok())
                .unwrap_or(0)
        },
        flight: if t.has_column("stamp") {
            Some(Flight {
                x0: [
                    t.f64("xs")?.to_vec(),
                    t.f64("ys")?.to_vec(),
                    t.f64("zs")?.to_vec(),
                ],
                stamp: t.u64("stamp")?.to_vec(),
                held: held_records(t)?,
            })
        } else {
            None
        },
    };
    Ok((state, meta))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_records_round_trip_exactly_and_bad_ones_are_named() {
        let r = HeldRecord {
            i: 7,
            j: 3,
            found: 123_456_789,
            x: [[0.1, -2.5, 1e-300], [91.999_999_999_999_9, 0.0, -0.0]],
            v: [[1.0 / 3.0, -7e-5, 2.0], [f64::MIN_POSITIVE, 5.0, -1.0]],
            stamp: [123_456_700, 0],
            v_cap: 0.123,
            mu: 0.15,
            inside: true,
        };
        let q = HeldRecord { inside: false, ..r };
        let mut t = Table::default();
        t.set_meta("md.held", held_text(&[r, q]));
        let back = held_records(&t).unwrap();
        assert_eq!(back, [r, q]);
        for b in back {
            assert_eq!(b.x[1][2].to_bits(), r.x[1][2].to_bits(), "the sign of zero");
        }
        // A record of before md 0.5.4 (19 fields) was found at the shell's edge.
        let old = held_text(&[q]);
        t.set_meta("md.held", old.strip_suffix(",0").expect("the flag last"));
        assert_eq!(held_records(&t).unwrap(), [q]);
        t.set_meta("md.held", format!("{},2", old.strip_suffix(",0").unwrap()));
        let e = held_records(&t).unwrap_err().to_string();
        assert!(e.contains("field 20"), "{e}");
        let mut t = Table::default();
        t.set_meta("md.held", "1,2,3");
        let e = held_records(&t).unwrap_err().to_string();
        assert!(e.contains("md.held") && e.contains("record 1"), "{e}");
        assert!(held_records(&Table::default()).unwrap().is_empty());
    }
}
