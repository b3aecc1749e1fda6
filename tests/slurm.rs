//! The Slurm executor against real Slurm daemons (`scripts/slurm-up.sh`).
//!
//! Every test here is `#[ignore]`d, so the README's `cargo test --workspace`
//! needs no Slurm and reports them as ignored. `scripts/test-slurm.sh` (run
//! by `.ci/run`) starts the daemons, sets `SLURM_CONF` and runs them with
//! `--ignored`; without `SLURM_CONF` each fails with that message.

#[path = "common/mod.rs"]
mod common;
use common::{assert_same, run, text};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Slurm must be up: an ignored test run without it is a failure.
fn slurm_up() {
    assert!(
        std::env::var_os("SLURM_CONF").is_some(),
        "SLURM_CONF is not set: start Slurm with scripts/test-slurm.sh"
    );
}

/// A tiny two-member pipeline writing under `dir/data`.
fn pipeline(dir: &Path, name: &str, t_end: f64) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(
        &p,
        format!(
            "name: {name}\ndata: {}\ninit:\n  n: 1200\nensemble:\n  mu: [0.2]\n  seeds: [1, 2]\n\
             protocol:\n  t_relax: 0.5\n  t_end: {t_end}\n  thermo_every: 100\n  checkpoint_secs: 0.2\n\
             analysis:\n  t_min: 0.3\n  haff_t_max: 1.0\n  n_boot: 100\n\
             executor:\n  kind: slurm\n  cpus_per_task: 1\n  time: \"00:10:00\"\n",
            dir.join("data").display()
        ),
    )
    .unwrap();
    p
}

fn results(dir: &Path, name: &str) -> Vec<grancool_io::Table> {
    common::results_of(
        dir,
        name,
        &[
            "thermo",
            "lengths",
            "correlation",
            "structure",
            "scaling",
            "lengths_mean",
        ],
    )
}

/// `status` until `done` says it is done (or the time is up).
fn wait_for(p: &Path, what: &str, done: impl Fn(&str) -> bool, secs: u64) -> String {
    let t0 = Instant::now();
    loop {
        let s = run(&["status", p.to_str().unwrap()]);
        if done(&s) {
            return s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "waited {secs} s for {what}; status:\n{s}"
        );
        std::thread::sleep(Duration::from_millis(300));
    }
}

