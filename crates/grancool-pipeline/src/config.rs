//! The pipeline file: its sections, their defaults (taken from the stage
//! crates, so each default lives in one place) and the validation that
//! names the file, the line and the key of every problem. Every key and
//! its default: docs/pipeline.md.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use grancool_core::Model;
use grancool_init::InitParams;
use grancool_md::{EngineMode, MdParams, Protocol, Scheme};
use grancool_scaling::ensemble::AnalysisParams;
use serde::{Deserialize, Serialize};

fn d_density() -> f64 {
    InitParams::default().density
}
fn d_v0() -> f64 {
    InitParams::default().v0
}
fn d_sweeps() -> usize {
    InitParams::default().max_sweeps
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
#[derive(Debug, Deserialize, Serialize)]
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
    /// Where the members are computed (`grancool run --executor`).
    #[serde(default)]
    pub executor: ExecutorCfg,
}

#[derive(Debug, Deserialize, Serialize)]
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

#[derive(Debug, Deserialize, Serialize)]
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

#[derive(Debug, Deserialize, Serialize)]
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

#[derive(Debug, Deserialize, Serialize)]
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
    /// The integrator: stepped, event or auto.
    pub engine: String,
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
            skin: MdParams::new(Model::default(), p.dt).skin,
            scheme: MdParams::new(Model::default(), p.dt).scheme.name().into(),
            engine: "auto".into(),
            checkpoint_secs: 60.0,
        }
    }
}

#[derive(Debug, Deserialize, Serialize)]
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

#[derive(Debug, Deserialize, Serialize)]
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
        let a = AnalysisParams::default();
        Self {
            t_min: a.t_min,
            t_max: a.t_max,
            porod_min: a.porod_min,
            porod_max: a.porod_max,
            haff_t_max: a.haff_t_max,
            n_boot: a.n_boot,
        }
    }
}

