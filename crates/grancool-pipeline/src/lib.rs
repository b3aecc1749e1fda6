//! # grancool-pipeline
//!
//! The pipeline runner, at the edge of the pipeline with the CLI: a YAML
//! file becomes a plan (members × stages, each with a content-addressed
//! cache key), an executor computes the missing entries, and the ensemble's
//! results are published and reported. Only this crate and the CLI know
//! about YAML, caches and paths; the stage crates stay pure.
//!
//! - [`config`]: the pipeline file, its defaults and its validation.
//! - [`plan`]: the typed [`Stage`]s, the [`Member`]s and their cache keys
//!   (every parameter and constant that changes a result, and the versions
//!   of the crates that compute it).
//! - [`cache`]: entries under `data/cache/<stage>/<key>/`, committed by
//!   rename after their manifest; per-entry [`Lock`]s (flock), so
//!   concurrent runs on a shared file system never compute one twice.
//! - [`stages`]: each stage as a function over files, calling its pure crate
//!   (init, md, coarse, correlate, scale).
//! - [`executor`]: who computes the members' chains: [`executor::Local`]
//!   (K members at once, each with its share of the threads) or
//!   [`executor::Slurm`] (a job array and a dependent ensemble job).
//! - [`run`]: one pass over the plan: members, then scale, publish and report.
//! - [`publish`]: the results folder, swapped in whole; [`report`] and
//!   [`compare`] read it.
//! - [`inspect`]: `status`, `dag` and `gc`.
//! - [`stop`]: SIGTERM, SIGUSR1 and SIGINT as one stop request.
//!
//! Cache entries: `<stage>/<key>/` holds the stage's files and
//! `manifest.txt` (the key, the stage, the version, the wall seconds, the
//! parameters as `param k=v` lines, the SHA-256 of every file, and an end
//! line hashing all before it). A stage runs in `<key>.partial/`; a killed
//! stage leaves no entry that looks finished, and a killed md resumes from
//! the checkpoint in its partial folder. An entry whose files do not match
//! its manifest is recomputed.

pub mod cache;
pub mod compare;
pub mod config;
pub mod executor;
pub mod inspect;
pub mod paramfile;
pub mod params;
pub mod plan;
pub mod progress;
pub mod publish;
pub mod report;
pub mod run;
pub mod slurm;
pub mod stages;
pub mod stop;
pub mod ui;

pub use cache::{Cache, Entry, Lock};
pub use config::{Pipeline, load, load_with};
pub use plan::{Member, Stage, members};
pub use run::{RunOpts, run};
pub use ui::{Ui, out, shown, stdout_error};
