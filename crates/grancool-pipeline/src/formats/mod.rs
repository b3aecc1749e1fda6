//! The stage-typed file formats: each stage's rows (thermo, checkpoints,
//! grids, correlation tables, the scaling table) to and from grancool-io's
//! [`grancool_io::Table`], one module per schema (docs/schemas.md). They sit
//! here, above the stage crates, so that grancool-io, the generic file
//! layer, sits below them.

pub(crate) mod checkpoint;
pub(crate) mod correlation;
pub(crate) mod cost;
pub(crate) mod grid;
pub(crate) mod scaling;
pub(crate) mod thermo;
