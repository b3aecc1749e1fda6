//! The pipeline file and the parameters: its sections, validation and
//! `--set` (`config`), the stages' parameter structs as data (`params`),
//! the single-stage `--params` layers (`paramfile`), a struct's fields
//! straight from its `Serialize` (`fields`).

pub(crate) mod config;
pub(crate) mod fields;
pub(crate) mod paramfile;
pub(crate) mod params;
