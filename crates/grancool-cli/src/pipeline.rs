//! The pipeline runner: a YAML file → per member init → md → coarse →
//! correlate, then scale across the ensemble, with a content-addressed cache
//! under `data/cache/` and results under `data/results/<name>/`.
//!
//! Cache entries live in `data/cache/<stage>/<key>/`; the key is a SHA-256 of
//! the stage's name, the grancool version, the stage's canonical parameters
//! and the keys of its inputs (so a key names exactly what was computed).
//! A stage runs in `<key>.partial/` and is renamed into place after its
//! `manifest.txt` (the SHA-256 of every output file) is written; a killed
//! stage therefore leaves no entry that looks finished, and a killed MD
//! resumes from the checkpoint in its partial folder. A cached entry whose
//! files do not match its manifest is recomputed.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use grancool_core::{Model, VERSION};
use grancool_init::InitParams;
use grancool_io::{Column, Table};
use grancool_md::{MdParams, Protocol, Scheme};
use serde::Deserialize;
use sha2::{Digest, Sha256};

use crate::{Ui, cmd_coarse, cmd_correlate, cmd_init, cmd_md, cmd_scale};

fn d_density() -> f64 {
    0.514
}
fn d_v0() -> f64 {
    3f64.sqrt()
}
fn d_sweeps() -> usize {
    2000
}
fn d_r1() -> f64 {
    Model::default().r1
}
fn d_r2() -> f64 {
    Model::default().r2
}
fn d_v0_shell() -> f64 {
    Model::default().v0_shell
}
fn d_mass() -> f64 {
    Model::default().mass
}
fn d_data() -> PathBuf {
    "data".into()
}

/// The pipeline file. Every key and its default: docs/pipeline.md.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pipeline {
    pub name: String,
    #[serde(default)]
    pub model: ModelCfg,
    pub init: InitCfg,
    pub ensemble: EnsembleCfg,
    #[serde(default)]
    pub protocol: ProtocolCfg,
    #[serde(default)]
    pub grid: GridCfg,
    #[serde(default)]
    pub analysis: AnalysisCfg,
    /// Root of the cache and the results.
    #[serde(default = "d_data")]
    pub data: PathBuf,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelCfg {
    #[serde(default = "d_r1")]
    pub r1: f64,
    #[serde(default = "d_r2")]
    pub r2: f64,
    #[serde(default = "d_v0_shell")]
    pub v0_shell: f64,
    #[serde(default = "d_mass")]
    pub mass: f64,
}

