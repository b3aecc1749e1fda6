//! The md stage: the protocol of physics §3 on a snapshot, with snapshots,
//! thermo, checkpoints and resumption, in one run folder.
//!
//! Files in the folder:
//! - `snap_NNN.parquet`: snapshots (schema `snapshot/1`) at the scheduled
//!   times, NNN counting the schedule;
//! - `thermo.parquet`: the thermo table (`thermo/1`);
//! - `checkpoint.parquet`: the last checkpoint (`formats::checkpoint`);
//!   a resumed run continues from it bit-identically;
//! - `final.parquet`: the final state (a checkpoint at t_end), from which a
//!   resume with a later t_end extends a finished run;
//! - `relaxed.parquet`: the state at the end of the relaxation (a checkpoint
//!   at t = 0; none if t_relax is 0). Friction acts only after it, so a run
//!   of the same placement and protocol at another μ (or t_end) starts from
//!   it ([`MdStage::seed_relaxed`]) and continues bit-identically to a
//!   straight run;
//! - `md.done`: written last; its presence means the run finished. A folder
//!   holds one run: md refuses one that holds another run's files.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub use crate::formats::checkpoint::RELAXED_FILE;
use crate::formats::checkpoint::{checkpoint_state, checkpoint_table};
use crate::formats::thermo::{read_thermo, thermo_table};
use anyhow::{Context, Result, bail};
use grancool_core::{Particles, RunMeta, SimBox};
use grancool_io::{Table, write_snapshot};
use grancool_md::{Engine, EngineState, MdParams, Observer, OutputError, Protocol, ThermoRow};

use crate::formats::cost::{COST_FILE, CostRow, read_cost, write_cost};
use crate::term::progress;
use crate::term::ui::Ui;

/// The text thermo table beside thermo.parquet.
pub const THERMO_LOG: &str = "thermo.log";

/// The thermo rows as a fixed-width text table (docs/schemas.md).
pub fn thermo_log(rows: &[ThermoRow], seed: u64, n: f64) -> String {
    let mut s = format!(
        "# grancool md thermo log: seed {seed}, N = {n}; every row of thermo.parquet \
         (which has every column); t < 0 is the elastic relaxation\n{}\n",
        thermo_header()
    );
    for r in rows {
        s.push_str(&thermo_line(r));
        s.push('\n');
    }
    s
}

/// The column line of [`thermo_log`].
pub fn thermo_header() -> String {
    format!(
        "# {:>12} {:>12} {:>12} {:>13} {:>13} {:>13} {:>11} {:>9} {:>10} {:>9}",
        "step", "t", "T", "E_kin", "E_pot", "W_friction", "residual", "contacts", "dt", "kurtosis"
    )
}

/// One row of [`thermo_log`].
pub fn thermo_line(r: &ThermoRow) -> String {
    format!(
        "  {:>12} {:>12.4} {:>12.5e} {:>13.6e} {:>13.6e} {:>13.6e} {:>11.3e} {:>9} {:>10.3e} \
         {:>9.4}",
        r.step,
        r.t + 0.0,
        r.temperature,
        r.e_kin,
        // + 0.0: a -0 prints as 0.
        r.e_pot + 0.0,
        r.w_friction + 0.0,
        r.residual + 0.0,
        r.contacts,
        r.dt,
        r.kurtosis
    )
}

/// One MD run: its protocol and where its files go.
pub struct MdStage {
    /// The input snapshot (named in errors about it).
    pub input: PathBuf,
    pub out: PathBuf,
    pub proto: Protocol,
    pub params: MdParams,
    /// Metadata of the input snapshot (seed, box, model).
    pub base: RunMeta,
    /// [`input_fingerprint`] of the input's particles: written into every
    /// file of the run as `md.input`, so a resume can tell its input.
    pub input_sha: String,
}

