//! Scoring saved pose estimates against a dataset's ground truth, as the BOP
//! toolkit's `eval_calc_errors.py` and `eval_calc_scores.py` do.
//!
//! 1. For each target (image, object, `inst_count`), the `inst_count`
//!    estimates of that object with the highest scores are evaluated (ties
//!    keep file order); the others are ignored.
//! 2. Each evaluated estimate gets every error ([`ErrorSet`]) against every
//!    ground truth of its object in the image, in parallel over estimates.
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

use crate::dataset::{Dataset, ImageGt, ImageId};
use crate::error::{Error, Result};
use crate::estimates::Estimate;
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
#[derive(Clone, Copy, Debug, PartialEq)]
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
#[derive(Clone, Debug, PartialEq)]
pub struct EvaluatedEstimate {
    /// Index of the estimate in the input.
    pub input_index: usize,
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// Confidence score.
    pub score: f64,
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

/// Scores `estimates` (read from `source`, named in errors) on `dataset`.
pub fn evaluate(
    dataset: &Dataset,
    estimates: &[Estimate],
    source: &Path,
    settings: &ProtocolSettings,
    progress: &dyn Progress,
) -> Result<Evaluation> {
    for e in estimates {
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
    }
    let mut by_target: BTreeMap<(ImageId, u32), Vec<usize>> = BTreeMap::new();
    for (i, e) in estimates.iter().enumerate() {
        by_target.entry((e.image, e.obj_id)).or_default().push(i);
    }

    let valid = valid_ground_truths(dataset);
    let mut groups = Vec::with_capacity(dataset.targets.len());
    let mut jobs: Vec<usize> = Vec::new();
    for target in &dataset.targets {
        let image = &dataset.images[&target.image];
        let gts = image
            .instances
            .iter()
            .enumerate()
            .filter(|(_, g)| g.obj_id == target.obj_id)
            .map(|(gt_id, _)| (gt_id, valid[&target.image][gt_id]))
            .collect();
        let start = jobs.len();
        if let Some(candidates) = by_target.get(&(target.image, target.obj_id)) {
            let mut sorted = candidates.clone();
            sorted.sort_by(|&a, &b| estimates[b].score.total_cmp(&estimates[a].score));
            sorted.truncate(target.inst_count as usize);
            jobs.extend(sorted);
        }
        groups.push(TargetGroup {
            image: target.image,
            obj_id: target.obj_id,
            gts,
            evaluated: start..jobs.len(),
        });
    }

    let obj_ids: BTreeSet<u32> = dataset.targets.iter().map(|t| t.obj_id).collect();
    let models = load_eval_models(dataset, settings, &obj_ids)?;

    progress.begin("scoring estimates", jobs.len() as u64);
    let evaluated: Vec<EvaluatedEstimate> = jobs
        .par_iter()
        .map(|&i| {
            let est = &estimates[i];
            let image = &dataset.images[&est.image];
            let model = &models[&est.obj_id];
            let errors = image
                .instances
                .iter()
                .enumerate()
                .filter(|(_, g)| g.obj_id == est.obj_id)
                .map(|(gt_id, g)| (gt_id, pair_errors(model, image, settings, est, &g.pose)))
                .collect();
            progress.advance(1);
            EvaluatedEstimate {
                input_index: i,
                image: est.image,
                obj_id: est.obj_id,
                score: est.score,
                errors,
            }
        })
        .collect();
    progress.end();

    let with_depth = dataset
        .targets
        .iter()
        .all(|t| dataset.images[&t.image].files.depth.is_some());
    let mut evaluated = evaluated;
    if with_depth {
        add_vsd(dataset, estimates, &models, &mut evaluated, progress)?;
    }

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
    Ok(Evaluation {
        target_hits,
        ad_curve,
        target_ar,
        settings: settings.clone(),
        vsd_recalls,
        ar_vsd,
        estimates_read: estimates.len(),
        ar_mssd: average_recall(&mssd_recalls),
        ar_mspd: average_recall(&mspd_recalls),
        evaluated,
        targets,
        missed,
        recall,
        mssd_recalls,
        mspd_recalls,
        models,
    })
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

/// Computes the VSD of every evaluated pair, one image at a time: the test
/// depth is decoded once, each ground truth is rendered once, each estimate
/// once (and only when some ground truth's sphere projection overlaps it).
fn add_vsd(
    dataset: &Dataset,
    estimates: &[Estimate],
    models: &BTreeMap<u32, EvalModel>,
    evaluated: &mut [EvaluatedEstimate],
    progress: &dyn Progress,
) -> Result<()> {
    for m in models.values() {
        if m.mesh.faces.is_empty() {
            return Err(Error::data(
                &m.path,
                "mesh has no faces, so it cannot be rendered for VSD",
            ));
        }
    }
    let mut by_image: BTreeMap<ImageId, Vec<usize>> = BTreeMap::new();
    for (i, e) in evaluated.iter().enumerate() {
        by_image.entry(e.image).or_default().push(i);
    }
    let taus = bop19_vsd_taus();
    progress.begin("VSD (rendering)", by_image.len() as u64);
    let per_image: Vec<Vec<(usize, usize, [f64; VSD_TAU_COUNT])>> = by_image
        .par_iter()
        .map(|(image_id, indices)| {
            let image = &dataset.images[image_id];
            let camera = &image.camera;
            let depth = image.read_depth(*image_id)?;
            let dist_test = depth_to_distance(&depth, camera);
            let mut gt_dist: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
            let mut out = Vec::new();
            for &i in indices {
                let ev = &evaluated[i];
                let model = &models[&ev.obj_id];
                let est_pose = estimates[ev.input_index].pose;
                let mut est_dist: Option<Vec<f64>> = None;
                for &(gt_id, _) in &ev.errors {
                    let gt_pose = image.instances[gt_id].pose;
                    let radius = 0.5 * model.diameter;
                    let mut errors = [1.0; VSD_TAU_COUNT];
                    if sphere_projections_overlap(
                        radius,
                        &est_pose.translation,
                        &gt_pose.translation,
                    ) {
                        let g = gt_dist.entry(gt_id).or_insert_with(|| {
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
                        let v = vsd(&dist_test, g, e, VSD_DELTA_MM, &taus, model.diameter);
                        errors.copy_from_slice(&v);
                    }
                    out.push((i, gt_id, errors));
                }
            }
            progress.advance(1);
            Ok(out)
        })
        .collect::<Result<_>>()?;
    progress.end();
    for (i, gt_id, errors) in per_image.into_iter().flatten() {
        if let Some((_, e)) = evaluated[i].errors.iter_mut().find(|(g, _)| *g == gt_id) {
            e.vsd = Some(errors);
        }
    }
    Ok(())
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
