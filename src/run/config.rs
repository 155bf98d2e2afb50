//! [`RunConfig`]: a validated, serialisable description of a run. It holds
//! every setting that decides a run's results, and nothing else (where the
//! run is written, whether it resumes, which shard it computes are not part
//! of it), so two runs with equal configs and inputs give equal results.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::backend::ModelSpec;
use crate::backend::onnx::DEFAULT_BATCH;
use crate::backend::onnx::tuned_voting;
use crate::dataset::{DatasetKind, TargetSet};
use crate::error::{Error, Result};
use crate::pipeline::Refiner;
use crate::pipeline::voting::{
    DEFAULT_CONFIDENCE, DEFAULT_HYPOTHESES, DEFAULT_THETA, VotingSettings,
};
use crate::prepare::samples::DEFAULT_POINT_COUNT;
use crate::protocol::{MissRule, Protocol};

/// Everything that decides a run's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Dataset folder: BOP (`lm`, `lmo`) or DenseFusion's `Linemod_preprocessed`.
    pub dataset: PathBuf,
    /// Evaluation protocol.
    #[serde(with = "protocol_name")]
    pub protocol: Protocol,
    /// Dataset kind (decides the symmetric objects); `None`: inferred from
    /// the dataset folder.
    #[serde(with = "kind_name")]
    pub dataset_kind: Option<DatasetKind>,
    /// Seed of every random draw: the protocol's vertices, the pipeline's
    /// point sampling and voting.
    pub seed: u64,
    /// Only these scenes; empty: all.
    pub scenes: Vec<u32>,
    /// The target set; `None`: the protocol's reference set (the dataset's
    /// own where its layout lacks that one, with a note).
    #[serde(default)]
    pub targets: Option<TargetSet>,
    /// What a target without an estimate counts as; `None`: the protocol's rule.
    #[serde(default)]
    pub misses: Option<MissRule>,
    /// Meshes in PVNet's layout (`DIR/NAME/NAME.ply`, metres) to score with
    /// instead of the protocol's model set; `None`: the dataset's.
    #[serde(default)]
    pub models: Option<PathBuf>,
    /// Where the poses come from.
    pub backend: Backend,
}

/// Where a run's poses come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Backend {
    /// Saved estimates of any method, a BOP results CSV, scored as they are.
    Poses {
        /// The results file.
        file: PathBuf,
    },
    /// The paper's method: a direction model through voting, pose fitting
    /// and refinement.
    Method(Box<MethodConfig>),
}

/// The method's settings: its direction model and every stage after it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodConfig {
    /// The direction model.
    pub model: ModelSpec,
    /// Points sampled per instance (the paper's N).
    pub points: usize,
    /// The voting; its theta and refinement, where not given, are the
    /// network's own ([`VotingConfig::resolve`]).
    pub voting: VotingConfig,
    /// Refiners applied after the pose fit, in order.
    pub refiners: Vec<Refiner>,
    /// Predicted masks (`DIR/{scene_id:06}/{im_id:06}_{obj_id:06}.png`, or
    /// DenseFusion's `segnet_results` layout, [`crate::pipeline::MaskSource::predicted`]);
    /// `None`: the dataset's visible masks.
    pub masks: Option<PathBuf>,
    /// Keypoints file; `None`: 8 farthest-point keypoints and the centre of
    /// each `models/` mesh.
    pub keypoints: Option<PathBuf>,
    /// Instances per network call.
    pub batch_size: usize,
    /// Write -1 (unknown) in the time column of `poses.csv`, so that reruns
    /// give byte-identical files.
    pub omit_times: bool,
}

impl MethodConfig {
    /// Points sampled per instance by default (the paper's N).
    pub const DEFAULT_POINTS: usize = DEFAULT_POINT_COUNT;
    /// The most voting hypotheses per keypoint by default (the paper's M).
    pub const DEFAULT_HYPOTHESES: usize = DEFAULT_HYPOTHESES;
    /// The RANSAC confidence of the voting's early stop by default.
    pub const DEFAULT_CONFIDENCE: f64 = DEFAULT_CONFIDENCE;
    /// Instances per network call by default.
    pub const DEFAULT_BATCH_SIZE: usize = DEFAULT_BATCH;