/// A short SHA-256 of a state's ids, positions and velocities (bits), in
/// file order: two placements differ in it, the same file never.
pub fn input_fingerprint(p: &grancool_core::Particles) -> String {
    let mut bytes = Vec::with_capacity(p.len() * 52);
    for i in 0..p.len() {
        bytes.extend_from_slice(&p.id[i].to_le_bytes());
        for x in [p.x[i], p.y[i], p.z[i], p.vx[i], p.vy[i], p.vz[i]] {
            bytes.extend_from_slice(&x.to_bits().to_le_bytes());
        }
    }
    use sha2::Digest;
    sha2::Sha256::digest(&bytes)[..8]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl MdStage {
    /// The run's parameters as its files' keys, spelled as the cache keys
    /// and `--set` spell them (`ensemble.mu`, `protocol.dt_max`, ...; what a
    /// resume and an extension check): μ and every protocol field the md
    /// key holds, from the protocol's own fields (no list of them here).
    fn protocol_meta(&self) -> Vec<(String, String)> {
        protocol_meta(self.params.model.mu, &self.proto)
    }

    pub fn checkpoint_path(&self) -> PathBuf {
        self.out.join("checkpoint.parquet")
    }

    /// The state at the end of the relaxation.
    pub fn relaxed_path(&self) -> PathBuf {
        self.out.join(RELAXED_FILE)
    }

    /// Fills an empty run folder so that the run starts where the run in
    /// `src` (the same placement and protocol, another μ or t_end) ended its
    /// relaxation: that run's relaxed state as this run's checkpoint and
    /// relaxed state, with this run's protocol keys, and its thermo rows and
    /// snapshots up to it. The relaxation is elastic whatever μ is, so the files are
    /// those a straight run of this one would have at that step.
    pub fn seed_relaxed(&self, src: &Path) -> Result<()> {
        let path = src.join(RELAXED_FILE);
        let mut t = Table::read(&path)?;
        respell(&mut t);
        t.set_meta("ensemble.mu", self.params.model.mu);
        t.set_meta("protocol.t_end", self.proto.t_end);
        self.check_protocol(&t, &path)?;
        let (state, meta) = checkpoint_state(&t)?;
        let n_relax = self.proto.n_relax();
        if meta.simbox != self.base.simbox || state.step != n_relax || n_relax == 0 {
            bail!(
                "{}: not the relaxed state of this run's placement (step {}, relaxation {n_relax} \
                 steps)",
                path.display(),
                state.step
            );
        }
        let rows: Vec<ThermoRow> = read_thermo(&src.join("thermo.parquet"))?
            .into_iter()
            .filter(|r| r.step <= n_relax)
            .collect();
        let n = state.particles.len() as f64;
        let meta = self.meta_for(n_relax, self.params.model, self.proto.phase_of(n_relax));
        let table = checkpoint_table(state, &meta);
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("{}: cannot create", self.out.display()))?;
        table.write(&self.relaxed_path())?;
        self.write_thermo(&rows, n)
            .map_err(|e| anyhow::anyhow!(e))?;
        // The snapshots of the relaxation (the initial state at least).
        for (k, &step) in self.proto.snapshot_steps().iter().enumerate() {
            if step > n_relax {
                break;
            }
            let name = format!("snap_{k:03}.parquet");
            let (p, m) = grancool_io::read_snapshot(&src.join(&name))?;
            if m.step != step {
                bail!(
                    "{}: a snapshot of step {}, but this run's {name} is of step {step}",
                    src.join(&name).display(),
                    m.step
                );
            }
            let meta = self.meta_for(step, self.params.model, self.proto.phase_of(step));
            write_snapshot(&self.out.join(&name), &p, &meta)?;
        }
        // Last: a checkpoint means a run to resume.
        table.write(&self.checkpoint_path())?;
        Ok(())
    }

    /// The thermo table of `rows`, with this run's keys.
    fn write_thermo(&self, rows: &[ThermoRow], n: f64) -> Result<(), OutputError> {
        let mut t = thermo_table(rows);
        t.set_meta("seed", self.base.seed);
        t.set_meta("n", n);
        t.set_meta("l", self.base.simbox.l);
        for (k, v) in self.protocol_meta() {
            t.set_meta(&k, v);
        }
        t.write(&self.out.join("thermo.parquet"))?;
        // The same rows as text, like LAMMPS's log: written whole each
        // time from the rows alone, so a resumed run's equals a straight one's.
        let log = thermo_log(rows, self.base.seed, n);
        grancool_io::atomic_write(&self.out.join(THERMO_LOG), |mut w| {
            std::io::Write::write_all(&mut w, log.as_bytes())
        })?;
        Ok(())
    }

    pub fn done_path(&self) -> PathBuf {
        self.out.join("md.done")
    }

    /// Whether `dir` holds a run finished at `proto`'s t_end (not an
    /// earlier one that a run to this t_end extends).
    pub fn finished_in(dir: &Path, proto: &Protocol) -> bool {
        std::fs::read_to_string(dir.join("md.done")).is_ok_and(|s| {
            s.trim()
                .strip_prefix("step ")
                .and_then(|n| n.parse::<u64>().ok())
                == Some(proto.n_total())
        })
    }

    /// The final state of a finished run (a checkpoint at t_end).
    pub fn final_path(&self) -> PathBuf {
        self.out.join("final.parquet")
    }

    /// Turns a finished run into an interrupted one at its t_end, so that
    /// the run continues to this run's later t_end: the final state becomes
    /// the checkpoint (with this run's t_end), and the outputs an
    /// uninterrupted run to the later t_end would not have are removed (the
    /// old t_end's snapshot unless it is on the new schedule, its thermo
    /// row unless it is a thermo time).
    fn prepare_extension(&self, n: usize) -> Result<()> {
        let fin = self.final_path();
        if !fin.exists() {
            bail!(
                "{}: holds a finished run without its final state ({}); it cannot be extended",
                self.out.display(),
                fin.display()
            );
        }
        let mut t = Table::read(&fin)?;
        respell(&mut t);
        let old_end: f64 = t.meta_parse("protocol.t_end")?;
        if self.proto.t_end <= old_end {
            bail!(
                "{}: holds a finished run to t = {old_end}, so there is nothing to resume; pass a \
                 later --t-end to extend it",
                self.out.display()
            );
        }
        let mut old = self.proto.clone();
        old.t_end = old_end;
        let old_total = old.n_total();
        if self.params.dt_rule.is_some() && !old_total.is_multiple_of(self.proto.thermo_every) {
            bail!(
                "{}: with the adaptive step, a run extends bit-identically only from a t_end on \
                 the thermo grid (a multiple of thermo_every = {} base steps)",
                self.out.display(),
                self.proto.thermo_every
            );
        }
        // Every other protocol key must match, checked here, before anything
        // in the folder changes: a refused extension leaves the finished run
        // as it was.
        t.set_meta("protocol.t_end", self.proto.t_end);
        self.check_protocol(&t, &fin)?;
        let (state, meta) = checkpoint_state(&t)?;
        if meta.simbox != self.base.simbox || state.particles.len() != n {
            bail!(
                "{}: the finished run does not belong to this input",
                fin.display()
            );
        }
        self.check_started_from_input(&t, meta.seed, &fin)?;
        let (old_snaps, new_snaps) = (old.snapshot_steps(), self.proto.snapshot_steps());
        let k = old_snaps.len() - 1;
        if new_snaps.get(k) != Some(&old_total) {
            let f = self.out.join(format!("snap_{k:03}.parquet"));
            // Gone already if an extension was killed after this line.
            if let Err(e) = std::fs::remove_file(&f)
                && e.kind() != std::io::ErrorKind::NotFound
            {
                return Err(e).with_context(|| format!("{}: cannot remove", f.display()));
            }
        }
        if !old_total.is_multiple_of(self.proto.thermo_every) {
            let path = self.out.join("thermo.parquet");
            let rows: Vec<ThermoRow> = read_thermo(&path)?
                .into_iter()
                .filter(|r| r.step != old_total)
                .collect();
            let mut th = thermo_table(&rows);
            th.meta = Table::read(&path)?.meta;
            respell(&mut th);
            th.set_meta("protocol.t_end", self.proto.t_end);
            th.write(&path)?;
        }
        // The snapshots and the relaxed state carry the protocol; theirs is
        // now the longer run's.
        for e in std::fs::read_dir(&self.out)?.filter_map(std::result::Result::ok) {
            let name = e.file_name().to_string_lossy().into_owned();
            if (name.starts_with("snap_") && name.ends_with(".parquet")) || name == RELAXED_FILE {
                let mut snap = Table::read(&e.path())?;
                snap.source = None;
                respell(&mut snap);
                snap.set_meta("protocol.t_end", self.proto.t_end);
                snap.write(&e.path())?;
            }
        }
        t.write(&self.checkpoint_path())?;
        std::fs::remove_file(self.done_path())
            .with_context(|| format!("{}: cannot remove", self.done_path().display()))?;
        std::fs::remove_file(&fin).with_context(|| format!("{}: cannot remove", fin.display()))?;
        Ok(())
    }

    pub fn execute(
        &self,
        p0: Particles,
        resume: bool,
        ckpt_secs: f64,
        ckpt_steps: Option<u64>,
        ui: Ui,
    ) -> Result<()> {
        self.check_speeds(&p0)?;
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("{}: cannot create", self.out.display()))?;
        self.check_folder(p0.len(), resume)?;
        let ckpt = self.checkpoint_path();
        let (mut engine, rows) = self.start_engine(p0, resume, ui)?;
        let total = self.proto.n_total();
        let mut pb = progress::bar(
            "md",
            total,
            "{prefix} md [{bar:30}] {percent}% {msg} [{elapsed_precise}]",
        );
        // A base step costs orders of magnitude less late than hot: the
        // steps' rate says nothing of the end, md's cost model does.
        pb.own_eta();
        pb.set_position(engine.step());
        let n = engine.n_particles() as f64;
        let mut obs = Files {
            stage: self,
            rows,
            pb,
            ckpt_every: Duration::try_from_secs_f64(ckpt_secs.max(0.0)).unwrap_or(Duration::MAX),
            ckpt_steps,
            last_ckpt: Instant::now(),
            last_ckpt_step: engine.step(),
            rate: (Instant::now(), engine.n_steps(), engine.step()),
            fresh: true,
            stop: stop_flag()?,
            n,
            echo: if ui.quiet { 0 } else { ui.thermo },
            echoed: 0,
            cost: Vec::new(),
            wall: (Instant::now(), 0.0),
        };
        obs.resume_cost(&engine);
        let started = Instant::now();
        let (step0, taken0) = (engine.step(), engine.n_steps());
        let event0 = engine.event_steps();
        match grancool_md::run(&mut engine, &self.proto, &mut obs) {
            Ok(()) => {}
            Err(e) => {
                obs.pb.abandon();
                if let grancool_md::RunError::Stopped { .. } = e {
                    bail!(
                        "md run in {} {e}; `--resume` (the pipeline: run it again) continues \
                         from {}",
                        crate::term::ui::shown(&self.out),
                        ckpt.display()
                    );
                }
                // Name the checkpoint only if there is one to resume from.
                let resume = if ckpt.exists() {
                    format!("; the last good checkpoint is {}", ckpt.display())
                } else {
                    "; no checkpoint was written".to_string()
                };
                // The output error's cause stays its source.
                return Err(anyhow::Error::new(e)
                    .context(format!("md run in {} stopped{resume}", self.out.display())));
            }
        }
        obs.pb.finish_and_clear();
        // The final state, kept so that a later --resume with a later t_end
        // continues bit-identically (like a LAMMPS restart file).
        obs.checkpoint(&engine).map_err(|e| anyhow::anyhow!(e))?;
        std::fs::rename(&ckpt, self.final_path())
            .with_context(|| format!("{}: cannot write", self.final_path().display()))?;
        std::fs::write(self.done_path(), format!("step {}\n", engine.step()))
            .with_context(|| format!("{}: cannot write", self.done_path().display()))?;
        let last = obs.rows.last().copied();
        self.summarise(&engine, last, started, (step0, taken0, event0), ui);
        Ok(())
    }

    /// A folder is one run's: a new run is refused where another's files
    /// are; a finished run with `resume` is prepared to be extended.
    fn check_folder(&self, n: usize, resume: bool) -> Result<()> {
        let ckpt = self.checkpoint_path();
        // A folder is one run's: refuse to mix a new run into another's
        // files. A finished run with --resume and a later t_end is extended
        // from its final state, as an uninterrupted run to that t_end.
        if self.done_path().exists() {
            if !resume {
                bail!(
                    "{}: holds a finished run; choose another folder, or pass --resume with a \
                     later --t-end to extend it",
                    self.out.display()
                );
            }
            self.prepare_extension(n)?;
        }
        if !ckpt.exists() && !resume {
            let other = std::fs::read_dir(&self.out)
                .with_context(|| format!("{}: cannot list", self.out.display()))?
                .filter_map(std::result::Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .find(|n| n.starts_with("snap_") || n == "thermo.parquet");
            if let Some(f) = other {
                bail!(
                    "{}: holds another run's files ({f}); choose another folder, or pass --resume \
                     to continue a run that was interrupted",
                    self.out.display()
                );
            }
        }
        Ok(())
    }

    /// The engine at the run's start: from the checkpoint with `resume`,
    /// else from `p0`; with the thermo rows the checkpoint had.
    fn start_engine(
        &self,
        p0: Particles,
        resume: bool,
        ui: Ui,
    ) -> Result<(Engine, Vec<ThermoRow>)> {
        let ckpt = self.checkpoint_path();
        let simbox = self.base.simbox;
        // An input that already overlaps is the input's fault, not the step's.
        let overlap = |e: grancool_md::MdError| -> anyhow::Error {
            match e {
                grancool_md::MdError::Overlap {
                    id_i,
                    id_j,
                    r,
                    r1,
                    step: 0,
                } => anyhow::anyhow!(
                    "{}: particles {id_i} and {id_j} are {r:.6} apart, inside the hard core r1 = \
                     {r1}: the input state cannot be integrated",
                    self.input.display()
                ),
                e => e.into(),
            }
        };
        Ok(if ckpt.exists() {
            if !resume {
                bail!(
                    "{}: a checkpoint of an unfinished run is there; pass --resume to continue it, \
                     or remove it to start again",
                    ckpt.display()
                );
            }
            let (state, rows) = self.load_checkpoint(&ckpt, simbox, p0.len())?;
            ui.say(format!(
                "resuming {} at step {}",
                crate::term::ui::shown(&self.out),
                state.step
            ));
            (Engine::from_state(state, simbox, self.params)?, rows)
        } else {
            (
                Engine::new(p0, simbox, self.params).map_err(overlap)?,
                Vec::new(),
            )
        })
    }

    /// The run's summary: its rate and residual, where the steps' time
    /// went, which engine took them, how the collisions went.
    fn summarise(
        &self,
        engine: &Engine,
        last: Option<ThermoRow>,
        started: Instant,
        (step0, taken0, event0): (u64, u64, u64),
        ui: Ui,
    ) {
        let n = engine.n_particles() as f64;
        let secs = started.elapsed().as_secs_f64();
        let taken = engine.n_steps() - taken0;
        // What the steps themselves took (the engine's own clocks, this
        // process only); the rest of the wall time is the outputs: thermo
        // rows, snapshots, checkpoints, progress.
        let tm = engine.timings();
        let stepping = tm.drift + tm.rebuild + tm.forces + tm.friction;
        ui.outcome(format!(
            "md {}: {} steps ({} of dt = {}) in {:.1} s ({:.2} M particle-steps/s; the steps \
             {:.1} s, outputs {:.1} %), {} snapshots, final T = {:.4e}, energy residual {:.2e} \
             of E0",
            crate::term::ui::shown(&self.out),
            taken,
            engine.step() - step0,
            self.proto.dt,
            secs,
            taken as f64 * n / secs.max(1e-9) / 1e6,
            stepping,
            100.0 * (secs - stepping).max(0.0) / secs.max(1e-9),
            self.proto.snapshot_steps().len(),
            last.map_or(f64::NAN, |r| r.temperature),
            last.map_or(f64::NAN, |r| r.residual / engine.e0().abs())
        ));
        // Where the steps' time went, per step (the engine's clocks).
        let per = |x: f64| 1e6 * x / (taken.max(1) as f64);
        ui.detail(format!(
            "md {}: per step {:.0} µs: kick+drift {:.0}, rebuild {:.0}, contact search {:.0}, \
             force gather {:.0}, friction {:.0}; {} list rebuilds",
            crate::term::ui::shown(&self.out),
            per(stepping),
            per(tm.drift),
            per(tm.rebuild),
            per(tm.forces - tm.gather),
            per(tm.gather),
            per(tm.friction),
            engine.n_rebuilds(),
        ));
        // Which engine took the steps (the automatic choice included).
        let (popped, stale) = engine.event_queue_counts();
        ui.detail(format!(
            "md {}: engine {}: {} of the {} steps event-aware ({}), {} stepped; now {}{}",
            crate::term::ui::shown(&self.out),
            self.params.engine.name(),
            engine.event_steps() - event0,
            taken,
            if taken > 0 {
                format!(
                    "{:.1} %",
                    100.0 * (engine.event_steps() - event0) as f64 / taken as f64
                )
            } else {
                "-".into()
            },
            taken - (engine.event_steps() - event0),
            if engine.in_event() {
                "event"
            } else {
                "stepped"
            },
            if engine.in_event() {
                format!(
                    "; queue: {popped} predicted approaches came due, {stale} of them stale, \
                     {} list pairs measured in the last step",
                    engine.last_cost().pairs_checked
                )
            } else {
                String::new()
            },
        ));
        if self.proto.collisions == grancool_md::Collisions::Exact {
            let c = engine.collision_counts();
            ui.detail(format!(
                "md {}: collisions: {} solved whole as one event, {} stepped (a third \
                 particle within reach, or another contact), {} refused by the solve, {} holds \
                 ended on their path (a list build, a speed bound, a neighbour entering a \
                 contact), {} holds ended by such a neighbour, {} by a speed past their bound, \
                 {} of the holds a list build ended held again from inside the shell",
                crate::term::ui::shown(&self.out),
                c.exact,
                c.clustered,
                c.refused,
                c.interrupted,
                c.rechecked,
                c.speed_bound,
                c.reheld,
            ));
        }
    }

    /// The checkpoint's state and the thermo rows up to its step; every
    /// protocol key must match this run's.
    /// Every protocol key of a saved state (a checkpoint, or a final state
    /// to extend) equal to this run's.
    /// The saved keys are read back as a protocol and μ and compared value
    /// against value (a key written `0.10` is this run's 0.1).
    fn check_protocol(&self, t: &Table, path: &Path) -> Result<()> {
        let meta = self.protocol_meta();
        let mut texts = Vec::new();
        let mut mu = None;
        for (k, _) in &meta {
            let have = saved_param(t, k)?;
            match k.strip_prefix("protocol.") {
                Some(f) => texts.push((f.to_string(), have.to_string())),
                None if k == MU => mu = have.parse::<f64>().ok(),
                None => {}
            }
        }
        let saved = crate::file::params::with_key_texts(&Protocol::default(), &texts)
            .map_err(|e| anyhow::anyhow!("{}: protocol.{e}", path.display()))?;
        let differs = |k: &str| -> bool {
            match k.strip_prefix("protocol.") {
                None if k == MU => mu != Some(self.params.model.mu),
                Some(f) => {
                    let field = |p: &Protocol| {
                        crate::file::params::fields(p)
                            .into_iter()
                            .find(|(n, _)| n == f)
                            .map(|(_, v)| v)
                    };
                    field(&saved) != field(&self.proto)
                }
                None => false,
            }
        };
        for (k, v) in &meta {
            if differs(k) {
                bail!(
                    "{}: `{k}` is {} there but {v} in this run; resume with the same \
                     parameters, or remove the folder to start again",
                    path.display(),
                    saved_param(t, k)?
                );
            }
        }
        Ok(())
    }

    /// The input's fault, named as such before the folder is touched: a
    /// speed past init's bound overflows the energies.
    fn check_speeds(&self, p0: &Particles) -> Result<()> {
        for i in 0..p0.len() {
            let s = p0.vx[i].hypot(p0.vy[i]).hypot(p0.vz[i]);
            if s.is_nan() || s > grancool_init::MAX_V0 {
                bail!(
                    "{}: particle {} has speed {s:e}, more than {:e} (T0 = 1 is a speed of about \
                     1.7): the input state cannot be integrated",
                    self.input.display(),
                    p0.id[i],
                    grancool_init::MAX_V0
                );
            }
        }
        Ok(())
    }

    /// A resume continues only the run that started from this input: the
    /// same seed, and the input fingerprint the saved state records
    /// (`md.input`). Checked before anything in the folder changes.
    fn check_started_from_input(&self, t: &Table, seed: u64, path: &Path) -> Result<()> {
        if seed != self.base.seed {
            bail!(
                "{}: the run there is of seed {seed}, the input {} of seed {}: another run's \
                 checkpoint; choose another folder, or resume with the input it started from",
                path.display(),
                self.input.display(),
                self.base.seed
            );
        }
        // Checkpoints before md's `md.input` key carry none: seed only.
        if let Ok(had) = t.meta_str("md.input")
            && had != self.input_sha
        {
            bail!(
                "{}: the run there started from another state than {} (input fingerprint {had}, \
                 this input's {}): another run's checkpoint; choose another folder, or resume \
                 with the input it started from",
                path.display(),
                self.input.display(),
                self.input_sha
            );
        }
        Ok(())
    }

    fn load_checkpoint(
        &self,
        path: &Path,
        simbox: SimBox,
        n: usize,
    ) -> Result<(EngineState, Vec<ThermoRow>)> {
        let t = Table::read(path)?;
        self.check_protocol(&t, path)?;
        let (state, meta) = checkpoint_state(&t)?;
        if meta.simbox != simbox || state.particles.len() != n {
            bail!(
                "{}: the checkpoint does not belong to this input",
                path.display()
            );
        }
        self.check_started_from_input(&t, meta.seed, path)?;
        let thermo = self.out.join("thermo.parquet");
        let rows = if state.step == 0 {
            Vec::new()
        } else {
            read_thermo(&thermo)?
                .into_iter()
                .filter(|r| r.step <= state.step)
                .collect()
        };
        Ok((state, rows))
    }

    fn meta_at(&self, engine: &Engine, phase: &str) -> RunMeta {
        self.meta_for(engine.step(), engine.params().model, phase)
    }

    /// The metadata of this run's files at `step`.
    fn meta_for(&self, step: u64, model: grancool_core::Model, phase: &str) -> RunMeta {
        let mut m = self.base.clone();
        m.t = self.proto.time_of(step);
        m.step = step;
        // The run's friction coefficient; `phase` tells whether it acts yet.
        m.model = model;
        m.dt = self.proto.dt;
        m.phase = phase.to_string();
        m.writer = "grancool md".into();
        m.extra.clear();
        for (k, v) in self.protocol_meta() {
            m.extra.insert(k, v);
        }
        m.extra.insert("md.input".into(), self.input_sha.clone());
        m
    }
}

