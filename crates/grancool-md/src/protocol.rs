//! The protocol of physics §3: elastic relaxation, then frictional cooling, with
//! thermo rows, snapshots and checkpoints handed to an [`Observer`].

use grancool_core::{ParamError, validate_positive};

use crate::{
    Collisions, DEFAULT_SKIN, DtRule, Engine, EngineMode, MdError, MdParams, Scheme, StateError,
};

/// Times, step, engine and output schedule of one run: the md stage's
/// parameters.
///
/// Steps 0..n_relax are the elastic relaxation (no friction, t < 0); steps
/// after n_relax are the cooling, with the friction coefficient of the
/// engine's model (`MdParams::model.mu`, the one home of μ); t = (step −
/// n_relax) dt. "Step" counts
/// base steps of length `dt`: with the adaptive rule (`dt_max`) one
/// integration step may span several, and every output time stays a whole
/// number of base steps.
///
/// The one definition of these parameters and the one home of `dt` and
/// `dt_max`: the pipeline file's `protocol` section (serde, defaults from
/// [`Default`]), the `grancool md` flags (clap) and the md cache key (its
/// serialised fields) all come from it; the engine's [`MdParams`] is built
/// from it by [`Protocol::md_params`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct Protocol {
    /// Elastic relaxation time before t = 0.
    #[arg(long, default_value_t = Protocol::default().t_relax)]
    pub t_relax: f64,
    /// End of the cooling.
    #[arg(long, default_value_t = Protocol::default().t_end)]
    pub t_end: f64,
    /// Time step (the paper's 0.0005); with --dt-max, the base step
    /// [default: the input's dt].
    #[arg(long, default_value_t = Protocol::default().dt, hide_default_value = true)]
    pub dt: f64,
    /// Longest step of the adaptive step rule, a whole multiple of dt
    /// [default: none: every step is dt, the paper's protocol].
    #[arg(long)]
    pub dt_max: Option<f64>,
    /// The elastic relaxation's step, a whole multiple of dt [default:
    /// none: dt, or the rule's, as the cooling]. The relaxation only has to
    /// reach the equilibrium elastic gas (docs/timestep.md measures the
    /// relaxed states against dt's); left out of the md cache key when
    /// unset.
    #[arg(long)]
    pub dt_relax: Option<f64>,
    /// Steps per contact n_c of the adaptive rule (module `timestep`).
    #[arg(long, default_value_t = Protocol::default().dt_steps_per_contact)]
    pub dt_steps_per_contact: f64,
    /// Base steps between thermo rows.
    #[arg(long, default_value_t = Protocol::default().thermo_every)]
    pub thermo_every: u64,
    /// Snapshots per decade of t during the cooling, besides t = 0 and t_end.
    #[arg(long, default_value_t = Protocol::default().snapshots_per_decade)]
    pub snapshots_per_decade: u32,
    /// Earliest logarithmic snapshot time.
    #[arg(long, default_value_t = Protocol::default().snapshot_t_min)]
    pub snapshot_t_min: f64,
    /// Verlet-list skin: the list holds pairs closer than r2 + skin.
    #[arg(long, default_value_t = Protocol::default().skin)]
    pub skin: f64,
    /// Friction scheme (crate docs).
    #[arg(long, value_enum, default_value_t = Protocol::default().scheme)]
    pub scheme: Scheme,
    /// Integrator: stepped (every particle every step), event (only the
    /// particles in contact; free flights implicit) or auto (stepped while
    /// contacts are many, event once they are few).
    #[arg(long, value_enum, default_value_t = Protocol::default().engine)]
    pub engine: EngineMode,
    /// How the event engine takes a contact: stepped (by the global step)
    /// or exact (an isolated pair's contact solved whole as one event; the
    /// rest stepped). Left out of the md cache key at its default, so the
    /// entries of md 0.5 stay valid.
    #[arg(long, value_enum, default_value_t = Protocol::default().collisions)]
    pub collisions: Collisions,
    /// Wall seconds between checkpoints (not in the cache key: it changes
    /// when a checkpoint is written, not what a run computes).
    #[arg(long, default_value_t = Protocol::default().checkpoint_secs)]
    pub checkpoint_secs: f64,
    /// A thermo row whose |E_kin + E_pot + W − E_0| exceeds this fraction of
    /// E_0 stops the run (a constant, in the md key).
    #[serde(skip)]
    #[arg(skip = Protocol::default().blowup)]
    pub blowup: f64,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            t_relax: 50.0,
            t_end: 300.0,
            dt: 0.0005,
            dt_max: None,
            dt_relax: None,
            dt_steps_per_contact: DEFAULT_STEPS_PER_CONTACT,
            thermo_every: 200,
            snapshots_per_decade: 4,
            snapshot_t_min: 0.1,
            skin: DEFAULT_SKIN,
            scheme: Scheme::Split,
            engine: EngineMode::Auto,
            collisions: Collisions::Stepped,
            checkpoint_secs: 60.0,
            blowup: 0.05,
        }
    }
}

