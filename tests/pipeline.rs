//! End-to-end tests of the pipeline runner on a tiny pipeline.

#[path = "common/mod.rs"]
mod common;
use common::{assert_same, grancool, run, text};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A tiny pipeline writing under `data`, with `extra` YAML appended.
fn pipeline(dir: &Path, name: &str, t_end: f64, extra: &str) -> PathBuf {
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(
        &p,
        format!(
            "name: {name}\ndata: {}\ninit:\n  n: 1200\nensemble:\n  mu: [0.2]\n  seeds: [1, 2]\n\
             protocol:\n  t_relax: 0.5\n  t_end: {t_end}\n  thermo_every: 100\n  checkpoint_secs: 0.05\n\
             analysis:\n  t_min: 0.3\n  haff_t_max: 1.0\n  n_boot: 100\n{extra}",
            dir.join("data").display()
        ),
    )
    .unwrap();
    p
}

/// Every line of a status fresh, and some lines at all (an empty output
/// would pass `all`).
fn assert_all_fresh(status: &str) {
    assert!(
        status.lines().count() >= 5 && status.lines().all(|l| l.contains("fresh")),
        "{status}"
    );
}

fn computed(out: &str) -> usize {
    let line = out
        .lines()
        .find(|l| l.contains("stages computed"))
        .expect("summary line");
    line.split(": ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

fn results(dir: &Path, name: &str) -> Vec<grancool_io::Table> {
    common::results_of(
        dir,
        name,
        &["thermo", "lengths", "correlation", "structure", "scaling"],
    )
}

#[test]
fn cache_reuse_invalidation_stage_and_force() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "t1", 2.0, "");
    let ps = p.to_str().unwrap();
    let first = run(&["run", ps]);
    assert_eq!(computed(&first), 9, "{first}");
    let second = run(&["run", ps]);
    assert_eq!(computed(&second), 0, "{second}");
    assert_all_fresh(&run(&["status", ps]));
    // A coarse-graining parameter: coarse, correlate and scale again; never init or md.
    let p2 = pipeline(dir.path(), "t1", 2.0, "grid:\n  cell_side: 2.0\n");
    let third = run(&["run", p2.to_str().unwrap()]);
    assert_eq!(computed(&third), 5, "{third}");
    assert!(
        !third.contains("init of") && !third.contains("md of"),
        "{third}"
    );
    // --stage reruns one stage from cached inputs; --force a stage and what follows.
    let stage = run(&["run", ps, "--stage", "coarse"]);
    assert_eq!(computed(&stage), 2);
    assert!(stage.contains("coarse of") && !stage.contains("correlate of"));
    let force = run(&["run", ps, "--force", "correlate"]);
    assert_eq!(computed(&force), 3, "{force}");
    assert!(!force.contains("md of"));
    let o = grancool(&["run", ps, "--stage", "nonsense"]);
    assert!(!o.status.success() && text(&o).contains("the stages are"));
}

#[test]
fn status_checks_that_the_published_results_are_there_and_whole() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "ps", 2.0, "");
    let ps = p.to_str().unwrap();
    run(&["run", ps]);
    let st = run(&["status", ps]);
    assert!(
        !st.is_empty() && st.lines().all(|l| l.contains("fresh")),
        "{st}"
    );
    let res = dir.path().join("data/results/ps");
    let publish = |st: &str| {
        st.lines()
            .find(|l| l.contains("publish"))
            .unwrap()
            .to_string()
    };
    // A table replaced by text, a table removed, a figure removed.
    let thermo = res.join("thermo.parquet");
    let kept = std::fs::read(&thermo).unwrap();
    std::fs::write(&thermo, "not a table").unwrap();
    let st = run(&["status", ps]);
    assert!(
        publish(&st).contains("stale (thermo.parquet changed"),
        "{st}"
    );
    assert_eq!(grancool(&["status", ps, "--check"]).status.code(), Some(1));
    std::fs::write(&thermo, &kept).unwrap();
    assert!(publish(&run(&["status", ps])).contains("fresh"));
    std::fs::remove_file(res.join("scaling.parquet")).unwrap();
    assert!(publish(&run(&["status", ps])).contains("stale (scaling.parquet is missing"));
    run(&["run", ps]);
    std::fs::remove_file(res.join("report/fig3_growth.png")).unwrap();
    assert!(publish(&run(&["status", ps])).contains("report/fig3_growth.png is missing"));
    run(&["run", ps]);
    assert!(publish(&run(&["status", ps])).contains("fresh"));
}

#[test]
fn stage_without_cached_inputs_says_what_to_run_first() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "t2", 1.0, "");
    let o = grancool(&["run", p.to_str().unwrap(), "--stage", "md"]);
    assert_eq!(o.status.code(), Some(2));
    let t = text(&o);
    assert!(
        t.contains("stage init") && t.contains("run it first"),
        "{t}"
    );
}

#[test]
fn corrupted_cache_entry_is_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "t3", 1.0, "");
    let ps = p.to_str().unwrap();
    run(&["run", ps]);
    let before = results(dir.path(), "t3");
    // Flip a byte in one member's cached lengths table.
    let corr = dir.path().join("data/cache/correlate");
    let entry = std::fs::read_dir(&corr)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.is_dir())
        .unwrap();
    let f = entry.join("lengths.parquet");
    let mut bytes = std::fs::read(&f).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0xff;
    std::fs::write(&f, bytes).unwrap();
    assert!(run(&["status", ps]).contains("stale"));
    let again = run(&["run", ps]);
    assert!(again.contains("corrupt"), "{again}");
    assert_eq!(computed(&again), 1);
    assert_same(&results(dir.path(), "t3"), &before);
}

#[test]
fn killed_md_resumes_to_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let pa = pipeline(&a, "t4", 8.0, "");
    let pb = pipeline(&b, "t4", 8.0, "");
    let t0 = std::time::Instant::now();
    run(&["run", pa.to_str().unwrap()]);
    // Kill at fixed fractions of the uninterrupted run's time, whatever the
    // speed of the machine and the engine.
    let full = t0.elapsed().as_millis() as u64;
    let mut killed = false;
    // Early fractions land in init and the first md, later ones in md,
    // coarse, correlate, scale and the report (each kill's rerun starts
    // from what the one before left).
    let fracs = [0.02, 0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 0.95];
    let mut resumed = 0;
    for wait in fracs.map(|f| (full as f64 * f) as u64) {
        let mut child = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args(["run", pb.to_str().unwrap()])
            .stderr(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(wait));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            killed = true;
        }
        let o = child.wait_with_output().unwrap();
        // A killed md goes on from its checkpoint, not from step 0.
        let said = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        resumed += said
            .lines()
            .filter_map(|l| {
                l.strip_prefix("resuming ")?
                    .rsplit_once(" at step ")?
                    .1
                    .parse::<u64>()
                    .ok()
            })
            .filter(|&n| n > 0)
            .count();
        // No hand repair: the lock files a killed run leaves are no obstacle.
    }
    assert!(killed, "never caught the run alive");
    // However the fractions fell, one kill lands after an md checkpoint: in
    // a copy of the pipeline on a fresh data folder, killed once its first
    // member's md has written one.
    if resumed == 0 {
        let c = dir.path().join("c");
        std::fs::create_dir_all(&c).unwrap();
        let pc = pipeline(&c, "t4", 8.0, "");
        let mut child = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args(["run", pc.to_str().unwrap(), "-q"])
            .spawn()
            .unwrap();
        let md = c.join("data/cache/md");
        let t0 = std::time::Instant::now();
        let has_ckpt = || {
            std::fs::read_dir(&md).is_ok_and(|r| {
                r.filter_map(Result::ok)
                    .any(|e| e.path().join("checkpoint.parquet").exists())
            })
        };
        while !has_ckpt() && t0.elapsed().as_secs() < 120 {
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        child.kill().unwrap();
        child.wait().unwrap();
        let said = run(&["run", pc.to_str().unwrap()]);
        resumed += said
            .lines()
            .filter_map(|l| {
                l.strip_prefix("resuming ")?
                    .rsplit_once(" at step ")?
                    .1
                    .parse::<u64>()
                    .ok()
            })
            .filter(|&n| n > 0)
            .count();
    }
    assert!(resumed > 0, "no rerun resumed an md from its checkpoint");
    run(&["run", pb.to_str().unwrap()]);
    assert_same(&results(&a, "t4"), &results(&b, "t4"));
    // Killed while publishing and reporting (--force scale redoes only
    // those): the results folder is the old complete one or the new.
    let t1 = std::time::Instant::now();
    run(&["run", pb.to_str().unwrap(), "--force", "scale"]);
    let publish = t1.elapsed().as_millis() as u64;
    let mut kills = 0;
    for frac in [0.2, 0.4, 0.6, 0.8, 0.95] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args(["run", pb.to_str().unwrap(), "--force", "scale", "-q"])
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(
            (publish as f64 * frac) as u64,
        ));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
        let res = b.join("data/results/t4");
        for f in [
            "scaling.parquet",
            "lengths_mean.parquet",
            "published.txt",
            "report/index.html",
            "report/fig3_growth.png",
        ] {
            assert!(
                res.join(f).exists(),
                "after a kill at {frac} of publishing, {f} is missing"
            );
        }
        assert_same(&results(&a, "t4"), &results(&b, "t4"));
    }
    assert!(kills > 0, "never caught the publishing alive");
    assert!(run(&["status", pb.to_str().unwrap()]).contains("publish    fresh"));
}

