//! Scoring saved pose estimates against a dataset's ground truth, as the BOP
//! toolkit's `eval_calc_errors.py` and `eval_calc_scores.py` do.
//!
//! 1. For each target (image, object, `inst_count`), the `inst_count`
//!    estimates of that object with the highest scores are evaluated (ties
//!    keep file order); the others are ignored ([`Candidates`], which keeps
//!    only these while the estimates stream in).
//! 2. Each evaluated estimate gets every error ([`ErrorSet`]) against every
//!    ground truth of its object in the image, in parallel over images
//!    ([`Scoring::score_images`], on any subset of the images).
//! 3. The valid ground truths of an image are, per target object, its
//!    `inst_count` most visible instances.
//! 4. For each criterion, estimates are matched greedily to valid ground
//!    truths ([`crate::metrics::matching::greedy_match`]); recall is matches
//!    over valid ground truths. A target without an estimate counts as wrong.

mod models;

pub use models::{EvalModel, load_eval_models};

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, ImageGt, ImageId, Target};
use crate::error::{Error, Result};
use crate::estimates::Estimate;
use crate::math::Pose;
use crate::metrics::matching::{
    Counts, Recall, average_recall, bop19_mspd_thresholds, bop19_mssd_thresholds, greedy_match,
};
use crate::metrics::pose_error;
use crate::metrics::vsd::{
    VSD_DELTA_MM, bop19_vsd_taus, depth_to_distance, sphere_projections_overlap, vsd,
};
use crate::progress::Progress;
use crate::protocol::{AddsDirection, ProtocolSettings};
use crate::render::render_depth;

/// Thresholds of the 5 cm 5 deg criterion: rotation error (deg) and
/// translation error (mm). (The BOP toolkit's `rete` default of `[5, 5]`
/// compares millimetres with 5; the literature's criterion is 50 mm.)
pub const RETE_THRESHOLDS: [f64; 2] = [5.0, 50.0];
/// Threshold of ADD, ADD-S and ADD(-S) as a fraction of the diameter.
pub const ADD_THRESHOLD: f64 = 0.1;
/// Threshold of the 2D projection error (px).
pub const PROJ_THRESHOLD: f64 = 5.0;

/// Every error of one estimate against one ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorSet {
    /// ADD (mm).
    pub add: f64,
    /// ADD-S (mm), in the protocol's direction.
    pub adds: f64,
    /// ADD(-S) (mm): ADD-S for the protocol's symmetric objects, else ADD.
    pub ad: f64,
    /// MSSD (mm).
    pub mssd: f64,
    /// MSPD (px).
    pub mspd: f64,
    /// Rotation error (deg).
    pub re: f64,
    /// Translation error (mm).
    pub te: f64,
    /// 2D projection error (px).
    pub proj: f64,
    /// VSD at each BOP'19 tau, when the dataset has depth images.
    pub vsd: Option<[f64; VSD_TAU_COUNT]>,
}

/// Number of VSD misalignment tolerances (BOP'19).
pub const VSD_TAU_COUNT: usize = 10;

/// An evaluated estimate and its errors against each ground truth of its object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluatedEstimate {
    /// Line of the results file the estimate came from (0 if none).
    pub line: u64,
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// Confidence score.
    pub score: f64,
    /// The estimated pose.
    pub pose: Pose,
    /// `(gt_id, errors)` for every ground truth of the object, by `gt_id`.
    pub errors: Vec<(usize, ErrorSet)>,
}

/// A correctness criterion scored by recall.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Criterion {
    /// ADD(-S) < 0.1 d.
    Ad,
    /// ADD < 0.1 d.
    Add,
    /// ADD-S < 0.1 d.
    Adi,
    /// 2D projection error < 5 px.
    Proj,
    /// Rotation error < 5 deg and translation error < 50 mm.
    Rete,
}

impl Criterion {
    /// All criteria, in output order.
    pub const ALL: [Criterion; 5] = [
        Criterion::Ad,
        Criterion::Add,
        Criterion::Adi,
        Criterion::Proj,
        Criterion::Rete,
    ];

