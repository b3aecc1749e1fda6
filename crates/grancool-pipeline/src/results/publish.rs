//! Publishing: the members' tables of each box size stacked into
//! `<data>/results/<name>/` (or `n<N>/` for several sizes), their means by
//! polars, the scaling table, `frames.parquet`, and `published.txt` last.
//! The folder is built aside and swapped in whole.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use grancool_io::{Column, Table};

use crate::cache::plan::{Member, Stage};
use crate::cache::store::{Cache, sha_hex, sorted_files};
use crate::file::config::{Pipeline, results_dir, sizes};
use crate::file::params::{Leaf, fields};
use crate::term::ui::Ui;

/// The cache files a published result was made from, handed to the report
/// (so it never rebuilds cache keys): the first member's md, coarse and
/// correlate folders, and every member's md folder.
#[derive(Debug, Clone)]
pub(crate) struct Inputs {
    /// Each member's folders, in the plan's order.
    pub members: Vec<MemberFiles>,
    /// The scale entry's folder.
    pub scale: PathBuf,
}

#[derive(Debug, Clone)]
pub(crate) struct MemberFiles {
    pub label: String,
    pub n: usize,
    pub mu: f64,
    pub seed: u64,
    pub init: PathBuf,
    pub md: PathBuf,
    pub coarse: PathBuf,
    pub correlate: PathBuf,
}

impl Inputs {
    pub(crate) fn of(cache: &Cache, members: &[&Member], scale_key: &str) -> Self {
        Inputs {
            members: members
                .iter()
                .map(|m| MemberFiles {
                    label: m.label(),
                    n: m.n,
                    mu: m.mu,
                    seed: m.seed,
                    init: cache.dir(Stage::Init, m.key(Stage::Init)),
                    md: cache.dir(Stage::Md, m.key(Stage::Md)),
                    coarse: cache.dir(Stage::Coarse, m.key(Stage::Coarse)),
                    correlate: cache.dir(Stage::Correlate, m.key(Stage::Correlate)),
                })
                .collect(),
            scale: cache.dir(Stage::Scale, scale_key),
        }
    }
}

/// Written last into a results folder: the scale entries it was made from
/// (what `status` compares with the pipeline's current keys).
pub(crate) const PUBLISHED: &str = "published.txt";

fn sibling(root: &Path, tag: &str) -> PathBuf {
    let name = root
        .file_name()
        .map_or("results".into(), |n| n.to_string_lossy().into_owned());
    root.with_file_name(format!(".{name}.{tag}"))
}

/// A path inside a results folder being built (`.<name>.building/`) as it
/// will be once the folder is swapped into place.
pub(crate) fn shown_result(path: &Path) -> String {
    path.components()
        .map(|c| {
            let s = c.as_os_str().to_string_lossy();
            match s
                .strip_prefix('.')
                .and_then(|r| r.strip_suffix(".building"))
            {
                Some(name) => name.to_string(),
                None => s.into_owned(),
            }
        })
        .collect::<PathBuf>()
        .display()
        .to_string()
}

/// Undoes what a killed publish left (call holding the publishing lock):
/// restores the old results if the swap was cut between its two renames,
/// removes half-built folders. Returns a fresh, empty folder to build in.
pub(crate) fn recover_results(root: &Path) -> Result<PathBuf> {
    let old = sibling(root, "old");
    if !root.exists() && old.exists() {
        fs::rename(&old, root)
            .with_context(|| format!("{}: cannot restore the previous results", root.display()))?;
    }
    let _ = fs::remove_dir_all(&old);
    let building = sibling(root, "building");
    if building.exists() {
        fs::remove_dir_all(&building)
            .with_context(|| format!("{}: cannot remove", building.display()))?;
    }
    fs::create_dir_all(&building)
        .with_context(|| format!("{}: cannot create", building.display()))?;
    Ok(building)
}

/// Moves the finished `building` folder into `root`, the old results aside
/// first and removed after.
pub(crate) fn swap_results(building: &Path, root: &Path) -> Result<()> {
    let old = sibling(root, "old");
    if root.exists() {
        fs::rename(root, &old)
            .with_context(|| format!("{}: cannot move the old results aside", root.display()))?;
    }
    fs::rename(building, root)
        .with_context(|| format!("{}: cannot put the results in place", root.display()))?;
    let _ = fs::remove_dir_all(&old);
    Ok(())
}
/// Concatenates the members' tables into `out` (`results_dir`).
/// Stacks the members' tables of `name` into one: every part must have the
/// first's columns, in order and of the same types (a mismatch is an error,
/// never a dropped column); the metadata every part shares is kept, and the
/// run's provenance added.
fn concat_tables(name: &str, parts: Vec<Table>, prov: &BTreeMap<String, String>) -> Result<Table> {
    if parts.is_empty() {
        bail!("{name}: no member to publish");
    }
    let mut t = Table::concat(parts, Path::new(name))?;
    for (k, v) in prov {
        t.meta.insert(k.clone(), v.clone());
    }
    Ok(t)
}

