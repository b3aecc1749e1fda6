//! `run --dry-run`'s md estimates from the cost records of cached md
//! entries (`cost.csv`): each record's wall time as a function of t, read
//! between the member's start and end and scaled by the particle count;
//! and its placements' from the cached init entries' seconds.

use std::path::Path;

use crate::cache::plan::Stage;
use crate::cache::store::{Cache, read_manifest, stage_seconds};
use crate::formats::cost::{COST_FILE, CostRow, read_cost};

/// What a dry run estimates from: the md cost records and the placements'
/// (N, seconds) of this pipeline's cache and of the caches lent to it.
pub(crate) struct Sources {
    pub md: Vec<Record>,
    /// How many of `md` are this pipeline's own.
    pub own_md: usize,
    pub init: Vec<(f64, f64)>,
}

impl Sources {
    /// `own`'s records, then those of each lent pipeline (its file and its
    /// data folder); a lent one without md cost records is an error naming
    /// it.
    pub(crate) fn gather(
        own: &Cache,
        lent: &[(&Path, std::path::PathBuf)],
    ) -> anyhow::Result<Self> {
        let mut md = records(own);
        let own_md = md.len();
        let mut init = init_records(own);
        for (file, data) in lent {
            let cache = Cache::new(data);
            let found = records(&cache);
            if found.is_empty() {
                anyhow::bail!(
                    "{}: --costs-from: its data folder {} holds no md run with a cost record \
                     (cost.csv)",
                    file.display(),
                    data.display()
                );
            }
            md.extend(found);
            init.extend(init_records(&cache));
        }
        Ok(Self { md, own_md, init })
    }
}

/// A manifest's `param KEY=VALUE` value.
fn manifest_param<'a>(manifest: &'a str, key: &str) -> Option<&'a str> {
    manifest.lines().find_map(|l| {
        l.strip_prefix("param ")?
            .strip_prefix(key)?
            .strip_prefix('=')
    })
}

/// One cached md run's record: its N, the protocol keys it ran with
/// (`engine`, `dt`, `dt_max`, `collisions`, `mu`, as its manifest writes
/// them) and its rows.
pub(crate) struct Record {
    pub n: f64,
    pub keys: Vec<(String, String)>,
    pub rows: Vec<CostRow>,
}

/// The protocol keys a record is matched on, most telling first.
const MATCH: [&str; 6] = [
    "protocol.engine",
    "protocol.dt_max",
    "protocol.dt",
    "protocol.dt_relax",
    "protocol.collisions",
    "ensemble.mu",
];

/// The cost records of every md entry in the cache that has one.
fn records(cache: &Cache) -> Vec<Record> {
    let Ok(entries) = std::fs::read_dir(cache.stage_root(Stage::Md)) else {
        return Vec::new();
    };
    entries
        .filter_map(std::result::Result::ok)
        .filter_map(|e| record_of(&e.path()))
        .collect()
}

fn record_of(dir: &Path) -> Option<Record> {
    let manifest = read_manifest(dir)?;
    let rows = read_cost(&dir.join(COST_FILE)).ok()?;
    let n = manifest_param(&manifest, "init.n")?.parse().ok()?;
    let keys = MATCH
        .iter()
        .filter_map(|k| manifest_param(&manifest, k).map(|v| ((*k).to_string(), v.to_string())))
        .collect();
    (rows.len() >= 2).then_some(Record { n, keys, rows })
}

/// The cached init entries' (N, wall seconds), from their manifests.
fn init_records(cache: &Cache) -> Vec<(f64, f64)> {
    let Ok(entries) = std::fs::read_dir(cache.stage_root(Stage::Init)) else {
        return Vec::new();
    };
    entries
        .filter_map(std::result::Result::ok)
        .filter_map(|e| {
            let dir = e.path();
            let n = manifest_param(&read_manifest(&dir)?, "init.n")?
                .parse()
                .ok()?;
            Some((n, stage_seconds(&dir)?))
        })
        .filter(|&(n, s)| n > 0.0 && s > 0.0)
        .collect()
}

/// Wall seconds of a placement of `n` particles from the init records of
/// the largest N among them (a placement's cost a particle grows with N,
/// as its grids leave the caches: the nearest record is the best guide),
/// scaled by N; None without one.
pub(crate) fn init_seconds(records: &[(f64, f64)], n: f64) -> Option<f64> {
    let top = records.iter().map(|r| r.0).fold(f64::NAN, f64::max);
    let per: Vec<f64> = records
        .iter()
        .filter(|r| r.0 == top)
        .map(|r| r.1 / r.0)
        .collect();
    (!per.is_empty()).then(|| n * per.iter().sum::<f64>() / per.len() as f64)
}

