//! Helpers shared by the end-to-end tests of the `grancool` binary.
#![allow(dead_code)]

use std::process::{Command, Output};

/// Runs the built binary.
pub(crate) fn grancool(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_grancool"))
        .args(args)
        .output()
        .expect("run grancool")
}

/// stdout then stderr.
pub(crate) fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Runs it and asserts success; returns [`text`].
pub(crate) fn run(args: &[&str]) -> String {
    let o = grancool(args);
    assert!(o.status.success(), "{args:?}: {}", text(&o));
    text(&o)
}

/// Compares result tables, naming the first table and column that differ:
/// the same columns in the same order, each equal by its Debug string (NaN
/// equals NaN, and floats print exactly), and the same metadata but for the
/// pipeline file's path (which differs by design).
pub(crate) fn assert_same(a: &[grancool_io::Table], b: &[grancool_io::Table]) {
    assert_eq!(a.len(), b.len());
    for (ta, tb) in a.iter().zip(b) {
        assert_eq!(ta.columns.len(), tb.columns.len());
        for ((na, ca), (nb, cb)) in ta.columns.iter().zip(&tb.columns) {
            assert_eq!(na, nb);
            assert!(
                format!("{ca:?}") == format!("{cb:?}"),
                "table {:?}, column {na} differs",
                ta.meta.get("grancool.schema")
            );
        }
        let meta = |t: &grancool_io::Table| {
            let mut m = t.meta.clone();
            m.retain(|k, _| !k.starts_with("provenance.pipeline"));
            m
        };
        assert_eq!(meta(ta), meta(tb));
    }
}

/// The published `tables` of pipeline `name` under `dir/data/results/`.
pub(crate) fn results_of(
    dir: &std::path::Path,
    name: &str,
    tables: &[&str],
) -> Vec<grancool_io::Table> {
    tables
        .iter()
        .map(|t| {
            let mut t = grancool_io::Table::read(
                &dir.join("data/results")
                    .join(name)
                    .join(format!("{t}.parquet")),
            )
            .unwrap();
            t.source = None;
            t
        })
        .collect()
}
