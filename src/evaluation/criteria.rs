//! The criteria that targets are scored by: the plug point of the
//! evaluation. Each criterion is declared once, here, as a [`Criterion`]:
//! its name, its label, what it measures, which per-pair errors it reads,
//! how each target is scored and how a set of targets is summed up.
//! `summary.json`, `targets.csv`, `compare-methods` (`--metric`, its tables
//! and its tests) and the evaluation iterate over [`CRITERIA`]; a new
//! criterion is a new type in this file and an entry in that list.
//!
//! The per-pair errors a criterion reads are those of [`ErrorSet`], which
//! the run's journal records: a criterion over the existing errors needs no
//! change anywhere else.

use super::errors::ErrorSet;
use super::scores::Scorer;
use crate::metrics::matching::{bop19_mspd_thresholds, bop19_mssd_thresholds};
use crate::metrics::numpy_sum;
use crate::protocol::{AucAccuracy, ProtocolSettings};

/// Threshold of the 2D projection error (px).
pub const PROJ_THRESHOLD: f64 = 5.0;
/// Thresholds of the 5 cm 5 deg criterion: rotation error (deg) and
/// translation error (mm). (The BOP toolkit's `rete` default of `[5, 5]`
/// compares millimetres with 5; the literature's criterion is 50 mm.)
pub const RETE_THRESHOLDS: [f64; 2] = [5.0, 50.0];
/// The image width that BOP'19's MSPD thresholds are stated for (px):
/// errors are scaled by `MSPD_REFERENCE_WIDTH / width` first.
pub const MSPD_REFERENCE_WIDTH: f64 = 640.0;
/// The largest error of the AUC accuracy curves (m): PoseCNN's and PVN3D's
/// 0.1 m on YCB-Video.
pub const AUC_MAX_ERROR_M: f64 = 0.1;

/// What one target's value under a criterion is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetValue {
    /// 1 when a correct estimate matches it, else 0: the right-or-wrong
    /// outcome that paired tests need.
    Outcome,
    /// The share (0 to 1) of a criterion's thresholds it is matched at.
    Share,
    /// The error (mm) of the estimate matched to it; infinite when none is.
    ErrorMm,
}

/// How the values of a set of targets make the set's score (0 to 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Aggregate {
    /// Their mean.
    Mean,
    /// The area under the accuracy curve of their errors (mm) from 0 to
    /// [`AUC_MAX_ERROR_M`], VOC-style, as PoseCNN's toolbox and PVN3D's
    /// `cal_auc` compute it, with the accuracy in the given precision
    /// ([`voc_auc`]).
    VocAuc(AucAccuracy),
}

impl Aggregate {
    /// The score of `values` (0 to 1; 0 for none).
    pub fn score(self, values: &[f64]) -> f64 {
        match self {
            Aggregate::Mean => values.iter().sum::<f64>() / values.len().max(1) as f64,
            Aggregate::VocAuc(accuracy) => voc_auc(values, accuracy),
        }
    }

    /// The score in percent of the values of all `parts` together (the
    /// mean as `100 * (sum of the parts' sums) / n`).
    pub fn percent_of_parts(self, parts: &[Vec<f64>]) -> f64 {
        match self {
            Aggregate::Mean => {
                let sum: f64 = parts.iter().map(|p| p.iter().sum::<f64>()).sum();
                let n: usize = parts.iter().map(Vec::len).sum();
                100.0 * sum / n.max(1) as f64
            }
            Aggregate::VocAuc(_) => self.percent(&parts.concat()),
        }
    }

    /// The score of `values` in percent (the mean as `100 sum / n`).
    pub fn percent(self, values: &[f64]) -> f64 {
        match self {
            Aggregate::Mean => 100.0 * values.iter().sum::<f64>() / values.len().max(1) as f64,
            Aggregate::VocAuc(accuracy) => 100.0 * voc_auc(values, accuracy),
        }
    }
}

/// A criterion targets are scored by.
pub trait Criterion: Sync {
    /// Its name in outputs and on the command line: a key of `summary.json`
    /// and a column of `targets.csv` (`ad`, `auc_adi`).
    fn name(&self) -> &'static str;
    /// Its label in tables (`ADD(-S)`).
    fn label(&self) -> &'static str;
    /// What it measures under `protocol`, with its thresholds, in words.
    fn description(&self, protocol: &ProtocolSettings) -> String;
    /// What a target's value is.
    fn target_value(&self) -> TargetValue;
    /// How the values of a set of targets make its score, under AUC rule
    /// `auc`.
    fn aggregate(&self, _auc: AucAccuracy) -> Aggregate {
        Aggregate::Mean
    }
    /// Whether it scores the protocol's symmetric objects differently
    /// (ADD-S instead of ADD), so that tables mark them.
    fn uses_symmetric_objects(&self) -> bool {
        false
    }
    /// Whether `summary.json` gives it a top-level entry (the BOP'19
    /// average recalls have theirs in its `bop19` block).
    fn in_summary(&self) -> bool {
        true
    }
    /// Every target's value, in the scorer's target order.
    fn target_values(&self, scorer: &Scorer) -> Vec<f64>;
    /// Whether every target is right or wrong (paired tests need that).
    fn is_binary(&self) -> bool {
        self.target_value() == TargetValue::Outcome
    }
    /// Whether a run directory of an older posebench may lack its column
    /// of `targets.csv` (the criteria added after the first run-directory
    /// format, and those that are no outcome); a run that lacks it cannot
    /// be compared by it.
    fn may_be_missing_from_older_runs(&self) -> bool {
        !self.is_binary()
    }
}