struct Files<'a> {
    stage: &'a MdStage,
    rows: Vec<ThermoRow>,
    pb: progress::Bar,
    ckpt_every: Duration,
    ckpt_steps: Option<u64>,
    last_ckpt: Instant,
    last_ckpt_step: u64,
    /// When the last progress message was made, with the integration
    /// steps and the base step then.
    rate: (Instant, u64, u64),
    fresh: bool,
    /// Set by SIGTERM, SIGUSR1 or SIGINT: checkpoint and stop.
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    n: f64,
    /// `--thermo K`: every K-th row echoed on stdout (0: none).
    echo: u64,
    /// Rows echoed so far.
    echoed: u64,
    /// The cost record so far (`cost.csv`), and the wall clock it reads:
    /// seconds since this process's start of the run, plus the seconds of
    /// the record before a resume.
    cost: Vec<CostRow>,
    wall: (Instant, f64),
}

impl Files<'_> {
    /// The cost record of the run this one continues: its rows up to the
    /// engine's step (a record from before a resume, or of the finished run
    /// being extended), else a first row here at wall 0.
    fn resume_cost(&mut self, engine: &Engine) {
        let path = self.stage.out.join(COST_FILE);
        if path.exists() {
            // An unreadable record is no reason to stop a run: it starts again.
            self.cost = read_cost(&path).unwrap_or_default();
            self.cost.retain(|r| r.step <= engine.step());
        }
        self.wall.1 = self.cost.last().map_or(0.0, |r| r.wall_s);
        self.cost_row(engine);
    }

    /// A cost row at the engine's step (replacing one at the same step).
    fn cost_row(&mut self, engine: &Engine) {
        let row = CostRow {
            t: self.stage.proto.time_of(engine.step()),
            step: engine.step(),
            wall_s: self.wall.1 + self.wall.0.elapsed().as_secs_f64(),
            n_steps: engine.n_steps(),
            event_steps: engine.event_steps(),
            collisions: engine.collisions(),
            contacts: engine.n_contacts() as u64,
        };
        if self.cost.last().is_some_and(|r| r.step == row.step) {
            self.cost.pop();
        }
        self.cost.push(row);
    }

    fn write_thermo(&self) -> Result<(), OutputError> {
        self.stage.write_thermo(&self.rows, self.n)
    }

    /// The step that ends the relaxation, if the run has one.
    fn relax_end(&self) -> Option<u64> {
        Some(self.stage.proto.n_relax()).filter(|&n| n > 0)
    }
}