#[test]
fn bad_pipeline_files_get_clear_errors() {
    // The corpus shared with the config-level test of grancool-pipeline.
    let corpus = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/corpus/bad-pipelines.txt"),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut cases = 0;
    for case in corpus.split("\n=== ").skip(1) {
        let (needles, yaml) = case.split_once('\n').unwrap();
        let p = dir.path().join("bad.yaml");
        std::fs::write(&p, format!("{yaml}\n")).unwrap();
        let o = grancool(&["run", p.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{yaml}");
        let t = text(&o);
        assert!(!t.contains("panicked"), "{t}");
        for n in needles.split(" | ") {
            assert!(t.contains(n), "{yaml:?}: {t:?} lacks {n:?}");
        }
        cases += 1;
    }
    assert!(cases >= 36, "{cases} cases");
}

#[test]
fn stale_locks_are_no_obstacle_and_concurrent_pipelines_share_the_cache() {
    let dir = tempfile::tempdir().unwrap();
    // A lock file from a process long gone.
    std::fs::create_dir_all(dir.path().join("data/cache")).unwrap();
    std::fs::write(dir.path().join("data/cache/t5.lock"), "pid 1\n").unwrap();
    let p = pipeline(dir.path(), "t5", 1.0, "");
    run(&["run", p.to_str().unwrap()]);
    // Two pipelines with other names and the same parameters, at once, in
    // one data folder: every entry computed once, both results complete.
    let (pa, pb) = (
        pipeline(dir.path(), "c1", 2.0, ""),
        pipeline(dir.path(), "c2", 2.0, ""),
    );
    let spawn = |p: &Path| {
        // -v: md's own summary line under the run, counted below.
        Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args(["run", p.to_str().unwrap(), "-v"])
            .output()
    };
    let (oa, ob) = std::thread::scope(|s| {
        let a = s.spawn(|| spawn(&pa).unwrap());
        let b = s.spawn(|| spawn(&pb).unwrap());
        (a.join().unwrap(), b.join().unwrap())
    });
    assert!(
        oa.status.success() && ob.status.success(),
        "{}{}",
        text(&oa),
        text(&ob)
    );
    let md_runs = |o: &Output| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| l.starts_with("md ") && l.contains(" steps ("))
            .count()
    };
    assert_eq!(md_runs(&oa) + md_runs(&ob), 2, "{}{}", text(&oa), text(&ob));
    assert_same(&results(dir.path(), "c1"), &results(dir.path(), "c2"));
}

#[test]
fn incomplete_manifests_and_stray_files_are_detected_and_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "t7", 1.0, "");
    let ps = p.to_str().unwrap();
    run(&["run", ps]);
    let before = results(dir.path(), "t7");
    let entry = |stage: &str| {
        std::fs::read_dir(dir.path().join("data/cache").join(stage))
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.is_dir() && !p.to_string_lossy().ends_with(".partial"))
            .unwrap()
    };
    type Break = fn(&Path);
    let cases: [(&str, Break); 3] = [
        ("md", |e: &Path| {
            // Cut after its header.
            let m = std::fs::read_to_string(e.join("manifest.txt")).unwrap();
            let head: String = m.lines().take(3).map(|l| format!("{l}\n")).collect();
            std::fs::write(e.join("manifest.txt"), head).unwrap();
        }),
        ("coarse", |e: &Path| {
            // One file line removed (its end marker then fails too).
            let m = std::fs::read_to_string(e.join("manifest.txt")).unwrap();
            let first = m.lines().position(|l| l.starts_with("file ")).unwrap();
            let kept: String = m
                .lines()
                .enumerate()
                .filter(|(k, _)| *k != first)
                .map(|(_, l)| format!("{l}\n"))
                .collect();
            std::fs::write(e.join("manifest.txt"), kept).unwrap();
        }),
        ("md", |e: &Path| {
            // A stray snapshot the manifest does not list.
            std::fs::copy(e.join("snap_000.parquet"), e.join("snap_099.parquet")).unwrap();
        }),
    ];
    for (stage, breaks) in cases {
        breaks(&entry(stage));
        assert!(run(&["status", ps]).contains("stale"), "{stage}");
        let again = run(&["run", ps]);
        assert!(again.contains("corrupt"), "{again}");
        assert_same(&results(dir.path(), "t7"), &before);
    }
}

/// Pixels of exactly `rgb` inside the rectangle x0..x1, y0..y1 of a PNG.
fn pixels_of(path: &Path, rgb: (u8, u8, u8), (x0, x1, y0, y1): (u32, u32, u32, u32)) -> usize {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = info.color_type.samples();
    let mut n = 0;
    for y in y0..y1.min(info.height) {
        for x in x0..x1.min(info.width) {
            let k = (y * info.width + x) as usize * px;
            if (buf[k], buf[k + 1], buf[k + 2]) == rgb {
                n += 1;
            }
        }
    }
    n
}

/// Width, height and the number of distinct pixel values of a PNG.
fn png_info(path: &Path) -> (u32, u32, usize) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let dec = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = info.color_type.samples();
    let mut seen = std::collections::HashSet::new();
    for c in buf[..info.buffer_size()].chunks(px) {
        seen.insert(c.to_vec());
        if seen.len() > 50 {
            break;
        }
    }
    (info.width, info.height, seen.len())
}

