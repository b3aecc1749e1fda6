//! How each member's stage computes its cache entry from its typed record
//! ([`StageRecord`]): one implementation of [`Compute`] per stage record,
//! so the executors hold no match over stages. The record is what the
//! entry's key and manifest are made of; what the stage reads besides it
//! (its input entry, the model of the placement, the terminal) comes in
//! the context [`Cx`].

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

use crate::cache::plan::{Member, Params, Stage};
use crate::cache::record::{CoarseRecord, CorrelateRecord, InitRecord, MdRecord, StageRecord};
use crate::cache::store::{Cache, sorted_files};
use crate::file::config::Pipeline;
use crate::stages;
use crate::term::ui::Ui;

/// What a member's stage computes with, besides its record.
pub(crate) struct Cx<'a> {
    pub p: &'a Pipeline,
    pub m: &'a Member,
    pub cache: &'a Cache,
    /// The member's key lines through this stage (its manifest's).
    pub params: &'a Params,
    pub ui: Ui,
}

impl Cx<'_> {
    /// The entry folder of one of the member's earlier stages.
    fn entry(&self, s: Stage) -> PathBuf {
        self.cache.dir(s, self.m.key(s))
    }
}

/// A stage's computation: writes its files into `dir`, the entry's
/// build folder (the cache renames it into place when it returns).
pub(crate) trait Compute {
    fn compute(&self, cx: &Cx<'_>, dir: &Path) -> Result<()>;
}

impl Compute for InitRecord {
    fn compute(&self, cx: &Cx<'_>, dir: &Path) -> Result<()> {
        // The placement is elastic: friction belongs to the cooling.
        let model = grancool_core::Model {
            mu: 0.0,
            ..self.model
        };
        stages::init::make(
            &self.init,
            model,
            self.dt,
            &dir.join("init.parquet"),
            cx.ui.for_stages(),
        )
    }
}

impl Compute for MdRecord {
    fn compute(&self, cx: &Cx<'_>, dir: &Path) -> Result<()> {
        // Killed after md finished and before the commit.
        if stages::md::MdStage::finished_in(dir, &self.protocol) {
            return Ok(());
        }
        let input = cx.entry(Stage::Init).join("init.parquet");
        let (p0, base) = grancool_io::read_snapshot(&input)?;
        let model = grancool_core::Model {
            mu: self.mu,
            ..cx.p.model
        };
        let run = stages::md::MdStage {
            input: input.clone(),
            out: dir.to_path_buf(),
            proto: self.protocol.clone(),
            params: self.protocol.md_params(model)?,
            input_sha: stages::md::input_fingerprint(&p0),
            base,
        };
        if std::fs::read_dir(dir)?.next().is_none() {
            seed_new_md(cx, dir, &run)?;
        }
        let every = self.protocol.checkpoint_secs;
        run.execute(p0, true, every, None, cx.ui.for_stages())
    }
}

impl Compute for CoarseRecord {
    fn compute(&self, cx: &Cx<'_>, dir: &Path) -> Result<()> {
        for snap in sorted_files(&cx.entry(Stage::Md), "snap_")? {
            crate::term::stop::check(&format!("coarse of {}", snap.display()))?;
            let name = snap
                .file_name()
                .map(|n| n.to_string_lossy().replace("snap_", "grid_"))
                .unwrap_or_default();
            stages::coarse::coarse_file(&snap, &dir.join(name), self.grid.m, self.grid.cell_side)?;
        }
        Ok(())
    }
}

impl Compute for CorrelateRecord {
    fn compute(&self, cx: &Cx<'_>, dir: &Path) -> Result<()> {
        let mut t = stages::correlate::Tables::default();
        for g in sorted_files(&cx.entry(Stage::Coarse), "grid_")? {
            crate::term::stop::check(&format!("correlate of {}", g.display()))?;
            t.add(&crate::formats::grid::read_grid(&g)?);
        }
        t.write(dir)
    }
}

impl Compute for StageRecord {
    fn compute(&self, cx: &Cx<'_>, dir: &Path) -> Result<()> {
        match self {
            StageRecord::Init(r) => r.compute(cx, dir),
            StageRecord::Md(r) => r.compute(cx, dir),
            StageRecord::Coarse(r) => r.compute(cx, dir),
            StageRecord::Correlate(r) => r.compute(cx, dir),
            // The ensemble's: run over every member by exec::run.
            StageRecord::Scale(_) => bail!("scale is the ensemble's stage, not a member's"),
        }
    }
}

/// Fills a new md run's empty folder from a finished run where one fits:
/// one that it continues to a later t_end, or one of its placement at
/// another μ whose relaxed state it starts from.
fn seed_new_md(cx: &Cx<'_>, dir: &Path, run: &stages::md::MdStage) -> Result<()> {
    if let Some((t_old, src)) = cx.cache.shorter_md_run(cx.params) {
        cx.ui.say(format!(
            "md of {}: continues the finished run to t = {t_old} in {}",
            cx.m.label(),
            crate::term::ui::shown(&src)
        ));
        Cache::seed_from(&src, dir)?;
    } else if let Some(src) = cx.cache.relaxed_sibling(cx.params) {
        cx.ui.say(format!(
            "md of {}: starts from the relaxed state in {}",
            cx.m.label(),
            crate::term::ui::shown(&src)
        ));
        run.seed_relaxed(&src)?;
    }
    Ok(())
}