impl Observer for Files<'_> {
    fn thermo(&mut self, row: &ThermoRow) -> Result<(), OutputError> {
        self.rows.push(*row);
        let k = self.rows.len() as u64 - 1;
        if self.echo > 0 && k.is_multiple_of(self.echo) {
            // The column names first and again every 40 lines.
            // Under a run, each line names its member (members run side by side).
            let tag = progress::label();
            let tag = if tag.is_empty() {
                tag
            } else {
                format!("{tag}: ")
            };
            let head = if self.echoed.is_multiple_of(40) {
                format!("{tag}{}\n", thermo_header())
            } else {
                String::new()
            };
            progress::print_above(&format!("{head}{tag}{}\n", thermo_line(row)));
            self.echoed += 1;
        }
        Ok(())
    }

    fn snapshot(&mut self, engine: &Engine, index: usize, _t: f64) -> Result<(), OutputError> {
        self.cost_row(engine);
        let phase = self.stage.proto.phase_of(engine.step());
        let path = self.stage.out.join(format!("snap_{index:03}.parquet"));
        Ok(write_snapshot(
            &path,
            &engine.particles(),
            &self.stage.meta_at(engine, phase),
        )?)
    }

    fn checkpoint_due(&mut self, step: u64) -> bool {
        // Steps of the adaptive rule may jump over a multiple of k; every
        // step lands on the relaxation's end.
        self.ckpt_steps
            .is_some_and(|k| k > 0 && step / k > self.last_ckpt_step / k)
            || self.last_ckpt.elapsed() >= self.ckpt_every
            || self.relax_end() == Some(step)
    }

    fn checkpoint(&mut self, engine: &Engine) -> Result<(), OutputError> {
        // Thermo first: a crash between the two writes leaves thermo rows
        // past the checkpoint, which the resume drops (and cost rows, which
        // it drops too).
        self.write_thermo()?;
        self.cost_row(engine);
        write_cost(
            &self.stage.out.join(COST_FILE),
            &self.cost,
            engine.n_particles(),
        )?;
        let phase = self.stage.proto.phase_of(engine.step());
        let t = checkpoint_table(engine.state(), &self.stage.meta_at(engine, phase));
        // The relaxed state before the checkpoint: a run stopped between the
        // two resumes from an earlier checkpoint and writes it again. In the
        // other order it left a checkpoint at the relaxation's end and no
        // relaxed state, which the resumed run never wrote.
        if self.relax_end() == Some(engine.step()) {
            t.write(&self.stage.relaxed_path())?;
        }
        t.write(&self.stage.checkpoint_path())?;
        self.last_ckpt = Instant::now();
        self.last_ckpt_step = engine.step();
        Ok(())
    }

    fn stop_requested(&mut self) -> bool {
        self.stop.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn progress(&mut self, engine: &Engine, step: u64, _total: u64) {
        let (t0, s0, b0) = self.rate;
        let el = t0.elapsed().as_secs_f64();
        // The first call sets a message at once (a log's first line has one),
        // and a log line gets the t of the step it is written at.
        let refresh = el > 0.5 || (self.fresh && el > 0.0);
        let (n, proto) = (self.n, &self.stage.proto);
        let made = self.pb.set_position_with(step, refresh, || {
            let rate = if el > 0.0 {
                (engine.n_steps() - s0) as f64 * n / el
            } else {
                0.0
            };
            let t = proto.time_of(step);
            let temp = 2.0 * engine.kinetic_energy() / (3.0 * n);
            let dt = proto.dt * engine.last_cost().stride as f64;
            let mut msg = format!(
                "t = {t:.2}, T = {temp:.3e}, dt = {dt:.2e}, {} contacts, {:.1} M particle-steps/s",
                engine.n_contacts(),
                rate / 1e6
            );
            // Base steps cost orders of magnitude less late than hot: in
            // the relaxation its own end at its recent rate is what can be
            // told; in the cooling, the end at the recent cost per decade
            // of t.
            if let Some(s) = relax_left_secs(proto.n_relax(), (b0, step), el) {
                msg.push_str(&format!(", t = 0 in {}, ETA ?", progress::fmt_secs(s)));
            } else {
                let left = cooling_left_secs(proto.time_of(b0), t, el, proto.t_end);
                msg.push_str(&match left {
                    Some(s) => format!(
                        ", ETA ~{} (at this cost per decade of t)",
                        progress::fmt_secs(s)
                    ),
                    None => ", ETA ?".to_string(),
                });
            }
            msg
        });
        if made {
            self.fresh = false;
            self.rate = (Instant::now(), engine.n_steps(), step);
        }
    }
}

