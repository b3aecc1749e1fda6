//! The plan: the typed stages, the ensemble's members and the cache key of
//! every stage of every member.
//!
//! A key is the SHA-256 of the stage's name, the version of every crate
//! whose code computes it ([`Stage::crates`]), its own parameters as canonical `name=value` lines (every
//! pipeline key and every constant that changes its output) and the keys
//! of its inputs. The same lines, accumulated through the inputs, are
//! written into each entry's manifest, so `status` can name what changed.

use std::collections::BTreeMap;
use std::fmt;

use anyhow::{Context, Result, anyhow, bail};

use sha2::{Digest, Sha256};

use super::record::{MdRecord, Record, StageRecord, scale_record};
use crate::file::config::{Pipeline, sizes};
use crate::file::params::IN_KEY_UNLESS;

/// A stage of the pipeline, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    Init,
    Md,
    Coarse,
    Correlate,
    /// The ensemble's analysis (one per box size), then publish and report.
    Scale,
}

impl Stage {
    pub const ALL: [Stage; 5] = [
        Stage::Init,
        Stage::Md,
        Stage::Coarse,
        Stage::Correlate,
        Stage::Scale,
    ];
    /// The stages of one member's chain.
    pub const MEMBER: [Stage; 4] = [Stage::Init, Stage::Md, Stage::Coarse, Stage::Correlate];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Init => "init",
            Stage::Md => "md",
            Stage::Coarse => "coarse",
            Stage::Correlate => "correlate",
            Stage::Scale => "scale",
        }
    }

    /// The stage of a name, or an error listing the stages.
    pub fn parse(name: &str) -> Result<Stage> {
        Stage::ALL
            .into_iter()
            .find(|s| s.name() == name)
            .ok_or_else(|| {
                anyhow!(
                    "no stage {name:?}; the stages are {}",
                    Stage::ALL.map(Stage::name).join(", ")
                )
            })
    }

    /// The stage before this one in a member's chain.
    pub fn input(self) -> Option<Stage> {
        match self {
            Stage::Init => None,
            Stage::Md => Some(Stage::Init),
            Stage::Coarse => Some(Stage::Md),
            Stage::Correlate => Some(Stage::Coarse),
            Stage::Scale => Some(Stage::Correlate),
        }
    }

    /// The version of the stage's own crate.
    pub fn version(self) -> &'static str {
        self.crates()[0].1
    }

    /// Every workspace crate whose code computes the stage's files, with its
    /// version, the stage's own crate first: the stage crate, the crates it
    /// depends on, grancool-io, which writes the files, and this crate, whose
    /// `stages/` modules run the stage over its files. All of them are
    /// in the stage's cache key (a test reads the crates' manifests and
    /// fails if a dependency is missing, or a crate that the stage's module
    /// or the formats it reads and writes name).
    pub fn crates(self) -> &'static [CrateVersion] {
        const CORE: CrateVersion = ("grancool-core", grancool_core::VERSION);
        const IO: CrateVersion = ("grancool-io", grancool_io::VERSION);
        const INIT: CrateVersion = ("grancool-init", grancool_init::VERSION);
        const MD: CrateVersion = ("grancool-md", grancool_md::VERSION);
        const COARSE: CrateVersion = ("grancool-coarse", grancool_coarse::VERSION);
        const CORRELATE: CrateVersion = ("grancool-correlate", grancool_correlate::VERSION);
        const SCALING: CrateVersion = ("grancool-scaling", grancool_scaling::VERSION);
        // This crate's stages/ modules run each stage over its files.
        const RUNNER: CrateVersion = ("grancool-pipeline", env!("CARGO_PKG_VERSION"));
        match self {
            Stage::Init => &[INIT, CORE, IO, RUNNER],
            Stage::Md => &[MD, INIT, CORE, IO, RUNNER],
            Stage::Coarse => &[COARSE, CORE, IO, RUNNER],
            Stage::Correlate => &[CORRELATE, COARSE, CORE, IO, RUNNER],
            // The scale stage reads the estimators from grancool-core's registry
            // (added 2026-12-24: every scale entry made before is stale, and
            // recomputed in seconds from the cached correlate entries).
            Stage::Scale => &[SCALING, CORE, IO, RUNNER],
        }
    }
}