// One pipeline run, then a check a figure or table: one check a few lines.
#[test]
fn report_draws_every_figure_and_quotes_the_scaling_table() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "t6", 3.0, "");
    run(&["run", p.to_str().unwrap()]);
    let rep = dir.path().join("data/results/t6/report");
    for (f, w, h) in [
        ("fig1_density.png", 4 * 420, 470),
        ("fig2_velocity.png", 3 * 640 + 130, 700),
        ("fig3_growth.png", 1100, 960),
        ("fig4a_collapse_c.png", 1100, 650),
        ("fig4b_collapse_s.png", 1100, 650),
        ("cooling.png", 1100, 650),
        ("energy.png", 1100, 650),
        ("velocity_distribution.png", 1100, 650),
    ] {
        let (pw, ph, colours) = png_info(&rep.join(f));
        assert_eq!((pw, ph), (w, h), "{f}");
        assert!(colours > 5, "{f} looks blank ({colours} colours)");
        // Every figure has what it draws beside it, with a header.
        let csv = std::fs::read_to_string(rep.join(f.replace(".png", ".csv")))
            .unwrap_or_else(|e| panic!("{f}: no data beside it: {e}"));
        assert!(csv.starts_with("# ") && csv.lines().count() > 3, "{f}");
    }
    // The data are drawn: the first series' colour inside the plot area (left
    // of the legend column), in the upper chart of the pairs and in the
    // single charts.
    let first = grancool_report::colour(0);
    for (f, area) in [
        ("fig3_growth.png", (90, 820, 40, 500)),
        ("fig4a_collapse_c.png", (90, 820, 40, 590)),
        ("cooling.png", (90, 820, 40, 590)),
    ] {
        let n = pixels_of(&rep.join(f), (first.0, first.1, first.2), area);
        assert!(
            n > 30,
            "{f}: {n} pixels of the first series inside the plot area"
        );
    }
    // The data charts have a vector copy beside them, linked from the page.
    for f in [
        "fig1_density",
        "fig2_velocity",
        "fig3_growth",
        "fig4a_collapse_c",
        "cooling",
    ] {
        let svg = std::fs::read_to_string(rep.join(format!("{f}.svg"))).unwrap();
        assert!(
            svg.contains("<svg")
                && svg.contains("</svg>")
                && (svg.contains("<polyline") || svg.contains("<circle")),
            "{f}.svg"
        );
    }
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(html.contains("<img src=\"fig3_growth.png\""));
    // Scaled to the page, full size on a click, the SVG linked.
    assert!(html.contains("<a href=\"fig3_growth.png\"><img src=\"fig3_growth.png\""));
    assert!(html.contains("max-width: 100%") && html.contains("href=\"fig3_growth.svg\""));
    // A phone sees the page at its width, and wide tables scroll.
    assert!(html.contains("<meta name=viewport content=\"width=device-width, initial-scale=1\">"));
    assert!(html.contains("overflow-x: auto; max-width: 100%"));
    // Real tables, the headline first, nothing fetched from elsewhere.
    assert!(html.contains("<table>") && html.contains("<th>growth exponent of L_v"));
    assert!(html.find("Headline") < html.find("Every number"));
    // The verdict first, under the run's facts; here: too few runs.
    assert!(html.find("Verdict: does L_v grow") < html.find("Headline"));
    assert!(
        md.contains("N = 1200, L = ") && md.contains("seeds 1, 2"),
        "{md}"
    );
    assert!(
        md.contains("**not measurable here**: 2 runs; a verdict needs at least 4"),
        "{md}"
    );
    assert!(!html.contains("http://") && !html.contains("https://"));
    // Every stage's time is recorded (no "?").
    assert!(!md.contains("| ? |"), "{md}");
    // Every published table keeps its schema keys and says what made it.
    for name in ["thermo", "lengths", "lengths_mean", "scaling"] {
        let t =
            grancool_io::Table::read(&dir.path().join(format!("data/results/t6/{name}.parquet")))
                .unwrap();
        for k in [
            "provenance.grancool_version",
            "provenance.pipeline_sha256",
            "provenance.n",
            "provenance.l",
        ] {
            assert!(t.meta.contains_key(k), "{name} lacks {k}");
        }
        // One spelling a parameter: the section's, not a second one.
        for k in [
            "provenance.dt",
            "provenance.dt_max",
            "provenance.mu",
            "provenance.seeds",
        ] {
            assert!(!t.meta.contains_key(k), "{name} spells {k} twice");
        }
        // And every parameter, spelled as the keys spell it.
        for (k, v) in [
            ("protocol.t_relax", None),
            ("protocol.dt", Some("0.0005")),
            ("protocol.dt_max", None),
            ("ensemble.mu", None),
            ("ensemble.seeds", None),
            ("protocol.dt_relax", Some("none")),
            ("init.placement", Some("random")),
            ("model.r2", Some("1.1")),
            ("grid.m", None),
            ("analysis.t_min", None),
        ] {
            let got = t.meta_str(k).unwrap_or_else(|_| panic!("{name} lacks {k}"));
            assert!(v.is_none_or(|v| got == v), "{name}: {k} = {got}");
        }
    }
    // The frames table: one row per member snapshot, with its file and t.
    let fr = grancool_io::Table::read(&dir.path().join("data/results/t6/frames.parquet")).unwrap();
    let files = fr.str("file").unwrap();
    let lengths =
        grancool_io::Table::read(&dir.path().join("data/results/t6/lengths.parquet")).unwrap();
    assert_eq!(fr.n_rows(), lengths.n_rows());
    for (k, f) in files.iter().enumerate() {
        // Relative to the data folder, whatever the executor.
        assert!(f.starts_with("cache/md/"), "{f}");
        let snap = grancool_io::Table::read(&dir.path().join("data").join(f)).unwrap();
        assert_eq!(
            snap.meta_parse::<f64>("t").unwrap(),
            fr.f64("t").unwrap()[k],
            "{f}"
        );
        assert_eq!(
            snap.meta_parse::<u64>("seed").unwrap(),
            fr.u64("seed").unwrap()[k]
        );
    }
    let th = grancool_io::Table::read(&dir.path().join("data/results/t6/thermo.parquet")).unwrap();
    assert_eq!(th.meta_str("protocol.t_end").unwrap(), "3");
    let scaling =
        grancool_io::Table::read(&dir.path().join("data/results/t6/scaling.parquet")).unwrap();
    let (q, v) = (
        scaling.str("quantity").unwrap(),
        scaling.f64("value").unwrap(),
    );
    let alpha = v[q.iter().position(|x| x == "alpha").unwrap()];
    assert!(
        md.contains(&format!("| 0.2 | alpha | {alpha:.4} |")),
        "{md}"
    );
    query_reads_the_published_tables(dir.path(), &p, alpha);
}

