//! The cache under `data/cache/`: one folder per entry, committed by
//! rename after its manifest is written, and the flock [`Lock`]s that make
//! it safe for concurrent writers (local jobs, Slurm tasks on a shared file
//! system).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

pub(crate) use crate::cache::plan::sha_hex;
use crate::cache::plan::{Params, Stage};

/// The cache under `data/cache/`.
pub struct Cache {
    root: PathBuf,
    /// The pipeline whose run computes entries here (`made_by` in their
    /// manifests, which `gc` reads).
    maker: Option<String>,
}

#[derive(Debug, PartialEq)]
pub enum Entry {
    Fresh,
    Missing,
    /// Present but its files do not match the manifest.
    Corrupt(Corruption),
}

/// Why an entry's folder is not what its manifest says (the one place
/// that words it is its `Display`).
#[derive(Debug, PartialEq)]
pub enum Corruption {
    /// The manifest is another key's.
    KeyDiffers,
    /// No valid end line: a manifest cut or edited.
    Incomplete,
    /// A manifest line that cannot be read.
    BadLine(String),
    /// A file in the folder that the manifest does not list.
    Unlisted(String),
    /// A listed file that is not there.
    FileMissing(String),
    /// A listed file of another size than recorded.
    Size {
        name: String,
        bytes: u64,
        recorded: u64,
    },
    /// A listed file whose SHA-256 is not the recorded one.
    Hash(String),
    /// A symbolic link, or no regular file or folder, where the entry or one
    /// of its files belongs: never followed.
    NotPlain(String),
    /// A manifest line naming a file outside its entry (a path, not a name).
    Outside(String),
}

impl std::fmt::Display for Corruption {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Corruption::KeyDiffers => f.write_str("manifest key differs"),
            Corruption::Incomplete => f.write_str("manifest incomplete (no valid end marker)"),
            Corruption::BadLine(l) => write!(f, "bad manifest line {l:?}"),
            Corruption::Unlisted(n) => write!(f, "{n} is not in the manifest"),
            Corruption::FileMissing(n) => write!(f, "{n} is missing"),
            Corruption::Size {
                name,
                bytes,
                recorded,
            } => write!(f, "{name} has {bytes} bytes, its manifest {recorded}"),
            Corruption::Hash(n) => write!(f, "{n} does not match its hash"),
            Corruption::NotPlain(n) => write!(
                f,
                "{n} is a symbolic link or a special file, not a plain file or folder (not followed)"
            ),
            Corruption::Outside(n) => {
                write!(f, "the manifest names {n:?}, a path outside its entry")
            }
        }
    }
}

impl Cache {
    pub fn new(data: &Path) -> Self {
        Self {
            root: data.join("cache"),
            maker: None,
        }
    }

    /// Entries computed through this cache record `pipeline` as their maker.
    pub fn made_by(mut self, pipeline: &str) -> Self {
        self.maker = Some(pipeline.to_string());
        self
    }

    /// The folder of a stage's entries.
    pub fn stage_root(&self, stage: Stage) -> PathBuf {
        self.root.join(stage.name())
    }

    pub fn dir(&self, stage: Stage, key: &str) -> PathBuf {
        self.root.join(stage.name()).join(&key[..24])
    }

    /// The entry's state, from the manifest's file set, sizes and times
    /// (a file's hash only where its time differs): what a run or `status`
    /// needs to decide, without reading gigabytes of snapshots.
    pub fn check(&self, stage: Stage, key: &str) -> Entry {
        self.check_with(stage, key, Verify::Quick)
    }

    /// The entry's state with every file hashed: before an entry is read
    /// for computing, and under `status --verify`.
    pub fn verify(&self, stage: Stage, key: &str) -> Entry {
        self.check_with(stage, key, Verify::Full)
    }

