//! # grancool-io
//!
//! The file edge of the grancool pipeline. Every stage passes its data to the
//! next as Parquet files written here: particle snapshots (init → md → coarse)
//! and long tables (thermo, grids, correlations, scaling results). The pure
//! crates (core, init, md, coarse, correlate, scaling) never touch files.
//!
//! - [`Table`]: a column table with key-value metadata, written with the
//!   `arrow` and `parquet` crates and read back with type and presence checks.
//! - [`write_snapshot`] / [`read_snapshot`]: the snapshot format documented in
//!   `docs/schemas.md` (columns `id x y z vx vy vz`, keys below).
//! - [`units`]: the unit of every column of every schema.
//! - The stage-typed schemas (thermo, checkpoints, grids, correlation tables,
//!   the scaling table) are grancool-pipeline's `formats`: this crate sits
//!   below the stages and knows only particles, tables and files.
//! - [`write_gsd`]: HOOMD-blue's GSD trajectory format (for `grancool export`).
//! - [`atomic_write`]: every file goes to a temporary name in the same folder
//!   and is renamed into place, so a crash never leaves a half-written file
//!   under the final name.
//!
//! Every error names the file, the column or key (where there is one) and the
//! problem.

mod atomic;
mod error;
mod gsd;
mod snapshot;
mod table;
pub mod units;

pub use atomic::{atomic_write, read_regular, refuse_special};
pub use error::{Cause, FileError};
pub use gsd::{GsdChunk, GsdData, gsd_bytes, write_gsd};
pub use snapshot::{
    SNAPSHOT_SCHEMA, read_snapshot, snapshot_from_table, snapshot_table, write_snapshot,
};
pub use table::{Column, Table};

/// This crate's version: every stage's files are written through it, so it
/// is in every stage's cache key.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