    /// The BOP toolkit's name of the error (`ad`, `add`, `adi`, `proj`, `rete`).
    pub fn name(self) -> &'static str {
        match self {
            Criterion::Ad => "ad",
            Criterion::Add => "add",
            Criterion::Adi => "adi",
            Criterion::Proj => "proj",
            Criterion::Rete => "rete",
        }
    }

    /// The threshold, in words.
    pub fn threshold_text(self) -> &'static str {
        match self {
            Criterion::Ad | Criterion::Add | Criterion::Adi => "error < 0.1 x diameter",
            Criterion::Proj => "error < 5 px",
            Criterion::Rete => "rotation error < 5 deg and translation error < 50 mm",
        }
    }
}

/// The result of an evaluation.
pub struct Evaluation {
    /// The protocol settings used.
    pub settings: ProtocolSettings,
    /// Estimates read.
    pub estimates_read: usize,
    /// Evaluated estimates, sorted by image, object and decreasing score.
    pub evaluated: Vec<EvaluatedEstimate>,
    /// Valid ground truths (targets) per object.
    pub targets: BTreeMap<u32, u64>,
    /// Valid ground truths per object left without any evaluated estimate.
    pub missed: BTreeMap<u32, u64>,
    /// Recall of each criterion.
    pub recall: BTreeMap<Criterion, Recall>,
    /// The outcome of every target under each criterion, by image, object
    /// and `gt_id`.
    pub target_hits: BTreeMap<Criterion, Vec<TargetHit>>,
    /// ADD(-S) recall at each of [`ad_curve_thresholds`].
    pub ad_curve: Vec<Recall>,
    /// Each target's share of the BOP'19 MSSD thresholds it is matched at,
    /// and of the MSPD thresholds, in the order of `target_hits`: their mean
    /// over a set of targets is that set's AR_MSSD and AR_MSPD.
    pub target_ar: [Vec<f64>; 2],
    /// MSSD recall at each BOP'19 threshold.
    pub mssd_recalls: Vec<Recall>,
    /// MSPD recall at each BOP'19 threshold.
    pub mspd_recalls: Vec<Recall>,
    /// Average recall of MSSD (BOP'19).
    pub ar_mssd: f64,
    /// Average recall of MSPD (BOP'19).
    pub ar_mspd: f64,
    /// VSD recalls, tau-major (`[tau][threshold]`), when the dataset has depth.
    pub vsd_recalls: Option<Vec<Vec<Recall>>>,
    /// Average recall of VSD (BOP'19), when the dataset has depth.
    pub ar_vsd: Option<f64>,
    /// The models evaluated with.
    pub models: BTreeMap<u32, EvalModel>,
}

impl Evaluation {
    /// The BOP AR: the mean of AR_VSD, AR_MSSD and AR_MSPD (needs depth).
    pub fn ar_bop(&self) -> Option<f64> {
        self.ar_vsd
            .map(|vsd| (vsd + self.ar_mssd + self.ar_mspd) / 3.0)
    }

    /// Number of targets (valid ground truths).
    pub fn target_count(&self) -> u64 {
        self.targets.values().sum()
    }

    /// Number of targets without an estimate.
    pub fn missed_count(&self) -> u64 {
        self.missed.values().sum()
    }
}

/// Whether one target (a valid ground truth) was matched by a correct estimate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetHit {
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// The ground truth.
    pub gt_id: usize,
    /// Matched by an estimate below the threshold.
    pub hit: bool,
}

/// Thresholds of the ADD(-S) accuracy curve, as fractions of the diameter:
/// 0 to 0.2 in steps of 0.005.
pub fn ad_curve_thresholds() -> Vec<f64> {
    (0..=40).map(|i| f64::from(i) / 200.0).collect()
}

/// One target's work: its ground truths and its evaluated estimates.
struct TargetGroup {
    image: ImageId,
    obj_id: u32,
    /// `gt_id`s of the object in the image and whether each is valid.
    gts: Vec<(usize, bool)>,
    /// Indices into the evaluated list.
    evaluated: std::ops::Range<usize>,
}

