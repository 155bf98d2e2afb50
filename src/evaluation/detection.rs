//! The BOP'24 6D detection task (`eval_bop24_pose.py`): every estimate
//! counts, false positives cost precision, and the score is a mean average
//! precision.
//!
//! The rules are those of the toolkit's `eval_calc_errors.py` and
//! `eval_calc_scores.py` with `--eval_mode=detection`, `score.py` and
//! `pose_matching.py`:
//!
//! 1. Per image, the [`MAX_ESTIMATES_PER_IMAGE`] estimates with the highest
//!    scores are kept, over every object (ties keep file order). The images
//!    scored are those of the target file; its objects and counts are not
//!    read.
//! 2. An estimate is evaluated when its object has a ground truth in the
//!    image, of any visibility, against each ground truth of that object
//!    (MSSD and MSPD). An estimate of an object the image does not show is
//!    not evaluated, so it is no false positive.
//! 3. For each error and threshold, the estimates of one image and object
//!    are matched greedily by decreasing score, each to the unmatched ground
//!    truth with the lowest error below the threshold (the first of equal
//!    errors in the order of the ground truths' ids).
//! 4. A ground truth under [`VISIB_GT_MIN`] visible is no target: an
//!    estimate matched to it is neither a true nor a false positive.
//! 5. Per object and threshold, the object's estimates over every image by
//!    decreasing score (ties in image order, then in the order within the
//!    image) give precision and recall after each; the average precision
//!    interpolates them at 101 recalls as COCO does. It is averaged over the
//!    thresholds, then over the objects with targets (by id), each mean
//!    summed as numpy sums.
//!
//! `bop24_mAP` is the mean of the MSSD and MSPD mAPs; `bop25_mAP` is MSSD's,
//! `bop25_mAP_mm` that of MSSD at 2 to 20 mm.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::models::{EvalModel, load_models};
use crate::dataset::{Dataset, ImageId};
use crate::error::{Error, Result};
use crate::estimates::Estimate;
use crate::metrics::matching::{bop19_mspd_thresholds, bop19_mssd_thresholds, greedy_match};
use crate::metrics::numpy_mean;
use crate::metrics::pose_error::{self, SymmetricTarget, detection_errors};
use crate::progress::Progress;
use crate::protocol::{Protocol, ProtocolSettings};

/// Estimates kept per image (the toolkit's `max_num_estimates_per_image`).
pub const MAX_ESTIMATES_PER_IMAGE: usize = 100;

/// Ground truths less visible than this are no targets (`visib_gt_min`).
pub const VISIB_GT_MIN: f64 = 0.1;

/// Images scored between two progress reports.
const PROGRESS_IMAGES: usize = 64;

/// The image width that MSPD thresholds are given at.
const MSPD_REFERENCE_WIDTH: f64 = 640.0;

/// An error that BOP'24 averages precision over, with its thresholds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectionError {
    /// MSSD at 0.05 to 0.5 of the object's diameter.
    Mssd,
    /// MSSD at 2 to 20 mm.
    MssdMm,
    /// MSPD at 5 to 50 px at an image width of 640 px.
    Mspd,
}

impl DetectionError {
    /// Every one, in the toolkit's order.
    pub const ALL: [DetectionError; 3] = [Self::Mssd, Self::MssdMm, Self::Mspd];

