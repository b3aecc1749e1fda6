//! One run of a pipeline: the plan, the members' chains through an
//! executor, then (once every member is cached) the analysis of each box
//! size, publishing and the report.

use std::fs;
use std::path::Path;

use anyhow::{Result, bail};

use crate::cache::plan::{Member, Stage, members, scale_key, select};
use crate::cache::store::{Cache, Entry, Lock, stage_seconds};
use crate::exec::executor::{Job, Outcome, executor};
use crate::file::config::ExecutorKind;
use crate::file::config::{Pipeline, load_with, results_dir_at, results_root, sizes};
use crate::results::publish::{publish, publish_all};
use crate::stages::scale::{RunFiles, scale};
use crate::term::ui::Ui;

/// What `run` should do.
#[derive(Default)]
pub struct RunOpts {
    /// Recompute only this stage, from cached inputs.
    pub stage: Option<Stage>,
    /// Recompute this stage and everything after it.
    pub force: Option<Stage>,
    /// Say what would be computed, with estimated times, and compute nothing.
    pub dry_run: bool,
    /// `section.key=value` changes to the file for this run (recorded in
    /// the results' `published.txt`).
    pub sets: Vec<String>,
    /// Compute only the member(s) matching `mu=..,seed=..[,n=..]`; the
    /// ensemble's analysis waits for a run of all members.
    pub only: Option<String>,
    /// Where the members are computed (default: the file's `executor`).
    pub executor: Option<ExecutorKind>,
    /// Members computed at once by the local executor (default: the file's
    /// `executor.jobs`).
    pub jobs: Option<usize>,
    /// Other pipeline files whose cached md runs' cost records also serve
    /// a dry run's estimates (a larger box estimated from a smaller one's
    /// runs, scaled by N).
    pub costs_from: Vec<std::path::PathBuf>,
}

/// What a run did.
#[derive(Debug, Default, PartialEq)]
pub struct Summary {
    pub computed: usize,
    pub cached: usize,
    /// The members were handed to a scheduler instead: the job ids
    /// submitted (none when jobs were still queued).
    pub submitted: Option<Vec<String>>,
}

/// Runs the pipeline.
pub fn run(path: &Path, opts: &RunOpts, ui: Ui) -> Result<Summary> {
    run_with(path, opts, ui, None)
}

/// [`run`], with the members handed to `given` instead of the executor the
/// file and the flags name (a test's executor).
pub(crate) fn run_with(
    path: &Path,
    opts: &RunOpts,
    ui: Ui,
    given: Option<&dyn crate::exec::executor::Executor>,
) -> Result<Summary> {
    let p = load_with(path, &opts.sets)?;
    let cache = Cache::new(&p.data).made_by(&p.name);
    if let Ok(target) = fs::read_link(&p.data)
        && !p.data.exists()
    {
        anyhow::bail!(
            "{}: the data folder is a symbolic link to {}, which does not exist (data: is \
             relative to the pipeline file's folder)",
            p.data.display(),
            target.display()
        );
    }
    // gc removes nothing while this is held (a dry run reads only).
    let _in_use = if opts.dry_run {
        None
    } else {
        Some(cache.in_use()?)
    };
    let all_members = members(&p)?;
    let members: Vec<&Member> = match &opts.only {
        Some(spec) => select(&all_members, spec)?,
        None => all_members.iter().collect(),
    };
    let job = Job {
        p: &p,
        path,
        cache: &cache,
        only: opts.stage,
        force_from: opts.force,
        ui,
    };
    let todo = job.todo(&members);
    if opts.dry_run {
        let fresh = members.len() * 4 - todo.len();
        let lent = opts
            .costs_from
            .iter()
            .map(|f| Ok((f.as_path(), crate::file::config::load(f)?.data)))
            .collect::<Result<Vec<_>>>()?;
        let sources = crate::exec::estimate::Sources::gather(&cache, &lent)?;
        dry_run(&p, &cache, &sources, &todo, fresh, ui);
        return Ok(Summary {
            cached: fresh,
            ..Summary::default()
        });
    }
    let kind = opts.executor.unwrap_or(p.executor.kind);
    let jobs = opts.jobs.unwrap_or(p.executor.jobs);
    let outcome = match given {
        Some(e) => e.run(&job, &members)?,
        None => executor(kind, (&p, path, &opts.sets), jobs, opts.only.is_none())?
            .run(&job, &members)?,
    };
    let (mut computed, mut cached) = match outcome {
        Outcome::Done { computed, cached } => (computed, cached),
        Outcome::Submitted(ids) => {
            return Ok(Summary {
                submitted: Some(ids),
                ..Summary::default()
            });
        }
    };
    if opts.only.is_some() {
        ui.say(
            "--only: the members asked for are computed; the ensemble's analysis runs when the \
             pipeline runs without --only",
        );
        return Ok(Summary {
            computed,
            cached,
            submitted: None,
        });
    }
    if opts.stage.is_none_or(|s| s == Stage::Scale) {
        let (c, k) = analyse_and_publish(&p, path, &cache, &members, opts, ui)?;
        computed += c;
        cached += k;
    }
    Ok(Summary {
        computed,
        cached,
        submitted: None,
    })
}