/// The query command over the tables the report test published (`dir`,
/// its pipeline `p`, the scaling table's `alpha`).
fn query_reads_the_published_tables(dir: &Path, p: &Path, alpha: f64) {
    // The query command over the same tables.
    let out = run(&[
        "query",
        p.to_str().unwrap(),
        "SELECT quantity, value FROM scaling WHERE quantity = 'alpha'",
    ]);
    assert!(
        out.contains("alpha") && out.contains(&format!("{alpha}")),
        "{out}"
    );
    let csv = dir.join("q.csv");
    run(&[
        "query",
        p.to_str().unwrap(),
        "SELECT mu, t, l_v_mean, l_v_n FROM lengths_mean ORDER BY t",
        "--out",
        csv.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.starts_with("mu,t,l_v_mean,l_v_n\n") && text.lines().count() > 5,
        "{text}"
    );
    // Fields with commas (the methods) are quoted: every record has 3.
    let csv2 = dir.join("m.csv");
    run(&[
        "query",
        p.to_str().unwrap(),
        "SELECT quantity, method, t FROM scaling",
        "--out",
        csv2.to_str().unwrap(),
    ]);
    let mut r = csv::Reader::from_path(&csv2).unwrap();
    let recs: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert!(recs.len() > 10 && recs.iter().all(|x| x.len() == 3));
    assert!(
        recs.iter().any(|x| x[1].contains(',')),
        "no method with a comma to test"
    );
    // Missing values print as null; per-time rows carry their t.
    let out = run(&[
        "query",
        p.to_str().unwrap(),
        "SELECT quantity, t FROM scaling WHERE quantity IN ('alpha', 'local_alpha')",
    ]);
    assert!(out.contains("null") && !out.contains("NaN"), "{out}");
    let o = grancool(&["query", p.to_str().unwrap(), "SELECT nope FROM scaling"]);
    assert_eq!(o.status.code(), Some(2));
    // An unknown table is answered with the tables; --tables lists them
    // with their columns, types and units.
    let o = grancool(&["query", p.to_str().unwrap(), "SELECT * FROM thermos"]);
    assert_eq!(o.status.code(), Some(2));
    let said = common::text(&o);
    assert!(
        said.contains("the tables are thermo, frames, lengths") && said.contains("--tables"),
        "{said}"
    );
    let listed = run(&["query", p.to_str().unwrap(), "--tables"]);
    for line in [
        "scaling (",
        "  t                        f64     R1 √(m/T0)",
        "  l_v_norm_mean            f64     R1",
        "  temperature              f64     T0",
        "  quantity                 string",
    ] {
        assert!(listed.contains(line), "{line:?} not in\n{listed}");
    }
    let o = grancool(&["query", p.to_str().unwrap(), "SELEC * FROM scaling"]);
    let said = common::text(&o);
    assert!(said.contains("\"SELEC\" is not SQL"), "{said}");
    // Read-only queries, and only the formats --out writes.
    let o = grancool(&["query", p.to_str().unwrap(), "DROP TABLE scaling"]);
    assert_eq!(o.status.code(), Some(2));
    let said = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(said.contains("only SELECT"), "{said}");
    let json = dir.join("q.json");
    let o = grancool(&[
        "query",
        p.to_str().unwrap(),
        "SELECT * FROM scaling",
        "--out",
        json.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let said = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        said.contains(".csv or .parquet") && !json.exists(),
        "{said}"
    );
    // A WHERE of 500 ORs is refused, not a stack overflow.
    let ors = vec!["t = 1.0"; 500].join(" OR ");
    let o = grancool(&[
        "query",
        p.to_str().unwrap(),
        &format!("SELECT t FROM lengths_mean WHERE {ors}"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", common::text(&o));
    assert!(
        common::text(&o).contains("499 AND/OR terms"),
        "{}",
        common::text(&o)
    );
    // Never into the data folder: a published table or a cache file stays.
    let published = dir.join("data/results/t6/scaling.parquet");
    let before = std::fs::read(&published).unwrap();
    for target in [
        published.clone(),
        dir.join("data/./results/../results/t6/new.parquet"),
        dir.join("data/cache/x.csv"),
    ] {
        let o = grancool(&[
            "query",
            p.to_str().unwrap(),
            "SELECT * FROM scaling",
            "--out",
            target.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", common::text(&o));
        let said = common::text(&o);
        assert!(said.contains("inside the pipeline's data folder"), "{said}");
    }
    assert_eq!(std::fs::read(&published).unwrap(), before);
    assert!(!dir.join("data/results/t6/new.parquet").exists());
    // An integer literal against a float column gets a hint.
    let o = grancool(&[
        "query",
        p.to_str().unwrap(),
        "SELECT t FROM lengths_mean WHERE t IN (0.1, 5)",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("decimal point"), "{err}");
}

#[test]
fn a_closed_stdout_ends_quietly_without_a_panic() {
    // `grancool status p.yaml | head -1`: the reader goes away before the
    // lines are written. Five tries, as the race varies.
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "pipe", 1.0, "");
    for _ in 0..5 {
        let mut child = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args(["status", p.to_str().unwrap()])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{err}");
        assert!(o.status.success(), "status {:?}: {err}", o.status);
    }
}

#[test]
fn a_stdout_that_cannot_be_written_fails_the_command_with_its_cause() {
    // `grancool status p.yaml > /dev/full`: every write fails with ENOSPC.
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "full-out", 1.0, "");
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_grancool"))
        .args(["status", p.to_str().unwrap()])
        .stdout(full)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("writing to stdout") && err.contains("No space left on device"),
        "{err}"
    );
}

/// Pixels of a PNG whose channels differ by more than 100 (blue, orange...:
/// the figures; text and tables are grey).
fn coloured_pixels(path: &Path) -> usize {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf[..info.buffer_size()]
        .chunks(info.color_type.samples())
        .filter(|c| c.len() >= 3 && (c[0] as i32 - c[2] as i32).abs() > 100)
        .count()
}

#[test]
#[ignore = "needs chromium: .ci/run installs it and runs the ignored tests"]
fn report_page_renders_in_a_browser() {
    // Headless Chromium opens index.html offline and draws its figures.
    let browser = ["chromium", "chromium-browser"].into_iter().find(|b| {
        Command::new(b)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    let browser = browser.expect("no chromium on this machine (apt-get install chromium)");
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "web", 3.0, "");
    run(&["run", p.to_str().unwrap()]);
    let page = dir.path().join("data/results/web/report/index.html");
    let shot = dir.path().join("shot.png");
    let o = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1280,3000",
            &format!("--screenshot={}", shot.display()),
            &format!("file://{}", page.display()),
        ])
        .output()
        .unwrap();
    assert!(shot.exists(), "{}", text(&o));
    let (w, h, colours) = png_info(&shot);
    assert_eq!((w, h), (1280, 3000));
    assert!(colours > 50, "the page looks blank");
    assert!(
        coloured_pixels(&shot) > 2000,
        "no figure was drawn in the page"
    );
}

#[test]
fn progress_lines_reach_a_log_when_stderr_is_not_a_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "log", 3.0, "");
    let o = grancool(&["run", p.to_str().unwrap(), "--progress-every", "0.02"]);
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    // One line per stage from the pipeline, with its member and an ETA once
    // a stage of that kind has been timed.
    assert!(
        err.contains("progress: pipeline: stage 1 of 8: init of mu=0.2 seed=1"),
        "{err}"
    );
    assert!(
        err.contains("stage 8 of 8: correlate of mu=0.2 seed=2"),
        "{err}"
    );
    assert!(
        err.contains("md of mu=0.2 seed=2, ETA") && !err.contains("md of mu=0.2 seed=2, ETA ?"),
        "{err}"
    );
    // Periodic lines from inside md, naming the member, with t, T and a rate.
    let md_line = err
        .lines()
        .find(|l| l.starts_with("progress: md of mu=0.2 seed=1:"))
        .unwrap_or_else(|| panic!("no md progress line in {err}"));
    assert!(
        md_line.contains("T = ") && md_line.contains("particle-steps/s") && md_line.contains("ETA"),
        "{md_line}"
    );
    // --progress-every 0 writes none.
    let q = pipeline(dir.path(), "quiet", 3.0, "");
    let o = grancool(&["run", q.to_str().unwrap(), "--progress-every", "0"]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("progress:"));
}

#[test]
fn a_size_axis_analyses_each_box_and_compares_them() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "sz", 3.0, "");
    // The size axis: N = 800 and 1200, each analysed on its own.
    let yaml = std::fs::read_to_string(&p)
        .unwrap()
        .replace("ensemble:\n", "ensemble:\n  n: [800, 1200]\n");
    std::fs::write(&p, yaml).unwrap();
    run(&["run", p.to_str().unwrap()]);
    let res = dir.path().join("data/results/sz");
    for n in [800, 1200] {
        let l = grancool_io::Table::read(&res.join(format!("n{n}/lengths.parquet"))).unwrap();
        let box_l = l.f64("box_l").unwrap()[0];
        // L = (N / 0.514)^(1/3): each folder holds its own size.
        assert!(
            (box_l - (n as f64 / 0.514).cbrt()).abs() < 1e-9,
            "n{n}: L = {box_l}"
        );
        assert!(res.join(format!("n{n}/report/index.html")).exists());
    }
    let md = std::fs::read_to_string(res.join("sizes/sizes.md")).unwrap();
    assert!(md.contains("| 800 |") && md.contains("| 1200 |"), "{md}");
    assert!(res.join("sizes/sizes.png").exists() && res.join("sizes/index.html").exists());
    // Status names the size of each member; query needs --n.
    let st = run(&["status", p.to_str().unwrap()]);
    assert!(
        st.contains("n=800 mu=0.2 seed=1") && st.contains("ensemble n=1200"),
        "{st}"
    );
    let o = grancool(&["query", p.to_str().unwrap(), "SELECT * FROM scaling"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--n"), "{}", text(&o));
    let q = run(&[
        "query",
        p.to_str().unwrap(),
        "--n",
        "800",
        "SELECT quantity FROM scaling WHERE quantity = 'alpha'",
    ]);
    assert!(q.contains("alpha"), "{q}");
}

#[test]
#[ignore = "needs root to mount a tmpfs: .ci/run runs it"]
fn a_full_disk_gives_a_clear_error_and_a_clean_rerun() {
    // A small tmpfs as the data folder, nearly filled by a ballast file.
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("disk");
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=24m",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(mounted, "cannot mount a tmpfs here (the test needs root)");
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(self.0).output();
        }
    }
    let _guard = Unmount(&mnt);
    let clean = tempfile::tempdir().unwrap();
    let pc = pipeline(clean.path(), "full", 1.0, "");
    run(&["run", pc.to_str().unwrap()]);
    let p = pipeline(&mnt, "full", 1.0, "");
    let ballast = mnt.join("ballast");
    std::fs::write(&ballast, vec![1u8; 23 * 1024 * 1024]).unwrap();
    let o = grancool(&["run", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains(mnt.to_str().unwrap()),
        "the error names no path: {err}"
    );
    // The cause underneath travels as the error's source, to the message.
    assert!(
        err.contains("No space left on device"),
        "the error gives no cause: {err}"
    );
    std::fs::remove_file(&ballast).unwrap();
    run(&["run", p.to_str().unwrap()]);
    assert_same(&results(clean.path(), "full"), &results(&mnt, "full"));
}

#[test]
fn data_paths_are_relative_to_the_pipeline_file() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("p");
    std::fs::create_dir_all(&sub).unwrap();
    let yaml = sub.join("rel.yaml");
    std::fs::write(
        &yaml,
        "name: rel\ndata: d\ninit:\n  n: 1000\nensemble:\n  mu: [0.2]\n  seeds: [1]\n\
         protocol:\n  t_relax: 0.2\n  t_end: 0.5\n  thermo_every: 100\nanalysis:\n  t_min: 0.1\n  n_boot: 50\n",
    )
    .unwrap();
    let at = |cwd: &Path, args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .current_dir(cwd)
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    at(dir.path(), &["run", "p/rel.yaml"]);
    assert!(sub.join("d/results/rel/scaling.parquet").exists());
    // The same file from its own folder and from elsewhere: all fresh.
    for (cwd, arg) in [
        (&sub, "rel.yaml"),
        (&dir.path().to_path_buf(), "p/rel.yaml"),
    ] {
        let st = at(cwd, &["status", arg]);
        assert!(!st.contains("missing") && !st.contains("stale"), "{st}");
    }
}

