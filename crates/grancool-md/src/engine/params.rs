//! Engine parameters, the friction scheme, and the errors of a run.

use grancool_core::{Model, ParamError, validate_positive};
use thiserror::Error;

use crate::timestep::DtRule;

/// Where the friction sub-step sits in the step (see the crate docs).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// Friction after the second half-kick (direction from v(t + dt)).
    Split,
    /// Friction before the second half-kick (direction from v(t + dt/2)).
    HalfStep,
}

impl Scheme {
    pub fn name(&self) -> &'static str {
        match self {
            Scheme::Split => "split",
            Scheme::HalfStep => "half-step",
        }
    }

    pub fn parse(s: &str) -> Result<Self, ParamError> {
        match s {
            "split" => Ok(Scheme::Split),
            "half-step" => Ok(Scheme::HalfStep),
            _ => Err(ParamError::new(
                "scheme",
                format!("{s:?} is not one of \"split\", \"half-step\""),
            )),
        }
    }
}

/// Which integrator drives the steps (crate docs, "Engines").
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum EngineMode {
    /// Every particle drifts at every step (the reference engine).
    Stepped,
    /// Only particles in contact are integrated; free flights are implicit
    /// and the starts of contacts come from predicted pair events.
    Event,
    /// Stepped while the gas is dense in contacts, event-aware once it is
    /// dilute, decided at each list build from the contacts per particle.
    Auto,
}

/// How the event engine integrates a contact (crate docs, "Exact
/// collisions").
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Collisions {
    /// Every contact by the global step (md 0.5's engine).
    #[default]
    Stepped,
    /// A contact of two free particles that no third can reach before it
    /// ends is one event, solved whole (module `exact`); the rest stepped.
    Exact,
}

impl Collisions {
    pub fn name(&self) -> &'static str {
        match self {
            Collisions::Stepped => "stepped",
            Collisions::Exact => "exact",
        }
    }
}

impl std::fmt::Display for Collisions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::fmt::Display for Scheme {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::fmt::Display for EngineMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl EngineMode {
    pub fn name(&self) -> &'static str {
        match self {
            EngineMode::Stepped => "stepped",
            EngineMode::Event => "event",
            EngineMode::Auto => "auto",
        }
    }

    pub fn parse(s: &str) -> Result<Self, ParamError> {
        match s {
            "stepped" => Ok(EngineMode::Stepped),
            "event" => Ok(EngineMode::Event),
            "auto" => Ok(EngineMode::Auto),
            _ => Err(ParamError::new(
                "engine",
                format!("{s:?} is not one of \"stepped\", \"event\", \"auto\""),
            )),
        }
    }
}

/// The Verlet skin unless set.
pub const DEFAULT_SKIN: f64 = 0.2;

/// Engine parameters: the engine's view, built from a [`crate::Protocol`]
/// by `Protocol::md_params` (or directly, in tests and benchmarks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MdParams {
    pub model: Model,
    /// Time step (default 0.0005).
    pub dt: f64,
    /// Verlet-list skin: the list holds pairs closer than r2 + skin.
    pub skin: f64,
    pub scheme: Scheme,
    /// The adaptive step (None: every step is `dt`, the paper's protocol).
    pub dt_rule: Option<DtRule>,
    /// The integrator (`Stepped` unless set: the reference).
    pub engine: EngineMode,
    /// How the event engine takes a contact (`Stepped` unless set).
    pub collisions: Collisions,
}

impl MdParams {
    pub fn new(model: Model, dt: f64) -> Self {
        Self {
            model,
            dt,
            skin: DEFAULT_SKIN,
            scheme: Scheme::Split,
            dt_rule: None,
            engine: EngineMode::Stepped,
            collisions: Collisions::Stepped,
        }
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        self.model.validate()?;
        validate_positive("dt", self.dt)?;
        validate_positive("skin", self.skin)?;
        match &self.dt_rule {
            Some(r) => r.validate(),
            None => Ok(()),
        }
    }
}

/// A broken run: what happened, where and to whom.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MdError {
    #[error(
        "particles {id_i} and {id_j} are {r:.6} apart, inside the hard core r1 = {r1}, \
         at step {step}: the time step is too large for this approach speed"
    )]
    Overlap {
        id_i: u32,
        id_j: u32,
        r: f64,
        r1: f64,
        step: u64,
    },
    #[error("non-finite {what} at step {step}{}", id.map(|i| format!(" (particle {i})")).unwrap_or_default())]
    NonFinite {
        what: String,
        id: Option<u32>,
        step: u64,
    },
    #[error(
        "energy blow-up at step {step}: |E_kin + E_pot + W - E_0| = {residual:.4e} exceeds \
         {limit:.4e}"
    )]
    Blowup {
        residual: f64,
        limit: f64,
        step: u64,
    },
    /// The event engine's running velocity sums (its thermo rows) differ
    /// from a recount at a checkpoint: a fault in its bookkeeping.
    #[error(
        "the event engine's running velocity sums differ from a recount at step {step}: \
         a bookkeeping fault (the thermo rows since the last checkpoint are suspect); \
         rerun with --engine stepped and report it"
    )]
    SumsDrifted { step: u64 },
    /// The engine's parameters are out of range (the error names the field).
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The state given to the engine is not one it can continue.
    #[error("bad input state: {0}")]
    Input(#[from] StateError),
}

/// What is wrong with a state given to [`crate::Engine::from_state`] (a
/// snapshot or checkpoint read back).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StateError {
    #[error("no particles")]
    NoParticles,
    #[error("{n} particles is more than the engine indexes")]
    TooMany { n: usize },
    /// An array of the state has another length than the particles.
    #[error("the {what} do not match the {n} particles")]
    Length { what: &'static str, n: usize },
    #[error("step level {level} is outside 1..={max} for this time-step rule")]
    StepLevel { level: u64, max: u64 },
    #[error("a flight's stamp lies after the state's step {step}")]
    StampAhead { step: u64 },
    #[error("displacement bound must be >= 0, got {0}")]
    DisplacementBound(f64),
    #[error(
        "the box side {l:.4} is below 2 (r2 + skin) = {min:.4}: the minimum-image convention \
         breaks; use more particles or a lower density"
    )]
    BoxTooSmall { l: f64, min: f64 },
    #[error("a held pair ({i}, {j}) names no two particles of the {n}")]
    HeldPairIndex { i: u32, j: u32, n: u32 },
    #[error("the held pair ({i}, {j}) of the state does not solve")]
    HeldPairUnsolved { i: u32, j: u32 },
    /// A protocol run on an engine made for another step.
    #[error(
        "the engine's step (dt {dt}, rule {rule:?}) is not the protocol's (dt {proto_dt}, rule \
         {proto_rule:?})"
    )]
    OtherStep {
        dt: f64,
        rule: Option<crate::DtRule>,
        proto_dt: f64,
        proto_rule: Option<crate::DtRule>,
    },
}
