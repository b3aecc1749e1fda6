//! YAML parameter files for single stages (`--params FILE`), and the three
//! layers of a single stage's parameters: the struct's defaults, the file,
//! the flags given on the command line (flags win).

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::file::params::{Fields, Leaf, fields, with_fields};

/// Parses `text` (read from `path`) into `T`.
pub(crate) fn parse<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    crate::file::params::from_yaml(text).map_err(|e| {
        // The parser's message says "error:" itself and calls the file
        // "<input>"; name the file once, and the key of the line it names.
        let msg = e.to_string();
        let msg = msg.strip_prefix("error: ").unwrap_or(&msg);
        let msg = msg.replace("<input>", &path.display().to_string());
        // The parser's advice names its own option, not anything of ours.
        let msg = msg.replace(
            ", set DuplicateKeyPolicy in Options if acceptable",
            " (each key once)",
        );
        // The line from the parser's own location (its message's text as
        // the fallback, for errors that carry none).
        let line = e
            .location()
            .and_then(|l| usize::try_from(l.line()).ok())
            .filter(|&l| l > 0)
            .or_else(|| line_number(&msg));
        match line.and_then(|l| key_at(text, l)) {
            Some(key) if !msg.contains(&format!("`{key}`")) => {
                anyhow!("{}: `{key}`: {msg}", path.display())
            }
            _ => anyhow!("{}: {msg}", path.display()),
        }
    })
}

/// The first "line N" of a parser message.
fn line_number(msg: &str) -> Option<usize> {
    let k = msg.find("line ")?;
    msg[k + 5..]
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

/// `section.key` (or `key` at the top) written at line `line` (from 1) of
/// a block-style YAML file.
fn key_at(text: &str, line: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let here = lines.get(line.checked_sub(1)?)?;
    let name = here
        .trim_start()
        .split(':')
        .next()?
        .trim()
        .trim_start_matches("- ");
    if name.is_empty() || !here.contains(':') {
        return None;
    }
    if !here.starts_with([' ', '\t']) {
        return Some(name.to_string());
    }
    let section = lines[..line - 1]
        .iter()
        .rev()
        .find(|l| !l.starts_with([' ', '\t']) && !l.trim().is_empty() && !l.starts_with('#'))?
        .split(':')
        .next()?
        .trim();
    Some(format!("{section}.{name}"))
}

/// A `--params` file: its path, its text and its keys with their values.
type ParamsFile = (PathBuf, String, Vec<(String, Leaf)>);

/// A single stage's parameters in three layers: each struct's defaults,
/// then the keys of a `--params` file, then the flags given on the command
/// line. Each struct takes the keys that are its own fields; a key of the
/// file that none takes is an error naming the file and the key.
pub struct Layers {
    file: Option<ParamsFile>,
    given: Vec<String>,
    taken: Vec<String>,
}

impl Layers {
    /// `given`: the arguments (clap ids: the field names) given on the
    /// command line.
    pub fn new(file: Option<&Path>, given: Vec<String>) -> Result<Self> {
        let file = match file {
            None => None,
            Some(path) => {
                let text = grancool_io::read_regular(path, crate::file::config::MAX_YAML_BYTES)?;
                let f: Fields = parse(path, &text)?;
                Some((path.to_path_buf(), text, f.0))
            }
        };
        Ok(Self {
            file,
            given,
            taken: Vec::new(),
        })
    }

    /// Whether `key` is set by the file or a flag.
    pub fn has(&self, key: &str) -> bool {
        self.given.iter().any(|g| g == key)
            || self
                .file
                .as_ref()
                .is_some_and(|f| f.2.iter().any(|(k, _)| k == key))
    }

    /// `T`'s defaults, with the file's keys that are its fields, then the
    /// flags given (their values from `flags`, the struct clap parsed).
    pub fn apply<T: Serialize + DeserializeOwned + Default>(&mut self, flags: &T) -> Result<T> {
        let own: Vec<String> = fields(&T::default()).into_iter().map(|(k, _)| k).collect();
        let mut out = T::default();
        if let Some((path, text, keys)) = &self.file {
            let set: Vec<(String, String)> = keys
                .iter()
                .filter(|(k, _)| own.contains(k))
                .map(|(k, v)| (k.clone(), v.yaml()))
                .collect();
            out = with_fields(&out, &set).map_err(|e| {
                let at =
                    line_of_key(text, &e.field).map_or(String::new(), |l| format!("line {l}: "));
                anyhow!("{}: {at}{e}", path.display())
            })?;
            self.taken.extend(set.into_iter().map(|s| s.0));
        }
        let from_flags: Vec<(String, String)> = fields(flags)
            .into_iter()
            .filter(|(k, _)| self.given.contains(k))
            .map(|(k, v)| (k, v.yaml()))
            .collect();
        with_fields(&out, &from_flags)
            .map_err(|e| anyhow!("--{}: {}", e.field.replace('_', "-"), e.problem))
    }

    /// Every key of the file was taken by some struct.
    pub fn finish(self) -> Result<()> {
        let Some((path, text, keys)) = self.file else {
            return Ok(());
        };
        if let Some((k, _)) = keys.iter().find(|(k, _)| !self.taken.contains(k)) {
            let at = line_of_key(&text, k).map_or(String::new(), |l| format!("line {l}: "));
            return Err(anyhow!(
                "{}: {at}`{k}` is not a parameter of this command (see --help for the keys)",
                path.display()
            ));
        }
        Ok(())
    }
}

/// The line (from 1) where the top-level `key:` is written.
fn line_of_key(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|l| l.starts_with(&format!("{key}:")))
        .map(|k| k + 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use grancool_md::{EngineMode, Protocol};

    #[test]
    fn defaults_then_the_file_then_the_flags_given_and_no_stray_key() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("p.yaml");
        std::fs::write(&file, "t_end: 40\nengine: event\nskin: 0.3\n").unwrap();
        // The flags as clap parsed them: every field has a value, only
        // the given ones count.
        let flags = Protocol {
            t_end: 50.0,
            skin: 0.25,
            ..Protocol::default()
        };
        let mut l = Layers::new(Some(&file), vec!["skin".into()]).unwrap();
        assert!(l.has("t_end") && l.has("skin") && !l.has("dt"));
        let p: Protocol = l.apply(&flags).unwrap();
        assert_eq!(
            p.t_end, 40.0,
            "the file's, not the flags' default-filled value"
        );
        assert_eq!(p.engine, EngineMode::Event);
        assert_eq!(p.skin, 0.25, "a flag given wins over the file");
        assert_eq!(p.t_relax, Protocol::default().t_relax);
        l.finish().unwrap();

        std::fs::write(&file, "t_end: 40\nt_nd: 3\n").unwrap();
        let mut l = Layers::new(Some(&file), Vec::new()).unwrap();
        let _: Protocol = l.apply(&flags).unwrap();
        let e = l.finish().unwrap_err().to_string();
        assert!(
            e.contains("p.yaml") && e.contains("line 2") && e.contains("`t_nd`"),
            "{e}"
        );

        std::fs::write(&file, "engine: rk4\n").unwrap();
        let mut l = Layers::new(Some(&file), Vec::new()).unwrap();
        let e = l.apply::<Protocol>(&flags).unwrap_err().to_string();
        assert!(
            e.contains("p.yaml") && e.contains("line 1") && e.contains("`engine`"),
            "{e}"
        );
    }
}