#[test]
fn dry_run_computes_nothing_and_dag_draws_the_stages() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "dry", 1.0, "");
    let ps = p.to_str().unwrap();
    let out = run(&["run", ps, "--dry-run"]);
    assert_eq!(out.matches("would compute").count(), 8, "{out}");
    assert!(
        out.contains("would compute md of mu=0.2 seed=2 (about"),
        "{out}"
    );
    assert!(
        !dir.path().join("data/results").exists() && !dir.path().join("data/cache/md").exists()
    );
    let dag = run(&["dag", ps]);
    assert!(
        dag.contains("md mu=0.2 seed=1 [missing] -> coarse mu=0.2 seed=1 [missing]"),
        "{dag}"
    );
    assert!(
        dag.contains("scale -> publish") && dag.contains("publish -> report"),
        "{dag}"
    );
    run(&["run", ps]);
    let again = run(&["run", ps, "--dry-run"]);
    assert!(again.contains("0 stages to compute, 8 cached"), "{again}");
    // The estimate now comes from the cached runs' measured rates.
    assert!(again.contains("cached md runs"), "{again}");
    // A larger box with no runs of its own is estimated from this one's
    // (--costs-from); a pipeline with none to lend is refused by name.
    let far = tempfile::tempdir().unwrap();
    let big = pipeline(far.path(), "big", 1.0, "");
    let yaml = std::fs::read_to_string(&big).unwrap();
    std::fs::write(&big, yaml.replace("n: 1200", "n: 2400")).unwrap();
    let bs = big.to_str().unwrap();
    let alone = run(&["run", bs, "--dry-run"]);
    assert!(!alone.contains("cost records"), "{alone}");
    let lent = run(&["run", bs, "--dry-run", "--costs-from", ps]);
    assert!(
        lent.contains("cost records, scaled by N, this pipeline's and --costs-from's")
            && lent.contains("init from the largest cached placement scaled by N"),
        "{lent}"
    );
    let o = grancool(&["run", ps, "--dry-run", "--costs-from", bs]);
    let msg = text(&o);
    assert!(
        !o.status.success()
            && msg.contains("big.yaml")
            && msg.contains("no md run with a cost record"),
        "{msg}"
    );
    let dot = run(&["dag", ps, "--dot"]);
    assert!(
        dot.starts_with("digraph \"dry\"") && dot.contains("palegreen"),
        "{dot}"
    );
}