/// The estimates that scoring keeps, read in one pass: for each target
/// (image, object), its `inst_count` highest-scoring estimates (ties keep
/// file order). Memory grows with the targets, not with the estimates.
#[derive(Clone, Debug, Default)]
pub struct Candidates {
    by_target: BTreeMap<(ImageId, u32), Vec<Estimate>>,
    /// Estimates read, kept or not.
    pub read: usize,
}

impl Candidates {
    /// Reads `estimates` (from `source`, named in errors) for the targets of
    /// `dataset`; an estimate of an object the dataset does not have is an
    /// error.
    pub fn collect(
        dataset: &Dataset,
        estimates: impl IntoIterator<Item = Result<Estimate>>,
        source: &Path,
    ) -> Result<Self> {
        Self::collect_for(dataset, &inst_counts(dataset), estimates, source)
    }

    /// [`Candidates::collect`] with the `inst_count` of each target given.
    fn collect_for(
        dataset: &Dataset,
        wanted: &BTreeMap<(ImageId, u32), usize>,
        estimates: impl IntoIterator<Item = Result<Estimate>>,
        source: &Path,
    ) -> Result<Self> {
        let mut candidates = Candidates::default();
        for estimate in estimates {
            let e = estimate?;
            candidates.read += 1;
            if !dataset.objects.contains_key(&e.obj_id) {
                let known = dataset
                    .objects
                    .keys()
                    .map(u32::to_string)
                    .collect::<Vec<_>>()
                    .join(", ");
                return Err(Error::data(
                    source,
                    format!(
                        "line {}: object id {} is not in the dataset (its objects: {known})",
                        e.line, e.obj_id
                    ),
                ));
            }
            let key = (e.image, e.obj_id);
            if let Some(&keep) = wanted.get(&key) {
                let kept = candidates.by_target.entry(key).or_default();
                // After every estimate of an equal or higher score: ties keep file order.
                let at = kept.partition_point(|k| k.score >= e.score);
                if at < keep {
                    kept.insert(at, e);
                    kept.truncate(keep);
                }
            }
        }
        Ok(candidates)
    }

    /// The kept estimates of a target, by decreasing score.
    pub fn of_target(&self, image: ImageId, obj_id: u32) -> &[Estimate] {
        self.by_target
            .get(&(image, obj_id))
            .map_or(&[], Vec::as_slice)
    }
}

/// The `inst_count` of each target (image, object) of `dataset`.
fn inst_counts(dataset: &Dataset) -> BTreeMap<(ImageId, u32), usize> {
    dataset
        .targets
        .iter()
        .map(|t| ((t.image, t.obj_id), t.inst_count as usize))
        .collect()
}

/// Scores estimates against a dataset: the models and valid ground truths,
/// loaded once, then any set of images scored on its own
/// ([`Scoring::score_images`]) and the outcomes combined
/// ([`Scoring::aggregate`]). Scoring the images in parts gives exactly what
/// scoring them at once gives.
pub struct Scoring<'a> {
    dataset: &'a Dataset,
    settings: ProtocolSettings,
    models: BTreeMap<u32, EvalModel>,
    valid: BTreeMap<ImageId, Vec<bool>>,
    targets_by_image: BTreeMap<ImageId, Vec<&'a Target>>,
    inst_counts: BTreeMap<(ImageId, u32), usize>,
    with_depth: bool,
}

impl<'a> Scoring<'a> {
    /// Loads what scoring `dataset` under `settings` needs.
    pub fn new(dataset: &'a Dataset, settings: &ProtocolSettings) -> Result<Self> {
        let obj_ids: BTreeSet<u32> = dataset.targets.iter().map(|t| t.obj_id).collect();
        let models = load_eval_models(dataset, settings, &obj_ids)?;
        let with_depth = dataset
            .targets
            .iter()
            .all(|t| dataset.images[&t.image].files.depth.is_some());
        if with_depth && let Some(m) = models.values().find(|m| m.mesh.faces.is_empty()) {
            return Err(Error::data(
                &m.path,
                "mesh has no faces, so it cannot be rendered for VSD",
            ));
        }
        let mut targets_by_image: BTreeMap<ImageId, Vec<&Target>> = BTreeMap::new();
        for t in &dataset.targets {
            targets_by_image.entry(t.image).or_default().push(t);
        }
        Ok(Scoring {
            dataset,
            settings: settings.clone(),
            valid: valid_ground_truths(dataset),
            models,
            targets_by_image,
            inst_counts: inst_counts(dataset),
            with_depth,
        })
    }