    pub fn check_with(&self, stage: Stage, key: &str, how: Verify) -> Entry {
        let dir = self.dir(stage, key);
        match fs::symlink_metadata(&dir) {
            // A plain file there holds no entry (compute removes it).
            Err(_) => return Entry::Missing,
            Ok(m) if m.is_file() => return Entry::Missing,
            Ok(m) if !m.is_dir() => {
                return Entry::Corrupt(Corruption::NotPlain(dir.display().to_string()));
            }
            Ok(_) => {}
        }
        let manifest = dir.join("manifest.txt");
        match fs::symlink_metadata(&manifest) {
            Err(_) => return Entry::Missing,
            Ok(m) if !m.is_file() => {
                return Entry::Corrupt(Corruption::NotPlain("manifest.txt".into()));
            }
            // A manifest is a few kilobytes; one of megabytes is no manifest.
            Ok(m) if m.len() > MAX_MANIFEST_BYTES => {
                return Entry::Corrupt(Corruption::Incomplete);
            }
            Ok(_) => {}
        }
        let Ok(text) = fs::read_to_string(&manifest) else {
            return Entry::Missing;
        };
        if !text.lines().any(|l| l == format!("key {key}")) {
            return Entry::Corrupt(Corruption::KeyDiffers);
        }
        let body_end = text.trim_end_matches('\n').rfind('\n').map_or(0, |k| k + 1);
        let (body, last) = text.split_at(body_end);
        if last.trim_end() != format!("end {}", sha_hex(body.as_bytes())) {
            return Entry::Corrupt(Corruption::Incomplete);
        }
        let listed: Vec<&str> = body
            .lines()
            .filter_map(|l| l.strip_prefix("file "))
            .filter_map(|l| l.rsplit_once(' ').map(|(n, _)| n))
            .collect();
        if let Ok(entries) = fs::read_dir(&dir) {
            for e in entries.filter_map(std::result::Result::ok) {
                let name = e.file_name().to_string_lossy().into_owned();
                // Every file, dot-files too: the manifest is the exact set.
                if name != "manifest.txt" && !listed.contains(&name.as_str()) {
                    return Entry::Corrupt(Corruption::Unlisted(name));
                }
            }
        }
        // name -> (bytes, modification time): manifests before these lines
        // have none, and their files are hashed.
        let stats: std::collections::HashMap<&str, (u64, u128)> = body
            .lines()
            .filter_map(|l| l.strip_prefix("stat "))
            .filter_map(|l| {
                let mut it = l.rsplitn(3, ' ');
                let mtime = it.next()?.parse().ok()?;
                let size = it.next()?.parse().ok()?;
                Some((it.next()?, (size, mtime)))
            })
            .collect();
        for line in text.lines().filter_map(|l| l.strip_prefix("file ")) {
            let Some((name, hash)) = line.rsplit_once(' ') else {
                return Entry::Corrupt(Corruption::BadLine(line.to_string()));
            };
            if !is_plain_name(name) {
                return Entry::Corrupt(Corruption::Outside(name.to_string()));
            }
            let path = dir.join(name);
            let Ok(meta) = fs::symlink_metadata(&path) else {
                return Entry::Corrupt(Corruption::FileMissing(name.to_string()));
            };
            if !meta.is_file() {
                return Entry::Corrupt(Corruption::NotPlain(name.to_string()));
            }
            let recorded = stats.get(name);
            if let Some((size, _)) = recorded
                && meta.len() != *size
            {
                return Entry::Corrupt(Corruption::Size {
                    name: name.to_string(),
                    bytes: meta.len(),
                    recorded: *size,
                });
            }
            if how == Verify::Quick && recorded.is_some_and(|r| Some(r.1) == mtime_ns(&meta)) {
                continue;
            }
            match fs::read(&path) {
                Ok(bytes) if sha_hex(&bytes) == hash => {}
                Ok(_) => return Entry::Corrupt(Corruption::Hash(name.to_string())),
                Err(_) => return Entry::Corrupt(Corruption::FileMissing(name.to_string())),
            }
        }
        Entry::Fresh
    }

    /// The committed md entries whose manifest `wanted` accepts and whose
    /// files match it, with what `wanted` made of the manifest, in the
    /// order of their folder names (so a choice among them does not depend
    /// on the listing's order).
    fn fresh_md_entries<T>(&self, wanted: impl Fn(&Path, &str) -> Option<T>) -> Vec<(PathBuf, T)> {
        let Ok(entries) = fs::read_dir(self.stage_root(Stage::Md)) else {
            return Vec::new();
        };
        let mut dirs: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            // Committed entries only, not `.partial` folders or `.lock`s.
            .filter(|d| d.extension().is_none() && d.is_dir())
            .collect();
        dirs.sort();
        dirs.into_iter()
            .filter_map(|dir| {
                let text = read_manifest(&dir)?;
                let got = wanted(&dir, &text)?;
                let key = text.lines().find_map(|l| l.strip_prefix("key "))?;
                (self.check(Stage::Md, key) == Entry::Fresh).then_some((dir, got))
            })
            .collect()
    }

