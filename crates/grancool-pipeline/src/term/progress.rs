//! Progress: bars on a terminal (or with `--progress`), plain lines every
//! `--progress-every` seconds when stderr is not a terminal (a batch or
//! Slurm log that `tail -f` can follow), nothing with `--quiet`.
//!
//! The pipeline runner holds one bar for the whole run (stages computed of
//! stages to compute, with an ETA from the stages already timed) and labels
//! each stage's own bar, drawn under it, with its member.

use std::cell::RefCell;
use std::io::IsTerminal;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How progress reaches the user.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    Bars,
    /// A line on stderr at most every this often.
    Lines(Duration),
    Off,
}

static MODE: OnceLock<Mode> = OnceLock::new();
static MULTI: OnceLock<MultiProgress> = OnceLock::new();
thread_local! {
    /// The member the current stage works for, as the pipeline says it; one
    /// per thread, since `--jobs K` runs K members' stages side by side.
    static LABEL: RefCell<String> = const { RefCell::new(String::new()) };
}

/// Chooses the mode once, from the flags and whether stderr is a terminal.
pub fn init(forced: bool, quiet: bool, every_secs: f64) -> Mode {
    let mode = if quiet {
        Mode::Off
    } else if forced || std::io::stderr().is_terminal() {
        Mode::Bars
    } else if every_secs > 0.0 && every_secs.is_finite() {
        // Past what a Duration holds, a line would never be due.
        Duration::try_from_secs_f64(every_secs).map_or(Mode::Off, Mode::Lines)
    } else {
        Mode::Off
    };
    *MODE.get_or_init(|| mode)
}

pub(crate) fn mode() -> Mode {
    *MODE.get().unwrap_or(&Mode::Off)
}

/// Writes text to stdout above the bars (they are drawn again below it).
pub(crate) fn print_above(text: &str) {
    match (mode(), MULTI.get()) {
        (Mode::Bars, Some(m)) => m.suspend(|| crate::term::ui::out(text)),
        _ => crate::term::ui::out(text),
    }
}

/// Names the member of the stages that follow ("mu=0.1 seed=2").
pub(crate) fn set_label(label: &str) {
    LABEL.with(|l| *l.borrow_mut() = label.to_string());
}

pub(crate) fn label() -> String {
    LABEL.with(|l| l.borrow().clone())
}

/// One unit of work with a length: an indicatif bar, or periodic lines.
pub struct Bar {
    pb: ProgressBar,
    name: String,
    lines: Option<Lines>,
    /// The message carries the ETA (md's, from a cost model): the lines
    /// then print none of their own.
    own_eta: bool,
}

struct Lines {
    every: Duration,
    last: Instant,
    /// The position at the last line (None before the first).
    last_pos: Option<u64>,
    started: Instant,
    start_pos: u64,
    msg: String,
}

/// Seconds left for `remaining` units: at the rate since the last line
/// (`recent`: its seconds and units), where there is one, else at the rate
/// since the start (`whole`). The rate of a long run changes by orders of
/// magnitude (md's hot steps against its late event steps, the last
/// placements of a random sequential addition), so the recent one says
/// more.
fn eta_secs(remaining: u64, recent: Option<(f64, u64)>, whole: (f64, u64)) -> f64 {
    let at = |(secs, units): (f64, u64)| {
        if units > 0 {
            remaining as f64 * secs / units as f64
        } else {
            f64::NAN
        }
    };
    match recent {
        Some(r) if r.1 > 0 => at(r),
        _ => at(whole),
    }
}