impl Pipeline {
    /// The analysis's parameters: the file's `analysis` section, the
    /// other constants at their defaults.
    pub fn analysis_params(&self) -> AnalysisParams {
        let a = &self.analysis;
        AnalysisParams {
            t_min: a.t_min,
            t_max: a.t_max,
            porod_min: a.porod_min,
            porod_max: a.porod_max,
            haff_t_max: a.haff_t_max,
            n_boot: a.n_boot,
            ..AnalysisParams::default()
        }
    }
}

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
    let mut p: Pipeline = match crate::paramfile::parse(path, &text) {
        Ok(p) => p,
        Err(e) if !sets.is_empty() => return Err(blame_set(path, sets, e)),
        Err(e) => return Err(e),
    };
    // Paths in a pipeline file are relative to the file, not to the
    // working directory: the same file means the same data from anywhere.
    if p.data.is_relative() {
        let base = path.parent().filter(|d| !d.as_os_str().is_empty());
        p.data = base.map_or(p.data.clone(), |d| lexical(&d.join(&p.data)));
    }
    // A key given by --set is named by its --set, not by a line of the
    // edited text (which is not the file's).
    let set_of = |key: &str| {
        sets.iter()
            .find(|s| s.split_once('=').is_some_and(|(k, _)| k.trim() == key))
    };
    let bad = |key: &str, e: String| match (set_of(key), line_of(&text, key)) {
        (Some(s), _) => anyhow!("{}: `--set {s}`: `{key}`: {e}", path.display()),
        (None, Some(l)) => anyhow!("{}: line {l}: `{key}`: {e}", path.display()),
        (None, None) => anyhow!("{}: `{key}`: {e}", path.display()),
    };
    if p.name.len() > MAX_NAME {
        return Err(bad(
            "name",
            format!(
                "{} characters; at most {MAX_NAME} (it names folders and lock files)",
                p.name.len()
            ),
        ));
    }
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
    if p.init.v0 <= 0.0 {
        return Err(bad(
            "init.v0",
            format!(
                "{}: a gas at rest never collides; give a speed > 0",
                p.init.v0
            ),
        ));
    }
    for &n in &p.ensemble.n {
        init_params(&p, n, 1)
            .validate()
            .map_err(|e| bad("ensemble.n", format!("n = {n}: {}", e.problem)))?;
    }
    protocol(&p)
        .validate()
        .map_err(|e| bad(&format!("protocol.{}", e.field), e.problem))?;
    Scheme::parse(&p.protocol.scheme).map_err(|e| bad("protocol.scheme", e.problem))?;
    EngineMode::parse(&p.protocol.engine).map_err(|e| bad("protocol.engine", e.problem))?;
    for &mu in &p.ensemble.mu {
        md_params(&p, mu)?.validate().map_err(|e| {
            // mu is the ensemble's key, the others the protocol's.
            let k = if e.field == "mu" {
                "ensemble.mu".to_string()
            } else {
                format!("protocol.{}", e.field)
            };
            bad(&k, e.problem)
        })?;
    }
    if let Some(m) = p.grid.m
        && m < MIN_GRID
    {
        return Err(bad(
            "grid.m",
            format!("{m} cells a side; at least {MIN_GRID} (a correlation length needs cells)"),
        ));
    }
    grancool_core::validate_positive("cell_side", p.grid.cell_side)
        .map_err(|e| bad("grid.cell_side", e.problem))?;

    p.analysis_params()
        .validate()
        .map_err(|e| bad(&format!("analysis.{}", e.field), e.problem))?;
    if p.analysis.t_min >= p.protocol.t_end {
        return Err(bad(
            "analysis.t_min",
            format!(
                "{} leaves no snapshot in the fit window: the run ends at protocol.t_end = {}",
                p.analysis.t_min, p.protocol.t_end
            ),
        ));
    }
    if let Some(t_max) = p.analysis.t_max
        && t_max > p.protocol.t_end
    {
        return Err(bad(
            "analysis.t_max",
            format!(
                "{t_max} lies beyond the run's end, protocol.t_end = {}",
                p.protocol.t_end
            ),
        ));
    }
    let ck = p.protocol.checkpoint_secs;
    if !(ck.is_finite() && ck >= MIN_CHECKPOINT_SECS) {
        return Err(bad(
            "protocol.checkpoint_secs",
            format!(
                "{ck} must be a finite number of seconds, at least {MIN_CHECKPOINT_SECS} (each \
                 checkpoint writes the whole state)"
            ),
        ));
    }
    // The growth fit needs snapshots in its window.
    let proto = protocol(&p);
    let t_hi = p.analysis.t_max.unwrap_or(p.protocol.t_end);
    let in_window = proto
        .snapshot_steps()
        .iter()
        .map(|&s| proto.time_of(s))
        .filter(|&t| t >= p.analysis.t_min && t <= t_hi && t > 0.0)
        .count();
    if in_window < 3 {
        return Err(bad(
            "protocol.snapshots_per_decade",
            format!(
                "{} a decade from protocol.snapshot_t_min = {} leave {in_window} snapshots in \
                 the fit window t = {}..{t_hi}; the growth fit needs at least 3",
                p.protocol.snapshots_per_decade, p.protocol.snapshot_t_min, p.analysis.t_min
            ),
        ));
    }
    // The cooling law needs thermo rows in its window.
    let rows = p.analysis.haff_t_max.min(p.protocol.t_end)
        / (p.protocol.dt * p.protocol.thermo_every as f64);
    if rows < MIN_HAFF_ROWS {
        return Err(bad(
            "protocol.thermo_every",
            format!(
                "{} steps of dt = {} leave {rows:.1} thermo rows in the Haff fit window t = \
                 0..{}; it needs at least {MIN_HAFF_ROWS}",
                p.protocol.thermo_every,
                p.protocol.dt,
                p.analysis.haff_t_max.min(p.protocol.t_end)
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
        if m < MIN_GRID {
            return Err(bad(
                "grid.cell_side",
                format!(
                    "{} gives a {m}³ grid in the box of side {l:.3} (N = {n}); at least \
                     {MIN_GRID} cells a side",
                    p.grid.cell_side
                ),
            ));
        }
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

/// A pipeline file that parses on its own but not with the `--set`s: the
/// first `--set` that breaks it, with the parser's complaint and no line
/// of the edited text (which is not the file's).
fn blame_set(path: &Path, sets: &[String], e: anyhow::Error) -> anyhow::Error {
    let Ok(mut text) = fs::read_to_string(path) else {
        return e;
    };
    if crate::paramfile::parse::<Pipeline>(path, &text).is_err() {
        return e;
    }
    for s in sets {
        let Ok(next) = apply_set(&text, s) else {
            return e;
        };
        if let Err(err) = crate::paramfile::parse::<Pipeline>(path, &next) {
            // The parser's first line, without the file and the position.
            let msg = err.to_string();
            let first = msg.lines().next().unwrap_or_default();
            let first = first
                .strip_prefix(&format!("{}: ", path.display()))
                .unwrap_or(first);
            let first = match first.split_once(": ") {
                Some((at, rest)) if at.starts_with("line ") => rest,
                _ => first,
            };
            return anyhow!("{}: `--set {s}`: {first}", path.display());
        }
        text = next;
    }
    e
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
pub use grancool_scaling::ensemble::MIN_BOOT;

/// Checkpoints more often than this would make md write more than compute.
pub const MIN_CHECKPOINT_SECS: f64 = 0.05;

/// The Haff fit needs at least this many thermo rows in its window.
const MIN_HAFF_ROWS: f64 = 10.0;

/// The longest pipeline name: it names folders and lock files.
const MAX_NAME: usize = 100;

/// The smallest grid: fewer cells per side leave no correlation length.
pub const MIN_GRID: usize = 4;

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

pub fn model(p: &Pipeline) -> Model {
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
pub fn init_params(p: &Pipeline, n: usize, seed: u64) -> InitParams {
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

/// The relax-then-cool schedule of every member.
pub fn protocol(p: &Pipeline) -> Protocol {
    let c = &p.protocol;
    Protocol {
        t_relax: c.t_relax,
        t_end: c.t_end,
        dt: c.dt,
        dt_max: c.dt_max,
        dt_steps_per_contact: c.dt_steps_per_contact,
        thermo_every: c.thermo_every,
        snapshots_per_decade: c.snapshots_per_decade,
        snapshot_t_min: c.snapshot_t_min,
        ..Protocol::default()
    }
}

/// The engine's parameters of a member with friction `mu`: its cooling
/// model is the one home of mu.
pub fn md_params(p: &Pipeline, mu: f64) -> Result<MdParams> {
    let mut model = model(p);
    model.mu = mu;
    let mut m = MdParams::new(model, p.protocol.dt);
    m.skin = p.protocol.skin;
    m.scheme = Scheme::parse(&p.protocol.scheme)?;
    m.engine = EngineMode::parse(&p.protocol.engine)?;
    m.dt_rule = protocol(p).dt_rule()?;
    Ok(m)
}

/// Which executor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorKind {
    #[default]
    Local,
    Slurm,
}

impl ExecutorKind {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "local" => Ok(ExecutorKind::Local),
            "slurm" => Ok(ExecutorKind::Slurm),
            other => bail!("no executor {other:?}; the executors are local, slurm"),
        }
    }
}

/// The pipeline file's `executor` section (docs/pipeline.md).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutorCfg {
    /// `local` or `slurm` (`grancool run --executor` wins).
    pub kind: ExecutorKind,
    /// Local: members computed at once (`--jobs` wins).
    pub jobs: usize,
    /// Slurm: the partition (None: the cluster's default).
    pub partition: Option<String>,
    /// Slurm: each task's time limit, as sbatch takes it ("02:00:00").
    pub time: Option<String>,
    /// Slurm: CPUs of each task (the threads of its MD).
    pub cpus_per_task: usize,
    /// Slurm: memory of each task, as sbatch takes it ("4G").
    pub mem: Option<String>,
    /// Slurm: members computed one after another by each array task.
    pub members_per_task: usize,
    /// Slurm: seconds before the time limit at which a task is told to
    /// checkpoint and stop (SIGUSR1); 0 sends nothing.
    pub signal_secs: u64,
    /// Slurm: more sbatch arguments, for every job (`--account=x`).
    pub sbatch_args: Vec<String>,
}

impl Default for ExecutorCfg {
    fn default() -> Self {
        Self {
            kind: ExecutorKind::Local,
            jobs: 1,
            partition: None,
            time: None,
            cpus_per_task: 1,
            mem: None,
            members_per_task: 1,
            signal_secs: 120,
            sbatch_args: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bad_pipeline_corpus_is_refused_by_load_naming_key_value_and_range() {
        // tests/corpus/bad-pipelines.txt at the config level: each file is
        // refused by load itself, before anything is planned or computed,
        // with every fragment its case names.
        let corpus = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/corpus/bad-pipelines.txt"),
        )
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("bad.yaml");
        let mut cases = 0;
        for case in corpus.split("\n=== ").skip(1) {
            let (needles, yaml) = case.split_once('\n').unwrap();
            fs::write(&file, format!("{yaml}\n")).unwrap();
            let err = match load(&file) {
                Ok(_) => panic!("accepted:\n{yaml}"),
                Err(e) => format!("{e:#}"),
            };
            for n in needles.split(" | ") {
                assert!(err.contains(n), "{yaml:?}: {err:?} lacks {n:?}");
            }
            cases += 1;
        }
        assert!(cases >= 36, "{cases} cases");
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
