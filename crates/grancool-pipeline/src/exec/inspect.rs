//! Looking at a pipeline without computing: `status` (each entry's state,
//! what changed, and Slurm's state of submitted work), `dag` and `gc`.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::cache::plan::{KeyChange, Member, Stage, changed, members, scale_key, stage_params};
use crate::cache::store::{Cache, Corruption, Entry, Lock, Verify};
use crate::file::config::{Pipeline, load, results_root, sizes};
use crate::results::publish::PUBLISHED;

/// The stage graph of a pipeline: each member's chain init → md → coarse →
/// correlate, each size's scale over its members, publish and report; as
/// text (one edge a line, with the entries' states) or as Graphviz DOT.
pub fn dag(path: &Path, dot: bool) -> Result<String> {
    let p = load(path)?;
    let cache = Cache::new(&p.data);
    let members = members(&p)?;
    let mut edges: Vec<(String, String)> = Vec::new();
    let mut state: Vec<(String, String)> = Vec::new();
    for m in &members {
        for w in Stage::MEMBER.windows(2) {
            edges.push((
                format!("{} {}", w[0], m.label()),
                format!("{} {}", w[1], m.label()),
            ));
        }
        for s in Stage::MEMBER {
            let st = match cache.check(s, m.key(s)) {
                Entry::Fresh => "fresh",
                Entry::Missing => "missing",
                Entry::Corrupt(_) => "stale",
            };
            state.push((format!("{s} {}", m.label()), st.into()));
        }
    }
    for n in sizes(&p) {
        let scale = if sizes(&p).len() > 1 {
            format!("scale n={n}")
        } else {
            "scale".to_string()
        };
        for m in members.iter().filter(|m| m.n == n) {
            edges.push((format!("correlate {}", m.label()), scale.clone()));
            edges.push((format!("md {}", m.label()), scale.clone()));
        }
        edges.push((scale, "publish".into()));
    }
    edges.push(("publish".into(), "report".into()));
    let mut out = String::new();
    if dot {
        out.push_str(&format!("digraph \"{}\" {{\n  rankdir=LR;\n", p.name));
        for (node, st) in &state {
            let colour = match st.as_str() {
                "fresh" => "palegreen",
                "stale" => "orange",
                _ => "white",
            };
            out.push_str(&format!(
                "  \"{node}\" [style=filled, fillcolor={colour}];\n"
            ));
        }
        for (a, b) in &edges {
            out.push_str(&format!("  \"{a}\" -> \"{b}\";\n"));
        }
        out.push_str("}\n");
    } else {
        for (a, b) in &edges {
            let st = |x: &str| {
                state
                    .iter()
                    .find(|s| s.0 == x)
                    .map_or(String::new(), |s| format!(" [{}]", s.1))
            };
            out.push_str(&format!("{a}{} -> {b}{}\n", st(a), st(b)));
        }
    }
    Ok(out)
}

/// A `--set` experiment of a pipeline: its results folder and its sets.
pub(crate) struct Variant {
    pub dir: PathBuf,
    pub sets: Vec<String>,
}

