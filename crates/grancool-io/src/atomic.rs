use std::fs::{self, File};
use std::io::BufWriter;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::FileError;
use crate::error::Cause;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes a file through `write` under a temporary name beside `path`, syncs
/// it and renames it into place. On any error the temporary file is removed
/// and `path` is untouched; the error names `path` and keeps what went
/// wrong (the writer's own error included) as its source.
pub fn atomic_write<F, E>(path: &Path, write: F) -> Result<(), FileError>
where
    F: FnOnce(BufWriter<File>) -> Result<(), E>,
    E: Into<Cause>,
{
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    fs::create_dir_all(dir).map_err(|e| FileError::caused(path, "cannot create folder", e))?;
    let name = path
        .file_name()
        .ok_or_else(|| FileError::new(path, "not a file name"))?
        .to_string_lossy();
    let tmp = dir.join(format!(
        ".{name}.tmp-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| -> Result<(), (&str, Cause)> {
        let file = File::create(&tmp).map_err(|e| ("cannot create", e.into()))?;
        write(BufWriter::new(file)).map_err(|e| ("cannot write", e.into()))?;
        File::open(&tmp)
            .and_then(|f| f.sync_all())
            .map_err(|e| ("cannot sync", e.into()))?;
        fs::rename(&tmp, path).map_err(|e| ("cannot rename into place", e.into()))
    })();
    if let Err((problem, cause)) = result {
        let _ = fs::remove_file(&tmp);
        return Err(FileError::caused(path, problem, cause));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        fs::write(&p, b"old").unwrap();
        let err = atomic_write(&p, |mut w| {
            w.write_all(b"half").unwrap();
            Err(std::io::Error::other("boom"))
        })
        .unwrap_err();
        // What was being done, and the writer's error as its source.
        assert!(err.to_string().ends_with("a.bin: cannot write"), "{err}");
        let cause = std::error::Error::source(&err).expect("a source");
        assert_eq!(cause.to_string(), "boom");
        assert_eq!(fs::read(&p).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
        atomic_write(&p, |mut w| w.write_all(b"new")).unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"new");
    }
}