    /// The toolkit's name (`mssd`, `mssd_mm`, `mspd`), as in `bop24_mAP_NAME`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mssd => "mssd",
            Self::MssdMm => "mssd_mm",
            Self::Mspd => "mspd",
        }
    }

    /// The thresholds of correctness, as `eval_bop24_pose.py` gives them.
    pub fn thresholds(self) -> Vec<f64> {
        match self {
            Self::Mssd => bop19_mssd_thresholds(),
            Self::MssdMm => (1..=10).map(|i| f64::from(2 * i)).collect(),
            Self::Mspd => bop19_mspd_thresholds(),
        }
    }

    /// The thresholds' unit, in words.
    pub fn unit(self) -> &'static str {
        match self {
            Self::Mssd => "x diameter",
            Self::MssdMm => "mm",
            Self::Mspd => "px at 640 px width",
        }
    }

    /// The error of a pair as its thresholds are given: MSSD over the
    /// diameter, MSSD in mm, MSPD scaled to a 640 px wide image.
    fn normalised(self, errors: &DetectionPairErrors, diameter: f64, width: f64) -> f64 {
        match self {
            Self::Mssd => errors.mssd / diameter,
            Self::MssdMm => errors.mssd,
            Self::Mspd => MSPD_REFERENCE_WIDTH / width * errors.mspd,
        }
    }
}

/// The errors of one estimate against one ground truth that detection reads.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionPairErrors {
    /// MSSD (mm); infinite where the bounding spheres do not overlap.
    pub mssd: f64,
    /// MSPD (px).
    pub mspd: f64,
    /// Rotation error (deg).
    pub re: f64,
    /// Translation error (mm).
    pub te: f64,
}

/// An evaluated estimate: its errors against each ground truth of its
/// object in the image.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectedEstimate {
    /// Line of the results file it came from (0 if none).
    pub line: u64,
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// Confidence score.
    pub score: f64,
    /// `(gt_id, errors)` for each ground truth of the object, by `gt_id`.
    pub errors: Vec<(usize, DetectionPairErrors)>,
}

/// The estimates that detection keeps, read in one pass: per image, the
/// [`MAX_ESTIMATES_PER_IMAGE`] with the highest scores (ties keep file
/// order), and the time each image took.
#[derive(Clone, Debug, Default)]
pub struct DetectionCandidates {
    by_image: BTreeMap<ImageId, Vec<Estimate>>,
    /// Images in the order the file first names them.
    image_order: Vec<ImageId>,
    /// Estimates read.
    pub read: usize,
    /// Estimates dropped beyond the per-image limit.
    pub dropped: usize,
}

impl DetectionCandidates {
    /// Reads `estimates` (from `source`, named in errors); an estimate of an
    /// object the dataset does not have is an error.
    pub fn collect(
        dataset: &Dataset,
        estimates: impl IntoIterator<Item = Result<Estimate>>,
        source: &Path,
    ) -> Result<Self> {
        let mut candidates = DetectionCandidates::default();
        for estimate in estimates {
            let e = estimate?;
            candidates.read += 1;
            if !dataset.objects.contains_key(&e.obj_id) {
                let known: Vec<String> = dataset.objects.keys().map(u32::to_string).collect();
                return Err(Error::data(
                    source,
                    format!(
                        "line {}: object id {} is not in the dataset (its objects: {})",
                        e.line,
                        e.obj_id,
                        known.join(", ")
                    ),
                ));
            }
            let kept = candidates.by_image.entry(e.image).or_insert_with(|| {
                candidates.image_order.push(e.image);
                Vec::new()
            });
            // After every estimate of an equal or higher score: ties keep file order.
            let at = kept.partition_point(|k| k.score >= e.score);
            if at < MAX_ESTIMATES_PER_IMAGE {
                kept.insert(at, e);
                if kept.len() > MAX_ESTIMATES_PER_IMAGE {
                    kept.pop();
                    candidates.dropped += 1;
                }
            } else {
                candidates.dropped += 1;
            }
        }
        Ok(candidates)
    }

    /// The kept estimates of an image, by decreasing score.
    pub fn of_image(&self, image: ImageId) -> &[Estimate] {
        self.by_image.get(&image).map_or(&[], Vec::as_slice)
    }

