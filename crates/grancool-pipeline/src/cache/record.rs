//! One typed record per stage: the parameters its cache key is made of,
//! as values of their own types, each stage's record implementing
//! [`Record`] once (the executors compute an entry from it through
//! `exec::stage::Compute`). The key's canonical `name=value` lines
//! are made from the record ([`Record::key_lines`]), and a manifest's
//! `param` lines read back into it ([`Record::from_lines`]), so reuse
//! (extending an md run, starting from a sibling's relaxed state) and
//! staleness compare values field by field and name each change as a typed
//! [`KeyChange`] (as cargo's `DirtyReason` names a changed input).

use serde::Serialize;

use grancool_coarse::GridParams;
use grancool_core::Model;
use grancool_init::InitParams;
use grancool_md::Protocol;
use grancool_scaling::analysis::AnalysisParams;

use super::plan::{KeyChange, Member, Params, Stage, kv, section};
use crate::file::config::{Pipeline, init_params};
use crate::file::params::{SetError, fields, with_key_texts};

/// The init stage's record: the placement's parameters (its size, seed
/// and core distance included), the model and the step it records.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct InitRecord {
    pub init: InitParams,
    pub model: Model,
    pub dt: f64,
}

/// The md stage's record: μ and the protocol (its step `dt` included,
/// which the init key holds).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MdRecord {
    pub mu: f64,
    pub protocol: Protocol,
}

/// The coarse stage's record: the grid and how empty cells are treated.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CoarseRecord {
    pub grid: GridParams,
    pub void_policy: String,
}

/// The correlate stage's record: the lengths table's schema tag.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CorrelateRecord {
    pub schema: String,
}

/// The scale stage's record: the analysis's parameters and its table's tag.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ScaleRecord {
    pub analysis: AnalysisParams,
    pub tag: String,
}

/// A stage's record.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum StageRecord {
    Init(InitRecord),
    Md(MdRecord),
    Coarse(CoarseRecord),
    Correlate(CorrelateRecord),
    Scale(ScaleRecord),
}

/// A manifest's lines that do not read back as a record.
#[derive(Debug, thiserror::Error)]
pub(crate) enum RecordError {
    #[error("no `{0}` line")]
    Missing(&'static str),
    #[error("`{field}` is {text:?}, not a number")]
    NotANumber { field: String, text: String },
    #[error("{section}.{source}")]
    Field {
        section: &'static str,
        #[source]
        source: SetError,
    },
}

/// The lines of one section (`section.field`), fields bare.
fn texts<'a>(lines: &[(&'a str, &'a str)], name: &str) -> Vec<(String, String)> {
    lines
        .iter()
        .filter_map(|(k, v)| {
            k.strip_prefix(name)
                .and_then(|f| f.strip_prefix('.'))
                .map(|f| (f.to_string(), (*v).to_string()))
        })
        .collect()
}

/// A section read back from its lines over `T`'s defaults.
fn read<T: Serialize + serde::de::DeserializeOwned + Default>(
    lines: &[(&str, &str)],
    section: &'static str,
) -> Result<T, RecordError> {
    with_key_texts(&T::default(), &texts(lines, section))
        .map_err(|source| RecordError::Field { section, source })
}

/// The value of one line.
fn line<'a>(lines: &[(&'a str, &'a str)], key: &'static str) -> Result<&'a str, RecordError> {
    lines
        .iter()
        .find(|(k, _)| *k == key)
        .map(|(_, v)| *v)
        .ok_or(RecordError::Missing(key))
}

/// The number of one line.
fn number<T: std::str::FromStr>(
    lines: &[(&str, &str)],
    key: &'static str,
) -> Result<T, RecordError> {
    let text = line(lines, key)?;
    text.parse().map_err(|_| RecordError::NotANumber {
        field: key.to_string(),
        text: text.to_string(),
    })
}

/// One change, its values as the key writes them.
fn change(field: &str, old: impl ToString, new: impl ToString) -> KeyChange {
    KeyChange {
        field: field.to_string(),
        old: old.to_string(),
        new: new.to_string(),
    }
}

