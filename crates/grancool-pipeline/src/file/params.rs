//! The stages' parameter structs as data: their fields in order, as the
//! cache key, the manifests and `--set` see them, and a struct with some of
//! its fields replaced, through its own types.
//!
//! Each stage crate defines its parameters once (`Model`, `InitParams`,
//! `Protocol`, `GridParams`, `AnalysisParams`: serde for the files, clap for
//! the flags). This module reads them through serde only, so it never lists
//! a field: a new field is in the key, the manifest and `--set` by itself.

use std::fmt;

use serde::de::{self, DeserializeOwned, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};

/// Fields added after cache entries were made with them at this value: in
/// the cache key (and the md files' keys) only when they differ from it, so
/// those entries keep their keys (the value is what every such entry
/// computed).
pub(crate) const IN_KEY_UNLESS: [(&str, &str, &str); 2] = [
    (
        "protocol.collisions",
        "stepped",
        "md 0.5's only way (an exact contact is new in md 0.5.1's event engine)",
    ),
    (
        "protocol.dt_relax",
        "none",
        "the relaxation at the cooling's step, the only way before dt_relax",
    ),
];

/// One field's value, as a flat parameter struct serialises it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Leaf {
    Null,
    Bool(bool),
    Int(i128),
    Float(f64),
    Str(String),
    Seq(Vec<Leaf>),
}

impl Leaf {
    /// The value in a cache key's `name=value` line: numbers as Rust
    /// prints them, strings bare, an absent option `none`.
    pub(crate) fn key_text(&self) -> String {
        match self {
            Leaf::Null => "none".into(),
            Leaf::Bool(b) => b.to_string(),
            Leaf::Int(i) => i.to_string(),
            Leaf::Float(x) => x.to_string(),
            Leaf::Str(s) => s.clone(),
            Leaf::Seq(v) => format!(
                "[{}]",
                v.iter().map(Leaf::key_text).collect::<Vec<_>>().join(", ")
            ),
        }
    }

    /// The value as YAML that reads back to the same value.
    pub(crate) fn yaml(&self) -> String {
        match self {
            Leaf::Null => "null".into(),
            Leaf::Bool(b) => b.to_string(),
            Leaf::Int(i) => i.to_string(),
            Leaf::Float(x) if x.is_nan() => ".nan".into(),
            Leaf::Float(x) if x.is_infinite() => if *x > 0.0 { ".inf" } else { "-.inf" }.into(),
            // Debug keeps a decimal point or an exponent: read back as a float.
            Leaf::Float(x) => format!("{x:?}"),
            Leaf::Str(s) => format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\"")),
            Leaf::Seq(v) => format!(
                "[{}]",
                v.iter().map(Leaf::yaml).collect::<Vec<_>>().join(", ")
            ),
        }
    }
}

impl<'de> Deserialize<'de> for Leaf {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Leaf;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number, a string, a boolean, null or a list of them")
            }
            fn visit_bool<E>(self, b: bool) -> Result<Leaf, E> {
                Ok(Leaf::Bool(b))
            }
            fn visit_i64<E>(self, i: i64) -> Result<Leaf, E> {
                Ok(Leaf::Int(i.into()))
            }
            fn visit_u64<E>(self, i: u64) -> Result<Leaf, E> {
                Ok(Leaf::Int(i.into()))
            }
            fn visit_f64<E>(self, x: f64) -> Result<Leaf, E> {
                Ok(Leaf::Float(x))
            }
            fn visit_str<E>(self, s: &str) -> Result<Leaf, E> {
                Ok(Leaf::Str(s.to_string()))
            }
            fn visit_unit<E>(self) -> Result<Leaf, E> {
                Ok(Leaf::Null)
            }
            fn visit_none<E>(self) -> Result<Leaf, E> {
                Ok(Leaf::Null)
            }
            fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Leaf, D::Error> {
                Leaf::deserialize(d)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Leaf, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = a.next_element()? {
                    v.push(x);
                }
                Ok(Leaf::Seq(v))
            }
        }
        d.deserialize_any(V)
    }
}

/// A flat struct's fields, in their order.
pub(crate) struct Fields(pub(crate) Vec<(String, Leaf)>);

impl<'de> Deserialize<'de> for Fields {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Fields;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a map of parameter names to values")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Fields, A::Error> {
                let mut v = Vec::new();
                while let Some((k, x)) = a.next_entry::<String, Leaf>()? {
                    v.push((k, x));
                }
                Ok(Fields(v))
            }
            fn visit_unit<E: de::Error>(self) -> Result<Fields, E> {
                Ok(Fields(Vec::new()))
            }
        }
        d.deserialize_map(V)
    }
}

/// A field that could not be set: the field and the parser's complaint.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}`: {problem}")]
pub(crate) struct SetError {
    pub field: String,
    pub problem: String,
}