/// Every criterion, in output order.
pub static CRITERIA: &[&dyn Criterion] = &[
    &ADD_OR_ADDS,
    &ADD,
    &ADDS,
    &Projection,
    &Rete,
    &AR_MSSD,
    &AR_MSPD,
    &AUC_ADDS,
    &AUC_ADD_OR_ADDS,
    &ADDS_2CM,
];

/// The criterion named `name`.
pub fn criterion(name: &str) -> Option<&'static dyn Criterion> {
    CRITERIA.iter().copied().find(|c| c.name() == name)
}

/// A mean point distance below the protocol's fraction of the diameter:
/// ADD, ADD-S or ADD(-S).
pub struct PointDistance {
    name: &'static str,
    label: &'static str,
    /// The error (mm) of a pair.
    error: fn(&ErrorSet) -> f64,
    /// Whether the error is ADD-S for the protocol's symmetric objects.
    symmetric: bool,
}

/// ADD(-S) < 0.1 d: ADD-S for the protocol's symmetric objects, else ADD.
pub static ADD_OR_ADDS: PointDistance = PointDistance {
    name: "ad",
    label: "ADD(-S)",
    error: |e| e.ad,
    symmetric: true,
};
/// ADD < 0.1 d.
pub static ADD: PointDistance = PointDistance {
    name: "add",
    label: "ADD",
    error: |e| e.add,
    symmetric: false,
};
/// ADD-S < 0.1 d.
pub static ADDS: PointDistance = PointDistance {
    name: "adi",
    label: "ADD-S",
    error: |e| e.adds,
    symmetric: false,
};
/// 2D projection error < 5 px.
pub struct Projection;
/// Rotation error < 5 deg and translation error < 50 mm.
pub struct Rete;
/// A BOP'19 average recall, per target: the share of the error's
/// thresholds at which the target is matched.
pub struct ThresholdShare {
    name: &'static str,
    label: &'static str,
    /// The error, as BOP names it (`MSSD`).
    error_name: &'static str,
    /// The thresholds.
    thresholds: fn() -> Vec<f64>,
    /// The thresholds' unit, in words.
    unit: fn() -> String,
    /// The error of a pair, normalised as the thresholds are: from the
    /// pair's errors, the object's diameter (mm) and the image width (px).
    error: fn(&ErrorSet, f64, f64) -> f64,
}

/// BOP'19 average recall of MSSD, per target.
pub static AR_MSSD: ThresholdShare = ThresholdShare {
    name: "ar_mssd",
    label: "MSSD average recall",
    error_name: "MSSD",
    thresholds: bop19_mssd_thresholds,
    unit: || "x diameter".to_string(),
    error: |e, diameter, _| e.mssd / diameter,
};
/// BOP'19 average recall of MSPD, per target.
pub static AR_MSPD: ThresholdShare = ThresholdShare {
    name: "ar_mspd",
    label: "MSPD average recall",
    error_name: "MSPD",
    thresholds: bop19_mspd_thresholds,
    unit: || format!("px at {MSPD_REFERENCE_WIDTH} px width"),
    error: |e, _, width| MSPD_REFERENCE_WIDTH / width * e.mspd,
};
/// The area under the accuracy curve of a point distance up to 0.1 m.
pub struct AreaUnderCurve {
    name: &'static str,
    label: &'static str,
    /// The point distance whose errors make the curve.
    of: &'static PointDistance,
}

/// Area under the ADD-S accuracy curve up to 0.1 m.
pub static AUC_ADDS: AreaUnderCurve = AreaUnderCurve {
    name: "auc_adi",
    label: "ADD-S AUC",
    of: &ADDS,
};
/// Area under the ADD(-S) accuracy curve up to 0.1 m.
pub static AUC_ADD_OR_ADDS: AreaUnderCurve = AreaUnderCurve {
    name: "auc_ad",
    label: "ADD(-S) AUC",
    of: &ADD_OR_ADDS,
};