impl Default for ModelCfg {
    fn default() -> Self {
        Self {
            r1: d_r1(),
            r2: d_r2(),
            v0_shell: d_v0_shell(),
            mass: d_mass(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitCfg {
    pub n: usize,
    #[serde(default = "d_density")]
    pub density: f64,
    #[serde(default = "d_v0")]
    pub v0: f64,
    #[serde(default = "d_sweeps")]
    pub max_sweeps: usize,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnsembleCfg {
    pub mu: Vec<f64>,
    pub seeds: Vec<u64>,
    /// Box sizes: an axis over `init.n` (empty: `init.n` alone). Each size
    /// is analysed on its own and published under `results/<name>/n<N>/`,
    /// with a comparison of the sizes in `results/<name>/sizes/`.
    #[serde(default)]
    pub n: Vec<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolCfg {
    pub t_relax: f64,
    pub t_end: f64,
    pub dt: f64,
    /// Longest step of the adaptive step rule (None: fixed `dt`).
    pub dt_max: Option<f64>,
    pub dt_steps_per_contact: f64,
    pub thermo_every: u64,
    pub snapshots_per_decade: u32,
    pub snapshot_t_min: f64,
    pub skin: f64,
    pub scheme: String,
    pub checkpoint_secs: f64,
}

impl Default for ProtocolCfg {
    fn default() -> Self {
        let p = Protocol::default();
        Self {
            t_relax: p.t_relax,
            t_end: p.t_end,
            dt: p.dt,
            dt_max: p.dt_max,
            dt_steps_per_contact: p.dt_steps_per_contact,
            thermo_every: p.thermo_every,
            snapshots_per_decade: p.snapshots_per_decade,
            snapshot_t_min: p.snapshot_t_min,
            skin: 0.2,
            scheme: "split".into(),
            checkpoint_secs: 60.0,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridCfg {
    pub m: Option<usize>,
    pub cell_side: f64,
}

impl Default for GridCfg {
    fn default() -> Self {
        Self {
            m: None,
            cell_side: grancool_coarse::PAPER_CELL_SIDE,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisCfg {
    pub t_min: f64,
    pub t_max: Option<f64>,
    pub porod_min: f64,
    pub porod_max: f64,
    pub haff_t_max: f64,
    pub n_boot: usize,
}

impl Default for AnalysisCfg {
    fn default() -> Self {
        Self {
            t_min: 1.0,
            t_max: None,
            porod_min: 2.5,
            porod_max: 10.0,
            haff_t_max: 5.0,
            n_boot: 1000,
        }
    }
}

pub const STAGES: [&str; 5] = ["init", "md", "coarse", "correlate", "scale"];

/// Reads and validates a pipeline file; errors name the file, line and key.
pub fn load(path: &Path) -> Result<Pipeline> {
    load_with(path, &[])
}

/// `section.key=value` set into a pipeline file's text: the key's value
/// replaced where it is written, added under its section (or a new one)
/// where it is not. Values are YAML (`protocol.t_end=400`,
/// `ensemble.seeds=[1, 2, 3]`).
pub fn apply_set(text: &str, set: &str) -> Result<String> {
    let (key, value) = set
        .split_once('=')
        .with_context(|| format!("--set {set:?}: write section.key=value"))?;
    let (key, value) = (key.trim(), value.trim());
    let Some((section, name)) = key.split_once('.') else {
        bail!("--set {set:?}: the key is section.name (protocol.t_end, ensemble.mu, ...)");
    };
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if let Some(l) = line_of(text, key) {
        let old = &lines[l - 1];
        let indent = &old[..old.len() - old.trim_start().len()];
        lines[l - 1] = format!("{indent}{name}: {value}");
    } else if let Some(k) = lines
        .iter()
        .position(|l| l.trim_end() == format!("{section}:"))
    {
        lines.insert(k + 1, format!("  {name}: {value}"));
    } else {
        lines.push(format!("{section}:"));
        lines.push(format!("  {name}: {value}"));
    }
    Ok(lines.join("\n") + "\n")
}

/// [`load`] with `--set` changes applied to the file's text first.
pub fn load_with(path: &Path, sets: &[String]) -> Result<Pipeline> {
    let mut text =
        fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    for s in sets {
        text = apply_set(&text, s)?;
    }
    let mut p: Pipeline = crate::paramfile::parse(path, &text)?;
    // Paths in a pipeline file are relative to the file, not to the
    // working directory: the same file means the same data from anywhere.
    if p.data.is_relative() {
        let base = path.parent().filter(|d| !d.as_os_str().is_empty());
        p.data = base.map_or(p.data.clone(), |d| lexical(&d.join(&p.data)));
    }
    let bad = |key: &str, e: String| match line_of(&text, key) {
        Some(l) => anyhow!("{}: line {l}: `{key}`: {e}", path.display()),
        None => anyhow!("{}: `{key}`: {e}", path.display()),
    };
    if p.name.is_empty()
        || !p
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(bad(
            "name",
            format!("{:?} must be letters, digits, - or _", p.name),
        ));
    }
    if p.ensemble.mu.is_empty() {
        return Err(bad("ensemble.mu", "give at least one value".into()));
    }
    if p.ensemble.seeds.is_empty() {
        return Err(bad("ensemble.seeds", "give at least one seed".into()));
    }
    // A value twice would count one run twice and shrink the errors.
    fn twice<T: PartialEq + std::fmt::Display>(v: &[T]) -> Option<String> {
        v.iter()
            .enumerate()
            .find(|(k, x)| v[..*k].contains(x))
            .map(|(_, x)| x.to_string())
    }
    for (k, dup) in [
        ("ensemble.mu", twice(&p.ensemble.mu)),
        ("ensemble.seeds", twice(&p.ensemble.seeds)),
        ("ensemble.n", twice(&p.ensemble.n)),
    ] {
        if let Some(d) = dup {
            return Err(bad(k, format!("{d} is listed twice")));
        }
    }

    model(&p)
        .validate()
        .map_err(|e| bad(&format!("model.{}", e.field), e.problem))?;
    init_params(&p, p.init.n, 1)
        .validate()
        .map_err(|e| bad(&format!("init.{}", e.field), e.problem))?;
    for &n in &p.ensemble.n {
        init_params(&p, n, 1)
            .validate()
            .map_err(|e| bad("ensemble.n", format!("n = {n}: {}", e.problem)))?;
    }
    for &mu in &p.ensemble.mu {
        protocol(&p, mu).validate().map_err(|e| {
            // mu is the ensemble's key, the others the protocol's.
            let k = if e.field == "mu" {
                "ensemble.mu".to_string()
            } else {
                format!("protocol.{}", e.field)
            };
            bad(&k, e.problem)
        })?;
    }
    Scheme::parse(&p.protocol.scheme).map_err(|e| bad("protocol.scheme", e.problem))?;
    md_params(&p)?
        .validate()
        .map_err(|e| bad(&format!("protocol.{}", e.field), e.problem))?;
    if p.grid.m == Some(0) {
        return Err(bad("grid.m", "must be at least 1".into()));
    }
    grancool_core::validate_positive("cell_side", p.grid.cell_side)
        .map_err(|e| bad("grid.cell_side", e.problem))?;
    if p.analysis.n_boot < MIN_BOOT {
        return Err(bad(
            "analysis.n_boot",
            format!(
                "{} resamplings give no error bar worth the name; use at least {MIN_BOOT}",
                p.analysis.n_boot
            ),
        ));
    }
    if let Some(t_max) = p.analysis.t_max
        && (t_max.is_nan() || t_max <= p.analysis.t_min)
    {
        return Err(bad(
            "analysis.t_max",
            format!(
                "{t_max} must be above analysis.t_min = {}",
                p.analysis.t_min
            ),
        ));
    }
    if p.analysis.t_min >= p.protocol.t_end {
        return Err(bad(
            "analysis.t_min",
            format!(
                "{} leaves no snapshot in the fit window: the run ends at protocol.t_end = {}",
                p.analysis.t_min, p.protocol.t_end
            ),
        ));
    }
    // The box, the memory: refuse before allocating.
    let avail = available_memory();
    for n in sizes(&p) {
        let key = if p.ensemble.n.is_empty() {
            "init.n"
        } else {
            "ensemble.n"
        };
        let l = (n as f64 / p.init.density).cbrt();
        let reach = 2.0 * (p.model.r2 + p.protocol.skin);
        if l < reach {
            return Err(bad(
                key,
                format!(
                    "N = {n} gives a box of side {l:.3}, below 2 (r2 + skin) = {reach:.3}: the \
                     minimum-image convention breaks"
                ),
            ));
        }
        let m = p
            .grid
            .m
            .unwrap_or_else(|| grancool_coarse::grid_size_for(l, p.grid.cell_side));
        let need = memory_need(n, m);
        if let Some(avail) = avail
            && need > avail
        {
            return Err(bad(
                if p.grid.m.is_some() { "grid.m" } else { key },
                format!(
                    "N = {n} on a {m}³ grid needs about {:.1} GB, and this machine has {:.1} GB \
                     available",
                    need as f64 / 1e9,
                    avail as f64 / 1e9
                ),
            ));
        }
    }
    Ok(p)
}

/// `a/b/../c` as `a/c`, without touching the file system.
fn lexical(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::ParentDir
                if matches!(out.components().next_back(), Some(Component::Normal(_))) =>
            {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// The pipeline keys a member's stage depends on, through its inputs too
/// (init: the member and the model; md: + the protocol; coarse: + the
/// grid), as written into its manifest, so that `status` can name the keys
/// a stale entry differs in.
pub fn stage_params(p: &Pipeline, m: &Member, stage: &str) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = vec![
        ("init.n".into(), m.n.to_string()),
        ("init.density".into(), p.init.density.to_string()),
        ("init.v0".into(), p.init.v0.to_string()),
        ("init.max_sweeps".into(), p.init.max_sweeps.to_string()),
        ("model.r1".into(), p.model.r1.to_string()),
        ("model.r2".into(), p.model.r2.to_string()),
        ("model.v0_shell".into(), p.model.v0_shell.to_string()),
        ("model.mass".into(), p.model.mass.to_string()),
        ("ensemble.seeds".into(), m.seed.to_string()),
        ("protocol.dt".into(), p.protocol.dt.to_string()),
    ];
    if stage == "init" {
        return v;
    }
    let c = &p.protocol;
    v.extend([
        ("ensemble.mu".into(), m.mu.to_string()),
        ("protocol.t_relax".into(), c.t_relax.to_string()),
        ("protocol.t_end".into(), c.t_end.to_string()),
        (
            "protocol.dt_max".into(),
            c.dt_max.map_or("none".into(), |x| x.to_string()),
        ),
        (
            "protocol.dt_steps_per_contact".into(),
            c.dt_steps_per_contact.to_string(),
        ),
        ("protocol.thermo_every".into(), c.thermo_every.to_string()),
        (
            "protocol.snapshots_per_decade".into(),
            c.snapshots_per_decade.to_string(),
        ),
        (
            "protocol.snapshot_t_min".into(),
            c.snapshot_t_min.to_string(),
        ),
        ("protocol.skin".into(), c.skin.to_string()),
        ("protocol.scheme".into(), c.scheme.clone()),
    ]);
    if stage == "md" {
        return v;
    }
    v.extend([
        (
            "grid.m".into(),
            p.grid.m.map_or("none".into(), |x| x.to_string()),
        ),
        ("grid.cell_side".into(), p.grid.cell_side.to_string()),
    ]);
    v
}

/// The keys whose values differ between `now` and the `param` lines of a
/// manifest: "key: old -> new".
fn changed(now: &[(String, String)], manifest: &str) -> Vec<String> {
    let old: BTreeMap<&str, &str> = manifest
        .lines()
        .filter_map(|l| l.strip_prefix("param "))
        .filter_map(|l| l.split_once('='))
        .collect();
    now.iter()
        .filter_map(|(k, v)| match old.get(k.as_str()) {
            Some(o) if *o != v => Some(format!("{k}: {o} -> {v}")),
            _ => None,
        })
        .collect()
}

/// The line (from 1) where `key` ("section.name") is written in a YAML
/// pipeline file: the section at the start of a line, then the first
/// indented `name:` under it. None when the key is not written (a default).
fn line_of(text: &str, key: &str) -> Option<usize> {
    let (section, name) = key.split_once('.')?;
    let mut inside = false;
    for (k, line) in text.lines().enumerate() {
        let bare = line.trim_end();
        if !line.starts_with(' ') && !line.starts_with('\t') && !bare.is_empty() {
            inside = bare.starts_with(&format!("{section}:"));
            continue;
        }
        if inside && line.trim_start().starts_with(&format!("{name}:")) {
            return Some(k + 1);
        }
    }
    None
}

/// Fewest bootstrap resamplings accepted.
pub const MIN_BOOT: usize = 50;

/// Bytes a member needs at most: the engine's arrays (measured at about 210
/// bytes a particle, 400 with the initial placement beside them) and the
/// correlation's FFT buffers (about 100 bytes a grid cell).
pub fn memory_need(n: usize, m: usize) -> u64 {
    (n as u64)
        .saturating_mul(400)
        .saturating_add((m as u64).saturating_pow(3).saturating_mul(100))
}

/// MemAvailable of /proc/meminfo, where there is one.
pub fn available_memory() -> Option<u64> {
    let text = fs::read_to_string("/proc/meminfo").ok()?;
    let kb: u64 = text
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb * 1024)
}

fn model(p: &Pipeline) -> Model {
    Model {
        r1: p.model.r1,
        r2: p.model.r2,
        v0_shell: p.model.v0_shell,
        mass: p.model.mass,
        mu: 0.0,
    }
}

/// The box sizes of the ensemble: `ensemble.n`, or `init.n` alone.
pub fn sizes(p: &Pipeline) -> Vec<usize> {
    if p.ensemble.n.is_empty() {
        vec![p.init.n]
    } else {
        p.ensemble.n.clone()
    }
}

/// The published results of a pipeline: `<data>/results/<name>/`.
pub fn results_root(p: &Pipeline) -> PathBuf {
    p.data.join("results").join(&p.name)
}

/// Where the results of size `n` are published.
pub fn results_dir(p: &Pipeline, n: usize) -> PathBuf {
    results_dir_at(&results_root(p), p, n)
}

/// [`results_dir`] under another root (the results being built).
pub fn results_dir_at(root: &Path, p: &Pipeline, n: usize) -> PathBuf {
    if sizes(p).len() > 1 {
        root.join(format!("n{n}"))
    } else {
        root.to_path_buf()
    }
}

fn init_params(p: &Pipeline, n: usize, seed: u64) -> InitParams {
    InitParams {
        n,
        density: p.init.density,
        seed,
        v0: p.init.v0,
        min_distance: p.model.r2,
        max_sweeps: p.init.max_sweeps,
        ..InitParams::default()
    }
}

fn protocol(p: &Pipeline, mu: f64) -> Protocol {
    let c = &p.protocol;
    Protocol {
        t_relax: c.t_relax,
        t_end: c.t_end,
        mu,
        dt: c.dt,
        dt_max: c.dt_max,
        dt_steps_per_contact: c.dt_steps_per_contact,
        thermo_every: c.thermo_every,
        snapshots_per_decade: c.snapshots_per_decade,
        snapshot_t_min: c.snapshot_t_min,
        ..Protocol::default()
    }
}

fn md_params(p: &Pipeline) -> Result<MdParams> {
    let mut m = MdParams::new(model(p), p.protocol.dt);
    m.skin = p.protocol.skin;
    m.scheme = Scheme::parse(&p.protocol.scheme)?;
    m.dt_rule = protocol(p, 0.0).dt_rule()?;
    Ok(m)
}

fn sha_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// One ensemble member and the cache keys of its stages.
pub struct Member {
    /// Particles (the `ensemble.n` axis, or `init.n`).
    pub n: usize,
    /// Whether the pipeline has several sizes (the label then names n).
    pub sized: bool,
    pub mu: f64,
    pub seed: u64,
    pub keys: BTreeMap<&'static str, String>,
}

impl Member {
    pub fn label(&self) -> String {
        if self.sized {
            format!("n={} mu={} seed={}", self.n, self.mu, self.seed)
        } else {
            format!("mu={} seed={}", self.mu, self.seed)
        }
    }
}

fn key(stage: &str, params: &str, inputs: &[&str]) -> String {
    sha_hex(format!("{stage}\n{VERSION}\n{params}\n{}", inputs.join("\n")).as_bytes())
}

pub fn members(p: &Pipeline) -> Result<Vec<Member>> {
    let mut out = Vec::new();
    let sized = sizes(p).len() > 1;
    for n in sizes(p) {
        for &mu in &p.ensemble.mu {
            for &seed in &p.ensemble.seeds {
                let mut keys = BTreeMap::new();
                let ki = key(
                    "init",
                    &format!(
                        "{:?} {:?} {}",
                        init_params(p, n, seed),
                        model(p),
                        p.protocol.dt
                    ),
                    &[],
                );
                let km = key(
                    "md",
                    &format!("{:?} {:?}", protocol(p, mu), md_params(p)?),
                    &[&ki],
                );
                let kc = key("coarse", &format!("{:?}", p.grid), &[&km]);
                let kr = key("correlate", cmd_correlate::LENGTHS_SCHEMA, &[&kc]);
                keys.insert("init", ki);
                keys.insert("md", km);
                keys.insert("coarse", kc);
                keys.insert("correlate", kr);
                out.push(Member {
                    n,
                    sized,
                    mu,
                    seed,
                    keys,
                });
            }
        }
    }
    Ok(out)
}

fn scale_key(p: &Pipeline, members: &[&Member]) -> String {
    let inputs: Vec<&str> = members
        .iter()
        .flat_map(|m| [m.keys["md"].as_str(), m.keys["correlate"].as_str()])
        .collect();
    // The tag changes whenever the analysis adds or changes rows.
    key("scale", &format!("scaling/6 {:?}", p.analysis), &inputs)
}

/// The cache under `data/cache/`.
pub struct Cache {
    root: PathBuf,
}

#[derive(Debug, PartialEq)]
pub enum Entry {
    Fresh,
    Missing,
    /// Present but its files do not match the manifest.
    Corrupt(String),
}

impl Cache {
    pub fn new(data: &Path) -> Self {
        Self {
            root: data.join("cache"),
        }
    }

    pub fn dir(&self, stage: &str, key: &str) -> PathBuf {
        self.root.join(stage).join(&key[..24])
    }

    pub fn check(&self, stage: &str, key: &str) -> Entry {
        let dir = self.dir(stage, key);
        let Ok(text) = fs::read_to_string(dir.join("manifest.txt")) else {
            return Entry::Missing;
        };
        if !text.lines().any(|l| l == format!("key {key}")) {
            return Entry::Corrupt("manifest key differs".into());
        }
        let body_end = text.trim_end_matches('\n').rfind('\n').map_or(0, |k| k + 1);
        let (body, last) = text.split_at(body_end);
        if last.trim_end() != format!("end {}", sha_hex(body.as_bytes())) {
            return Entry::Corrupt("manifest incomplete (no valid end marker)".into());
        }
        let listed: Vec<&str> = body
            .lines()
            .filter_map(|l| l.strip_prefix("file "))
            .filter_map(|l| l.rsplit_once(' ').map(|(n, _)| n))
            .collect();
        if let Ok(entries) = fs::read_dir(&dir) {
            for e in entries.filter_map(|e| e.ok()) {
                let name = e.file_name().to_string_lossy().into_owned();
                if name != "manifest.txt"
                    && !name.starts_with('.')
                    && !listed.contains(&name.as_str())
                {
                    return Entry::Corrupt(format!("{name} is not in the manifest"));
                }
            }
        }
        for line in text.lines().filter_map(|l| l.strip_prefix("file ")) {
            let Some((name, hash)) = line.rsplit_once(' ') else {
                return Entry::Corrupt(format!("bad manifest line {line:?}"));
            };
            match fs::read(dir.join(name)) {
                Ok(bytes) if sha_hex(&bytes) == hash => {}
                Ok(_) => return Entry::Corrupt(format!("{name} does not match its hash")),
                Err(_) => return Entry::Corrupt(format!("{name} is missing")),
            }
        }
        Entry::Fresh
    }

    /// Runs `work` in a partial folder (kept between attempts) and commits
    /// it, holding the entry's lock (`<stage>/<key>.lock`): two runs that
    /// need the same entry, of any pipelines, never compute it twice. Unless
    /// `forced`, an entry another run finished while this one waited is
    /// taken as it is. Returns whether this call computed it.
    pub fn compute(
        &self,
        stage: &str,
        key: &str,
        forced: bool,
        params: &[(String, String)],
        work: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<bool> {
        let dir = self.dir(stage, key);
        let _lock = Lock::wait(&dir.with_extension("lock"))?;
        if !forced && self.check(stage, key) == Entry::Fresh {
            return Ok(false);
        }
        let partial = dir.with_extension("partial");
        fs::create_dir_all(&partial)
            .with_context(|| format!("{}: cannot create", partial.display()))?;
        // Temporary files of writes killed before their rename: nobody else
        // works here while we hold the lock.
        for e in fs::read_dir(&partial)?.filter_map(|e| e.ok()) {
            if e.file_name().to_string_lossy().contains(".tmp-") {
                let _ = fs::remove_file(e.path());
            }
        }
        let started = std::time::Instant::now();
        work(&partial)?;
        // Read back by `stage_seconds` (the report's "What was run").
        let mut manifest = format!(
            "key {key}\nstage {stage}\nversion {VERSION}\nseconds {:.3}\n",
            started.elapsed().as_secs_f64()
        );
        for (k, v) in params {
            manifest.push_str(&format!("param {k}={v}\n"));
        }
        let mut names: Vec<String> = fs::read_dir(&partial)?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_file())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != "manifest.txt" && !n.starts_with('.'))
            .collect();
        names.sort();
        for n in names {
            let bytes = fs::read(partial.join(&n))?;
            manifest.push_str(&format!("file {n} {}\n", sha_hex(&bytes)));
        }
        // The end marker carries the hash of all that precedes it: a cut or
        // edited manifest is never complete.
        let end = sha_hex(manifest.as_bytes());
        manifest.push_str(&format!("end {end}\n"));
        grancool_io::atomic_write(&partial.join("manifest.txt"), |mut w| {
            std::io::Write::write_all(&mut w, manifest.as_bytes()).map_err(|e| e.to_string())
        })?;
        if dir.exists() {
            fs::remove_dir_all(&dir)
                .with_context(|| format!("{}: cannot replace", dir.display()))?;
        }
        fs::rename(&partial, &dir).with_context(|| format!("{}: cannot commit", dir.display()))?;
        Ok(true)
    }
}

/// Wall seconds the stage in `dir` took (from its manifest; the last
/// attempt only, for a resumed MD).
pub fn stage_seconds(dir: &Path) -> Option<f64> {
    fs::read_to_string(dir.join("manifest.txt"))
        .ok()?
        .lines()
        .find_map(|l| l.strip_prefix("seconds ")?.parse().ok())
}

/// An OS advisory lock (flock) on a lock file, held while this value
/// lives and released by the kernel when the process ends, however it ends:
/// a lock file left by a killed run is no obstacle and needs no repair.
pub struct Lock {
    _file: fs::File,
}

impl Lock {
    /// Waits until the lock on `path` is free and takes it.
    pub fn wait(path: &Path) -> Result<Self> {
        if let Some(d) = path.parent() {
            fs::create_dir_all(d).with_context(|| format!("{}: cannot create", d.display()))?;
        }
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .with_context(|| format!("{}: cannot open the lock file", path.display()))?;
        file.lock()
            .with_context(|| format!("{}: cannot lock", path.display()))?;
        Ok(Lock { _file: file })
    }
}

/// What `run` should do.
#[derive(Default)]
pub struct RunOpts {
    /// Recompute only this stage, from cached inputs.
    pub stage: Option<String>,
    /// Recompute this stage and everything after it.
    pub force: Option<String>,
    /// Say what would be computed, with estimated times, and compute nothing.
    pub dry_run: bool,
    /// `section.key=value` changes to the file for this run (recorded in
    /// the results' `published.txt`).
    pub sets: Vec<String>,
    /// Compute only the member(s) matching `mu=..,seed=..[,n=..]`; the
    /// ensemble's analysis waits for a run of all members.
    pub only: Option<String>,
    /// Members computed at once, each with its share of the threads.
    pub jobs: usize,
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
                .map(|m| m.label())
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    Ok(picked)
}

fn stage_index(name: &str) -> Result<usize> {
    STAGES
        .iter()
        .position(|s| *s == name)
        .ok_or_else(|| anyhow!("no stage {name:?}; the stages are {}", STAGES.join(", ")))
}

/// Runs the pipeline; returns (stages computed, stages taken from the cache).
pub fn run(path: &Path, opts: &RunOpts, ui: Ui) -> Result<(usize, usize)> {
    let p = load_with(path, &opts.sets)?;
    let only = opts.stage.as_deref().map(stage_index).transpose()?;
    let force_from = opts.force.as_deref().map(stage_index).transpose()?;

    let cache = Cache::new(&p.data);
    let all_members = members(&p)?;
    let members: Vec<&Member> = match &opts.only {
        Some(spec) => select(&all_members, spec)?,
        None => all_members.iter().collect(),
    };
    let (mut computed, mut cached) = (0, 0);
    let md = md_params(&p)?;
    // The stages this run will compute, for the pipeline's progress bar.
    let mut pending: Vec<&str> = Vec::new();
    let mut todo: Vec<(&Member, &str)> = Vec::new();
    for &m in &members {
        for (si, stage) in STAGES[..4].iter().enumerate() {
            let forced = only == Some(si) || force_from.is_some_and(|f| si >= f);
            if only.is_none_or(|o| o == si)
                && (forced || cache.check(stage, &m.keys[stage]) != Entry::Fresh)
            {
                pending.push(stage);
                todo.push((m, stage));
            }
        }
    }
    if opts.dry_run {
        dry_run(&p, &cache, &todo, members.len() * 4 - todo.len(), ui);
        return Ok((0, members.len() * 4 - todo.len()));
    }
    let bar = std::sync::Mutex::new(crate::progress::Pipeline::new(&pending));
    // One member's chain init -> md -> coarse -> correlate: (computed, cached).
    let member_run = |m: &Member,
                      bar: &std::sync::Mutex<crate::progress::Pipeline>|
     -> Result<(usize, usize)> {
        let (mut computed, mut cached) = (0, 0);
        for (si, stage) in STAGES[..4].iter().enumerate() {
            let key = &m.keys[stage];
            let wanted = only.is_none_or(|o| o == si);
            let forced = only == Some(si) || force_from.is_some_and(|f| si >= f);
            let state = cache.check(stage, key);
            if !wanted {
                if only.is_some_and(|o| si < o) && state != Entry::Fresh {
                    bail!(
                        "stage {stage} of {} is not cached: run it first (grancool run {} --stage {stage})",
                        m.label(),
                        path.display()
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
            let prev = |s: &str| cache.dir(s, &m.keys[s]);
            ui.say(format!("{stage} of {} ...", m.label()));
            let token = lock_bar(bar).start(stage, &m.label());
            let params = stage_params(&p, m, stage);
            let did = cache.compute(stage, key, forced, &params, |dir| match *stage {
                "init" => cmd_init::make(
                    &init_params(&p, m.n, m.seed),
                    model(&p),
                    p.protocol.dt,
                    &dir.join("init.parquet"),
                    ui,
                ),
                "md" => {
                    // Killed after md finished and before the commit.
                    if dir.join("md.done").exists() {
                        return Ok(());
                    }
                    let input = prev("init").join("init.parquet");
                    let (p0, base) = grancool_io::read_snapshot(&input)?;
                    let stage = cmd_md::MdStage {
                        input: input.clone(),
                        out: dir.to_path_buf(),
                        proto: protocol(&p, m.mu),
                        params: md,
                        base,
                    };
                    stage.execute(p0, true, p.protocol.checkpoint_secs, None, ui)
                }
                "coarse" => {
                    for snap in sorted_files(&prev("md"), "snap_")? {
                        let name = snap
                            .file_name()
                            .unwrap()
                            .to_string_lossy()
                            .replace("snap_", "grid_");
                        cmd_coarse::coarse_file(
                            &snap,
                            &dir.join(name),
                            p.grid.m,
                            p.grid.cell_side,
                        )?;
                    }
                    Ok(())
                }
                _ => {
                    let mut t = cmd_correlate::Tables::default();
                    for g in sorted_files(&prev("coarse"), "grid_")? {
                        t.add(&cmd_coarse::read_grid(&g)?);
                    }
                    t.write(dir)
                }
            })?;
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
    };
    let jobs = opts.jobs.clamp(1, members.len().max(1));
    if jobs == 1 {
        for &m in &members {
            let (c, k) = member_run(m, &bar)?;
            computed += c;
            cached += k;
        }
    } else {
        // K members at once, each on its own pool with its share of the
        // threads; entry locks keep any two from computing the same entry,
        // and each member's results do not depend on its thread count.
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
                            let (dc, dk) = pool.install(|| member_run(m, &bar))?;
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
    let bar = bar.into_inner().unwrap_or_else(|e| e.into_inner());
    bar.finish();
    if opts.only.is_some() {
        ui.say(
            "--only: the members asked for are computed; the ensemble's analysis runs when the \
             pipeline runs without --only",
        );
        return Ok((computed, cached));
    }
    if only.is_none_or(|o| o == 4) {
        // The results are built under a temporary name and swapped in
        // whole, holding the pipeline's publishing lock: a kill leaves the
        // old complete results or the new ones, never a mix.
        let _publishing = Lock::wait(&p.data.join("cache").join(format!("{}.lock", p.name)))?;
        let root = results_root(&p);
        let building = recover_results(&root)?;
        let mut published = String::new();
        // One analysis per box size.
        for n in sizes(&p) {
            let members: Vec<&Member> = members.iter().copied().filter(|m| m.n == n).collect();
            let key = scale_key(&p, &members);
            let forced = only == Some(4) || force_from.is_some();
            if cache.check("scale", &key) == Entry::Fresh && !forced {
                cached += 1;
            } else {
                let args = cmd_scale::ScaleArgs {
                    input: members
                        .iter()
                        .map(|m| cache.dir("correlate", &m.keys["correlate"]))
                        .collect(),
                    thermo: members
                        .iter()
                        .map(|m| cache.dir("md", &m.keys["md"]).join("thermo.parquet"))
                        .collect(),
                    out: PathBuf::new(),
                    t_min: p.analysis.t_min,
                    t_max: p.analysis.t_max,
                    porod_min: p.analysis.porod_min,
                    porod_max: p.analysis.porod_max,
                    haff_t_max: p.analysis.haff_t_max,
                    n_boot: p.analysis.n_boot,
                };
                for d in &args.input {
                    if !d.join("manifest.txt").exists() {
                        bail!(
                            "stage correlate is not cached for every member: run the pipeline without --stage first"
                        );
                    }
                }
                let did = cache.compute("scale", &key, forced, &[], |dir| {
                    let rows = cmd_scale::analyse(&args)?;
                    cmd_scale::rows_table(&rows).write(&dir.join("scaling.parquet"))?;
                    Ok(())
                })?;
                if did {
                    computed += 1;
                } else {
                    cached += 1;
                }
            }
            let prov = provenance(&p, path, &opts.sets, n);
            publish(
                &cache,
                &members,
                &key,
                &results_dir_at(&building, &p, n),
                &prov,
                ui,
            )?;
            write_frames(
                &p,
                &cache,
                &members,
                &results_dir_at(&building, &p, n),
                &prov,
            )?;
            crate::cmd_report::report(&p, path, n, &building, ui)?;
            published.push_str(&format!("scale n={n} {key}\n"));
        }
        if sizes(&p).len() > 1 {
            crate::cmd_report::sizes_report(&p, &building, ui)?;
        }
        for s in &opts.sets {
            published.push_str(&format!("set {s}\n"));
        }
        grancool_io::atomic_write(&building.join(PUBLISHED), |mut w| {
            std::io::Write::write_all(&mut w, published.as_bytes()).map_err(|e| e.to_string())
        })?;
        swap_results(&building, &root)?;
        ui.say(format!("results in {}", root.display()));
    }
    Ok((computed, cached))
}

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
        for w in STAGES[..4].windows(2) {
            edges.push((
                format!("{} {}", w[0], m.label()),
                format!("{} {}", w[1], m.label()),
            ));
        }
        for s in &STAGES[..4] {
            let st = match cache.check(s, &m.keys[s]) {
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
pub fn gc(pipelines: &[PathBuf], yes: bool) -> Result<Vec<String>> {
    let mut used: BTreeMap<String, std::collections::BTreeSet<String>> = BTreeMap::new();
    let mut data: Option<PathBuf> = None;
    for path in pipelines {
        let p = load(path)?;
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
            for s in &STAGES[..4] {
                used.entry(s.to_string())
                    .or_default()
                    .insert(m.keys[*s][..24].to_string());
            }
        }
        for n in sizes(&p) {
            let group: Vec<&Member> = members.iter().filter(|m| m.n == n).collect();
            used.entry("scale".into())
                .or_default()
                .insert(scale_key(&p, &group)[..24].to_string());
        }
    }
    let Some(data) = data else {
        bail!("give at least one pipeline file");
    };
    let cache = Cache::new(&data);
    let (mut lines, mut total, mut count) = (Vec::new(), 0u64, 0usize);
    for stage in STAGES {
        let Ok(entries) = fs::read_dir(cache.root.join(stage)) else {
            continue;
        };
        let mut dirs: Vec<PathBuf> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect();
        dirs.sort();
        for dir in dirs {
            let name = dir
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned());
            let key = name.trim_end_matches(".partial");
            if used.get(stage).is_some_and(|u| u.contains(key)) {
                continue;
            }
            let bytes: u64 = fs::read_dir(&dir)
                .map(|d| {
                    d.filter_map(|e| e.ok())
                        .filter_map(|e| e.metadata().ok())
                        .map(|m| m.len())
                        .sum()
                })
                .unwrap_or(0);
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
    Ok(lines)
}

/// Prints what a run would compute, with times estimated from the md
/// entries already in the cache (particle-steps per second of each, from
/// its manifest's seconds and its thermo table) or, with none, from 1e8
/// particle-steps/s (the order measured on a 2-core machine).
fn dry_run(p: &Pipeline, cache: &Cache, todo: &[(&Member, &str)], fresh: usize, ui: Ui) {
    let mut rates = Vec::new();
    if let Ok(entries) = fs::read_dir(cache.root.join("md")) {
        for e in entries.filter_map(|e| e.ok()) {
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
    let (rate, basis) = if rates.is_empty() {
        (1e8, "an assumed 1e8 particle-steps/s".to_string())
    } else {
        let r = rates.iter().sum::<f64>() / rates.len() as f64;
        (
            r,
            format!(
                "{r:.3e} particle-steps/s, the mean of {} cached md runs",
                rates.len()
            ),
        )
    };
    let mut total = 0.0;
    for (m, stage) in todo {
        let proto = protocol(p, m.mu);
        // The adaptive step takes fewer steps: 0.38 of the base steps was
        // measured for a cooling to t = 300 (README, "Time step").
        let steps = proto.n_total() as f64 * if proto.dt_max.is_some() { 0.38 } else { 1.0 };
        let secs = match *stage {
            "md" => m.n as f64 * steps / rate,
            "init" => 6.5e-5 * m.n as f64,
            _ => 1.0,
        };
        total += secs;
        ui.say(format!(
            "would compute {stage} of {} (about {:.0} s)",
            m.label(),
            secs.max(1.0)
        ));
    }
    ui.say(format!(
        "dry run: {} stages to compute, {fresh} cached; about {:.0} s in all at {basis}, then the \
         analysis, publishing and report",
        todo.len(),
        total
    ));
}

/// The pipeline's progress bar, even if a worker panicked holding it.
fn lock_bar(
    bar: &std::sync::Mutex<crate::progress::Pipeline>,
) -> std::sync::MutexGuard<'_, crate::progress::Pipeline> {
    bar.lock().unwrap_or_else(|e| e.into_inner())
}

/// Written last into a results folder: the scale entries it was made from
/// (what `status` compares with the pipeline's current keys).
const PUBLISHED: &str = "published.txt";

fn sibling(root: &Path, tag: &str) -> PathBuf {
    let name = root
        .file_name()
        .map_or("results".into(), |n| n.to_string_lossy().into_owned());
    root.with_file_name(format!(".{name}.{tag}"))
}

/// Undoes what a killed publish left (call holding the publishing lock):
/// restores the old results if the swap was cut between its two renames,
/// removes half-built folders. Returns a fresh, empty folder to build in.
fn recover_results(root: &Path) -> Result<PathBuf> {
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
fn swap_results(building: &Path, root: &Path) -> Result<()> {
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

pub fn sorted_files(dir: &Path, prefix: &str) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list", dir.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(prefix))
                && p.extension().is_some_and(|e| e == "parquet")
        })
        .collect();
    v.sort();
    Ok(v)
}

/// Concatenates the members' tables into `out` (`results_dir`).
/// Stacks the members' tables of `name` into one: every part must have the
/// first's columns, in order and of the same types (a mismatch is an error,
/// never a dropped column); the metadata every part shares is kept, and the
/// run's provenance added.
fn concat_tables(name: &str, parts: Vec<Table>, prov: &BTreeMap<String, String>) -> Result<Table> {
    let mut it = parts.into_iter();
    let Some(mut t) = it.next() else {
        bail!("{name}: no member to publish");
    };
    t.source = None;
    for (k, part) in it.enumerate() {
        let names = |t: &Table| {
            t.columns
                .iter()
                .map(|(n, c)| format!("{n}:{}", c.type_name()))
                .collect::<Vec<_>>()
        };
        if names(&t) != names(&part) {
            bail!(
                "{name}: member {} has the columns {:?}, the first {:?}; the members must share \
                 one schema",
                k + 2,
                names(&part),
                names(&t)
            );
        }
        t.meta.retain(|key, v| part.meta.get(key) == Some(v));
        for ((_, a), (_, b)) in t.columns.iter_mut().zip(part.columns) {
            match (a, b) {
                (Column::F64(a), Column::F64(b)) => a.extend(b),
                (Column::U32(a), Column::U32(b)) => a.extend(b),
                (Column::U64(a), Column::U64(b)) => a.extend(b),
                (Column::I64(a), Column::I64(b)) => a.extend(b),
                (Column::Str(a), Column::Str(b)) => a.extend(b),
                _ => unreachable!("types checked above"),
            }
        }
    }
    for (k, v) in prov {
        t.meta.insert(k.clone(), v.clone());
    }
    Ok(t)
}

/// `frames.parquet` (`frames/1`): one row per snapshot of every member:
/// `mu seed n index t step file` (the cached snapshot file), in order.
fn write_frames(
    p: &Pipeline,
    cache: &Cache,
    members: &[&Member],
    out: &Path,
    prov: &BTreeMap<String, String>,
) -> Result<()> {
    let (mut mu, mut seed, mut n, mut index, mut t, mut step, mut file) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    for m in members {
        let proto = protocol(p, m.mu);
        let sched = proto.snapshot_steps();
        for f in sorted_files(&cache.dir("md", &m.keys["md"]), "snap_")? {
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
            file.push(f.display().to_string());
        }
    }
    let mut tab = Table::new()
        .with("mu", Column::F64(mu))
        .with("seed", Column::U64(seed))
        .with("n", Column::U64(n))
        .with("index", Column::U64(index))
        .with("t", Column::F64(t))
        .with("step", Column::U64(step))
        .with("file", Column::Str(file));
    tab.set_meta("grancool.schema", "frames/1");
    for (k, v) in prov {
        tab.set_meta(k, v);
    }
    tab.write(&out.join("frames.parquet"))?;
    Ok(())
}

/// What every published table records of the run that made it.
fn provenance(p: &Pipeline, path: &Path, sets: &[String], n: usize) -> BTreeMap<String, String> {
    let text = fs::read_to_string(path).unwrap_or_default();
    let text = sets.iter().fold(text, |t, s| apply_set(&t, s).unwrap_or(t));
    let list = |v: Vec<String>| format!("[{}]", v.join(", "));
    BTreeMap::from([
        ("provenance.grancool_version".into(), VERSION.to_string()),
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
        ("provenance.dt".into(), p.protocol.dt.to_string()),
        (
            "provenance.dt_max".into(),
            p.protocol.dt_max.map_or("none".into(), |x| x.to_string()),
        ),
        (
            "provenance.mu".into(),
            list(p.ensemble.mu.iter().map(|x| x.to_string()).collect()),
        ),
        (
            "provenance.seeds".into(),
            list(p.ensemble.seeds.iter().map(|x| x.to_string()).collect()),
        ),
    ])
}

/// Concatenates the members' tables into `out` (`results_dir`), each with
/// the provenance `prov`.
fn publish(
    cache: &Cache,
    members: &[&Member],
    scale_key: &str,
    out: &Path,
    prov: &BTreeMap<String, String>,
    ui: Ui,
) -> Result<()> {
    let out = out.to_path_buf();
    let concat = |name: &str, parts: Vec<Table>| concat_tables(name, parts, prov);
    for name in ["lengths", "correlation", "structure"] {
        let parts = members
            .iter()
            .map(|m| {
                Table::read(
                    &cache
                        .dir("correlate", &m.keys["correlate"])
                        .join(format!("{name}.parquet")),
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        concat(name, parts)?.write(&out.join(format!("{name}.parquet")))?;
    }
    let mut parts = Vec::new();
    for m in members {
        let mut t = Table::read(&cache.dir("md", &m.keys["md"]).join("thermo.parquet"))?;
        let n = t.n_rows();
        t.columns
            .insert(0, ("seed".into(), Column::U64(vec![m.seed; n])));
        t.columns
            .insert(0, ("mu".into(), Column::F64(vec![m.mu; n])));
        parts.push(t);
    }
    concat("thermo", parts)?.write(&out.join("thermo.parquet"))?;
    // Means and errors across runs, by polars.
    let frame = |n: &str| -> Result<_> {
        let t = Table::read(&out.join(format!("{n}.parquet")))?;
        grancool_ensemble::to_frame(&t).map_err(|e| anyhow!("{n}: {e}"))
    };
    let write = |df: polars::prelude::PolarsResult<polars::prelude::DataFrame>,
                 n: &str,
                 schema: &str|
     -> Result<()> {
        let mut t = grancool_ensemble::from_frame(&df.map_err(|e| anyhow!("{n}: {e}"))?)
            .map_err(|e| anyhow!("{n}: {e}"))?;
        t.set_meta("grancool.schema", schema);
        for (k, v) in prov {
            t.set_meta(k, v);
        }
        t.write(&out.join(format!("{n}.parquet")))?;
        Ok(())
    };
    write(
        grancool_ensemble::aggregate_lengths(&frame("lengths")?),
        "lengths_mean",
        "lengths_mean/1",
    )?;
    write(
        grancool_ensemble::aggregate_curves(&frame("correlation")?, "r", "c"),
        "correlation_mean",
        "corr_mean/1",
    )?;
    write(
        grancool_ensemble::aggregate_curves(&frame("structure")?, "k", "s"),
        "structure_mean",
        "struct_mean/1",
    )?;
    let mut scaling = Table::read(&cache.dir("scale", scale_key).join("scaling.parquet"))?;
    scaling.source = None;
    for (k, v) in prov {
        scaling.set_meta(k, v);
    }
    scaling.write(&out.join("scaling.parquet"))?;
    let rows = read_rows(&scaling)?;
    if !ui.quiet {
        crate::out(&cmd_scale::summary(&rows));
    }
    Ok(())
}

/// The result tables of a pipeline as named polars frames, for `query`.
/// `n` picks a box size of a pipeline with several (`ensemble.n`).
pub fn result_frames(
    p: &Pipeline,
    n: Option<usize>,
) -> Result<Vec<(String, polars::prelude::DataFrame)>> {
    let all = sizes(p);
    let n = match n {
        Some(n) if all.contains(&n) => n,
        Some(n) => bail!(
            "--n {n}: the pipeline's sizes are {}",
            all.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        None if all.len() == 1 => all[0],
        None => bail!(
            "the pipeline has several box sizes ({}): pick one with --n",
            all.iter()
                .map(|v| v.to_string())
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
        let t = Table::read(&path)?;
        out.push((
            n.to_string(),
            grancool_ensemble::to_frame(&t).map_err(|e| anyhow!("{}: {e}", path.display()))?,
        ));
    }
    Ok(out)
}

pub fn read_rows(t: &grancool_io::Table) -> Result<Vec<cmd_scale::Row>> {
    let (q, mu, v, e, lo, hi, me, no, nr) = (
        t.str("quantity")?,
        t.f64("mu")?,
        t.f64("value")?,
        t.f64("error")?,
        t.f64("window_lo")?,
        t.f64("window_hi")?,
        t.str("method")?,
        t.str("note")?,
        t.u64("n_runs")?,
    );
    Ok((0..t.n_rows())
        .map(|k| cmd_scale::Row {
            quantity: q[k].clone(),
            mu: mu[k],
            value: v[k],
            error: e[k],
            window: (lo[k], hi[k]),
            method: me[k].clone(),
            note: no[k].clone(),
            n_runs: nr[k] as usize,
        })
        .collect())
}

/// Every stage of every member: fresh, corrupt or missing.
/// The manifest of the newest committed entry of `stage` made for the same
/// seed and size as `m` (or, with none, of any), to compare parameters with.
fn nearest_entry(cache: &Cache, stage: &str, m: &Member) -> Option<String> {
    let mut found: Vec<(std::time::SystemTime, bool, String)> = Vec::new();
    for e in fs::read_dir(cache.root.join(stage))
        .ok()?
        .filter_map(|e| e.ok())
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
}

impl StatusRow {
    /// Whether a run would compute this.
    pub fn pending(&self) -> bool {
        self.state != "fresh"
    }

    pub fn text(&self) -> String {
        format!(
            "{:<22} {:<10} {} [{}]",
            self.who, self.stage, self.state, self.key
        )
    }

    pub fn json(&self) -> String {
        let q = |s: &str| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""));
        format!(
            "{{\"who\": {}, \"stage\": {}, \"state\": {}, \"key\": {}, \"pending\": {}}}",
            q(&self.who),
            q(&self.stage),
            q(&self.state),
            q(&self.key),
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
        for stage in &STAGES[..4] {
            let key = &m.keys[stage];
            let s = match cache.check(stage, key) {
                Entry::Fresh => "fresh".to_string(),
                Entry::Missing => {
                    let partial = cache.dir(stage, key).with_extension("partial");
                    let now = stage_params(&p, m, stage);
                    if partial.exists() {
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
            });
        }
    }
    let sized = sizes(&p).len() > 1;
    let mut expected = String::new();
    for n in sizes(&p) {
        let group: Vec<&Member> = members.iter().filter(|m| m.n == n).collect();
        let key = scale_key(&p, &group);
        let s = match cache.check("scale", &key) {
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
        });
        expected.push_str(&format!("scale n={n} {key}\n"));
    }
    // The published results and report: made from the current entries?
    let root = results_root(&p);
    let s = match fs::read_to_string(root.join(PUBLISHED)) {
        Ok(text) if text == expected => "fresh".to_string(),
        Ok(_) => "stale (published from other entries: run the pipeline)".to_string(),
        Err(_) => "missing".to_string(),
    };
    lines.push(StatusRow {
        who: "results".into(),
        stage: "publish".into(),
        state: s,
        key: root.display().to_string(),
    });
    Ok(lines)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concatenation_refuses_mismatched_columns_and_keeps_shared_metadata() {
        let part = |c: Column, tag: &str| {
            let mut t = Table::new().with("t", Column::F64(vec![1.0])).with("x", c);
            t.set_meta("grancool.schema", "x/1");
            t.set_meta("tag", tag);
            t
        };
        let prov = BTreeMap::from([("provenance.n".to_string(), "5".to_string())]);
        let ok = concat_tables(
            "x",
            vec![
                part(Column::F64(vec![2.0]), "a"),
                part(Column::F64(vec![3.0]), "b"),
            ],
            &prov,
        )
        .unwrap();
        assert_eq!(ok.f64("x").unwrap(), &[2.0, 3.0]);
        assert_eq!(ok.meta_str("grancool.schema").unwrap(), "x/1");
        assert!(
            !ok.meta.contains_key("tag"),
            "a key the parts disagree on is dropped"
        );
        assert_eq!(ok.meta_str("provenance.n").unwrap(), "5");
        let err = concat_tables(
            "x",
            vec![
                part(Column::F64(vec![2.0]), "a"),
                part(Column::U64(vec![3]), "a"),
            ],
            &prov,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("x:") && err.contains("one schema"), "{err}");
    }

    #[test]
    fn set_replaces_adds_and_refuses() {
        let text = "name: a\nprotocol:\n  t_end: 3\n";
        assert!(
            apply_set(text, "protocol.t_end=400")
                .unwrap()
                .contains("  t_end: 400\n")
        );
        assert!(
            apply_set(text, "protocol.dt=0.001")
                .unwrap()
                .contains("protocol:\n  dt: 0.001\n")
        );
        assert!(
            apply_set(text, "grid.m=32")
                .unwrap()
                .ends_with("grid:\n  m: 32\n")
        );
        assert!(apply_set(text, "t_end=4").is_err());
        assert!(apply_set(text, "protocol.t_end").is_err());
    }
}
