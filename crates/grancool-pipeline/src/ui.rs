//! How the runner and the stages talk to the user: messages on stdout
//! (progress bars are in [`crate::progress`]).

/// Whether messages are shown.
#[derive(Clone, Copy)]
pub struct Ui {
    pub quiet: bool,
}

impl Ui {
    pub fn say(&self, msg: impl AsRef<str>) {
        if !self.quiet {
            out(&format!("{}\n", msg.as_ref()));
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
/// ends the program quietly with status 0, as `head` expects, instead of the
/// panic of `print!`.
pub fn out(text: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    if let Err(e) = o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing to stdout: {e}");
        std::process::exit(2);
    }
}