    /// The mean time per image as the toolkit's `check_consistent_timings`
    /// takes it (each image's time from its first kept estimate, in the
    /// order the file names the images), `None` when an estimate has none
    /// (`-1`). Estimates of one image that disagree by more than 1 ms are an
    /// error, as they are for the toolkit.
    pub fn average_time_per_image(&self, source: &Path) -> Result<Option<f64>> {
        let mut times = Vec::with_capacity(self.image_order.len());
        let mut available = true;
        for image in &self.image_order {
            let mut first = None;
            for e in &self.by_image[image] {
                if e.time < 0.0 {
                    available = false;
                    continue;
                }
                match first {
                    None => first = Some(e.time),
                    Some(t) if (t - e.time).abs() > 0.001 => {
                        return Err(Error::data(
                            source,
                            format!(
                                "line {}: scene {} image {} has time {} here and {t} on an \
                                 estimate of a higher score: every estimate of an image must \
                                 give the image's time",
                                e.line, image.scene_id, image.im_id, e.time
                            ),
                        ));
                    }
                    Some(_) => {}
                }
            }
            times.extend(first);
        }
        Ok((available && !times.is_empty()).then(|| numpy_mean(&times)))
    }
}

/// Scores detections against a dataset: the models of the objects shown in
/// the scored images, loaded once.
pub struct DetectionScoring<'a> {
    dataset: &'a Dataset,
    settings: ProtocolSettings,
    models: BTreeMap<u32, EvalModel>,
    images: Vec<ImageId>,
}

impl<'a> DetectionScoring<'a> {
    /// Loads what scoring `images` of `dataset` needs. The protocol must be
    /// BOP's (its models, symmetries and far-estimate rule), and every
    /// ground truth of the images must have its visible fraction.
    pub fn new(
        dataset: &'a Dataset,
        settings: &ProtocolSettings,
        images: &BTreeSet<ImageId>,
    ) -> Result<Self> {
        if settings.protocol != Protocol::BOP {
            return Err(Error::setting(
                "task",
                "detection",
                format!(
                    "is the BOP'24 task, scored under the bop protocol only, not {}",
                    settings.protocol.name()
                ),
            ));
        }
        let mut obj_ids = BTreeSet::new();
        for id in images {
            let image = dataset.images.get(id).ok_or_else(|| {
                Error::data(
                    &dataset.root,
                    format!(
                        "scene {} image {} is a target image without ground truth",
                        id.scene_id, id.im_id
                    ),
                )
            })?;
            for (gt_id, gt) in image.instances.iter().enumerate() {
                if gt.visib_fract.is_none() {
                    return Err(Error::data(
                        &dataset.root,
                        format!(
                            "scene {} image {} ground truth {gt_id} has no visible fraction \
                             (scene_gt_info.json), which detection needs",
                            id.scene_id, id.im_id
                        ),
                    ));
                }
                obj_ids.insert(gt.obj_id);
            }
        }
        Ok(DetectionScoring {
            dataset,
            models: load_models(dataset, settings, &obj_ids, 0, false)?,
            settings: settings.clone(),
            images: images.iter().copied().collect(),
        })
    }

    /// The images scored, in order.
    pub fn images(&self) -> &[ImageId] {
        &self.images
    }

    /// The models scored with, by object id.
    pub fn models(&self) -> &BTreeMap<u32, EvalModel> {
        &self.models
    }

    /// Every evaluated estimate of `images`: per image, by object in the
    /// order of its first ground truth, then by decreasing score.
    pub fn score_images(
        &self,
        images: &[ImageId],
        candidates: &DetectionCandidates,
    ) -> Vec<DetectedEstimate> {
        let per_image: Vec<Vec<DetectedEstimate>> = images
            .par_iter()
            .map(|&id| self.score_image(id, candidates.of_image(id)))
            .collect();
        per_image.into_iter().flatten().collect()
    }

