//! Progress of the long commands (`dac bandit`, `dac train`, `dac
//! collect`): an indicatif bar on stderr when asked for, hidden otherwise,
//! all in one style: `[=====>    ] pos/len UNITS, rate, ..., eta`.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The bar style: `prefix`, the bar, `pos/len` then `tail` (an indicatif
/// template fragment such as `"steps, {per_sec}, eta {eta}"`).
pub fn style(tail: &str) -> ProgressStyle {
    ProgressStyle::with_template(&format!("{{prefix}}[{{bar:30}}] {{pos}}/{{len}} {tail}"))
        .expect("valid template")
        .progress_chars("=> ")
}

/// A bar of `len` steps in [`style`]`(tail)`, drawn on stderr when `show`,
/// else hidden (its position and message are still kept).
pub fn bar(len: u64, show: bool, tail: &str) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(
        Some(len),
        if show {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    pb.set_style(style(tail));
    pb
}

/// Several bars drawn together (one per learner), on stderr when `show`.
pub fn multi(show: bool) -> MultiProgress {
    MultiProgress::with_draw_target(if show {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    })
}

/// Whether stdout is not a terminal (a file or a pipe): commands then print
/// plain progress lines instead of bars.
pub fn plain_output() -> bool {
    use std::io::IsTerminal;
    !std::io::stdout().is_terminal()
}