/// Waits until `count` md entries in `md` have a checkpoint (mid-run).
fn wait_for_checkpoints(md: &Path, count: usize) {
    let t0 = Instant::now();
    loop {
        let ckpts = std::fs::read_dir(md).map_or(0, |d| {
            d.filter_map(Result::ok)
                .filter(|e| e.path().join("checkpoint.parquet").exists())
                .count()
        });
        if ckpts >= count {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_mins(4),
            "{ckpts} of {count} md checkpoints"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits until the md entry of `member` ("mu=0.2 seed=1") has a checkpoint
/// in its partial folder: the member a test is about to requeue, not any.
fn wait_for_checkpoint_of(p: &Path, member: &str) {
    let t0 = Instant::now();
    let status = run(&["status", p.to_str().unwrap(), "--json"]);
    let dir = status
        .lines()
        .find(|l| l.contains(&format!("\"who\": \"{member}\"")) && l.contains("\"stage\": \"md\""))
        .and_then(|l| l.split("\"dir\": \"").nth(1))
        .and_then(|r| r.split('"').next())
        .unwrap_or_else(|| panic!("no md entry of {member} in\n{status}"))
        .to_string();
    let ckpt = PathBuf::from(format!("{dir}.partial")).join("checkpoint.parquet");
    while !ckpt.exists() {
        assert!(
            t0.elapsed() < Duration::from_mins(4),
            "no checkpoint of {member} at {}",
            ckpt.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The array job id of the last submission.
fn array_job(dir: &Path, name: &str) -> String {
    let jobs = std::fs::read_to_string(dir.join("data/slurm").join(name).join("jobs.txt")).unwrap();
    jobs.lines()
        .rev()
        .find_map(|l| l.strip_prefix("array "))
        .and_then(|l| l.split(' ').next())
        .unwrap()
        .to_string()
}

#[test]
#[ignore = "needs Slurm daemons: scripts/test-slurm.sh"]
fn tiny_pipeline_through_slurm_equals_a_local_run() {
    slurm_up();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let (pa, pb) = (pipeline(&a, "sl", 3.0), pipeline(&b, "sl", 3.0));
    run(&["run", pa.to_str().unwrap(), "--executor", "local", "-q"]);
    let sub = run(&["run", pb.to_str().unwrap()]);
    assert!(sub.contains("submitted job array"), "{sub}");
    assert!(sub.contains("submitted ensemble job"), "{sub}");
    // A second submission while the jobs are queued or running adds none.
    let again = run(&["run", pb.to_str().unwrap()]);
    assert!(again.contains("nothing submitted"), "{again}");
    let jobs = std::fs::read_to_string(b.join("data/slurm/sl/jobs.txt")).unwrap();
    assert_eq!(
        jobs.lines().count(),
        3,
        "two tasks and one ensemble job: {jobs}"
    );
    let s = wait_for(
        &pb,
        "the ensemble job",
        |s| s.contains("ensemble") && s.contains("slurm done (job"),
        300,
    );
    assert!(s.contains("publish    fresh"), "{s}");
    assert_eq!(s.matches("slurm done (task").count(), 2, "{s}");
    assert_same(&results(&a, "sl"), &results(&b, "sl"));
    // Everything fresh: nothing to submit.
    let none = run(&["run", pb.to_str().unwrap()]);
    assert!(none.contains("nothing to submit"), "{none}");
}

#[test]
#[ignore = "needs Slurm daemons: scripts/test-slurm.sh"]
fn tasks_stopped_mid_md_resume_to_identical_results() {
    slurm_up();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let (pa, pb) = (pipeline(&a, "kill", 60.0), pipeline(&b, "kill", 60.0));
    run(&["run", pa.to_str().unwrap(), "--executor", "local", "-q"]);
    run(&["run", pb.to_str().unwrap()]);
    let job = array_job(&b, "kill");
    // Wait until both members' md have checkpointed, then stop task 0 with
    // scancel (SIGTERM to every process of the task) and task 1 the way a
    // time limit does (`--signal=B:USR1`: SIGUSR1 to the batch shell only,
    // which passes it on).
    let md = b.join("data/cache/md");
    wait_for_checkpoints(&md, 2);
    for args in [
        vec![format!("{job}_0")],
        vec!["--signal=USR1".into(), "--batch".into(), format!("{job}_1")],
    ] {
        let o = Command::new("scancel").args(&args).output().unwrap();
        assert!(o.status.success(), "scancel {args:?}: {}", text(&o));
    }
    let s = wait_for(
        &pb,
        "the stopped tasks and the dropped ensemble job",
        |s| {
            s.matches("slurm stopped by a signal (task").count() == 2 && s.contains("slurm not run")
        },
        240,
    );
    assert!(s.contains("did not finish"), "{s}");
    assert!(!b.join("data/results/kill/published.txt").exists());
    // Both partial md folders are there to resume from.
    let partials = std::fs::read_dir(&md)
        .unwrap()
        .filter_map(std::result::Result::ok)
        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        .count();
    assert_eq!(partials, 2, "{s}");
    // Run again: what is missing is resubmitted and resumes.
    let sub = run(&["run", pb.to_str().unwrap()]);
    assert!(sub.contains("submitted job array"), "{sub}");
    let job2 = array_job(&b, "kill");
    assert_ne!(job, job2);
    wait_for(
        &pb,
        "the second ensemble job",
        |s| s.contains("ensemble") && s.contains("slurm done (job"),
        300,
    );
    for t in 0..2 {
        let log = std::fs::read_to_string(b.join(format!("data/slurm/kill/logs/{job2}_{t}.out")))
            .unwrap();
        assert!(log.contains("resuming"), "task {t} did not resume:\n{log}");
    }
    assert_same(&results(&a, "kill"), &results(&b, "kill"));
}

#[test]
#[ignore = "needs Slurm daemons: scripts/test-slurm.sh"]
fn a_requeued_task_resumes_to_identical_results() {
    slurm_up();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let (pa, pb) = (pipeline(&a, "rq", 60.0), pipeline(&b, "rq", 60.0));
    run(&["run", pa.to_str().unwrap(), "--executor", "local", "-q"]);
    run(&["run", pb.to_str().unwrap()]);
    let job = array_job(&b, "rq");
    // Task 0 computes the first member: its own checkpoint, not the other
    // task's, is what the requeue must find (once it raced: task 1 had
    // written one, task 0 not yet).
    wait_for_checkpoint_of(&pb, "mu=0.2 seed=1");
    // What a node failure or a preemption does: Slurm kills the task and
    // queues it again (it starts after Slurm's requeue delay, about 2 min).
    let o = Command::new("scontrol")
        .args(["requeue", &format!("{job}_0")])
        .output()
        .unwrap();
    assert!(o.status.success(), "scontrol requeue: {}", text(&o));
    // Still in the queue (COMPLETING, then PENDING), not ended.
    let s = run(&["status", pb.to_str().unwrap()]);
    let line = s
        .lines()
        .find(|l| l.contains(&format!("(task {job}_0")))
        .unwrap_or("");
    let word = line
        .split("slurm ")
        .nth(1)
        .and_then(|r| r.split(' ').next());
    assert!(
        word.is_some_and(|w| !w.is_empty() && w.chars().all(|c| c.is_ascii_uppercase())),
        "a requeued task is queued again:\n{s}"
    );
    wait_for(
        &pb,
        "the ensemble job after the requeue",
        |s| s.contains("ensemble") && s.contains("slurm done (job"),
        420,
    );
    let log = std::fs::read_to_string(b.join(format!("data/slurm/rq/logs/{job}_0.out"))).unwrap();
    assert!(
        log.contains("resuming"),
        "the requeued task did not resume:\n{log}"
    );
    // One submission: the requeue needed no second one.
    let jobs = std::fs::read_to_string(b.join("data/slurm/rq/jobs.txt")).unwrap();
    assert_eq!(jobs.lines().count(), 3, "{jobs}");
    assert_same(&results(&a, "rq"), &results(&b, "rq"));
}

#[test]
#[ignore = "needs Slurm daemons: scripts/test-slurm.sh"]
fn a_failing_member_leaves_the_ensemble_not_run_with_its_error() {
    slurm_up();
    let dir = tempfile::tempdir().unwrap();
    let pb = pipeline(dir.path(), "fail", 3.0);
    // seed 2's md cannot take its lock: a folder with a file inside is
    // where the lock file belongs (a file in the way of a folder the run
    // would repair itself).
    let js = run(&["status", pb.to_str().unwrap(), "--json"]);
    let line = js
        .lines()
        .find(|l| l.contains("seed=2") && l.contains("\"stage\": \"md\""))
        .unwrap();
    let entry = line
        .split("\"dir\": \"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .unwrap();
    let blocker = PathBuf::from(format!("{entry}.lock"));
    std::fs::create_dir_all(&blocker).unwrap();
    std::fs::write(blocker.join("keep"), "in the way").unwrap();
    run(&["run", pb.to_str().unwrap()]);
    let s = wait_for(
        &pb,
        "the ensemble job to be dropped",
        |s| s.contains("slurm not run (job"),
        240,
    );
    assert!(s.contains("member mu=0.2 seed=2 did not finish"), "{s}");
    let failed = s.lines().find(|l| l.contains("slurm failed")).unwrap_or("");
    assert!(
        failed.contains("seed=2") && failed.contains("where a lock file belongs"),
        "the member's error is not in status:\n{s}"
    );
    assert!(
        s.contains("slurm done (task"),
        "seed 1 should have finished:\n{s}"
    );
    assert!(!dir.path().join("data/results/fail/published.txt").exists());
}