/// The fields of a section in which `new` differs from `old`, typed value
/// against typed value, but those `skip` names.
fn field_changes<T: Serialize>(name: &str, old: &T, new: &T, skip: &[&str]) -> Vec<KeyChange> {
    fields(old)
        .into_iter()
        .zip(fields(new))
        .filter(|((k, o), (_, n))| o != n && !skip.contains(&k.as_str()))
        .map(|((k, o), (_, n))| change(&format!("{name}.{k}"), o.key_text(), n.key_text()))
        .collect()
}

/// A change of a value outside the sections, if any.
fn value_change<T: PartialEq + std::fmt::Display>(
    field: &str,
    old: &T,
    new: &T,
) -> Option<KeyChange> {
    (old != new).then(|| change(field, old, new))
}

/// A stage's typed record, implemented once per stage: the lines of its
/// key, the record read back from a manifest's lines, and the typed
/// changes between two records (the reasons an entry is stale).
pub(crate) trait Record: Sized {
    /// Its stage.
    const STAGE: Stage;

    /// Its lines of the stage's key (and manifest): every field but those
    /// [`super::plan::NOT_IN_KEY`] names and those at their
    /// [`crate::file::params::IN_KEY_UNLESS`] value.
    fn key_lines(&self) -> Params;

    /// The record from a key's or a manifest's lines (the lines of other
    /// stages are passed over); the fields the key leaves out at their
    /// defaults.
    fn from_lines(lines: &[(&str, &str)]) -> Result<Self, RecordError>;

    /// The fields in which it differs from `old`, typed value against
    /// typed value.
    fn changes(&self, old: &Self) -> Vec<KeyChange>;
}

impl Record for InitRecord {
    const STAGE: Stage = Stage::Init;

    fn key_lines(&self) -> Params {
        let mut v = vec![kv("init.n", self.init.n)];
        v.extend(section("init", &self.init, &["n"]));
        v.extend(section("model", &self.model, &[]));
        v.push(kv("ensemble.seeds", self.init.seed));
        v.push(kv("protocol.dt", self.dt));
        v.push(kv("const.init.min_distance", self.init.min_distance));
        v.push(kv("const.init.melt_bragg", self.init.melt_bragg));
        v
    }

    fn from_lines(lines: &[(&str, &str)]) -> Result<Self, RecordError> {
        let mut init: InitParams = read(lines, "init")?;
        init.seed = number(lines, "ensemble.seeds")?;
        init.min_distance = number(lines, "const.init.min_distance")?;
        init.melt_bragg = number(lines, "const.init.melt_bragg")?;
        Ok(InitRecord {
            init,
            model: read(lines, "model")?,
            dt: number(lines, "protocol.dt")?,
        })
    }

    fn changes(&self, o: &Self) -> Vec<KeyChange> {
        let (a, b) = (&o.init, &self.init);
        let mut out = field_changes("init", a, b, &[]);
        out.extend(field_changes("model", &o.model, &self.model, &[]));
        out.extend(value_change("ensemble.seeds", &a.seed, &b.seed));
        out.extend(value_change("protocol.dt", &o.dt, &self.dt));
        out.extend(value_change(
            "const.init.min_distance",
            &a.min_distance,
            &b.min_distance,
        ));
        out.extend(value_change(
            "const.init.melt_bragg",
            &a.melt_bragg,
            &b.melt_bragg,
        ));
        out
    }
}

impl Record for MdRecord {
    const STAGE: Stage = Stage::Md;

    fn key_lines(&self) -> Params {
        let mut v = vec![kv("ensemble.mu", self.mu)];
        v.extend(section("protocol", &self.protocol, &[]));
        v.push(kv("const.md.blowup", self.protocol.blowup));
        v
    }

    fn from_lines(lines: &[(&str, &str)]) -> Result<Self, RecordError> {
        let mut protocol: Protocol = read(lines, "protocol")?;
        protocol.blowup = number(lines, "const.md.blowup")?;
        Ok(MdRecord {
            mu: number(lines, "ensemble.mu")?,
            protocol,
        })
    }