/// Checkpoints more often than this would make md write more than compute.
pub const MIN_CHECKPOINT_SECS: f64 = 0.05;
/// The longest wall time between checkpoints (about 30 years: beyond it a
/// `Duration` would overflow, and no run waits that long).
pub(crate) const MAX_CHECKPOINT_SECS: f64 = 1e9;
/// The most base steps a run may ask for (t_relax + t_end over dt): about
/// a day a million particles at 1e8 particle-steps/s is 1e7; 1e10 is a
/// mistake in dt or t_end, refused with its size before anything starts.
pub const MAX_STEPS: f64 = 1e10;

/// The longest relaxation step, in base steps: at 8 (dt_relax = 0.004 at
/// the paper's dt) the hot gas's mean collision gets about 3 steps, and the
/// fastest ones fewer.
pub(crate) const MAX_RELAX_STRIDE: u64 = 8;

/// Steps per contact of the adaptive rule unless set (chosen from the
/// measurements in the crate docs).
pub const DEFAULT_STEPS_PER_CONTACT: f64 = 12.0;

/// More snapshots a decade than this resolve nothing the analysis uses and
/// fill the disk (each holds every particle).
pub(crate) const MAX_SNAPSHOTS_PER_DECADE: u32 = 100;

impl Protocol {
    /// The adaptive step rule, if `dt_max` asks for one.
    pub fn dt_rule(&self) -> Result<Option<DtRule>, ParamError> {
        self.dt_max
            .map(|m| DtRule::new(self.dt, m, self.dt_steps_per_contact))
            .transpose()
    }

    /// The relaxation's stride in base steps: `dt_relax` / dt, a whole
    /// number, at most [`MAX_RELAX_STRIDE`]; `None` without `dt_relax` (the
    /// relaxation steps as the cooling does).
    pub fn relax_stride(&self) -> Result<Option<u64>, ParamError> {
        let Some(d) = self.dt_relax else {
            return Ok(None);
        };
        let k = d / self.dt;
        let whole = k.round();
        if !(d.is_finite() && d > 0.0)
            || (k - whole).abs() > 1e-9 * k.max(1.0)
            || !(1.0..=MAX_RELAX_STRIDE as f64).contains(&whole)
        {
            return Err(ParamError::new(
                "dt_relax",
                format!(
                    "{d} must be a whole multiple of dt = {} from 1 to {MAX_RELAX_STRIDE} times it",
                    self.dt
                ),
            ));
        }
        Ok(Some(whole as u64))
    }

    /// The engine's parameters for a run of this protocol with `model`
    /// (its μ the cooling's): the step, the skin, the scheme, the engine.
    pub fn md_params(&self, model: grancool_core::Model) -> Result<MdParams, ParamError> {
        let mut m = MdParams::new(model, self.dt);
        m.skin = self.skin;
        m.scheme = self.scheme;
        m.engine = self.engine;
        m.collisions = self.collisions;
        m.dt_rule = self.dt_rule()?;
        Ok(m)
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        validate_positive("dt", self.dt)?;
        self.dt_rule()?;
        self.relax_stride()?;
        validate_positive("skin", self.skin)?;
        let ck = self.checkpoint_secs;
        if !(ck.is_finite() && (MIN_CHECKPOINT_SECS..=MAX_CHECKPOINT_SECS).contains(&ck)) {
            return Err(ParamError::new(
                "checkpoint_secs",
                format!(
                    "{ck} must be a finite number of seconds, at least {MIN_CHECKPOINT_SECS} \
                     (each checkpoint writes the whole state) and at most {MAX_CHECKPOINT_SECS:e}"
                ),
            ));
        }
        if !self.t_relax.is_finite() || self.t_relax < 0.0 {
            return Err(ParamError::new(
                "t_relax",
                format!("must be >= 0, got {}", self.t_relax),
            ));
        }
        if !self.t_end.is_finite() || self.t_end < 0.0 {
            return Err(ParamError::new(
                "t_end",
                format!("must be >= 0, got {}", self.t_end),
            ));
        }
        if self.thermo_every == 0 {
            return Err(ParamError::new("thermo_every", "must be at least 1"));
        }
        validate_positive("snapshot_t_min", self.snapshot_t_min)?;
        if self.snapshots_per_decade > MAX_SNAPSHOTS_PER_DECADE {
            return Err(ParamError::new(
                "snapshots_per_decade",
                format!(
                    "{} would write a snapshot every few steps; at most {MAX_SNAPSHOTS_PER_DECADE} \
                     (5 is the default)",
                    self.snapshots_per_decade
                ),
            ));
        }
        validate_positive("blowup", self.blowup)?;
        Ok(())
    }