/// The key of μ in md's files, as in the cache keys.
const MU: &str = "ensemble.mu";

/// The keys of a run with friction `mu` and protocol `p`, spelled as the
/// cache keys spell them (`ensemble.mu`, `protocol.<field>`): every field
/// of `p` but `checkpoint_secs` (when a checkpoint is written, not what is
/// computed), the ones the md key leaves out at their default
/// (`IN_KEY_UNLESS`: the files of md 0.5 have no such keys) left out there
/// too.
fn protocol_meta(mu: f64, p: &Protocol) -> Vec<(String, String)> {
    let mut meta = vec![(MU.to_string(), mu.to_string())];
    for (k, v) in crate::file::params::fields(p) {
        let v = v.key_text();
        let unless =
            |(n, d, _): &(&str, &str, &str)| n.strip_prefix("protocol.") == Some(&k) && *d == v;
        if k != "checkpoint_secs" && !crate::file::params::IN_KEY_UNLESS.iter().any(unless) {
            meta.push((format!("protocol.{k}"), v));
        }
    }
    meta
}

/// The spelling of a run parameter in md's files written before
/// 2026-12-24 (`md.mu`, `md.dt_max`, ...), read where a file lacks the
/// one spelling.
fn legacy_key(k: &str) -> Option<String> {
    if k == MU {
        return Some("md.mu".into());
    }
    k.strip_prefix("protocol.").map(|f| format!("md.{f}"))
}

