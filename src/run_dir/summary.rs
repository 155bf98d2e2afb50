//! `summary.json`: the protocol, the dataset, the counts, every recall and
//! average recall of the run, its models and the method's settings.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer, Serialize};

use super::{FORMAT_VERSION, POSES_FILE};
use crate::error::{Error, Result, read_file};
use crate::evaluation::CRITERIA;
use crate::protocol::ProtocolSummary;

/// A run's `summary.json`. Read back, what a run of an older posebench
/// does not state is empty, but for the fields every run has: the
/// protocol and its settings, the dataset's kind and scenes, the counts
/// per object and the ADD(-S) curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The run-directory format ([`FORMAT_VERSION`]; 1 where not stated).
    #[serde(default = "unversioned")]
    pub format_version: u32,
    /// The posebench that wrote it (`posebench 0.1.0`).
    #[serde(default)]
    pub tool: String,
    /// The protocol's name.
    pub protocol: String,
    /// Every rule of the protocol that decides a score.
    pub protocol_settings: ProtocolSummary,
    /// The dataset scored on.
    pub dataset: DatasetSummary,
    /// Where the poses came from (`poses:FILE.csv`, `oracle:...`, `onnx:...`).
    #[serde(default)]
    pub backend: String,
    /// The BOP results file of the run's poses (absent in format 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poses_file: Option<PosesFile>,
    /// The shard (`I/N`) of a shard run: its scores are of its targets only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
    /// Estimates read.
    #[serde(default)]
    pub estimates: usize,
    /// Targets scored.
    #[serde(default)]
    pub targets: u64,
    /// Estimates evaluated.
    #[serde(default)]
    pub evaluated: usize,
    /// Targets without an estimate.
    #[serde(default)]
    pub missed: u64,
    /// Targets per object.
    pub per_object_targets: BTreeMap<u32, u64>,
    /// Targets without an estimate per object.
    pub per_object_missed: BTreeMap<u32, u64>,
    /// Of the missed, those left out of the denominator (the `left-out`
    /// miss rule); `targets` does not count them.
    #[serde(default)]
    pub left_out: u64,
    /// Those per object.
    #[serde(default)]
    pub per_object_left_out: BTreeMap<u32, u64>,
    /// One entry per criterion of [`CRITERIA`] that has its own, by name.
    #[serde(flatten)]
    pub criteria: CriteriaScores,
    /// The BOP'19 average recalls and their recall curves.
    #[serde(default)]
    pub bop19: Bop19Summary,
    /// ADD(-S) recall against the threshold (fraction of the diameter).
    pub ad_curve: Curve,
    /// The models scored with, per object.
    #[serde(default)]
    pub models: BTreeMap<u32, ModelSummary>,
    /// The method's settings and counts, when its pipeline made the poses.
    #[serde(default)]
    pub pipeline: Option<PipelineSummary>,
    /// Warnings about likely wrong results (units, unmatched estimates,
    /// rendered depth).
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// Where a run's poses are, as a BOP results file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PosesFile {
    /// The results file a run of saved poses scored, as it was given.
    ResultsFile(PathBuf),
    /// A file of the run directory (the method's `poses.csv`).
    InRunDirectory(String),
}

/// The format of a `summary.json` that states none.
fn unversioned() -> u32 {
    1
}

/// The dataset of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// The folder, as given.
    #[serde(default)]
    pub path: Option<String>,
    /// The layout (`bop`, `linemod_preprocessed`).
    #[serde(default)]
    pub format: String,
    /// The kind: a dataset of the catalogue (`lm`, `lmo`, `tless`, ...) or
    /// `custom`.
    pub kind: String,
    /// Where the symmetric objects of the BOP rule come from: the BOP
    /// toolkit's list for the kind, or a custom dataset's models info.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bop_symmetric_objects: Option<String>,
    /// The split (`test`, `train`).
    #[serde(default)]
    pub split: String,
    /// Where the depth comes from, when posebench made the dataset or its depth.
    #[serde(default)]
    pub depth: Option<String>,
    /// The command that made the dataset, when posebench made it.
    #[serde(default)]
    pub provenance: Option<String>,
    /// The dataset's own names of its objects (`posebench.json`), where it
    /// names them: compare-methods labels the rows with them.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub object_names: BTreeMap<u32, String>,
    /// The scenes whose targets were scored.
    pub scenes: Vec<u32>,
}

/// The score of one criterion: a recall (with its true positives) for a
/// binary criterion, a mean share or an area for another.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CriterionScore {
    /// The criterion in words, with its threshold.
    pub criterion: String,
    /// Per object.
    pub per_object: BTreeMap<u32, f64>,
    /// The mean over objects.
    #[serde(deserialize_with = "number_or_nan")]
    pub mean_object: f64,
    /// Over every target.
    #[serde(deserialize_with = "number_or_nan")]
    pub overall: f64,
    /// Targets matched by a correct estimate (binary criteria).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_positives: Option<u64>,
}

