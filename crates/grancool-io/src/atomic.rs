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
    refuse_special(path)?;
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

/// An existing device, FIFO or socket at `path` is refused: a rename would
/// replace the node itself (as root, `--out /dev/null` would replace
/// /dev/null). A link is judged by what it points to.
pub fn refuse_special(path: &Path) -> Result<(), FileError> {
    if let Ok(m) = fs::metadata(path) {
        let t = m.file_type();
        if !t.is_file() && !t.is_dir() {
            return Err(FileError::new(
                path,
                "is a device, FIFO or socket, not a regular file: refusing to replace it",
            ));
        }
    }
    Ok(())
}

/// The whole of a text input that must be a regular file of at most
/// `max_bytes` (a pipeline file, a `--params` file, a manifest): a FIFO or
/// device would block or never end, so it is refused before it is opened.
pub fn read_regular(path: &Path, max_bytes: u64) -> Result<String, FileError> {
    use std::io::Read;
    let m = fs::metadata(path).map_err(|e| FileError::caused(path, "cannot read", e))?;
    if !m.is_file() {
        return Err(FileError::new(
            path,
            if m.is_dir() {
                "is a folder, not a file"
            } else {
                "is a device, FIFO or socket, not a regular file"
            },
        ));
    }
    if m.len() > max_bytes {
        return Err(FileError::new(
            path,
            format!("has {} bytes, more than the {max_bytes} allowed", m.len()),
        ));
    }
    let mut text = String::new();
    File::open(path)
        .map_err(|e| FileError::caused(path, "cannot read", e))?
        .take(max_bytes + 1)
        .read_to_string(&mut text)
        .map_err(|e| FileError::caused(path, "cannot read", e))?;
    if text.len() as u64 > max_bytes {
        return Err(FileError::new(
            path,
            format!("grew past the {max_bytes} bytes allowed while being read"),
        ));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::os::unix::fs::FileTypeExt;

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

    #[test]
    fn special_files_are_neither_replaced_nor_read() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let ok = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success();
        assert!(ok, "mkfifo");
        let e = atomic_write(&fifo, |mut w| w.write_all(b"x")).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        assert!(fs::metadata(&fifo).unwrap().file_type().is_fifo());
        let e = read_regular(&fifo, 100).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        // /dev/null: a character device (not replaced: refused before).
        let e = atomic_write(Path::new("/dev/null"), |mut w| w.write_all(b"x")).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let e = read_regular(Path::new("/dev/zero"), 100).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let big = dir.path().join("big");
        fs::write(&big, vec![b'a'; 101]).unwrap();
        let e = read_regular(&big, 100).unwrap_err();
        assert!(e.to_string().contains("more than the 100"), "{e}");
        assert_eq!(read_regular(&big, 101).unwrap().len(), 101);
    }
}
