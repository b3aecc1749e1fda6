//! # grancool-pipeline
//!
//! The pipeline runner, at the edge of the pipeline with the CLI: a YAML
//! file becomes a plan (members × stages, each with a content-addressed
//! cache key), an executor computes the missing entries, and the ensemble's
//! results are published and reported. Only this crate and the CLI know
//! about YAML, caches and paths; the stage crates stay pure.
//!
//! The crate is four rooms and the stages, each a folder; only what the
//! CLI calls is public, from this file:
//!
//! - `file/`: the pipeline file (`config`: sections, validation, `--set`),
//!   the parameter structs as data (`params`: fields for keys and sets), the
//!   single-stage `--params` layers (`paramfile`).
//! - `cache/`: the typed stages, the members and their keys (`plan`), one
//!   typed record per stage, what its key is made of and its manifest reads
//!   back as (`record`), the entries, manifests, freshness checks and locks
//!   (`store`).
//! - `exec/`: who computes the members' chains (`executor`: the local one,
//!   K members at once; `slurm`: a job array and a dependent ensemble job),
//!   each stage's computation from its typed record (`stage`), one pass
//!   over the plan (`run`), and `status`/`dag`/`gc` (`inspect`).
//! - `results/`: the results folder, swapped in whole (`publish`), the
//!   report page (`page`) and two ensembles side by side (`compare`).
//! - `term/`: messages and stdout (`ui`), progress bars (`progress`),
//!   SIGTERM, SIGUSR1 and SIGINT as one stop request (`stop`).
//! - `formats/`: the stage-typed file schemas (thermo, checkpoint, grid,
//!   correlation, scaling) over grancool-io's `Table`.
//! - [`stages`]: each stage as a function over files, calling its pure
//!   crate (init, md, coarse, correlate, scale).
//!
//! The rooms import each other downwards only (`use crate::room`):
//! `exec` → `results` → `cache` → `file`; `exec` → `stages` → `file`;
//! `formats` and `term` below all but `file`. A test reads the imports and
//! fails on one that runs upwards.
//! Everything inside is `pub(crate)` unless this file exports it.
//!
//! Cache entries: `<stage>/<key>/` holds the stage's files and
//! `manifest.txt` (the key, the stage, the version, the wall seconds, the
//! parameters as `param k=v` lines, the SHA-256 of every file, and an end
//! line hashing all before it). A stage runs in `<key>.partial/`; a killed
//! stage leaves no entry that looks finished, and a killed md resumes from
//! the checkpoint in its partial folder. An entry whose files do not match
//! its manifest is recomputed.

mod cache;
mod exec;
mod file;
mod formats;
mod results;
pub mod stages;
mod term;

pub use cache::plan::{Member, Stage, members, select};
pub use cache::store::{Cache, Entry, Lock, Verify, set_lock_timeout, sorted_files};
pub use exec::inspect::{StatusRow, dag, gc, status, variants};
pub use exec::run::{RunOpts, run};
pub use file::config::{
    ExecutorKind, Pipeline, allow_long_runs, load, load_with, set_allow_long_runs,
};
pub use file::paramfile::Layers;
pub use formats::grid::{GridFile, read_grid};
pub use formats::scaling::{read_rows, rows_table};
pub use results::compare::run as compare;
pub use results::page::run as report;
pub use results::publish::result_tables;
pub use results::study::{cost_report, run as study};
pub use term::progress::{Bar, bar as progress_bar, init as init_progress};
pub use term::stop::flag as stop_flag;
pub use term::ui::{Ui, err_line, out, shown, stdout_error};

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;
    use std::path::Path;

    /// The rooms each room may import (`crate::room`), downwards only.
    const MAY_IMPORT: [(&str, &[&str]); 7] = [
        ("file", &[]),
        ("cache", &["file", "formats"]),
        ("term", &[]),
        ("formats", &[]),
        ("stages", &["file", "formats", "term"]),
        ("results", &["cache", "file", "formats", "term"]),
        (
            "exec",
            &["cache", "file", "formats", "results", "stages", "term"],
        ),
    ];

    fn sources(dir: &Path, out: &mut Vec<(String, String)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                sources(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push((
                    p.display().to_string(),
                    std::fs::read_to_string(&p).unwrap(),
                ));
            }
        }
    }

    #[test]
    fn the_rooms_import_each_other_downwards_only_and_never_through_the_root() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let rooms: BTreeSet<&str> = MAY_IMPORT.iter().map(|r| r.0).collect();
        let mut seen = 0;
        for (room, allowed) in MAY_IMPORT {
            let mut files = Vec::new();
            sources(&src.join(room), &mut files);
            assert!(!files.is_empty(), "{room}: no sources");
            for (path, text) in &files {
                for (k, _) in text.match_indices("crate::") {
                    let word: String = text[k + 7..]
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '{')
                        .collect();
                    assert!(
                        rooms.contains(word.as_str()),
                        "{path}: `crate::{word}` reaches through the crate root, not a room"
                    );
                    assert!(
                        word == room || allowed.contains(&word.as_str()),
                        "{path}: the {room} room imports {word}, which sits above it"
                    );
                    seen += 1;
                }
            }
        }
        assert!(seen > 30, "only {seen} imports read");
    }

    /// `super::` paths obey the same rule: one that climbs to the crate
    /// root and names a room names one its room may import.
    #[test]
    fn super_paths_reach_only_the_rooms_a_room_may_import() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let rooms: BTreeSet<&str> = MAY_IMPORT.iter().map(|r| r.0).collect();
        for (room, allowed) in MAY_IMPORT {
            let mut files = Vec::new();
            sources(&src.join(room), &mut files);
            for (path, text) in &files {
                for (k, _) in text.match_indices("super::") {
                    // The first word after the run of `super::`.
                    let mut rest = &text[k..];
                    while let Some(r) = rest.strip_prefix("super::") {
                        rest = r;
                    }
                    let word: String = rest
                        .chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect();
                    if rooms.contains(word.as_str()) {
                        assert!(
                            word == room || allowed.contains(&word.as_str()),
                            "{path}: `super::…{word}`: the {room} room imports {word}, which \
                             sits above it"
                        );
                    }
                }
            }
        }
    }
}
