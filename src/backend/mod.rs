//! Model backends: where the poses that run-eval scores come from.
//!
//! A backend is named on the command line as `KIND[:ARGUMENT]`:
//! - `poses:FILE.csv`: saved estimates of any method, as a BOP results CSV;
//!   they are scored as they are.
//! - `oracle[:sigma_deg=S,outliers=F,seed=N]`: the ground-truth unit vectors
//!   with angular noise and outliers (`oracle`), run through the method's
//!   voting and pose fitting; the tool for ablations of the voting.
//! - `onnx:MODEL.onnx`: a network run through ONNX Runtime ([`onnx`]), whose
//!   vectors go through the same voting and pose fitting.
//!
//! The last two are [`DirectionModel`]s: the plug point of the method's
//! pipeline ([`crate::pipeline`]).

pub mod onnx;
pub(crate) mod oracle;

use std::path::PathBuf;

use crate::error::{Error, Result};
use crate::observation::Observation;

pub use oracle::{Oracle, OracleSettings};

/// A parsed backend specification.
#[derive(Clone, Debug, PartialEq)]
pub enum BackendSpec {
    /// Saved estimates in a BOP results CSV.
    Poses(PathBuf),
    /// A direction model, run through the method's pipeline.
    Model(ModelSpec),
}

/// A [`DirectionModel`] named on the command line.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelSpec {
    /// Ground-truth vectors with noise.
    Oracle(OracleSettings),
    /// A network in an ONNX file.
    Onnx(PathBuf),
}

/// The backends, for messages.
const AVAILABLE: &str = "poses:FILE.csv, oracle[:sigma_deg=S,outliers=F,seed=N], onnx:MODEL.onnx";

impl BackendSpec {
    /// Parses `KIND[:ARGUMENT]`.
    pub fn parse(spec: &str) -> Result<Self> {
        let (kind, argument) = spec.split_once(':').unwrap_or((spec, ""));
        let needs_file = |example: &str| {
            Error::Config(format!("backend '{kind}:' needs a file: {kind}:{example}"))
        };
        match kind {
            "poses" if argument.is_empty() => Err(needs_file("FILE.csv")),
            "poses" => Ok(BackendSpec::Poses(PathBuf::from(argument))),
            "onnx" if argument.is_empty() => Err(needs_file("MODEL.onnx")),
            "onnx" => Ok(BackendSpec::Model(ModelSpec::Onnx(PathBuf::from(argument)))),
            "oracle" => Ok(BackendSpec::Model(ModelSpec::Oracle(
                OracleSettings::parse(argument)?,
            ))),
            _ => {
                // A bare file: say how to name it.
                let hint = if spec.ends_with(".csv") {
                    format!("; a results file is poses:{spec}")
                } else if spec.ends_with(".onnx") {
                    format!("; a network is onnx:{spec}")
                } else {
                    String::new()
                };
                Err(Error::Config(format!(
                    "unknown backend '{spec}' (available: {AVAILABLE}{hint})"
                )))
            }
        }
    }
}

impl ModelSpec {
    /// The model as outputs name it (`oracle:...`, `onnx:FILE`).
    pub fn describe(&self) -> String {
        match self {
            ModelSpec::Oracle(settings) => settings.describe(),
            ModelSpec::Onnx(path) => format!("onnx:{}", path.display()),
        }
    }
}

/// Unit vectors from each sampled point to each keypoint, for a batch of
/// instances: the plug point of the method.
///
/// For an instance of N points and K + 1 keypoints the answer holds
/// `N * (K + 1)` vectors, point-major (`[n * (K + 1) + k]`), in the camera
/// frame, each pointing from the point towards the keypoint. Vectors need
/// not be exactly unit (the voting normalises them); a zero or non-finite
/// vector is ignored by the voting.
pub trait DirectionModel: Send + Sync {
    /// Keypoints per object, the centre included (K + 1).
    fn keypoint_count(&self) -> usize;
    /// The RGB crop the model reads, `(height, width)`, or `None` if it
    /// reads no colour at all (then the RGB images are not decoded, and
    /// the observations have no colours).
    fn crop_size(&self) -> Option<(usize, usize)>;
    /// Instances per call that give the best throughput.
    fn batch_size(&self) -> usize;
    /// The vectors of each instance of `batch`, in order.
    fn predict(&self, batch: &[&Observation]) -> Result<Vec<Vec<[f32; 3]>>>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_backend_parses_and_unknown_ones_are_refused() {
        assert_eq!(
            BackendSpec::parse("poses:a/b.csv").unwrap(),
            BackendSpec::Poses("a/b.csv".into())
        );
        assert_eq!(
            BackendSpec::parse("onnx:m.onnx").unwrap(),
            BackendSpec::Model(ModelSpec::Onnx("m.onnx".into()))
        );
        assert_eq!(
            BackendSpec::parse("oracle").unwrap(),
            BackendSpec::Model(ModelSpec::Oracle(OracleSettings::default()))
        );
        for (spec, message) in [
            ("poses:", "needs a file"),
            ("onnx:", "needs a file"),
            ("pvnet:x", "unknown backend"),
            ("est.csv", "a results file is poses:est.csv"),
            ("net.onnx", "a network is onnx:net.onnx"),
            ("oracle:sigma=2", "unknown oracle setting 'sigma'"),
            ("oracle:outliers=1.5", "between 0 and 1"),
        ] {
            let e = BackendSpec::parse(spec).unwrap_err().to_string();
            assert!(e.contains(message), "{spec}: {e}");
        }
    }
}