/// Wall seconds of a run of `n` particles from t_a to t_b with the
/// protocol keys `keys` (as manifests write them), from the records that
/// share the most of those keys (each scaled by n over its own N, then
/// averaged); None without a record.
pub(crate) fn md_seconds(
    records: &[Record],
    keys: &[(String, String)],
    n: f64,
    (t_a, t_b): (f64, f64),
) -> Option<(f64, usize)> {
    let score = |r: &Record| {
        MATCH
            .iter()
            .enumerate()
            .filter(|(_, k)| {
                let of =
                    |v: &[(String, String)]| v.iter().find(|x| x.0 == **k).map(|x| x.1.clone());
                of(&r.keys).is_some() && of(&r.keys) == of(keys)
            })
            .map(|(i, _)| 1 << (MATCH.len() - i))
            .sum::<u32>()
    };
    let best = records.iter().map(score).max()?;
    let picked: Vec<&Record> = records.iter().filter(|r| score(r) == best).collect();
    let est: Vec<f64> = picked
        .iter()
        .map(|r| (wall_at(&r.rows, t_b) - wall_at(&r.rows, t_a)).max(0.0) * n / r.n)
        .collect();
    Some((est.iter().sum::<f64>() / est.len() as f64, est.len()))
}

/// A record's wall seconds at t: linear in t between its rows; before its
/// first row at its first segment's rate in t; past its last, at the rate
/// per ln t of its last half decade (a cooling gas's collisions, and so its
/// late cost, come at a constant rate in ln t), or linear in t where the
/// record ends before t = 1.
fn wall_at(rows: &[CostRow], t: f64) -> f64 {
    let (first, last) = (rows[0], rows[rows.len() - 1]);
    let lin = |a: &CostRow, b: &CostRow, t: f64| {
        if b.t > a.t {
            a.wall_s + (b.wall_s - a.wall_s) * (t - a.t) / (b.t - a.t)
        } else {
            a.wall_s
        }
    };
    if t <= first.t {
        return lin(&rows[0], &rows[1], t);
    }
    if t >= last.t {
        if last.t >= 1.0 && t > last.t {
            let from = rows
                .iter()
                .rev()
                .find(|r| r.t > 0.0 && r.t <= last.t / 10f64.sqrt())
                .copied();
            if let Some(a) = from {
                let per_ln = (last.wall_s - a.wall_s) / (last.t / a.t).ln();
                return last.wall_s + per_ln * (t / last.t).ln();
            }
        }
        return lin(&rows[rows.len() - 2], &last, t);
    }
    let k = rows.partition_point(|r| r.t <= t);
    lin(&rows[k - 1], &rows[k], t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: f64, wall_s: f64) -> CostRow {
        CostRow {
            t,
            step: 0,
            wall_s,
            n_steps: 0,
            event_steps: 0,
            collisions: 0,
            contacts: 0,
        }
    }

    fn keys(engine: &str) -> Vec<(String, String)> {
        vec![("protocol.engine".into(), engine.into())]
    }

    #[test]
    fn estimates_read_the_record_between_the_runs_times_and_scale_with_n() {
        // 2 s a unit of t in the relaxation, then 10 s a decade of t.
        let rows = vec![
            row(-10.0, 0.0),
            row(0.0, 20.0),
            row(1.0, 22.0),
            row(10.0, 32.0),
            row(100.0, 42.0),
        ];
        let recs = [
            Record {
                n: 1000.0,
                keys: keys("auto"),
                rows: rows.clone(),
            },
            Record {
                n: 1000.0,
                keys: keys("stepped"),
                rows: rows.iter().map(|r| row(r.t, 5.0 * r.wall_s)).collect(),
            },
        ];
        // Inside the record, at twice its N: twice its seconds.
        let (s, k) = md_seconds(&recs, &keys("auto"), 2000.0, (-10.0, 100.0)).unwrap();
        assert_eq!(k, 1);
        assert!((s - 84.0).abs() < 1e-9, "{s}");
        // A longer relaxation at its first segment's rate; a later end at
        // the last half decade's rate per ln t.
        let (s, _) = md_seconds(&recs, &keys("auto"), 1000.0, (-50.0, 1000.0)).unwrap();
        assert!((s - (80.0 + 52.0)).abs() < 1e-9, "{s}");
        // A continued run: only the rest.
        let (s, _) = md_seconds(&recs, &keys("auto"), 1000.0, (10.0, 100.0)).unwrap();
        assert!((s - 10.0).abs() < 1e-9, "{s}");
        // The record of the same engine is preferred.
        let (s, _) = md_seconds(&recs, &keys("stepped"), 1000.0, (0.0, 1.0)).unwrap();
        assert!((s - 10.0).abs() < 1e-9, "{s}");
        assert!(md_seconds(&[], &keys("auto"), 1.0, (0.0, 1.0)).is_none());
    }

    #[test]
    fn a_placement_is_estimated_from_the_largest_cached_one_scaled_by_n() {
        // 1000 particles in 1 s, 4000 in 8 s and 6 s: the larger ones'
        // 1.75 ms a particle.
        let recs = [(1000.0, 1.0), (4000.0, 8.0), (4000.0, 6.0)];
        let s = init_seconds(&recs, 8000.0).unwrap();
        assert!((s - 14.0).abs() < 1e-9, "{s}");
        assert!(init_seconds(&[], 8000.0).is_none());
    }
}
