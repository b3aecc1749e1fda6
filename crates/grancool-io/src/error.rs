use std::path::{Path, PathBuf};

use thiserror::Error;

/// What went wrong underneath a [`FileError`]: an I/O, Parquet or Arrow
/// error, kept as the error's source.
pub type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A file that could not be written or read, and why. `problem` says what
/// was being done; `source`, where there is one, is the error underneath
/// (shown by `{:#}` and by anyhow's chain, not repeated in `problem`).
#[derive(Debug, Error)]
#[error("{}{}: {problem}", path.display(), field.as_ref().map(|f| format!(": `{f}`")).unwrap_or_default())]
pub struct FileError {
    pub path: PathBuf,
    /// The column or metadata key at fault, where there is one.
    pub field: Option<String>,
    pub problem: String,
    #[source]
    pub source: Option<Cause>,
}

impl FileError {
    pub fn new(path: &Path, problem: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            field: None,
            problem: problem.into(),
            source: None,
        }
    }

    pub fn field(path: &Path, field: &str, problem: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            field: Some(field.to_string()),
            problem: problem.into(),
            source: None,
        }
    }

    /// What was being done (`"cannot write"`) and the error underneath.
    pub fn caused(path: &Path, problem: impl Into<String>, source: impl Into<Cause>) -> Self {
        Self {
            path: path.to_path_buf(),
            field: None,
            problem: problem.into(),
            source: Some(source.into()),
        }
    }
}
