//! Errors of the library. Every error that comes from a file names the file,
//! and where it can, the line or key inside it.

use std::path::{Path, PathBuf};

/// Result type of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// An error of the library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file or folder could not be read or written.
    #[error("{action} {}", path.display())]
    Io {
        /// What was being done ("cannot read", "cannot write", ...).
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is malformed or inconsistent.
    #[error("{}: {message}", path.display())]
    Data {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line or key where known.
        message: String,
    },
    /// A setting or argument is not usable (not tied to one file).
    #[error("{0}")]
    Config(String),
    /// A setting's value is out of range. `setting` is the library's name
    /// for it ("points", "theta"); the command line shows its flag instead.
    #[error("{setting} {value} {problem}")]
    Setting {
        /// The setting's name.
        setting: &'static str,
        /// Its value, as given.
        value: String,
        /// What is wrong with it ("must be at least 1").
        problem: String,
    },
    /// Something posebench cannot decide by itself: the setting `setting`
    /// decides it (the command line names its flag).
    #[error("{message} (set the {setting}: {remedy})")]
    NeedsSetting {
        /// What could not be decided or done.
        message: String,
        /// The setting that decides it.
        setting: &'static str,
        /// What to set it to, or what setting it does.
        remedy: String,
    },
    /// A journal describes another run than the one asked to continue or
    /// merge with it.
    #[error("{}: cannot resume: the run there has {difference}", path.display())]
    OtherRun {
        /// The journal.
        path: PathBuf,
        /// The first setting that differs, in words.
        difference: String,
    },
    /// A shard of a sharded run has not computed all of its blocks.
    #[error("{}: shard {shard} is incomplete ({done} of its {owned} blocks)", path.display())]
    IncompleteShard {
        /// The shard's journal.
        path: PathBuf,
        /// The shard, `I/N`.
        shard: String,
        /// Blocks it completed.
        done: usize,
        /// Blocks it owns.
        owned: usize,
    },
    /// An invariant of posebench itself failed: a bug, not bad input.
    #[error("internal error: {0}")]
    Internal(String),
}

impl Error {
    /// A malformed-content error for `path`.
    pub fn data(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::Data {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }

    /// An out-of-range error for the setting `setting` of value `value`.
    pub fn setting(
        setting: &'static str,
        value: impl std::fmt::Display,
        problem: impl Into<String>,
    ) -> Self {
        Error::Setting {
            setting,
            value: value.to_string(),
            problem: problem.into(),
        }
    }

    /// The error of a name that is none of `valid` (the `setting`'s
    /// names, `what` in the plural: "protocols"), listing them.
    pub fn unknown_name(setting: &'static str, value: &str, what: &str, valid: &[&str]) -> Self {
        Error::setting(
            setting,
            format!("'{value}'"),
            format!("is unknown: the {what} are {}", valid.join(", ")),
        )
    }

    /// A read error for `path`.
    pub fn read(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            action: "cannot read",
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// A write error for `path`.
    pub fn write(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            action: "cannot write",
            path: path.as_ref().to_path_buf(),
            source,
        }
    }
}

/// Reads a whole file, naming it in the error.
pub fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::read(path, e))
}

/// Reads a whole UTF-8 text file, naming it in the error.
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = read_file(path)?;
    String::from_utf8(bytes).map_err(|e| Error::data(path, format!("not UTF-8 text ({e})")))
}
