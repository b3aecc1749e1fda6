//! The stages as functions over files: each reads its inputs, calls its
//! pure crate and writes its outputs (atomically, through grancool-io).
//! The runner's executors and the single-stage commands both call these.

pub mod coarse;
pub mod correlate;
pub mod init;
pub mod md;
pub mod scale;