/// `frames.parquet` (`frames/1`): one row per snapshot of every member:
/// `mu seed n index t step file from_results` (the cached snapshot file,
/// relative to the data folder and to the results folder), in order.
fn write_frames(
    p: &Pipeline,
    inputs: &Inputs,
    out: &Path,
    prov: &BTreeMap<String, String>,
) -> Result<()> {
    let (mut mu, mut seed, mut n, mut index, mut t, mut step, mut file) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut from_results = vec![];
    // The results folder is results/<name>/ (or results/<name>/n<N>/
    // with a size axis): that many levels below the data folder.
    let up = "../".repeat(if p.ensemble.n.is_empty() { 2 } else { 3 });
    let proto = &p.protocol;
    let sched = proto.snapshot_steps();
    for m in &inputs.members {
        for f in sorted_files(&m.md, "snap_")? {
            let k: usize = f
                .file_stem()
                .and_then(|s| {
                    s.to_string_lossy()
                        .strip_prefix("snap_")
                        .and_then(|d| d.parse().ok())
                })
                .with_context(|| format!("{}: not a snap_NNN file", f.display()))?;
            let Some(&s) = sched.get(k) else {
                bail!(
                    "{}: index {k} is beyond the schedule of {} snapshots",
                    f.display(),
                    sched.len()
                );
            };
            mu.push(m.mu);
            seed.push(m.seed);
            n.push(m.n as u64);
            index.push(k as u64);
            t.push(proto.time_of(s));
            step.push(s);
            // Relative to the data folder: the same for every executor and
            // working folder.
            let rel = f.strip_prefix(&p.data).unwrap_or(&f);
            let rel = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join("/");
            from_results.push(format!("{up}{rel}"));
            file.push(rel);
        }
    }
    let mut tab = Table::new()
        .with("mu", Column::F64(mu))
        .with("seed", Column::U64(seed))
        .with("n", Column::U64(n))
        .with("index", Column::U64(index))
        .with("t", Column::F64(t))
        .with("step", Column::U64(step))
        .with("file", Column::Str(file))
        .with("from_results", Column::Str(from_results));
    tab.set_meta("grancool.schema", "frames/1");
    for (k, v) in prov {
        tab.set_meta(k, v);
    }
    tab.write(&out.join("frames.parquet"))?;
    Ok(())
}

/// What every published table records of the run that made it.
pub(crate) fn provenance(
    p: &Pipeline,
    path: &Path,
    sets: &[String],
    n: usize,
) -> BTreeMap<String, String> {
    let text = fs::read_to_string(path).unwrap_or_default();
    // The file, then each --set as a line of its own.
    let text = sets.iter().fold(text, |t, s| format!("{t}--set {s}\n"));
    let list = |v: Vec<String>| format!("[{}]", v.join(", "));
    // Every parameter of what was computed, spelled as the cache keys and
    // `--set` spell it (`protocol.dt_relax`, `init.placement`, ...): the
    // one spelling (dt, dt_max, mu and seeds had a `provenance.*` second
    // until 2026-12-24).
    let sections: [(&str, Vec<(String, Leaf)>); 6] = [
        ("model", fields(&p.model)),
        ("init", fields(&p.init)),
        ("ensemble", fields(&p.ensemble)),
        ("protocol", fields(&p.protocol)),
        ("grid", fields(&p.grid)),
        ("analysis", fields(&p.analysis)),
    ];
    let params = sections.into_iter().flat_map(|(name, f)| {
        f.into_iter()
            .map(move |(k, v)| (format!("{name}.{k}"), v.key_text()))
    });
    let mut prov = BTreeMap::from([
        (
            "provenance.grancool_version".into(),
            grancool_core::VERSION.to_string(),
        ),
        ("provenance.pipeline".into(), path.display().to_string()),
        (
            "provenance.pipeline_sha256".into(),
            sha_hex(text.as_bytes()),
        ),
        ("provenance.sets".into(), list(sets.to_vec())),
        ("provenance.n".into(), n.to_string()),
        (
            "provenance.l".into(),
            (n as f64 / p.init.density).cbrt().to_string(),
        ),
    ]);
    prov.extend(params);
    prov
}