    /// `checkpoint_secs` is not compared: when a checkpoint is written,
    /// not what is computed.
    fn changes(&self, o: &Self) -> Vec<KeyChange> {
        let (a, b) = (&o.protocol, &self.protocol);
        let mut out: Vec<KeyChange> = value_change("ensemble.mu", &o.mu, &self.mu)
            .into_iter()
            .collect();
        out.extend(field_changes("protocol", a, b, &["checkpoint_secs"]));
        out.extend(value_change("const.md.blowup", &a.blowup, &b.blowup));
        out
    }
}

impl Record for CoarseRecord {
    const STAGE: Stage = Stage::Coarse;

    fn key_lines(&self) -> Params {
        let mut v = section("grid", &self.grid, &[]);
        v.push(kv("const.coarse.void_policy", &self.void_policy));
        v
    }

    fn from_lines(lines: &[(&str, &str)]) -> Result<Self, RecordError> {
        Ok(CoarseRecord {
            grid: read(lines, "grid")?,
            void_policy: line(lines, "const.coarse.void_policy")?.to_string(),
        })
    }

    fn changes(&self, o: &Self) -> Vec<KeyChange> {
        let mut out = field_changes("grid", &o.grid, &self.grid, &[]);
        out.extend(value_change(
            "const.coarse.void_policy",
            &o.void_policy,
            &self.void_policy,
        ));
        out
    }
}

impl Record for CorrelateRecord {
    const STAGE: Stage = Stage::Correlate;

    fn key_lines(&self) -> Params {
        vec![kv("const.correlate.schema", &self.schema)]
    }

    fn from_lines(lines: &[(&str, &str)]) -> Result<Self, RecordError> {
        Ok(CorrelateRecord {
            schema: line(lines, "const.correlate.schema")?.to_string(),
        })
    }

    fn changes(&self, o: &Self) -> Vec<KeyChange> {
        value_change("const.correlate.schema", &o.schema, &self.schema)
            .into_iter()
            .collect()
    }
}

impl Record for ScaleRecord {
    const STAGE: Stage = Stage::Scale;

    fn key_lines(&self) -> Params {
        let mut v = vec![kv("const.scale.tag", &self.tag)];
        v.extend(section("analysis", &self.analysis, &[]));
        v
    }

    fn from_lines(lines: &[(&str, &str)]) -> Result<Self, RecordError> {
        Ok(ScaleRecord {
            analysis: read(lines, "analysis")?,
            tag: line(lines, "const.scale.tag")?.to_string(),
        })
    }

    fn changes(&self, o: &Self) -> Vec<KeyChange> {
        let mut out = field_changes("analysis", &o.analysis, &self.analysis, &[]);
        out.extend(value_change("const.scale.tag", &o.tag, &self.tag));
        out
    }
}

impl StageRecord {
    /// The record of a member's stage in a pipeline (its scale stage's,
    /// which is the ensemble's, for [`Stage::Scale`]).
    pub(crate) fn of(p: &Pipeline, m: &Member, stage: Stage) -> Self {
        match stage {
            Stage::Init => StageRecord::Init(InitRecord {
                init: init_params(p, m.n, m.seed),
                model: p.model,
                dt: p.protocol.dt,
            }),
            Stage::Md => StageRecord::Md(MdRecord {
                mu: m.mu,
                protocol: p.protocol.clone(),
            }),
            Stage::Coarse => StageRecord::Coarse(CoarseRecord {
                grid: p.grid.clone(),
                void_policy: grancool_coarse::VOID_POLICY.to_string(),
            }),
            Stage::Correlate => StageRecord::Correlate(CorrelateRecord {
                schema: crate::formats::correlation::LENGTHS_SCHEMA.to_string(),
            }),
            Stage::Scale => StageRecord::Scale(scale_record(p)),
        }
    }

    /// Its stage's [`Record::key_lines`].
    pub(crate) fn key_lines(&self) -> Params {
        match self {
            StageRecord::Init(r) => r.key_lines(),
            StageRecord::Md(r) => r.key_lines(),
            StageRecord::Coarse(r) => r.key_lines(),
            StageRecord::Correlate(r) => r.key_lines(),
            StageRecord::Scale(r) => r.key_lines(),
        }
    }