    /// The method's defaults for `model`.
    pub fn new(model: ModelSpec) -> Self {
        MethodConfig {
            model,
            points: DEFAULT_POINT_COUNT,
            voting: VotingConfig::default(),
            refiners: Vec::new(),
            masks: None,
            keypoints: None,
            batch_size: DEFAULT_BATCH,
            omit_times: false,
        }
    }
}

/// The voting settings of a run: the paper's RANSAC voting, with the vote
/// threshold and the keypoint refinement left to the network where they are
/// not given.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VotingConfig {
    /// The most hypotheses drawn per keypoint (the paper's M).
    pub hypotheses: usize,
    /// Cosine threshold of a vote (the paper's theta); `None`: the one the
    /// network records in its metadata (`posebench.voting`), else
    /// [`DEFAULT_THETA`] (the paper's 0.999).
    pub theta: Option<f64>,
    /// RANSAC confidence of the early stop; 1 draws all `hypotheses`.
    pub confidence: f64,
    /// Re-fit each voted keypoint over its voters; `None`: as the network's
    /// metadata records, else not.
    pub refine: Option<bool>,
}

impl Default for VotingConfig {
    fn default() -> Self {
        VotingConfig {
            hypotheses: DEFAULT_HYPOTHESES,
            theta: None,
            confidence: DEFAULT_CONFIDENCE,
            refine: None,
        }
    }
}

impl VotingConfig {
    /// The settings the run votes with: those given, and for those left
    /// open the network's recorded ones (for an ONNX model that records
    /// them), else the paper's. Every way of running posebench (the
    /// library, the command line, the Python package) resolves them here,
    /// so one network and one config give one result.
    pub fn resolve(&self, model: &ModelSpec) -> Result<VotingSettings> {
        let tuned = match model {
            ModelSpec::Onnx(path) if self.theta.is_none() || self.refine.is_none() => {
                tuned_voting(path)?
            }
            _ => None,
        };
        Ok(VotingSettings {
            hypotheses: self.hypotheses,
            theta: self
                .theta
                .or(tuned.map(|t| t.theta))
                .unwrap_or(DEFAULT_THETA),
            confidence: self.confidence,
            refine: self.refine.or(tuned.map(|t| t.refine)).unwrap_or(false),
        })
    }
}

impl RunConfig {
    /// A run of `backend` on `dataset` under the `bop` protocol, seed 0,
    /// every scene, the protocol's targets and miss rule.
    pub fn new(dataset: impl Into<PathBuf>, backend: Backend) -> Self {
        RunConfig {
            dataset: dataset.into(),
            protocol: Protocol::BOP,
            dataset_kind: None,
            seed: 0,
            scenes: Vec::new(),
            targets: None,
            misses: None,
            models: None,
            backend,
        }
    }

    /// Checks every setting that can be checked without reading a file.
    pub fn validate(&self) -> Result<()> {
        let Backend::Method(m) = &self.backend else {
            return Ok(());
        };
        let at_least_one = |setting: &'static str, value: usize| {
            if value == 0 {
                Err(Error::setting(setting, value, "must be at least 1"))
            } else {
                Ok(())
            }
        };
        at_least_one("points", m.points)?;
        at_least_one("hypotheses", m.voting.hypotheses)?;
        at_least_one("batch size", m.batch_size)?;
        if let Some(theta) = m.voting.theta
            && !(-1.0..=1.0).contains(&theta)
        {
            return Err(Error::setting(
                "theta",
                theta,
                "is not a cosine (between -1 and 1)",
            ));
        }
        let confidence = m.voting.confidence;
        if !(confidence > 0.0 && confidence <= 1.0) {
            return Err(Error::setting(
                "RANSAC confidence",
                confidence,
                "is not in (0, 1]",
            ));
        }
        Ok(())
    }

    /// The run's settings as a JSON object: the config, and the SHA-256 of
    /// the files it reads but the dataset (the results file or network, the
    /// keypoints) under `input_sha256`, so that a changed input is never
    /// mixed into a resumed or merged run.
    pub fn fingerprint(&self) -> Result<String> {
        let mut value = serde_json::to_value(self)
            .map_err(|e| Error::Internal(format!("cannot record the run's config: {e}")))?;
        let mut inputs = serde_json::Map::new();
        let (backend_file, keypoints) = match &self.backend {
            Backend::Poses { file } => (Some(file.as_path()), None),
            Backend::Method(m) => (
                match &m.model {
                    ModelSpec::Onnx(path) => Some(path.as_path()),
                    ModelSpec::Oracle(_) => None,
                },
                m.keypoints.as_deref(),
            ),
        };
        for (name, path) in [("backend", backend_file), ("keypoints", keypoints)] {
            if let Some(path) = path {
                inputs.insert(name.to_string(), sha256_of(path)?.into());
            }
        }
        value["input_sha256"] = inputs.into();
        Ok(value.to_string())
    }

    /// The config recorded in a [`RunConfig::fingerprint`] (`source` names
    /// the file it comes from in errors).
    pub fn from_fingerprint(fingerprint: &str, source: &Path) -> Result<Self> {
        let mut value: serde_json::Value = serde_json::from_str(fingerprint)
            .map_err(|e| Error::data(source, format!("the run's config is malformed: {e}")))?;
        if let Some(map) = value.as_object_mut() {
            map.remove("input_sha256");
        }
        serde_json::from_value(value)
            .map_err(|e| Error::data(source, format!("the run's config is unreadable: {e}")))
    }
}

