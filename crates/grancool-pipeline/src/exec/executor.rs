//! Executors: who computes the members' chains init → md → coarse →
//! correlate. The plan, the cache and its locks are the same for all, so a
//! member computed by one is taken from the cache by any other.
//!
//! - [`Local`]: on this machine, K members at once, each on its own rayon
//!   pool with its share of the threads (results do not depend on the
//!   thread count, so they are bit-identical to K = 1).
//! - [`Slurm`]: one job array (each task a group of members, run with
//!   `grancool run --only ... --executor local`) and one ensemble job that
//!   depends on it (`afterok`) and runs the analysis, publish and report.

use std::sync::Mutex;

use anyhow::{Result, anyhow, bail};

use crate::cache::plan::{Member, Stage, stage_params};
use crate::cache::record::StageRecord;
use crate::cache::store::{Cache, Entry};
use crate::exec::stage::{Compute, Cx};
use crate::file::config::Pipeline;
use crate::term::progress;
use crate::term::ui::Ui;

/// What the executors share: the plan and how to compute a stage.
pub(crate) struct Job<'a> {
    pub p: &'a Pipeline,
    /// The pipeline file.
    pub path: &'a std::path::Path,
    pub cache: &'a Cache,
    /// Only this stage (`--stage`).
    pub only: Option<Stage>,
    /// This stage and all after it (`--force`).
    pub force_from: Option<Stage>,
    pub ui: Ui,
}

/// What an executor did with the members.
#[derive(Debug, PartialEq)]
pub(crate) enum Outcome {
    /// Computed here: (stages computed, stages taken from the cache).
    Done { computed: usize, cached: usize },
    /// Handed to a scheduler: the job ids; the ensemble's analysis runs there.
    Submitted(Vec<String>),
}

/// An executor of the members' chains. A new one is a file of this folder
/// with its `ExecutorKind` variant and a line of [`executor`].
pub(crate) trait Executor {
    /// Computes the members' chains, or hands them to a scheduler.
    fn run(&self, job: &Job<'_>, members: &[&Member]) -> Result<Outcome>;

    /// `status` lines of work it was handed earlier, as (who, state).
    fn status(&self, _p: &Pipeline, _members: &[Member]) -> Vec<(String, String)> {
        Vec::new()
    }
}

/// The executor of a kind for a pipeline run from `path` with `sets`:
/// Local with `jobs` members at once; Slurm with the ensemble's job after
/// the members' when `ensemble`.
pub(crate) fn executor(
    kind: crate::file::config::ExecutorKind,
    (p, path, sets): (&Pipeline, &std::path::Path, &[String]),
    jobs: usize,
    ensemble: bool,
) -> Result<Box<dyn Executor>> {
    use crate::file::config::ExecutorKind;
    Ok(match kind {
        ExecutorKind::Local => Box::new(Local { jobs }),
        ExecutorKind::Slurm => Box::new(crate::exec::slurm::Slurm::new(p, path, sets, ensemble)?),
    })
}

impl Job<'_> {
    fn forced(&self, s: Stage) -> bool {
        self.only == Some(s) || self.force_from.is_some_and(|f| s >= f)
    }

    fn wanted(&self, s: Stage) -> bool {
        self.only.is_none_or(|o| o == s)
    }