    /// [`Candidates::collect`] for this dataset, without building its map of
    /// targets again (a run collects once per block).
    pub fn candidates(
        &self,
        estimates: impl IntoIterator<Item = Result<Estimate>>,
        source: &Path,
    ) -> Result<Candidates> {
        Candidates::collect_for(self.dataset, &self.inst_counts, estimates, source)
    }

    /// The images with targets, in order.
    pub fn images(&self) -> impl Iterator<Item = ImageId> + '_ {
        self.targets_by_image.keys().copied()
    }

    /// Number of valid ground truths (targets) of an image.
    pub fn instances_of(&self, image: ImageId) -> usize {
        self.valid
            .get(&image)
            .map_or(0, |v| v.iter().filter(|&&b| b).count())
    }

    /// Every error of each kept estimate of the targets of `images` against
    /// each ground truth of its object (VSD too when the dataset has depth),
    /// in target order and by decreasing score within a target.
    pub fn score_images(
        &self,
        images: &[ImageId],
        candidates: &Candidates,
    ) -> Result<Vec<EvaluatedEstimate>> {
        let per_image: Vec<Vec<EvaluatedEstimate>> = images
            .par_iter()
            .map(|&id| self.score_image(id, candidates))
            .collect::<Result<_>>()?;
        Ok(per_image.into_iter().flatten().collect())
    }

    fn score_image(&self, id: ImageId, candidates: &Candidates) -> Result<Vec<EvaluatedEstimate>> {
        let image = &self.dataset.images[&id];
        let mut evaluated = Vec::new();
        for target in self.targets_by_image.get(&id).into_iter().flatten() {
            let model = &self.models[&target.obj_id];
            for est in candidates.of_target(id, target.obj_id) {
                let errors = image
                    .instances
                    .iter()
                    .enumerate()
                    .filter(|(_, g)| g.obj_id == est.obj_id)
                    .map(|(gt_id, g)| {
                        (
                            gt_id,
                            pair_errors(model, image, &self.settings, est, &g.pose),
                        )
                    })
                    .collect();
                evaluated.push(EvaluatedEstimate {
                    line: est.line,
                    image: id,
                    obj_id: est.obj_id,
                    score: est.score,
                    pose: est.pose,
                    errors,
                });
            }
        }
        if self.with_depth && !evaluated.is_empty() {
            self.add_vsd(id, image, &mut evaluated)?;
        }
        Ok(evaluated)
    }

    /// Computes the VSD of every evaluated pair of one image: the test depth
    /// is decoded once, each ground truth rendered once, each estimate once
    /// (and only when some ground truth's sphere projection overlaps it).
    fn add_vsd(
        &self,
        id: ImageId,
        image: &ImageGt,
        evaluated: &mut [EvaluatedEstimate],
    ) -> Result<()> {
        let camera = &image.camera;
        let taus = bop19_vsd_taus();
        let dist_test = depth_to_distance(&image.read_depth(id)?, camera);
        let mut gt_dist: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for ev in evaluated {
            let model = &self.models[&ev.obj_id];
            let radius = 0.5 * model.diameter;
            let est_pose = ev.pose;
            let mut est_dist: Option<Vec<f64>> = None;
            for (gt_id, errors) in &mut ev.errors {
                let gt_pose = image.instances[*gt_id].pose;
                let mut vsd_errors = [1.0; VSD_TAU_COUNT];
                if sphere_projections_overlap(radius, &est_pose.translation, &gt_pose.translation) {
                    let g = gt_dist.entry(*gt_id).or_insert_with(|| {
                        depth_to_distance(
                            &render_depth(camera, &model.mesh, &gt_pose).depth,
                            camera,
                        )
                    });
                    let e = est_dist.get_or_insert_with(|| {
                        depth_to_distance(
                            &render_depth(camera, &model.mesh, &est_pose).depth,
                            camera,
                        )
                    });
                    vsd_errors.copy_from_slice(&vsd(
                        &dist_test,
                        g,
                        e,
                        VSD_DELTA_MM,
                        &taus,
                        model.diameter,
                    ));
                }
                errors.vsd = Some(vsd_errors);
            }
        }
        Ok(())
    }

    /// The evaluation of the targets of `images` from their evaluated
    /// estimates (as [`Scoring::score_images`] gives them, in image order).
    pub fn aggregate(
        self,
        images: &BTreeSet<ImageId>,
        evaluated: Vec<EvaluatedEstimate>,
        estimates_read: usize,
    ) -> Result<Evaluation> {
        let dataset = self.dataset;
        let mut groups = Vec::new();
        let mut next = 0;
        for target in dataset.targets.iter().filter(|t| images.contains(&t.image)) {
            let gts = dataset.images[&target.image]
                .instances
                .iter()
                .enumerate()
                .filter(|(_, g)| g.obj_id == target.obj_id)
                .map(|(gt_id, _)| (gt_id, self.valid[&target.image][gt_id]))
                .collect();
            let start = next;
            while next < evaluated.len()
                && (evaluated[next].image, evaluated[next].obj_id) == (target.image, target.obj_id)
            {
                next += 1;
            }
            groups.push(TargetGroup {
                image: target.image,
                obj_id: target.obj_id,
                gts,
                evaluated: start..next,
            });
        }
        if next != evaluated.len() {
            return Err(Error::Internal(format!(
                "evaluated estimate {next} of {} belongs to no target in order",
                evaluated.len()
            )));
        }
        Ok(score_groups(
            dataset,
            &self.settings,
            groups,
            evaluated,
            self.models,
            self.with_depth,
            estimates_read,
        ))
    }
}