/// The `--set` experiments run from a pipeline: each `<data>/results/
/// <name>@.../published.txt` with its `set` lines, sorted by folder.
pub(crate) fn variants_of(p: &Pipeline) -> Vec<Variant> {
    let root = p.data.join("results");
    let prefix = format!("{}@", p.name);
    let Ok(entries) = fs::read_dir(&root) else {
        return Vec::new();
    };
    let mut found: Vec<Variant> = entries
        .filter_map(std::result::Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .filter_map(|e| {
            let text = fs::read_to_string(e.path().join(PUBLISHED)).ok()?;
            let sets = text
                .lines()
                .filter_map(|l| l.strip_prefix("set "))
                .map(str::to_string)
                .collect::<Vec<_>>();
            (!sets.is_empty()).then(|| Variant {
                dir: e.path(),
                sets,
            })
        })
        .collect();
    found.sort_by(|a, b| a.dir.cmp(&b.dir));
    found
}

/// `grancool variants`: the pipeline and each of its `--set` experiments,
/// a line each, with the keys that differ and the L_v exponents of their
/// scaling tables (the late window's, the verdict's, and the configured
/// window's), like `dvc exp show`.
pub fn variants(path: &Path) -> Result<Vec<String>> {
    let p = load(path)?;
    let mut lines = vec![format!(
        "{:<40} {:<36} {:>22} {:>22}",
        "results", "differs by", "alpha of L_v, late", "alpha, configured"
    )];
    let mut row = |dir: &Path, differs: String| {
        let (late, conf) = exponents_in(dir);
        lines.push(format!(
            "{:<40} {:<36} {late:>22} {conf:>22}",
            crate::term::ui::shown(dir),
            differs
        ));
    };
    row(&results_root(&p), "(the pipeline file)".into());
    for v in variants_of(&p) {
        // Each variant's sets still apply to the file as it is now.
        if let Err(e) = crate::file::config::load_with(path, &v.sets) {
            row(
                &v.dir,
                format!("{} (no longer applies: {e})", v.sets.join(" ")),
            );
        } else {
            row(&v.dir, v.sets.join(" "));
        }
    }
    Ok(lines)
}

/// The first μ's L_v exponents in a results folder's scaling table: over
/// the late window and over the configured one ("-" where there is none).
fn exponents_in(dir: &Path) -> (String, String) {
    use grancool_scaling::quantity::Quantity;
    let rows = grancool_io::Table::read(&dir.join("scaling.parquet"))
        .ok()
        .and_then(|t| crate::formats::scaling::read_rows(&t).ok())
        .unwrap_or_default();
    let mu = rows.iter().map(|r| r.mu).fold(f64::INFINITY, f64::min);
    let of = |q: Quantity| {
        rows.iter()
            .find(|r| r.quantity == q && r.mu == mu)
            .map_or("-".to_string(), |r| {
                if r.value.is_finite() {
                    format!("{:.3} ± {:.3} (μ = {mu})", r.value, r.error)
                } else {
                    r.method.clone()
                }
            })
    };
    (of(Quantity::AlphaLate("l_v")), of(Quantity::Alpha))
}

/// Cache entries none of `pipelines` uses (all sharing one data folder):
/// listed, with their sizes, and removed with `yes` (each under its entry
/// lock, so no running stage loses its work). Returns the lines to print.
pub fn gc(pipelines: &[PathBuf], yes: bool, all: bool) -> Result<Vec<String>> {
    let mut used: BTreeMap<Stage, std::collections::BTreeSet<String>> = BTreeMap::new();
    let mut data: Option<PathBuf> = None;
    let mut named = std::collections::BTreeSet::new();
    // Each pipeline and each of its `--set` experiments keep their entries.
    let mut loaded = Vec::new();
    let mut notes = Vec::new();
    for path in pipelines {
        let p = load(path)?;
        for v in variants_of(&p) {
            match crate::file::config::load_with(path, &v.sets) {
                Ok(pv) => loaded.push((path.clone(), pv)),
                Err(e) => notes.push(format!(
                    "variant {} is not kept: its sets no longer apply ({e})",
                    v.dir.display()
                )),
            }
        }
        loaded.push((path.clone(), p));
    }
    for (path, p) in loaded {
        named.insert(p.name.clone());
        match &data {
            None => data = Some(p.data.clone()),
            Some(d) if *d != p.data => bail!(
                "{}: its data folder {} is not {}; collect one data folder at a time",
                path.display(),
                p.data.display(),
                d.display()
            ),
            _ => {}
        }
        let members = members(&p)?;
        for m in &members {
            for s in Stage::MEMBER {
                used.entry(s)
                    .or_default()
                    .insert(m.key(s)[..24].to_string());
            }
        }
        for n in sizes(&p) {
            let group: Vec<&Member> = members.iter().filter(|m| m.n == n).collect();
            used.entry(Stage::Scale)
                .or_default()
                .insert(scale_key(&p, &group)[..24].to_string());
        }
    }
    let Some(data) = data else {
        bail!("give at least one pipeline file");
    };
    let cache = Cache::new(&data);
    let _collecting = if yes { Some(cache.collecting()?) } else { None };
    let (mut lines, mut total, mut count) = (notes, 0u64, 0usize);
    let (mut kept, mut kept_bytes) = (0usize, 0u64);
    for stage in Stage::ALL {
        let Ok(entries) = fs::read_dir(cache.stage_root(stage)) else {
            continue;
        };
        let mut dirs: Vec<PathBuf> = entries
            .filter_map(std::result::Result::ok)
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect();
        dirs.sort();
        for dir in dirs {
            let name = dir
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned());
            let key = name.trim_end_matches(".partial");
            if used.get(&stage).is_some_and(|u| u.contains(key)) {
                continue;
            }
            let bytes: u64 = fs::read_dir(&dir).map_or(0, |d| {
                d.filter_map(std::result::Result::ok)
                    .filter_map(|e| e.metadata().ok())
                    .map(|m| m.len())
                    .sum()
            });
            // Another pipeline's entry, or one whose maker is not recorded
            // (an older grancool, or a folder still being computed), goes
            // only with --all.
            let maker = crate::cache::store::maker_of(&dir);
            if !all && !maker.as_ref().is_some_and(|m| named.contains(m)) {
                kept += 1;
                kept_bytes += bytes;
                lines.push(format!(
                    "kept: {} ({:.1} MB), {}; --all removes it",
                    dir.display(),
                    bytes as f64 / 1e6,
                    maker.map_or("its pipeline is not recorded".to_string(), |m| format!(
                        "made by pipeline {m}, not named here"
                    ))
                ));
                continue;
            }
            total += bytes;
            count += 1;
            if yes {
                let lock = dir.with_file_name(format!("{key}.lock"));
                let _held = Lock::wait(&lock)?;
                fs::remove_dir_all(&dir)
                    .with_context(|| format!("{}: cannot remove", dir.display()))?;
                let _ = fs::remove_file(&lock);
                lines.push(format!(
                    "removed {} ({:.1} MB)",
                    dir.display(),
                    bytes as f64 / 1e6
                ));
            } else {
                lines.push(format!(
                    "unused: {} ({:.1} MB)",
                    dir.display(),
                    bytes as f64 / 1e6
                ));
            }
        }
    }
    lines.push(format!(
        "{count} entries, {:.1} MB{}",
        total as f64 / 1e6,
        if yes {
            " removed"
        } else {
            " would be removed: run again with --yes"
        }
    ));
    if kept > 0 {
        lines.push(format!(
            "{kept} entries, {:.1} MB, of other pipelines (or of none recorded) kept: --all \
             removes them too",
            kept_bytes as f64 / 1e6
        ));
    }
    Ok(lines)
}
/// Every stage of every member: fresh, corrupt or missing.
/// The manifest of the newest committed entry of `stage` made for the same
/// seed and size as `m` (or, with none, of any), to compare parameters with.
fn nearest_entry(cache: &Cache, stage: Stage, m: &Member) -> Option<String> {
    let mut found: Vec<(std::time::SystemTime, bool, String)> = Vec::new();
    for e in fs::read_dir(cache.stage_root(stage))
        .ok()?
        .filter_map(std::result::Result::ok)
    {
        let path = e.path().join("manifest.txt");
        let (Some(text), Ok(meta)) = (
            crate::cache::store::read_manifest(&e.path()),
            fs::metadata(&path),
        ) else {
            continue;
        };
        let same = text.contains(&format!("param ensemble.seeds={}\n", m.seed))
            && text.contains(&format!("param init.n={}\n", m.n));
        found.push((meta.modified().ok()?, same, text));
    }
    found.sort_by_key(|f| (f.1, f.0));
    found.pop().map(|f| f.2)
}