#[test]
fn status_names_changed_keys_and_set_only_json_check_work() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "keys", 1.0, "");
    let ps = p.to_str().unwrap();
    // --only computes one member and leaves the analysis for a full run.
    let o = run(&["run", ps, "--only", "mu=0.2,seed=2"]);
    assert_eq!(computed(&o), 4, "{o}");
    assert!(!dir.path().join("data/results/keys").exists());
    let st = run(&["status", ps]);
    assert!(
        st.contains("mu=0.2 seed=2          md         fresh"),
        "{st}"
    );
    assert!(
        st.contains("mu=0.2 seed=1          md         missing"),
        "{st}"
    );
    run(&["run", ps]);
    // --check: 0 when nothing is to compute.
    assert_eq!(grancool(&["status", ps, "--check"]).status.code(), Some(0));
    // Change a key: status names it, --check says 1, --json says it too.
    let yaml = std::fs::read_to_string(&p)
        .unwrap()
        .replace("t_end: 1", "t_end: 1.5");
    std::fs::write(&p, &yaml).unwrap();
    let st = run(&["status", ps]);
    assert!(
        st.contains("missing (stale: protocol.t_end: 1 -> 1.5)"),
        "{st}"
    );
    assert_eq!(grancool(&["status", ps, "--check"]).status.code(), Some(1));
    let js = run(&["status", ps, "--json"]);
    assert!(
        js.lines().all(|l| l.starts_with('{') && l.ends_with('}'))
            && js.contains("\"stage\": \"md\"")
            && js.contains("\"pending\": true"),
        "{js}"
    );
    // --dry-run shows what --set would compute; --set runs it and says so
    // in the results' provenance.
    let dry = run(&["run", ps, "--set", "protocol.t_end=2", "--dry-run"]);
    assert_eq!(dry.matches("would compute md").count(), 2, "{dry}");
    // The variant's results go to a folder of its own; the baseline's
    // files stay byte for byte.
    let snapshot = |d: &Path| -> Vec<(PathBuf, Vec<u8>)> {
        let mut v = Vec::new();
        let mut stack = vec![d.to_path_buf()];
        while let Some(x) = stack.pop() {
            for e in std::fs::read_dir(&x).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    let b = std::fs::read(&p).unwrap();
                    v.push((p, b));
                }
            }
        }
        v.sort();
        v
    };
    let base = dir.path().join("data/results/keys");
    let before = snapshot(&base);
    assert!(!before.is_empty());
    run(&["run", ps, "--set", "protocol.t_end=2"]);
    assert!(snapshot(&base) == before, "the baseline's results changed");
    let variant = dir.path().join("data/results/keys@protocol.t_end=2");
    let published = std::fs::read_to_string(variant.join("published.txt")).unwrap();
    assert!(published.contains("set protocol.t_end=2"), "{published}");
    let st = run(&["status", ps, "--set", "protocol.t_end=2"]);
    assert_all_fresh(&st);
    run(&["report", ps, "--set", "protocol.t_end=2"]);
    assert!(variant.join("report/index.html").is_file());
    assert!(snapshot(&base) == before, "the baseline's results changed");
    // `variants` lists it with the key it differs by; `gc` keeps its
    // entries as the pipeline's (none unused, none another's).
    let vs = run(&["variants", ps]);
    let line = vs
        .lines()
        .find(|l| l.contains("keys@protocol.t_end=2"))
        .unwrap();
    assert!(line.contains("protocol.t_end=2"), "{vs}");
    assert_eq!(vs.lines().count(), 3, "{vs}");
    // (The file's t_end is 1.5 now, never run: the t_end 1 entries go.)
    let gc = run(&["gc", ps, "--yes"]);
    assert!(
        gc.contains("7 entries") && gc.contains("removed") && !gc.contains("kept:"),
        "{gc}"
    );
    assert_all_fresh(&run(&["status", ps, "--set", "protocol.t_end=2"]));
    let o = grancool(&["run", ps, "--set", "t_end=2"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn gc_lists_then_removes_only_entries_no_pipeline_uses() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "g1", 1.0, "");
    let ps = p.to_str().unwrap();
    run(&["run", ps]);
    // Another t_end: new md, coarse, correlate and scale entries; the old
    // ones are unused by the changed pipeline.
    let yaml = std::fs::read_to_string(&p)
        .unwrap()
        .replace("t_end: 1", "t_end: 1.5");
    std::fs::write(&p, &yaml).unwrap();
    run(&["run", ps]);
    // A second pipeline in the same data folder, with entries of its own
    // (another cell side): listed as its, kept without --all.
    let other = pipeline(dir.path(), "g2", 1.5, "grid:\n  cell_side: 2.0\n");
    let os = other.to_str().unwrap();
    run(&["run", os]);
    let before = results(dir.path(), "g1");
    let dry = run(&["gc", ps]);
    // 2 members x (coarse, correlate) + 1 scale of g2.
    assert!(
        dry.contains("made by pipeline g2, not named here")
            && dry.contains("5 entries")
            && dry.contains("of other pipelines (or of none recorded) kept: --all"),
        "{dry}"
    );
    // 2 members x (md, coarse, correlate) + 1 scale.
    assert!(
        dry.contains("7 entries") && dry.contains("would be removed"),
        "{dry}"
    );
    assert_all_fresh(&run(&["status", ps]));
    let done = run(&["gc", ps, "--yes"]);
    assert!(
        done.contains("7 entries") && done.contains("removed"),
        "{done}"
    );
    // What the pipeline uses is still there and fresh; nothing recomputes.
    assert_all_fresh(&run(&["status", ps]));
    assert_eq!(computed(&run(&["run", ps])), 0);
    assert_same(&results(dir.path(), "g1"), &before);
    assert!(run(&["gc", ps]).contains("0 entries"));
    // g2's entries survived the gc of g1; --all removes them.
    assert_all_fresh(&run(&["status", os]));
    let all = run(&["gc", ps, "--yes", "--all"]);
    assert!(
        all.contains("5 entries") && all.contains("removed"),
        "{all}"
    );
    assert!(run(&["status", os]).contains("missing"));
}

#[test]
fn a_signal_stops_any_stage_cleanly_and_the_rerun_completes() {
    // SIGTERM or SIGINT at fractions of an uninterrupted run's time: the
    // run stops with status 2 and says so (md after a checkpoint), leaves
    // no partial folder but md's, and a plain rerun gives the same results.
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let pa = pipeline(&a, "sg", 6.0, "");
    let pb = pipeline(&b, "sg", 6.0, "");
    let t0 = std::time::Instant::now();
    run(&["run", pa.to_str().unwrap()]);
    let full = t0.elapsed();
    let mut stopped = 0;
    for (k, frac) in [0.15, 0.35, 0.55, 0.75, 0.9].into_iter().enumerate() {
        let child = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args(["run", pb.to_str().unwrap()])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(full.mul_f64(frac));
        let sig = if k % 2 == 0 { "-INT" } else { "-TERM" };
        let _ = Command::new("kill")
            .args([sig, &child.id().to_string()])
            .output();
        let o = child.wait_with_output().unwrap();
        let t = text(&o);
        assert!(!t.contains("panicked"), "{t}");
        if o.status.success() {
            continue;
        }
        assert_eq!(o.status.code(), Some(2), "{sig} at {frac}: {t}");
        assert!(t.contains("stopped on request"), "{sig} at {frac}: {t}");
        stopped += 1;
        for stage in ["init", "coarse", "correlate", "scale"] {
            let d = b.join("data/cache").join(stage);
            let left: Vec<_> = std::fs::read_dir(&d)
                .map(|r| {
                    r.filter_map(Result::ok)
                        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
                        .collect()
                })
                .unwrap_or_default();
            assert!(left.is_empty(), "{sig} at {frac}: {stage} left {left:?}");
        }
    }
    assert!(stopped >= 2, "only {stopped} runs were caught by a signal");
    run(&["run", pb.to_str().unwrap()]);
    assert_same(&results(&a, "sg"), &results(&b, "sg"));
}

#[test]
fn two_members_at_once_give_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    // Long enough (13000 steps) for each md to outlast a 0.05 s progress
    // line and the other member's start on a fast machine.
    let pa = pipeline(&a, "j", 6.0, "");
    let pb = pipeline(&b, "j", 6.0, "");
    run(&["run", pa.to_str().unwrap()]);
    let out = run(&[
        "run",
        pb.to_str().unwrap(),
        "--jobs",
        "2",
        "--progress-every",
        "0.05",
    ]);
    assert_eq!(computed(&out), 9, "{out}");
    assert_same(&results(&a, "j"), &results(&b, "j"));
    // One job runs the two md stages one after the other; two side by side.
    let (one, two) = (md_spans(&a), md_spans(&b));
    assert_eq!((one.len(), two.len()), (2, 2));
    let overlap = |s: &[(f64, f64)]| s[0].0 < s[1].1 && s[1].0 < s[0].1;
    assert!(!overlap(&one), "--jobs 1: {one:?}");
    assert!(overlap(&two), "--jobs 2: {two:?}");
    // Each member's progress lines carry its own label.
    for seed in [1, 2] {
        let tag = format!("progress: md of mu=0.2 seed={seed}:");
        assert!(out.contains(&tag), "no line {tag}\n{out}");
    }
}

/// (start, end) in seconds since the epoch of every md entry's computation:
/// its manifest's time less its recorded seconds.
fn md_spans(dir: &Path) -> Vec<(f64, f64)> {
    let mut spans = Vec::new();
    for e in std::fs::read_dir(dir.join("data/cache/md")).unwrap() {
        let path = e.unwrap().path();
        let manifest = path.join("manifest.txt");
        if !manifest.exists() {
            continue;
        }
        let end = std::fs::metadata(&manifest)
            .unwrap()
            .modified()
            .unwrap()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64();
        let secs: f64 = std::fs::read_to_string(&manifest)
            .unwrap()
            .lines()
            .find_map(|l| l.strip_prefix("seconds ")?.parse().ok())
            .unwrap();
        spans.push((end - secs, end));
    }
    spans.sort_by(|x, y| x.0.total_cmp(&y.0));
    spans
}