    /// The finished md entry that the md run with `params` extends (its
    /// longest, if several): see [`crate::cache::plan::extends`]. Entries
    /// whose files do not match their manifest are passed over.
    pub(crate) fn shorter_md_run(&self, params: &Params) -> Option<(f64, PathBuf)> {
        self.fresh_md_entries(|_, text| crate::cache::plan::extends(params, text))
            .into_iter()
            .fold(
                None,
                |best: Option<(f64, PathBuf)>, (dir, t_old)| match best {
                    Some((t, _)) if t >= t_old => best,
                    _ => Some((t_old, dir)),
                },
            )
    }

    /// A finished md entry whose run relaxed exactly as the run with
    /// `params` would (`plan::relaxes_alike`: another μ or t_end) and kept
    /// its relaxed state; the first by folder name.
    pub(crate) fn relaxed_sibling(&self, params: &Params) -> Option<PathBuf> {
        self.fresh_md_entries(|dir, text| {
            (dir.join(crate::formats::checkpoint::RELAXED_FILE).is_file()
                && crate::cache::plan::relaxes_alike(params, text))
            .then_some(())
        })
        .into_iter()
        .next()
        .map(|(dir, ())| dir)
    }

    /// Fills an empty partial folder with the files of a finished entry,
    /// without its manifest: the snapshots as hard links where the file
    /// system allows (a run only ever renames a new snapshot into place or
    /// removes one, so the source entry stays whole), the rest as copies.
    pub(crate) fn seed_from(src: &Path, partial: &Path) -> Result<()> {
        fs::create_dir_all(partial)
            .with_context(|| format!("{}: cannot create", partial.display()))?;
        for e in fs::read_dir(src)
            .with_context(|| format!("{}: cannot list", src.display()))?
            .flatten()
        {
            let name = e.file_name();
            if name == "manifest.txt" || !e.path().is_file() {
                continue;
            }
            let to = partial.join(&name);
            let snapshot = name.to_string_lossy().starts_with("snap_");
            if !snapshot || fs::hard_link(e.path(), &to).is_err() {
                fs::copy(e.path(), &to).with_context(|| {
                    format!("{}: cannot copy to {}", e.path().display(), to.display())
                })?;
            }
        }
        Ok(())
    }

    /// Runs `work` in a partial folder (kept between attempts) and commits
    /// it, holding the entry's lock (`<stage>/<key>.lock`): two runs that
    /// need the same entry, of any pipelines, never compute it twice. Unless
    /// `forced`, an entry another run finished while this one waited is
    /// taken as it is. Returns whether this call computed it.
    pub fn compute(
        &self,
        stage: Stage,
        key: &str,
        forced: bool,
        params: &Params,
        work: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<bool> {
        let dir = self.dir(stage, key);
        let _lock = Lock::wait(&dir.with_extension("lock"))?;
        if !forced && self.check(stage, key) == Entry::Fresh {
            return Ok(false);
        }
        let partial = dir.with_extension("partial");
        // What is in the way and holds nothing of an entry (we hold its
        // lock): a link (removed as the link alone, its target untouched)
        // or a file where a folder belongs.
        for p in [&dir, &partial] {
            remove_link(p)?;
            if p.is_file() {
                fs::remove_file(p).with_context(|| {
                    format!(
                        "{}: a file where a cache folder belongs; cannot remove it",
                        p.display()
                    )
                })?;
            }
        }
        fs::create_dir_all(&partial)
            .with_context(|| format!("{}: cannot create", partial.display()))?;
        // Temporary files of writes killed before their rename: nobody else
        // works here while we hold the lock.
        // Links planted inside are removed as links, never followed.
        for e in fs::read_dir(&partial)?.filter_map(std::result::Result::ok) {
            let link = e.file_type().is_ok_and(|t| t.is_symlink());
            if link || e.file_name().to_string_lossy().contains(".tmp-") {
                let _ = fs::remove_file(e.path());
            }
        }
        let started = std::time::Instant::now();
        if let Err(e) = work(&partial) {
            // Only md resumes from its partial folder; any other stage
            // starts again, so what it left is removed.
            if stage != Stage::Md {
                let _ = fs::remove_dir_all(&partial);
            }
            return Err(e);
        }
        // Read back by `stage_seconds` (the report's "What was run").
        let mut manifest = format!(
            "key {key}\nstage {stage}\nversion {}\nseconds {:.3}\n",
            stage.version(),
            started.elapsed().as_secs_f64()
        );
        manifest.push_str(&crate::cache::plan::crate_lines(stage.crates()));
        if let Some(m) = &self.maker {
            manifest.push_str(&format!("made_by {m}\n"));
        }
        for (k, v) in params {
            manifest.push_str(&format!("param {k}={v}\n"));
        }
        let mut names: Vec<String> = fs::read_dir(&partial)?
            .filter_map(std::result::Result::ok)
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != "manifest.txt")
            .collect();
        names.sort();
        let mut stats = String::new();
        for n in names {
            let path = partial.join(&n);
            let bytes = fs::read(&path)?;
            manifest.push_str(&format!("file {n} {}\n", sha_hex(&bytes)));
            let meta = fs::metadata(&path)?;
            if let Some(t) = mtime_ns(&meta) {
                stats.push_str(&format!("stat {n} {} {t}\n", meta.len()));
            }
        }
        manifest.push_str(&stats);
        // The end marker carries the hash of all that precedes it: a cut or
        // edited manifest is never complete.
        let end = sha_hex(manifest.as_bytes());
        manifest.push_str(&format!("end {end}\n"));
        grancool_io::atomic_write(&partial.join("manifest.txt"), |mut w| {
            std::io::Write::write_all(&mut w, manifest.as_bytes())
        })?;
        if dir.exists() {
            fs::remove_dir_all(&dir)
                .with_context(|| format!("{}: cannot replace", dir.display()))?;
        }
        fs::rename(&partial, &dir).with_context(|| format!("{}: cannot commit", dir.display()))?;
        Ok(true)
    }
}