/// A workspace crate's name and version.
pub(crate) type CrateVersion = (&'static str, &'static str);

/// The `crate name version` lines of a stage's key and manifest.
pub(crate) fn crate_lines(crates: &[CrateVersion]) -> String {
    crates
        .iter()
        .map(|(n, v)| format!("crate {n} {v}\n"))
        .collect()
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The SHA-256 of `bytes` in hex (cache keys, manifests).
pub(crate) fn sha_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Canonical `name=value` lines.
pub(crate) type Params = Vec<(String, String)>;

pub(super) fn kv(k: &str, v: impl ToString) -> (String, String) {
    (k.to_string(), v.to_string())
}

/// The fields of the pipeline file that enter no key of their own, each
/// with the reason. Every other field of every section is in the key of the
/// stage that reads it, by itself: the keys are made from the serialised
/// parameter structs ([`section`]), not from a list.
pub(crate) const NOT_IN_KEY: [(&str, &str); 4] = [
    ("name", "names the results folder, not what is computed"),
    ("data", "where the cache lives, not what it holds"),
    (
        "protocol.dt",
        "in the init key (init records it), an input of every md key",
    ),
    (
        "protocol.checkpoint_secs",
        "when a checkpoint is written, not what is computed (resume is bit-identical)",
    ),
];

/// A parameter struct's fields as `section.field=value` lines, in order,
/// less [`NOT_IN_KEY`], [`IN_KEY_UNLESS`] at its value, and the fields
/// `skip` names (given by the member).
pub(super) fn section(name: &str, x: &impl serde::Serialize, skip: &[&str]) -> Params {
    crate::file::params::fields(x)
        .into_iter()
        .filter(|(k, _)| !skip.contains(&k.as_str()))
        .map(|(k, v)| (format!("{name}.{k}"), v.key_text()))
        .filter(|(k, _)| !NOT_IN_KEY.iter().any(|(n, _)| n == k))
        .filter(|(k, v)| !IN_KEY_UNLESS.iter().any(|(n, d, _)| n == k && d == v))
        .collect()
}

/// The parameters of a member's stage itself (not of its inputs): every
/// field of the sections it reads and every constant that changes its
/// output.
pub(crate) fn own_params(p: &Pipeline, m: &Member, stage: Stage) -> Params {
    StageRecord::of(p, m, stage).key_lines()
}

/// The ensemble analysis's parameters (every field of
/// [`grancool_scaling::analysis::AnalysisParams`]) and its table's tag.
pub(crate) fn scale_params(p: &Pipeline) -> Params {
    StageRecord::Scale(scale_record(p)).key_lines()
}

/// Changes whenever the analysis adds or changes rows.
pub(crate) const SCALE_TAG: &str = "scaling/7";

/// The pipeline keys a member's stage depends on, through its inputs too,
/// as written into its manifest.
pub(crate) fn stage_params(p: &Pipeline, m: &Member, stage: Stage) -> Params {
    let mut v = Params::new();
    for s in Stage::MEMBER.into_iter().filter(|s| *s <= stage) {
        v.extend(own_params(p, m, s));
    }
    v
}

/// The cache key of a stage from its own parameters and its inputs' keys.
pub(crate) fn key(stage: Stage, params: &Params, inputs: &[&str]) -> String {
    key_of(stage, stage.crates(), params, inputs)
}

/// [`key`] with the crates given (tests change one version at a time).
fn key_of(stage: Stage, crates: &[CrateVersion], params: &Params, inputs: &[&str]) -> String {
    let mut text = format!("{}\n{}", stage.name(), crate_lines(crates));
    for (k, v) in params {
        text.push_str(&format!("{k}={v}\n"));
    }
    text.push_str(&inputs.join("\n"));
    sha_hex(text.as_bytes())
}

/// The parameters whose values differ between a member's `stage` now (its
/// lines `now`, through its inputs) and the `param` lines of a manifest:
/// each stage's record read back from both and compared value against
/// value ([`StageRecord::changes`]). Where a manifest's lines do not read
/// back (an entry of a version with other fields), their texts are
/// compared instead, key by key.
pub(crate) fn changed(stage: Stage, now: &[(String, String)], manifest: &str) -> Vec<KeyChange> {
    let old: Vec<(&str, &str)> = manifest_params(manifest).into_iter().collect();
    let new: Vec<(&str, &str)> = now.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    let stages: Vec<Stage> = if stage == Stage::Scale {
        vec![Stage::Scale]
    } else {
        Stage::MEMBER.into_iter().filter(|s| *s <= stage).collect()
    };
    let mut out: Vec<KeyChange> = Vec::new();
    for s in stages {
        let (Ok(n), Ok(o)) = (
            StageRecord::from_lines(s, &new),
            StageRecord::from_lines(s, &old),
        ) else {
            return changed_texts(now, manifest);
        };
        for c in n.changes(&o) {
            // protocol.dt is in the init record and the md record.
            if !out.iter().any(|x| x.field == c.field) {
                out.push(c);
            }
        }
    }
    out
}

/// The keys whose texts differ between `now` and a manifest's lines.
fn changed_texts(now: &[(String, String)], manifest: &str) -> Vec<KeyChange> {
    let old = manifest_params(manifest);
    now.iter()
        .filter_map(|(k, v)| match old.get(k.as_str()) {
            Some(o) if *o != v => Some(KeyChange {
                field: k.clone(),
                old: (*o).to_string(),
                new: v.clone(),
            }),
            _ => None,
        })
        .collect()
}

/// A parameter whose value differs from the one a cache entry was made
/// with (as cargo's `DirtyReason` names a changed input).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct KeyChange {
    /// `section.key`.
    pub field: String,
    pub old: String,
    pub new: String,
}

