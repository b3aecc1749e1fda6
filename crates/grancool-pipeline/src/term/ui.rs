//! How the runner and the stages talk to the user: messages on stdout
//! (progress bars are in [`crate::term::progress`]).

/// Whether messages are shown: none (`quiet`), the outcome (default), or
/// the stages' own lines and engine diagnostics too (`verbose`). Under a
/// pipeline run (`in_run`) a stage's own summary is a detail: the run's
/// summary says what happened.
#[derive(Clone, Copy, Default)]
pub struct Ui {
    pub quiet: bool,
    pub verbose: bool,
    pub in_run: bool,
    /// `--thermo K`: md prints every K-th thermo row on stdout as it comes
    /// (0: none), the table thermo.log keeps.
    pub thermo: u64,
}

impl Ui {
    pub fn say(&self, msg: impl AsRef<str>) {
        if !self.quiet {
            out(&format!("{}\n", msg.as_ref()));
        }
    }

    /// A line shown only with `-v`.
    pub fn detail(&self, msg: impl AsRef<str>) {
        if self.verbose {
            self.say(msg);
        }
    }

    /// A stage's own summary (`wrote ...`, md's rates): shown by the
    /// stage's command, and under a pipeline run only with `-v`.
    pub fn outcome(&self, msg: impl AsRef<str>) {
        if !self.in_run || self.verbose {
            self.say(msg);
        }
    }

    /// The Ui for the stages under a pipeline run.
    pub fn for_stages(self) -> Self {
        Self {
            in_run: true,
            ..self
        }
    }
}

/// A path as the user will find it: a cache entry's `.partial` working
/// folder is renamed into place when the stage commits.
pub fn shown(path: &std::path::Path) -> String {
    let s = path.display().to_string();
    let s = s.replace(".partial/", "/");
    s.strip_suffix(".partial").map_or(s.clone(), str::to_string)
}

/// Writes to stdout. A reader that went away (`grancool status | head -1`)
/// is no error: the rest of the output is dropped and the work goes on
/// (nothing computed is lost). Any other write error is kept for `main`,
/// which decides the exit status ([`stdout_error`]); the library never
/// exits the process.
pub fn out(text: &str) {
    use std::io::Write;
    use std::sync::atomic::Ordering;
    if STDOUT_GONE.load(Ordering::Relaxed) {
        return;
    }
    let mut o = std::io::stdout().lock();
    if let Err(e) = o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        STDOUT_GONE.store(true, Ordering::Relaxed);
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            let mut first = STDOUT_ERROR
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            first.get_or_insert(e);
        }
    }
}

/// Writes a line to stderr. A closed or full stderr (`2>/dev/full`) is no
/// panic, as `eprintln!` would be: the message is dropped, and the exit
/// status still says what happened.
pub fn err_line(text: &str) {
    use std::io::Write;
    let mut e = std::io::stderr().lock();
    let _ = e
        .write_all(text.as_bytes())
        .and_then(|()| e.write_all(b"\n"));
}

static STDOUT_GONE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
static STDOUT_ERROR: std::sync::Mutex<Option<std::io::Error>> = std::sync::Mutex::new(None);

/// The first error writing to stdout other than a closed pipe, if any.
pub fn stdout_error() -> Option<std::io::Error> {
    STDOUT_ERROR
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .take()
}
