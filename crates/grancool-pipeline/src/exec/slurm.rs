//! The Slurm executor: the members that need work become one job array
//! (each task runs a group of members, one after another, with `grancool
//! run --only ... --executor local`), and the analysis, publish and report
//! one job that depends on the whole array (`afterok`). Submission prints
//! the job ids and returns.
//!
//! What it keeps, under `<data>/slurm/<pipeline>/`:
//! - `jobs.txt`: one line per array task (`array JOB TASK SELECTOR...`) and
//!   per ensemble job (`ensemble JOB ARRAY_JOB`), in submission order;
//! - `array-JOB.sh`, `ensemble-JOB.sh`: the batch scripts;
//! - `logs/JOB_TASK.out`, `logs/JOB.out`: their output;
//! - `exit/JOB_TASK.txt`, `exit/JOB.txt`: written by each task as it ends:
//!   `rc N` and the task's last `error:` line.
//!
//! A second submission while any recorded job is pending or running submits
//! nothing. A task stopped by `scancel`, by the time limit (SIGUSR1 at
//! `executor.signal_secs` before it) or by a requeue leaves its md
//! checkpoint in the cache; the next submission resumes it.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::cache::plan::Member;
use crate::cache::store::Lock;
use crate::exec::executor::{Executor, Job, Outcome};
use crate::file::config::{ExecutorCfg, Pipeline};

/// The Slurm executor of one pipeline.
pub(crate) struct Slurm {
    /// `<data>/slurm/<name>/`.
    pub state: PathBuf,
    cfg: ExecutorCfg,
    /// The `grancool` binary the tasks run (this one).
    exe: PathBuf,
    /// The pipeline file, absolute.
    pipeline: PathBuf,
    sets: Vec<String>,
    /// Whether the ensemble's job follows the members' (not under `--only`).
    ensemble: bool,
}

impl Executor for Slurm {
    fn run(&self, job: &Job<'_>, members: &[&Member]) -> Result<Outcome> {
        if job.only.is_some() || job.force_from.is_some() {
            bail!("--stage and --force run locally: give them with --executor local");
        }
        self.submit(job, members, self.ensemble)
    }

    fn status(&self, p: &Pipeline, members: &[Member]) -> Vec<(String, String)> {
        status_lines(p, members)
    }
}

/// A submitted array task or ensemble job, from `jobs.txt`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Record {
    Task {
        job: String,
        task: usize,
        selectors: Vec<String>,
    },
    Ensemble {
        job: String,
        after: Option<String>,
    },
}

/// The Slurm state of a task or job as `status` shows it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum TaskState {
    /// In the queue: its state (PENDING, RUNNING, ...).
    Queued(String),
    Done,
    /// Stopped by a signal (scancel, the time limit): resumable.
    Stopped,
    Failed(String),
    /// Left the queue without writing its exit file (cancelled, killed).
    Gone,
}

impl TaskState {
    pub(crate) fn active(&self) -> bool {
        matches!(self, TaskState::Queued(_))
    }
}

