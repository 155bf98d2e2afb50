//! The records of a detection run (the BOP'24 task): its `summary.json`
//! ([`DetectionSummary`], `"task": "detection"`) and `detections.csv`
//! ([`DetectionRow`]: one row per evaluated estimate and ground truth of
//! its object). A localization run's `summary.json` has no `task`.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::format_number;
use super::summary::check_format_version;
use super::summary::{DatasetSummary, ModelSummary, PipelineSummary, PosesFile};
use crate::error::{Error, Result};

/// The per-estimate table of a detection run.
pub const DETECTIONS_FILE: &str = "detections.csv";

/// The `task` of a detection run's `summary.json`.
pub const DETECTION_TASK: &str = "detection";

/// `summary.json` of a detection run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionSummary {
    /// The format of the run directory ([`super::FORMAT_VERSION`]).
    pub format_version: u32,
    /// `detection`.
    pub task: String,
    /// The program that wrote it.
    pub tool: String,
    /// The protocol (`bop`).
    pub protocol: String,
    /// The dataset.
    pub dataset: DatasetSummary,
    /// The backend as outputs name it.
    pub backend: String,
    /// The results file scored.
    pub poses_file: Option<PosesFile>,
    /// The target file whose images were scored (`test_targets_bop24.json`,
    /// or the BOP'19 targets where the dataset has no BOP'24 file).
    pub targets_file: String,
    /// Images scored.
    pub images: usize,
    /// Estimates read.
    pub estimates: usize,
    /// Estimates dropped beyond the per-image limit.
    pub estimates_dropped: usize,
    /// The per-image limit.
    pub max_estimates_per_image: usize,
    /// Estimates evaluated (of an object the image shows).
    pub evaluated: usize,
    /// The visible fraction below which a ground truth is no target.
    pub visib_gt_min: f64,
    /// Targets (ground truths visible enough) per object.
    pub per_object_targets: BTreeMap<u32, usize>,
    /// The scores.
    pub detection: DetectionScoresSummary,
    /// The models scored with.
    pub models: BTreeMap<u32, ModelSummary>,
    /// The method's settings and counts, when its pipeline made the
    /// estimates (one per target instance, as for localization).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipeline: Option<PipelineSummary>,
    /// Warnings about likely wrong results.
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// The BOP'24 scores under the toolkit's key names (`scores_bop24.json`),
/// with each error's average precisions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionScoresSummary {
    /// The mean of the MSSD and MSPD mAPs.
    #[serde(rename = "bop24_mAP")]
    pub bop24_map: f64,
    /// MSSD mAP (0.05 to 0.5 of the diameter).
    #[serde(rename = "bop24_mAP_mssd")]
    pub bop24_map_mssd: f64,
    /// MSPD mAP.
    #[serde(rename = "bop24_mAP_mspd")]
    pub bop24_map_mspd: f64,
    /// MSSD mAP at 2 to 20 mm.
    #[serde(rename = "bop24_mAP_mssd_mm")]
    pub bop24_map_mssd_mm: f64,
    /// The MSSD mAP.
    #[serde(rename = "bop25_mAP")]
    pub bop25_map: f64,
    /// The MSSD mAP at 2 to 20 mm.
    #[serde(rename = "bop25_mAP_mm")]
    pub bop25_map_mm: f64,
    /// Seconds per image, `-1` where the file does not give every time.
    pub bop24_average_time_per_image: f64,
    /// Per error (`mssd`, `mssd_mm`, `mspd`).
    pub errors: BTreeMap<String, ErrorSummary>,
}

/// One error's average precisions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorSummary {
    /// The thresholds' unit.
    pub unit: String,
    /// The thresholds.
    pub thresholds: Vec<f64>,
    /// Mean over objects with targets.
    #[serde(rename = "mAP")]
    pub map: f64,
    /// Per object: its average precision (mean over thresholds) and, per
    /// threshold, its curve's end.
    pub per_object: BTreeMap<u32, ObjectSummary>,
}