/// The scale stage of every box size, then publish and report, holding
/// the pipeline's publishing lock: the results are built under a temporary
/// name and swapped in whole, so a kill leaves the old complete results or
/// the new ones, never a mix. Returns (computed, cached).
fn analyse_and_publish(
    p: &Pipeline,
    path: &Path,
    cache: &Cache,
    members: &[&Member],
    opts: &RunOpts,
    ui: Ui,
) -> Result<(usize, usize)> {
    let (mut computed, mut cached) = (0, 0);
    let _publishing = Lock::wait(&p.data.join("cache").join(format!("{}.lock", p.name)))?;
    let root = results_root(p);
    let building = crate::results::publish::recover_results(&root)?;
    let mut published = String::new();
    for n in sizes(p) {
        let members: Vec<&Member> = members.iter().copied().filter(|m| m.n == n).collect();
        let key = scale_key(p, &members);
        let forced = opts.stage == Some(Stage::Scale) || opts.force.is_some();
        if cache.check(Stage::Scale, &key) == Entry::Fresh && !forced {
            cached += 1;
        } else {
            let runs: Vec<RunFiles> = members
                .iter()
                .map(|m| RunFiles {
                    correlate: cache.dir(Stage::Correlate, m.key(Stage::Correlate)),
                    thermo: Some(
                        cache
                            .dir(Stage::Md, m.key(Stage::Md))
                            .join("thermo.parquet"),
                    ),
                    mu: Some(m.mu),
                })
                .collect();
            for (m, r) in members.iter().zip(&runs) {
                // Read for computing: hashed in full.
                if cache.verify(Stage::Correlate, m.key(Stage::Correlate)) != Entry::Fresh {
                    bail!(
                        "stage correlate of {} is not cached ({}): run the pipeline without \
                         --stage first",
                        m.label(),
                        r.correlate.display()
                    );
                }
            }
            let params = crate::cache::plan::scale_params(p);
            crate::term::stop::check("the ensemble analysis")?;
            let did = cache.compute(Stage::Scale, &key, forced, &params, |dir| {
                let rows = scale(&runs, &p.analysis)?;
                crate::formats::scaling::rows_table(&rows).write(&dir.join("scaling.parquet"))?;
                Ok(())
            })?;
            if did {
                computed += 1;
            } else {
                cached += 1;
            }
        }
        let prov = crate::results::publish::provenance(p, path, &opts.sets, n);
        let out = results_dir_at(&building, p, n);
        crate::term::stop::check("publishing")?;
        let inputs = publish(p, cache, &members, &key, &out, &prov, ui)?;
        crate::term::stop::check("the report")?;
        crate::results::page::report(p, path, n, &building, &inputs, ui)?;
        published.push_str(&format!("scale n={n} {key}\n"));
    }
    if sizes(p).len() > 1 {
        crate::results::page::sizes_report(p, &building, ui)?;
    }
    crate::term::stop::check("swapping in the results")?;
    publish_all(&building, &root, &published, &opts.sets, ui)?;
    Ok((computed, cached))
}