/// Scores `estimates` (read from `source`, named in errors) on `dataset`.
pub fn evaluate(
    dataset: &Dataset,
    estimates: &[Estimate],
    source: &Path,
    settings: &ProtocolSettings,
    progress: &dyn Progress,
) -> Result<Evaluation> {
    let candidates = Candidates::collect(dataset, estimates.iter().copied().map(Ok), source)?;
    evaluate_candidates(dataset, &candidates, settings, progress)
}

/// Scores the estimates that [`Candidates::collect`] kept (from a file read
/// one row at a time, say) on `dataset`.
pub fn evaluate_candidates(
    dataset: &Dataset,
    candidates: &Candidates,
    settings: &ProtocolSettings,
    progress: &dyn Progress,
) -> Result<Evaluation> {
    let scoring = Scoring::new(dataset, settings)?;
    let images: Vec<ImageId> = scoring.images().collect();
    progress.begin("scoring estimates", images.len() as u64);
    let mut evaluated = Vec::new();
    for chunk in images.chunks(64) {
        evaluated.extend(scoring.score_images(chunk, candidates)?);
        progress.advance(chunk.len() as u64);
    }
    progress.end();
    scoring.aggregate(&images.into_iter().collect(), evaluated, candidates.read)
}

/// Recalls and average recalls of the target groups.
fn score_groups(
    dataset: &Dataset,
    settings: &ProtocolSettings,
    groups: Vec<TargetGroup>,
    evaluated: Vec<EvaluatedEstimate>,
    models: BTreeMap<u32, EvalModel>,
    with_depth: bool,
    estimates_read: usize,
) -> Evaluation {
    let mut targets = BTreeMap::new();
    let mut missed = BTreeMap::new();
    for g in &groups {
        let n_valid = g.gts.iter().filter(|(_, v)| *v).count() as u64;
        *targets.entry(g.obj_id).or_insert(0) += n_valid;
        *missed.entry(g.obj_id).or_insert(0) += n_valid.saturating_sub(g.evaluated.len() as u64);
    }

    let scorer = Scorer {
        groups: &groups,
        evaluated: &evaluated,
        models: &models,
        dataset,
    };
    let target_hits: BTreeMap<Criterion, Vec<TargetHit>> = Criterion::ALL
        .iter()
        .map(|&c| {
            let hits = match c {
                Criterion::Ad => scorer.hits(&[ADD_THRESHOLD], |e, m, _| [e.ad / m.diameter, 0.0]),
                Criterion::Add => {
                    scorer.hits(&[ADD_THRESHOLD], |e, m, _| [e.add / m.diameter, 0.0])
                }
                Criterion::Adi => {
                    scorer.hits(&[ADD_THRESHOLD], |e, m, _| [e.adds / m.diameter, 0.0])
                }
                Criterion::Proj => scorer.hits(&[PROJ_THRESHOLD], |e, _, _| [e.proj, 0.0]),
                Criterion::Rete => scorer.hits(&RETE_THRESHOLDS, |e, _, _| [e.re, e.te]),
            };
            (c, hits)
        })
        .collect();
    let recall = target_hits
        .iter()
        .map(|(&c, hits)| (c, recall_of(hits)))
        .collect();
    let ad_curve = ad_curve_thresholds()
        .iter()
        .map(|&th| scorer.recall(&[th], |e, m, _| [e.ad / m.diameter, 0.0]))
        .collect();
    let mssd_hits: Vec<Vec<TargetHit>> = bop19_mssd_thresholds()
        .iter()
        .map(|&th| scorer.hits(&[th], |e, m, _| [e.mssd / m.diameter, 0.0]))
        .collect();
    let mspd_hits: Vec<Vec<TargetHit>> = bop19_mspd_thresholds()
        .iter()
        .map(|&th| {
            scorer.hits(&[th], |e, _, im| {
                [640.0 / f64::from(im.camera.width) * e.mspd, 0.0]
            })
        })
        .collect();
    let mssd_recalls: Vec<Recall> = mssd_hits.iter().map(|h| recall_of(h)).collect();
    let mspd_recalls: Vec<Recall> = mspd_hits.iter().map(|h| recall_of(h)).collect();
    let target_ar = [&mssd_hits, &mspd_hits].map(|per_threshold| {
        let n = per_threshold.len().max(1) as f64;
        (0..per_threshold.first().map_or(0, Vec::len))
            .map(|i| per_threshold.iter().filter(|h| h[i].hit).count() as f64 / n)
            .collect::<Vec<f64>>()
    });
    let vsd_recalls: Option<Vec<Vec<Recall>>> = with_depth.then(|| {
        (0..VSD_TAU_COUNT)
            .map(|tau| {
                bop19_vsd_taus()
                    .iter()
                    .map(|&th| scorer.recall(&[th], |e, _, _| [e.vsd.map_or(1.0, |v| v[tau]), 0.0]))
                    .collect()
            })
            .collect()
    });
    let ar_vsd = vsd_recalls
        .as_ref()
        .map(|r| average_recall(&r.iter().flatten().cloned().collect::<Vec<_>>()));
    Evaluation {
        target_hits,
        ad_curve,
        target_ar,
        settings: settings.clone(),
        vsd_recalls,
        ar_vsd,
        estimates_read,
        ar_mssd: average_recall(&mssd_recalls),
        ar_mspd: average_recall(&mspd_recalls),
        evaluated,
        targets,
        missed,
        recall,
        mssd_recalls,
        mspd_recalls,
        models,
    }
}

