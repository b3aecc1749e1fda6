//! The particle snapshot file (schema in `docs/schemas.md`).

use std::path::Path;

use grancool_core::{Model, Particles, RunMeta, SimBox, VERSION};

use crate::{Column, FileError, Table};

/// Value of the `grancool.schema` key of a snapshot file.
pub const SNAPSHOT_SCHEMA: &str = "snapshot/1";

/// The keys every snapshot carries; anything else lands in `RunMeta::extra`.
const KEYS: [&str; 15] = [
    "grancool.schema",
    "grancool_version",
    "writer",
    "n",
    "l",
    "t",
    "step",
    "seed",
    "dt",
    "phase",
    "r1",
    "r2",
    "v0_shell",
    "mass",
    "mu",
];

/// Writes particles and their metadata as one snapshot file, atomically.
pub fn write_snapshot(path: &Path, p: &Particles, meta: &RunMeta) -> Result<(), FileError> {
    snapshot_table(p, meta).write(path)
}

/// The snapshot as a [`Table`], so that a stage can add columns (the MD
/// checkpoint adds its reference positions) before writing it.
pub fn snapshot_table(p: &Particles, meta: &RunMeta) -> Table {
    let mut t = Table::new()
        .with("id", Column::U32(p.id.clone()))
        .with("x", Column::F64(p.x.clone()))
        .with("y", Column::F64(p.y.clone()))
        .with("z", Column::F64(p.z.clone()))
        .with("vx", Column::F64(p.vx.clone()))
        .with("vy", Column::F64(p.vy.clone()))
        .with("vz", Column::F64(p.vz.clone()));
    for (k, v) in &meta.extra {
        t.set_meta(k, v);
    }
    // f64 Display is the shortest string that parses back to the same bits.
    t.set_meta("grancool.schema", SNAPSHOT_SCHEMA);
    t.set_meta("grancool_version", VERSION);
    t.set_meta("writer", &meta.writer);
    t.set_meta("n", p.len());
    t.set_meta("l", meta.simbox.l);
    t.set_meta("t", meta.t);
    t.set_meta("step", meta.step);
    t.set_meta("seed", meta.seed);
    t.set_meta("dt", meta.dt);
    t.set_meta("phase", &meta.phase);
    t.set_meta("r1", meta.model.r1);
    t.set_meta("r2", meta.model.r2);
    t.set_meta("v0_shell", meta.model.v0_shell);
    t.set_meta("mass", meta.model.mass);
    t.set_meta("mu", meta.model.mu);
    t
}

/// Reads and validates a snapshot: every column present with its type, every
/// key present and parseable, the parameters valid, `n` equal to the row
/// count, ids unique, values finite and positions inside [0, l).
pub fn read_snapshot(path: &Path) -> Result<(Particles, RunMeta), FileError> {
    snapshot_from_table(&Table::read(path)?)
}

