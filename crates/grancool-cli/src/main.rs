//! # grancool (the command)
//!
//! The edge of the pipeline that knows about files, paths and terminals: each
//! subcommand reads its inputs (Parquet files, YAML parameter files), calls
//! the pure stage crates and writes its outputs atomically.
//!
//! Errors are printed as one message naming the file, the field and the
//! problem, with exit status 2; no panics or backtraces reach the user.

mod cmd_coarse;
mod cmd_correlate;
mod cmd_edmd;
mod cmd_export;
mod cmd_init;
mod cmd_md;
mod cmd_scale;
mod cmd_structure;

use std::process::ExitCode;

use clap::parser::ValueSource;
use clap::{ArgMatches, CommandFactory, FromArgMatches, Parser, Subcommand};
use grancool_pipeline::ExecutorKind;
use grancool_pipeline::{Stage, StatusRow, Ui, Verify, out};

/// The build, in full: the release, the stage versions that enter the cache
/// keys, and the commit.
const LONG_VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("GRANCOOL_COMMIT"),
    "; stages: init ",
    env!("GRANCOOL_INIT_VERSION"),
    ", md ",
    env!("GRANCOOL_MD_VERSION"),
    ", scaling ",
    env!("GRANCOOL_SCALING_VERSION"),
    ")"
);