    fn score_image(&self, id: ImageId, kept: &[Estimate]) -> Vec<DetectedEstimate> {
        let image = &self.dataset.images[&id];
        let mut objects: Vec<u32> = Vec::new();
        for gt in &image.instances {
            if !objects.contains(&gt.obj_id) {
                objects.push(gt.obj_id);
            }
        }
        let mut detected = Vec::new();
        for obj_id in objects {
            let model = &self.models[&obj_id];
            let of_object: Vec<&Estimate> = kept.iter().filter(|e| e.obj_id == obj_id).collect();
            if of_object.is_empty() {
                continue;
            }
            // Each ground truth posed once, each estimate posed once, for
            // all the pairs of the object in the image.
            let targets: Vec<(usize, SymmetricTarget)> = (0..image.instances.len())
                .filter(|&g| image.instances[g].obj_id == obj_id)
                .map(|g| {
                    let gt = &image.instances[g].pose;
                    let target =
                        SymmetricTarget::new(&model.points, &model.symmetries, gt, &image.camera);
                    (g, target)
                })
                .collect();
            let target_refs: Vec<&SymmetricTarget> = targets.iter().map(|(_, t)| t).collect();
            for est in of_object {
                let pair_errors =
                    detection_errors(&model.points, &est.pose, &image.camera, &target_refs);
                let errors = (targets.iter().zip(pair_errors))
                    .map(|((g, _), (mssd, mspd))| {
                        let gt = &image.instances[*g].pose;
                        let te = pose_error::translation_error_mm(&est.pose, gt);
                        // As the toolkit: MSSD only where the spheres overlap.
                        let far = self.settings.far_estimates_infinite && te >= model.diameter;
                        let errors = DetectionPairErrors {
                            mssd: if far { f64::INFINITY } else { mssd },
                            mspd,
                            re: pose_error::rotation_error_deg(&est.pose, gt),
                            te,
                        };
                        (*g, errors)
                    })
                    .collect();
                detected.push(DetectedEstimate {
                    line: est.line,
                    image: id,
                    obj_id,
                    score: est.score,
                    errors,
                });
            }
        }
        detected
    }

    /// The scores of the evaluated estimates (as [`Self::score_images`] gives
    /// them, over every scored image in order).
    pub fn aggregate(&self, detected: &[DetectedEstimate]) -> Result<DetectionScores> {
        let mut targets: BTreeMap<u32, usize> = BTreeMap::new();
        for id in &self.images {
            for gt in &self.dataset.images[id].instances {
                let visible = gt.visib_fract.unwrap_or(0.0) >= VISIB_GT_MIN;
                *targets.entry(gt.obj_id).or_default() += usize::from(visible);
            }
        }
        let objects: Vec<u32> = targets
            .iter()
            .filter(|&(_, &n)| n > 0)
            .map(|(&id, _)| id)
            .collect();
        if objects.is_empty() {
            return Err(Error::data(
                &self.dataset.root,
                format!(
                    "the scored images have no ground truth at least {} % visible, so no \
                     average precision is defined",
                    100.0 * VISIB_GT_MIN
                ),
            ));
        }
        let groups = groups_of(detected);
        let errors = DetectionError::ALL
            .iter()
            .map(|&error| self.error_scores(error, detected, &groups, &targets, &objects))
            .collect::<Vec<_>>();
        let map_of = |e: DetectionError| errors[e as usize].map;
        let (mssd, mssd_mm, mspd) = (
            map_of(DetectionError::Mssd),
            map_of(DetectionError::MssdMm),
            map_of(DetectionError::Mspd),
        );
        Ok(DetectionScores {
            bop24_map: numpy_mean(&[mssd, mspd]),
            bop24_map_mssd: mssd,
            bop24_map_mspd: mspd,
            bop24_map_mssd_mm: mssd_mm,
            bop25_map: numpy_mean(&[mssd]),
            bop25_map_mm: numpy_mean(&[mssd_mm]),
            errors,
            targets,
        })
    }