/// A point distance below a fixed distance, whatever the object's size.
pub struct DistanceBelow {
    name: &'static str,
    label: &'static str,
    /// The point distance.
    of: &'static PointDistance,
    /// The threshold (mm; strictly below it is correct).
    threshold_mm: f64,
}

/// ADD-S < 2 cm, which PoseCNN's YCB-Video evaluation reports beside the
/// AUCs.
pub static ADDS_2CM: DistanceBelow = DistanceBelow {
    name: "adi_2cm",
    label: "ADD-S < 2 cm",
    of: &ADDS,
    threshold_mm: 20.0,
};

/// A 0/1 outcome per target from a normalised error below a threshold.
fn outcomes(
    scorer: &Scorer,
    thresholds: &[f64],
    error: impl Fn(&ErrorSet, f64) -> [f64; 2],
) -> Vec<f64> {
    scorer
        .hits(thresholds, |e, model, _| error(e, model.diameter))
        .iter()
        .map(|h| f64::from(u8::from(h.hit)))
        .collect()
}

impl Criterion for PointDistance {
    fn name(&self) -> &'static str {
        self.name
    }
    fn label(&self) -> &'static str {
        self.label
    }
    fn description(&self, protocol: &ProtocolSettings) -> String {
        format!("error < {} x diameter", protocol.add_threshold)
    }
    fn target_value(&self) -> TargetValue {
        TargetValue::Outcome
    }
    fn uses_symmetric_objects(&self) -> bool {
        self.symmetric
    }
    fn target_values(&self, scorer: &Scorer) -> Vec<f64> {
        let error = self.error;
        outcomes(scorer, &[scorer.protocol().add_threshold], |e, diameter| {
            [error(e) / diameter, 0.0]
        })
    }
}

impl Criterion for DistanceBelow {
    fn name(&self) -> &'static str {
        self.name
    }
    fn label(&self) -> &'static str {
        self.label
    }
    fn description(&self, _: &ProtocolSettings) -> String {
        format!("{} < {} mm", self.of.label, self.threshold_mm)
    }
    fn target_value(&self) -> TargetValue {
        TargetValue::Outcome
    }
    fn target_values(&self, scorer: &Scorer) -> Vec<f64> {
        let error = self.of.error;
        outcomes(scorer, &[self.threshold_mm], |e, _| [error(e), 0.0])
    }
    fn may_be_missing_from_older_runs(&self) -> bool {
        true
    }
}

impl Criterion for Projection {
    fn name(&self) -> &'static str {
        "proj"
    }
    fn label(&self) -> &'static str {
        "2D projection"
    }
    fn description(&self, _: &ProtocolSettings) -> String {
        format!("error < {PROJ_THRESHOLD} px")
    }
    fn target_value(&self) -> TargetValue {
        TargetValue::Outcome
    }
    fn target_values(&self, scorer: &Scorer) -> Vec<f64> {
        outcomes(scorer, &[PROJ_THRESHOLD], |e, _| [e.proj, 0.0])
    }
}

impl Criterion for Rete {
    fn name(&self) -> &'static str {
        "rete"
    }
    fn label(&self) -> &'static str {
        "5 cm 5 deg"
    }
    fn description(&self, _: &ProtocolSettings) -> String {
        let [rotation, translation] = RETE_THRESHOLDS;
        format!("rotation error < {rotation} deg and translation error < {translation} mm")
    }
    fn target_value(&self) -> TargetValue {
        TargetValue::Outcome
    }
    fn target_values(&self, scorer: &Scorer) -> Vec<f64> {
        outcomes(scorer, &RETE_THRESHOLDS, |e, _| [e.re, e.te])
    }
}

impl Criterion for ThresholdShare {
    fn name(&self) -> &'static str {
        self.name
    }
    fn label(&self) -> &'static str {
        self.label
    }
    fn description(&self, _: &ProtocolSettings) -> String {
        let thresholds = (self.thresholds)();
        format!(
            "share of the BOP'19 {} thresholds ({} to {} {}) matched at",
            self.error_name,
            thresholds[0],
            thresholds[thresholds.len() - 1],
            (self.unit)()
        )
    }
    fn target_value(&self) -> TargetValue {
        TargetValue::Share
    }
    fn in_summary(&self) -> bool {
        false
    }
    fn target_values(&self, scorer: &Scorer) -> Vec<f64> {
        let error = self.error;
        let per_threshold: Vec<Vec<bool>> = (self.thresholds)()
            .iter()
            .map(|&th| {
                scorer
                    .hits(&[th], |e, model, image| {
                        [error(e, model.diameter, f64::from(image.camera.width)), 0.0]
                    })
                    .iter()
                    .map(|h| h.hit)
                    .collect()
            })
            .collect();
        let n = per_threshold.len().max(1) as f64;
        (0..per_threshold.first().map_or(0, Vec::len))
            .map(|i| per_threshold.iter().filter(|h| h[i]).count() as f64 / n)
            .collect()
    }
}