#[test]
fn compare_names_the_differing_keys_and_pairs_shared_trajectories() {
    let dir = tempfile::tempdir().unwrap();
    let a = pipeline(dir.path(), "ca", 2.0, "");
    // The same members, another analysis window: the same md entries.
    let b = pipeline(dir.path(), "cb", 2.0, "")
        .to_str()
        .unwrap()
        .to_string();
    let text = std::fs::read_to_string(&b)
        .unwrap()
        .replace("t_min: 0.3", "t_min: 0.5");
    std::fs::write(&b, text).unwrap();
    // Other seeds: an independent ensemble.
    let c = pipeline(dir.path(), "cc", 2.0, "")
        .to_str()
        .unwrap()
        .to_string();
    let text = std::fs::read_to_string(&c)
        .unwrap()
        .replace("seeds: [1, 2]", "seeds: [3, 4]");
    std::fs::write(&c, text).unwrap();
    for p in [a.to_str().unwrap(), &b, &c] {
        run(&["run", p]);
    }
    let shared = run(&["compare", a.to_str().unwrap(), &b]);
    assert!(shared.contains("analysis.t_min: 0.3 -> 0.5"), "{shared}");
    assert!(
        shared.contains("2 members of b share their md entry")
            && shared.contains("only the paired tests")
            && shared.contains("paired by seed")
            && !shared.contains("with p < 0.05 (chance alone")
            && shared.contains("not independent: shared trajectories"),
        "{shared}"
    );
    let indep = run(&["compare", a.to_str().unwrap(), &c]);
    assert!(
        indep.contains("ensemble.seeds: [1, 2] -> [3, 4]"),
        "{indep}"
    );
    assert!(
        !indep.contains("share their md entry") && indep.contains("(chance alone"),
        "{indep}"
    );
    // Each quantity tested at its times, the density field's length too.
    for q in [
        "temperature",
        "kurtosis",
        "l_v",
        "l_v_norm",
        "l_vm",
        "l_rho_k",
    ] {
        assert!(indep.contains(&format!("  {q}: ")), "{q}:\n{indep}");
    }
    let out = dir.path().join("data/results/compare-ca-cc");
    for f in [
        "compare.parquet",
        "compare.png",
        "compare_diff.png",
        "compare.txt",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
}

#[test]
fn damaged_cache_entries_are_named_and_repaired_by_a_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "dm", 1.0, "");
    let ps = p.to_str().unwrap();
    run(&["run", ps]);
    let cache = dir.path().join("data/cache");
    let entry = |stage: &str| -> PathBuf {
        let mut v: Vec<PathBuf> = std::fs::read_dir(cache.join(stage))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_dir())
            .collect();
        v.sort();
        v.remove(0)
    };
    let status_of = |stage: &str| -> String {
        run(&["status", ps])
            .lines()
            .filter(|l| l.contains(&format!(" {stage} ")) && !l.contains("fresh"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    // A dot-file the manifest does not list.
    std::fs::write(entry("coarse").join(".junk"), "x").unwrap();
    assert!(
        status_of("coarse").contains(".junk is not in the manifest"),
        "{}",
        run(&["status", ps])
    );
    // An entry folder replaced by a file; a lock file by an empty folder.
    let corr = entry("correlate");
    std::fs::remove_dir_all(&corr).unwrap();
    std::fs::write(&corr, "in the way").unwrap();
    assert!(
        status_of("correlate").contains("is a file, not a folder"),
        "{}",
        run(&["status", ps])
    );
    let lock = corr.with_extension("lock");
    std::fs::remove_file(&lock).unwrap();
    std::fs::create_dir(&lock).unwrap();
    // An md entry without its manifest.
    let md = entry("md");
    std::fs::remove_file(md.join("manifest.txt")).unwrap();
    assert!(
        status_of("md").contains("has no manifest"),
        "{}",
        run(&["status", ps])
    );
    // One plain rerun repairs all of it: no hand repair.
    run(&["run", ps]);
    let st = run(&["status", ps]);
    assert_all_fresh(&st);
    assert!(corr.is_dir() && lock.is_file());
}

#[test]
fn a_killed_republish_of_other_results_leaves_old_or_new_never_a_mix() {
    // Two versions of one pipeline (another fit window: another scaling
    // table) published in turn, each run killed at fractions of its time:
    // every table of the results folder must come from one version.
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "rp", 2.0, "");
    let ps = p.to_str().unwrap().to_string();
    let text_a = std::fs::read_to_string(&p).unwrap();
    let text_b = text_a.replace("t_min: 0.3", "t_min: 0.5");
    assert_ne!(text_a, text_b);
    let res = dir.path().join("data/results/rp");
    let shas = || -> Vec<String> {
        ["thermo", "lengths", "lengths_mean", "scaling", "frames"]
            .iter()
            .map(|n| {
                grancool_io::Table::read(&res.join(format!("{n}.parquet")))
                    .unwrap()
                    .meta_str("provenance.pipeline_sha256")
                    .unwrap()
                    .to_string()
            })
            .collect()
    };
    let mut version = Vec::new();
    let mut took = Vec::new();
    for t in [&text_a, &text_b] {
        std::fs::write(&p, t).unwrap();
        let t0 = std::time::Instant::now();
        run(&["run", &ps]);
        let s = shas();
        assert!(s.iter().all(|x| *x == s[0]), "{s:?}");
        version.push(s[0].clone());
        took.push(t0.elapsed());
    }
    assert_ne!(version[0], version[1]);
    // Both scale entries are cached now: a run only publishes and reports.
    let t0 = std::time::Instant::now();
    std::fs::write(&p, &text_a).unwrap();
    run(&["run", &ps]);
    let publish = t0.elapsed();
    let mut kills = 0;
    for (k, frac) in [0.15, 0.3, 0.45, 0.6, 0.75, 0.9].into_iter().enumerate() {
        std::fs::write(&p, if k % 2 == 0 { &text_b } else { &text_a }).unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_grancool"))
            .args(["run", &ps, "-q"])
            .spawn()
            .unwrap();
        std::thread::sleep(publish.mul_f64(frac));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
        let s = shas();
        assert!(
            s.iter().all(|x| *x == s[0]) && version.contains(&s[0]),
            "a mix after a kill at {frac}: {s:?}"
        );
    }
    assert!(
        kills > 0,
        "never caught a publish alive ({took:?}, {publish:?})"
    );
}

/// Every table of the committed md entries under `dir/data/cache/md`, as
/// "entry/file".
fn md_tables(dir: &Path) -> Vec<(String, grancool_io::Table)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir.join("data/cache/md")).unwrap() {
        let e = e.unwrap().path();
        if !e.is_dir() || e.extension().is_some() {
            continue;
        }
        for f in std::fs::read_dir(&e).unwrap() {
            let f = f.unwrap().path();
            if f.extension().is_some_and(|x| x == "parquet") {
                let mut t = grancool_io::Table::read(&f).unwrap();
                t.source = None;
                let name = |p: &Path| p.file_name().unwrap().to_string_lossy().into_owned();
                out.push((format!("{}/{}", name(&e), name(&f)), t));
            }
        }
    }
    out.sort_by(|x, y| x.0.cmp(&y.0));
    out
}