impl std::fmt::Display for KeyChange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {} -> {}", self.field, self.old, self.new)
    }
}

/// Whether a key line belongs to the md record.
fn in_md_record(k: &str) -> bool {
    k == "ensemble.mu" || k == "const.md.blowup" || k.starts_with("protocol.")
}

/// The md records of `now` and of a manifest's lines, if they hold the
/// same keys and the same values outside the record (the inputs'
/// parameters, compared as their key texts).
fn md_records(now: &[(String, String)], manifest: &str) -> Option<(MdRecord, MdRecord)> {
    let old = manifest_params(manifest);
    let same_rest = old.len() == now.len()
        && now.iter().all(|(k, v)| {
            old.get(k.as_str())
                .is_some_and(|o| in_md_record(k) || o == v)
        });
    if !same_rest {
        return None;
    }
    let now: Vec<(&str, &str)> = now.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    let old: Vec<(&str, &str)> = old.into_iter().collect();
    Some((
        MdRecord::from_lines(&now).ok()?,
        MdRecord::from_lines(&old).ok()?,
    ))
}

/// The `param key=value` lines of a manifest, by key.
pub(super) fn manifest_params(manifest: &str) -> BTreeMap<&str, &str> {
    manifest
        .lines()
        .filter_map(|l| l.strip_prefix("param "))
        .filter_map(|l| l.split_once('='))
        .collect()
}

/// The t_end of the finished md run a manifest describes, if the md run
/// with parameters `now` extends it: the same stage version and crates,
/// the same parameters (the md record's as typed values: [`MdRecord`]),
/// and an earlier `protocol.t_end` (the md stage
/// continues a finished run from its final state bit-identically, so a
/// study run to t = 1000 and then to 3000 computes t = 0-1000 once).
pub(crate) fn extends(now: &[(String, String)], manifest: &str) -> Option<f64> {
    if !same_md_build(manifest) {
        return None;
    }
    let (n, o) = md_records(now, manifest)?;
    match n.changes(&o).as_slice() {
        [c] if c.field == "protocol.t_end" && o.protocol.t_end < n.protocol.t_end => {
            Some(o.protocol.t_end)
        }
        _ => None,
    }
}