// Each bool is one independent command-line switch.
#[allow(clippy::struct_excessive_bools)]
#[derive(Parser)]
#[command(
    name = "grancool",
    version = LONG_VERSION,
    about = "Free cooling of frictional granular gases: MD, coarse-graining, ordering analysis"
)]
struct Cli {
    /// Draw progress bars even when stderr is not a terminal.
    #[arg(long, global = true)]
    progress: bool,
    /// When stderr is not a terminal (a batch log), write a progress line at
    /// most every this many seconds; 0 writes none.
    #[arg(long, global = true, default_value_t = 60.0, value_name = "SECS")]
    progress_every: f64,
    /// Print nothing but errors.
    #[arg(long, short, global = true)]
    quiet: bool,
    /// Allow md runs of more than 1e10 base steps ((t_relax + t_end) / dt),
    /// refused otherwise as a likely slip in dt or t_end.
    #[arg(long, global = true)]
    allow_long_runs: bool,
    /// Give up waiting for a cache entry another run holds after this many
    /// seconds (exit 2) [default: wait until it is free].
    #[arg(long, global = true, value_name = "SECS")]
    lock_timeout: Option<f64>,
    /// Print the stages' own lines under `run` and the engine's
    /// diagnostics (where md's time went, the event queue), and every row
    /// of the analysis.
    #[arg(long, short, global = true, conflicts_with = "quiet")]
    verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Initial state: random non-overlapping placement, equal speeds (physics §3, steps 1-2).
    Init(cmd_init::InitArgs),
    /// Elastic relaxation then frictional cooling, with snapshots, thermo and checkpoints (physics §3).
    Md(cmd_md::MdArgs),
    /// A snapshot's late stage by the event-driven engine without a global step (each isolated contact one exact event): its speed and how its contacts went.
    Edmd(cmd_edmd::EdmdArgs),
    /// Snapshots onto the M³ grid: counts, mean velocities, order parameter (physics §4).
    Coarse(cmd_coarse::CoarseArgs),
    /// C(r), S(k) and L_v of grid files, by FFT (physics §5).
    Correlate(cmd_correlate::CorrelateArgs),
    /// Growth exponent, collapse, Porod tail and cooling law of an ensemble (physics §6).
    Scale(cmd_scale::ScaleArgs),
    /// Run a pipeline file: every stage of every member that is not cached, then the ensemble analysis.
    #[command(allow_negative_numbers = true)]
    Run {
        /// The pipeline YAML file.
        pipeline: std::path::PathBuf,
        /// Recompute only this stage (init, md, coarse, correlate, scale) from cached inputs.
        #[arg(long, value_parser = Stage::parse)]
        stage: Option<Stage>,
        /// Recompute this stage and every stage after it.
        #[arg(long, value_parser = Stage::parse, conflicts_with = "stage")]
        force: Option<Stage>,
        /// Say what would be computed, with estimated times; compute nothing.
        #[arg(long)]
        dry_run: bool,
        /// Change a key for this run: `--set protocol.t_end=400` (repeatable;
        /// recorded in the results' published.txt).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Compute only the members matching `mu=0.1,seed=2` (keys mu, seed, n).
        #[arg(long)]
        only: Option<String>,
        /// Members computed at once by the local executor, each with its
        /// share of the threads (RAYON_NUM_THREADS or the cores) [default:
        /// the file's executor.jobs, or 1].
        #[arg(long)]
        jobs: Option<usize>,
        /// Where the members are computed: local, or slurm (a job array and
        /// an ensemble job; prints the job ids and returns) [default: the
        /// file's executor.kind, or local].
        #[arg(long, value_parser = ExecutorKind::parse)]
        executor: Option<ExecutorKind>,
        /// Print md's thermo table on stdout as it runs, every K-th row
        /// (`--thermo` alone: every row), each line led by its member:
        /// the table each md entry keeps in thermo.log.
        #[arg(long, value_name = "K", num_args = 0..=1, default_value_t = 0, default_missing_value = "1")]
        thermo: u64,
        /// With --dry-run: also estimate md from the cost records of this
        /// pipeline file's cached md runs (scaled by N: a larger box from a
        /// smaller one's runs; repeatable).
        #[arg(long, value_name = "PIPELINE", requires = "dry_run")]
        costs_from: Vec<std::path::PathBuf>,
    },
    /// Snapshots as extended XYZ, a LAMMPS dump or GSD (OVITO, VMD, ase, HOOMD-blue): a pipeline member's, or given files.
    Export(cmd_export::ExportArgs),
    /// The long waves of snapshots: particle S(k) at the smallest shells and the void fraction.
    Structure(cmd_structure::StructureArgs),
    /// Cache entries none of the given pipelines uses: listed, removed with --yes (another pipeline's only with --all).
    Gc {
        /// The pipeline YAML files whose entries to keep (one data folder).
        #[arg(required = true)]
        pipelines: Vec<std::path::PathBuf>,
        /// Remove them (without it, only say what would go).
        #[arg(long)]
        yes: bool,
        /// Also the entries of pipelines not named (and of none recorded);
        /// without it they are listed and kept.
        #[arg(long)]
        all: bool,
    },
    /// The cost per decade of t of md runs: wall seconds, collisions and the time a collision, from each folder's cost.csv.
    Cost {
        /// md output folders (or md cache entries).
        #[arg(required = true)]
        dirs: Vec<std::path::PathBuf>,
    },
    /// A pipeline's `run --set` experiments: each results folder, the keys it differs by, and its L_v exponents.
    Variants {
        /// The pipeline YAML file.
        pipeline: std::path::PathBuf,
    },
    /// The stage graph of a pipeline, with each entry's state (text, or DOT for Graphviz).
    Dag {
        /// The pipeline YAML file.
        pipeline: std::path::PathBuf,
        /// Write Graphviz DOT (`grancool dag p.yaml --dot | dot -Tpng > dag.png`).
        #[arg(long)]
        dot: bool,
    },
    /// Show every stage of every member of a pipeline as fresh, stale or missing.
    Status {
        /// The pipeline YAML file.
        pipeline: std::path::PathBuf,
        /// One JSON object a line (who, stage, state, key, pending).
        #[arg(long)]
        json: bool,
        /// Exit with status 1 when a run would compute anything (for scripts).
        #[arg(long)]
        check: bool,
        /// Hash every cached file (by default a file is hashed only where
        /// its size or modification time is not its manifest's).
        #[arg(long)]
        verify: bool,
        /// The variant run with these `--set` changes (its own results).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Draw the figures and write report.md and index.html from a pipeline's results.
    Report {
        /// The pipeline YAML file (its results must exist).
        pipeline: std::path::PathBuf,
        /// The box size to report, for a pipeline with several (`ensemble.n`).
        #[arg(long)]
        n: Option<usize>,
        /// The variant run with these `--set` changes (its own results).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Two pipelines' ensembles side by side: T, kurtosis, L_v, L_v,norm, L_vm
    /// and the density's 2π/⟨k⟩ per time with Welch's and the paired test,
    /// alpha, energy residuals, steps taken.
    Compare {
        /// The first pipeline YAML file (its results must exist).
        a: std::path::PathBuf,
        /// The second pipeline YAML file.
        b: std::path::PathBuf,
        /// Output folder [default: <data of a>/results/compare-<a>-<b>/].
        #[arg(long)]
        out: Option<std::path::PathBuf>,
    },
    /// Several pipelines as one study (a study file: the pipelines by label,
    /// the baseline, estimators, windows, the questions, the pairs that
    /// differ in one thing): one number a question with its error budget,
    /// exponents with Student-t intervals, the effective exponents against
    /// t, a page that opens with the answers.
    Study {
        /// The study YAML file (its pipelines' results must exist).
        file: std::path::PathBuf,
        /// Output folder [default: the file's `out`, or <data of the
        /// baseline>/results/study-<name>/].
        #[arg(long)]
        out: Option<std::path::PathBuf>,
    },
    /// A polars SQL query over a pipeline's result tables (thermo, lengths,
    /// correlation, structure, scaling, lengths_mean, correlation_mean, structure_mean).
    Query {
        /// The pipeline YAML file (its results must exist).
        pipeline: std::path::PathBuf,
        /// The SQL query.
        #[arg(required_unless_present = "tables")]
        sql: Option<String>,
        /// List the tables, their columns, types and units instead.
        #[arg(long, conflicts_with = "sql")]
        tables: bool,
        /// The box size to query, for a pipeline with several (`ensemble.n`).
        #[arg(long)]
        n: Option<usize>,
        /// Write the result to a .csv or .parquet file instead of printing it.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
    },
}

/// Every result table of a pipeline: its rows, and each column's type and
/// unit.
fn list_tables(tables: &[(String, grancool_io::Table)]) -> String {
    let mut s = String::new();
    for (name, t) in tables {
        let rows = t.columns.first().map_or(0, |c| c.1.len());
        s.push_str(&format!("{name} ({rows} rows)\n"));
        for (c, col) in &t.columns {
            let ty = match col {
                grancool_io::Column::F64(_) => "f64",
                grancool_io::Column::U32(_) => "u32",
                grancool_io::Column::U64(_) => "u64",
                grancool_io::Column::I64(_) => "i64",
                grancool_io::Column::Str(_) => "string",
            };
            let unit = grancool_io::units::of(c);
            if unit.is_empty() {
                s.push_str(&format!("  {c:<24} {ty}\n"));
            } else {
                s.push_str(&format!("  {c:<24} {ty:<7} {unit}\n"));
            }
        }
    }
    s.push_str("columns are described in docs/schemas.md; units in docs/physics.md, Units\n");
    s
}

/// Bounds on a query: AND/OR terms, parenthesis depth, and the cells of a
/// result shown as text.
const MAX_QUERY_TERMS: usize = 256;
const MAX_QUERY_DEPTH: i64 = 64;
const MAX_TEXT_CELLS: usize = 20_000_000;

fn query(
    yaml: &std::path::Path,
    sql: &str,
    n: Option<usize>,
    out: Option<&std::path::Path>,
    ui: Ui,
) -> anyhow::Result<()> {
    // Queries read; they never change the results.
    let head = sql.trim_start().to_ascii_uppercase();
    let first = head.split_whitespace().next().unwrap_or_default();
    let writes = [
        "INSERT", "UPDATE", "DELETE", "DROP", "CREATE", "ALTER", "TRUNCATE", "COPY",
    ];
    if writes.contains(&first) {
        anyhow::bail!(
            "query: {first} changes tables; the results are read-only: only SELECT (or WITH \
             ... SELECT) queries run here"
        );
    }
    if !(first == "SELECT" || first == "WITH") {
        anyhow::bail!(
            "query: {first:?} is not SQL grancool runs: a query starts with SELECT or WITH"
        );
    }
    if let Some(path) = out {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        if !matches!(ext.as_deref(), Some("csv" | "parquet")) {
            anyhow::bail!(
                "{}: --out writes .csv or .parquet files only",
                path.display()
            );
        }
    }
    let p = grancool_pipeline::load(yaml)?;
    // Queries never change results: no --out into the data folder (its
    // cache entries and published tables).
    if let Some(path) = out {
        let abs = |x: &std::path::Path| {
            std::path::absolute(x).map(|a| {
                a.components()
                    .fold(std::path::PathBuf::new(), |mut acc, c| {
                        match c {
                            std::path::Component::ParentDir => {
                                acc.pop();
                            }
                            std::path::Component::CurDir => {}
                            c => acc.push(c),
                        }
                        acc
                    })
            })
        };
        let data = std::fs::canonicalize(&p.data).or_else(|_| abs(&p.data))?;
        let parent = path.parent().filter(|d| !d.as_os_str().is_empty());
        let dir = parent.map_or_else(
            || std::path::PathBuf::from("."),
            std::path::Path::to_path_buf,
        );
        let target = std::fs::canonicalize(&dir).or_else(|_| abs(&dir))?;
        if target.starts_with(&data) {
            anyhow::bail!(
                "{}: --out is inside the pipeline's data folder {} (its cache and published \
                 results); queries never change them: write elsewhere",
                path.display(),
                p.data.display()
            );
        }
    }
    // The SQL parser recurses on nested conditions: a WHERE of hundreds of
    // ORs would overflow the stack.
    let words: Vec<String> = sql
        .split(|c: char| !c.is_ascii_alphanumeric() && c != '_')
        .map(str::to_ascii_uppercase)
        .collect();
    let joins = words.iter().filter(|w| *w == "AND" || *w == "OR").count();
    let depth = sql
        .chars()
        .scan(0i64, |d, c| {
            *d += match c {
                '(' => 1,
                ')' => -1,
                _ => 0,
            };
            Some(*d)
        })
        .max()
        .unwrap_or(0);
    if joins > MAX_QUERY_TERMS || depth > MAX_QUERY_DEPTH {
        anyhow::bail!(
            "query: {joins} AND/OR terms and parentheses {depth} deep; at most \
             {MAX_QUERY_TERMS} and {MAX_QUERY_DEPTH} (an IN (...) list takes many values in one \
             term)"
        );
    }
    let tables = grancool_pipeline::result_tables(&p, n)?;
    let df = grancool_ensemble::query_tables(&tables, sql).map_err(|e| {
        let msg = e.source.to_string();
        // polars does not widen integer literals in a float IN list.
        let hint = if msg.contains("of type Float64") && msg.contains("of type Int64") {
            " (write numbers compared with a float column with a decimal point: 5.0, not 5)".into()
        } else if msg.contains("relation") && msg.contains("not found") {
            format!(
                " (the tables are {}; `grancool query {} --tables` lists their columns)",
                tables
                    .iter()
                    .map(|t| t.0.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                yaml.display()
            )
        } else {
            String::new()
        };
        anyhow::Error::new(e).context(format!("query{hint}"))
    })?;
    // Text output holds every cell as a string: bounded; Parquet is not.
    let cells = df.height().saturating_mul(df.width());
    let to_parquet = out.is_some_and(|p| p.extension().is_some_and(|e| e == "parquet"));
    if cells > MAX_TEXT_CELLS && !to_parquet {
        anyhow::bail!(
            "query: {} rows of {} columns ({cells} cells) are too many to print or write as \
             CSV (at most {MAX_TEXT_CELLS}); add a LIMIT or a WHERE, or write --out FILE.parquet",
            df.height(),
            df.width()
        );
    }
    match out {
        None => grancool_pipeline::out(&df.render(false)),
        Some(path) if path.extension().is_some_and(|e| e == "csv") => {
            let text = df.render(true);
            grancool_io::atomic_write(path, |mut w| {
                std::io::Write::write_all(&mut w, text.as_bytes())
            })?;
            ui.say(format!("wrote {} ({} rows)", path.display(), df.height()));
        }
        Some(path) => {
            let t = df
                .to_table()
                .map_err(|e| anyhow::Error::new(e).context("query"))?;
            t.write(path)?;
            ui.say(format!("wrote {} ({} rows)", path.display(), df.height()));
        }
    }
    Ok(())
}

/// The arguments of a subcommand given on the command line (not
/// defaults): they win over its `--params` file.
fn given(matches: &ArgMatches, sub: &str) -> Vec<String> {
    let Some(m) = matches.subcommand_matches(sub) else {
        return Vec::new();
    };
    m.ids()
        .filter(|id| m.value_source(id.as_str()) == Some(ValueSource::CommandLine))
        .map(|id| id.as_str().to_string())
        .collect()
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    let (md_given, init_given) = (given(&matches, "md"), given(&matches, "init"));
    grancool_pipeline::init_progress(cli.progress, cli.quiet, cli.progress_every);
    grancool_pipeline::set_allow_long_runs(cli.allow_long_runs);
    if let Some(secs) = cli.lock_timeout {
        if let Ok(d) = std::time::Duration::try_from_secs_f64(secs) {
            grancool_pipeline::set_lock_timeout(d);
        } else {
            grancool_pipeline::err_line(&format!(
                "error: --lock-timeout: {secs} is not a number of seconds >= 0"
            ));
            return ExitCode::from(2);
        }
    }
    let ui = Ui {
        quiet: cli.quiet,
        verbose: cli.verbose,
        in_run: false,
        thermo: 0,
    };
    // From here on SIGTERM, SIGUSR1 and SIGINT ask every stage to stop at
    // its next safe point (md: after a checkpoint).
    if let Err(e) = grancool_pipeline::stop_flag() {
        grancool_pipeline::err_line(&format!("error: {}", chain(&e)));
        return ExitCode::from(2);
    }
    // Everything runs on a worker of one rayon pool, so the engine's short
    // parallel passes don't each pay a wake-up of the main thread.
    let command = cli.command;
    let work = move || dispatch(command, &md_given, &init_given, ui);
    let result = match rayon::ThreadPoolBuilder::new().build() {
        Ok(pool) => pool.install(work),
        Err(_) => work(),
    };
    // A stdout that failed (other than a reader gone) fails the command.
    let result = result.and_then(|()| match grancool_pipeline::stdout_error() {
        Some(e) => Err(anyhow::Error::new(e).context("writing to stdout")),
        None => Ok(()),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            grancool_pipeline::err_line(&format!("error: {}", chain(&e)));
            ExitCode::from(2)
        }
    }
}

/// Runs one subcommand; `md_given` and `init_given` name the flags given on
/// the command line (they win over a params file).
fn dispatch(
    command: Command,
    md_given: &[String],
    init_given: &[String],
    ui: Ui,
) -> anyhow::Result<()> {
    match command {
        Command::Init(a) => cmd_init::run(a, init_given, ui),
        Command::Md(a) => {
            let ui = Ui {
                thermo: a.thermo,
                ..ui
            };
            cmd_md::run(a, md_given, ui)
        }
        Command::Coarse(a) => cmd_coarse::run(a, ui),
        Command::Correlate(a) => cmd_correlate::run(a, ui),
        Command::Scale(a) => cmd_scale::run(a, ui),
        Command::Run {
            pipeline,
            stage,
            force,
            dry_run,
            sets,
            only,
            jobs,
            executor,
            thermo,
            costs_from,
        } => {
            let ui = Ui { thermo, ..ui };
            let start = std::time::Instant::now();
            let opts = grancool_pipeline::RunOpts {
                stage,
                force,
                dry_run,
                sets,
                only,
                executor,
                jobs,
                costs_from,
            };
            grancool_pipeline::run(&pipeline, &opts, ui).map(|s| {
                // A dry run has said what it would do; a submission, its jobs.
                if !opts.dry_run && s.submitted.is_none() {
                    ui.say(format!(
                        "{}: {} stages computed, {} taken from the cache, {:.1} s",
                        pipeline.display(),
                        s.computed,
                        s.cached,
                        start.elapsed().as_secs_f64()
                    ));
                }
            })
        }
        Command::Report { pipeline, n, sets } => grancool_pipeline::report(&pipeline, &sets, n, ui),
        Command::Export(a) => cmd_export::run(a, ui),
        Command::Structure(a) => cmd_structure::run(a, ui),
        Command::Edmd(a) => cmd_edmd::run(&a, ui),
        Command::Gc {
            pipelines,
            yes,
            all,
        } => grancool_pipeline::gc(&pipelines, yes, all).map(|lines| {
            for l in lines {
                out(&format!("{l}\n"));
            }
        }),
        Command::Cost { dirs } => grancool_pipeline::cost_report(&dirs).map(|s| out(&s)),
        Command::Variants { pipeline } => grancool_pipeline::variants(&pipeline).map(|lines| {
            for l in lines {
                out(&format!("{l}\n"));
            }
        }),
        Command::Dag { pipeline, dot } => grancool_pipeline::dag(&pipeline, dot).map(|s| out(&s)),
        Command::Compare { a, b, out } => grancool_pipeline::compare(&a, &b, out, ui),
        Command::Study { file, out } => grancool_pipeline::study(&file, out, ui),
        Command::Query {
            pipeline,
            sql,
            tables,
            n,
            out,
        } => match sql {
            Some(sql) if !tables => query(&pipeline, &sql, n, out.as_deref(), ui),
            _ => grancool_pipeline::load(&pipeline)
                .and_then(|p| grancool_pipeline::result_tables(&p, n))
                .map(|t| grancool_pipeline::out(&list_tables(&t))),
        },
        Command::Status {
            pipeline,
            json,
            check,
            verify,
            sets,
        } => {
            let how = if verify { Verify::Full } else { Verify::Quick };
            grancool_pipeline::status(&pipeline, &sets, how).map(|rows| {
                for r in &rows {
                    out(&format!("{}\n", if json { r.json() } else { r.text() }));
                }
                if check && rows.iter().any(StatusRow::pending) {
                    std::process::exit(1);
                }
            })
        }
    }
}

/// An error and its causes, joined by ": ", each cause left out where the
/// message before it already says it (Parquet's errors repeat their
/// source in their own text).
fn chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}