/// One line of `status`: who, which stage, its state, and its key (or
/// folder).
pub struct StatusRow {
    pub who: String,
    pub stage: String,
    pub state: String,
    pub key: String,
    /// The cache entry's folder (empty for rows that are not entries).
    pub dir: String,
    /// A row about submitted work (not something a run would compute).
    pub job: bool,
}

impl StatusRow {
    /// Whether a run would compute this.
    pub fn pending(&self) -> bool {
        !self.job && self.state != "fresh"
    }

    pub fn text(&self) -> String {
        let line = format!("{:<22} {:<10} {}", self.who, self.stage, self.state);
        if self.key.is_empty() {
            line
        } else {
            format!("{line} [{}]", self.key)
        }
    }

    pub fn json(&self) -> String {
        let q = |s: &str| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""));
        format!(
            "{{\"who\": {}, \"stage\": {}, \"state\": {}, \"key\": {}, \"dir\": {}, \"pending\": {}}}",
            q(&self.who),
            q(&self.stage),
            q(&self.state),
            q(&self.key),
            q(&self.dir),
            self.pending()
        )
    }
}

/// Why a run would compute a member's entry (cargo's `DirtyReason` is the
/// model); `status` prints it.
#[derive(Debug, PartialEq)]
pub(crate) enum Dirty {
    /// Never computed for these parameters, nor for any others.
    Missing,
    /// A file stands where the entry's folder belongs.
    EntryIsFile,
    /// The folder has no manifest: a commit cut short or a hand edit.
    NoManifest,
    /// A killed run's partial work, which the run resumes (md) or redoes.
    Partial,
    /// An md run to an earlier t_end with these parameters is finished:
    /// the run continues it from its final state.
    Continues(f64),
    /// A finished md run of the same placement and relaxation at another
    /// μ or t_end kept its relaxed state: the run starts from it.
    Relaxed,
    /// The cache holds the stage for other parameters: these changed.
    Changed(Vec<KeyChange>),
    /// The cache holds the stage with the same parameters for other
    /// inputs or crate versions.
    OtherInputsOrVersion,
    /// Present, but not what its manifest says.
    Corrupt(Corruption),
}

