use std::path::{Path, PathBuf};

use thiserror::Error;

/// A file that could not be written or read, and why.
#[derive(Debug, Error)]
#[error("{}{}: {problem}", path.display(), field.as_ref().map(|f| format!(": `{f}`")).unwrap_or_default())]
pub struct FileError {
    pub path: PathBuf,
    /// The column or metadata key at fault, where there is one.
    pub field: Option<String>,
    pub problem: String,
}

impl FileError {
    pub fn new(path: &Path, problem: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            field: None,
            problem: problem.into(),
        }
    }

    pub fn field(path: &Path, field: &str, problem: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            field: Some(field.to_string()),
            problem: problem.into(),
        }
    }
}
