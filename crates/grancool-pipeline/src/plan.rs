//! The plan: the typed stages, the ensemble's members and the cache key of
//! every stage of every member.
//!
//! A key is the SHA-256 of the stage's name, the version of the crate that
//! computes it, its own parameters as canonical `name=value` lines (every
//! pipeline key and every constant that changes its output) and the keys
//! of its inputs. The same lines, accumulated through the inputs, are
//! written into each entry's manifest, so `status` can name what changed.

use std::collections::BTreeMap;
use std::fmt;

use anyhow::{Context, Result, anyhow, bail};

use sha2::{Digest, Sha256};

use crate::config::{Pipeline, init_params, sizes};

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

    /// The version of the crate that computes it.
    pub fn version(self) -> &'static str {
        match self {
            Stage::Init => grancool_init::VERSION,
            Stage::Md => grancool_md::VERSION,
            Stage::Coarse => grancool_coarse::VERSION,
            Stage::Correlate => grancool_correlate::VERSION,
            Stage::Scale => grancool_scaling::VERSION,
        }
    }
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The SHA-256 of `bytes` in hex (cache keys, manifests).
pub fn sha_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Canonical `name=value` lines.
pub type Params = Vec<(String, String)>;

fn kv(k: &str, v: impl ToString) -> (String, String) {
    (k.to_string(), v.to_string())
}

fn opt(x: Option<impl ToString>) -> String {
    x.map_or("none".into(), |v| v.to_string())
}

/// The parameters of a member's stage itself (not of its inputs): every
/// pipeline key it reads and every constant that changes its output.
pub fn own_params(p: &Pipeline, m: &Member, stage: Stage) -> Params {
    let c = &p.protocol;
    match stage {
        Stage::Init => {
            let ip = init_params(p, m.n, m.seed);
            vec![
                kv("init.n", m.n),
                kv("init.density", p.init.density),
                kv("init.v0", p.init.v0),
                kv("init.max_sweeps", p.init.max_sweeps),
                kv("model.r1", p.model.r1),
                kv("model.r2", p.model.r2),
                kv("model.v0_shell", p.model.v0_shell),
                kv("model.mass", p.model.mass),
                kv("ensemble.seeds", m.seed),
                kv("protocol.dt", c.dt),
                kv("const.init.min_distance", ip.min_distance),
                kv("const.init.melt_bragg", ip.melt_bragg),
            ]
        }
        Stage::Md => vec![
            kv("ensemble.mu", m.mu),
            kv("protocol.t_relax", c.t_relax),
            kv("protocol.t_end", c.t_end),
            kv("protocol.dt_max", opt(c.dt_max)),
            kv("protocol.dt_steps_per_contact", c.dt_steps_per_contact),
            kv("protocol.thermo_every", c.thermo_every),
            kv("protocol.snapshots_per_decade", c.snapshots_per_decade),
            kv("protocol.snapshot_t_min", c.snapshot_t_min),
            kv("protocol.skin", c.skin),
            kv("protocol.scheme", &c.scheme),
            kv("protocol.engine", &c.engine),
            kv("const.md.blowup", grancool_md::Protocol::default().blowup),
        ],
        Stage::Coarse => vec![
            kv("grid.m", opt(p.grid.m)),
            kv("grid.cell_side", p.grid.cell_side),
            kv("const.coarse.void_policy", grancool_coarse::VOID_POLICY),
        ],
        Stage::Correlate => vec![kv(
            "const.correlate.schema",
            grancool_io::correlation::LENGTHS_SCHEMA,
        )],
        Stage::Scale => scale_params(p),
    }
}

/// The ensemble analysis's parameters (every constant of
/// [`grancool_scaling::ensemble::AnalysisParams`]) and its table's tag.
pub fn scale_params(p: &Pipeline) -> Params {
    let mut v = vec![kv("const.scale.tag", SCALE_TAG)];
    v.extend(p.analysis_params().canonical());
    v
}

/// Changes whenever the analysis adds or changes rows.
pub const SCALE_TAG: &str = "scaling/7";

/// The pipeline keys a member's stage depends on, through its inputs too,
/// as written into its manifest.
pub fn stage_params(p: &Pipeline, m: &Member, stage: Stage) -> Params {
    let mut v = Params::new();
    for s in Stage::MEMBER.into_iter().filter(|s| *s <= stage) {
        v.extend(own_params(p, m, s));
    }
    v
}

/// The cache key of a stage from its own parameters and its inputs' keys.
pub fn key(stage: Stage, params: &Params, inputs: &[&str]) -> String {
    let mut text = format!("{}\n{}\n", stage.name(), stage.version());
    for (k, v) in params {
        text.push_str(&format!("{k}={v}\n"));
    }
    text.push_str(&inputs.join("\n"));
    sha_hex(text.as_bytes())
}

/// The keys whose values differ between `now` and the `param` lines of a
/// manifest: "key: old -> new".
pub fn changed(now: &[(String, String)], manifest: &str) -> Vec<String> {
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
pub fn scale_key(p: &Pipeline, members: &[&Member]) -> String {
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