/// A run parameter of a saved file: its key, or in a file written
/// before, the legacy key ([`legacy_key`]).
pub(crate) fn saved_param<'t>(t: &'t Table, k: &str) -> Result<&'t str, grancool_io::FileError> {
    t.meta_str(k)
        .or_else(|e| legacy_key(k).and_then(|old| t.meta_str(&old).ok()).ok_or(e))
}

/// A file's run parameters in the one spelling: each legacy key of μ and
/// of a protocol field renamed, its value kept, so that a file of before
/// is rewritten as a new one is written. A numeric `md.collisions` is the
/// collision count checkpoints once stored under that key, not the
/// protocol's collision mode: it stays.
fn respell(t: &mut Table) {
    let fields = crate::file::params::fields(&Protocol::default());
    let keys = std::iter::once(MU.to_string())
        .chain(fields.into_iter().map(|(k, _)| format!("protocol.{k}")));
    for k in keys {
        let Some(old) = legacy_key(&k) else { continue };
        let count = k == "protocol.collisions"
            && t.meta.get(&old).is_some_and(|v| v.parse::<u64>().is_ok());
        if !count
            && !t.meta.contains_key(&k)
            && let Some(v) = t.meta.remove(&old)
        {
            t.meta.insert(k, v);
        }
    }
}