/// The scores of the criteria, in [`CRITERIA`] order, by criterion name:
/// entries of `summary.json` itself.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CriteriaScores(pub Vec<(String, CriterionScore)>);

impl CriteriaScores {
    /// The score of the criterion `name`.
    pub fn get(&self, name: &str) -> Option<&CriterionScore> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, s)| s)
    }
}

impl Serialize for CriteriaScores {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (name, score) in &self.0 {
            map.serialize_entry(name, score)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for CriteriaScores {
    /// The entries named after a criterion; the file's other entries are
    /// the summary's own fields.
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        let entries = BTreeMap::<String, serde_json::Value>::deserialize(deserializer)?;
        let mut scores = Vec::new();
        for criterion in CRITERIA {
            if let Some(value) = entries.get(criterion.name()) {
                let score = CriterionScore::deserialize(value)
                    .map_err(|e| serde::de::Error::custom(format!("{}: {e}", criterion.name())))?;
                scores.push((criterion.name().to_string(), score));
            }
        }
        Ok(CriteriaScores(scores))
    }
}

/// The BOP'19 scores.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Bop19Summary {
    /// AR_MSSD.
    #[serde(deserialize_with = "number_or_nan")]
    pub ar_mssd: f64,
    /// AR_MSPD.
    #[serde(deserialize_with = "number_or_nan")]
    pub ar_mspd: f64,
    /// AR_VSD, when the dataset has depth.
    pub ar_vsd: Option<f64>,
    /// The BOP'19 AR (mean of the three), when AR_VSD is there.
    pub ar: Option<f64>,
    /// VSD's misalignment tolerances (mm).
    pub vsd_taus: Vec<f64>,
    /// VSD's correctness thresholds.
    pub vsd_thresholds: Vec<f64>,
    /// VSD's recall per tau and threshold.
    pub vsd_recalls: Option<Vec<Vec<f64>>>,
    /// MSSD's thresholds (fractions of the diameter).
    pub mssd_thresholds: Vec<f64>,
    /// MSSD's recall at each.
    pub mssd_recalls: Vec<f64>,
    /// MSPD's thresholds (px).
    pub mspd_thresholds_px: Vec<f64>,
    /// MSPD's recall at each.
    pub mspd_recalls: Vec<f64>,
}

/// A recall curve against a threshold.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Curve {
    /// The thresholds.
    pub thresholds: Vec<f64>,
    /// The recall at each, per object.
    pub per_object: BTreeMap<u32, Vec<f64>>,
    /// The mean over objects at each.
    pub mean_object: Vec<f64>,
    /// Over every target at each.
    pub overall: Vec<f64>,
}

/// A model scored with.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ModelSummary {
    /// The mesh file.
    pub file: String,
    /// Its model set (`models`, `models_eval`).
    pub model_set: String,
    /// The diameter (mm) under the run's protocol (`None` where a run of an
    /// older posebench does not state it).
    pub diameter_mm: Option<f64>,
    /// The mesh's vertices.
    pub vertices: usize,
    /// The points scored with.
    pub points: usize,
    /// Whether ADD(-S) uses ADD-S for it.
    pub symmetric: bool,
    /// Its symmetry transformations (MSSD, MSPD).
    pub symmetry_transformations: usize,
}

/// The method's settings and counts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PipelineSummary {
    /// Points sampled per instance.
    pub points: usize,
    /// The seed.
    pub seed: u64,
    /// The most voting hypotheses per keypoint.
    pub hypotheses: usize,
    /// The vote threshold (a cosine).
    pub theta: f64,
    /// The RANSAC confidence of the early stop.
    pub ransac_confidence: f64,
    /// Whether each voted keypoint was re-fitted over its voters.
    pub vote_refine: bool,
    /// The refiners, in words.
    pub refine: String,
    /// ICP's mean iterations, when it ran.
    pub icp_mean_iterations: Option<f64>,
    /// The masks, in words.
    pub masks: String,
    /// Where the keypoints come from.
    pub keypoints: String,
    /// Instances the method saw.
    pub instances: usize,
    /// Instances it solved.
    pub solved: usize,
    /// Instances it failed.
    pub failed: usize,
}

/// A number that `serde_json` wrote as `null` because it was not one (NaN).
fn number_or_nan<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl Summary {
    /// The BOP results file of the run's poses, for the run directory
    /// `dir`: the results file a `poses:` run scored, else the `poses.csv`
    /// the method wrote. (A format-1 run names its results file in its
    /// backend only.)
    pub fn poses_file(&self, dir: &Path) -> PathBuf {
        match &self.poses_file {
            Some(PosesFile::ResultsFile(file)) => file.clone(),
            Some(PosesFile::InRunDirectory(name)) => dir.join(name),
            None => match self.backend.strip_prefix("poses:") {
                Some(file) => PathBuf::from(file),
                None => dir.join(POSES_FILE),
            },
        }
    }

    /// The JSON text, as written (pretty, with a final newline).
    pub fn to_json(&self) -> Result<Vec<u8>> {
        let mut bytes = serde_json::to_vec_pretty(self)
            .map_err(|e| Error::Internal(format!("cannot serialize the summary: {e}")))?;
        bytes.push(b'\n');
        Ok(bytes)
    }
}