/// Seconds as `1h02m`, `3m05s` or `42s` (`?` if not finite).
pub(crate) fn fmt_secs(s: f64) -> String {
    if !s.is_finite() {
        return "?".into();
    }
    let s = s.round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

/// A bar named `name` (the stage) of `len` units; `template` is indicatif's.
pub fn bar(name: &str, len: u64, template: &str) -> Bar {
    let mode = mode();
    let target = if mode == Mode::Bars {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let mut pb = ProgressBar::with_draw_target(Some(len), target);
    pb.set_style(
        ProgressStyle::with_template(template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let label = label();
    if mode == Mode::Bars {
        if let Some(m) = MULTI.get() {
            pb = m.add(pb);
        }
        if !label.is_empty() {
            pb.set_prefix(label.clone());
        }
    }
    let lines = match mode {
        Mode::Lines(every) => Some(Lines {
            every,
            last: Instant::now(),
            last_pos: None,
            started: Instant::now(),
            start_pos: 0,
            msg: String::new(),
        }),
        _ => None,
    };
    let name = if label.is_empty() {
        name.to_string()
    } else {
        format!("{name} of {label}")
    };
    Bar {
        pb,
        name,
        lines,
        own_eta: false,
    }
}

impl Bar {
    pub(crate) fn set_position(&mut self, pos: u64) {
        let due = self.line_due();
        self.advance(pos, due);
    }

    /// [`Bar::set_position`] with the message made first where a log line
    /// is due or `refresh` asks for it: whether a line is written is decided
    /// once, so the line always says the state of this position.
    pub fn set_position_with(
        &mut self,
        pos: u64,
        refresh: bool,
        msg: impl FnOnce() -> String,
    ) -> bool {
        let due = self.line_due();
        let made = refresh || due;
        if made {
            self.set_message(msg());
        }
        self.advance(pos, due);
        made
    }

    fn advance(&mut self, pos: u64, due: bool) {
        self.pb.set_position(pos);
        if let Some(l) = &mut self.lines {
            if l.start_pos == 0 && pos > 0 && l.started.elapsed() < Duration::from_millis(50) {
                // A resumed run starts its rate from where it resumed.
                l.start_pos = pos;
            }
            if due {
                let since_last = l.last.elapsed().as_secs_f64();
                l.last = Instant::now();
                let len = self.pb.length().unwrap_or(0).max(1);
                let el = l.started.elapsed().as_secs_f64();
                let recent = l.last_pos.map(|p| (since_last, pos.saturating_sub(p)));
                let whole = (el, pos.saturating_sub(l.start_pos));
                let eta = eta_secs(len.saturating_sub(pos), recent, whole);
                l.last_pos = Some(pos);
                let eta = if self.own_eta {
                    String::new()
                } else {
                    format!(", ETA {}", fmt_secs(eta))
                };
                crate::term::ui::err_line(&format!(
                    "progress: {}: {:.1} % ({pos} of {len}), {}, elapsed {}{eta}",
                    self.name,
                    100.0 * pos as f64 / len as f64,
                    l.msg,
                    fmt_secs(el),
                ));
            }
        }
    }

    /// Whether the next [`Bar::set_position`] writes a log line.
    pub(crate) fn line_due(&self) -> bool {
        self.lines
            .as_ref()
            .is_some_and(|l| l.last.elapsed() >= l.every)
    }

    pub(crate) fn set_message(&mut self, msg: String) {
        if let Some(l) = &mut self.lines {
            l.msg.clone_from(&msg);
        }
        self.pb.set_message(msg);
    }

    /// The message says the ETA from here on (see `own_eta`).
    pub(crate) fn own_eta(&mut self) {
        self.own_eta = true;
    }

    pub fn finish_and_clear(&self) {
        self.pb.finish_and_clear();
    }

    pub(crate) fn abandon(&self) {
        self.pb.abandon();
    }
}

/// The pipeline's own bar: stages computed of those to compute, the ETA
/// from the mean time of each kind of stage already done.
pub(crate) struct RunBars {
    pb: ProgressBar,
    total: usize,
    done: usize,
    started: Instant,
    /// Per stage kind: (seconds spent, stages done, stages left).
    kinds: Vec<(String, f64, usize, usize)>,
}

impl RunBars {
    /// `pending`: the kind of each stage to compute, in order.
    pub(crate) fn new(pending: &[&str]) -> Self {
        let mut kinds: Vec<(String, f64, usize, usize)> = Vec::new();
        for k in pending {
            match kinds.iter_mut().find(|e| e.0 == *k) {
                Some(e) => e.3 += 1,
                None => kinds.push((k.to_string(), 0.0, 0, 1)),
            }
        }
        let mode = mode();
        let pb = if mode == Mode::Bars {
            let m = MULTI.get_or_init(MultiProgress::new);
            let pb = m.add(ProgressBar::new(pending.len() as u64));
            pb.set_style(
                ProgressStyle::with_template(
                    "pipeline [{bar:30}] {pos}/{len} stages [{elapsed_precise}] {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            pb
        } else {
            ProgressBar::hidden()
        };
        Self {
            pb,
            total: pending.len(),
            done: 0,
            started: Instant::now(),
            kinds,
        }
    }

    /// Seconds the stages still to do should take, from the mean of each
    /// kind so far (NaN while a kind left to do has none timed).
    fn eta(&self) -> f64 {
        self.kinds
            .iter()
            .map(|(_, secs, done, left)| {
                if *left == 0 {
                    0.0
                } else if *done == 0 {
                    f64::NAN
                } else {
                    secs / *done as f64 * *left as f64
                }
            })
            .sum()
    }

    /// A stage of `kind` for `member` begins; hand the token back to
    /// [`Pipeline::finish_stage`].
    pub(crate) fn start(&mut self, kind: &str, member: &str) -> (String, Instant) {
        set_label(member);
        let token = (kind.to_string(), Instant::now());
        let eta = self.eta();
        let msg = format!("{kind} of {member}, ETA {}", fmt_secs(eta));
        self.pb.set_message(msg.clone());
        if let Mode::Lines(_) = mode() {
            crate::term::ui::err_line(&format!(
                "progress: pipeline: stage {} of {}: {msg}, elapsed {}",
                self.done + 1,
                self.total,
                fmt_secs(self.started.elapsed().as_secs_f64())
            ));
        }
        token
    }

    /// The stage of `token` has finished.
    pub(crate) fn finish_stage(&mut self, token: (String, Instant)) {
        let (kind, t0) = token;
        if let Some(e) = self.kinds.iter_mut().find(|e| e.0 == kind) {
            e.1 += t0.elapsed().as_secs_f64();
            e.2 += 1;
            e.3 = e.3.saturating_sub(1);
        }
        self.done += 1;
        self.pb.set_position(self.done as u64);
        set_label("");
    }

    pub(crate) fn finish(&self) {
        self.pb.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Barrier;

    #[test]
    fn members_side_by_side_keep_their_own_labels() {
        // Both threads name their member before either draws its bar, as
        // two members of `--jobs 2` starting at once do.
        let gate = Barrier::new(2);
        let names: Vec<String> = std::thread::scope(|s| {
            let hs: Vec<_> = ["mu=0.1 seed=1", "mu=0.1 seed=2"]
                .into_iter()
                .map(|m| {
                    let gate = &gate;
                    s.spawn(move || {
                        set_label(m);
                        gate.wait();
                        bar("md", 10, "{bar}").name
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(names, ["md of mu=0.1 seed=1", "md of mu=0.1 seed=2"]);
    }

    #[test]
    fn the_eta_follows_the_recent_rate_once_there_is_one() {
        // 100 units in the first 10 s, then 10 units in the last 10 s (a
        // rate falling as a random placement fills its box): 890 units left.
        assert_eq!(eta_secs(890, None, (10.0, 100)), 89.0);
        assert_eq!(eta_secs(890, Some((10.0, 10)), (20.0, 110)), 890.0);
        // No progress since the last line: the whole run's rate; none at all:
        // unknown.
        assert_eq!(
            eta_secs(890, Some((10.0, 0)), (20.0, 110)),
            890.0 * 20.0 / 110.0
        );
        assert!(eta_secs(890, None, (10.0, 0)).is_nan());
        assert_eq!(eta_secs(0, Some((10.0, 5)), (20.0, 110)), 0.0);
    }
}