/// Concatenates the members' tables into `out` (`results_dir`), each with
/// the provenance `prov`.
/// Publishes the results of one box size into `out`; returns the files
/// they were made from.
pub(crate) fn publish(
    p: &Pipeline,
    cache: &Cache,
    members: &[&Member],
    scale_key: &str,
    out: &Path,
    prov: &BTreeMap<String, String>,
    ui: Ui,
) -> Result<Inputs> {
    let inputs = Inputs::of(cache, members, scale_key);
    write_frames(p, &inputs, out, prov)?;
    let out = out.to_path_buf();
    let concat = |name: &str, parts: Vec<Table>| concat_tables(name, parts, prov);
    for name in ["lengths", "correlation", "structure"] {
        let parts = inputs
            .members
            .iter()
            .map(|m| Table::read(&m.correlate.join(format!("{name}.parquet"))))
            .collect::<Result<Vec<_>, _>>()?;
        concat(name, parts)?.write(&out.join(format!("{name}.parquet")))?;
    }
    let mut parts = Vec::new();
    for m in &inputs.members {
        let mut t = Table::read(&m.md.join("thermo.parquet"))?;
        let n = t.n_rows();
        t.columns
            .insert(0, ("seed".into(), Column::U64(vec![m.seed; n])));
        t.columns
            .insert(0, ("mu".into(), Column::F64(vec![m.mu; n])));
        parts.push(t);
    }
    concat("thermo", parts)?.write(&out.join("thermo.parquet"))?;
    // Means and errors across runs (grancool-ensemble, by polars).
    let read = |n: &str| Table::read(&out.join(format!("{n}.parquet")));
    let write =
        |t: Result<Table, grancool_ensemble::EnsembleError>, n: &str, schema: &str| -> Result<()> {
            let mut t = t.map_err(|e| anyhow::Error::new(e).context(format!("{n}.parquet")))?;
            t.set_meta("grancool.schema", schema);
            for (k, v) in prov {
                t.set_meta(k, v);
            }
            t.write(&out.join(format!("{n}.parquet")))?;
            Ok(())
        };
    write(
        grancool_ensemble::mean_lengths(&read("lengths")?),
        "lengths_mean",
        "lengths_mean/1",
    )?;
    write(
        grancool_ensemble::mean_curves(&read("correlation")?, "r", "c"),
        "correlation_mean",
        "corr_mean/1",
    )?;
    write(
        grancool_ensemble::mean_curves(&read("structure")?, "k", "s"),
        "structure_mean",
        "struct_mean/1",
    )?;
    let mut scaling = Table::read(&inputs.scale.join("scaling.parquet"))?;
    scaling.source = None;
    for (k, v) in prov {
        scaling.set_meta(k, v);
    }
    scaling.write(&out.join("scaling.parquet"))?;
    let rows = crate::formats::scaling::read_rows(&scaling)?;
    if ui.verbose {
        crate::term::ui::out(&grancool_scaling::analysis::summary(&rows));
    } else if !ui.quiet {
        crate::term::ui::out(&grancool_scaling::analysis::headline(&rows));
    }
    Ok(inputs)
}

/// Finishes a publish: `published.txt` (the scale entries and `--set`s),
/// and the swap into `root`.
pub(crate) fn publish_all(
    building: &Path,
    root: &Path,
    published: &str,
    sets: &[String],
    ui: Ui,
) -> Result<()> {
    let mut published = published.to_string();
    for s in sets {
        published.push_str(&format!("set {s}\n"));
    }
    // Every file of the folder with its hash: `grancool status` checks that
    // the results are there and whole.
    for (rel, path) in files_under(building)? {
        let bytes =
            std::fs::read(&path).with_context(|| format!("{}: cannot read", path.display()))?;
        published.push_str(&format!(
            "file {rel} {}\n",
            crate::cache::plan::sha_hex(&bytes)
        ));
    }
    grancool_io::atomic_write(&building.join(PUBLISHED), |mut w| {
        std::io::Write::write_all(&mut w, published.as_bytes())
    })?;
    swap_results(building, root)?;
    ui.say(format!("results in {}", root.display()));
    Ok(())
}

/// Every file under `dir` but `published.txt`, as (path relative to `dir`
/// with `/`, full path), sorted.
pub(crate) fn files_under(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).with_context(|| format!("{}: cannot list", d.display()))? {
            let path = e?.path();
            if path.is_dir() {
                todo.push(path);
            } else if path != dir.join(PUBLISHED) {
                let rel = path
                    .strip_prefix(dir)
                    .unwrap_or(&path)
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect::<Vec<_>>()
                    .join("/");
                out.push((rel, path));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The result tables of a pipeline by name, for `query`. `n` picks a box
/// size of a pipeline with several (`ensemble.n`).
pub fn result_tables(p: &Pipeline, n: Option<usize>) -> Result<Vec<(String, Table)>> {
    let all = sizes(p);
    let n = match n {
        Some(n) if all.contains(&n) => n,
        Some(n) => bail!(
            "--n {n}: the pipeline's sizes are {}",
            all.iter()
                .map(std::string::ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
        None if all.len() == 1 => all[0],
        None => bail!(
            "the pipeline has several box sizes ({}): pick one with --n",
            all.iter()
                .map(std::string::ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let dir = results_dir(p, n);
    let mut out = Vec::new();
    for n in [
        "thermo",
        "frames",
        "lengths",
        "correlation",
        "structure",
        "scaling",
        "lengths_mean",
        "correlation_mean",
        "structure_mean",
    ] {
        let path = dir.join(format!("{n}.parquet"));
        if !path.exists() {
            bail!(
                "{}: missing; run the pipeline first (grancool run PIPELINE.yaml)",
                path.display()
            );
        }
        out.push((n.to_string(), Table::read(&path)?));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn building_paths_are_shown_as_they_will_be() {
        let built = sibling(Path::new("/d/results/quick"), "building");
        assert_eq!(
            shown_result(&built.join("report/report.md")),
            "/d/results/quick/report/report.md"
        );
        // Other dot-folders are left alone.
        assert_eq!(shown_result(Path::new("/d/.cache/x")), "/d/.cache/x");
    }
}