    /// Refuses a run of more than [`MAX_STEPS`] base steps unless `allow`
    /// (the CLI's `--allow-long-runs`): almost always a slip in dt or t_end.
    pub fn check_length(&self, allow: bool) -> Result<(), ParamError> {
        let steps = (self.t_relax + self.t_end) / self.dt;
        if steps > MAX_STEPS && !allow {
            return Err(ParamError::new(
                "dt",
                format!(
                    "t_relax + t_end = {} at dt = {} is {steps:.3e} base steps, more than \
                     {MAX_STEPS:e}: a larger dt or a shorter run (--allow-long-runs if it is \
                     meant)",
                    self.t_relax + self.t_end,
                    self.dt
                ),
            ));
        }
        Ok(())
    }

    /// The stride the next step asks for at the engine's step: the
    /// relaxation's own or the engine's rule's (before the output times
    /// shorten it).
    pub fn stride_at(&self, engine: &Engine) -> u64 {
        // validate() has refused a bad dt_relax before any step.
        let relax = self.relax_stride().ok().flatten();
        stride_for(relax, self.n_relax(), engine)
    }

    pub fn n_relax(&self) -> u64 {
        (self.t_relax / self.dt).round() as u64
    }

    pub fn n_total(&self) -> u64 {
        self.n_relax() + (self.t_end / self.dt).round() as u64
    }

    /// Simulation time after `step` steps.
    pub fn time_of(&self, step: u64) -> f64 {
        (step as f64 - self.n_relax() as f64) * self.dt
    }

    pub fn phase_of(&self, step: u64) -> &'static str {
        if step == 0 {
            "init"
        } else if step <= self.n_relax() {
            "relax"
        } else {
            "cool"
        }
    }

    /// Steps of the snapshots: t = 0, t_end and `snapshots_per_decade`
    /// logarithmically spaced times from `snapshot_t_min` (rounded to steps,
    /// no duplicates), ascending.
    pub fn snapshot_steps(&self) -> Vec<u64> {
        let n0 = self.n_relax();
        let mut steps = vec![n0, self.n_total()];
        if self.snapshots_per_decade > 0 && self.t_end > 0.0 {
            let k0 = (self.snapshot_t_min.log10() * self.snapshots_per_decade as f64).ceil() as i64;
            let mut k = k0;
            loop {
                let t = 10f64.powf(k as f64 / self.snapshots_per_decade as f64);
                if t > self.t_end {
                    break;
                }
                steps.push(n0 + (t / self.dt).round() as u64);
                k += 1;
            }
        }
        steps.sort_unstable();
        steps.dedup();
        steps
    }
}

/// One row of the thermo table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThermoRow {
    pub t: f64,
    pub step: u64,
    pub e_kin: f64,
    pub e_pot: f64,
    pub w_friction: f64,
    /// E_kin + E_pot + W_friction − E_0.
    pub residual: f64,
    pub temperature: f64,
    /// ⟨v_k⁴⟩ / ⟨v_k²⟩² averaged over the three components (3 for a
    /// Maxwell-Boltzmann gas at rest).
    pub kurtosis: f64,
    pub momentum: [f64; 3],
    /// Pairs inside the shell.
    pub contacts: u64,
    pub min_distance: f64,
    pub rebuilds: u64,
    /// The step asked for now: dt · stride, the relaxation's (`dt_relax`)
    /// or the time-step rule's (`dt` at a fixed step). Steps that land on
    /// an output time are shorter.
    pub dt: f64,
    /// Integration steps taken so far.
    pub n_steps: u64,
    /// Contacts of the last step whose friction was capped at the stick
    /// limit.
    pub stuck: u64,
    /// Integration steps taken by the event engine so far (the rest of
    /// `n_steps` by the stepped one).
    pub event_steps: u64,
    /// Collisions so far: pairs that entered the shell (r < r2), each
    /// contact once ([`Engine::collisions`]).
    pub collisions: u64,
}

