//! The one progress-bar factory: a bar on a terminal, nothing when stderr is
//! piped or redirected.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};
use posebench::progress::Progress;

/// An indicatif bar behind the library's [`Progress`] trait.
pub struct Bar(ProgressBar);

/// A bar on stderr if it is a terminal, else a hidden one.
pub fn progress_bar() -> Bar {
    if !std::io::stderr().is_terminal() {
        return Bar(ProgressBar::hidden());
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{msg:20} [{bar:40}] {pos}/{len} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    Bar(bar)
}

impl Progress for Bar {
    fn begin(&self, what: &str, total: u64) {
        self.0.reset();
        self.0.set_length(total);
        self.0.set_message(what.to_string());
    }

    fn advance(&self, n: u64) {
        self.0.inc(n);
    }

    fn end(&self) {
        self.0.finish_and_clear();
    }
}
