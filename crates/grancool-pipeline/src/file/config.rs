//! The pipeline file: its sections, their defaults (taken from the stage
//! crates, so each default lives in one place) and the validation that
//! names the file, the line and the key of every problem. Every key and
//! its default: docs/pipeline.md.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use grancool_coarse::GridParams;
use grancool_core::Model;
use grancool_init::InitParams;
use grancool_md::Protocol;
use grancool_scaling::analysis::AnalysisParams;
use serde::{Deserialize, Serialize};

use crate::file::params::with_fields;

fn d_data() -> PathBuf {
    "data".into()
}

/// The pipeline file. Each section is its stage's own parameter struct,
/// which holds the keys, their defaults and their validation; every key
/// and its default: docs/pipeline.md.
#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Pipeline {
    pub name: String,
    /// The model less μ (the ensemble's axis).
    #[serde(default)]
    pub model: Model,
    /// The init stage's parameters; `n` must be written (it has no
    /// default here), the seed is the ensemble's.
    pub init: InitParams,
    pub ensemble: EnsembleCfg,
    /// The md stage's parameters: schedule, step, engine.
    #[serde(default)]
    pub protocol: Protocol,
    #[serde(default)]
    pub grid: GridParams,
    #[serde(default)]
    pub analysis: AnalysisParams,
    /// Root of the cache and the results.
    #[serde(default = "d_data")]
    pub data: PathBuf,
    /// Where the members are computed (`grancool run --executor`).
    #[serde(default)]
    pub executor: ExecutorCfg,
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

/// Reads and validates a pipeline file; errors name the file, line and key.
pub fn load(path: &Path) -> Result<Pipeline> {
    load_with(path, &[])
}

/// The sections a `--set` may change: the pipeline file's.
const SECTIONS: [&str; 7] = [
    "model", "init", "ensemble", "protocol", "grid", "analysis", "executor",
];

/// `--set section.key=value` applied to the typed section: the value is
/// YAML, read through the section's own types (`protocol.t_end=400`,
/// `ensemble.seeds=[1, 2, 3]`).
pub(crate) fn apply_set(p: &mut Pipeline, set: &str) -> Result<()> {
    let (key, value) = set
        .split_once('=')
        .with_context(|| format!("--set {set:?}: write section.key=value"))?;
    let (key, value) = (key.trim(), value.trim());
    let Some((section, name)) = key.split_once('.') else {
        bail!("--set {set:?}: the key is section.name (protocol.t_end, ensemble.mu, ...)");
    };
    let one = [(name.to_string(), value.to_string())];
    let fail = |e: crate::file::params::SetError| {
        anyhow!("`--set {set}`: `{section}.{}`: {}", e.field, e.problem)
    };
    match section {
        "model" => p.model = with_fields(&p.model, &one).map_err(fail)?,
        "init" => p.init = with_fields(&p.init, &one).map_err(fail)?,
        "ensemble" => p.ensemble = with_fields(&p.ensemble, &one).map_err(fail)?,
        "protocol" => p.protocol = with_fields(&p.protocol, &one).map_err(fail)?,
        "grid" => p.grid = with_fields(&p.grid, &one).map_err(fail)?,
        "analysis" => p.analysis = with_fields(&p.analysis, &one).map_err(fail)?,
        "executor" => p.executor = with_fields(&p.executor, &one).map_err(fail)?,
        other => bail!(
            "`--set {set}`: no section {other:?}; the sections are {}",
            SECTIONS.join(", ")
        ),
    }
    Ok(())
}

/// Whether the file writes `init.n` (the one key without a default).
fn writes_init_n(text: &str) -> bool {
    #[derive(Deserialize)]
    struct File {
        init: Init,
    }
    #[derive(Deserialize)]
    struct Init {
        n: Option<serde::de::IgnoredAny>,
    }
    crate::file::params::from_yaml::<File>(text).is_ok_and(|f| f.init.n.is_some())
}

/// A base step longer than a quarter of a head-on contact's turn at the
/// start cannot integrate it (the other checks would blame their keys).
fn step_too_long(p: &Pipeline) -> Option<String> {
    let e0 = p.model.mass * p.init.v0 * p.init.v0;
    let turn = std::f64::consts::PI / grancool_md::timestep::omega_at(&p.model, e0);
    (p.protocol.dt > 0.25 * turn).then(|| {
        format!(
            "{} is longer than a quarter of a head-on contact's turn at the initial speed \
             (π/ω = {turn:.4} at v0 = {:.3}): at most {:.5}; the paper's is 0.0005",
            p.protocol.dt,
            p.init.v0,
            0.25 * turn
        )
    })
}