    /// A stage's record from a key's or a manifest's lines
    /// ([`Record::from_lines`]).
    pub(crate) fn from_lines(stage: Stage, lines: &[(&str, &str)]) -> Result<Self, RecordError> {
        Ok(match stage {
            Stage::Init => StageRecord::Init(InitRecord::from_lines(lines)?),
            Stage::Md => StageRecord::Md(MdRecord::from_lines(lines)?),
            Stage::Coarse => StageRecord::Coarse(CoarseRecord::from_lines(lines)?),
            Stage::Correlate => StageRecord::Correlate(CorrelateRecord::from_lines(lines)?),
            Stage::Scale => StageRecord::Scale(ScaleRecord::from_lines(lines)?),
        })
    }

    /// The fields in which this record differs from `old` ([`Record::changes`];
    /// another stage's record is every field changed, named by the stage).
    pub(crate) fn changes(&self, old: &StageRecord) -> Vec<KeyChange> {
        match (old, self) {
            (StageRecord::Init(o), StageRecord::Init(n)) => n.changes(o),
            (StageRecord::Md(o), StageRecord::Md(n)) => n.changes(o),
            (StageRecord::Coarse(o), StageRecord::Coarse(n)) => n.changes(o),
            (StageRecord::Correlate(o), StageRecord::Correlate(n)) => n.changes(o),
            (StageRecord::Scale(o), StageRecord::Scale(n)) => n.changes(o),
            _ => vec![change("stage", old.stage(), self.stage())],
        }
    }

    /// Its stage.
    pub(crate) fn stage(&self) -> Stage {
        match self {
            StageRecord::Init(_) => InitRecord::STAGE,
            StageRecord::Md(_) => MdRecord::STAGE,
            StageRecord::Coarse(_) => CoarseRecord::STAGE,
            StageRecord::Correlate(_) => CorrelateRecord::STAGE,
            StageRecord::Scale(_) => ScaleRecord::STAGE,
        }
    }
}

