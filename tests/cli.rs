//! End-to-end tests of the `grancool` binary: real files, real processes.

use grancool_scaling::quantity::Quantity;
use std::path::Path;
use std::process::{Command, Output};

fn grancool(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_grancool"))
        .args(args)
        .output()
        .expect("run grancool")
}

/// Runs the built binary killed after `secs` seconds (exit 137 then): a
/// case that used to hang fails instead of stopping the test run.
pub(crate) fn grancool_within(secs: u32, args: &[&str]) -> Output {
    Command::new("timeout")
        .args([
            "-s",
            "KILL",
            &secs.to_string(),
            env!("CARGO_BIN_EXE_grancool"),
        ])
        .args(args)
        .output()
        .expect("run grancool under timeout")
}

/// Arguments as owned strings, for tables of cases.
fn own(v: &[&str]) -> Vec<String> {
    v.iter().map(ToString::to_string).collect()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// stdout then stderr: what a user sees.
fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), stderr(o))
}

#[test]
fn version_names_the_build_and_the_stage_versions() {
    let o = grancool(&["--version"]);
    assert!(o.status.success());
    let v = String::from_utf8_lossy(&o.stdout).into_owned();
    for part in [
        format!("init {}", grancool_init::VERSION),
        format!("md {}", grancool_md::VERSION),
        format!("scaling {}", grancool_scaling::VERSION),
        "commit ".to_string(),
    ] {
        assert!(v.contains(&part), "{v:?} lacks {part:?}");
    }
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

fn init(dir: &Path, n: &str, v0: &str) -> std::path::PathBuf {
    let out = dir.join("init.parquet");
    let o = grancool(&[
        "init",
        "--n",
        n,
        "--seed",
        "3",
        "--v0",
        v0,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

fn md_args<'a>(input: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "md",
        "--input",
        input,
        "--out",
        out,
        "--t-relax",
        "1",
        "--t-end",
        "4",
        "--mu",
        "0.1",
        "--thermo-every",
        "50",
        "--checkpoint-steps",
        "400",
        "--snapshot-t-min",
        "0.5",
    ]
}

/// Every file of an md output folder, read back: snapshots and thermo.
fn md_outputs(dir: &Path) -> Vec<(String, grancool_io::Table)> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".parquet"))
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| {
            let mut t = grancool_io::Table::read(&dir.join(&n)).unwrap();
            t.source = None;
            (n, t)
        })
        .collect()
}

/// `args` with the flag-value pairs of `extra` replacing or added.
fn with_flags<'a>(mut args: Vec<&'a str>, extra: &[&'a str]) -> Vec<&'a str> {
    for pair in extra.chunks(2) {
        match args.iter().position(|a| *a == pair[0]) {
            Some(k) => args[k + 1] = pair[1],
            None => args.extend_from_slice(pair),
        }
    }
    args
}

/// Runs md uninterrupted into `a`, and killed (-9) and resumed into `b`;
/// every output file must be equal. Returns the uninterrupted outputs.
fn killed_and_resumed<'a>(
    dir: &Path,
    i: &'a str,
    extra: &[&'a str],
) -> Vec<(String, grancool_io::Table)> {
    let (a, b) = (dir.join("a"), dir.join("b"));
    let (sa, sb) = (a.to_str().unwrap(), b.to_str().unwrap());
    let args = |out| with_flags(md_args(i, out), extra);
    let started = std::time::Instant::now();
    let o = grancool(&args(sa));
    let whole = started.elapsed();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(a.join("md.done").exists() && !a.join("checkpoint.parquet").exists());
    // Kill -9 mid-run, at fractions of the uninterrupted run's time.
    let (mut killed, mut resumed) = (0, 0);
    let ckpt = b.join("checkpoint.parquet");
    let stamp = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    for frac in [0.1, 0.2, 0.3] {
        // A checkpoint left by the kill before must be where the run goes on.
        let left = ckpt.exists();
        let before = stamp(&ckpt);
        let mut child = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args(args(sb))
            .arg("--resume")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Killed after a checkpoint of its own, whatever the machine's speed:
        // the next run has one to resume from.
        let t0 = std::time::Instant::now();
        while stamp(&ckpt) == before
            && child.try_wait().unwrap().is_none()
            && t0.elapsed() < whole * 20
        {
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        std::thread::sleep(whole.mul_f64(frac));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            killed += 1;
        }
        let err = text(&child.wait_with_output().unwrap());
        if left {
            assert!(resumed_at(&err) > 0, "a checkpoint was there: {err}");
            resumed += 1;
        }
    }
    assert!(killed > 0, "the run was never caught alive; make it longer");
    assert!(resumed > 0, "no run resumed from a checkpoint; kill later");
    // A run that finished before its kill is complete; resuming it again is
    // refused (nothing to resume).
    let o = grancool(&[args(sb), vec!["--resume"]].concat());
    if b.join("md.done").exists() && !o.status.success() {
        assert!(stderr(&o).contains("nothing to resume"), "{}", stderr(&o));
    } else {
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let ra = same_outputs(&a, &b, "kill and resume");
    assert!(ra.iter().any(|(n, _)| n == "thermo.parquet") && ra.len() > 5);
    ra
}

/// The md outputs of `a` and `b`, which must be the same files with equal
/// tables (`what` names the interruption); returns `a`'s.
fn same_outputs(a: &Path, b: &Path, what: &str) -> Vec<(String, grancool_io::Table)> {
    let (ra, rb) = (md_outputs(a), md_outputs(b));
    let names =
        |r: &[(String, grancool_io::Table)]| r.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&ra), names(&rb), "files after {what}");
    for ((na, ta), (_, tb)) in ra.iter().zip(&rb) {
        assert_eq!(ta, tb, "{na} differs after {what}");
    }
    // The text thermo log too, byte for byte.
    let log = |d: &Path| std::fs::read_to_string(d.join("thermo.log")).unwrap();
    assert_eq!(log(a), log(b), "thermo.log differs after {what}");
    same_cost(a, b, what);
    ra
}

/// cost.csv's rows (t, step, wall_s, n_steps, event_steps, collisions,
/// contacts) as numbers.
fn cost_rows(dir: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("cost.csv")).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    assert_eq!(
        lines.next(),
        Some("t,step,wall_s,n_steps,event_steps,collisions,contacts")
    );
    lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

/// The cost records of two runs of one trajectory: every step both
/// recorded (the snapshots and the end) with the same work, and the wall
/// seconds growing along each.
fn same_cost(a: &Path, b: &Path, what: &str) {
    let (ca, cb) = (cost_rows(a), cost_rows(b));
    for c in [&ca, &cb] {
        assert!(
            c.windows(2)
                .all(|w| w[1][1] > w[0][1] && w[1][2] >= w[0][2]),
            "{c:?}"
        );
    }
    let mut common = 0;
    for ra in &ca {
        if let Some(rb) = cb.iter().find(|rb| rb[1] == ra[1]) {
            assert_eq!(
                [&ra[..2], &ra[3..]],
                [&rb[..2], &rb[3..]],
                "cost.csv after {what}"
            );
            common += 1;
        }
    }
    assert!(common > 5, "{common} rows in common: {ca:?} {cb:?}");
    assert_eq!(ca.last().unwrap()[1], cb.last().unwrap()[1]);
}

#[test]
fn md_keeps_a_text_thermo_log_of_every_thermo_row() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "1500", "1.732");
    let out = dir.path().join("md");
    let o = grancool(&md_args(input.to_str().unwrap(), out.to_str().unwrap()));
    assert!(o.status.success(), "{}", stderr(&o));
    let t = grancool_io::Table::read(&out.join("thermo.parquet")).unwrap();
    let log = std::fs::read_to_string(out.join("thermo.log")).unwrap();
    let rows: Vec<Vec<f64>> = log
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
        .collect();
    let (step, temp, w, contacts) = (
        t.u64("step").unwrap(),
        t.f64("temperature").unwrap(),
        t.f64("w_friction").unwrap(),
        t.u64("contacts").unwrap(),
    );
    assert_eq!(rows.len(), step.len());
    // The cost record ends where thermo does, with its collision count.
    let cost = cost_rows(&out);
    let last = cost.last().unwrap();
    assert_eq!(last[1] as u64, *step.last().unwrap());
    assert_eq!(
        last[5] as u64,
        *t.u64("collisions").unwrap().last().unwrap()
    );
    assert!(last[5] > 100.0 && last[2] > 0.0, "{last:?}");
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r[0] as u64, step[k]);
        assert!((r[2] - temp[k]).abs() <= 1e-5 * temp[k], "{r:?}");
        assert!((r[5] - w[k]).abs() <= 1e-6 * w[k].abs().max(1.0), "{r:?}");
        assert_eq!(r[7] as u64, contacts[k]);
    }
}

#[test]
fn md_prints_every_kth_thermo_row_with_thermo_and_keeps_them_all() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "1500", "1.732");
    let out = dir.path().join("md");
    let args = with_flags(
        md_args(input.to_str().unwrap(), out.to_str().unwrap()),
        &["--thermo", "3"],
    );
    let o = grancool(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(out.join("thermo.log")).unwrap();
    let kept: Vec<&str> = log.lines().filter(|l| !l.starts_with('#')).collect();
    let header = log.lines().nth(1).unwrap();
    let shown = text(&o);
    let lines: Vec<&str> = shown.lines().filter(|l| l.starts_with("  ")).collect();
    let every3: Vec<&str> = kept.iter().copied().step_by(3).collect();
    assert!(kept.len() > 6, "{log}");
    assert_eq!(lines, every3, "{shown}");
    assert_eq!(shown.lines().next(), Some(header), "{shown}");
    // Without the flag, no row is printed.
    let out2 = dir.path().join("md2");
    let o = grancool(&md_args(input.to_str().unwrap(), out2.to_str().unwrap()));
    assert!(!text(&o).contains(kept[1]), "{}", text(&o));
}

/// The step a run says it resumed at ("resuming DIR at step N"); 0 if it
/// started from the beginning.
fn resumed_at(stderr: &str) -> u64 {
    stderr
        .lines()
        .find_map(|l| {
            l.strip_prefix("resuming ")?
                .rsplit_once(" at step ")?
                .1
                .parse()
                .ok()
        })
        .unwrap_or(0)
}

#[test]
fn md_killed_and_resumed_equals_uninterrupted() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "4000", "1.732");
    let ra = killed_and_resumed(dir.path(), input.to_str().unwrap(), &[]);
    // Thermo: one row per 50 steps, none lost, none twice.
    let t = &ra.iter().find(|(n, _)| n == "thermo.parquet").unwrap().1;
    let steps = t.u64("step").unwrap();
    assert!(
        steps.iter().enumerate().all(|(k, &s)| s == 50 * k as u64),
        "{steps:?}"
    );
}