    /// The average precisions of one error.
    fn error_scores(
        &self,
        error: DetectionError,
        detected: &[DetectedEstimate],
        groups: &[std::ops::Range<usize>],
        targets: &BTreeMap<u32, usize>,
        objects: &[u32],
    ) -> ErrorScores {
        let thresholds = error.thresholds();
        let per_threshold: Vec<(Vec<Outcome>, Vec<Option<usize>>)> = thresholds
            .par_iter()
            .map(|&th| self.outcomes(error, th, detected, groups))
            .collect();
        let mut per_object = BTreeMap::new();
        for &obj_id in objects {
            let n_targets = targets[&obj_id];
            let curves: Vec<ThresholdCurve> = per_threshold
                .iter()
                .map(|(outcomes, _)| curve(detected, outcomes, obj_id, n_targets))
                .collect();
            let aps: Vec<f64> = curves.iter().map(|c| c.average_precision).collect();
            per_object.insert(
                obj_id,
                ObjectScores {
                    average_precision: numpy_mean(&aps),
                    per_threshold: curves,
                },
            );
        }
        let object_aps: Vec<f64> = objects
            .iter()
            .map(|id| per_object[id].average_precision)
            .collect();
        ErrorScores {
            error,
            thresholds,
            map: numpy_mean(&object_aps),
            per_object,
            matches: per_threshold.into_iter().map(|(_, m)| m).collect(),
        }
    }

    /// What each evaluated estimate is at threshold `th` of `error`, and the
    /// ground truth it is matched to.
    fn outcomes(
        &self,
        error: DetectionError,
        th: f64,
        detected: &[DetectedEstimate],
        groups: &[std::ops::Range<usize>],
    ) -> (Vec<Outcome>, Vec<Option<usize>>) {
        let mut outcomes = vec![Outcome::FalsePositive; detected.len()];
        let mut matches = vec![None; detected.len()];
        for group in groups {
            let ests = &detected[group.clone()];
            let first = &ests[0];
            let image = &self.dataset.images[&first.image];
            let diameter = self.models[&first.obj_id].diameter;
            let width = f64::from(image.camera.width);
            let scores: Vec<f64> = ests.iter().map(|e| e.score).collect();
            let valid = vec![true; first.errors.len()];
            let matched = greedy_match(&scores, &valid, &[th], |e, g| {
                [error.normalised(&ests[e].errors[g].1, diameter, width), 0.0]
            });
            for (k, m) in matched.into_iter().enumerate() {
                if let Some(g) = m {
                    let gt_id = ests[k].errors[g].0;
                    matches[group.start + k] = Some(gt_id);
                    let visible = image.instances[gt_id].visib_fract.unwrap_or(0.0) >= VISIB_GT_MIN;
                    outcomes[group.start + k] = if visible {
                        Outcome::TruePositive
                    } else {
                        Outcome::Ignored
                    };
                }
            }
        }
        (outcomes, matches)
    }
}

/// A scored detection run in memory: the kept estimates' errors and the
/// scores.
pub struct DetectionEvaluation {
    /// The scores.
    pub scores: DetectionScores,
    /// Every evaluated estimate, by image, object and decreasing score.
    pub detected: Vec<DetectedEstimate>,
    /// The models scored with, by object id.
    pub models: BTreeMap<u32, EvalModel>,
    /// The images scored, in order.
    pub images: Vec<ImageId>,
    /// Estimates read.
    pub estimates_read: usize,
    /// Estimates dropped beyond [`MAX_ESTIMATES_PER_IMAGE`] in an image.
    pub estimates_dropped: usize,
    /// The mean time per image, where every estimate gives one.
    pub average_time_per_image: Option<f64>,
}