/// Wall seconds left to the relaxation's end (base step `n_relax`) at the
/// rate of the base steps `from`..`to` made in `secs`; None past it or
/// without a rate.
fn relax_left_secs(n_relax: u64, (from, to): (u64, u64), secs: f64) -> Option<f64> {
    (to < n_relax && to > from && secs > 0.0)
        .then(|| (n_relax - to) as f64 * secs / (to - from) as f64)
}

/// Seconds left to `t_end` from a window that took `secs` from time `from`
/// to `to` of the cooling, at the window's cost per decade of t. In free
/// cooling the collision rate falls as √T ∝ 1 / t (Haff's law), so the
/// late stage, which costs its collisions, costs about the same per decade
/// (docs/benchmarks.md measured 448 s for t = 100-1000 and 535 s for
/// 0.46 of the next decade in one member: within 3x). None before t = 1,
/// where the dense gas costs its steps instead.
fn cooling_left_secs(from: f64, to: f64, secs: f64, t_end: f64) -> Option<f64> {
    (from >= 1.0 && to > from && secs > 0.0 && t_end >= to)
        .then(|| secs * (t_end / to).ln() / (to / from).ln())
}

/// A flag set when SIGTERM or SIGUSR1 arrives (the signals Slurm sends at
/// a time limit, `sbatch --signal=USR1@120`): the run then checkpoints and
/// stops cleanly instead of dying mid-step.
fn stop_flag() -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    crate::term::stop::flag()
}

#[cfg(test)]
mod tests {
    use super::{
        MU, cooling_left_secs, legacy_key, protocol_meta, relax_left_secs, respell, saved_param,
    };

    #[test]
    fn the_cooling_eta_follows_the_cost_per_decade() {
        // A run whose wall time grows as 60 s per decade of t: from any
        // window, the rest of the run to t = 1e4.
        let wall = |t: f64| 60.0 * t.log10();
        for (a, b) in [(1.0, 2.0), (30.0, 31.0), (500.0, 900.0)] {
            let left = cooling_left_secs(a, b, wall(b) - wall(a), 1e4).unwrap();
            let want = wall(1e4) - wall(b);
            assert!(
                (left - want).abs() < 1e-9 * want,
                "{a}-{b}: {left} against {want}"
            );
        }
        // Nothing from the dense start, an empty window or past the end.
        assert_eq!(cooling_left_secs(0.5, 2.0, 3.0, 1e4), None);
        assert_eq!(cooling_left_secs(5.0, 5.0, 3.0, 1e4), None);
        assert_eq!(cooling_left_secs(5.0, 6.0, 0.0, 1e4), None);
        assert_eq!(cooling_left_secs(5.0, 6.0, 3.0, 5.5), None);
        assert_eq!(cooling_left_secs(5.0, 6.0, 3.0, 6.0), Some(0.0));
    }
    use grancool_md::{Collisions, EngineMode, Protocol, Scheme};

