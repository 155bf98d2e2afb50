//! Model backends: where the poses that run-eval scores come from.
//!
//! A backend is named on the command line as `KIND:ARGUMENT`. Available:
//! - `poses:FILE.csv`: saved estimates of any method, as a BOP results CSV.

use std::path::PathBuf;

use crate::error::{Error, Result};

/// A parsed backend specification.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BackendSpec {
    /// Saved estimates in a BOP results CSV.
    Poses(PathBuf),
}

impl BackendSpec {
    /// Parses `KIND:ARGUMENT`.
    pub fn parse(spec: &str) -> Result<Self> {
        match spec.split_once(':') {
            Some(("poses", file)) if !file.is_empty() => {
                Ok(BackendSpec::Poses(PathBuf::from(file)))
            }
            Some(("poses", _)) => Err(Error::Config(
                "backend 'poses:' needs a file: poses:FILE.csv".to_string(),
            )),
            _ => Err(Error::Config(format!(
                "unknown backend '{spec}' (available: poses:FILE.csv)"
            ))),
        }
    }

    /// A short description for outputs.
    pub fn describe(&self) -> String {
        match self {
            BackendSpec::Poses(path) => format!("poses:{}", path.display()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_backend_takes_a_file_and_others_are_refused() {
        assert_eq!(
            BackendSpec::parse("poses:a/b.csv").unwrap(),
            BackendSpec::Poses("a/b.csv".into())
        );
        assert!(
            BackendSpec::parse("poses:")
                .unwrap_err()
                .to_string()
                .contains("needs a file")
        );
        assert!(
            BackendSpec::parse("onnx:m.onnx")
                .unwrap_err()
                .to_string()
                .contains("unknown backend")
        );
    }
}