/// One object's average precision for one error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectSummary {
    /// Mean over the thresholds.
    #[serde(rename = "AP")]
    pub ap: f64,
    /// The precision-recall curve: at each recall 0, 0.01, ..., 1, the
    /// interpolated precision averaged over the thresholds (its mean is
    /// `AP`).
    #[serde(default)]
    pub precision_at_recall: Vec<f64>,
    /// Per threshold, in order.
    pub per_threshold: Vec<ThresholdSummary>,
}

/// One object's precision and recall at one threshold, over all estimates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdSummary {
    /// Average precision.
    #[serde(rename = "AP")]
    pub ap: f64,
    /// Precision.
    pub precision: f64,
    /// Recall.
    pub recall: f64,
    /// True positives.
    pub true_positives: usize,
    /// False positives.
    pub false_positives: usize,
}

impl DetectionSummary {
    /// The summary as `summary.json` holds it.
    pub fn to_json(&self) -> Result<Vec<u8>> {
        let mut bytes = serde_json::to_vec_pretty(self)
            .map_err(|e| Error::Internal(format!("cannot serialize the summary: {e}")))?;
        bytes.push(b'\n');
        Ok(bytes)
    }
}

/// The header of `detections.csv`.
pub fn detections_header() -> String {
    "scene_id,im_id,obj_id,gt_id,line,score,visib_fract,diameter_mm,mssd_mm,mspd_px,re_deg,\
     te_mm,matched_mssd,matched_mssd_mm,matched_mspd\n"
        .to_string()
}

/// One evaluated estimate against one ground truth of its object.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectionRow {
    /// Scene, image and object ids.
    pub ids: (u32, u32, u32),
    /// The ground truth.
    pub gt_id: usize,
    /// Line of the results file.
    pub line: u64,
    /// The estimate's score.
    pub score: f64,
    /// The ground truth's visible fraction.
    pub visib_fract: Option<f64>,
    /// The object's diameter (mm).
    pub diameter_mm: f64,
    /// MSSD (mm).
    pub mssd_mm: f64,
    /// MSPD (px).
    pub mspd_px: f64,
    /// Rotation error (deg).
    pub re_deg: f64,
    /// Translation error (mm).
    pub te_mm: f64,
    /// At how many thresholds of MSSD, MSSD in mm and MSPD the estimate is
    /// matched to this ground truth.
    pub matched: [usize; 3],
}

impl DetectionRow {
    /// Appends the row's line to a `detections.csv`.
    pub fn write(&self, out: &mut String) {
        let f = |v: f64| format_number(Some(v));
        // Writing to a String cannot fail.
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.ids.0,
            self.ids.1,
            self.ids.2,
            self.gt_id,
            self.line,
            f(self.score),
            format_number(self.visib_fract),
            f(self.diameter_mm),
            f(self.mssd_mm),
            f(self.mspd_px),
            f(self.re_deg),
            f(self.te_mm),
            self.matched[0],
            self.matched[1],
            self.matched[2]
        );
    }
}

/// Whether the `summary.json` bytes are a detection run's.
pub fn is_detection_summary(bytes: &[u8]) -> bool {
    #[derive(Deserialize)]
    struct Task {
        #[serde(default)]
        task: Option<String>,
    }
    serde_json::from_slice::<Task>(bytes).is_ok_and(|t| t.task.as_deref() == Some(DETECTION_TASK))
}

/// Reads the `summary.json` of a detection run (`path` names it in
/// errors), refusing a newer format or a localization run.
pub fn parse_detection_summary(path: &Path, bytes: &[u8]) -> Result<DetectionSummary> {
    if !is_detection_summary(bytes) {
        return Err(Error::data(path, "is not the summary of a detection run"));
    }
    let summary: DetectionSummary = serde_json::from_slice(bytes)
        .map_err(|e| Error::data(path, format!("{e} (is this a posebench detection run?)")))?;
    check_format_version(path, summary.format_version)?;
    Ok(summary)
}