impl ThermoRow {
    pub fn of(engine: &Engine, proto: &Protocol) -> Self {
        let moments = engine.velocity_moments();
        let e_kin = moments.e_kin;
        let e_pot = engine.potential_energy();
        let w = engine.w_friction();
        Self {
            t: proto.time_of(engine.step()),
            step: engine.step(),
            e_kin,
            e_pot,
            w_friction: w,
            residual: e_kin + e_pot + w - engine.e0(),
            temperature: 2.0 * e_kin / (3.0 * engine.n_particles() as f64),
            kurtosis: moments.kurtosis,
            momentum: moments.momentum,
            contacts: engine.n_contacts() as u64,
            min_distance: engine.min_pair_distance(),
            rebuilds: engine.n_rebuilds(),
            dt: proto.dt * proto.stride_at(engine) as f64,
            n_steps: engine.n_steps(),
            stuck: engine.last_cost().stuck as u64,
            event_steps: engine.event_steps(),
            collisions: engine.collisions(),
        }
    }
}

/// What an [`Observer`] could not do (a file it could not write, say),
/// kept whole as the source of [`RunError::Output`].
pub type OutputError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Receives what a run produces.
pub trait Observer {
    fn thermo(&mut self, row: &ThermoRow) -> Result<(), OutputError>;
    /// A scheduled snapshot; `index` counts the schedule from 0.
    fn snapshot(&mut self, engine: &Engine, index: usize, t: f64) -> Result<(), OutputError>;
    /// Asked after every step's outputs; true writes a checkpoint now.
    fn checkpoint_due(&mut self, step: u64) -> bool;
    fn checkpoint(&mut self, engine: &Engine) -> Result<(), OutputError>;
    /// Called every few steps.
    fn progress(&mut self, _engine: &Engine, _step: u64, _total: u64) {}
    /// Asked after every step's outputs: true checkpoints now and ends the
    /// run with [`RunError::Stopped`] (a signal asked to stop).
    fn stop_requested(&mut self) -> bool {
        false
    }
}

/// Runs the protocol from the engine's current step to the end.
///
/// The outputs of a step are emitted after it: thermo (every `thermo_every`
/// steps and at the end), then its snapshot, then a checkpoint if due. A run
/// resumed from a checkpoint of step K therefore starts emitting at K + 1, so
/// nothing is written twice.
///
/// While the stepped engine runs, the pool's other workers are kept polling
/// for its passes ([`crate::with_warm_pool`]); the event engine's steps are
/// serial, so while it runs they sleep and leave their cores to other work
/// (another member of `--jobs 2`).
pub fn run(engine: &mut Engine, proto: &Protocol, obs: &mut dyn Observer) -> Result<(), RunError> {
    loop {
        let done = if engine.in_event() {
            run_steps(engine, proto, obs)?
        } else {
            crate::with_warm_pool(engine.n_chunks(), || run_steps(engine, proto, obs))?
        };
        if done {
            return Ok(());
        }
    }
}