/// YAML into `T`, with NaN and infinities passed on where a value's type is
/// inferred (a [`Leaf`]) as where it is declared: validation, not the
/// parser, says what is out of range.
pub(crate) fn from_yaml<T: DeserializeOwned>(text: &str) -> Result<T, serde_saphyr::Error> {
    let mut o = serde_saphyr::Options::default();
    o.non_finite_float_policy = serde_saphyr::NonFiniteFloatPolicy::PassThrough;
    serde_saphyr::from_str_with_options(text, o)
}

/// The fields of a flat parameter struct (scalars, options, unit enums,
/// lists), in declaration order, without the ones it does not serialise:
/// from its `Serialize` directly, no text in between (every section of the
/// pipeline file is flat: a test says so).
pub(crate) fn fields<T: Serialize>(x: &T) -> Vec<(String, Leaf)> {
    super::fields::struct_fields(x).unwrap_or_default()
}

/// `x` with the fields in `set` (field, YAML value) replaced, read back
/// through `T`'s own types and defaults: an unknown field, a wrong type or
/// an unknown variant is an error that names the field.
pub(crate) fn with_fields<T: Serialize + DeserializeOwned>(
    x: &T,
    set: &[(String, String)],
) -> Result<T, SetError> {
    let mut text: Vec<(String, String)> =
        fields(x).into_iter().map(|(k, v)| (k, v.yaml())).collect();
    // One set at a time: the first that the types refuse is the one named.
    let mut out = None;
    for (k, v) in set {
        match text.iter_mut().find(|(n, _)| n == k) {
            Some(e) => e.1.clone_from(v),
            None => text.push((k.clone(), v.clone())),
        }
        let all: String = text.iter().map(|(k, v)| format!("{k}: {v}\n")).collect();
        out = Some(from_yaml::<T>(&all).map_err(|e| SetError {
            field: k.clone(),
            problem: problem(&e.to_string()),
        })?);
    }
    if let Some(x) = out {
        return Ok(x);
    }
    let all: String = text.iter().map(|(k, v)| format!("{k}: {v}\n")).collect();
    from_yaml::<T>(&all).map_err(|e| SetError {
        field: String::new(),
        problem: problem(&e.to_string()),
    })
}

/// `x` with fields replaced from their key texts (the `name=value` lines
/// of a cache key or a manifest, [`Leaf::key_text`]), read back through
/// `T`'s own types: the inverse of [`fields`] and `key_text` for every
/// value a key holds (a float's shortest text, `none`, `inf`, a variant's
/// name), so a manifest gives back the struct it was written from.
pub(crate) fn with_key_texts<T: Serialize + DeserializeOwned>(
    x: &T,
    texts: &[(String, String)],
) -> Result<T, SetError> {
    let kinds = fields(x);
    let sets: Vec<(String, String)> = texts
        .iter()
        .map(|(k, t)| {
            let kind = kinds.iter().find(|(n, _)| n == k).map(|(_, l)| l);
            (k.clone(), yaml_of_key_text(kind, t))
        })
        .collect();
    with_fields(x, &sets)
}

/// A key text as YAML of the kind the field's current value has (an
/// option at `None` may hold an integer or a float: an integer's text
/// stays one, which a float field reads too).
fn yaml_of_key_text(kind: Option<&Leaf>, text: &str) -> String {
    let float = || {
        text.parse::<f64>()
            .map_or_else(|_| Leaf::Str(text.into()).yaml(), |x| Leaf::Float(x).yaml())
    };
    match kind {
        _ if text == "none" => Leaf::Null.yaml(),
        Some(Leaf::Str(_)) => Leaf::Str(text.into()).yaml(),
        Some(Leaf::Null) if text.parse::<i128>().is_ok() => text.to_string(),
        Some(Leaf::Float(_) | Leaf::Null) => float(),
        _ => text.to_string(),
    }
}