/// How much [`Cache::check_with`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verify {
    /// The file set and sizes; a file's hash only where its modification
    /// time is not the manifest's.
    Quick,
    /// Every file's hash.
    Full,
}

/// A file's modification time in nanoseconds since 1970 (renaming the
/// entry's folder keeps it).
fn mtime_ns(meta: &fs::Metadata) -> Option<u128> {
    let t = meta.modified().ok()?;
    Some(t.duration_since(std::time::UNIX_EPOCH).ok()?.as_nanos())
}

/// The largest manifest read (a real one is a few kilobytes).
const MAX_MANIFEST_BYTES: u64 = 1 << 20;

/// An entry's manifest, if it is a plain file of at most
/// [`MAX_MANIFEST_BYTES`] (never a link, a FIFO or a device).
pub(crate) fn read_manifest(dir: &Path) -> Option<String> {
    let path = dir.join("manifest.txt");
    let m = fs::symlink_metadata(&path).ok()?;
    if !m.is_file() || m.len() > MAX_MANIFEST_BYTES {
        return None;
    }
    fs::read_to_string(path).ok()
}

/// A file name inside one folder: no separator, not `.` or `..`.
fn is_plain_name(name: &str) -> bool {
    !name.is_empty() && name != "." && name != ".." && !name.contains(['/', '\\', '\0'])
}

/// Removes `path` if it is a symbolic link (the link, never its target).
fn remove_link(path: &Path) -> Result<()> {
    if fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) {
        fs::remove_file(path).with_context(|| {
            format!(
                "{}: a symbolic link where a cache folder or lock belongs; cannot remove it",
                path.display()
            )
        })?;
    }
    Ok(())
}

/// Wall seconds the stage in `dir` took (from its manifest; the last
/// attempt only, for a resumed MD).
pub(crate) fn stage_seconds(dir: &Path) -> Option<f64> {
    read_manifest(dir)?
        .lines()
        .find_map(|l| l.strip_prefix("seconds ")?.parse().ok())
}

/// The data folder's guard against collecting while it is in use: every
/// run holds it shared (`data/cache/.in-use.lock`) for its whole length,
/// and `gc --yes` takes it exclusive, so gc never removes an entry another
/// run is about to read (it refuses, naming a holder, instead of waiting).
pub struct InUse {
    _file: fs::File,
}

impl Cache {
    fn in_use_path(&self) -> PathBuf {
        self.root.join(".in-use.lock")
    }

    /// The guard's file, opened (never through a link).
    fn open_in_use(&self) -> Result<(fs::File, PathBuf)> {
        let path = self.in_use_path();
        fs::create_dir_all(&self.root)
            .with_context(|| format!("{}: cannot create", self.root.display()))?;
        remove_link(&path)?;
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .with_context(|| format!("{}: cannot open the lock file", path.display()))?;
        Ok((file, path))
    }