impl std::fmt::Display for Dirty {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Dirty::Missing => f.write_str("missing"),
            Dirty::EntryIsFile => {
                f.write_str("missing (its entry path is a file, not a folder: the run replaces it)")
            }
            Dirty::NoManifest => f.write_str(
                "missing (its folder has no manifest: a commit cut short or a hand edit; the \
                 run recomputes it)",
            ),
            Dirty::Partial => f.write_str("missing (partial work present: will resume)"),
            Dirty::Continues(t) => write!(
                f,
                "missing (continues the finished run to t = {t}: computes only the rest)"
            ),
            Dirty::Relaxed => f.write_str(
                "missing (starts from the relaxed state of a finished run at another μ or t_end: \
                 computes only the cooling)",
            ),
            Dirty::Changed(diff) => {
                let d: Vec<String> = diff.iter().map(ToString::to_string).collect();
                write!(f, "missing (stale: {})", d.join(", "))
            }
            Dirty::OtherInputsOrVersion => f.write_str(
                "missing (stale: the cache holds this stage for other inputs or another version)",
            ),
            Dirty::Corrupt(why) => write!(f, "stale ({why})"),
        }
    }
}

/// Why a member's stage is not fresh, or None when it is.
pub(crate) fn dirty(
    cache: &Cache,
    p: &Pipeline,
    m: &Member,
    stage: Stage,
    how: Verify,
) -> Option<Dirty> {
    let key = m.key(stage);
    match cache.check_with(stage, key, how) {
        Entry::Fresh => None,
        Entry::Corrupt(why) => Some(Dirty::Corrupt(why)),
        Entry::Missing => {
            let dir = cache.dir(stage, key);
            Some(if dir.is_file() {
                Dirty::EntryIsFile
            } else if dir.is_dir() {
                Dirty::NoManifest
            } else if dir.with_extension("partial").exists() {
                Dirty::Partial
            } else if let Some((t, _)) = (stage == Stage::Md)
                .then(|| cache.shorter_md_run(&stage_params(p, m, stage)))
                .flatten()
            {
                Dirty::Continues(t)
            } else if stage == Stage::Md
                && cache.relaxed_sibling(&stage_params(p, m, stage)).is_some()
            {
                Dirty::Relaxed
            } else if let Some(old) = nearest_entry(cache, stage, m) {
                let diff = changed(stage, &stage_params(p, m, stage), &old);
                if diff.is_empty() {
                    Dirty::OtherInputsOrVersion
                } else {
                    Dirty::Changed(diff)
                }
            } else {
                Dirty::Missing
            })
        }
    }
}