/// Every error of `est` against the ground-truth pose `gt`.
fn pair_errors(
    model: &EvalModel,
    image: &ImageGt,
    settings: &ProtocolSettings,
    est: &Estimate,
    gt: &crate::math::Pose,
) -> ErrorSet {
    let p = &model.points;
    let te = pose_error::translation_error_mm(&est.pose, gt);
    // As the toolkit: the spheres overlap only when `te < diameter`.
    let spheres_overlap = te < model.diameter;
    let far = settings.far_estimates_infinite && !spheres_overlap;
    let (add, adds, mssd) = if far {
        (f64::INFINITY, f64::INFINITY, f64::INFINITY)
    } else {
        let adds = match settings.adds_direction {
            AddsDirection::GroundTruthToEstimate => {
                pose_error::adds_gt_to_est(p, &model.index, &est.pose, gt)
            }
            AddsDirection::EstimateToGroundTruth => {
                pose_error::adds_est_to_gt(p, &model.index, &est.pose, gt)
            }
        };
        (
            pose_error::add(p, &est.pose, gt),
            adds,
            pose_error::mssd(p, &model.symmetries, &est.pose, gt),
        )
    };
    ErrorSet {
        add,
        adds,
        ad: if model.symmetric { adds } else { add },
        mssd,
        mspd: pose_error::mspd(p, &model.symmetries, &image.camera, &est.pose, gt),
        re: pose_error::rotation_error_deg(&est.pose, gt),
        te,
        proj: pose_error::projection_error_px(p, &image.camera, &est.pose, gt),
        vsd: None,
    }
}