/// Single quotes for a shell word.
fn sh(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Runs a Slurm client command with a time limit (a client waits long on
/// a controller that is down); returns its stdout.
fn client(cmd: &str, args: &[String]) -> Result<String> {
    let out = Command::new("timeout")
        .arg("30")
        .arg(cmd)
        .args(args)
        .output()
        .with_context(|| format!("cannot run {cmd} (is Slurm installed here?)"))?;
    if !out.status.success() {
        bail!(
            "{cmd} {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

impl Slurm {
    pub(crate) fn new(p: &Pipeline, path: &Path, sets: &[String], ensemble: bool) -> Result<Self> {
        let pipeline = std::path::absolute(path)
            .with_context(|| format!("{}: cannot make the path absolute", path.display()))?;
        let data = std::path::absolute(&p.data)
            .with_context(|| format!("{}: cannot make the path absolute", p.data.display()))?;
        let exe = std::env::current_exe().context("cannot find the grancool binary")?;
        Ok(Slurm {
            state: data.join("slurm").join(&p.name),
            cfg: p.executor.clone(),
            exe,
            pipeline,
            sets: sets.to_vec(),
            ensemble,
        })
    }

    /// The state folder of a pipeline, for `status`.
    pub(crate) fn state_dir(p: &Pipeline) -> PathBuf {
        p.data.join("slurm").join(&p.name)
    }

    fn sbatch_common(&self, name: &str, log: &str) -> Vec<String> {
        let c = &self.cfg;
        let mut a = vec![
            "--parsable".to_string(),
            format!("--job-name={name}"),
            format!("--output={}", self.state.join("logs").join(log).display()),
            format!("--chdir={}", self.state.display()),
            // A requeued task's log keeps its earlier attempts.
            "--open-mode=append".to_string(),
        ];
        if let Some(part) = &c.partition {
            a.push(format!("--partition={part}"));
        }
        if let Some(t) = &c.time {
            a.push(format!("--time={t}"));
        }
        if let Some(m) = &c.mem {
            a.push(format!("--mem={m}"));
        }
        a.extend(c.sbatch_args.iter().cloned());
        a
    }

    /// The shell lines that run `grancool run` with `extra` arguments in the
    /// background, pass SIGUSR1 and SIGTERM on to it, and record its end.
    fn script(&self, header: &str, cases: &str, tag: &str, log: &str) -> String {
        let mut sets = String::new();
        for s in &self.sets {
            sets.push_str(&format!(" --set {}", sh(s)));
        }
        format!(
            r#"#!/bin/bash
# {header}
# Written by `grancool run --executor slurm`; see `grancool status`.
set -u
export RAYON_NUM_THREADS="${{SLURM_CPUS_PER_TASK:-1}}"
GRANCOOL={exe}
PIPELINE={pipeline}
STATE={state}
{cases}
TAG="{tag}"
LOG="$STATE/logs/{log}"
# A requeued task starts again: its last attempt's end is not this one's.
rm -f "$STATE/exit/$TAG.txt"
child=""
stop=0
# Slurm's --signal=B:USR1@N reaches this shell only: pass it on (md
# checkpoints and stops); scancel's SIGTERM reaches every process.
trap 'stop=1; [ -n "$child" ] && kill -USR1 "$child" 2>/dev/null' USR1
trap 'stop=1; [ -n "$child" ] && kill -TERM "$child" 2>/dev/null' TERM
rc=0
for sel in "${{RUNS[@]}}"; do
  # shellcheck disable=SC2086
  "$GRANCOOL" run "$PIPELINE" --executor local $sel{sets} &
  child=$!
  while :; do wait "$child"; r=$?; kill -0 "$child" 2>/dev/null || break; done
  child=""
  if [ "$r" -ne 0 ]; then rc=$r; break; fi
  if [ "$stop" = 1 ]; then rc=2; break; fi
done
mkdir -p "$STATE/exit"
{{ echo "rc $rc"; [ "$stop" = 1 ] && echo "stopped by a signal"
  grep '^error: ' "$LOG" 2>/dev/null | tail -n 1; }} > "$STATE/exit/$TAG.tmp"
mv "$STATE/exit/$TAG.tmp" "$STATE/exit/$TAG.txt"
exit "$rc"
"#,
            exe = sh(&self.exe.display().to_string()),
            pipeline = sh(&self.pipeline.display().to_string()),
            state = sh(&self.state.display().to_string()),
        )
    }

    /// Submits the members that need work, then (with `ensemble`) the job
    /// that analyses and publishes once they all succeed.
    pub(crate) fn submit(
        &self,
        job: &Job<'_>,
        members: &[&Member],
        ensemble: bool,
    ) -> Result<Outcome> {
        for d in ["logs", "exit"] {
            let dir = self.state.join(d);
            fs::create_dir_all(&dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
        }
        let _lock = Lock::wait(&self.state.join("submit.lock"))?;
        let records = read_records(&self.state)?;
        // Never submit blind: a controller that cannot say what is queued
        // might still hold this pipeline's jobs.
        let queued = if records.is_empty() {
            BTreeMap::new()
        } else {
            queue(&job.p.name).context("cannot ask Slurm which jobs are queued")?
        };
        let active: Vec<String> = records
            .iter()
            .filter(|r| record_state(&self.state, r, &queued).active())
            .map(|r| match r {
                Record::Task { job, task, .. } => format!("{job}_{task}"),
                Record::Ensemble { job, .. } => job.clone(),
            })
            .collect();
        if !active.is_empty() {
            job.ui.say(format!(
                "jobs {} are still pending or running: nothing submitted (grancool status {} \
                 shows them)",
                active.join(", "),
                job.path.display()
            ));
            return Ok(Outcome::Submitted(Vec::new()));
        }
        let todo = job.todo(members);
        let mut need: Vec<&Member> = Vec::new();
        for (m, _) in &todo {
            if !need.iter().any(|n| std::ptr::eq(*n, *m)) {
                need.push(m);
            }
        }
        let per = self.cfg.members_per_task.max(1);
        let groups: Vec<Vec<String>> = need
            .chunks(per)
            .map(|g| g.iter().map(|m| m.selector()).collect())
            .collect();
        let mut ids = Vec::new();
        let mut new_records = Vec::new();
        let name = format!("grancool-{}", job.p.name);
        let mut array_id = None;
        if !groups.is_empty() {
            let mut cases = String::from("case \"${SLURM_ARRAY_TASK_ID}\" in\n");
            for (t, g) in groups.iter().enumerate() {
                let words: Vec<String> = g.iter().map(|s| sh(&format!("--only {s}"))).collect();
                cases.push_str(&format!("  {t}) RUNS=({}) ;;\n", words.join(" ")));
            }
            cases.push_str("  *) echo \"no task $SLURM_ARRAY_TASK_ID\" >&2; exit 2 ;;\nesac");
            let text = self.script(
                &format!("grancool members of pipeline {}", job.p.name),
                &cases,
                "${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}",
                "${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}.out",
            );
            let script = self.state.join("array.sh.tmp");
            fs::write(&script, text)
                .with_context(|| format!("{}: cannot write", script.display()))?;
            let mut args = self.sbatch_common(&name, "%A_%a.out");
            args.push(format!("--array=0-{}", groups.len() - 1));
            args.push(format!("--cpus-per-task={}", self.cfg.cpus_per_task.max(1)));
            if self.cfg.signal_secs > 0 {
                args.push(format!("--signal=B:USR1@{}", self.cfg.signal_secs));
            }
            args.push(script.display().to_string());
            let id = parse_id(&client("sbatch", &args)?)?;
            let kept = self.state.join(format!("array-{id}.sh"));
            fs::rename(&script, &kept)
                .with_context(|| format!("{}: cannot write", kept.display()))?;
            for (t, g) in groups.iter().enumerate() {
                new_records.push(Record::Task {
                    job: id.clone(),
                    task: t,
                    selectors: g.clone(),
                });
            }
            job.ui.say(format!(
                "submitted job array {id}: {} members in {} tasks (logs in {})",
                need.len(),
                groups.len(),
                self.state.join("logs").display()
            ));
            ids.push(id.clone());
            array_id = Some(id);
        }
        if ensemble && (array_id.is_some() || !Self::published_fresh(job, members)) {
            let text = self.script(
                &format!("grancool ensemble analysis of pipeline {}", job.p.name),
                "RUNS=('')",
                "${SLURM_JOB_ID}",
                "${SLURM_JOB_ID}.out",
            );
            let script = self.state.join("ensemble.sh.tmp");
            fs::write(&script, text)
                .with_context(|| format!("{}: cannot write", script.display()))?;
            let mut args = self.sbatch_common(&format!("{name}-ensemble"), "%j.out");
            args.push(format!("--cpus-per-task={}", self.cfg.cpus_per_task.max(1)));
            if let Some(a) = &array_id {
                args.push(format!("--dependency=afterok:{a}"));
                args.push("--kill-on-invalid-dep=yes".into());
            }
            args.push(script.display().to_string());
            let id = parse_id(&client("sbatch", &args)?)?;
            let kept = self.state.join(format!("ensemble-{id}.sh"));
            fs::rename(&script, &kept)
                .with_context(|| format!("{}: cannot write", kept.display()))?;
            new_records.push(Record::Ensemble {
                job: id.clone(),
                after: array_id.clone(),
            });
            job.ui.say(format!(
                "submitted ensemble job {id}{}",
                array_id.as_ref().map_or(String::new(), |a| format!(
                    " (after every task of {a} succeeds)"
                ))
            ));
            ids.push(id);
        }
        if ids.is_empty() {
            job.ui
                .say("nothing to submit: every member and the results are fresh");
        }
        let mut all = records;
        all.extend(new_records);
        write_records(&self.state, &all)?;
        Ok(Outcome::Submitted(ids))
    }

    /// Whether the published results are those of the current entries (no
    /// ensemble job is needed).
    fn published_fresh(job: &Job<'_>, members: &[&Member]) -> bool {
        let mut expected = String::new();
        for n in crate::file::config::sizes(job.p) {
            let group: Vec<&Member> = members.iter().copied().filter(|m| m.n == n).collect();
            expected.push_str(&format!(
                "scale n={n} {}\n",
                crate::cache::plan::scale_key(job.p, &group)
            ));
        }
        fs::read_to_string(
            crate::file::config::results_root(job.p).join(crate::results::publish::PUBLISHED),
        )
        .is_ok_and(|t| t.starts_with(&expected))
    }
}

fn parse_id(out: &str) -> Result<String> {
    let id = out
        .trim()
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch answered {out:?}, not a job id");
    }
    Ok(id)
}

/// The recorded submissions of a pipeline's state folder.
pub(crate) fn read_records(state: &Path) -> Result<Vec<Record>> {
    let path = state.join("jobs.txt");
    let Ok(text) = fs::read_to_string(&path) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let w: Vec<&str> = line.split_whitespace().collect();
        let bad = || anyhow::anyhow!("{}: line {}: cannot read {line:?}", path.display(), i + 1);
        match w.as_slice() {
            ["array", job, task, sel @ ..] => out.push(Record::Task {
                job: job.to_string(),
                task: task.parse().map_err(|_| bad())?,
                selectors: sel.iter().map(std::string::ToString::to_string).collect(),
            }),
            ["ensemble", job, after] => out.push(Record::Ensemble {
                job: job.to_string(),
                after: (*after != "-").then(|| after.to_string()),
            }),
            [] => {}
            _ => return Err(bad()),
        }
    }
    Ok(out)
}

fn write_records(state: &Path, records: &[Record]) -> Result<()> {
    let mut text = String::new();
    for r in records {
        match r {
            Record::Task {
                job,
                task,
                selectors,
            } => text.push_str(&format!("array {job} {task} {}\n", selectors.join(" "))),
            Record::Ensemble { job, after } => text.push_str(&format!(
                "ensemble {job} {}\n",
                after.as_deref().unwrap_or("-")
            )),
        }
    }
    grancool_io::atomic_write(&state.join("jobs.txt"), |mut w| {
        std::io::Write::write_all(&mut w, text.as_bytes())
    })?;
    Ok(())
}

/// The state of a task or job: the queue (`queued`, from [`queue`]), else
/// its exit file.
pub(crate) fn record_state(
    state: &Path,
    r: &Record,
    queued: &BTreeMap<String, String>,
) -> TaskState {
    let tag = match r {
        Record::Task { job, task, .. } => format!("{job}_{task}"),
        Record::Ensemble { job, .. } => job.clone(),
    };
    // The queue first: a requeued task's exit file is its last attempt's.
    if let Some(s) = queued.get(&tag) {
        return TaskState::Queued(s.clone());
    }
    if let Ok(text) = fs::read_to_string(state.join("exit").join(format!("{tag}.txt"))) {
        let mut lines = text.lines();
        let rc = lines
            .next()
            .and_then(|l| l.strip_prefix("rc "))
            .unwrap_or("?");
        return if rc == "0" {
            TaskState::Done
        } else if text.lines().any(|l| l == "stopped by a signal") {
            TaskState::Stopped
        } else {
            let err = lines.next().unwrap_or("").trim();
            TaskState::Failed(format!(
                "exit {rc}: {}",
                if err.is_empty() { "no error line" } else { err }
            ))
        };
    }
    TaskState::Gone
}

/// The queue's state (PENDING, RUNNING, ...) of every job and array task of
/// pipeline `name` still in it, by id (`JOB` or `JOB_TASK`), from one
/// `squeue` call. An error when the controller cannot be asked.
pub(crate) fn queue(name: &str) -> Result<BTreeMap<String, String>> {
    let names = format!("grancool-{name},grancool-{name}-ensemble");
    let out = client(
        "squeue",
        &[
            "-h".into(),
            "-r".into(),
            "-o".into(),
            "%i|%T".into(),
            "-n".into(),
            names,
        ],
    )?;
    Ok(out
        .lines()
        .filter_map(|l| l.trim().split_once('|'))
        .map(|(i, s)| (i.to_string(), s.to_string()))
        .collect())
}

/// `status` lines for submitted work: each member's latest task and the
/// latest ensemble job, as (who, state).
pub(crate) fn status_lines(p: &Pipeline, members: &[Member]) -> Vec<(String, String)> {
    let state = Slurm::state_dir(p);
    let Ok(records) = read_records(&state) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    if records.is_empty() {
        return out;
    }
    let queued = queue(&p.name).unwrap_or_else(|e| {
        out.push(("slurm".into(), format!("queue unknown ({e})")));
        BTreeMap::new()
    });
    let mut unfinished = None;
    for m in members {
        let sel = m.selector();
        let Some(r) = records
            .iter()
            .rev()
            .find(|r| matches!(r, Record::Task { selectors, .. } if selectors.contains(&sel)))
        else {
            continue;
        };
        let Record::Task { job, task, .. } = r else {
            continue;
        };
        let s = record_state(&state, r, &queued);
        if matches!(s, TaskState::Stopped | TaskState::Gone) {
            unfinished.get_or_insert(m.label());
        }
        let text = match &s {
            TaskState::Queued(q) => format!("slurm {q} (task {job}_{task})"),
            TaskState::Done => format!("slurm done (task {job}_{task})"),
            TaskState::Stopped => {
                format!("slurm stopped by a signal (task {job}_{task}; run again to resume)")
            }
            TaskState::Failed(e) => {
                unfinished.get_or_insert(m.label());
                format!("slurm failed (task {job}_{task}): {e}")
            }
            TaskState::Gone => format!(
                "slurm ended unfinished (task {job}_{task}: cancelled or killed; run again to \
                 resubmit)"
            ),
        };
        out.push((m.label(), text));
    }
    if let Some(r) = records
        .iter()
        .rev()
        .find(|r| matches!(r, Record::Ensemble { .. }))
    {
        let Record::Ensemble { job, .. } = r else {
            unreachable!()
        };
        let text = match record_state(&state, r, &queued) {
            TaskState::Queued(q) => format!("slurm {q} (job {job})"),
            TaskState::Done => format!("slurm done (job {job})"),
            TaskState::Stopped => format!("slurm stopped by a signal (job {job}; run again)"),
            TaskState::Failed(e) => format!("slurm failed (job {job}): {e}"),
            TaskState::Gone => match &unfinished {
                Some(m) => format!("slurm not run (job {job}): member {m} did not finish"),
                None => format!("slurm not run (job {job}: cancelled)"),
            },
        };
        out.push(("ensemble".into(), text));
    }
    out
}
