//! The md cost record (`cost.csv`, docs/schemas.md): the wall seconds an
//! md entry took to each snapshot time, checkpoint and its end, with the
//! integration steps and the collisions to there. Written by the md stage
//! beside thermo.parquet (kept out of the bit-identical outputs: wall time
//! is the machine's); read by `run --dry-run` for its estimates and by
//! `grancool study` for the cost per decade.

use std::io::Write as _;
use std::path::Path;

use grancool_io::FileError;

/// The file's name in an md entry.
pub(crate) const COST_FILE: &str = "cost.csv";

const HEADER: &str = "t,step,wall_s,n_steps,event_steps,collisions,contacts";

/// One row: the state of the run at time `t` (base step `step`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CostRow {
    pub t: f64,
    pub step: u64,
    /// Wall seconds of computing since the run began (across resumes; the
    /// time a stopped run waited is not counted).
    pub wall_s: f64,
    pub n_steps: u64,
    pub event_steps: u64,
    /// Pairs that entered the shell so far.
    pub collisions: u64,
    /// Pairs in the shell now.
    pub contacts: u64,
}

/// Writes the rows at a temporary name renamed into place.
pub(crate) fn write_cost(path: &Path, rows: &[CostRow], n: usize) -> Result<(), FileError> {
    grancool_io::atomic_write(path, |mut w| -> std::io::Result<()> {
        writeln!(
            w,
            "# grancool md cost, N = {n}: wall seconds, integration steps (all and the event \
             engine's) and collisions (pairs that entered the shell) from the start to time t; \
             contacts now (docs/schemas.md)"
        )?;
        writeln!(w, "{HEADER}")?;
        for r in rows {
            writeln!(
                w,
                "{},{},{:.3},{},{},{},{}",
                r.t, r.step, r.wall_s, r.n_steps, r.event_steps, r.collisions, r.contacts
            )?;
        }
        w.flush()
    })
}

/// Reads a cost record back; errors name the file, the line and the field.
pub(crate) fn read_cost(path: &Path) -> Result<Vec<CostRow>, FileError> {
    let text = grancool_io::read_regular(path, 64 << 20)?;
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    if lines.next() != Some(HEADER) {
        return Err(FileError::new(
            path,
            format!("not a cost record: its first line after the comments is not `{HEADER}`"),
        ));
    }
    let names: Vec<&str> = HEADER.split(',').collect();
    lines
        .enumerate()
        .map(|(k, l)| {
            let f: Vec<&str> = l.split(',').collect();
            if f.len() != names.len() {
                return Err(FileError::new(
                    path,
                    format!(
                        "row {}: {} fields, {} expected",
                        k + 1,
                        f.len(),
                        names.len()
                    ),
                ));
            }
            let bad = |i: usize| {
                FileError::field(
                    path,
                    names[i],
                    format!("row {}: {:?} is not a number", k + 1, f[i]),
                )
            };
            let num = |i: usize| f[i].parse::<f64>().map_err(|_| bad(i));
            let int = |i: usize| f[i].parse::<u64>().map_err(|_| bad(i));
            Ok(CostRow {
                t: num(0)?,
                step: int(1)?,
                wall_s: num(2)?,
                n_steps: int(3)?,
                event_steps: int(4)?,
                collisions: int(5)?,
                contacts: int(6)?,
            })
        })
        .collect()
}

/// A quantity of the record at time t, linear in t between the rows that
/// bracket it; None outside the record.
pub(crate) fn at(rows: &[CostRow], t: f64, f: impl Fn(&CostRow) -> f64) -> Option<f64> {
    let k = rows.partition_point(|r| r.t < t);
    match (k.checked_sub(1).map(|j| &rows[j]), rows.get(k)) {
        (_, Some(b)) if b.t == t => Some(f(b)),
        (Some(a), Some(b)) => Some(f(a) + (f(b) - f(a)) * (t - a.t) / (b.t - a.t)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cost_record_reads_back_and_bad_ones_name_their_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(COST_FILE);
        let rows = [
            CostRow {
                t: -10.0,
                step: 0,
                wall_s: 0.0,
                n_steps: 0,
                event_steps: 0,
                collisions: 0,
                contacts: 0,
            },
            CostRow {
                t: 0.25,
                step: 20500,
                wall_s: 12.5,
                n_steps: 20500,
                event_steps: 3,
                collisions: 98765,
                contacts: 412,
            },
        ];
        write_cost(&path, &rows, 1000).unwrap();
        assert_eq!(read_cost(&path).unwrap(), rows);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("98765", "9x")).unwrap();
        let e = read_cost(&path).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("collisions"), "{e}");
        assert!(e.to_string().contains("row 2"), "{e}");
        std::fs::write(&path, "t,x\n").unwrap();
        assert!(
            read_cost(&path)
                .unwrap_err()
                .to_string()
                .contains("not a cost record")
        );
    }
}