    /// The files' keys as md 0.5.1 listed them by hand: the list the
    /// fields must give, so that every file and checkpoint written before
    /// reads back.
    fn by_hand(mu: f64, p: &Protocol) -> Vec<(String, String)> {
        let mut v = vec![
            ("md.t_relax", p.t_relax.to_string()),
            ("md.t_end", p.t_end.to_string()),
            ("md.mu", mu.to_string()),
            ("md.dt", p.dt.to_string()),
            (
                "md.dt_max",
                p.dt_max.map_or("none".into(), |m| m.to_string()),
            ),
            (
                "md.dt_steps_per_contact",
                p.dt_steps_per_contact.to_string(),
            ),
            ("md.skin", p.skin.to_string()),
            ("md.scheme", p.scheme.name().to_string()),
            ("md.engine", p.engine.name().to_string()),
            ("md.thermo_every", p.thermo_every.to_string()),
            (
                "md.snapshots_per_decade",
                p.snapshots_per_decade.to_string(),
            ),
            ("md.snapshot_t_min", p.snapshot_t_min.to_string()),
        ];
        if p.collisions != Collisions::Stepped {
            v.push(("md.collisions", p.collisions.name().to_string()));
        }
        if let Some(d) = p.dt_relax {
            v.push(("md.dt_relax", d.to_string()));
        }
        let mut v: Vec<(String, String)> = v.into_iter().map(|(k, x)| (k.to_string(), x)).collect();
        v.sort();
        v
    }

    #[test]
    fn a_checkpoint_keeps_every_protocol_key_its_run_is_checked_by() {
        // The engine's own keys once took the protocol's `md.collisions`
        // (the collision count over the mode), and no run of
        // `collisions: exact` could resume: no counter may overwrite one.
        use grancool_core::{Model, Particles, RunMeta, SimBox};
        let b = SimBox::new(10.0).unwrap();
        let mut pts = Particles::default();
        pts.push(0, [1.0, 1.0, 1.0], [0.1, 0.0, 0.0]);
        pts.push(1, [5.0, 5.0, 5.0], [-0.1, 0.0, 0.0]);
        let p = Protocol {
            dt_max: Some(0.004),
            dt_relax: Some(0.001),
            collisions: Collisions::Exact,
            engine: EngineMode::Event,
            ..Protocol::default()
        };
        let model = Model {
            mu: 0.1,
            ..Model::default()
        };
        let engine = grancool_md::Engine::new(pts, b, p.md_params(model).unwrap()).unwrap();
        let mut meta = RunMeta::new(b, 1, model, p.dt, "test");
        let keys = protocol_meta(0.1, &p);
        meta.extra.extend(keys.iter().cloned());
        let t = crate::formats::checkpoint::checkpoint_table(engine.state(), &meta);
        for (k, v) in keys {
            assert_eq!(t.meta_str(&k).unwrap(), v, "{k}");
        }
        // A checkpoint of before 2026-12-24 (a stepped run: no mode key)
        // held its count as `md.collisions`: read as the count.
        let mut old = crate::formats::checkpoint::checkpoint_table(engine.state(), &meta);
        old.meta.remove("md.n_collisions");
        old.set_meta("md.collisions", 123_u64);
        let (state, _) = crate::formats::checkpoint::checkpoint_state(&old).unwrap();
        assert_eq!(state.collisions, 123);
    }

    #[test]
    fn the_files_keys_are_the_protocols_fields_as_listed_before() {
        let other = Protocol {
            t_relax: 10.0,
            t_end: 3000.0,
            dt: 0.00025,
            dt_max: Some(0.004),
            dt_relax: Some(0.001),
            dt_steps_per_contact: 16.0,
            thermo_every: 100,
            snapshots_per_decade: 7,
            snapshot_t_min: 1e-5,
            skin: 0.3,
            scheme: Scheme::HalfStep,
            engine: EngineMode::Event,
            collisions: Collisions::Exact,
            checkpoint_secs: 5.0,
            ..Protocol::default()
        };
        for (mu, p) in [(0.1, Protocol::default()), (0.15, other)] {
            // The one spelling now; the same keys once spelled as before.
            let meta = protocol_meta(mu, &p);
            assert!(
                meta.iter()
                    .all(|(k, _)| k == MU || k.starts_with("protocol.")),
                "{meta:?}"
            );
            let mut got: Vec<(String, String)> = meta
                .into_iter()
                .map(|(k, v)| (legacy_key(&k).unwrap(), v))
                .collect();
            got.sort();
            assert_eq!(got, by_hand(mu, &p));
        }
    }

    #[test]
    fn a_file_of_before_reads_and_is_respelled_with_its_values() {
        let p = Protocol {
            dt_max: Some(0.004),
            collisions: Collisions::Exact,
            ..Protocol::default()
        };
        let mut t = grancool_io::Table::default();
        for (k, v) in by_hand(0.1, &p) {
            t.set_meta(&k, v);
        }
        // Each key of the one spelling reads its legacy value.
        for (k, v) in protocol_meta(0.1, &p) {
            assert_eq!(saved_param(&t, &k).unwrap(), v, "{k}");
        }
        assert!(saved_param(&t, "protocol.no_such").is_err());
        respell(&mut t);
        let mut want = protocol_meta(0.1, &p);
        want.sort();
        let got: Vec<(String, String)> = t.meta.clone().into_iter().collect();
        assert_eq!(got, want, "every key renamed, every value kept");
        // A checkpoint's collision count under `md.collisions` stays put.
        let mut c = grancool_io::Table::default();
        c.set_meta("md.collisions", 123_u64);
        respell(&mut c);
        assert_eq!(c.meta_str("md.collisions").unwrap(), "123");
        assert!(c.meta_str("protocol.collisions").is_err());
    }

    #[test]
    fn the_relaxations_end_at_its_recent_rate() {
        // 1000 base steps in 10 s, 9000 left: 90 s.
        assert_eq!(relax_left_secs(10_000, (0, 1000), 10.0), Some(90.0));
        // The recent rate, not the average since the start.
        assert_eq!(relax_left_secs(10_000, (8000, 9000), 2.0), Some(2.0));
        // Past the relaxation, without one, or no steps made: nothing.
        assert_eq!(relax_left_secs(10_000, (9000, 10_000), 2.0), None);
        assert_eq!(relax_left_secs(0, (0, 10), 2.0), None);
        assert_eq!(relax_left_secs(10_000, (500, 500), 2.0), None);
        assert_eq!(relax_left_secs(10_000, (0, 500), 0.0), None);
    }
}
