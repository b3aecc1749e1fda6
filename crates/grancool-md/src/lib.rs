//! # grancool-md
//!
//! Second stage of the pipeline (init → **md** → coarse → correlate → scale):
//! the molecular-dynamics engine of SPEC §1-3, as pure data in, data out. It
//! reads and writes no files; the CLI's `md` stage feeds it a snapshot and
//! stores what the [`Observer`] hands out (snapshots, thermo rows,
//! checkpoints).
//!
//! ## Integration scheme
//! Velocity Verlet for the conservative shell force, with the solid friction
//! as a separate impulse sub-step at fixed positions (operator splitting):
//!
//! ```text
//! v += F_n dt / 2m;  x += v dt;  F_n = F_n(x);  v += F_n dt / 2m;  friction(dt)   (Scheme::Split)
//! v += F_n dt / 2m;  x += v dt;  F_n = F_n(x);  friction(dt);  v += F_n dt / 2m   (Scheme::HalfStep)
//! ```
//!
//! `Split` takes the friction direction from the velocity after the full
//! conservative step (a predictor of v(t + dt)); `HalfStep` from the
//! half-step velocity v(t + dt/2). Both are first order in the friction; the
//! tests show the measured observables (T(t), W_friction, contacts) agree
//! between them and with dt / 2.
//!
//! The friction sub-step gives every pair (i, j) inside the shell the impulse
//! J = min(μ |F_n| dt, m |v_rel| / (n_i + n_j)) along v_rel = v_i − v_j (onto j,
//! the opposite onto i), all pairs at once from the same velocities, where
//! n_i counts the shell contacts of i. The cap is the stick limit (a pair's
//! own impulse at most stops its relative velocity, never reverses it), and
//! with n_i + n_j in place of 2 it also guarantees that the simultaneous
//! impulses of a particle's several contacts never add energy (Cauchy-Schwarz
//! on Σ |Δv|²). The kinetic energy each sub-step removes is accumulated
//! exactly into `W_friction`, so E_kin + E_pot + W_friction − E_0 measures the
//! Verlet error alone.
//!
//! ## Neighbours
//! A cell list (cells of side ≥ r2 + skin) feeds a full Verlet list (each
//! pair from both sides) rebuilt when some particle has moved more than
//! skin / 2 since the last build. Each particle gathers its own force and
//! friction impulse from its list, so every pass runs in parallel with no
//! scatter; a pair's two sides are computed from the same bits, so Newton's
//! third law holds exactly. At every build the particles are re-sorted by
//! cell, so that neighbours in space are neighbours in memory. Only
//! particles with contacts are kicked and get friction: the cost of those
//! passes falls as the gas cools, and list rebuilds grow rarer.
//!
//! ## Determinism
//! Work is split into fixed chunks of particles whatever the thread count;
//! each particle's sums run over its list in a fixed order, and global sums
//! are taken chunk by chunk in a fixed order. Trajectories and thermo are
//! bit-identical for any `RAYON_NUM_THREADS`, and a state restored with its
//! reference positions ([`EngineState`]) continues bit-identically.

mod engine;
mod protocol;

pub use engine::{Contact, Engine, EngineState, MdError, MdParams, Scheme, StepCost, Timings};
pub use protocol::{Observer, Protocol, RunError, ThermoRow, run};
