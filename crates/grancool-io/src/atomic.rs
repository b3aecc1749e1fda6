use std::fs::{self, File};
use std::io::BufWriter;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::FileError;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes a file through `write` under a temporary name beside `path`, syncs
/// it and renames it into place. On any error the temporary file is removed
/// and `path` is untouched.
pub fn atomic_write<F>(path: &Path, write: F) -> Result<(), FileError>
where
    F: FnOnce(BufWriter<File>) -> Result<(), String>,
{
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    fs::create_dir_all(dir)
        .map_err(|e| FileError::new(path, format!("cannot create folder: {e}")))?;
    let name = path
        .file_name()
        .ok_or_else(|| FileError::new(path, "not a file name"))?
        .to_string_lossy();
    let tmp = dir.join(format!(
        ".{name}.tmp-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| format!("cannot create: {e}"))?;
        write(BufWriter::new(file))?;
        File::open(&tmp)
            .and_then(|f| f.sync_all())
            .map_err(|e| format!("cannot sync: {e}"))?;
        fs::rename(&tmp, path).map_err(|e| format!("cannot rename into place: {e}"))
    })();
    if let Err(problem) = result {
        let _ = fs::remove_file(&tmp);
        return Err(FileError::new(path, problem));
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
            Err("boom".into())
        })
        .unwrap_err();
        assert!(err.to_string().contains("boom"));
        assert_eq!(fs::read(&p).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
        atomic_write(&p, |mut w| w.write_all(b"new").map_err(|e| e.to_string())).unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"new");
    }
}