/// The SHA-256 of a file, in hex.
fn sha256_of(path: &Path) -> Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let mut file = std::fs::File::open(path).map_err(|e| Error::read(path, e))?;
    let mut hasher = sha2::Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buffer).map_err(|e| Error::read(path, e))?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

/// Serde of a protocol by its name.
mod protocol_name {
    use crate::protocol::Protocol;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &Protocol, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(p.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Protocol, D::Error> {
        let name = String::deserialize(d)?;
        Protocol::parse(&name).map_err(serde::de::Error::custom)
    }
}

/// Serde of an optional dataset kind by its name.
mod kind_name {
    use crate::dataset::DatasetKind;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(k: &Option<DatasetKind>, s: S) -> Result<S::Ok, S::Error> {
        match k {
            Some(k) => s.serialize_some(k.name()),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<DatasetKind>, D::Error> {
        Option::<String>::deserialize(d)?
            .map(|name| DatasetKind::parse(&name).map_err(serde::de::Error::custom))
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::OracleSettings;

    fn method_config() -> RunConfig {
        let mut method = MethodConfig::new(ModelSpec::Oracle(OracleSettings {
            sigma_deg: 2.0,
            outliers: 0.1,
            seed: 3,
        }));
        method.refiners.push(Refiner::Icp(Default::default()));
        RunConfig {
            dataset_kind: Some(DatasetKind::LMO),
            scenes: vec![2],
            ..RunConfig::new("data/synth", Backend::Method(Box::new(method)))
        }
    }

    #[test]
    fn a_config_survives_its_fingerprint() {
        let config = method_config();
        let fingerprint = config.fingerprint().unwrap();
        assert_eq!(
            RunConfig::from_fingerprint(&fingerprint, Path::new("j")).unwrap(),
            config
        );
        let poses = RunConfig::new(
            "d",
            Backend::Poses {
                file: "no/such/file.csv".into(),
            },
        );
        let e = poses.fingerprint().unwrap_err().to_string();
        assert!(e.contains("no/such/file.csv"), "{e}");
    }

    #[test]
    fn settings_out_of_range_are_refused_by_name_and_value() {
        let mut config = method_config();
        assert!(config.validate().is_ok());
        if let Backend::Method(m) = &mut config.backend {
            m.voting.theta = Some(2.0);
        }
        let e = config.validate().unwrap_err();
        assert_eq!(e.to_string(), "theta 2 is not a cosine (between -1 and 1)");
        if let Backend::Method(m) = &mut config.backend {
            m.voting.theta = Some(0.9);
            m.points = 0;
        }
        assert_eq!(
            config.validate().unwrap_err().to_string(),
            "points 0 must be at least 1"
        );
    }

    #[test]
    fn unknown_fields_are_refused() {
        let mut value = serde_json::to_value(method_config()).unwrap();
        value["colour"] = 1.into();
        assert!(serde_json::from_value::<RunConfig>(value).is_err());
    }
}
