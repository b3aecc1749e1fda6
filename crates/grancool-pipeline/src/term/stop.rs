//! Stop requests. SIGTERM, SIGUSR1 (what Slurm sends before a time limit)
//! and SIGINT (Ctrl-C) set one process-wide flag: md checkpoints at its
//! next step and stops; the other stages stop at their next safe point
//! (between snapshots, grids or stages) and leave no cache entry. A second
//! signal ends the process at once, with exit status 130.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result, bail};

static FLAG: Mutex<Option<Arc<AtomicBool>>> = Mutex::new(None);

/// Exit status of a second signal: the shell's for an interrupt.
const AT_ONCE: i32 = 130;

/// The flag, watching the signals from the first call on.
pub fn flag() -> Result<Arc<AtomicBool>> {
    let mut slot = FLAG
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(f) = slot.as_ref() {
        return Ok(Arc::clone(f));
    }
    let f = Arc::new(AtomicBool::new(false));
    use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
    for sig in [SIGTERM, SIGUSR1, SIGINT] {
        // Registered first, so it sees the flag before this signal sets it:
        // only a signal after the first ends the process.
        signal_hook::flag::register_conditional_shutdown(sig, AT_ONCE, Arc::clone(&f))
            .with_context(|| format!("cannot watch signal {sig}"))?;
        signal_hook::flag::register(sig, Arc::clone(&f))
            .with_context(|| format!("cannot watch signal {sig}"))?;
    }
    *slot = Some(Arc::clone(&f));
    Ok(f)
}

/// Whether a stop was requested.
pub(crate) fn requested() -> bool {
    FLAG.lock()
        .ok()
        .and_then(|s| s.as_ref().map(|f| f.load(Ordering::Relaxed)))
        .unwrap_or(false)
}

/// An error if a stop was requested: call it before each piece of work
/// that can be redone from scratch.
pub(crate) fn check(before: &str) -> Result<()> {
    if requested() {
        bail!("stopped on request before {before}; run it again to continue");
    }
    Ok(())
}