/// Validates a table read from a file as a snapshot (see [`read_snapshot`]);
/// extra columns are allowed and left in the table.
pub fn snapshot_from_table(t: &Table) -> Result<(Particles, RunMeta), FileError> {
    let path = t.source.as_deref().unwrap_or(Path::new("<table>"));
    let schema = t.meta_str("grancool.schema")?;
    if schema != SNAPSHOT_SCHEMA {
        return Err(FileError::field(
            path,
            "grancool.schema",
            format!("is {schema:?}, expected {SNAPSHOT_SCHEMA:?} (not a grancool snapshot?)"),
        ));
    }
    let n: usize = t.meta_parse("n")?;
    let l: f64 = t.meta_parse("l")?;
    let simbox = SimBox::new(l).map_err(|e| FileError::field(path, "l", e.problem))?;
    let model = Model {
        r1: t.meta_parse("r1")?,
        r2: t.meta_parse("r2")?,
        v0_shell: t.meta_parse("v0_shell")?,
        mass: t.meta_parse("mass")?,
        mu: t.meta_parse("mu")?,
    };
    model
        .validate()
        .map_err(|e| FileError::field(path, &e.field, e.problem))?;
    let dt: f64 = t.meta_parse("dt")?;
    grancool_core::validate_positive("dt", dt)
        .map_err(|e| FileError::field(path, "dt", e.problem))?;
    let time: f64 = t.meta_parse("t")?;
    if !time.is_finite() {
        return Err(FileError::field(path, "t", "must be finite"));
    }
    let meta = RunMeta {
        simbox,
        t: time,
        step: t.meta_parse("step")?,
        seed: t.meta_parse("seed")?,
        model,
        dt,
        phase: t.meta_str("phase")?.to_string(),
        writer: t.meta_str("writer")?.to_string(),
        extra: t
            .meta
            .iter()
            .filter(|(k, _)| !KEYS.contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
    };
    let p = Particles {
        id: t.u32("id")?.to_vec(),
        x: t.f64("x")?.to_vec(),
        y: t.f64("y")?.to_vec(),
        z: t.f64("z")?.to_vec(),
        vx: t.f64("vx")?.to_vec(),
        vy: t.f64("vy")?.to_vec(),
        vz: t.f64("vz")?.to_vec(),
    };
    if p.len() != n {
        return Err(FileError::field(
            path,
            "n",
            format!("metadata says {n} particles, the file holds {}", p.len()),
        ));
    }
    if n == 0 {
        return Err(FileError::field(
            path,
            "n",
            "a snapshot needs at least one particle",
        ));
    }
    for (name, col) in [("x", &p.x), ("y", &p.y), ("z", &p.z)] {
        if let Some(i) = col.iter().position(|&c| !(0.0..l).contains(&c)) {
            return Err(FileError::field(
                path,
                name,
                format!(
                    "row {i} (id {}): {} = {} is outside the box [0, {l})",
                    p.id[i], name, col[i]
                ),
            ));
        }
    }
    for (name, col) in [("vx", &p.vx), ("vy", &p.vy), ("vz", &p.vz)] {
        if let Some(i) = col.iter().position(|c| !c.is_finite()) {
            return Err(FileError::field(
                path,
                name,
                format!("row {i} (id {}): non-finite value {}", p.id[i], col[i]),
            ));
        }
    }
    let mut ids = p.id.clone();
    ids.sort_unstable();
    if let Some(&[w0, _]) = ids.windows(2).find(|w| w[0] == w[1]) {
        return Err(FileError::field(
            path,
            "id",
            format!("id {w0} appears more than once"),
        ));
    }
    Ok((p, meta))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    fn sample() -> (Particles, RunMeta) {
        let mut p = Particles::default();
        for i in 0..50u32 {
            let f = i as f64;
            p.push(
                i,
                [
                    (f * 0.37) % 10.0,
                    (f * 1.13) % 10.0,
                    (f * std::f64::consts::PI) % 10.0,
                ],
                [f.sin(), f.cos() * 1e-300, -f / 7.0],
            );
        }
        let mut meta = RunMeta::new(
            SimBox::new(10.0).unwrap(),
            42,
            Model::default(),
            0.0005,
            "test",
        );
        meta.t = 1.0 / 3.0;
        meta.step = 12345;
        meta.extra
            .insert("checkpoint.w_friction".into(), "0.125".into());
        (p, meta)
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.parquet");
        let (p, meta) = sample();
        write_snapshot(&path, &p, &meta).unwrap();
        let (p2, meta2) = read_snapshot(&path).unwrap();
        assert_eq!(meta2, meta);
        for (a, b) in [(&p.x, &p2.x), (&p.vy, &p2.vy), (&p.vz, &p2.vz)] {
            assert!(a.iter().zip(b).all(|(u, v)| u.to_bits() == v.to_bits()));
        }
        assert_eq!(p2, p);
    }

    /// Writes `table` as a file and returns the error message of reading it.
    fn reject(table: &Table) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.parquet");
        table.write(&path).unwrap();
        read_snapshot(&path).unwrap_err().to_string()
    }

    fn good_table() -> Table {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.parquet");
        let (p, meta) = sample();
        write_snapshot(&path, &p, &meta).unwrap();
        let mut t = Table::read(&path).unwrap();
        t.source = None;
        t
    }

    #[test]
    fn rejects_missing_column() {
        let mut t = good_table();
        t.columns.retain(|(n, _)| n != "vy");
        let msg = reject(&t);
        assert!(
            msg.contains("bad.parquet") && msg.contains("`vy`") && msg.contains("missing column"),
            "{msg}"
        );
    }

    #[test]
    fn rejects_wrong_type() {
        let mut t = good_table();
        let n = t.n_rows();
        t.columns[0].1 = Column::F64(vec![0.0; n]);
        let msg = reject(&t);
        assert!(
            msg.contains("`id`") && msg.contains("expected u32"),
            "{msg}"
        );
    }

    #[test]
    fn rejects_missing_metadata() {
        let mut t = good_table();
        t.meta.remove("dt");
        let msg = reject(&t);
        assert!(
            msg.contains("`dt`") && msg.contains("missing metadata"),
            "{msg}"
        );
        let mut t = good_table();
        t.meta.insert("l".into(), "ten".into());
        assert!(reject(&t).contains("`l`"));
    }

    #[test]
    fn rejects_position_outside_box_and_non_finite_values() {
        let mut t = good_table();
        if let Column::F64(v) = &mut t.columns[2].1 {
            v[3] = 10.0;
        }
        let msg = reject(&t);
        assert!(
            msg.contains("`y`") && msg.contains("outside the box"),
            "{msg}"
        );
        let mut t = good_table();
        if let Column::F64(v) = &mut t.columns[6].1 {
            v[7] = f64::NAN;
        }
        let msg = reject(&t);
        assert!(msg.contains("`vz`") && msg.contains("non-finite"), "{msg}");
        let mut t = good_table();
        if let Column::F64(v) = &mut t.columns[1].1 {
            v[0] = f64::INFINITY;
        }
        assert!(reject(&t).contains("`x`"));
    }

    #[test]
    fn rejects_count_mismatch_duplicate_ids_and_foreign_schema() {
        let mut t = good_table();
        t.meta.insert("n".into(), "49".into());
        assert!(reject(&t).contains("holds 50"));
        let mut t = good_table();
        if let Column::U32(v) = &mut t.columns[0].1 {
            v[1] = v[0];
        }
        assert!(reject(&t).contains("more than once"));
        let mut t = good_table();
        t.meta.insert("grancool.schema".into(), "grid/1".into());
        assert!(reject(&t).contains("grancool.schema"));
    }

    #[test]
    fn rejects_truncated_and_non_parquet_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.parquet");
        let (p, meta) = sample();
        write_snapshot(&path, &p, &meta).unwrap();
        let bytes = fs::read(&path).unwrap();
        let cut = dir.path().join("cut.parquet");
        fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let msg = read_snapshot(&cut).unwrap_err().to_string();
        assert!(
            msg.contains("cut.parquet") && msg.contains("Parquet"),
            "{msg}"
        );
        let txt = dir.path().join("notes.parquet");
        fs::write(&txt, "id,x,y,z\n1,2,3,4\n").unwrap();
        assert!(
            read_snapshot(&txt)
                .unwrap_err()
                .to_string()
                .contains("notes.parquet")
        );
        let missing = dir.path().join("missing.parquet");
        assert!(
            read_snapshot(&missing)
                .unwrap_err()
                .to_string()
                .contains("cannot open")
        );
    }
}
