//! Progress bars: drawn on a terminal, silent in non-interactive use unless
//! `--progress` asks for them.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub fn wanted(forced: bool, quiet: bool) -> bool {
    !quiet && (forced || std::io::stderr().is_terminal())
}

/// A bar of `len` units with rate and ETA, or a hidden one.
pub fn bar(show: bool, len: u64, template: &str) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(
        Some(len),
        if show {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    pb.set_style(
        ProgressStyle::with_template(template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb
}
