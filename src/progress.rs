//! Progress reporting, as a trait so that the library stays free of any
//! terminal code (the command line plugs in a progress bar).

/// Receives progress of long work. Called from several threads at once.
pub trait Progress: Sync {
    /// Work of `total` units named `what` begins.
    fn begin(&self, what: &str, total: u64);
    /// `n` more units are done.
    fn advance(&self, n: u64);
    /// The work is finished.
    fn end(&self);
}

/// Progress that shows nothing.
pub struct Silent;

impl Progress for Silent {
    fn begin(&self, _what: &str, _total: u64) {}
    fn advance(&self, _n: u64) {}
    fn end(&self) {}
}