/// Prints what a run would compute, with times estimated from the cost
/// records of the md entries already in the cache (module `estimate`: their
/// wall time between the member's start and end times, scaled by N; those
/// with the member's engine and step first) or, with none, from the
/// particle-steps per second of the cached md runs, or from 1e8 (the order
/// measured on a 2-core machine); a placement from the cached init entry of
/// the largest N, scaled by N.
fn dry_run(
    p: &Pipeline,
    cache: &Cache,
    sources: &crate::exec::estimate::Sources,
    todo: &[(&Member, Stage)],
    fresh: usize,
    ui: Ui,
) {
    let (rate, basis) = steps_rate(p, cache);
    let mut total = 0.0;
    let mut used_records = 0;
    for (m, stage) in todo {
        let proto = &p.protocol;
        // The adaptive step takes fewer steps: 0.38 of the base steps was
        // measured for a cooling to t = 300 (README, "Time step").
        // A run that continues a finished one, or starts from another μ's
        // relaxed state, computes only the rest.
        let start = if *stage == Stage::Md {
            let params = crate::cache::plan::stage_params(p, m, Stage::Md);
            if let Some((t_old, _)) = cache.shorter_md_run(&params) {
                proto.n_relax() + (t_old / proto.dt).round() as u64
            } else if cache.relaxed_sibling(&params).is_some() {
                proto.n_relax()
            } else {
                0
            }
        } else {
            0
        };
        let steps = proto.n_total().saturating_sub(start) as f64
            * if proto.dt_max.is_some() { 0.38 } else { 1.0 };
        let from_records = (*stage == Stage::Md)
            .then(|| {
                let params = crate::cache::plan::stage_params(p, m, Stage::Md);
                let span = (proto.time_of(start), proto.t_end);
                crate::exec::estimate::md_seconds(&sources.md, &params, m.n as f64, span)
            })
            .flatten();
        let secs = match *stage {
            Stage::Md => from_records.map_or(m.n as f64 * steps / rate, |e| e.0),
            // A placement's cost measured here (6.5e-5 s a particle at
            // N = 400000, 2026-12-24) without a record.
            Stage::Init => crate::exec::estimate::init_seconds(&sources.init, m.n as f64)
                .unwrap_or(6.5e-5 * m.n as f64),
            _ => 1.0,
        };
        if let Some((_, k)) = from_records {
            used_records = used_records.max(k);
        }
        total += secs;
        ui.say(format!(
            "would compute {stage} of {} (about {:.0} s)",
            m.label(),
            secs.max(1.0)
        ));
    }
    let basis = if used_records > 0 {
        format!(
            "md from the wall time of {used_records} cached md runs of the same kind (their \
             cost records, scaled by N{})",
            if sources.md.len() > sources.own_md {
                ", this pipeline's and --costs-from's"
            } else {
                ""
            }
        )
    } else {
        format!("md at {basis}")
    };
    let init_basis = if sources.init.is_empty() {
        ""
    } else {
        ", init from the largest cached placement scaled by N"
    };
    ui.say(format!(
        "dry run: {} stages to compute, {fresh} cached; about {:.0} s in all, {basis}{init_basis}; \
         then the analysis, publishing and report",
        todo.len(),
        total
    ));
}

/// The particle-steps per second of the cached md runs (their manifests'
/// seconds and thermo tables), or an assumed 1e8; with what it is.
fn steps_rate(p: &Pipeline, cache: &Cache) -> (f64, String) {
    let mut rates = Vec::new();
    if let Ok(entries) = fs::read_dir(cache.stage_root(Stage::Md)) {
        for e in entries.filter_map(std::result::Result::ok) {
            let dir = e.path();
            let (Some(secs), Ok(t)) = (
                stage_seconds(&dir),
                grancool_io::Table::read(&dir.join("thermo.parquet")),
            ) else {
                continue;
            };
            let (Ok(n), Ok(steps)) = (t.meta_parse::<f64>("n"), t.u64("n_steps")) else {
                continue;
            };
            if let Some(&s) = steps.last()
                && secs > 0.0
            {
                rates.push(n * s as f64 / secs);
            }
        }
    }
    if rates.is_empty() {
        let late =
            if p.protocol.t_end > 45.0 && p.protocol.engine != grancool_md::EngineMode::Stepped {
                " (the stepped engine's order; the event engine's late stage, after t of about 45, \
             ran at 4.5-9e8 at N = 400000: docs/benchmarks.md)"
            } else {
                ""
            };
        (1e8, format!("an assumed 1e8 particle-steps/s{late}"))
    } else {
        let r = rates.iter().sum::<f64>() / rates.len() as f64;
        (
            r,
            format!(
                "{r:.3e} particle-steps/s, the mean of {} cached md runs",
                rates.len()
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exec::executor::Executor;
    use std::sync::Mutex;

    /// A test executor: notes the members it is handed and submits them to
    /// nowhere.
    struct Recorder(Mutex<Vec<String>>);

    impl Executor for Recorder {
        fn run(&self, _job: &Job<'_>, members: &[&Member]) -> Result<Outcome> {
            let mut seen = self.0.lock().unwrap();
            seen.extend(members.iter().map(|m| m.label()));
            Ok(Outcome::Submitted(vec![format!(
                "{} members",
                members.len()
            )]))
        }
    }

    /// The runner hands the selected members to any executor through the
    /// trait, and a submission ends the run without the analysis.
    #[test]
    fn any_executor_gets_the_members_through_the_trait() {
        let dir = tempfile::tempdir().unwrap();
        let yaml = dir.path().join("t.yaml");
        std::fs::write(
            &yaml,
            "name: t\ndata: data\ninit:\n  n: 200\nensemble:\n  mu: [0.1, 0.2]\n  seeds: [1, 2]\n",
        )
        .unwrap();
        let rec = Recorder(Mutex::new(Vec::new()));
        let opts = RunOpts {
            only: Some("mu=0.2".into()),
            ..RunOpts::default()
        };
        let ui = Ui {
            quiet: true,
            ..Ui::default()
        };
        let s = run_with(&yaml, &opts, ui, Some(&rec)).unwrap();
        assert_eq!(s.submitted, Some(vec!["2 members".to_string()]));
        assert_eq!(*rec.0.lock().unwrap(), ["mu=0.2 seed=1", "mu=0.2 seed=2"]);
        // Nothing was computed or published here.
        assert!(!dir.path().join("data/results/t").exists());
    }
}