/// The ensemble analysis's record (every field of [`AnalysisParams`]) and
/// its table's tag.
pub(crate) fn scale_record(p: &Pipeline) -> ScaleRecord {
    ScaleRecord {
        analysis: p.analysis.clone(),
        tag: super::plan::SCALE_TAG.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::file::params::{Leaf, with_fields};

    /// `x` with one field at another value of its type: numbers moved,
    /// options set, flags flipped, lists one longer, a unit enum at
    /// another of the variant names tried (None: the field's type took
    /// none of them).
    fn moved<T: Serialize + serde::de::DeserializeOwned + PartialEq>(
        x: &T,
        field: &str,
    ) -> Option<T> {
        let (_, v) = fields(x).into_iter().find(|(k, _)| k == field)?;
        let tries: Vec<String> = match v {
            Leaf::Float(f) => vec![Leaf::Float(f * 1.5 + 0.25).yaml()],
            Leaf::Int(i) => vec![(i + 1).to_string()],
            Leaf::Bool(b) => vec![(!b).to_string()],
            Leaf::Null => vec!["3".into(), "0.004".into()],
            Leaf::Seq(s) => {
                let mut s = s.clone();
                s.push(s.last().cloned().unwrap_or(Leaf::Float(1.0)));
                vec![Leaf::Seq(s).yaml(), "[1.0]".into()]
            }
            Leaf::Str(_) => [
                "random",
                "melted",
                "split",
                "half-step",
                "stepped",
                "event",
                "auto",
                "exact",
            ]
            .map(|n| Leaf::Str(n.into()).yaml())
            .to_vec(),
        };
        tries.into_iter().find_map(|t| {
            with_fields(x, &[(field.to_string(), t)])
                .ok()
                .filter(|y| fields(y) != fields(x))
        })
    }

    /// The base record of every stage, and every variant of it with one
    /// field changed: each field of each section, and each value outside
    /// the sections.
    fn records() -> Vec<(StageRecord, Vec<(String, StageRecord)>)> {
        let init = InitRecord {
            init: InitParams {
                n: 1200,
                seed: 3,
                min_distance: 1.1,
                ..InitParams::default()
            },
            model: Model::default(),
            dt: 0.0005,
        };
        let md = MdRecord {
            mu: 0.1,
            protocol: Protocol::default(),
        };
        let coarse = CoarseRecord {
            grid: GridParams::default(),
            void_policy: grancool_coarse::VOID_POLICY.into(),
        };
        let correlate = CorrelateRecord {
            schema: crate::formats::correlation::LENGTHS_SCHEMA.into(),
        };
        let scale = ScaleRecord {
            analysis: AnalysisParams::default(),
            tag: super::super::plan::SCALE_TAG.into(),
        };
        // Each field of a section at another value, or a panic naming it.
        fn each<T: Serialize + serde::de::DeserializeOwned + PartialEq>(
            name: &str,
            x: &T,
            skip: &[&str],
            mut make: impl FnMut(T) -> StageRecord,
        ) -> Vec<(String, StageRecord)> {
            fields(x)
                .into_iter()
                .filter(|(k, _)| !skip.contains(&k.as_str()))
                .map(|(k, _)| {
                    let y = moved(x, &k).unwrap_or_else(|| panic!("no other value for {name}.{k}"));
                    (format!("{name}.{k}"), make(y))
                })
                .collect()
        }
        let mut out = Vec::new();
        let i = init.clone();
        // The fields serde skips (the seed, the core distance, the melt's
        // bound, the blow-up bound) are kept: a section's fields rebuild the
        // rest.
        let mut v = each("init", &i.init, &[], |x| {
            StageRecord::Init(InitRecord {
                init: InitParams {
                    seed: i.init.seed,
                    min_distance: i.init.min_distance,
                    melt_bragg: i.init.melt_bragg,
                    ..x
                },
                ..i.clone()
            })
        });
        v.extend(each("model", &i.model, &[], |x| {
            StageRecord::Init(InitRecord {
                model: x,
                ..i.clone()
            })
        }));
        let with_init = |f: fn(&mut InitRecord)| {
            let mut r = i.clone();
            f(&mut r);
            StageRecord::Init(r)
        };
        v.push(("ensemble.seeds".into(), with_init(|r| r.init.seed = 4)));
        v.push(("protocol.dt".into(), with_init(|r| r.dt = 0.00025)));
        v.push((
            "const.init.min_distance".into(),
            with_init(|r| r.init.min_distance = 1.2),
        ));
        v.push((
            "const.init.melt_bragg".into(),
            with_init(|r| r.init.melt_bragg = 2.0),
        ));
        out.push((StageRecord::Init(init), v));
        let m = md.clone();
        let mut v = each("protocol", &m.protocol, &["checkpoint_secs"], |x| {
            StageRecord::Md(MdRecord {
                protocol: Protocol {
                    blowup: m.protocol.blowup,
                    ..x
                },
                ..m.clone()
            })
        });
        v.push((
            "ensemble.mu".into(),
            StageRecord::Md(MdRecord {
                mu: 0.15,
                ..m.clone()
            }),
        ));
        let mut b = m.clone();
        b.protocol.blowup = 0.1;
        v.push(("const.md.blowup".into(), StageRecord::Md(b)));
        out.push((StageRecord::Md(md), v));
        let c = coarse.clone();
        let mut v = each("grid", &c.grid, &[], |x| {
            StageRecord::Coarse(CoarseRecord {
                grid: x,
                ..c.clone()
            })
        });
        v.push((
            "const.coarse.void_policy".into(),
            StageRecord::Coarse(CoarseRecord {
                void_policy: "another".into(),
                ..c.clone()
            }),
        ));
        out.push((StageRecord::Coarse(coarse), v));
        let v = vec![(
            "const.correlate.schema".into(),
            StageRecord::Correlate(CorrelateRecord {
                schema: "lengths/0".into(),
            }),
        )];
        out.push((StageRecord::Correlate(correlate), v));
        let s = scale.clone();
        let mut v = each("analysis", &s.analysis, &[], |x| {
            StageRecord::Scale(ScaleRecord {
                analysis: x,
                ..s.clone()
            })
        });
        v.push((
            "const.scale.tag".into(),
            StageRecord::Scale(ScaleRecord {
                tag: "scaling/0".into(),
                ..s.clone()
            }),
        ));
        out.push((StageRecord::Scale(scale), v));
        out
    }

    /// A record's lines as its entry's manifest holds them: its own, and
    /// for md the step `dt`, which the init key holds.
    fn manifest_lines(r: &StageRecord) -> Params {
        let mut v = r.key_lines();
        if let StageRecord::Md(m) = r {
            v.push(kv("protocol.dt", m.protocol.dt));
        }
        v
    }

    #[test]
    fn every_field_of_every_stage_record_changes_the_key_and_reads_back_from_a_manifest() {
        let mut count = 0;
        for (base, variants) in records() {
            let stage = base.stage();
            let read_back = |r: &StageRecord| {
                let lines = manifest_lines(r);
                let text: String = lines
                    .iter()
                    .map(|(k, v)| format!("param {k}={v}\n"))
                    .collect();
                let pairs: Vec<(&str, &str)> = super::super::plan::manifest_params(&text)
                    .into_iter()
                    .collect();
                StageRecord::from_lines(stage, &pairs).unwrap_or_else(|e| panic!("{stage}: {e}"))
            };
            assert_eq!(read_back(&base), base);
            let key_of = |r: &StageRecord| super::super::plan::key(stage, &manifest_lines(r), &[]);
            for (field, r) in &variants {
                assert_eq!(&read_back(r), r, "{field} read back");
                assert_ne!(
                    key_of(r),
                    key_of(&base),
                    "{field} leaves the key as it was: {:?}",
                    manifest_lines(r)
                );
                let c = r.changes(&base);
                assert_eq!(c.len(), 1, "{field}: {c:?}");
                assert_eq!(&c[0].field, field);
                count += 1;
            }
        }
        // Every section field above is found through its struct's serde
        // fields: a new field is tried by itself.
        assert!(count >= 40, "{count} fields tried");
    }

    #[test]
    fn a_manifest_line_that_is_not_its_type_is_refused_with_its_field() {
        let lines = [
            ("ensemble.mu", "0.1"),
            ("protocol.t_end", "soon"),
            ("const.md.blowup", "0.05"),
        ];
        let e = StageRecord::from_lines(Stage::Md, &lines).unwrap_err();
        assert!(e.to_string().starts_with("protocol.`t_end`"), "{e}");
        let e =
            StageRecord::from_lines(Stage::Md, &[("protocol.t_end", "300"), lines[2]]).unwrap_err();
        assert!(matches!(e, RecordError::Missing("ensemble.mu")), "{e}");
    }
}

#[cfg(test)]
mod written_before {
    use super::*;

    /// The manifests committed with the study (docs/study/*/members/*),
    /// written by the key code before the records: each stage's lines,
    /// read back as its record and written again, must be the manifest's
    /// own lines, in order, text for text, so every key is as it was.
    #[test]
    fn the_records_give_the_lines_of_every_committed_manifest() {
        fn manifests(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
            for e in std::fs::read_dir(dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    manifests(&p, out);
                } else if p.to_string_lossy().ends_with("manifest.txt") {
                    out.push(p);
                }
            }
        }
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/study");
        let mut files = Vec::new();
        manifests(&root, &mut files);
        assert!(
            files.len() >= 20,
            "{} manifests under {}",
            files.len(),
            root.display()
        );
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            let stage = text
                .lines()
                .find_map(|l| l.strip_prefix("stage "))
                .map(|s| Stage::parse(s).unwrap())
                .unwrap();
            let lines: Vec<(&str, &str)> = text
                .lines()
                .filter_map(|l| l.strip_prefix("param "))
                .filter_map(|l| l.split_once('='))
                .collect();
            let mut again = Vec::new();
            for s in Stage::MEMBER.into_iter().filter(|s| *s <= stage) {
                let r = StageRecord::from_lines(s, &lines)
                    .unwrap_or_else(|e| panic!("{}: {s}: {e}", f.display()));
                again.extend(r.key_lines());
            }
            let want: Params = lines
                .iter()
                .map(|(k, v)| ((*k).to_string(), (*v).to_string()))
                .collect();
            assert_eq!(again, want, "{}", f.display());
        }
    }
}