/// Whether runs past `grancool_md::MAX_STEPS` base steps are allowed (the
/// CLI's `--allow-long-runs`, for the whole process).
static ALLOW_LONG_RUNS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

pub fn set_allow_long_runs(allow: bool) {
    ALLOW_LONG_RUNS.store(allow, std::sync::atomic::Ordering::Relaxed);
}

pub fn allow_long_runs() -> bool {
    ALLOW_LONG_RUNS.load(std::sync::atomic::Ordering::Relaxed)
}

/// The largest pipeline or parameter file read (a real one is a few
/// kilobytes; a FIFO or device is refused before it is opened).
pub(crate) const MAX_YAML_BYTES: u64 = 1 << 20;

/// [`load`] with `--set` changes applied to the typed pipeline.
pub fn load_with(path: &Path, sets: &[String]) -> Result<Pipeline> {
    let text = grancool_io::read_regular(path, MAX_YAML_BYTES)?;
    let mut p: Pipeline = crate::file::paramfile::parse(path, &text)?;
    if !writes_init_n(&text) && !sets.iter().any(|s| s.trim_start().starts_with("init.n=")) {
        bail!(
            "{}: `init.n`: give the number of particles (it has no default)",
            path.display()
        );
    }
    for s in sets {
        apply_set(&mut p, s).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    }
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
    // A run with --set is an experiment of its own: its results, report
    // and entries' maker are the variant's (`name@key=value,...`), never
    // the baseline's.
    if !sets.is_empty() {
        p.name = variant_name(&p.name, sets);
    }
    check_ensemble(&p, &bad)?;
    check_parameters(&p, &bad)?;
    check_schedule(&p, &bad)?;
    check_sizes(&p, &bad)?;
    Ok(p)
}

/// An error naming the key (and its line or its `--set`).
type Bad<'a> = dyn Fn(&str, String) -> anyhow::Error + 'a;

/// The ensemble's lists: not empty, no value twice.
fn check_ensemble(p: &Pipeline, bad: &Bad<'_>) -> Result<()> {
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
    Ok(())
}

/// Each section's own ranges: model, init, protocol, μ, grid.
fn check_parameters(p: &Pipeline, bad: &Bad<'_>) -> Result<()> {
    p.model
        .validate()
        .map_err(|e| bad(&format!("model.{}", e.field), e.problem))?;
    init_params(p, p.init.n, 1)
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
        init_params(p, n, 1)
            .validate()
            .map_err(|e| bad("ensemble.n", format!("n = {n}: {}", e.problem)))?;
    }
    p.protocol
        .validate()
        .and_then(|()| p.protocol.check_length(allow_long_runs()))
        .map_err(|e| bad(&format!("protocol.{}", e.field), e.problem))?;
    for &mu in &p.ensemble.mu {
        Model { mu, ..p.model }
            .validate()
            .map_err(|e| bad("ensemble.mu", e.problem))?;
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
    Ok(())
}