#[test]
fn md_stopped_at_the_relaxations_end_resumes_to_every_file() {
    // The run fails where the relaxation ends, in the writes of its
    // relaxed state and checkpoint (a folder stands where relaxed.parquet
    // goes, as a kill between the two writes would stop it); resumed, it
    // must leave every file of the uninterrupted run, relaxed.parquet too.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "2000", "1.732");
    let i = input.to_str().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let o = grancool(&md_args(i, a.to_str().unwrap()));
    assert!(o.status.success(), "{}", stderr(&o));
    let blocker = b.join("relaxed.parquet");
    std::fs::create_dir_all(blocker.join("x")).unwrap();
    let o = grancool(&md_args(i, b.to_str().unwrap()));
    assert!(
        !o.status.success(),
        "ran through a folder at relaxed.parquet"
    );
    assert!(stderr(&o).contains("relaxed.parquet"), "{}", stderr(&o));
    std::fs::remove_dir_all(&blocker).unwrap();
    let o = grancool(&[md_args(i, b.to_str().unwrap()), vec!["--resume"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let ra = same_outputs(&a, &b, "the stop and resume");
    assert!(ra.iter().any(|(n, _)| n == "relaxed.parquet"));
}

#[test]
fn md_resume_with_another_input_is_refused_before_anything_changes() {
    // A run stopped at its relaxation's end, resumed with another placement
    // of the same N and box: another seed, or the same seed placed another
    // way. Both are refused naming the input, the folder left as it was;
    // the right input resumes. Before: the old checkpoint was continued,
    // snapshots of two runs in one folder.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "2000", "1.732");
    let i = input.to_str().unwrap();
    let other_seed = dir.path().join("s4.parquet");
    let other_way = dir.path().join("m3.parquet");
    for (out, extra) in [
        (&other_seed, ["--seed", "4"]),
        (&other_way, ["--placement", "melted"]),
    ] {
        let mut a = vec![
            "init",
            "--n",
            "2000",
            "--v0",
            "1.732",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend(extra);
        if extra[0] == "--placement" {
            a.extend(["--seed", "3"]);
        }
        let o = grancool(&a);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let b = dir.path().join("b");
    std::fs::create_dir_all(b.join("relaxed.parquet").join("x")).unwrap();
    let o = grancool(&md_args(i, b.to_str().unwrap()));
    assert!(!o.status.success());
    assert!(b.join("checkpoint.parquet").is_file());
    std::fs::remove_dir_all(b.join("relaxed.parquet")).unwrap();
    let listing = |d: &Path| {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    };
    let before = listing(&b);
    for (other, needle) in [(&other_seed, "of seed 4"), (&other_way, "another state")] {
        let o = grancool(
            &[
                md_args(other.to_str().unwrap(), b.to_str().unwrap()),
                vec!["--resume"],
            ]
            .concat(),
        );
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{}", stderr(&o));
        assert!(listing(&b) == before, "the folder changed");
    }
    let o = grancool(&[md_args(i, b.to_str().unwrap()), vec!["--resume"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn md_with_the_event_engine_resumes_bit_identically() {
    // A cold start (v0 = 0.15), killed and resumed: the event engine's
    // checkpoints carry the free flights; every file equals the
    // uninterrupted run's, and the thermo rows say every step was the
    // event engine's.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "4000", "0.15");
    let extra = ["--dt-max", "0.002", "--t-end", "12", "--engine", "event"];
    let ra = killed_and_resumed(dir.path(), input.to_str().unwrap(), &extra);
    let t = &ra.iter().find(|(n, _)| n == "thermo.parquet").unwrap().1;
    let (taken, event) = (t.u64("n_steps").unwrap(), t.u64("event_steps").unwrap());
    assert!(*taken.last().unwrap() > 1000);
    assert_eq!(taken, event, "steps not taken by the event engine");
}

#[test]
fn md_with_exact_collisions_resumes_bit_identically() {
    // The checkpoint's collision count once took the protocol's
    // `md.collisions` key (the mode, `exact`), and every resume of such a
    // run was refused as another protocol's.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "4000", "0.15");
    let extra = [
        "--dt-max",
        "0.002",
        "--t-end",
        "12",
        "--engine",
        "event",
        "--collisions",
        "exact",
    ];
    let ra = killed_and_resumed(dir.path(), input.to_str().unwrap(), &extra);
    let t = &ra.iter().find(|(n, _)| n == "thermo.parquet").unwrap().1;
    assert!(*t.u64("collisions").unwrap().last().unwrap() > 0);
}

#[test]
fn md_with_a_relaxation_step_of_its_own_resumes_bit_identically() {
    // dt_relax = 4 dt: the relaxation in a quarter of the steps, the
    // cooling at dt; killed and resumed inside both.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "3000", "1.732");
    // Thermo rows every 100 base steps, a multiple of the stride (at 50 a
    // step of 2 lands on every second row: 13 steps a row, not 12.5).
    let extra = [
        "--dt-relax",
        "0.002",
        "--t-relax",
        "2",
        "--thermo-every",
        "100",
    ];
    let ra = killed_and_resumed(dir.path(), input.to_str().unwrap(), &extra);
    let t = &ra.iter().find(|(n, _)| n == "thermo.parquet").unwrap().1;
    let (steps, taken, dts) = (
        t.u64("step").unwrap(),
        t.u64("n_steps").unwrap(),
        t.f64("dt").unwrap(),
    );
    let at0 = steps
        .iter()
        .position(|&s| s == 4000)
        .expect("a row at t = 0");
    assert_eq!(steps[1], 100);
    assert_eq!(taken[at0], 1000, "the relaxation's 4000 base steps in 1000");
    assert_eq!(*taken.last().unwrap(), 1000 + 8000);
    assert!(dts[1..at0].iter().all(|&d| d == 0.002), "{:?}", &dts[..at0]);
}

#[test]
fn md_with_the_adaptive_step_lands_on_every_output_time_and_resumes_bit_identically() {
    // A cold start (v0 = 0.15, T about 0.0075), where the rule lengthens the step.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "4000", "0.15");
    let extra = ["--dt-max", "0.002", "--t-end", "12"];
    let ra = killed_and_resumed(dir.path(), input.to_str().unwrap(), &extra);
    let t = &ra.iter().find(|(n, _)| n == "thermo.parquet").unwrap().1;
    let (steps, dts, taken) = (
        t.u64("step").unwrap(),
        t.f64("dt").unwrap(),
        t.u64("n_steps").unwrap(),
    );
    // Thermo rows on every multiple of 50 base steps, as at the fixed step.
    assert!(
        steps.iter().enumerate().all(|(k, &s)| s == 50 * k as u64),
        "{steps:?}"
    );
    let longest = dts.iter().copied().fold(0.0, f64::max);
    assert!(
        longest > 0.0012,
        "the rule never lengthened the step: {longest}"
    );
    assert!(dts.iter().all(|&d| d <= 0.002 + 1e-12));
    let last = *taken.last().unwrap();
    assert!(
        last * 2 < *steps.last().unwrap(),
        "{last} steps for {} base steps",
        steps.last().unwrap()
    );
    // Snapshots exactly on the schedule: t = k / 4 decades from 0.5, 0, t_end.
    let mut times: Vec<f64> = ra
        .iter()
        .filter(|(n, _)| n.starts_with("snap_"))
        .map(|(_, s)| s.meta_parse::<f64>("t").unwrap())
        .collect();
    times.sort_by(f64::total_cmp);
    let mut want = vec![0.0, 12.0];
    for k in -1..=4 {
        let t = 10f64.powf(k as f64 / 4.0);
        if (0.5..=12.0).contains(&t) {
            want.push(((t / 0.0005).round()) * 0.0005);
        }
    }
    want.sort_by(f64::total_cmp);
    want.dedup();
    assert_eq!(times.len(), want.len(), "{times:?} vs {want:?}");
    for (a, b) in times.iter().zip(&want) {
        assert!((a - b).abs() < 1e-9, "snapshot at t = {a}, scheduled {b}");
    }
}

#[test]
fn md_refuses_to_overwrite_a_checkpoint_and_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    std::fs::create_dir_all(&out).unwrap();
    let input = init(dir.path(), "300", "1.732");
    std::fs::copy(&input, out.join("checkpoint.parquet")).unwrap();
    let (i, o) = (input.to_str().unwrap(), out.to_str().unwrap());
    assert_fails(
        &["md", "--input", i, "--out", o, "--t-end", "1"],
        &["checkpoint", "--resume"],
    );
    // A file that is no checkpoint is refused on resume.
    assert_fails(
        &["md", "--input", i, "--out", o, "--t-end", "1", "--resume"],
        &["checkpoint.parquet"],
    );
    // A real checkpoint of a run with other parameters is refused on
    // resume, naming the key that differs (a finished run's final state is
    // a checkpoint at its t_end).
    let done = dir.path().join("done");
    let d = done.to_str().unwrap();
    let ok = grancool(&[
        "md",
        "--input",
        i,
        "--out",
        d,
        "--t-relax",
        "0.1",
        "--t-end",
        "0.2",
        "--mu",
        "0.1",
    ]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::copy(done.join("final.parquet"), other.join("checkpoint.parquet")).unwrap();
    std::fs::copy(done.join("thermo.parquet"), other.join("thermo.parquet")).unwrap();
    let ot = other.to_str().unwrap();
    let args = [
        "md",
        "--input",
        i,
        "--out",
        ot,
        "--t-relax",
        "0.1",
        "--t-end",
        "0.2",
        "--resume",
    ];
    assert_fails(
        &[&args[..], &["--mu", "0.3"]].concat(),
        &["`ensemble.mu` is 0.1 there but 0.3 in this run"],
    );
    assert_fails(
        &[&args[..], &["--mu", "0.1", "--skin", "0.3"]].concat(),
        &["`protocol.skin` is 0.2 there but 0.3 in this run"],
    );
    // The same parameters resume (the mismatch above was the only fault).
    let ok = grancool(&[&args[..], &["--mu", "0.1"]].concat());
    assert!(ok.status.success(), "{}", stderr(&ok));
    let bad = dir.path().join("bad.parquet");
    std::fs::write(&bad, b"PAR1 not really").unwrap();
    assert_fails(
        &["md", "--input", bad.to_str().unwrap(), "--out", o],
        &["bad.parquet"],
    );
    assert_fails(&["md", "--input", i, "--out", o, "--mu=-1"], &["`mu`"]);
    assert_fails(
        &["md", "--input", i, "--out", o, "--scheme", "leapfrog"],
        &["--scheme", "leapfrog", "split, half-step"],
    );
    // The same keys in a params file: named with the file and the line.
    let params = dir.path().join("md.yaml");
    std::fs::write(&params, "t_end: 1\nscheme: leapfrog\n").unwrap();
    let p = params.to_str().unwrap();
    assert_fails(
        &["md", "--input", i, "--out", o, "--params", p],
        &["md.yaml", "line 2", "`scheme`", "leapfrog"],
    );
    std::fs::write(&params, "t_end: 1\nt_nd: 3\n").unwrap();
    assert_fails(
        &["md", "--input", i, "--out", o, "--params", p],
        &["md.yaml", "line 2", "`t_nd`", "not a parameter"],
    );
}

#[test]
fn md_runs_a_users_two_particle_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = grancool_core::Particles::default();
    p.push(7, [4.0, 5.0, 5.0], [0.5, 0.0, 0.0]);
    p.push(9, [6.0, 5.2, 5.0], [-0.5, 0.0, 0.0]);
    let meta = grancool_core::RunMeta::new(
        grancool_core::SimBox::new(10.0).unwrap(),
        1,
        grancool_core::Model::default(),
        0.0005,
        "a user",
    );
    let input = dir.path().join("two.parquet");
    grancool_io::write_snapshot(&input, &p, &meta).unwrap();
    let out = dir.path().join("m");
    let o = grancool(&[
        "md",
        "--input",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--t-relax",
        "0",
        "--t-end",
        "4",
        "--mu",
        "0.2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = grancool_io::Table::read(&out.join("thermo.parquet")).unwrap();
    let w = rows.f64("w_friction").unwrap();
    let ek = rows.f64("e_kin").unwrap();
    // They collide once (impact parameter 0.2 < r2): friction did work, and
    // the energy balance holds to the Verlet error.
    assert!(*w.last().unwrap() > 0.0);
    let e0 = ek[0];
    let res = rows.f64("residual").unwrap();
    assert!(res.iter().all(|r| r.abs() < 1e-3 * e0), "{res:?}");
}

#[test]
fn coarse_and_correlate_stages_write_their_tables() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "3000", "1.732");
    let grid = dir.path().join("grid.parquet");
    let o = grancool(&[
        "coarse",
        "--input",
        input.to_str().unwrap(),
        "--out",
        grid.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = grancool_io::Table::read(&grid).unwrap();
    let m: usize = t.meta_parse("m").unwrap();
    // L = (3000 / 0.514)^(1/3) = 18.0: the cell side nearest 1.4375 gives M = 13.
    assert_eq!(m, 13);
    assert_eq!(t.n_rows(), m * m * m);
    assert_eq!(
        t.u32("n").unwrap().iter().map(|&c| c as u64).sum::<u64>(),
        3000
    );
    assert!(t.meta_str("void_policy").unwrap().contains("psi = 0"));
    let out = dir.path().join("corr");
    let o = grancool(&[
        "correlate",
        "--input",
        grid.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = grancool_io::Table::read(&out.join("correlation.parquet")).unwrap();
    let (f, r, cv) = (
        c.str("field").unwrap(),
        c.f64("r").unwrap(),
        c.f64("c").unwrap(),
    );
    let first = (0..c.n_rows())
        .find(|&k| f[k] == "velocity" && r[k] == 0.0)
        .unwrap();
    assert_eq!(cv[first], 1.0);
    let l = grancool_io::Table::read(&out.join("lengths.parquet")).unwrap();
    // Random velocities at the start: L_v below one cell.
    assert!(l.f64("l_v").unwrap()[0] < 18.0 / 13.0);
    let s = grancool_io::Table::read(&out.join("structure.parquet")).unwrap();
    // |F|² for the plain fields; the masked C is a ratio of correlations,
    // not positive definite, so its S may dip below 0 at some k.
    let (sf, sv) = (s.str("field").unwrap(), s.f64("s").unwrap());
    assert!(sv.iter().all(|v| v.is_finite()));
    assert!((0..s.n_rows()).all(|k| sf[k] == "velocity_masked" || sv[k] >= 0.0));
    assert!(sf.iter().any(|f| f == "velocity_masked"));
    // Every estimator column is there; the masked field sees no voids.
    for col in [
        "l_v_zero",
        "l_v_int",
        "l_v_k",
        "l_v_norm",
        "amp_v",
        "l_vm",
        "l_rho_norm",
    ] {
        let v = l
            .f64(col)
            .unwrap_or_else(|e| panic!("lengths table lacks {col}: {e}"));
        assert_eq!(v.len(), l.n_rows(), "{col}");
        // A random field has a first zero, an integral, a k moment and an
        // amplitude; C / A = 1/2 may not exist there (A near 0).
        if !col.ends_with("_norm") {
            assert!(v.iter().all(|x| x.is_finite()), "{col}: {v:?}");
        }
    }
    // Every length of the registry is a column, and each column of the
    // table named l_* is a registered length.
    for e in &grancool_core::estimator::ESTIMATORS {
        assert!(l.f64(e.column).is_ok(), "lengths table lacks {}", e.column);
    }
    for (name, _) in &l.columns {
        if name.starts_with("l_") {
            assert!(
                grancool_core::estimator::estimator(name).is_some(),
                "{name}"
            );
        }
    }
    let vf = l.f64("void_fraction").unwrap()[0];
    assert!(vf > 0.05 && vf < 0.5, "void fraction {vf}");
    assert_fails(
        &[
            "correlate",
            "--input",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["grancool.schema", "grid/1"],
    );
}

#[test]
fn scale_refuses_runs_with_different_snapshot_times() {
    // Two runs, one with a snapshot more: an error naming both folders, no
    // index panic.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "300", "1.732");
    let md = dir.path().join("md");
    let o = grancool(&[
        "md",
        "--input",
        input.to_str().unwrap(),
        "--out",
        md.to_str().unwrap(),
        "--t-relax",
        "0.1",
        "--t-end",
        "0.5",
        "--snapshot-t-min",
        "0.2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let grids = dir.path().join("grids");
    let snaps: Vec<String> = ["snap_000.parquet", "snap_001.parquet"]
        .iter()
        .map(|s| md.join(s).to_str().unwrap().to_string())
        .collect();
    let o = grancool(&[
        "coarse",
        "--input",
        &snaps[0],
        &snaps[1],
        "--out",
        grids.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let g: Vec<String> = ["grid_000.parquet", "grid_001.parquet"]
        .iter()
        .map(|s| grids.join(s).to_str().unwrap().to_string())
        .collect();
    let (c1, c2) = (dir.path().join("c1"), dir.path().join("c2"));
    for (out, inputs) in [(&c1, &g[..1]), (&c2, &g[..])] {
        let mut args = vec!["correlate", "--input"];
        args.extend(inputs.iter().map(std::string::String::as_str));
        args.extend(["--out", out.to_str().unwrap()]);
        let o = grancool(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let out = dir.path().join("s.parquet");
    assert_fails(
        &[
            "scale",
            "--input",
            c1.to_str().unwrap(),
            c2.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["snapshot times differ", "c1", "c2"],
    );
}

#[test]
fn md_and_coarse_refuse_inputs_and_folders_they_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    // Two cores overlapping in the input: the input's fault, named with the
    // pair, not the time step's.
    let mut p = grancool_core::Particles::default();
    p.push(7, [4.0, 5.0, 5.0], [0.0; 3]);
    p.push(9, [4.5, 5.0, 5.0], [0.0; 3]);
    let meta = grancool_core::RunMeta::new(
        grancool_core::SimBox::new(10.0).unwrap(),
        1,
        grancool_core::Model::default(),
        0.0005,
        "a user",
    );
    let bad = dir.path().join("overlap.parquet");
    grancool_io::write_snapshot(&bad, &p, &meta).unwrap();
    let out = dir.path().join("m");
    let o = out.to_str().unwrap();
    let args = [
        "md",
        "--input",
        bad.to_str().unwrap(),
        "--out",
        o,
        "--t-end",
        "1",
    ];
    assert_fails(
        &args,
        &[
            "overlap.parquet",
            "particles 7 and 9",
            "inside the hard core",
        ],
    );
    // It names no checkpoint, since none exists.
    assert!(!stderr(&grancool(&args)).contains("last good checkpoint"));
    // coarse refuses it too.
    assert_fails(
        &[
            "coarse",
            "--input",
            bad.to_str().unwrap(),
            "--out",
            dir.path().join("g0.parquet").to_str().unwrap(),
        ],
        &["overlap.parquet", "particles 7 and 9", "hard core"],
    );
    // A negative value reads as a value (was: "unexpected argument").
    let input = init(dir.path(), "300", "1.732");
    let i = input.to_str().unwrap();
    assert_fails(
        &["md", "--input", i, "--out", o, "--mu", "-1"],
        &["mu", "`mu`: must be finite and >= 0"],
    );
    // A folder holding a finished run is not reused, with or without --resume.
    let args = [
        "md",
        "--input",
        i,
        "--out",
        o,
        "--t-relax",
        "0.1",
        "--t-end",
        "0.3",
    ];
    let ok = grancool(&args);
    assert!(ok.status.success(), "{}", stderr(&ok));
    assert_fails(&args, &["holds a finished run"]);
    assert_fails(&[&args[..], &["--resume"]].concat(), &["nothing to resume"]);
    // Another run's files without a checkpoint: refused unless --resume.
    std::fs::remove_file(out.join("md.done")).unwrap();
    assert_fails(&args, &["holds another run's files", "--resume"]);
    // A grid too large for the memory: an error before allocating.
    assert_fails(
        &[
            "coarse",
            "--input",
            i,
            "--out",
            dir.path().join("g.parquet").to_str().unwrap(),
            "--grid",
            "100000",
        ],
        &["100000³", "GB", "available"],
    );
}

#[test]
fn a_finished_run_extends_to_a_later_t_end_bit_identically() {
    // Like a LAMMPS restart: run to t = 2, then --resume --t-end 4; every
    // file equals an uninterrupted run to t = 4, at the fixed step and with
    // the adaptive one, and from a run whose files spell its parameters as
    // md's files did before 2026-12-24 (`md.mu`, `md.t_end`, ...).
    for (extra, legacy) in [
        (&[][..], false),
        (&["--dt-max", "0.002"][..], false),
        (&[][..], true),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let input = init(dir.path(), "800", "0.3");
        let i = input.to_str().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        let args = |out: &Path, t_end: &str| {
            let mut v = vec![
                "md",
                "--input",
                i,
                "--out",
                out.to_str().unwrap(),
                "--t-relax",
                "0.5",
                "--t-end",
                t_end,
                "--thermo-every",
                "50",
                "--snapshot-t-min",
                "0.1",
            ]
            .into_iter()
            .map(String::from)
            .collect::<Vec<_>>();
            v.extend(extra.iter().map(std::string::ToString::to_string));
            v
        };
        let go = |v: Vec<String>| {
            let r: Vec<&str> = v.iter().map(std::string::String::as_str).collect();
            let o = grancool(&r);
            assert!(o.status.success(), "{}", stderr(&o));
        };
        go(args(&a, "4"));
        go(args(&b, "2"));
        if legacy {
            spell_as_before(&b);
        }
        go([args(&b, "4"), vec!["--resume".to_string()]].concat());
        let (ra, rb) = (md_outputs(&a), md_outputs(&b));
        let names =
            |r: &[(String, grancool_io::Table)]| r.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
        assert_eq!(names(&ra), names(&rb), "{extra:?}");
        for ((na, ta), (_, tb)) in ra.iter().zip(&rb) {
            assert_eq!(ta.meta, tb.meta, "{extra:?}: {na}: metadata");
            for ((ca, va), (_, vb)) in ta.columns.iter().zip(&tb.columns) {
                assert!(
                    va == vb,
                    "{extra:?}: {na}: column {ca} differs after the extension"
                );
            }
        }
    }
}

#[test]
fn exact_collisions_extend_bit_identically_from_any_time() {
    // A cold gas with exact collisions at the adaptive step, run to t = 12
    // and extended to it from t = 9, 11 and 11.8: the final states equal,
    // metadata included. md 0.5.4 as first written differed from t = 11 (a
    // new hold's bound outran the list check's schedule, which a restore
    // starts afresh, so the build came 4 steps apart) and, like 0.5.3, in
    // md.disp_bound from t = 11.8 (tightened on that schedule).
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "4000", "0.15");
    let i = input.to_str().unwrap();
    let run = |out: &Path, t_end: &str, resume: bool| {
        let mut v = vec![
            "md",
            "--input",
            i,
            "--out",
            out.to_str().unwrap(),
            "--t-relax",
            "1",
            "--t-end",
            t_end,
            "--mu",
            "0.1",
            "--thermo-every",
            "50",
            "--snapshot-t-min",
            "0.5",
            "--dt-max",
            "0.002",
            "--engine",
            "event",
            "--collisions",
            "exact",
        ];
        if resume {
            v.push("--resume");
        }
        let o = grancool(&v);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let whole = dir.path().join("whole");
    run(&whole, "12", false);
    let want = grancool_io::Table::read(&whole.join("final.parquet")).unwrap();
    for t1 in ["9", "11", "11.8"] {
        let b = dir.path().join(format!("from-{t1}"));
        run(&b, t1, false);
        run(&b, "12", true);
        let got = grancool_io::Table::read(&b.join("final.parquet")).unwrap();
        let keys: std::collections::BTreeSet<&String> =
            got.meta.keys().chain(want.meta.keys()).collect();
        let differ: Vec<&&String> = keys
            .iter()
            .filter(|k| got.meta.get(**k) != want.meta.get(**k))
            .collect();
        assert!(
            differ.is_empty(),
            "extended from t = {t1}: metadata {differ:?} differ"
        );
        for ((c, va), (_, vb)) in got.columns.iter().zip(&want.columns) {
            assert!(va == vb, "extended from t = {t1}: column {c} differs");
        }
    }
}

/// Rewrites every table of an md folder with its run parameters under the
/// keys md's files had before 2026-12-24: `ensemble.mu` as `md.mu`,
/// `protocol.<field>` as `md.<field>`.
fn spell_as_before(dir: &Path) {
    let mut renamed = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "parquet") {
            continue;
        }
        let mut t = grancool_io::Table::read(&p).unwrap();
        let keys: Vec<String> = t.meta.keys().cloned().collect();
        for k in keys {
            let old = match k.strip_prefix("protocol.") {
                Some(f) => format!("md.{f}"),
                None if k == "ensemble.mu" => "md.mu".to_string(),
                None => continue,
            };
            let v = t.meta.remove(&k).unwrap();
            t.meta.insert(old, v);
            renamed += 1;
        }
        t.source = None;
        t.write(&p).unwrap();
    }
    assert!(renamed > 20, "{renamed} keys renamed");
}

/// Every file of a folder, by name, with its bytes.
fn folder_bytes(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_refused_extension_leaves_the_finished_run_as_it_was() {
    // An extension with another mu, thermo interval or step is refused
    // before anything in the folder changes.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "800", "0.3");
    let i = input.to_str().unwrap();
    let out = dir.path().join("run");
    let base = |t_end: &'static str| {
        with_flags(
            md_args(i, out.to_str().unwrap()),
            &["--t-relax", "0.5", "--t-end", t_end, "--mu", "0.2"],
        )
    };
    let r = grancool(&base("2"));
    assert!(r.status.success(), "{}", stderr(&r));
    let before = folder_bytes(&out);
    assert!(before.iter().any(|(n, _)| n == "final.parquet"));
    for (flag, value, key) in [
        ("--mu", "0.3", "ensemble.mu"),
        ("--thermo-every", "100", "protocol.thermo_every"),
        ("--dt", "0.00025", "protocol.dt"),
    ] {
        let args = [with_flags(base("3"), &[flag, value]), vec!["--resume"]].concat();
        let r = grancool(&args);
        assert_eq!(r.status.code(), Some(2), "{flag}: {}", stderr(&r));
        assert!(
            stderr(&r).contains(&format!("`{key}`")),
            "{flag}: {}",
            stderr(&r)
        );
        assert!(folder_bytes(&out) == before, "{flag}: the folder changed");
    }
    // The untouched run still extends.
    let r = grancool(&[base("3"), vec!["--resume"]].concat());
    assert!(r.status.success(), "{}", stderr(&r));
}

#[test]
fn export_writes_extended_xyz_frames() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "300", "1.732");
    let out = dir.path().join("frames.xyz");
    assert_fails(
        &[
            "export",
            "--input",
            input.to_str().unwrap(),
            "--out",
            dir.path().join("f.json").to_str().unwrap(),
        ],
        &["extended XYZ", "LAMMPS dump"],
    );
    let o = grancool(&[
        "export",
        "--input",
        input.to_str().unwrap(),
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2 * (300 + 2));
    assert_eq!(lines[0], "300");
    let snap = grancool_io::Table::read(&input).unwrap();
    let l: f64 = snap.meta_parse("l").unwrap();
    assert!(
        lines[1].starts_with(&format!("Lattice=\"{l} 0 0 0 {l} 0 0 0 {l}\"")),
        "{}",
        lines[1]
    );
    assert!(
        lines[1].contains("Properties=species:S:1:pos:R:3:vel:R:3:id:I:1")
            && lines[1].contains("pbc=\"T T T\"")
    );
    // The first particle, every number as written in the snapshot.
    let f: Vec<&str> = lines[2].split(' ').collect();
    assert_eq!(f[0], "X");
    assert_eq!(f[1].parse::<f64>().unwrap(), snap.f64("x").unwrap()[0]);
    assert_eq!(f[6].parse::<f64>().unwrap(), snap.f64("vz").unwrap()[0]);
    assert_eq!(f[7].parse::<u32>().unwrap(), snap.u32("id").unwrap()[0]);
    // Unwrapped positions: a particle pushed across the box's face keeps
    // going in the unwrapped column (x + 0.3 beyond L), wrapped in pos.
    let (mut p, meta) = grancool_io::read_snapshot(&input).unwrap();
    let k = (0..p.len())
        .max_by(|&a, &b| p.x[a].total_cmp(&p.x[b]))
        .unwrap();
    let (x0, id) = (p.x[k], p.id[k]);
    p.x[k] = (x0 + 0.3) % l;
    let moved = dir.path().join("moved.parquet");
    grancool_io::write_snapshot(&moved, &p, &meta).unwrap();
    let out2 = dir.path().join("two.xyz");
    let o = grancool(&[
        "export",
        "--input",
        input.to_str().unwrap(),
        moved.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out2).unwrap();
    let row = text
        .lines()
        .skip(302 + 2)
        .map(|l| l.split(' ').collect::<Vec<_>>())
        .find(|f| f[7] == id.to_string())
        .unwrap();
    let (x, ux): (f64, f64) = (row[1].parse().unwrap(), row[8].parse().unwrap());
    assert!(
        x < 1.0 && (ux - (x0 + 0.3)).abs() < 1e-9,
        "x {x}, unwrapped {ux}, from {x0}"
    );
}

/// Copies of a snapshot at the times `ts`, named t0.parquet, t1.parquet...
fn timed_copies(dir: &Path, input: &Path, ts: &[f64]) -> Vec<String> {
    let (p, meta) = grancool_io::read_snapshot(input).unwrap();
    ts.iter()
        .enumerate()
        .map(|(k, &t)| {
            let mut m = meta.clone();
            m.t = t;
            m.step = 1000 * k as u64;
            let f = dir.join(format!("t{k}.parquet"));
            grancool_io::write_snapshot(&f, &p, &m).unwrap();
            f.to_str().unwrap().to_string()
        })
        .collect()
}

#[test]
fn export_selects_frames_and_writes_lammps_dumps() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "200", "1.732");
    let snaps = timed_copies(dir.path(), &input, &[0.0, 1.0, 2.0, 3.0, 4.0]);
    let times = |f: &Path| -> Vec<String> {
        std::fs::read_to_string(f)
            .unwrap()
            .lines()
            .filter_map(|l| l.split(' ').find_map(|w| w.strip_prefix("Time=")))
            .map(str::to_string)
            .collect()
    };
    let export = |out: &Path, extra: &[&str]| {
        let mut a = vec!["export", "--input"];
        a.extend(snaps.iter().map(String::as_str));
        a.extend(["--out", out.to_str().unwrap()]);
        a.extend(extra);
        let o = grancool(&a);
        assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
    };
    // Time is always a float; the selection in its documented order.
    let out = dir.path().join("all.xyz");
    export(&out, &[]);
    assert_eq!(times(&out), ["0.0", "1.0", "2.0", "3.0", "4.0"]);
    export(&out, &["--t-min", "1", "--every", "2"]);
    assert_eq!(times(&out), ["1.0", "3.0"]);
    export(&out, &["--t-max", "3.5", "--last", "2"]);
    assert_eq!(times(&out), ["2.0", "3.0"]);
    assert_fails(
        &[
            "export",
            "--input",
            &snaps[0],
            "--out",
            out.to_str().unwrap(),
            "--t-min",
            "9",
        ],
        &["no frame left"],
    );
    // A LAMMPS dump: the items of `dump custom`, one frame per snapshot.
    let dump = dir.path().join("f.dump");
    export(&dump, &["--last", "2"]);
    let text = std::fs::read_to_string(&dump).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2 * (11 + 200));
    let (p, meta) = grancool_io::read_snapshot(&input).unwrap();
    let l = meta.simbox.l;
    assert_eq!(
        lines[..11],
        [
            "ITEM: TIME".to_string(),
            "3.0".into(),
            "ITEM: TIMESTEP".into(),
            "3000".into(),
            "ITEM: NUMBER OF ATOMS".into(),
            "200".into(),
            "ITEM: BOX BOUNDS pp pp pp".into(),
            format!("0 {l}"),
            format!("0 {l}"),
            format!("0 {l}"),
            "ITEM: ATOMS id type x y z vx vy vz xu yu zu".into(),
        ]
    );
    let f: Vec<f64> = lines[11].split(' ').map(|x| x.parse().unwrap()).collect();
    assert_eq!(f[0] as u32, p.id[0] + 1);
    assert_eq!(f[2], p.x[0]);
    assert_eq!(f[7], p.vz[0]);
}

#[test]
fn md_checkpoints_and_stops_on_sigterm_and_resumes_bit_identically() {
    // What Slurm does at a time limit (SIGTERM, or SIGUSR1 with --signal).
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "4000", "1.732");
    let i = input.to_str().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let (sa, sb) = (a.to_str().unwrap(), b.to_str().unwrap());
    let started = std::time::Instant::now();
    let o = grancool(&md_args(i, sa));
    assert!(o.status.success(), "{}", stderr(&o));
    let whole = started.elapsed();
    let mut stopped = 0;
    for (k, sig) in ["-TERM", "-USR1", "-INT"].iter().enumerate() {
        let child = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args([md_args(i, sb), vec!["--resume"]].concat())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Signalled once it is stepping: after it wrote a checkpoint of its
        // own (each later run resumes from the one before's).
        let ckpt = b.join("checkpoint.parquet");
        let stamp = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
        let before = stamp(&ckpt);
        let t0 = std::time::Instant::now();
        while stamp(&ckpt) == before && t0.elapsed() < whole * 20 {
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        let pid = child.id().to_string();
        let _ = Command::new("kill").args([*sig, &pid]).output();
        let o = child.wait_with_output().unwrap();
        let err = text(&o);
        assert_eq!(o.status.code(), Some(2), "{sig}: {err}");
        if k > 0 {
            assert!(resumed_at(&err) > 0, "{sig}: not resumed: {err}");
        }
        assert!(
            err.contains("stopped on request") && !err.contains("panicked"),
            "{sig}: {err}"
        );
        assert!(
            b.join("checkpoint.parquet").exists(),
            "{sig}: no checkpoint"
        );
        stopped += 1;
    }
    assert_eq!(stopped, 3, "every signal must stop md");
    let o = grancool(&[md_args(i, sb), vec!["--resume"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(resumed_at(&text(&o)) > 0, "{}", text(&o));
    same_outputs(&a, &b, "the signals and the resume");
}

// A table of cases with its setup: one case a few lines.
#[test]
fn bad_command_inputs_are_refused_with_their_flag_and_range() {
    // Each case: exit 2, no panic, and the fragments that name the flag or
    // key, the value and what is allowed. Were: a flag error for negative
    // numbers, an abort, hangs, and exit 0 with one run counted twice.
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let input = init(dir.path(), "500", "1.0");
    let i = input.to_str().unwrap().to_string();
    for m in ["8", "10"] {
        let o = grancool(&[
            "coarse",
            "--input",
            &i,
            "--grid",
            m,
            "--out",
            &d(&format!("g{m}.parquet")),
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let (g8, g10) = (d("g8.parquet"), d("g10.parquet"));
    let o = grancool(&["correlate", "--input", &g8, "--out", &d("c8")]);
    assert!(o.status.success(), "{}", text(&o));
    let o = grancool(&["correlate", "--input", &g10, "--out", &d("c10")]);
    assert!(o.status.success(), "{}", text(&o));
    // A grid copied (the same time twice), a grid of another seed, and a
    // second snapshot of the same file name in another folder.
    std::fs::copy(&g8, d("g8copy.parquet")).unwrap();
    std::fs::create_dir_all(d("s4")).unwrap();
    let o = grancool(&[
        "init",
        "--n",
        "500",
        "--seed",
        "4",
        "--out",
        &d("s4/init.parquet"),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = grancool(&[
        "coarse",
        "--input",
        &d("s4/init.parquet"),
        "--grid",
        "8",
        "--out",
        &d("g8s4.parquet"),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    // Grids whose metadata say m = 2^32 (m³ overflows), m = 2, or l = NaN.
    for (name, key, value) in [
        ("gm32.parquet", "m", "4294967296"),
        ("gm2.parquet", "m", "2"),
        ("gnan.parquet", "l", "NaN"),
    ] {
        let mut t = grancool_io::Table::read(Path::new(&g8)).unwrap();
        t.set_meta(key, value);
        t.write(Path::new(&d(name))).unwrap();
    }
    // A copy of a run's folder is the same run under another name.
    std::fs::create_dir_all(d("c8copy")).unwrap();
    for e in std::fs::read_dir(d("c8")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), Path::new(&d("c8copy")).join(e.file_name())).unwrap();
    }
    let yaml = dir.path().join("p.yaml");
    std::fs::write(
        &yaml,
        "name: p\ninit:\n  n: 1200\nensemble:\n  mu: [0.1]\n  seeds: [1]\n",
    )
    .unwrap();
    let b = BadInputs {
        dir: dir.path().to_path_buf(),
        i: i.clone(),
        g8: g8.clone(),
        g10: g10.clone(),
        yaml: yaml.to_str().unwrap().to_string(),
    };
    let mut cases = bad_input_cases_files(&b);
    cases.extend(bad_input_cases_flags(&b));
    for (args, needles) in &cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = grancool(&a);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {t}");
        assert!(!t.contains("panicked"), "{a:?}: {t}");
        for n in needles {
            assert!(t.contains(n), "{a:?}: {t:?} lacks {n:?}");
        }
    }
    // Nothing was written by a refusal.
    assert!(!dir.path().join("c").exists() && !dir.path().join("s.parquet").exists());
    assert!(!dir.path().join("x.parquet").exists());
}

/// The files [`bad_command_inputs_are_refused_with_their_flag_and_range`]
/// made, as its cases name them.
struct BadInputs {
    dir: std::path::PathBuf,
    /// An initial state.
    i: String,
    /// Its grids of 8³ and 10³.
    g8: String,
    g10: String,
    /// A pipeline file.
    yaml: String,
}

type Cases = Vec<(Vec<String>, Vec<&'static str>)>;

impl BadInputs {
    fn d(&self, n: &str) -> String {
        self.dir.join(n).to_str().unwrap().to_string()
    }

    /// An md command on the initial state with `extra` flags.
    fn md(&self, extra: &[&str]) -> Vec<String> {
        let mut v: Vec<String> = [
            "md",
            "--input",
            &self.i,
            "--out",
            &self.d("md"),
            "--t-end",
            "1",
        ]
        .iter()
        .map(ToString::to_string)
        .collect();
        v.extend(extra.iter().map(ToString::to_string));
        v
    }
}

/// The first half of the cases: each command, and what its error names.
fn bad_input_cases_files(b: &BadInputs) -> Cases {
    vec![
        (
            own(&[
                "init",
                "--n",
                "100",
                "--density",
                "-1",
                "--out",
                &b.d("x.parquet"),
            ]),
            vec!["density", "-1"],
        ),
        (
            own(&["init", "--n", "4000000000", "--out", &b.d("x.parquet")]),
            vec!["N = 4000000000", "GB", "available"],
        ),
        (
            b.md(&["--checkpoint-secs", "-1"]),
            vec!["checkpoint_secs", "at least 0.05"],
        ),
        (
            b.md(&["--checkpoint-secs", "NaN"]),
            vec!["checkpoint_secs", "NaN"],
        ),
        (
            b.md(&["--snapshots-per-decade", "100000"]),
            vec!["snapshots_per_decade", "at most 100"],
        ),
        (
            own(&[
                "scale",
                "--input",
                &b.d("c"),
                &b.d("c"),
                "--out",
                &b.d("s.parquet"),
            ]),
            vec!["--input", "same file"],
        ),
        (
            own(&[
                "scale",
                "--input",
                &b.d("c1"),
                &b.d("c2"),
                "--out",
                &b.d("s.parquet"),
                "--n-boot",
                "0",
            ]),
            vec!["--n-boot", "use 50 to 100000"],
        ),
        (
            own(&[
                "scale",
                "--input",
                &b.d("c1"),
                &b.d("c2"),
                "--out",
                &b.d("s.parquet"),
                "--t-min",
                "nan",
            ]),
            vec!["--t-min", "NaN"],
        ),
        (
            own(&["correlate", "--input", &b.g8, &b.g8, "--out", &b.d("c")]),
            vec!["--input", "same file"],
        ),
        (
            own(&["correlate", "--input", &b.g8, &b.g10, "--out", &b.d("c")]),
            vec!["10³ grid", "8³ grid"],
        ),
    ]
}

/// The second half of the cases.
fn bad_input_cases_flags(b: &BadInputs) -> Cases {
    vec![
        (
            own(&[
                "correlate",
                "--input",
                &b.d("gm32.parquet"),
                "--out",
                &b.d("c"),
            ]),
            vec!["gm32.parquet", "`m`", "4 to 2048"],
        ),
        (
            own(&[
                "correlate",
                "--input",
                &b.d("gm2.parquet"),
                "--out",
                &b.d("c"),
            ]),
            vec!["gm2.parquet", "`m`", "4 to 2048"],
        ),
        (
            own(&[
                "correlate",
                "--input",
                &b.d("gnan.parquet"),
                "--out",
                &b.d("c"),
            ]),
            vec!["gnan.parquet", "`l`", "finite and > 0"],
        ),
        (
            own(&[
                "correlate",
                "--input",
                &b.g8,
                &b.d("g8copy.parquet"),
                "--out",
                &b.d("c"),
            ]),
            vec!["g8copy.parquet", "each time once"],
        ),
        (
            own(&[
                "correlate",
                "--input",
                &b.g8,
                &b.d("g8s4.parquet"),
                "--out",
                &b.d("c"),
            ]),
            vec!["of seed 4", "one correlate is one run"],
        ),
        (
            own(&[
                "coarse",
                "--input",
                &b.i,
                &b.d("s4/init.parquet"),
                "--grid",
                "8",
                "--out",
                &b.d("gg"),
            ]),
            vec!["have one file name"],
        ),
        (
            own(&[
                "scale",
                "--input",
                &b.d("c8"),
                &b.d("c8copy"),
                "--out",
                &b.d("s.parquet"),
            ]),
            vec!["c8copy", "the same run twice"],
        ),
        (
            own(&[
                "scale",
                "--input",
                &b.d("c8"),
                &b.d("c10"),
                "--out",
                &b.d("s.parquet"),
            ]),
            vec!["one box and one grid"],
        ),
        (
            own(&[
                "scale",
                "--input",
                &b.d("c8"),
                "--thermo",
                &b.g8,
                "--out",
                &b.d("s.parquet"),
            ]),
            vec!["a `grid/1` file, not a thermo table"],
        ),
        (
            own(&["run", b.yaml.as_str(), "--stage", "md", "--force", "coarse"]),
            vec!["'--stage <STAGE>' cannot be used with '--force <FORCE>'"],
        ),
    ]
}

#[test]
#[ignore = "needs python3 with ase (pip install ase): .ci/run installs it and runs the ignored tests"]
fn ase_reads_the_export_with_its_velocities_ids_and_unwrapped_positions() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "300", "1.732");
    let out = dir.path().join("frames.xyz");
    let o = grancool(&[
        "export",
        "--input",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // ase prints what it read; the snapshot is the reference.
    let script = format!(
        "import ase.io\na = ase.io.read({:?})\nv = a.get_velocities()\n\
         print(len(a), v[0][0], v[0][1], v[0][2], a.arrays['id'][0], a.arrays['unwrapped'][0][0], a.cell[0][0])\n",
        out.to_str().unwrap()
    );
    let py = Command::new("python3")
        .args(["-c", &script])
        .output()
        .expect("python3 (with ase) on this machine");
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let said = String::from_utf8_lossy(&py.stdout).into_owned();
    let f: Vec<f64> = said
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let (p, meta) = grancool_io::read_snapshot(&input).unwrap();
    assert_eq!(f[0] as usize, p.len());
    for (k, v) in [p.vx[0], p.vy[0], p.vz[0]].into_iter().enumerate() {
        assert!(
            (f[1 + k] - v).abs() <= 1e-12 * v.abs().max(1.0),
            "{said}: v[{k}] = {v}"
        );
    }
    assert_eq!(f[4] as u32, p.id[0]);
    assert!((f[5] - p.pos(0)[0]).abs() < 1e-12, "{said}");
    assert!((f[6] - meta.simbox.l).abs() < 1e-12, "{said}");
}

#[test]
#[ignore = "needs python3 with ase (pip install ase): .ci/run installs it and runs the ignored tests"]
fn ase_reads_the_lammps_dump_frames_with_their_velocities() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "300", "1.732");
    let snaps = timed_copies(dir.path(), &input, &[0.0, 2.5]);
    let out = dir.path().join("frames.lammpstrj");
    let mut a = vec!["export", "--input"];
    a.extend(snaps.iter().map(String::as_str));
    a.extend(["--out", out.to_str().unwrap()]);
    let o = grancool(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    // ase's own LAMMPS reader (units "ASE" leaves the numbers as written).
    let script = format!(
        "import ase.io\nfr = ase.io.read({:?}, index=':', format='lammps-dump-text', units='ASE')\n\
         a = fr[-1]\nv = a.get_velocities()\n\
         print(len(fr), len(a), a.positions[0][0], v[0][0], v[0][2], a.cell[0][0])\n",
        out.to_str().unwrap()
    );
    let py = Command::new("python3")
        .args(["-c", &script])
        .output()
        .expect("python3 (with ase) on this machine");
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let said = String::from_utf8_lossy(&py.stdout).into_owned();
    let f: Vec<f64> = said
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let (p, meta) = grancool_io::read_snapshot(&input).unwrap();
    assert_eq!(f[0] as usize, 2, "{said}");
    assert_eq!(f[1] as usize, p.len());
    // ase sorts by id: the first row is id 0 (dump id 1), the file's first.
    let k = (0..p.len()).find(|&i| p.id[i] == 0).unwrap();
    assert!((f[2] - p.x[k]).abs() < 1e-12, "{said}");
    assert!(
        (f[3] - p.vx[k]).abs() < 1e-9 * p.vx[k].abs().max(1.0),
        "{said}"
    );
    assert!(
        (f[4] - p.vz[k]).abs() < 1e-9 * p.vz[k].abs().max(1.0),
        "{said}"
    );
    assert!((f[5] - meta.simbox.l).abs() < 1e-12, "{said}");
}

#[test]
#[ignore = "needs python3 with gsd (pip install gsd): .ci/run installs it and runs the ignored tests"]
fn gsd_readers_read_the_selected_frames_with_their_particles() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "400", "1.732");
    let md = dir.path().join("md");
    let o = grancool(&md_args(input.to_str().unwrap(), md.to_str().unwrap()));
    assert!(o.status.success(), "{}", stderr(&o));
    let snaps: Vec<std::path::PathBuf> = {
        let mut v: Vec<_> = std::fs::read_dir(&md)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with("snap_")
            })
            .collect();
        v.sort();
        v
    };
    let out = dir.path().join("frames.gsd");
    let mut a = vec!["export", "--input"];
    a.extend(snaps.iter().map(|p| p.to_str().unwrap()));
    a.extend([
        "--out",
        out.to_str().unwrap(),
        "--t-min",
        "0.5",
        "--every",
        "2",
    ]);
    let o = grancool(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    // The frames the selection keeps: t >= 0.5, every second.
    let kept: Vec<(grancool_core::Particles, grancool_core::RunMeta)> = snaps
        .iter()
        .map(|f| grancool_io::read_snapshot(f).unwrap())
        .filter(|(_, m)| m.t >= 0.5)
        .step_by(2)
        .collect();
    assert!(kept.len() >= 2);
    // gsd's C reader (gsd.hoomd) and its pure-Python one (gsd.pygsd).
    let script = format!(
        "import gsd.hoomd, gsd.pygsd\nt = gsd.hoomd.open({path:?}, 'r')\n\
         for f in t:\n    p = f.particles\n    print(f.configuration.step, f.log['grancool/t'][0], \
         p.N, f.configuration.box[0], p.position[0][0], p.position[0][2], p.velocity[0][1], \
         p.diameter[0], f.log['particles/id'][0], abs(p.image).max())\n\
         g = gsd.pygsd.GSDFile(open({path:?}, 'rb'))\nprint(g.nframes, g.read_chunk(0, 'particles/N')[0])\n",
        path = out.to_str().unwrap()
    );
    let py = Command::new("python3")
        .args(["-c", &script])
        .output()
        .expect("python3 (with gsd) on this machine");
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let said = String::from_utf8_lossy(&py.stdout).into_owned();
    let lines: Vec<Vec<f64>> = said
        .lines()
        .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(lines.len(), kept.len() + 1, "{said}");
    for ((p, m), f) in kept.iter().zip(&lines) {
        let k = (0..p.len()).min_by_key(|&i| p.id[i]).unwrap();
        let l = m.simbox.l;
        assert_eq!(f[0] as u64, m.step, "{said}");
        assert!((f[1] - m.t).abs() < 1e-12, "{said}");
        assert_eq!(f[2] as usize, p.len());
        assert!((f[3] - l).abs() < 1e-5 * l, "{said}");
        // 32-bit floats: within their rounding.
        assert!((f[4] - (p.x[k] - 0.5 * l)).abs() < 1e-5 * l, "{said}");
        assert!((f[5] - (p.z[k] - 0.5 * l)).abs() < 1e-5 * l, "{said}");
        assert!(
            (f[6] - p.vy[k]).abs() < 1e-6 * p.vy[k].abs().max(1.0),
            "{said}"
        );
        assert_eq!((f[7], f[8]), (m.model.r1, f64::from(p.id[k])), "{said}");
    }
    // The first frame's images are zero (unwrapped from there).
    assert_eq!(lines[0][9], 0.0, "{said}");
    let last = lines.last().unwrap();
    assert_eq!(
        (last[0] as usize, last[1] as usize),
        (kept.len(), kept[0].0.len())
    );
}

// A table of cases with its setup: one case a few lines.
#[test]
fn extreme_values_and_special_files_are_refused_not_panicked_on() {
    // Issue #43's cases 4, 10, 11, 13 and 14: each exits 2 within 10 s with
    // the key or file at fault; before, they panicked (101), hung, ran
    // without bound, or replaced a FIFO with a Parquet file.
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let input = init(dir.path(), "500", "1.0");
    let i = input.to_str().unwrap().to_string();
    let fifo = d("fifo");
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let yaml = d("p.yaml");
    std::fs::write(
        &yaml,
        "name: p\ninit:\n  n: 1200\nensemble:\n  mu: [0.1]\n  seeds: [1]\n",
    )
    .unwrap();
    let md = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["md", "--input", &i, "--out", &d("md")]
            .iter()
            .map(ToString::to_string)
            .collect();
        v.extend(extra.iter().map(ToString::to_string));
        v
    };
    // An input with a speed of 1e200, and a data folder that is a dangling
    // link.
    let (mut fast, meta) = grancool_io::read_snapshot(&input).unwrap();
    fast.vx[3] = 1e200;
    grancool_io::write_snapshot(Path::new(&d("fast.parquet")), &fast, &meta).unwrap();
    std::os::unix::fs::symlink(d("nowhere"), d("dangling")).unwrap();
    let dangling = d("dangling.yaml");
    std::fs::write(
        &dangling,
        "name: p\ndata: dangling\ninit:\n  n: 1200\nensemble:\n  mu: [0.1]\n  seeds: [1]\n",
    )
    .unwrap();
    let cases: Vec<(Vec<String>, Vec<&str>)> = vec![
        (
            own(&["md", "--input", &d("fast.parquet"), "--out", &d("md")]),
            vec!["fast.parquet", "has speed 1e200"],
        ),
        (
            own(&["run", &dangling]),
            vec!["symbolic link", "does not exist"],
        ),
        (
            md(&["--checkpoint-secs", "1e30"]),
            vec!["checkpoint_secs", "at most 1e9"],
        ),
        (
            own(&["run", &yaml, "--set", "protocol.checkpoint_secs=1e30"]),
            vec!["checkpoint_secs", "at most 1e9"],
        ),
        (
            md(&["--dt", "1e-9", "--t-end", "1"]),
            vec!["`dt`", "base steps", "more than 1e10"],
        ),
        (
            own(&["run", &yaml, "--set", "protocol.dt=1e-12"]),
            vec!["dt", "base steps"],
        ),
        (
            own(&[
                "init",
                "--n",
                "100",
                "--density",
                "1e-300",
                "--out",
                &d("x.parquet"),
            ]),
            vec!["density", "overlap checks"],
        ),
        (
            own(&["init", "--n", "100", "--out", &fifo]),
            vec!["fifo", "not a regular file"],
        ),
        (own(&["run", &fifo]), vec!["fifo", "not a regular file"]),
        (own(&["status", &fifo]), vec!["fifo", "not a regular file"]),
        (
            own(&["run", "/dev/zero"]),
            vec!["/dev/zero", "not a regular file"],
        ),
        (
            own(&[
                "init",
                "--params",
                &fifo,
                "--n",
                "100",
                "--out",
                &d("x.parquet"),
            ]),
            vec!["fifo", "not a regular file"],
        ),
        (
            md(&["--params", "/dev/zero"]),
            vec!["/dev/zero", "not a regular file"],
        ),
    ];
    for (args, needles) in &cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = grancool_within(10, &a);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {t}");
        assert!(!t.contains("panicked"), "{a:?}: {t}");
        for n in needles {
            assert!(t.contains(n), "{a:?}: {t:?} lacks {n:?}");
        }
    }
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    assert!(!dir.path().join("x.parquet").exists() && !dir.path().join("md").exists());
}

#[test]
fn long_runs_on_request_huge_intervals_and_a_full_stderr_are_no_panic() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let input = init(dir.path(), "500", "1.0");
    let i = input.to_str().unwrap().to_string();
    // --allow-long-runs lets the same run start (killed here after 3 s).
    let o = grancool_within(
        3,
        &[
            "--allow-long-runs",
            "md",
            "--input",
            &i,
            "--out",
            &d("long"),
            "--dt",
            "1e-9",
            "--t-end",
            "1",
        ],
    );
    assert_eq!(o.status.code(), None, "{}", text(&o));
    assert!(!text(&o).contains("base steps"), "{}", text(&o));
    // A progress interval past what a Duration holds is no panic.
    let o = grancool_within(
        30,
        &[
            "--progress-every",
            "1e30",
            "init",
            "--n",
            "100",
            "--out",
            &d("y.parquet"),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    // A full stderr is no panic: the error is dropped, the status kept.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_grancool"))
        .args(["run", "nope.yaml"])
        .stderr(full)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn md_progress_lines_show_the_t_of_their_step() {
    // A log's line: "progress: md: P % (STEP of TOTAL), t = T, ...": t is
    // the time of that step, (STEP - n_relax) dt, not of an earlier one.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "2000", "1.732");
    let out = dir.path().join("md");
    let o = grancool(&[
        "md",
        "--input",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--t-relax",
        "0.5",
        "--t-end",
        "6",
        "--progress-every",
        "0.02",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let mut seen = 0;
    for l in err.lines().filter(|l| l.starts_with("progress: md:")) {
        let step: f64 = l
            .split('(')
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let t: f64 = l
            .split("t = ")
            .nth(1)
            .unwrap()
            .split(',')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let want = (step - 1000.0) * 0.0005;
        assert!((t - want).abs() <= 0.006, "{l}: t of step {step} is {want}");
        seen += 1;
    }
    assert!(seen >= 3, "only {seen} progress lines:\n{err}");
}

#[test]
fn a_second_signal_stops_md_at_once() {
    // The first SIGINT asks md to checkpoint and stop; a second one, sent
    // before it could, ends the process at once with status 130.
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "20000", "1.732");
    let out = dir.path().join("md");
    let child = Command::new(env!("CARGO_BIN_EXE_grancool"))
        .args(with_flags(
            md_args(input.to_str().unwrap(), out.to_str().unwrap()),
            &["--t-end", "400", "--checkpoint-steps", "1000000"],
        ))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once it steps (its first snapshot is written), two signals.
    let t0 = std::time::Instant::now();
    while !out.join("snap_000.parquet").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let pid = child.id().to_string();
    // Two deliveries, not one: a signal sent while the same one is still
    // pending merges with it.
    // One shell sends them back to back while md lives (its kill is a
    // builtin: no process start between): the first that md's handler has
    // taken asks it to stop, and the next one delivered ends it.
    let every =
        format!("i=0; while [ $i -lt 100000 ] && kill -INT {pid} 2>/dev/null; do i=$((i+1)); done");
    let _ = Command::new("sh").args(["-c", &every]).output();
    let o = child.wait_with_output().unwrap();
    assert!(!text(&o).contains("panicked"), "{}", text(&o));
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
}

#[test]
fn scale_analyses_an_ensemble_made_by_hand() {
    // init, md, coarse and correlate of two seeds by their commands, then
    // scale over both: the rows the pipeline's scale stage would give.
    let dir = tempfile::tempdir().unwrap();
    let mut corr = Vec::new();
    let mut thermo = Vec::new();
    for seed in ["1", "2"] {
        let d = dir.path().join(format!("s{seed}"));
        std::fs::create_dir_all(&d).unwrap();
        let input = d.join("init.parquet");
        let md = d.join("md");
        let grids = d.join("grids");
        let c = d.join("corr");
        let run = |args: &[&str]| {
            let o = grancool(args);
            assert!(o.status.success(), "{args:?}: {}", text(&o));
        };
        run(&[
            "init",
            "--n",
            "1200",
            "--seed",
            seed,
            "--out",
            input.to_str().unwrap(),
        ]);
        run(&[
            "md",
            "--input",
            input.to_str().unwrap(),
            "--out",
            md.to_str().unwrap(),
            "--t-relax",
            "0.5",
            "--t-end",
            "4",
            "--mu",
            "0.2",
            "--snapshot-t-min",
            "0.1",
        ]);
        let snaps: Vec<String> = std::fs::read_dir(&md)
            .unwrap()
            .map(|e| e.unwrap().path().to_str().unwrap().to_string())
            .filter(|p| p.contains("snap_"))
            .collect();
        let mut args = vec!["coarse", "--input"];
        args.extend(snaps.iter().map(String::as_str));
        args.extend(["--out", grids.to_str().unwrap()]);
        run(&args);
        let gs: Vec<String> = std::fs::read_dir(&grids)
            .unwrap()
            .map(|e| e.unwrap().path().to_str().unwrap().to_string())
            .collect();
        let mut args = vec!["correlate", "--input"];
        args.extend(gs.iter().map(String::as_str));
        args.extend(["--out", c.to_str().unwrap()]);
        run(&args);
        corr.push(c.to_str().unwrap().to_string());
        thermo.push(md.join("thermo.parquet").to_str().unwrap().to_string());
    }
    let out = dir.path().join("scaling.parquet");
    let o = grancool(&[
        "scale",
        "--input",
        &corr[0],
        &corr[1],
        "--thermo",
        &thermo[0],
        &thermo[1],
        "--out",
        out.to_str().unwrap(),
        "--t-min",
        "0.3",
        "--haff-t-max",
        "1",
        "--n-boot",
        "100",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("alpha") && text(&o).contains("wrote"),
        "{}",
        text(&o)
    );
    let rows = grancool_pipeline::read_rows(&grancool_io::Table::read(&out).unwrap()).unwrap();
    let alpha = rows.iter().find(|r| r.quantity == Quantity::Alpha).unwrap();
    assert_eq!((alpha.mu, alpha.n_runs), (0.2, 2));
    assert!(alpha.value.is_finite() && alpha.error > 0.0, "{alpha:?}");
    assert_eq!(alpha.window.0, 0.3);
    let tau = rows
        .iter()
        .find(|r| r.quantity == Quantity::HaffTau)
        .unwrap();
    assert!(tau.value > 0.0 && tau.value.is_finite(), "{tau:?}");
    // A verdict row for the paper's length: two runs are too few.
    let v = rows
        .iter()
        .find(|r| r.quantity == Quantity::Verdict("l_v"))
        .unwrap();
    assert!(v.note.contains("needs at least 4"), "{v:?}");
}

/// `key -> default` of the key table in docs/pipeline.md.
fn documented_defaults() -> std::collections::BTreeMap<String, String> {
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/pipeline.md"),
    )
    .unwrap();
    doc.lines()
        .filter_map(|l| {
            let mut cells = l.split('|').map(str::trim);
            let (_, key, default) = (cells.next()?, cells.next()?, cells.next()?);
            let key = key.strip_prefix('`')?.strip_suffix('`')?;
            Some((key.to_string(), default.trim_matches('`').to_string()))
        })
        .collect()
}

#[test]
fn help_defaults_are_the_documented_pipeline_defaults() {
    // Each flag of a single-stage command that is also a pipeline key: the
    // default --help prints must be the one docs/pipeline.md gives (once
    // they differed: 12 against 24 steps per contact). Both come from the
    // stage's one parameter struct now; this checks the docs against it.
    let docs = documented_defaults();
    for (cmd, sections, least) in [
        ("md", &["protocol"][..], 10),
        ("scale", &["analysis"][..], 11),
        ("init", &["init", "model"][..], 6),
        ("coarse", &["grid"][..], 1),
    ] {
        let help = String::from_utf8(grancool(&[cmd, "--help"]).stdout).unwrap();
        let mut compared = 0;
        let mut flag: Option<String> = None;
        for line in help.lines().map(str::trim) {
            if let Some(rest) = line.strip_prefix("--") {
                flag = Some(rest.split([' ', '=']).next().unwrap().to_string());
            }
            let (Some(f), Some(k)) = (&flag, line.find("[default: ")) else {
                continue;
            };
            let shown = line[k + 10..].split(']').next().unwrap().trim();
            // Defaults that are not values (md's dt is the input's, scale's
            // t_max the last time): said in words on both sides.
            if shown.starts_with("the ") {
                flag = None;
                continue;
            }
            let Some((key, doc)) = sections.iter().find_map(|s| {
                let key = format!("{s}.{}", f.replace('-', "_"));
                docs.get(&key).map(|d| (key, d))
            }) else {
                flag = None;
                continue;
            };
            let same = match (shown.parse::<f64>(), doc.parse::<f64>()) {
                (Ok(a), Ok(b)) => a == b,
                (Ok(a), _) if doc == "√3" => a == 3f64.sqrt(),
                _ => shown.split(':').next().unwrap() == doc.as_str(),
            };
            assert!(
                same,
                "{cmd} --{f}: --help says {shown:?}, docs/pipeline.md {doc:?} for {key}"
            );
            compared += 1;
            flag = None;
        }
        assert!(
            compared >= least,
            "{cmd}: compared {compared} defaults:\n{help}"
        );
    }
}

#[test]
fn structure_reports_long_waves_per_file_and_averaged_by_time() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for seed in ["1", "2"] {
        let out = dir.path().join(format!("s{seed}.parquet"));
        let o = grancool(&[
            "init",
            "--n",
            "3000",
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        files.push(out.to_str().unwrap().to_string());
    }
    // Shell 1's S from the library, per file, then their mean.
    let s1: Vec<f64> = files
        .iter()
        .map(|f| {
            let (p, meta) = grancool_io::read_snapshot(Path::new(f)).unwrap();
            let pos: Vec<[f64; 3]> = (0..p.len()).map(|i| p.pos(i)).collect();
            grancool_init::structure::particle_sk(&pos, meta.simbox.l, 1)[0].s
        })
        .collect();
    let cell = |line: &str, k: usize| -> f64 {
        let c = line.split('|').nth(k).unwrap().trim();
        c.split_whitespace().next().unwrap().parse().unwrap()
    };
    let o = grancool(&[
        "structure",
        "--shells",
        "2",
        "--input",
        &files[0],
        &files[1],
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let rows: Vec<&str> = out.lines().skip(2).collect();
    assert_eq!(rows.len(), 2, "{out}");
    for (k, r) in rows.iter().enumerate() {
        assert!((cell(r, 6) - s1[k]).abs() < 5e-5, "{r} against {}", s1[k]);
    }
    let o = grancool(&[
        "structure",
        "--shells",
        "2",
        "--by-time",
        "--input",
        &files[0],
        &files[1],
    ]);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let rows: Vec<&str> = out.lines().skip(2).collect();
    assert_eq!(rows.len(), 1, "{out}");
    assert!(
        rows[0].contains("| 2 (") && rows[0].contains(" ± "),
        "{out}"
    );
    assert!(
        (cell(rows[0], 6) - 0.5 * (s1[0] + s1[1])).abs() < 5e-5,
        "{out}"
    );
}

/// Two pipelines' results made up with known exponents (no MD): a study
/// over them recovers the exponents, the shift between them, paired by
/// seed, and names its inputs; bad study files are refused by field.
#[test]
fn a_study_recovers_known_exponents_and_their_shift() {
    use grancool_io::{Column, Table};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // L = c_s t^alpha_s per seed; b's exponent is a's less 0.05 plus a
    // per-seed offset of mean zero.
    let seeds = [1u64, 2, 3, 4];
    let offs = [0.01, -0.01, 0.02, -0.02];
    for (name, alpha) in [("sa", 0.30), ("sb", 0.25)] {
        std::fs::write(
            d.join(format!("{name}.yaml")),
            format!(
                "name: {name}\ndata: data\ninit:\n  n: 600\n  density: 0.514\nensemble:\n  mu: [0.1]\n  seeds: [1, 2, 3, 4]\n"
            ),
        )
        .unwrap();
        let (mut t, mut mu, mut seed, mut l) = (vec![], vec![], vec![], vec![]);
        for (k, &s) in seeds.iter().enumerate() {
            let a = if name == "sb" { alpha + offs[k] } else { alpha };
            for i in 0..13 {
                let tt = 10f64.powf(0.25 * f64::from(i));
                t.push(tt);
                mu.push(0.1);
                seed.push(s);
                l.push((1.0 + 0.2 * k as f64) * tt.powf(a));
            }
        }
        let mut tab = Table::default();
        tab.push("t", Column::F64(t));
        tab.push("mu", Column::F64(mu));
        tab.push("seed", Column::U64(seed));
        for est in ["l_v", "l_v_norm", "l_vm"] {
            tab.push(est, Column::F64(l.clone()));
        }
        let res = d.join("data/results").join(name);
        std::fs::create_dir_all(&res).unwrap();
        tab.write(&res.join("lengths.parquet")).unwrap();
    }
    let study = d.join("s.yaml");
    std::fs::write(
        &study,
        "name: known\npipelines:\n  - {label: a, file: sa.yaml}\n  - {label: b, file: sb.yaml}\n\
         baseline: a\nwindows:\n  - {name: all, from: 1.0, to: 1000.0}\n\
         systematics:\n  - {what: \"the exponent made up\", a: a, b: b}\n",
    )
    .unwrap();
    let out = grancool(&["study", study.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let folder = d.join("data/results/study-known");
    let md = std::fs::read_to_string(folder.join("study.md")).unwrap();
    let first: String = md.lines().take(4).collect::<Vec<_>>().join("\n");
    assert!(first.contains("α = 0.300 ± 0.000"), "{first}");
    // Beside the per-run fits, the ensemble mean's fit and its bootstrap:
    // a pure power law of one exponent a run gives it with no spread.
    let ex = std::fs::read_to_string(folder.join("exponents.csv")).unwrap();
    let row: Vec<&str> = ex
        .lines()
        .find(|l| l.starts_with("a,l_v,all,"))
        .unwrap()
        .split(',')
        .collect();
    let (fit, sd): (f64, f64) = (row[9].parse().unwrap(), row[10].parse().unwrap());
    assert!((fit - 0.3).abs() < 1e-9 && sd.abs() < 1e-9, "{row:?}");
    let budget = std::fs::read_to_string(folder.join("budget.csv")).unwrap();
    // question, source, what, a, b, delta, err, half95, counted.
    let row = budget
        .lines()
        .find(|l| l.split(',').nth(1) == Some("systematic"))
        .unwrap();
    let f: Vec<&str> = row.split(',').collect();
    let delta: f64 = f[5].parse().unwrap();
    assert!((delta + 0.05).abs() < 1e-9, "{row}");
    // Paired: the offsets' spread, s = 0.01826, s / 2 = 0.00913.
    let err: f64 = f[6].parse().unwrap();
    assert!((err - 0.018_257 / 2.0).abs() < 1e-5, "{row}");
    assert!(budget.starts_with("# `grancool study "), "{budget}");
    assert!(budget.contains("# a: sa (sa.yaml): N = 600"), "{budget}");
    let local = std::fs::read_to_string(folder.join("local_exponents.csv")).unwrap();
    let a_rows: Vec<&str> = local.lines().filter(|l| l.starts_with("a,l_v,")).collect();
    assert_eq!(a_rows.len(), 12);
    for r in a_rows {
        let f: Vec<f64> = r.split(',').skip(2).map(|x| x.parse().unwrap()).collect();
        // t, L at the midpoint (c t^0.3, c the prefactors' geometric mean),
        // the exponent.
        let c = (1.0f64 * 1.2 * 1.4 * 1.6).powf(0.25);
        assert!((f[1] - c * f[0].powf(0.3)).abs() < 1e-9 * f[1], "{r}");
        assert!((f[2] - 0.3).abs() < 1e-9, "{r}");
    }
    assert!(folder.join("local.png").exists() && folder.join("local.svg").exists());
    assert!(folder.join("local_vs_length.png").exists());
    // No member manifests beside made-up tables: a cost table of no rows.
    let cost = std::fs::read_to_string(folder.join("cost.csv")).unwrap();
    assert!(
        cost.lines().last().unwrap().starts_with("pipeline,members"),
        "{cost}"
    );
    questions_are_answered_each_with_its_budget(&study, &folder);
    // A label that names no pipeline, and a window backwards.
    for (bad, says) in [
        (
            "systematics:\n  - {what: x, a: a, b: c}\n",
            "`c` is not the label",
        ),
        ("", "0 < from < to"),
    ] {
        let windows = if bad.is_empty() {
            "windows:\n  - {name: back, from: 100.0, to: 1.0}\n"
        } else {
            "windows:\n  - {name: all, from: 1.0, to: 1000.0}\n"
        };
        std::fs::write(
            &study,
            format!(
                "name: known\npipelines:\n  - {{label: a, file: sa.yaml}}\n  - {{label: b, file: sb.yaml}}\nbaseline: a\n{windows}{bad}"
            ),
        )
        .unwrap();
        let out = grancool(&["study", study.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{err}");
        assert!(err.contains("s.yaml") && !err.contains("panicked"), "{err}");
    }
}

/// [`a_study_recovers_known_exponents_and_their_shift`]'s study file with
/// two questions, then one asked of an estimator it does not read.
fn questions_are_answered_each_with_its_budget(study: &Path, folder: &Path) {
    // Two questions: each its answer in the first lines, its budget; one
    // asked of an estimator the study does not read is refused by field.
    std::fs::write(
        study,
        "name: known\npipelines:\n  - {label: a, file: sa.yaml}\n  - {label: b, file: sb.yaml}\n\
         baseline: a\nwindows:\n  - {name: all, from: 1.0, to: 1000.0}\n  - {name: late, from: 100.0, to: 1000.0}\n\
         questions:\n  - {ask: \"early\", estimator: l_v, window: all}\n  - {ask: \"late\", estimator: l_vm, window: late}\n\
         \x20 - {ask: \"inf\", estimator: l_v, window: all, model: asymptote}\n\
         systematics:\n  - {what: \"the exponent made up\", a: a, b: b}\n",
    )
    .unwrap();
    let out = grancool(&["study", study.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let md = std::fs::read_to_string(folder.join("study.md")).unwrap();
    let head: Vec<&str> = md.lines().filter(|l| l.contains("α = ")).take(3).collect();
    // A pure power law's effective exponent is flat: its asymptote is it.
    assert!(
        head[2].starts_with("inf: **l_v") && head[2].contains("α = 0.300 ± 0.000"),
        "{md}"
    );
    assert!(
        head[0].starts_with("early: **l_v") && head[0].contains("α = 0.300 ± 0.000"),
        "{md}"
    );
    assert!(
        head[1].starts_with("late: **l_vm") && head[1].contains("t = 100-1000"),
        "{md}"
    );
    let budget = std::fs::read_to_string(folder.join("budget.csv")).unwrap();
    assert_eq!(
        budget
            .lines()
            .filter(|l| l.starts_with("late,systematic,"))
            .count(),
        1
    );
    // The correction to scaling of a pure power law: L0 = 0, the exponent
    // itself, the fit through every point.
    let off = std::fs::read_to_string(folder.join("offset_fits.csv")).unwrap();
    let rows: Vec<Vec<&str>> = off
        .lines()
        .filter(|l| l.starts_with("early,a,"))
        .map(|l| l.split(',').collect())
        .collect();
    assert!(rows.len() >= 4 * 12, "{off}");
    for r in &rows {
        let (resid, l0, alpha): (f64, f64, f64) = (
            r[6].parse().unwrap(),
            r[7].parse().unwrap(),
            r[8].parse().unwrap(),
        );
        assert!(
            resid.abs() < 1e-6 && l0.abs() < 1e-6 && (alpha - 0.3).abs() < 1e-6,
            "{r:?}"
        );
    }
    std::fs::write(
        study,
        "name: known\npipelines:\n  - {label: a, file: sa.yaml}\nbaseline: a\n\
         windows:\n  - {name: all, from: 1.0, to: 1000.0}\nquestions:\n  - {ask: x, estimator: l_rho_k, window: all}\n",
    )
    .unwrap();
    let out = grancool(&["study", study.to_str().unwrap()]);
    assert!(
        !out.status.success() && stderr(&out).contains("`questions`: `x` asks of l_rho_k"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn edmd_runs_a_cold_snapshot_keeps_its_momentum_and_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let input = init(dir.path(), "3000", "0.1");
    let i = input.to_str().unwrap();
    let out = dir.path().join("late.parquet");
    let o = grancool(&[
        "edmd",
        "--input",
        i,
        "--mu",
        "0.1",
        "--time",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = text(&o);
    assert!(
        t.contains("collisions") && t.contains("solved whole"),
        "{t}"
    );
    let (p0, _) = grancool_io::read_snapshot(&input).unwrap();
    let (p1, m1) = grancool_io::read_snapshot(&out).unwrap();
    assert_eq!(p1.len(), 3000);
    assert!((m1.t - 1.0).abs() < 1e-12, "{}", m1.t);
    let (a, b) = (p0.momentum(1.0), p1.momentum(1.0));
    for k in 0..3 {
        assert!((a[k] - b[k]).abs() < 1e-11, "{a:?} {b:?}");
    }
    assert!(
        p1.temperature(1.0) < p0.temperature(1.0),
        "the gas did not cool"
    );
    assert_fails(
        &["edmd", "--input", i, "--mu", "0.1", "--time", "0"],
        &["--time"],
    );
    assert_fails(&["edmd", "--input", i, "--mu=-1", "--time", "1"], &["--mu"]);
    let missing = dir.path().join("none.parquet");
    assert_fails(
        &[
            "edmd",
            "--input",
            missing.to_str().unwrap(),
            "--mu",
            "0.1",
            "--time",
            "1",
        ],
        &["none.parquet"],
    );
}