/// Whether a manifest is of an md entry of this build: the same stage
/// version and crate versions.
fn same_md_build(manifest: &str) -> bool {
    let lines = |prefix: &str| -> Vec<String> {
        manifest
            .lines()
            .filter(|l| l.starts_with(prefix))
            .map(str::to_string)
            .collect()
    };
    let crates: Vec<String> = crate_lines(Stage::Md.crates())
        .lines()
        .map(str::to_string)
        .collect();
    lines("stage ") == [format!("stage {}", Stage::Md.name())]
        && lines("version ") == [format!("version {}", Stage::Md.version())]
        && lines("crate ") == crates
}

/// Whether the md run with parameters `now` relaxes exactly as the one a
/// manifest describes: the same stage version and crates, and the same
/// parameters (the md record's as typed values) but for `ensemble.mu` and
/// `protocol.t_end`, which the relaxation does not see (friction acts after
/// it, and t_end only ends the run), with a relaxation at all. The run then starts from that one's
/// relaxed state instead of relaxing again.
pub(crate) fn relaxes_alike(now: &[(String, String)], manifest: &str) -> bool {
    const FREE: [&str; 2] = ["ensemble.mu", "protocol.t_end"];
    if !same_md_build(manifest) {
        return false;
    }
    md_records(now, manifest).is_some_and(|(n, o)| {
        n.protocol.t_relax > 0.0
            && n.changes(&o)
                .iter()
                .all(|c| FREE.contains(&c.field.as_str()))
    })
}

/// One ensemble member and the cache keys of its stages.
pub struct Member {
    /// Particles (the `ensemble.n` axis, or `init.n`).
    pub n: usize,
    /// Whether the pipeline has several sizes (the label then names n).
    pub sized: bool,
    /// The cooling stage's friction coefficient.
    pub mu: f64,
    pub seed: u64,
    /// Keys of [`Stage::MEMBER`], in order.
    keys: [String; 4],
}

impl Member {
    pub fn label(&self) -> String {
        if self.sized {
            format!("n={} mu={} seed={}", self.n, self.mu, self.seed)
        } else {
            format!("mu={} seed={}", self.mu, self.seed)
        }
    }

    /// The `--only` selector of this member alone.
    pub fn selector(&self) -> String {
        format!("n={},mu={},seed={}", self.n, self.mu, self.seed)
    }

    /// The cache key of one of its stages (not [`Stage::Scale`]).
    pub fn key(&self, stage: Stage) -> &str {
        let i = Stage::MEMBER
            .iter()
            .position(|s| *s == stage)
            .expect("a member's stage");
        &self.keys[i]
    }
}

/// Every member of the ensemble: sizes × mu × seeds, in that order.
pub fn members(p: &Pipeline) -> Result<Vec<Member>> {
    let mut out = Vec::new();
    let sized = sizes(p).len() > 1;
    for n in sizes(p) {
        for &mu in &p.ensemble.mu {
            for &seed in &p.ensemble.seeds {
                let mut m = Member {
                    n,
                    sized,
                    mu,
                    seed,
                    keys: Default::default(),
                };
                let mut prev: Option<String> = None;
                for (i, s) in Stage::MEMBER.into_iter().enumerate() {
                    let inputs: Vec<&str> = prev.iter().map(String::as_str).collect();
                    let k = key(s, &own_params(p, &m, s), &inputs);
                    m.keys[i].clone_from(&k);
                    prev = Some(k);
                }
                out.push(m);
            }
        }
    }
    Ok(out)
}

/// The key of the analysis over `members` (one box size).
pub(crate) fn scale_key(p: &Pipeline, members: &[&Member]) -> String {
    let inputs: Vec<&str> = members
        .iter()
        .flat_map(|m| [m.key(Stage::Md), m.key(Stage::Correlate)])
        .collect();
    key(Stage::Scale, &scale_params(p), &inputs)
}