    /// Held by a run (shared with other runs).
    pub fn in_use(&self) -> Result<InUse> {
        let (file, path) = self.open_in_use()?;
        file.lock_shared()
            .with_context(|| format!("{}: cannot lock", path.display()))?;
        Ok(InUse { _file: file })
    }

    /// Held by `gc --yes`: refused while any run holds [`Cache::in_use`].
    pub fn collecting(&self) -> Result<InUse> {
        let (file, path) = self.open_in_use()?;
        match file.try_lock() {
            Ok(()) => Ok(InUse { _file: file }),
            Err(fs::TryLockError::WouldBlock) => bail!(
                "{}: a grancool run is using this data folder; gc removes nothing while one \
                 runs (run it again when none does)",
                self.root.display()
            ),
            Err(fs::TryLockError::Error(e)) => {
                Err(anyhow::Error::new(e).context(format!("{}: cannot lock", path.display())))
            }
        }
    }
}

/// How long [`Lock::wait`] waits for a held lock (`--lock-timeout`); for
/// ever when unset.
static LOCK_TIMEOUT: std::sync::OnceLock<std::time::Duration> = std::sync::OnceLock::new();

/// Sets the process's lock timeout once (the CLI's `--lock-timeout`).
pub fn set_lock_timeout(limit: std::time::Duration) {
    let _ = LOCK_TIMEOUT.set(limit);
}

/// An OS advisory lock (flock) on a lock file, held while this value
/// lives and released by the kernel when the process ends, however it ends:
/// a lock file left by a killed run is no obstacle and needs no repair.
pub struct Lock {
    _file: fs::File,
}

impl Lock {
    /// Waits until the lock on `path` is free and takes it.
    pub fn wait(path: &Path) -> Result<Self> {
        if let Some(d) = path.parent() {
            fs::create_dir_all(d).with_context(|| format!("{}: cannot create", d.display()))?;
        }
        // A link is never followed (one to /etc/passwd would be opened for
        // writing): the link alone goes.
        remove_link(path)?;
        if let Ok(m) = fs::symlink_metadata(path)
            && !m.is_file()
            && !m.is_dir()
        {
            bail!(
                "{}: a special file (device, FIFO or socket) where a lock file belongs; remove it \
                 and run again",
                path.display()
            );
        }
        // A folder where the lock file belongs is no lock anyone holds: an
        // empty one goes; one with contents is the user's to remove.
        if path.is_dir() && fs::remove_dir(path).is_err() {
            bail!(
                "{}: a folder with files where a lock file belongs; remove it (rm -r {}) and run \
                 again",
                path.display(),
                path.display()
            );
        }
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .with_context(|| format!("{}: cannot open the lock file", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                // Say at once who holds it: a silent wait looks like a hang.
                let holder = fs::read_to_string(path).unwrap_or_default();
                let holder = holder.trim();
                // Straight to stderr (the cache sits below the terminal
                // room); a closed stderr is no error.
                let holder = if holder.is_empty() {
                    "another run"
                } else {
                    holder
                };
                let _ = writeln!(
                    std::io::stderr(),
                    "waiting for {}, held by {holder}",
                    path.display(),
                );
                match LOCK_TIMEOUT.get() {
                    None => file
                        .lock()
                        .with_context(|| format!("{}: cannot lock", path.display()))?,
                    Some(&limit) => {
                        let start = std::time::Instant::now();
                        loop {
                            match file.try_lock() {
                                Ok(()) => break,
                                Err(fs::TryLockError::WouldBlock) if start.elapsed() < limit => {
                                    std::thread::sleep(std::time::Duration::from_millis(50));
                                }
                                Err(fs::TryLockError::WouldBlock) => bail!(
                                    "{}: gave up after waiting {:.1} s (--lock-timeout) for the \
                                     lock held by {holder}",
                                    path.display(),
                                    start.elapsed().as_secs_f64()
                                ),
                                Err(fs::TryLockError::Error(e)) => {
                                    return Err(anyhow::Error::new(e)
                                        .context(format!("{}: cannot lock", path.display())));
                                }
                            }
                        }
                    }
                }
            }
            Err(fs::TryLockError::Error(e)) => {
                return Err(
                    anyhow::Error::new(e).context(format!("{}: cannot lock", path.display()))
                );
            }
        }
        // Who holds it, for the next one that waits.
        let mut f = &file;
        let _ = f.set_len(0).and_then(|()| {
            f.write_all(
                format!(
                    "pid {} ({})\n",
                    std::process::id(),
                    std::env::args().collect::<Vec<_>>().join(" ")
                )
                .as_bytes(),
            )
        });
        Ok(Lock { _file: file })
    }
}
pub fn sorted_files(dir: &Path, prefix: &str) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list", dir.display()))?
        .filter_map(std::result::Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(prefix))
                && p.extension().is_some_and(|e| e == "parquet")
        })
        .collect();
    v.sort();
    Ok(v)
}

