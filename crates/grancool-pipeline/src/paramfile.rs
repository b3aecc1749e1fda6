//! YAML parameter files for single stages (`--params FILE`).

use std::path::Path;

use anyhow::{Context, Result};
use serde::de::DeserializeOwned;

/// Reads a YAML file into `T`; unknown keys and wrong types are errors that
/// name the file, the line and the key.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    parse(path, &text)
}

/// Parses `text` (read from `path`, perhaps changed by `--set`) into `T`.
pub fn parse<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    serde_saphyr::from_str(text).map_err(|e| {
        // The parser's message says "error:" itself and calls the file
        // "<input>"; name the file once.
        let msg = e.to_string();
        let msg = msg.strip_prefix("error: ").unwrap_or(&msg);
        anyhow::anyhow!(
            "{}: {}",
            path.display(),
            msg.replace("<input>", &path.display().to_string())
        )
    })
}