/// The analysis against the run's schedule: snapshots in the fit window,
/// thermo rows in the Haff window, a step the rule allows.
fn check_schedule(p: &Pipeline, bad: &Bad<'_>) -> Result<()> {
    p.analysis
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
    // The growth fit needs snapshots in its window.
    let proto = &p.protocol;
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
    if let Some(e) = step_too_long(p) {
        return Err(bad("protocol.dt", e));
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
    Ok(())
}

/// The box and the memory of every size, before anything is allocated.
fn check_sizes(p: &Pipeline, bad: &Bad<'_>) -> Result<()> {
    // The box, the memory: refuse before allocating.
    let avail = available_memory();
    for n in sizes(p) {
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
    Ok(())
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

/// The Haff fit needs at least this many thermo rows in its window.
const MIN_HAFF_ROWS: f64 = 10.0;

/// The longest pipeline name: it names folders and lock files.
const MAX_NAME: usize = 100;

/// The smallest grid: fewer cells per side leave no correlation length.
pub(crate) const MIN_GRID: usize = 4;

/// Bytes a member needs at most: the engine's arrays (measured at about 210
/// bytes a particle, 400 with the initial placement beside them) and the
/// correlation's FFT buffers (about 100 bytes a grid cell).
pub(crate) fn memory_need(n: usize, m: usize) -> u64 {
    (n as u64)
        .saturating_mul(400)
        .saturating_add((m as u64).saturating_pow(3).saturating_mul(100))
}

/// MemAvailable of /proc/meminfo, where there is one.
pub(crate) fn available_memory() -> Option<u64> {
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

/// The box sizes of the ensemble: `ensemble.n`, or `init.n` alone.
pub(crate) fn sizes(p: &Pipeline) -> Vec<usize> {
    if p.ensemble.n.is_empty() {
        vec![p.init.n]
    } else {
        p.ensemble.n.clone()
    }
}

/// The name of a pipeline run with `--set`: `name@` and the sets joined by
/// commas (characters other than letters, digits and `._=,+-` as `_`), or
/// `name@set-` and a hash of them when that is longer than 64 characters.
pub(crate) fn variant_name(name: &str, sets: &[String]) -> String {
    let joined = sets
        .iter()
        .map(|s| s.split_whitespace().collect::<String>())
        .collect::<Vec<_>>()
        .join(",");
    let slug: String = joined
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=,+-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if slug.len() <= 64 {
        format!("{name}@{slug}")
    } else {
        use sha2::Digest;
        let h: String = sha2::Sha256::digest(joined.as_bytes())[..6]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        format!("{name}@set-{h}")
    }
}

/// The published results of a pipeline: `<data>/results/<name>/`.
pub(crate) fn results_root(p: &Pipeline) -> PathBuf {
    p.data.join("results").join(&p.name)
}

/// Where the results of size `n` are published.
pub(crate) fn results_dir(p: &Pipeline, n: usize) -> PathBuf {
    results_dir_at(&results_root(p), p, n)
}

/// [`results_dir`] under another root (the results being built).
pub(crate) fn results_dir_at(root: &Path, p: &Pipeline, n: usize) -> PathBuf {
    if sizes(p).len() > 1 {
        root.join(format!("n{n}"))
    } else {
        root.to_path_buf()
    }
}
/// The init stage's parameters of a member: the file's `init` section
/// with the member's size and seed, the model's r2 as the smallest distance.
pub(crate) fn init_params(p: &Pipeline, n: usize, seed: u64) -> InitParams {
    InitParams {
        n,
        seed,
        min_distance: p.model.r2,
        ..p.init.clone()
    }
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
    /// Every executor (`status` asks each what it was handed).
    pub const ALL: [ExecutorKind; 2] = [ExecutorKind::Local, ExecutorKind::Slurm];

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
    fn set_goes_through_the_sections_types_and_names_what_it_refuses() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("p.yaml");
        fs::write(
            &file,
            "name: a\ninit:\n  n: 600\nensemble:\n  mu: [0.1]\n  seeds: [1]\nprotocol:\n  t_end: 30\n",
        )
        .unwrap();
        let sets = |v: &[&str]| {
            load_with(
                &file,
                &v.iter().map(ToString::to_string).collect::<Vec<_>>(),
            )
        };
        let p = sets(&["protocol.t_end=40", "grid.m=12", "ensemble.seeds=[1, 2, 3]"]).unwrap();
        assert_eq!(p.protocol.t_end, 40.0);
        assert_eq!(p.grid.m, Some(12));
        assert_eq!(p.ensemble.seeds, [1, 2, 3]);
        assert_eq!(
            sets(&["protocol.engine=event"]).unwrap().protocol.engine,
            grancool_md::EngineMode::Event
        );
        // A set value is validated as the file's would be.
        let e = format!("{:#}", sets(&["protocol.dt=-1"]).unwrap_err());
        assert!(
            e.contains("--set protocol.dt=-1") && e.contains("protocol.dt"),
            "{e}"
        );
        for (set, says) in [
            ("protocol.engine=rk4", "rk4"),
            ("protocol.t_nd=4", "t_nd"),
            ("protocol.t_end=long", "long"),
            ("grid.m=-3", "grid.m"),
            ("proto.t_end=4", "the sections are"),
            ("t_end=4", "section.name"),
            ("protocol.t_end", "section.key=value"),
        ] {
            let e = format!("{:#}", sets(&[set]).unwrap_err());
            assert!(e.contains(says) && e.contains("p.yaml"), "--set {set}: {e}");
            assert!(!e.contains("line "), "--set {set}: a line of no file: {e}");
        }
    }
}