impl Criterion for AreaUnderCurve {
    fn name(&self) -> &'static str {
        self.name
    }
    fn label(&self) -> &'static str {
        self.label
    }
    fn description(&self, protocol: &ProtocolSettings) -> String {
        format!(
            "area under the {} accuracy curve, errors 0 to {AUC_MAX_ERROR_M} m (VOC-style, {})",
            self.of.label,
            protocol.auc_accuracy.describe()
        )
    }
    fn target_value(&self) -> TargetValue {
        TargetValue::ErrorMm
    }
    fn aggregate(&self, auc: AucAccuracy) -> Aggregate {
        Aggregate::VocAuc(auc)
    }
    fn uses_symmetric_objects(&self) -> bool {
        self.of.symmetric
    }
    /// Each target's error (mm), from the estimates matched greedily by
    /// score with no threshold; infinite when none is matched.
    fn target_values(&self, scorer: &Scorer) -> Vec<f64> {
        let error = self.of.error;
        scorer.matched_errors(|e, _, _| error(e))
    }
}

/// The area (0 to 1) under the accuracy curve of `errors_mm` from 0 to
/// [`AUC_MAX_ERROR_M`], as PoseCNN's `VOCap` and PVN3D's `cal_auc` compute
/// it: errors above the maximum (and infinite ones) never count; the
/// finite ones, sorted, are the curve's steps, at each of which the
/// accuracy `k / n` (in float32 as PVN3D, or float64 as PoseCNN, by
/// `accuracy`) holds up to the next; the area is summed from those steps
/// to the maximum, and scaled by 1 / 0.1 m.
pub fn voc_auc(errors_mm: &[f64], precision: AucAccuracy) -> f64 {
    let n = errors_mm.len();
    let mut within: Vec<f64> = errors_mm
        .iter()
        .map(|e| e / 1000.0)
        .filter(|&e| e <= AUC_MAX_ERROR_M)
        .collect();
    if within.is_empty() {
        return 0.0;
    }
    within.sort_by(f64::total_cmp);
    // mrec = [0, d_1 .. d_k, max]; mpre = [0, acc_1 .. acc_k, acc_k].
    let accuracy = |k: usize| match precision {
        AucAccuracy::Float32 => f64::from(k as f32 / n as f32),
        AucAccuracy::Float64 => k as f64 / n as f64,
    };
    let mut recall = vec![0.0];
    recall.extend(&within);
    recall.push(AUC_MAX_ERROR_M);
    let mut precision = vec![0.0];
    precision.extend((1..=within.len()).map(accuracy));
    precision.push(accuracy(within.len()));
    let areas: Vec<f64> = (1..recall.len())
        .filter(|&i| recall[i] != recall[i - 1])
        .map(|i| (recall[i] - recall[i - 1]) * precision[i])
        .collect();
    numpy_sum(&areas) * 10.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn criteria_have_distinct_names_and_are_found_by_them() {
        for c in CRITERIA {
            assert!(std::ptr::eq(criterion(c.name()).unwrap(), *c));
        }
        let mut names: Vec<&str> = CRITERIA.iter().map(|c| c.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), CRITERIA.len());
        assert!(criterion("vsd").is_none());
    }

    #[test]
    fn the_voc_auc_has_known_answers() {
        // No error within 0.1 m, none at all, every error zero.
        assert_eq!(voc_auc(&[f64::INFINITY, 150.0], AucAccuracy::Float32), 0.0);
        assert_eq!(voc_auc(&[], AucAccuracy::Float32), 0.0);
        assert_eq!(voc_auc(&[0.0; 7], AucAccuracy::Float32), 1.0);
        // One target: the step at its error holds the accuracy 1 from 0 on.
        assert_eq!(voc_auc(&[50.0], AucAccuracy::Float32), 1.0);
        // [0, .02, .06, .1] x [0, .5, 1, 1]: .02 x .5 + .04 + .04 = .09.
        assert!((voc_auc(&[60.0, 20.0], AucAccuracy::Float32) - 0.9).abs() < 1e-12);
        // An error at exactly 0.1 m still counts; one just above does not.
        assert!(
            (voc_auc(&[20.0, 100.0], AucAccuracy::Float32)
                - voc_auc(&[100.0, 20.0], AucAccuracy::Float32))
            .abs()
                < 1e-15
        );
        assert!(
            voc_auc(&[20.0, 100.0], AucAccuracy::Float32)
                > voc_auc(&[20.0, 100.000001], AucAccuracy::Float32)
        );
    }
}