/// Scores `estimates` (read from `source`, named in errors) as detections
/// of `images` of `dataset`.
pub fn evaluate_detection(
    dataset: &Dataset,
    settings: &ProtocolSettings,
    images: &BTreeSet<ImageId>,
    estimates: impl IntoIterator<Item = Result<Estimate>>,
    source: &Path,
    progress: &dyn Progress,
) -> Result<DetectionEvaluation> {
    let scoring = DetectionScoring::new(dataset, settings, images)?;
    let candidates = DetectionCandidates::collect(dataset, estimates, source)?;
    let average_time_per_image = candidates.average_time_per_image(source)?;
    let images = scoring.images().to_vec();
    progress.begin("scoring detections", images.len() as u64);
    let mut detected = Vec::new();
    for chunk in images.chunks(PROGRESS_IMAGES) {
        detected.extend(scoring.score_images(chunk, &candidates));
        progress.advance(chunk.len() as u64);
    }
    progress.end();
    let scores = scoring.aggregate(&detected)?;
    Ok(DetectionEvaluation {
        scores,
        detected,
        models: scoring.models,
        images,
        estimates_read: candidates.read,
        estimates_dropped: candidates.dropped,
        average_time_per_image,
    })
}

/// What an estimate is at one threshold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Outcome {
    TruePositive,
    FalsePositive,
    /// Matched to a ground truth too little visible to be a target.
    Ignored,
}

/// The ranges of `detected` that share an image and object.
fn groups_of(detected: &[DetectedEstimate]) -> Vec<std::ops::Range<usize>> {
    let mut groups = Vec::new();
    let mut start = 0;
    for i in 1..=detected.len() {
        if i == detected.len()
            || (detected[i].image, detected[i].obj_id)
                != (detected[start].image, detected[start].obj_id)
        {
            if start < i {
                groups.push(start..i);
            }
            start = i;
        }
    }
    groups
}

/// The precision-recall curve of one object at one threshold and its
/// average precision.
fn curve(
    detected: &[DetectedEstimate],
    outcomes: &[Outcome],
    obj_id: u32,
    n_targets: usize,
) -> ThresholdCurve {
    let mut ranked: Vec<(f64, bool)> = detected
        .iter()
        .zip(outcomes)
        .filter(|(d, o)| d.obj_id == obj_id && **o != Outcome::Ignored)
        .map(|(d, o)| (d.score, *o == Outcome::TruePositive))
        .collect();
    // Stable: ties keep image order, then the order within the image.
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut recalls = Vec::with_capacity(ranked.len());
    let mut precisions = Vec::with_capacity(ranked.len());
    let (mut tp, mut fp) = (0usize, 0usize);
    for &(_, hit) in &ranked {
        if hit {
            tp += 1;
        } else {
            fp += 1;
        }
        recalls.push(tp as f64 / n_targets as f64);
        precisions.push(tp as f64 / (tp + fp) as f64);
    }
    let interpolated = interpolated_precisions(&recalls, &precisions);
    ThresholdCurve {
        average_precision: numpy_mean(&interpolated),
        true_positives: tp,
        false_positives: fp,
        recall: recalls.last().copied().unwrap_or(0.0),
        precision: precisions.last().copied().unwrap_or(0.0),
        interpolated_precisions: interpolated,
    }
}

/// The average precision of a precision-recall curve as the toolkit's
/// `score.calc_ap` computes it: at each of the 101 recalls 0, 0.01, ..., 1
/// (`np.linspace`), the highest precision at that recall or above (0 where
/// there is none), averaged. `recalls` do not decrease.
pub fn average_precision(recalls: &[f64], precisions: &[f64]) -> f64 {
    numpy_mean(&interpolated_precisions(recalls, precisions))
}

/// The recalls at which [`interpolated_precisions`] are taken: 0, 0.01,
/// ..., 1.
pub fn interpolation_recalls() -> Vec<f64> {
    (0..=100)
        .map(|i| if i == 100 { 1.0 } else { f64::from(i) * 0.01 })
        .collect()
}

/// The interpolated precisions whose mean is [`average_precision`]: at
/// each of [`interpolation_recalls`], the highest precision at that recall
/// or above (0 where there is none).
pub fn interpolated_precisions(recalls: &[f64], precisions: &[f64]) -> Vec<f64> {
    // The highest precision from each point on.
    let mut best_from = precisions.to_vec();
    for i in (0..best_from.len().saturating_sub(1)).rev() {
        best_from[i] = best_from[i].max(best_from[i + 1]);
    }
    (interpolation_recalls().into_iter())
        .map(|at| {
            let first = recalls.partition_point(|&r| r < at);
            // Beyond the last recall, only the toolkit's end point (1, 0).
            best_from.get(first).copied().unwrap_or(0.0)
        })
        .collect()
}