/// The pipeline an entry's manifest says made it, if it says.
pub(crate) fn maker_of(dir: &Path) -> Option<String> {
    read_manifest(dir)?
        .lines()
        .find_map(|l| l.strip_prefix("made_by ").map(str::to_string))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(cache: &Cache, key: &str) -> PathBuf {
        cache
            .compute(Stage::Coarse, key, false, &vec![], |d| {
                fs::write(d.join("a.parquet"), b"0123456789")?;
                fs::write(d.join("b.parquet"), b"abc")?;
                Ok(())
            })
            .unwrap();
        cache.dir(Stage::Coarse, key)
    }

    /// Overwrites `path` with `bytes` and gives it back its time.
    fn tamper(path: &Path, bytes: &[u8], keep_time: bool) {
        let t = fs::metadata(path).unwrap().modified().unwrap();
        fs::write(path, bytes).unwrap();
        let f = fs::File::options().write(true).open(path).unwrap();
        let later = t + std::time::Duration::from_secs(5);
        f.set_modified(if keep_time { t } else { later }).unwrap();
    }

    #[test]
    fn the_quick_check_hashes_what_changed_and_the_full_check_everything() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = Cache::new(tmp.path());
        let key = "0".repeat(64);
        let dir = entry(&cache, &key);
        let manifest = fs::read_to_string(dir.join("manifest.txt")).unwrap();
        assert!(manifest.contains("stat a.parquet 10 "), "{manifest}");
        assert!(manifest.contains("crate grancool-coarse "), "{manifest}");
        assert_eq!(cache.check(Stage::Coarse, &key), Entry::Fresh);
        assert_eq!(cache.verify(Stage::Coarse, &key), Entry::Fresh);

        // Same size, same time: only the full check reads the bytes.
        tamper(&dir.join("a.parquet"), b"9876543210", true);
        assert_eq!(cache.check(Stage::Coarse, &key), Entry::Fresh);
        assert!(
            cache.verify(Stage::Coarse, &key)
                == Entry::Corrupt(Corruption::Hash("a.parquet".into()))
        );

        // Another time: the quick check hashes it.
        tamper(&dir.join("a.parquet"), b"9876543210", false);
        assert!(
            cache.check(Stage::Coarse, &key)
                == Entry::Corrupt(Corruption::Hash("a.parquet".into()))
        );

        // Another size: corrupt without hashing.
        let key2 = "1".repeat(64);
        let dir2 = entry(&cache, &key2);
        tamper(&dir2.join("b.parquet"), b"abcd", true);
        assert!(
            cache.check(Stage::Coarse, &key2)
                == Entry::Corrupt(Corruption::Size {
                    name: "b.parquet".into(),
                    bytes: 4,
                    recorded: 3
                })
        );

        // The same content with a new time is fresh (copied caches).
        let key3 = "2".repeat(64);
        let dir3 = entry(&cache, &key3);
        tamper(&dir3.join("b.parquet"), b"abc", false);
        assert_eq!(cache.check(Stage::Coarse, &key3), Entry::Fresh);
    }

    /// Every file under `dir` with its bytes, for a decoy's checksum.
    fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<(String, Vec<u8>)> = fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().to_string_lossy().into_owned(),
                    fs::read(e.path()).unwrap_or_default(),
                )
            })
            .collect();
        v.sort();
        v
    }

    #[test]
    fn links_planted_in_the_cache_are_never_followed() {
        use std::os::unix::fs::symlink;
        let tmp = tempfile::tempdir().unwrap();
        let decoy = tmp.path().join("decoy");
        fs::create_dir(&decoy).unwrap();
        fs::write(decoy.join("keep.txt"), b"keep").unwrap();
        fs::write(decoy.join("x.parquet.tmp-1-2"), b"tmp").unwrap();
        let before = contents(&decoy);
        let cache = Cache::new(&tmp.path().join("data"));
        // A partial folder and a lock that are links to the decoy, and a lock
        // linked to a file that does not exist (it must not be created).
        let key = "3".repeat(64);
        let dir = cache.dir(Stage::Coarse, &key);
        fs::create_dir_all(dir.parent().unwrap()).unwrap();
        symlink(&decoy, dir.with_extension("partial")).unwrap();
        symlink(decoy.join("nologin"), dir.with_extension("lock")).unwrap();
        let d = entry(&cache, &key);
        assert!(fs::symlink_metadata(&d).unwrap().is_dir());
        assert_eq!(cache.check(Stage::Coarse, &key), Entry::Fresh);
        let key2 = "4".repeat(64);
        let dir2 = cache.dir(Stage::Coarse, &key2);
        symlink(decoy.join("keep.txt"), dir2.with_extension("lock")).unwrap();
        entry(&cache, &key2);
        assert_eq!(contents(&decoy), before, "the decoy changed");
        assert!(!decoy.join("nologin").exists());

        // A committed entry that is a link to a copy of a real one.
        let key3 = "5".repeat(64);
        let copy = tmp.path().join("copy");
        fs::create_dir(&copy).unwrap();
        for (n, b) in contents(&d) {
            fs::write(copy.join(n), b).unwrap();
        }
        let m = fs::read_to_string(copy.join("manifest.txt")).unwrap();
        let body: String = m
            .replace(&key, &key3)
            .lines()
            .filter(|l| !l.starts_with("end "))
            .map(|l| format!("{l}\n"))
            .collect();
        fs::write(
            copy.join("manifest.txt"),
            format!("{body}end {}\n", sha_hex(body.as_bytes())),
        )
        .unwrap();
        symlink(&copy, cache.dir(Stage::Coarse, &key3)).unwrap();
        assert!(matches!(
            cache.check(Stage::Coarse, &key3),
            Entry::Corrupt(Corruption::NotPlain(_))
        ));
        // Recomputing it replaces the link, not the copy.
        entry(&cache, &key3);
        assert!(
            fs::symlink_metadata(cache.dir(Stage::Coarse, &key3))
                .unwrap()
                .is_dir()
        );
        assert!(copy.join("manifest.txt").is_file());

        // A manifest line naming a path out of its entry.
        let bad: String = fs::read_to_string(d.join("manifest.txt"))
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with("end "))
            .map(|l| {
                if l.starts_with("file a.parquet ") {
                    "file ../../../decoy/keep.txt 0\n".to_string()
                } else {
                    format!("{l}\n")
                }
            })
            .collect();
        fs::remove_file(d.join("a.parquet")).unwrap();
        fs::write(
            d.join("manifest.txt"),
            format!("{bad}end {}\n", sha_hex(bad.as_bytes())),
        )
        .unwrap();
        assert_eq!(
            cache.check(Stage::Coarse, &key),
            Entry::Corrupt(Corruption::Outside("../../../decoy/keep.txt".into()))
        );
    }

    #[test]
    fn a_lock_names_its_holder_and_a_second_waits_for_it() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("e.lock");
        let held = Lock::wait(&path).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with(&format!("pid {} (", std::process::id())),
            "{text}"
        );
        let p2 = path.clone();
        let (tx, rx) = std::sync::mpsc::channel();
        let waiter = std::thread::spawn(move || {
            let l = Lock::wait(&p2).unwrap();
            tx.send(()).unwrap();
            drop(l);
        });
        // Still waiting while the first is held; through once it goes.
        assert!(
            rx.recv_timeout(std::time::Duration::from_millis(300))
                .is_err()
        );
        drop(held);
        rx.recv_timeout(std::time::Duration::from_secs(10)).unwrap();
        waiter.join().unwrap();
    }

    #[test]
    fn gc_is_refused_while_a_run_holds_the_data_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = Cache::new(tmp.path());
        let a = cache.in_use().unwrap();
        // Runs share it.
        let b = cache.in_use().unwrap();
        let e = cache.collecting().err().expect("refused while in use");
        assert!(e.to_string().contains("a grancool run is using"), "{e}");
        drop(a);
        assert!(cache.collecting().is_err());
        drop(b);
        let g = cache.collecting().unwrap();
        drop(g);
        assert!(cache.in_use().is_ok());
    }
}
