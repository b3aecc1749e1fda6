//! End-to-end tests of the `grancool` binary: real files, real processes.

use std::path::Path;
use std::process::{Command, Output};

fn grancool(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_grancool"))
        .args(args)
        .output()
        .expect("run grancool")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn init_writes_a_valid_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.parquet");
    let o = grancool(&[
        "init",
        "--n",
        "500",
        "--seed",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (p, meta) = grancool_io::read_snapshot(&out).unwrap();
    assert_eq!(p.len(), 500);
    assert_eq!(meta.seed, 4);
    assert_eq!(meta.writer, "grancool init");
    assert!((meta.simbox.l.powi(3) * 0.514 - 500.0).abs() < 1e-9);
}

#[test]
fn init_reads_a_parameter_file_and_flags_win() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("p.yaml");
    std::fs::write(&params, "n: 300\ndensity: 0.3\nseed: 9\n").unwrap();
    let out = dir.path().join("s.parquet");
    let o = grancool(&[
        "init",
        "--params",
        params.to_str().unwrap(),
        "--seed",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (p, meta) = grancool_io::read_snapshot(&out).unwrap();
    assert_eq!((p.len(), meta.seed), (300, 10));
    assert!((meta.simbox.l.powi(3) * 0.3 - 300.0).abs() < 1e-9);
}

fn assert_fails(args: &[&str], needles: &[&str]) {
    let o = grancool(args);
    assert_eq!(o.status.code(), Some(2), "{args:?} should fail");
    let e = stderr(&o);
    assert!(
        !e.contains("panicked") && !e.contains("RUST_BACKTRACE"),
        "{e}"
    );
    for n in needles {
        assert!(e.contains(n), "{args:?}: {e:?} lacks {n:?}");
    }
}

#[test]
fn init_bad_input_gets_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.parquet");
    let o = out.to_str().unwrap();
    assert_fails(&["init", "--n", "0", "--out", o], &["`n`"]);
    assert_fails(
        &["init", "--n", "100", "--density", "0.9", "--out", o],
        &["`density`", "freezing"],
    );
    assert_fails(
        &["init", "--n", "100", "--r2", "0.9", "--out", o],
        &["`r2`"],
    );
    assert_fails(&["init", "--n", "100", "--dt=-1", "--out", o], &["`dt`"]);
    assert_fails(&["init", "--n", "100", "--v0=-2", "--out", o], &["`v0`"]);
    let params = dir.path().join("p.yaml");
    std::fs::write(&params, "n: 300\ndensty: 0.3\n").unwrap();
    assert_fails(
        &["init", "--params", params.to_str().unwrap(), "--out", o],
        &["p.yaml", "densty"],
    );
    std::fs::write(&params, "n: many\n").unwrap();
    assert_fails(
        &["init", "--params", params.to_str().unwrap(), "--out", o],
        &["p.yaml"],
    );
    assert!(!Path::new(o).exists());
}