/// For each image, whether each ground truth is valid: one of the
/// instances the targets ask for ([`Dataset::target_instances`]).
fn valid_ground_truths(dataset: &Dataset) -> BTreeMap<ImageId, Vec<bool>> {
    dataset
        .target_instances()
        .into_iter()
        .map(|(image_id, instances)| {
            let mut valid = vec![false; dataset.images[&image_id].instances.len()];
            for (gt_id, _) in instances {
                valid[gt_id] = true;
            }
            (image_id, valid)
        })
        .collect()
}

/// Matches and counts for one criterion.
struct Scorer<'a> {
    groups: &'a [TargetGroup],
    evaluated: &'a [EvaluatedEstimate],
    models: &'a BTreeMap<u32, EvalModel>,
    dataset: &'a Dataset,
}

impl Scorer<'_> {
    /// Whether each target (valid ground truth) is matched by an estimate
    /// whose normalised error `error` is below `thresholds`.
    fn hits(
        &self,
        thresholds: &[f64],
        error: impl Fn(&ErrorSet, &EvalModel, &ImageGt) -> [f64; 2],
    ) -> Vec<TargetHit> {
        let mut hits = Vec::new();
        for g in self.groups {
            let ests = &self.evaluated[g.evaluated.clone()];
            let mut matched = vec![false; g.gts.len()];
            if !ests.is_empty() {
                let model = &self.models[&g.obj_id];
                let image = &self.dataset.images[&g.image];
                let scores: Vec<f64> = ests.iter().map(|e| e.score).collect();
                let valid: Vec<bool> = g.gts.iter().map(|&(_, v)| v).collect();
                let matches = greedy_match(&scores, &valid, thresholds, |e, k| {
                    error(&ests[e].errors[k].1, model, image)
                });
                for &k in matches.iter().flatten() {
                    matched[k] = true;
                }
            }
            hits.extend(g.gts.iter().zip(matched).filter(|((_, v), _)| *v).map(
                |(&(gt_id, _), hit)| TargetHit {
                    image: g.image,
                    obj_id: g.obj_id,
                    gt_id,
                    hit,
                },
            ));
        }
        hits
    }

    /// Recall with `thresholds` of the normalised error `error`.
    fn recall(
        &self,
        thresholds: &[f64],
        error: impl Fn(&ErrorSet, &EvalModel, &ImageGt) -> [f64; 2],
    ) -> Recall {
        recall_of(&self.hits(thresholds, error))
    }
}

/// The recall of target outcomes.
pub fn recall_of(hits: &[TargetHit]) -> Recall {
    let mut counts: BTreeMap<u32, Counts> = BTreeMap::new();
    for h in hits {
        let c = counts.entry(h.obj_id).or_default();
        c.targets += 1;
        c.true_positives += u64::from(h.hit);
    }
    Recall::from_counts(counts)
}