/// The BOP'24 detection scores of a run, with the toolkit's key names.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectionScores {
    /// `bop24_mAP`: the mean of the MSSD and MSPD mAPs.
    pub bop24_map: f64,
    /// `bop24_mAP_mssd`.
    pub bop24_map_mssd: f64,
    /// `bop24_mAP_mspd`.
    pub bop24_map_mspd: f64,
    /// `bop24_mAP_mssd_mm`.
    pub bop24_map_mssd_mm: f64,
    /// `bop25_mAP`: the MSSD mAP.
    pub bop25_map: f64,
    /// `bop25_mAP_mm`: the mAP of MSSD at 2 to 20 mm.
    pub bop25_map_mm: f64,
    /// Each error's average precisions, in [`DetectionError::ALL`] order.
    pub errors: Vec<ErrorScores>,
    /// Targets (ground truths at least [`VISIB_GT_MIN`] visible) per object
    /// of the scored images.
    pub targets: BTreeMap<u32, usize>,
}

/// The average precisions of one error.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorScores {
    /// The error.
    pub error: DetectionError,
    /// Its thresholds.
    pub thresholds: Vec<f64>,
    /// The mean over objects with targets of their average precision.
    pub map: f64,
    /// Per object with targets.
    pub per_object: BTreeMap<u32, ObjectScores>,
    /// Per threshold, the ground truth (`gt_id`) each evaluated estimate is
    /// matched to.
    pub matches: Vec<Vec<Option<usize>>>,
}

/// One object's average precision for one error.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectScores {
    /// The mean over the thresholds.
    pub average_precision: f64,
    /// Per threshold, in order.
    pub per_threshold: Vec<ThresholdCurve>,
}

/// One object's precision-recall curve at one threshold.
#[derive(Clone, Debug, PartialEq)]
pub struct ThresholdCurve {
    /// Its average precision.
    pub average_precision: f64,
    /// True positives over every estimate.
    pub true_positives: usize,
    /// False positives over every estimate.
    pub false_positives: usize,
    /// Recall over every estimate.
    pub recall: f64,
    /// Precision over every estimate.
    pub precision: f64,
    /// The interpolated precision at each of [`interpolation_recalls`]
    /// (their mean is the average precision).
    pub interpolated_precisions: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_precision_interpolates_at_101_recalls() {
        // The toolkit's own example (score.py): TP FP pattern F T T F T F.
        let hits = [false, true, true, false, true, false];
        let (mut tp, mut recalls, mut precisions) = (0.0, Vec::new(), Vec::new());
        for (i, &h) in hits.iter().enumerate() {
            tp += f64::from(u8::from(h));
            recalls.push(tp / 6.0);
            precisions.push(tp / (i + 1) as f64);
        }
        // Recall 0..=1/6 at precision 2/3, 1/6..=1/3 at 2/3, 1/3..=1/2 at 3/5.
        let expected_points: Vec<f64> = (0..=100)
            .map(|i| {
                let r = if i == 100 { 1.0 } else { f64::from(i) * 0.01 };
                if r <= 2.0 / 6.0 {
                    2.0 / 3.0
                } else if r <= 0.5 {
                    0.6
                } else {
                    0.0
                }
            })
            .collect();
        assert_eq!(
            average_precision(&recalls, &precisions),
            numpy_mean(&expected_points)
        );
        assert_eq!(average_precision(&[1.0], &[1.0]), 1.0);
        assert_eq!(average_precision(&[], &[]), 0.0);
        assert_eq!(average_precision(&[0.0], &[0.0]), 0.0);
    }
}