/// Each entry's state; `how` says whether every file is hashed
/// (`status --verify`) or only the changed ones.
pub fn status(path: &Path, sets: &[String], how: Verify) -> Result<Vec<StatusRow>> {
    let p = crate::file::config::load_with(path, sets)?;
    let cache = Cache::new(&p.data);
    let members = members(&p)?;
    let mut lines = Vec::new();
    for m in &members {
        for stage in Stage::MEMBER {
            let key = m.key(stage);
            let s = match dirty(&cache, &p, m, stage, how) {
                None => "fresh".to_string(),
                Some(why) => why.to_string(),
            };
            lines.push(StatusRow {
                who: m.label(),
                stage: stage.to_string(),
                state: s,
                key: key[..12].to_string(),
                dir: cache.dir(stage, key).display().to_string(),
                job: false,
            });
        }
    }
    let sized = sizes(&p).len() > 1;
    let mut expected = String::new();
    for n in sizes(&p) {
        let group: Vec<&Member> = members.iter().filter(|m| m.n == n).collect();
        let key = scale_key(&p, &group);
        let s = match cache.check_with(Stage::Scale, &key, how) {
            Entry::Fresh => "fresh".to_string(),
            Entry::Missing => "missing".into(),
            Entry::Corrupt(w) => format!("stale ({w})"),
        };
        lines.push(StatusRow {
            who: if sized {
                format!("ensemble n={n}")
            } else {
                "ensemble".to_string()
            },
            stage: "scale".into(),
            state: s,
            key: key[..12].to_string(),
            dir: cache.dir(Stage::Scale, &key).display().to_string(),
            job: false,
        });
        expected.push_str(&format!("scale n={n} {key}\n"));
    }
    // The published results and report: made from the current entries?
    let root = results_root(&p);
    let scale_fresh = lines
        .iter()
        .filter(|r| r.stage == "scale")
        .all(|r| r.state == "fresh");
    let s = match fs::read_to_string(root.join(PUBLISHED)) {
        Ok(text) => published_state(&root, &text, &expected, sets, scale_fresh),
        Err(_) => "missing".to_string(),
    };
    lines.push(StatusRow {
        who: "results".into(),
        stage: "publish".into(),
        state: s,
        key: root.display().to_string(),
        dir: root.display().to_string(),
        job: false,
    });
    // Work handed to a scheduler: each executor says what it knows of it
    // (Slurm: each member's latest task, the ensemble job).
    let mut handed = Vec::new();
    for kind in crate::file::config::ExecutorKind::ALL {
        if let Ok(e) = crate::exec::executor::executor(kind, (&p, path, sets), 1, true) {
            handed.extend(e.status(&p, &members));
        }
    }
    for (who, state) in handed {
        lines.push(StatusRow {
            who,
            stage: "job".into(),
            state,
            key: String::new(),
            dir: String::new(),
            job: true,
        });
    }
    Ok(lines)
}