/// The parser's message without its position in the text it was given
/// (which is not the user's).
fn problem(msg: &str) -> String {
    let first = msg.lines().next().unwrap_or_default();
    let first = first.strip_prefix("error: ").unwrap_or(first);
    let first = match first.split_once(": ") {
        Some((at, rest)) if at.contains("line ") || at.contains("<input>") => rest,
        _ => first,
    };
    first
        .split(" at line ")
        .next()
        .unwrap_or(first)
        .trim()
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use grancool_md::{EngineMode, Protocol};

    #[test]
    fn fields_follow_the_struct_and_read_back_unchanged() {
        let p = Protocol {
            dt_max: Some(0.002),
            t_end: 3000.0,
            snapshot_t_min: 1e-5,
            checkpoint_secs: f64::INFINITY,
            ..Protocol::default()
        };
        let f = fields(&p);
        let names: Vec<&str> = f.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(names[..4], ["t_relax", "t_end", "dt", "dt_max"]);
        assert!(!names.contains(&"blowup"), "a skipped field: {names:?}");
        let text = |k: &str| f.iter().find(|(n, _)| n == k).unwrap().1.key_text();
        assert_eq!(text("t_end"), "3000");
        assert_eq!(text("dt_max"), "0.002");
        assert_eq!(text("snapshot_t_min"), 1e-5f64.to_string());
        assert_eq!(text("engine"), "auto");
        assert_eq!(with_fields(&p, &[]).unwrap(), p);
        assert_eq!(
            fields(&Protocol::default())
                .iter()
                .find(|(k, _)| k == "dt_max")
                .unwrap()
                .1,
            Leaf::Null
        );
    }

    /// The route the keys took before the direct one: the struct printed
    /// as YAML and read back.
    fn fields_through_yaml<T: Serialize>(x: &T) -> Vec<(String, Leaf)> {
        let text = serde_saphyr::to_string(x).unwrap();
        from_yaml::<Fields>(&text).unwrap().0
    }

    type Named = Vec<(String, Leaf)>;

    /// A struct's fields by both routes: direct, then through YAML.
    fn both<T: Serialize>(x: &T) -> (Named, Named) {
        (fields(x), fields_through_yaml(x))
    }

    /// Each field as the key spells it, with its kind: the keys' lines.
    fn spelled(f: &[(String, Leaf)]) -> Vec<(String, String, String)> {
        f.iter()
            .map(|(k, v)| {
                let kind = format!("{v:?}").split('(').next().unwrap().to_string();
                (k.clone(), kind, v.key_text())
            })
            .collect()
    }

    #[test]
    fn every_pipeline_file_gives_the_keys_it_gave_through_yaml() {
        // Every section of every committed pipeline file, through the direct
        // route and the YAML one: the same fields, kinds and key texts, so
        // every cache entry keeps its key.
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines");
        let mut files = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let path = e.unwrap().path();
            if path.extension().is_none_or(|x| x != "yaml") {
                continue;
            }
            let Ok(p) = crate::file::config::load(&path) else {
                continue;
            };
            files += 1;
            let check = |name: &str, (direct, yaml): (Named, Named)| {
                assert!(
                    !direct.is_empty(),
                    "{}: {name} gave no fields",
                    path.display()
                );
                assert_eq!(
                    spelled(&direct),
                    spelled(&yaml),
                    "{}: {name}",
                    path.display()
                );
            };
            check("model", both(&p.model));
            check("init", both(&p.init));
            check("ensemble", both(&p.ensemble));
            check("protocol", both(&p.protocol));
            check("grid", both(&p.grid));
            check("analysis", both(&p.analysis));
            check("executor", both(&p.executor));
        }
        assert!(
            files >= 10,
            "{files} pipeline files read from {}",
            dir.display()
        );
    }

    #[test]
    fn a_nested_value_is_not_a_flat_field() {
        #[derive(Serialize)]
        struct Inner {
            a: f64,
        }
        #[derive(Serialize)]
        struct Outer {
            x: f64,
            inner: Inner,
        }
        let e = super::super::fields::struct_fields(&Outer {
            x: 1.0,
            inner: Inner { a: 2.0 },
        })
        .unwrap_err();
        assert!(e.to_string().contains("Inner"), "{e}");
        assert_eq!(
            super::super::fields::struct_fields(&Inner { a: 0.1 }).unwrap(),
            vec![("a".to_string(), Leaf::Float(0.1))]
        );
    }

    #[test]
    fn with_fields_sets_through_the_types_and_names_the_field() {
        let p = Protocol::default();
        let set = |k: &str, v: &str| with_fields(&p, &[(k.to_string(), v.to_string())]);
        let q = set("t_end", "400").unwrap();
        assert_eq!((q.t_end, q.t_relax), (400.0, p.t_relax));
        assert_eq!(set("engine", "event").unwrap().engine, EngineMode::Event);
        assert_eq!(set("dt_max", "0.001").unwrap().dt_max, Some(0.001));
        assert_eq!(set("dt_max", "null").unwrap().dt_max, None);
        // A field left out of the key at its default is still set.
        let q = set("collisions", "exact").unwrap();
        assert_eq!(q.collisions, grancool_md::Collisions::Exact);
        for (k, v, says) in [
            ("engine", "rk4", "rk4"),
            ("t_end", "long", "float"),
            ("thermo_every", "-3", ""),
            ("t_nd", "3", "t_nd"),
        ] {
            let e = set(k, v).unwrap_err();
            assert_eq!(e.field, k);
            assert!(e.problem.contains(says), "{k}={v}: {e}");
            assert!(!e.problem.contains("line "), "{k}={v}: {e}");
        }
    }
}