/// The members matching `mu=0.1,seed=2` (any of mu, seed, n).
pub fn select<'a>(members: &'a [Member], spec: &str) -> Result<Vec<&'a Member>> {
    let (mut mu, mut seed, mut n) = (None, None, None);
    for part in spec.split(',') {
        let (k, v) = part
            .split_once('=')
            .with_context(|| format!("{spec:?}: write key=value pairs (mu=0.1,seed=1)"))?;
        let bad = || anyhow!("{spec:?}: {k} = {v:?} is not a number");
        match k.trim() {
            "mu" => mu = Some(v.trim().parse::<f64>().map_err(|_| bad())?),
            "seed" => seed = Some(v.trim().parse::<u64>().map_err(|_| bad())?),
            "n" => n = Some(v.trim().parse::<usize>().map_err(|_| bad())?),
            other => bail!("{spec:?}: unknown key {other:?} (mu, seed, n)"),
        }
    }
    let picked: Vec<&Member> = members
        .iter()
        .filter(|m| {
            mu.is_none_or(|x| m.mu == x)
                && seed.is_none_or(|x| m.seed == x)
                && n.is_none_or(|x| m.n == x)
        })
        .collect();
    if picked.is_empty() {
        bail!(
            "{spec:?} matches no member; the members are {}",
            members
                .iter()
                .map(Member::label)
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    Ok(picked)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;
    use std::path::Path;

    use super::*;
    use crate::file::config::{load, load_with};

    /// The stage's own crate.
    fn own_crate(stage: Stage) -> &'static str {
        match stage {
            Stage::Init => "grancool-init",
            Stage::Md => "grancool-md",
            Stage::Coarse => "grancool-coarse",
            Stage::Correlate => "grancool-correlate",
            Stage::Scale => "grancool-scaling",
        }
    }

    /// The workspace crates a crate's manifest lists under
    /// `[dependencies]` (not dev- or build-dependencies).
    fn deps_of(krate: &str) -> Vec<String> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(krate)
            .join("Cargo.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let mut section = String::new();
        let mut out = Vec::new();
        for line in text.lines().map(str::trim) {
            if line.starts_with('[') {
                section = line.to_string();
            } else if section == "[dependencies]" && line.starts_with("grancool-") {
                let name = line.split(['.', ' ', '=']).next().unwrap();
                out.push(name.to_string());
            }
        }
        out
    }

    #[test]
    fn every_crate_a_stage_depends_on_is_in_its_key() {
        for stage in Stage::ALL {
            let listed: BTreeSet<&str> = stage.crates().iter().map(|c| c.0).collect();
            assert_eq!(stage.crates()[0].0, own_crate(stage));
            assert!(listed.contains("grancool-io"), "{stage}: grancool-io");
            // The stage crate's dependencies, transitively.
            let mut todo = vec![own_crate(stage).to_string()];
            let mut seen = BTreeSet::new();
            while let Some(k) = todo.pop() {
                if !seen.insert(k.clone()) {
                    continue;
                }
                todo.extend(deps_of(&k));
            }
            // And every crate the stage's module over files names.
            let module = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("src/stages")
                .join(format!("{}.rs", stage.name()));
            let mut text = std::fs::read_to_string(&module).unwrap();
            // With the file formats it reads and writes (`crate::formats::x`).
            let formats: Vec<String> = text
                .match_indices("crate::formats::")
                .map(|(k, _)| {
                    text[k + 16..]
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect()
                })
                .collect();
            for f in formats {
                let path =
                    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("src/formats/{f}.rs"));
                text.push_str(&std::fs::read_to_string(&path).unwrap());
            }
            let mut named = 0;
            for (k, _) in text.match_indices("grancool_") {
                let word: String = text[k..]
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                seen.insert(word.replace('_', "-"));
                named += 1;
            }
            assert!(named > 0, "{}: names no grancool crate", module.display());
            seen.insert("grancool-pipeline".into());
            // A crate that computes an earlier stage's files, named by a
            // format the stage reads, enters through that stage's key, an
            // input of this one.
            for earlier in Stage::ALL.into_iter().filter(|s| *s < stage) {
                let own = own_crate(earlier);
                if !deps_of(own_crate(stage)).iter().any(|d| d == own) && own != own_crate(stage) {
                    seen.remove(own);
                }
            }
            for k in &seen {
                assert!(
                    listed.contains(k.as_str()),
                    "{stage} depends on {k}, which is not in its key"
                );
            }
        }
    }

    #[test]
    fn every_crate_version_changes_the_key() {
        let params = vec![kv("a", 1)];
        for stage in Stage::ALL {
            let crates = stage.crates();
            let base = key_of(stage, crates, &params, &["x"]);
            assert_eq!(base, key(stage, &params, &["x"]));
            for i in 0..crates.len() {
                let mut changed = crates.to_vec();
                changed[i].1 = "999.0.0";
                assert_ne!(
                    key_of(stage, &changed, &params, &["x"]),
                    base,
                    "{stage}: {}",
                    crates[i].0
                );
            }
        }
    }

    const BASE: &str = "name: keys\ninit:\n  n: 600\nensemble:\n  mu: [0.1]\n  seeds: [1]\n";

    /// Every key of a pipeline: its members' stages and each size's scale.
    fn keys(p: &Pipeline) -> Vec<String> {
        let ms = members(p).unwrap();
        let mut v: Vec<String> = ms
            .iter()
            .flat_map(|m| Stage::MEMBER.map(|s| m.key(s).to_string()))
            .collect();
        v.push(scale_key(p, &ms.iter().collect::<Vec<_>>()));
        v
    }

    /// Keys that do not change any key, written out here on purpose rather
    /// than read from [`super::NOT_IN_KEY`]: a field wrongly added there
    /// must still be tried (`protocol.dt` is left out there but changes the
    /// init key, so it is tried here).
    const NOT_IN_KEY: [&str; 3] = ["name", "data", "protocol.checkpoint_secs"];

    /// Another valid value of a leaf of the serialised pipeline.
    fn other_value(key: &str, value: &str, t_end: f64) -> String {
        match key {
            "ensemble.mu" => "[0.2]".into(),
            "ensemble.seeds" => "[2]".into(),
            "ensemble.n" => "[600, 700]".into(),
            "protocol.dt_max" => "0.003".into(),
            "protocol.dt_relax" => "0.001".into(),
            "protocol.scheme" if value == "split" => "half-step".into(),
            "protocol.scheme" => "split".into(),
            "protocol.engine" if value == "auto" => "stepped".into(),
            "protocol.engine" => "auto".into(),
            "protocol.collisions" if value == "stepped" => "exact".into(),
            "protocol.collisions" => "stepped".into(),
            "grid.m" => "12".into(),
            "init.placement" if value == "random" => "melted".into(),
            "init.placement" => "random".into(),
            // 5 % more would pack past random addition's limit.
            "model.r2" => "1.12".into(),
            "analysis.t_max" => format!("{t_end}"),
            _ if value.contains(['.', 'e']) => {
                let x: f64 = value
                    .parse()
                    .unwrap_or_else(|_| panic!("{key}: {value}: give it an other value"));
                format!("{}", x * 1.05)
            }
            _ => {
                let x: u64 = value
                    .parse()
                    .unwrap_or_else(|_| panic!("{key}: {value}: give it an other value"));
                format!("{}", x + 1)
            }
        }
    }

    /// `section.key` and value of every leaf of a two-level YAML.
    fn leaves(yaml: &str) -> Vec<(String, String)> {
        let mut section = String::new();
        let mut out = Vec::new();
        for line in yaml.lines() {
            let Some((k, v)) = line.split_once(':') else {
                continue;
            };
            if !line.starts_with(' ') {
                section = k.trim().trim_matches('"').to_string();
                if !v.trim().is_empty() {
                    out.push((section.clone(), v.trim().to_string()));
                }
            } else if line.starts_with("  ") && !line.starts_with("   ") {
                out.push((
                    format!("{section}.{}", k.trim().trim_matches('"')),
                    v.trim().to_string(),
                ));
            }
        }
        out
    }

    #[test]
    fn the_documented_defaults_are_the_codes() {
        // docs/pipeline.md's key table against the defaults the pipeline
        // file gets (serialised from the types that read it).
        let doc = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/pipeline.md"),
        )
        .unwrap();
        // Rows of one key, or of several ("`a`, `b` | 2.5, 10").
        let mut documented: BTreeMap<&str, &str> = BTreeMap::new();
        for l in doc.lines() {
            let mut c = l.split('|').map(str::trim);
            let (Some(_), Some(k), Some(d)) = (c.next(), c.next(), c.next()) else {
                continue;
            };
            let keys: Vec<&str> = k.split(", ").collect();
            let defaults: Vec<&str> = if keys.len() > 1 {
                d.split(", ").collect()
            } else {
                vec![d]
            };
            for (k, d) in keys.iter().zip(defaults) {
                if let Some(k) = k.strip_prefix('`').and_then(|k| k.strip_suffix('`')) {
                    documented.insert(k, d.trim_matches('`'));
                }
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("keys.yaml");
        std::fs::write(&file, BASE).unwrap();
        let full = serde_saphyr::to_string(&load(&file).unwrap()).unwrap();
        let mut compared = 0;
        for (k, v) in leaves(&full) {
            if BASE.contains(&format!("{}:", k.rsplit('.').next().unwrap())) {
                continue; // given by the base file, not a default
            }
            let Some(d) = documented.get(k.as_str()) else {
                panic!("{k} (default {v}) is not in docs/pipeline.md's key table");
            };
            let same = match (v.parse::<f64>(), d.parse::<f64>()) {
                // Resolved against the file's folder by load.
                _ if k == "data" => v.trim_matches('"').ends_with(&format!("/{d}")),
                (Ok(a), Ok(b)) => a == b,
                _ if *d == "√3" => v.parse::<f64>() == Ok(3f64.sqrt()),
                _ if v == "null" => *d == "none",
                _ if v == "[]" => *d == "[]" || *d == "none",
                _ => v.trim_matches('"') == *d,
            };
            assert!(
                same,
                "{k}: the code's default {v:?}, docs/pipeline.md {d:?}"
            );
            compared += 1;
        }
        assert!(compared >= 25, "compared {compared}");
        // And the other way: every documented key is a field the file
        // reads (a field dropped from the struct's serde fails here, not
        // silently out of the file, the docs and the key at once).
        let all: Vec<String> = leaves(&full).into_iter().map(|(k, _)| k).collect();
        let sections = [
            "model.",
            "init.",
            "ensemble.",
            "protocol.",
            "grid.",
            "analysis.",
            "executor.",
        ];
        for k in documented
            .keys()
            .filter(|k| sections.iter().any(|s| k.starts_with(s)) || ["name", "data"].contains(k))
        {
            assert!(
                all.iter().any(|a| a == k),
                "docs/pipeline.md documents {k}, which the pipeline file does not read"
            );
        }
    }

    #[test]
    fn every_parameter_changes_a_key_and_equal_parameters_give_equal_keys() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("keys.yaml");
        std::fs::write(&file, BASE).unwrap();
        let p = load(&file).unwrap();
        let base = keys(&p);
        // Equal parameters, written out in full: equal keys.
        let full = serde_saphyr::to_string(&p).unwrap();
        let full_file = dir.path().join("full.yaml");
        std::fs::write(&full_file, &full).unwrap();
        assert_eq!(keys(&load(&full_file).unwrap()), base, "{full}");
        let mut tried = 0;
        for (k, v) in leaves(&full) {
            if NOT_IN_KEY.contains(&k.as_str()) || k.starts_with("executor.") {
                continue;
            }
            let set = format!("{k}={}", other_value(&k, &v, p.protocol.t_end));
            let q = load_with(&file, std::slice::from_ref(&set))
                .unwrap_or_else(|e| panic!("--set {set}: {e:#}"));
            let now = keys(&q);
            assert!(
                now.iter().any(|x| !base.contains(x)),
                "--set {set} changes no cache key"
            );
            tried += 1;
        }
        assert!(tried >= 30, "only {tried} parameters found in\n{full}");
    }

    #[test]
    fn an_md_run_extends_only_the_same_run_to_an_earlier_t_end() {
        let params = |t_end: &str, mu: &str| -> Params {
            vec![
                kv("init.n", 1200),
                kv("ensemble.mu", mu),
                kv("protocol.t_end", t_end),
                kv("const.md.blowup", 0.05),
            ]
        };
        let manifest = |p: &Params, version: &str| {
            let mut m = format!("key abc\nstage md\nversion {version}\nseconds 1.0\n");
            m.push_str(&crate_lines(Stage::Md.crates()));
            for (k, v) in p {
                m.push_str(&format!("param {k}={v}\n"));
            }
            m + "file md.done 00\nend 00\n"
        };
        let old = manifest(&params("1000", "0.1"), Stage::Md.version());
        assert_eq!(extends(&params("3000", "0.1"), &old), Some(1000.0));
        // Values, not texts: 0.10 is 0.1, 1e3 is 1000.
        assert_eq!(extends(&params("3000", "0.10"), &old), Some(1000.0));
        let old_e = manifest(&params("1e3", "0.1"), Stage::Md.version());
        assert_eq!(extends(&params("3000", "0.1"), &old_e), Some(1000.0));
        // The inputs' lines must be equal.
        let mut other_n = params("3000", "0.1");
        other_n[0] = kv("init.n", 1201);
        assert_eq!(extends(&other_n, &old), None);
        // A later or equal t_end, another parameter, another md version,
        // a parameter more or less: not the same run.
        assert_eq!(extends(&params("640", "0.1"), &old), None);
        assert_eq!(extends(&params("1000", "0.1"), &old), None);
        assert_eq!(extends(&params("3000", "0.15"), &old), None);
        assert_eq!(
            extends(
                &params("3000", "0.1"),
                &manifest(&params("1000", "0.1"), "0.0.1")
            ),
            None
        );
        let mut more = params("3000", "0.1");
        more.push(kv("protocol.dt_max", 0.004));
        assert_eq!(extends(&more, &old), None);
        assert_eq!(extends(&more[..2], &old), None);
        let coarse = old.replace("stage md", "stage coarse");
        assert_eq!(extends(&params("3000", "0.1"), &coarse), None);
    }

    #[test]
    fn an_md_run_relaxes_alike_at_another_mu_or_t_end_only() {
        let params = |mu: &str, t_end: &str, t_relax: &str, dt_max: &str| -> Params {
            vec![
                kv("init.n", 1200),
                kv("ensemble.seeds", 1),
                kv("ensemble.mu", mu),
                kv("protocol.t_relax", t_relax),
                kv("protocol.t_end", t_end),
                kv("protocol.dt_max", dt_max),
                kv("const.md.blowup", 0.05),
            ]
        };
        let manifest = |p: &Params, version: &str| {
            let mut m = format!("key abc\nstage md\nversion {version}\nseconds 1.0\n");
            m.push_str(&crate_lines(Stage::Md.crates()));
            for (k, v) in p {
                m.push_str(&format!("param {k}={v}\n"));
            }
            m + "file md.done 00\nend 00\n"
        };
        let v = Stage::Md.version();
        let old = manifest(&params("0.1", "300", "10", "0.004"), v);
        assert!(relaxes_alike(&params("0.15", "300", "10", "0.004"), &old));
        assert!(relaxes_alike(&params("0.15", "3000", "10", "0.004"), &old));
        assert!(relaxes_alike(&params("0.1", "3000", "10", "0.004"), &old));
        // A key the relaxation sees, another md version or stage, a key
        // more, or no relaxation at all: not alike.
        assert!(!relaxes_alike(&params("0.15", "300", "50", "0.004"), &old));
        assert!(!relaxes_alike(&params("0.15", "300", "10", "0.002"), &old));
        let other = manifest(&params("0.1", "300", "10", "0.004"), "0.0.1");
        assert!(!relaxes_alike(
            &params("0.15", "300", "10", "0.004"),
            &other
        ));
        let coarse = old.replace("stage md", "stage coarse");
        assert!(!relaxes_alike(
            &params("0.15", "300", "10", "0.004"),
            &coarse
        ));
        let mut more = params("0.15", "300", "10", "0.004");
        more.push(kv("protocol.skin", 0.3));
        assert!(!relaxes_alike(&more, &old));
        let none = manifest(&params("0.1", "300", "0", "0.004"), v);
        assert!(!relaxes_alike(&params("0.15", "300", "0", "0.004"), &none));
    }
}