/// The state of a results folder from its `published.txt`: made from the
/// current scale entries, with the `--set`s asked for (none for the
/// pipeline as written), every listed file there with its hash.
fn published_state(
    root: &Path,
    text: &str,
    expected: &str,
    sets: &[String],
    scale_fresh: bool,
) -> String {
    let scales: String = text
        .lines()
        .filter(|l| l.starts_with("scale "))
        .map(|l| format!("{l}\n"))
        .collect();
    if scales != expected {
        return "stale (published from other entries: run the pipeline)".into();
    }
    let published: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("set "))
        .collect();
    if published
        .iter()
        .copied()
        .ne(sets.iter().map(String::as_str))
    {
        return match published.first() {
            Some(set) if sets.is_empty() => {
                format!("stale (published with --set {set}: run the pipeline as written)")
            }
            _ => format!(
                "stale (published with --set {}, asked for --set {})",
                published.join(" --set "),
                sets.join(" --set ")
            ),
        };
    }
    if !scale_fresh {
        return "stale (its scale entry is gone from the cache: run the pipeline)".into();
    }
    let mut listed = 0;
    for l in text.lines().filter_map(|l| l.strip_prefix("file ")) {
        let Some((rel, hash)) = l.rsplit_once(' ') else {
            return format!("stale ({PUBLISHED} has a bad line: {l:?})");
        };
        listed += 1;
        match fs::read(root.join(rel)) {
            Ok(bytes) if crate::cache::plan::sha_hex(&bytes) == hash => {}
            Ok(_) => {
                return format!("stale ({rel} changed since it was published: run the pipeline)");
            }
            Err(_) => return format!("stale ({rel} is missing: run the pipeline)"),
        }
    }
    if listed == 0 {
        return format!(
            "stale ({PUBLISHED} lists no files: published by an older grancool; run the pipeline)"
        );
    }
    "fresh".into()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pipeline whose data folder is in `dir`, with `--set`s.
    fn pipeline(dir: &Path, sets: &[&str]) -> Pipeline {
        let file = dir.join("p.yaml");
        fs::write(
            &file,
            "name: dirty\ndata: data\ninit:\n  n: 500\nensemble:\n  mu: [0.1]\n  seeds: [1]\n",
        )
        .unwrap();
        let sets: Vec<String> = sets.iter().map(ToString::to_string).collect();
        crate::file::config::load_with(&file, &sets).unwrap()
    }

    #[test]
    fn every_reason_an_entry_is_not_fresh() {
        let tmp = tempfile::tempdir().unwrap();
        let p = pipeline(tmp.path(), &[]);
        let cache = Cache::new(&p.data);
        let m = &members(&p).unwrap()[0];
        let why = |s| dirty(&cache, &p, m, s, Verify::Quick);
        assert_eq!(why(Stage::Md), Some(Dirty::Missing));

        // An md entry to an earlier t_end (the default is 300): continued.
        let q = pipeline(tmp.path(), &["protocol.t_end=7"]);
        let mq = &members(&q).unwrap()[0];
        let params = stage_params(&q, mq, Stage::Md);
        cache
            .compute(Stage::Md, mq.key(Stage::Md), false, &params, |d| {
                Ok(fs::write(d.join("x.parquet"), b"x")?)
            })
            .unwrap();
        assert_eq!(why(Stage::Md), Some(Dirty::Continues(7.0)));
        fs::remove_dir_all(cache.dir(Stage::Md, mq.key(Stage::Md))).unwrap();
        // An md entry for a later t_end: what changed is named.
        let q = pipeline(tmp.path(), &["protocol.t_end=700"]);
        let mq = &members(&q).unwrap()[0];
        let params = stage_params(&q, mq, Stage::Md);
        cache
            .compute(Stage::Md, mq.key(Stage::Md), false, &params, |d| {
                Ok(fs::write(d.join("x.parquet"), b"x")?)
            })
            .unwrap();
        match why(Stage::Md) {
            Some(Dirty::Changed(d)) => assert!(
                d.iter()
                    .any(|c| c.field == "protocol.t_end" && c.old == "700" && c.new != "700"),
                "{d:?}"
            ),
            other => panic!("{other:?}"),
        }
        // The same parameters for other inputs.
        let params = stage_params(&p, m, Stage::Coarse);
        cache
            .compute(Stage::Coarse, &"9".repeat(64), false, &params, |_| Ok(()))
            .unwrap();
        assert_eq!(why(Stage::Coarse), Some(Dirty::OtherInputsOrVersion));

        let dir = cache.dir(Stage::Init, m.key(Stage::Init));
        fs::create_dir_all(dir.with_extension("partial")).unwrap();
        assert_eq!(why(Stage::Init), Some(Dirty::Partial));
        fs::create_dir_all(&dir).unwrap();
        assert_eq!(why(Stage::Init), Some(Dirty::NoManifest));
        fs::remove_dir(&dir).unwrap();
        fs::write(&dir, b"").unwrap();
        assert_eq!(why(Stage::Init), Some(Dirty::EntryIsFile));

        let c = cache.dir(Stage::Correlate, m.key(Stage::Correlate));
        cache
            .compute(
                Stage::Correlate,
                m.key(Stage::Correlate),
                false,
                &vec![],
                |d| Ok(fs::write(d.join("c.parquet"), b"c")?),
            )
            .unwrap();
        assert_eq!(why(Stage::Correlate), None);
        fs::write(c.join(".hidden"), b"").unwrap();
        assert_eq!(
            why(Stage::Correlate),
            Some(Dirty::Corrupt(Corruption::Unlisted(".hidden".into())))
        );
        // One place words them.
        assert!(
            Dirty::Changed(vec![KeyChange {
                field: "a".into(),
                old: "1".into(),
                new: "2".into()
            }])
            .to_string()
            .contains("stale: a: 1 -> 2")
        );
    }
}