/// Reads the `summary.json` at `path`.
pub fn read_summary(path: &Path) -> Result<Summary> {
    parse_summary(path, &read_file(path)?)
}

/// Refuses a run directory of a format newer than this posebench's
/// (`path` names its `summary.json`), naming both.
pub(super) fn check_format_version(path: &Path, format_version: u32) -> Result<()> {
    if format_version <= FORMAT_VERSION {
        return Ok(());
    }
    Err(Error::data(
        path,
        format!(
            "a run directory of format {format_version}, and this posebench ({}) reads \
             formats 1 to {FORMAT_VERSION}: score it with a newer posebench",
            env!("CARGO_PKG_VERSION")
        ),
    ))
}

/// Parses the bytes of a `summary.json` (`path` names it in errors),
/// refusing a format newer than this posebench's.
pub fn parse_summary(path: &Path, bytes: &[u8]) -> Result<Summary> {
    #[derive(Deserialize)]
    struct Version {
        #[serde(default = "unversioned")]
        format_version: u32,
    }
    let version: Version = serde_json::from_slice(bytes)
        .map_err(|e| Error::data(path, format!("malformed JSON: {e}")))?;
    check_format_version(path, version.format_version)?;
    if super::detection::is_detection_summary(bytes) {
        return Err(Error::data(
            path,
            "is a detection run (the BOP'24 task), and this reads localization runs only: \
             its scores are the detection object of the file",
        ));
    }
    serde_json::from_slice(bytes)
        .map_err(|e| Error::data(path, format!("{e} (is this a posebench run directory?)")))
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"{"protocol": "bop", "protocol_settings": {"targets": "bop19"},
        "dataset": {"kind": "lm", "scenes": [1]}, "per_object_targets": {"1": 5},
        "per_object_missed": {"1": 0}, "ad_curve": {},
        "ad": {"criterion": "ADD(-S)", "per_object": {"1": 0.8}, "mean_object": 0.8,
               "overall": 0.8, "true_positives": 4},
        "auc_ad": {"criterion": "AUC", "per_object": {"1": 0.5}, "mean_object": null, "overall": 0.5}}"#;

    #[test]
    fn a_summary_reads_back_as_written() {
        let summary = parse_summary(Path::new("s.json"), MINIMAL.as_bytes()).unwrap();
        assert_eq!(summary.format_version, 1);
        assert_eq!(summary.per_object_targets[&1], 5);
        assert_eq!(summary.criteria.get("ad").unwrap().true_positives, Some(4));
        assert!(summary.criteria.get("auc_ad").unwrap().mean_object.is_nan());
        assert_eq!(summary.protocol_settings.targets, "bop19");
        let written = Summary {
            format_version: FORMAT_VERSION,
            ..summary.clone()
        };
        let again = parse_summary(Path::new("s.json"), &written.to_json().unwrap()).unwrap();
        assert_eq!(again.criteria.0.len(), 2);
        assert_eq!(again.per_object_missed, summary.per_object_missed);
        assert_eq!(again.format_version, FORMAT_VERSION);
    }

    #[test]
    fn a_newer_format_is_refused_naming_both_versions() {
        let newer = MINIMAL.replacen('{', "{\"format_version\": 9, ", 1);
        let e = parse_summary(Path::new("run/summary.json"), newer.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("run/summary.json: a run directory of format 9")
                && e.contains("reads formats 1 to 2"),
            "{e}"
        );
        let e = parse_summary(Path::new("s.json"), b"{\"protocol\": \"bop\"}")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("missing field") && e.contains("posebench run directory"),
            "{e}"
        );
    }

    #[test]
    fn the_poses_file_is_a_field_and_format_1_names_it_in_its_backend() {
        let mut summary = parse_summary(Path::new("s.json"), MINIMAL.as_bytes()).unwrap();
        summary.backend = "poses:est/a.csv".into();
        assert_eq!(
            summary.poses_file(Path::new("run")),
            PathBuf::from("est/a.csv")
        );
        summary.backend = "oracle".into();
        assert_eq!(
            summary.poses_file(Path::new("run")),
            Path::new("run").join(POSES_FILE)
        );
        summary.format_version = 2;
        summary.poses_file = Some(PosesFile::ResultsFile("b.csv".into()));
        assert_eq!(summary.poses_file(Path::new("run")), PathBuf::from("b.csv"));
        summary.poses_file = Some(PosesFile::InRunDirectory(POSES_FILE.into()));
        assert_eq!(
            summary.poses_file(Path::new("run")),
            Path::new("run").join(POSES_FILE)
        );
        let json = String::from_utf8(summary.to_json().unwrap()).unwrap();
        assert!(
            json.contains(
                r#""poses_file": {
    "in_run_directory": "poses.csv"
  }"#
            ),
            "{json}"
        );
    }
}
