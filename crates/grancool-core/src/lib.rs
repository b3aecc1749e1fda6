//! # grancool-core
//!
//! The pure core that every stage of the grancool pipeline shares
//! (init → md → coarse → correlate → scale → report). It holds data and
//! closed-form physics only; it reads and writes no files.
//!
//! - [`Model`]: the pair potential of physics §1 (hard core `r1`, soft shell up to
//!   `r2`, amplitude `v0_shell`, mass `mass`) with its energy and force.
//! - [`SimBox`]: the cubic periodic box of side `l` (minimum image).
//! - [`Particles`]: structure-of-arrays storage of ids, positions, velocities.
//! - [`pair_closer_than`]: the first pair of centres closer than a distance.
//! - [`estimator`]: the length estimators, defined once (column, words, fits).
//! - [`RunMeta`]: the identity of a state (time, step, seed, parameters,
//!   provenance) that travels with every snapshot file.
//!
//! Units are the paper's: lengths in R1, energies in V0 (numerically, since
//! `v0_shell` = 10 is kept as given), time in sqrt(m R1² / V0), k_B = 1.

pub mod estimator;
mod model;
mod overlap;
mod particles;
mod simbox;

pub use model::{Model, ParamError, validate_positive};
pub use overlap::pair_closer_than;
pub use particles::{Particles, RunMeta, gather};
pub use simbox::{SimBox, min_image};

/// The grancool version, written into every output's provenance.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