/// Runs steps until the end (true) or until the engine changes between
/// stepped and event (false).
fn run_steps(
    engine: &mut Engine,
    proto: &Protocol,
    obs: &mut dyn Observer,
) -> Result<bool, RunError> {
    let in_event = engine.in_event();
    let params = |e: ParamError| RunError::Md(MdError::Params(e));
    proto.validate().map_err(params)?;
    let rule = proto.dt_rule().map_err(params)?;
    let relax_stride = proto.relax_stride().map_err(params)?;
    if engine.params().dt_rule != rule || engine.params().dt != proto.dt {
        return Err(RunError::Md(
            StateError::OtherStep {
                dt: engine.params().dt,
                rule: engine.params().dt_rule,
                proto_dt: proto.dt,
                proto_rule: rule,
            }
            .into(),
        ));
    }
    let total = proto.n_total();
    let n_relax = proto.n_relax();
    let snaps = proto.snapshot_steps();
    let mut next_snap = snaps.partition_point(|&s| s <= engine.step());
    if engine.step() == 0 {
        emit(engine, proto, &snaps, &mut next_snap, obs)?;
    }
    let mut taken = 0u64;
    while engine.step() < total {
        let step = engine.step();
        // The next output or phase change: a step never jumps over one.
        let mut event = total.min(step - step % proto.thermo_every + proto.thermo_every);
        if step < n_relax {
            event = event.min(n_relax);
        }
        if let Some(&s) = snaps.get(next_snap) {
            event = event.min(s);
        }
        let stride = stride_for(relax_stride, n_relax, engine).min(event - step);
        // Friction acts in the cooling only.
        engine
            .step_with(stride, step >= n_relax)
            .map_err(|e| RunError::at(e, proto))?;
        emit(engine, proto, &snaps, &mut next_snap, obs)?;
        if obs.stop_requested() {
            obs.checkpoint(engine).map_err(RunError::Output)?;
            return Err(RunError::Stopped {
                step: engine.step(),
                t: proto.time_of(engine.step()),
            });
        }
        taken += 1;
        if taken.is_multiple_of(64) {
            obs.progress(engine, engine.step(), total);
        }
        if engine.in_event() != in_event {
            return Ok(false);
        }
    }
    obs.progress(engine, engine.step(), total);
    Ok(true)
}

/// The stride asked for at the engine's step: the relaxation's own
/// (`relax`, while the step is before `n_relax`) or the rule's.
fn stride_for(relax: Option<u64>, n_relax: u64, engine: &Engine) -> u64 {
    match relax {
        Some(k) if engine.step() < n_relax => k,
        _ => engine.dt_level(),
    }
}

fn emit(
    engine: &Engine,
    proto: &Protocol,
    snaps: &[u64],
    next_snap: &mut usize,
    obs: &mut dyn Observer,
) -> Result<(), RunError> {
    let step = engine.step();
    if step.is_multiple_of(proto.thermo_every) || step == proto.n_total() {
        let row = ThermoRow::of(engine, proto);
        if !row.e_kin.is_finite() {
            return Err(RunError::at(
                MdError::NonFinite {
                    what: "kinetic energy".into(),
                    id: None,
                    step,
                },
                proto,
            ));
        }
        let limit = proto.blowup * engine.e0().abs().max(f64::MIN_POSITIVE);
        if row.residual.is_nan() || row.residual.abs() > limit {
            return Err(RunError::at(
                MdError::Blowup {
                    residual: row.residual.abs(),
                    limit,
                    step,
                },
                proto,
            ));
        }
        obs.thermo(&row).map_err(RunError::Output)?;
    }
    if *next_snap < snaps.len() && snaps[*next_snap] == step {
        obs.snapshot(engine, *next_snap, proto.time_of(step))
            .map_err(RunError::Output)?;
        *next_snap += 1;
    }
    if obs.checkpoint_due(step) {
        // The thermo rows' running sums against a recount (issue #38 item
        // 5): equal by construction, so a difference is a fault, not drift.
        if engine.running_sums_agree() == Some(false) {
            return Err(RunError::at(MdError::SumsDrifted { step }, proto));
        }
        obs.checkpoint(engine).map_err(RunError::Output)?;
    }
    Ok(())
}

/// A run that stopped: the engine's error with the time, or an output error
/// (its cause is the source, shown by `{:#}`).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{0}")]
    Md(MdError),
    #[error("at t = {t:.6}: {err}")]
    MdAt { err: MdError, t: f64 },
    #[error("cannot write its outputs")]
    Output(#[source] OutputError),
    /// Stopped on request after checkpointing at `step`.
    #[error("stopped on request at t = {t:.6} (step {step}), after a checkpoint")]
    Stopped { step: u64, t: f64 },
}

impl RunError {
    fn at(err: MdError, proto: &Protocol) -> Self {
        let step = match &err {
            MdError::Overlap { step, .. }
            | MdError::NonFinite { step, .. }
            | MdError::Blowup { step, .. }
            | MdError::SumsDrifted { step } => *step,
            MdError::Input(_) | MdError::Params(_) => 0,
        };
        RunError::MdAt {
            t: proto.time_of(step),
            err,
        }
    }
}