    /// The (member, stage) pairs a run would compute.
    pub(crate) fn todo<'m>(&self, members: &[&'m Member]) -> Vec<(&'m Member, Stage)> {
        let mut todo = Vec::new();
        for &m in members {
            for s in Stage::MEMBER {
                if self.wanted(s)
                    && (self.forced(s) || self.cache.check(s, m.key(s)) != Entry::Fresh)
                {
                    todo.push((m, s));
                }
            }
        }
        todo
    }

    /// One member's chain; returns (computed, cached).
    pub(crate) fn member_chain(
        &self,
        m: &Member,
        bar: &Mutex<progress::RunBars>,
    ) -> Result<(usize, usize)> {
        let (p, cache, ui) = (self.p, self.cache, self.ui);
        let (mut computed, mut cached) = (0usize, 0usize);
        // An input the full check found corrupt, to compute again.
        let mut redo: Option<Stage> = None;
        let mut i = 0;
        while let Some(&stage) = Stage::MEMBER.get(i) {
            i += 1;
            let key = m.key(stage);
            let again = redo == Some(stage);
            let forced = self.forced(stage) || again;
            let state = if again {
                Entry::Missing
            } else {
                cache.check(stage, key)
            };
            if !self.wanted(stage) {
                if self.only.is_some_and(|o| stage < o) && state != Entry::Fresh {
                    bail!(
                        "stage {stage} of {} is not cached: run it first (grancool run {} --stage {stage})",
                        m.label(),
                        self.path.display()
                    );
                }
                continue;
            }
            if state == Entry::Fresh && !forced {
                cached += 1;
                continue;
            }
            if let Entry::Corrupt(why) = &state {
                ui.say(format!(
                    "{stage} of {}: cached entry is corrupt ({why}); recomputing",
                    m.label()
                ));
            }
            // Its input is read now: hashed in full first, and computed
            // again if its files are not what its manifest says.
            if let Some(input) = stage.input()
                && let Entry::Corrupt(why) = cache.verify(input, m.key(input))
            {
                if !self.wanted(input) {
                    bail!(
                        "stage {input} of {} is corrupt ({why}): run it again (grancool run {} \
                         --stage {input})",
                        m.label(),
                        self.path.display()
                    );
                }
                ui.say(format!(
                    "{input} of {}: cached entry is corrupt ({why}); recomputing",
                    m.label()
                ));
                redo = Some(input);
                cached = cached.saturating_sub(1);
                i -= 2;
                continue;
            }
            crate::term::stop::check(&format!("{stage} of {}", m.label()))?;
            ui.detail(format!("{stage} of {} ...", m.label()));
            let token = lock_bar(bar).start(stage.name(), &m.label());
            let params = stage_params(p, m, stage);
            let record = StageRecord::of(p, m, stage);
            let cx = Cx {
                p,
                m,
                cache,
                params: &params,
                ui,
            };
            let did = cache.compute(stage, key, forced, &params, |dir| record.compute(&cx, dir))?;
            if did {
                computed += 1;
            } else {
                ui.say(format!(
                    "{stage} of {}: computed meanwhile by another run",
                    m.label()
                ));
                cached += 1;
            }
            lock_bar(bar).finish_stage(token);
        }
        Ok((computed, cached))
    }
}

/// The pipeline's progress bar, even if a worker panicked holding it.
fn lock_bar(bar: &Mutex<progress::RunBars>) -> std::sync::MutexGuard<'_, progress::RunBars> {
    bar.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Members on this machine, `jobs` at a time.
pub(crate) struct Local {
    pub jobs: usize,
}

impl Executor for Local {
    fn run(&self, job: &Job<'_>, members: &[&Member]) -> Result<Outcome> {
        let pending: Vec<&str> = job.todo(members).iter().map(|(_, s)| s.name()).collect();
        let bar = Mutex::new(progress::RunBars::new(&pending));
        let (mut computed, mut cached) = (0, 0);
        let jobs = self.jobs.clamp(1, members.len().max(1));
        if jobs == 1 {
            for &m in members {
                let (c, k) = job.member_chain(m, &bar)?;
                computed += c;
                cached += k;
            }
        } else {
            // K members at once, each on its own pool with its share of the
            // threads; entry locks keep any two from computing the same
            // entry, and each member's results do not depend on its thread
            // count.
            let per = (rayon::current_num_threads() / jobs).max(1);
            let next = std::sync::atomic::AtomicUsize::new(0);
            let results: Vec<Result<(usize, usize)>> = std::thread::scope(|scope| {
                let workers: Vec<_> = (0..jobs)
                    .map(|_| {
                        scope.spawn(|| -> Result<(usize, usize)> {
                            let pool = rayon::ThreadPoolBuilder::new()
                                .num_threads(per)
                                .build()
                                .map_err(|e| anyhow!("cannot start {per} threads: {e}"))?;
                            let (mut c, mut k) = (0, 0);
                            loop {
                                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                let Some(&m) = members.get(i) else {
                                    break;
                                };
                                let (dc, dk) = pool.install(|| job.member_chain(m, &bar))?;
                                c += dc;
                                k += dk;
                            }
                            Ok((c, k))
                        })
                    })
                    .collect();
                workers
                    .into_iter()
                    .map(|w| {
                        w.join()
                            .unwrap_or_else(|_| Err(anyhow!("a worker panicked")))
                    })
                    .collect()
            });
            for r in results {
                let (c, k) = r?;
                computed += c;
                cached += k;
            }
        }
        bar.into_inner()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .finish();
        Ok(Outcome::Done { computed, cached })
    }
}
