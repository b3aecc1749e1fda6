//! Looking at a pipeline without computing: `status` (each entry's state,
//! what changed, and Slurm's state of submitted work), `dag` and `gc`.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::cache::{Cache, Entry, Lock};
use crate::config::{load, results_root, sizes};
use crate::plan::{Member, Stage, changed, members, scale_key, stage_params};
use crate::publish::PUBLISHED;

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

/// Cache entries none of `pipelines` uses (all sharing one data folder):
/// listed, with their sizes, and removed with `yes` (each under its entry
/// lock, so no running stage loses its work). Returns the lines to print.
pub fn gc(pipelines: &[PathBuf], yes: bool, all: bool) -> Result<Vec<String>> {
    let mut used: BTreeMap<Stage, std::collections::BTreeSet<String>> = BTreeMap::new();
    let mut data: Option<PathBuf> = None;
    let mut named = std::collections::BTreeSet::new();
    for path in pipelines {
        let p = load(path)?;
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
    let (mut lines, mut total, mut count) = (Vec::new(), 0u64, 0usize);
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
            let maker = crate::cache::maker_of(&dir);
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
        let (Ok(text), Ok(meta)) = (fs::read_to_string(&path), fs::metadata(&path)) else {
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

pub fn status(path: &Path) -> Result<Vec<StatusRow>> {
    let p = load(path)?;
    let cache = Cache::new(&p.data);
    let members = members(&p)?;
    let mut lines = Vec::new();
    for m in &members {
        for stage in Stage::MEMBER {
            let key = m.key(stage);
            let s = match cache.check(stage, key) {
                Entry::Fresh => "fresh".to_string(),
                Entry::Missing => {
                    let dir = cache.dir(stage, key);
                    let partial = dir.with_extension("partial");
                    let now = stage_params(&p, m, stage);
                    if dir.is_file() {
                        "missing (its entry path is a file, not a folder: the run replaces it)"
                            .into()
                    } else if dir.is_dir() {
                        "missing (its folder has no manifest: a commit cut short or a hand \
                         edit; the run recomputes it)"
                            .into()
                    } else if partial.exists() {
                        "missing (partial work present: will resume)".into()
                    } else if let Some(old) = nearest_entry(&cache, stage, m) {
                        let diff = changed(&now, &old);
                        if diff.is_empty() {
                            "missing (stale: the cache holds this stage for other inputs or \
                             another version)"
                                .into()
                        } else {
                            format!("missing (stale: {})", diff.join(", "))
                        }
                    } else {
                        "missing".into()
                    }
                }
                Entry::Corrupt(why) => format!("stale ({why})"),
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
        let s = match cache.check(Stage::Scale, &key) {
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
        Ok(text) => published_state(&root, &text, &expected, scale_fresh),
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
    // Work submitted to Slurm: each member's latest task, the ensemble job.
    for (who, state) in crate::slurm::status_lines(&p, &members) {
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
/// current scale entries, without `--set`s, every listed file there with
/// its hash.
fn published_state(root: &Path, text: &str, expected: &str, scale_fresh: bool) -> String {
    let scales: String = text
        .lines()
        .filter(|l| l.starts_with("scale "))
        .map(|l| format!("{l}\n"))
        .collect();
    if scales != expected {
        return "stale (published from other entries: run the pipeline)".into();
    }
    if let Some(set) = text.lines().find_map(|l| l.strip_prefix("set ")) {
        return format!("stale (published with --set {set}: run the pipeline as written)");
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
            Ok(bytes) if crate::plan::sha_hex(&bytes) == hash => {}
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