#[test]
fn a_later_t_end_continues_the_finished_md_runs_to_a_straight_runs_files() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let straight = pipeline(&a, "t9", 4.0, "");
    run(&["run", straight.to_str().unwrap()]);
    // The same members to t = 2, then to t = 4 in the same data folder.
    let short = pipeline(&b, "t9s", 2.0, "");
    run(&["run", short.to_str().unwrap()]);
    let long = pipeline(&b, "t9", 4.0, "");
    let status = run(&["status", long.to_str().unwrap()]);
    assert_eq!(
        status
            .matches("continues the finished run to t = 2: computes only the rest")
            .count(),
        2,
        "{status}"
    );
    let out = run(&["run", long.to_str().unwrap()]);
    assert_eq!(
        out.matches("continues the finished run to t = 2 in")
            .count(),
        2,
        "{out}"
    );
    // Resumed at the short runs' last step (t_relax 0.5 and t = 2 at dt
    // 0.0005), not at 0.
    let at: Vec<u64> = out
        .lines()
        .filter_map(|l| {
            l.strip_prefix("resuming ")?
                .rsplit_once(" at step ")?
                .1
                .parse()
                .ok()
        })
        .collect();
    assert_eq!(at, [5000, 5000], "{out}");
    assert_same(&results(&a, "t9"), &results(&b, "t9"));
    // The md entries to t = 4 hold the straight runs' tables; the entries
    // to t = 2 are still whole beside them.
    let (ta, tb) = (md_tables(&a), md_tables(&b));
    assert!(ta.len() >= 2 * 5, "{} md tables", ta.len());
    for (name, x) in &ta {
        let y = tb
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("{name}: not in the continued runs"));
        assert_same(std::slice::from_ref(x), std::slice::from_ref(&y.1));
    }
    assert!(tb.len() > ta.len(), "the entries to t = 2 are gone");
    assert_all_fresh(&run(&["status", short.to_str().unwrap()]));
    assert_all_fresh(&run(&["status", long.to_str().unwrap()]));
}

/// A pipeline of members at the frictions `mu` (seeds 1 and 2), its data
/// folder in `dir`.
fn pipeline_mu(dir: &Path, name: &str, mu: &str) -> PathBuf {
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(
        &p,
        format!(
            "name: {name}\ndata: {}\ninit:\n  n: 1200\nensemble:\n  mu: {mu}\n  seeds: [1, 2]\n\
             protocol:\n  t_relax: 0.5\n  t_end: 2.0\n  thermo_every: 100\n  checkpoint_secs: 0.05\n\
             analysis:\n  t_min: 0.3\n  haff_t_max: 1.0\n  n_boot: 100\n",
            dir.join("data").display()
        ),
    )
    .unwrap();
    p
}

#[test]
fn a_member_at_another_mu_starts_from_the_relaxed_state_to_a_straight_runs_files() {
    let dir = tempfile::tempdir().unwrap();
    let (x, y, b) = (
        dir.path().join("x"),
        dir.path().join("y"),
        dir.path().join("b"),
    );
    for d in [&x, &y, &b] {
        std::fs::create_dir_all(d).unwrap();
    }
    // Straight runs: each friction alone in its own data folder.
    run(&["run", pipeline_mu(&x, "r1", "[0.1]").to_str().unwrap()]);
    run(&["run", pipeline_mu(&y, "r2", "[0.2]").to_str().unwrap()]);
    // The same members in one data folder: mu = 0.1 first, then both.
    run(&["run", pipeline_mu(&b, "r1", "[0.1]").to_str().unwrap()]);
    let both = pipeline_mu(&b, "r12", "[0.1, 0.2]");
    let status = run(&["status", both.to_str().unwrap()]);
    assert_eq!(
        status
            .matches("starts from the relaxed state of a finished run at another μ")
            .count(),
        2,
        "{status}"
    );
    let out = run(&["run", both.to_str().unwrap()]);
    assert_eq!(
        out.matches("starts from the relaxed state in").count(),
        2,
        "{out}"
    );
    // Resumed where the relaxation ends (t_relax 0.5 at dt 0.0005).
    let at: Vec<u64> = out
        .lines()
        .filter_map(|l| {
            l.strip_prefix("resuming ")?
                .rsplit_once(" at step ")?
                .1
                .parse()
                .ok()
        })
        .collect();
    assert_eq!(at, [1000, 1000], "{out}");
    // Every md table of the seeded runs (relaxed state, thermo, snapshots,
    // final state) is the straight run's.
    let straight: Vec<_> = md_tables(&x).into_iter().chain(md_tables(&y)).collect();
    let seeded = md_tables(&b);
    let names =
        |v: &[(String, grancool_io::Table)]| v.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
    assert_eq!(
        names(&straight).len(),
        names(&seeded).len(),
        "{:?}\n{:?}",
        names(&straight),
        names(&seeded)
    );
    assert!(
        seeded
            .iter()
            .filter(|(n, _)| n.ends_with("/relaxed.parquet"))
            .count()
            == 4,
        "{:?}",
        seeded.iter().map(|(n, _)| n).collect::<Vec<_>>()
    );
    for (name, t) in &seeded {
        let s = straight
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("{name}: not among the straight runs' tables"));
        assert_same(std::slice::from_ref(&s.1), std::slice::from_ref(t));
    }
    assert_all_fresh(&run(&["status", both.to_str().unwrap()]));
}

#[test]
fn a_run_prints_its_answer_in_a_few_lines_and_every_row_with_v() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "few", 1.0, "");
    let o = grancool(&["run", p.to_str().unwrap()]);
    assert!(o.status.success(), "{}", common::text(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(out.lines().count() <= 15, "{out}");
    for part in [
        "verdict on 1/3 (L_v)",
        "verdict on 1/3 (L_v,norm)",
        "L_v ~ t^(",
        "stages computed",
    ] {
        assert!(out.contains(part), "{part:?} not in\n{out}");
    }
    assert!(
        !out.contains("alpha_spread") && !out.contains("md of"),
        "{out}"
    );
    // Every frame's snapshot opens from the results folder by from_results.
    let res = dir.path().join("data/results/few");
    let frames = grancool_io::Table::read(&res.join("frames.parquet")).unwrap();
    let paths = frames.str("from_results").unwrap();
    assert!(!paths.is_empty());
    for (k, rel) in paths.iter().enumerate() {
        let (_, meta) = grancool_io::read_snapshot(&res.join(rel)).unwrap();
        assert_eq!(meta.t, frames.f64("t").unwrap()[k], "{rel}");
    }
    let o = grancool(&["run", p.to_str().unwrap(), "--force", "scale", "-v"]);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(out.contains("alpha_spread"), "{out}");
}

#[test]
fn a_run_waiting_for_a_held_entry_says_so_and_gives_up_at_its_lock_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(dir.path(), "lk", 1.0, "");
    let ps = p.to_str().unwrap();
    // The first init entry's lock, held here as another run would hold it.
    let js = run(&["status", ps, "--json"]);
    let entry = js
        .lines()
        .find(|l| l.contains("\"stage\": \"init\""))
        .and_then(|l| l.split("\"dir\": \"").nth(1))
        .and_then(|r| r.split('"').next())
        .unwrap()
        .to_string();
    let lock = PathBuf::from(format!("{entry}.lock"));
    std::fs::create_dir_all(lock.parent().unwrap()).unwrap();
    std::fs::write(&lock, "pid 1 (a test holding the lock)\n").unwrap();
    let held = std::fs::OpenOptions::new().write(true).open(&lock).unwrap();
    held.lock().unwrap();
    let started = std::time::Instant::now();
    let o = Command::new("timeout")
        .args(["-s", "KILL", "20", env!("CARGO_BIN_EXE_grancool")])
        .args(["run", ps, "--lock-timeout", "0.5"])
        .output()
        .unwrap();
    let said = common::text(&o);
    assert_eq!(o.status.code(), Some(2), "{said}");
    assert!(
        said.contains("waiting for") && said.contains("a test holding the lock"),
        "{said}"
    );
    assert!(said.contains("gave up after waiting"), "{said}");
    assert!(started.elapsed().as_secs_f64() < 15.0);
    drop(held);
    run(&["run", ps]);
}
