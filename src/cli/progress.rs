//! The one progress-bar factory: a bar on a terminal, nothing when stderr is
//! piped or redirected.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use posebench::progress::Progress;

/// An indicatif bar behind the library's [`Progress`] trait: drawn on a
/// terminal once work with at least one unit begins, never empty.
pub struct Bar {
    bar: ProgressBar,
    terminal: bool,
}

/// A bar on stderr if it is a terminal, else a hidden one.
pub fn progress_bar() -> Bar {
    let bar = ProgressBar::hidden();
    bar.set_style(
        ProgressStyle::with_template("{msg:20} [{bar:40}] {pos}/{len} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    Bar {
        bar,
        terminal: std::io::stderr().is_terminal(),
    }
}

impl Progress for Bar {
    fn begin(&self, what: &str, total: u64) {
        self.bar.reset();
        self.bar.set_length(total);
        self.bar.set_message(what.to_string());
        self.bar.set_draw_target(if self.terminal && total > 0 {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        });
    }

    fn advance(&self, n: u64) {
        self.bar.inc(n);
    }

    fn end(&self) {
        self.bar.finish_and_clear();
        self.bar.set_draw_target(ProgressDrawTarget::hidden());
    }
}
