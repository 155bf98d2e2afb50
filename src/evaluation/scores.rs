//! From the errors of the evaluated estimates to the scores of a run: the
//! greedy matching of estimates to valid ground truths ([`Scorer`]), each
//! criterion's value for every target ([`super::criteria`]), the recalls and
//! average recalls ([`Evaluation`]).

use std::collections::BTreeMap;

use rayon::prelude::*;

use super::criteria::{CRITERIA, MSPD_REFERENCE_WIDTH};
use super::errors::{ErrorSet, EvaluatedEstimate, VSD_TAU_COUNT};
use super::models::EvalModel;
use crate::dataset::{Dataset, ImageGt, ImageId};
use crate::metrics::matching::{
    Counts, Recall, average_recall, bop19_mspd_thresholds, bop19_mssd_thresholds,
    by_decreasing_score, greedy_match_ordered,
};
use crate::metrics::numpy_mean;
use crate::metrics::vsd::bop19_vsd_taus;
use crate::protocol::ProtocolSettings;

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
    /// Valid ground truths per object left without any estimate (counted
    /// as wrong, left out, or scored as the identity pose, as the
    /// protocol's miss rule says).
    pub missed: BTreeMap<u32, u64>,
    /// Of `missed`, those left out of the denominator (not in `targets`)
    /// under [`crate::protocol::MissRule::LeftOut`].
    pub left_out: BTreeMap<u32, u64>,
    /// The vertices drawn for the metrics, when the protocol draws them.
    pub vertex_draws: Vec<VertexDraw>,
    /// Every target (valid ground truth), by image, object and `gt_id`.
    pub target_list: Vec<TargetRef>,
    /// Each criterion's value for every target, in `target_list` order, by
    /// criterion name (every one of [`CRITERIA`]).
    pub target_values: BTreeMap<&'static str, Vec<f64>>,
    /// Recall of each binary criterion (right-or-wrong targets), by name.
    pub recall: BTreeMap<&'static str, Recall>,
    /// Score of each criterion whose targets are not right or wrong (the
    /// per-target AR shares, the AUCs), by name.
    pub scores: BTreeMap<&'static str, Score>,
    /// ADD(-S) recall at each of [`ad_curve_thresholds`].
    pub ad_curve: Vec<Recall>,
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

    /// The ADD(-S) curve of each object with targets: its recall at each of
    /// [`ad_curve_thresholds`].
    pub fn ad_curve_per_object(&self) -> BTreeMap<u32, Vec<f64>> {
        self.targets
            .keys()
            .map(|id| {
                let at = |r: &Recall| r.per_object.get(id).copied().unwrap_or(0.0);
                (*id, self.ad_curve.iter().map(at).collect())
            })
            .collect()
    }
}

/// The vertices one object (or one frame of it) was scored with.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VertexDraw {
    /// The frame, for a draw per frame; `None` for a draw per object.
    pub image: Option<ImageId>,
    /// Object id.
    pub obj_id: u32,
    /// Indices into the model's vertices (file order), increasing.
    pub vertices: Vec<usize>,
}

/// A score of a criterion that is not a recall: per object, the unweighted
/// mean over objects, and over all targets together.
#[derive(Clone, Debug, PartialEq)]
pub struct Score {
    /// The score of each object that has targets.
    pub per_object: BTreeMap<u32, f64>,
    /// Unweighted mean of the per-object scores.
    pub mean_object: f64,
    /// The score of all targets together.
    pub overall: f64,
}

/// One target: a valid ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetRef {
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// The ground truth.
    pub gt_id: usize,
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
pub(super) struct TargetGroup {
    pub(super) image: ImageId,
    pub(super) obj_id: u32,
    /// `gt_id`s of the object in the image and whether each is valid.
    pub(super) gts: Vec<(usize, bool)>,
    /// Indices into the evaluated list.
    pub(super) evaluated: std::ops::Range<usize>,
}

/// The scoring of a set of images, before the criteria.
pub(super) struct Scored {
    /// One group per target.
    pub(super) groups: Vec<TargetGroup>,
    /// The evaluated estimates, in group order.
    pub(super) evaluated: Vec<EvaluatedEstimate>,
    /// Valid ground truths per object left out of the denominator.
    pub(super) left_out: BTreeMap<u32, u64>,
    /// The vertices drawn.
    pub(super) vertex_draws: Vec<VertexDraw>,
}

/// Recalls and average recalls of the target groups.
pub(super) fn score_groups(
    dataset: &Dataset,
    settings: &ProtocolSettings,
    scored: Scored,
    models: BTreeMap<u32, EvalModel>,
    with_depth: bool,
    estimates_read: usize,
) -> Evaluation {
    let Scored {
        groups,
        evaluated,
        left_out,
        vertex_draws,
    } = scored;
    let mut targets = BTreeMap::new();
    let mut missed = BTreeMap::new();
    for g in &groups {
        let n_valid = g.gts.iter().filter(|(_, v)| *v).count() as u64;
        let real = evaluated[g.evaluated.clone()]
            .iter()
            .filter(|e| !e.substitute)
            .count() as u64;
        *targets.entry(g.obj_id).or_insert(0) += n_valid;
        *missed.entry(g.obj_id).or_insert(0) += n_valid.saturating_sub(real);
    }
    for (&obj_id, &n) in &left_out {
        *missed.entry(obj_id).or_insert(0) += n;
    }

    let scorer = Scorer::new(settings, &groups, &evaluated, &models, dataset);
    let target_list = scorer.targets();
    let mut target_values = BTreeMap::new();
    let mut recall = BTreeMap::new();
    let mut scores = BTreeMap::new();
    // Each criterion, and each threshold of the curves below, is a pass of
    // its own over the targets: run side by side (collected in order).
    let per_criterion: Vec<Vec<f64>> = CRITERIA
        .par_iter()
        .map(|criterion| criterion.target_values(&scorer))
        .collect();
    for (criterion, values) in CRITERIA.iter().zip(per_criterion) {
        if criterion.is_binary() {
            recall.insert(criterion.name(), recall_of_outcomes(&target_list, &values));
        } else {
            let aggregate = criterion.aggregate(scorer.protocol().auc_accuracy);
            scores.insert(
                criterion.name(),
                score_per_object(&target_list, &values, |v| aggregate.score(v)),
            );
        }
        target_values.insert(criterion.name(), values);
    }
    let ad_curve = ad_curve_thresholds()
        .par_iter()
        .map(|&th| scorer.recall(&[th], |e, m, _| [e.ad / m.diameter, 0.0]))
        .collect();
    let mssd_recalls: Vec<Recall> = bop19_mssd_thresholds()
        .par_iter()
        .map(|&th| scorer.recall(&[th], |e, m, _| [e.mssd / m.diameter, 0.0]))
        .collect();
    let mspd_recalls: Vec<Recall> = bop19_mspd_thresholds()
        .par_iter()
        .map(|&th| {
            scorer.recall(&[th], |e, _, im| {
                [
                    MSPD_REFERENCE_WIDTH / f64::from(im.camera.width) * e.mspd,
                    0.0,
                ]
            })
        })
        .collect();
    let vsd_recalls: Option<Vec<Vec<Recall>>> = with_depth.then(|| {
        (0..VSD_TAU_COUNT)
            .into_par_iter()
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
        target_list,
        target_values,
        recall,
        scores,
        ad_curve,
        settings: settings.clone(),
        vsd_recalls,
        ar_vsd,
        estimates_read,
        ar_mssd: average_recall(&mssd_recalls),
        ar_mspd: average_recall(&mspd_recalls),
        evaluated,
        targets,
        missed,
        left_out,
        vertex_draws,
        mssd_recalls,
        mspd_recalls,
        models,
    }
}

/// The recall of 0/1 outcomes of `targets`.
fn recall_of_outcomes(targets: &[TargetRef], outcomes: &[f64]) -> Recall {
    let mut counts: BTreeMap<u32, Counts> = BTreeMap::new();
    for (t, &outcome) in targets.iter().zip(outcomes) {
        let c = counts.entry(t.obj_id).or_default();
        c.targets += 1;
        c.true_positives += u64::from(outcome == 1.0);
    }
    Recall::from_counts(counts)
}

/// The score of `values` of `targets` per object, their mean over objects
/// and over all targets, by `score`.
fn score_per_object(targets: &[TargetRef], values: &[f64], score: impl Fn(&[f64]) -> f64) -> Score {
    let mut by_object: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
    for (t, &v) in targets.iter().zip(values) {
        by_object.entry(t.obj_id).or_default().push(v);
    }
    let per_object: BTreeMap<u32, f64> = by_object
        .iter()
        .map(|(&id, values)| (id, score(values)))
        .collect();
    let objects: Vec<f64> = per_object.values().copied().collect();
    Score {
        mean_object: if objects.is_empty() {
            0.0
        } else {
            numpy_mean(&objects)
        },
        overall: score(values),
        per_object,
    }
}

/// The matching of estimates to targets, for the criteria
/// ([`super::criteria::Criterion::target_values`]): one group of ground
/// truths and estimates per target object and image.
pub struct Scorer<'a> {
    settings: &'a ProtocolSettings,
    groups: &'a [TargetGroup],
    evaluated: &'a [EvaluatedEstimate],
    /// What matching each group takes, found once for every criterion and
    /// threshold (a run matches each group about a hundred times).
    matching: Vec<GroupMatching<'a>>,
}

/// One group's model, image, estimates in matching order and valid flags,
/// and where its ground truths start among all groups'.
struct GroupMatching<'a> {
    model: &'a EvalModel,
    image: &'a ImageGt,
    by_score: Vec<usize>,
    valid: Vec<bool>,
    first_gt: usize,
}

impl<'a> Scorer<'a> {
    /// The scorer of `groups`, whose estimates `evaluated` are of objects
    /// of `models` in images of `dataset`.
    fn new(
        settings: &'a ProtocolSettings,
        groups: &'a [TargetGroup],
        evaluated: &'a [EvaluatedEstimate],
        models: &'a BTreeMap<u32, EvalModel>,
        dataset: &'a Dataset,
    ) -> Self {
        let mut first_gt = 0;
        let matching = groups
            .iter()
            .map(|g| {
                let scores: Vec<f64> = evaluated[g.evaluated.clone()]
                    .iter()
                    .map(|e| e.score)
                    .collect();
                let group = GroupMatching {
                    model: &models[&g.obj_id],
                    image: &dataset.images[&g.image],
                    by_score: by_decreasing_score(&scores),
                    valid: g.gts.iter().map(|&(_, v)| v).collect(),
                    first_gt,
                };
                first_gt += g.gts.len();
                group
            })
            .collect();
        Scorer {
            settings,
            groups,
            evaluated,
            matching,
        }
    }
}

impl Scorer<'_> {
    /// The protocol the targets are scored under.
    pub fn protocol(&self) -> &ProtocolSettings {
        self.settings
    }

    /// Every target (valid ground truth), in the order of all outcomes.
    pub fn targets(&self) -> Vec<TargetRef> {
        self.groups
            .iter()
            .flat_map(|g| {
                g.gts
                    .iter()
                    .filter(|(_, v)| *v)
                    .map(|&(gt_id, _)| TargetRef {
                        image: g.image,
                        obj_id: g.obj_id,
                        gt_id,
                    })
            })
            .collect()
    }

    /// The estimate matched to each ground truth of each group (index into
    /// the group's estimates) by greedy matching under `thresholds` of the
    /// normalised `error`: the groups' ground truths one after another
    /// (group `g`'s from its `first_gt`).
    fn matches(
        &self,
        thresholds: &[f64],
        error: &impl Fn(&ErrorSet, &EvalModel, &ImageGt) -> [f64; 2],
    ) -> Vec<Option<usize>> {
        let gt_count = self.groups.iter().map(|g| g.gts.len()).sum();
        let mut matched = vec![None; gt_count];
        let mut taken = Vec::new();
        for (g, m) in self.groups.iter().zip(&self.matching) {
            let ests = &self.evaluated[g.evaluated.clone()];
            taken.clear();
            taken.resize(m.valid.len(), false);
            greedy_match_ordered(
                &m.by_score,
                &m.valid,
                &mut taken,
                thresholds,
                |e, k| error(&ests[e].errors[k].1, m.model, m.image),
                |e, k| matched[m.first_gt + k] = Some(e),
            );
        }
        matched
    }

    /// Whether each target (valid ground truth) is matched by an estimate
    /// whose normalised error `error` is below `thresholds`.
    pub fn hits(
        &self,
        thresholds: &[f64],
        error: impl Fn(&ErrorSet, &EvalModel, &ImageGt) -> [f64; 2],
    ) -> Vec<TargetHit> {
        let matches = self.matches(thresholds, &error);
        let mut hits = Vec::new();
        for (g, m) in self.groups.iter().zip(&self.matching) {
            let matched = &matches[m.first_gt..m.first_gt + g.gts.len()];
            hits.extend(g.gts.iter().zip(matched).filter(|((_, v), _)| *v).map(
                |(&(gt_id, _), m)| TargetHit {
                    image: g.image,
                    obj_id: g.obj_id,
                    gt_id,
                    hit: m.is_some(),
                },
            ));
        }
        hits
    }

    /// Each target's `error` (an error, not normalised) of the estimate
    /// matched to it, estimates taken greedily by score with no threshold;
    /// infinite for a target that none is matched to.
    pub fn matched_errors(
        &self,
        error: impl Fn(&ErrorSet, &EvalModel, &ImageGt) -> f64,
    ) -> Vec<f64> {
        let pair = |e: &ErrorSet, m: &EvalModel, im: &ImageGt| [error(e, m, im), 0.0];
        let matches = self.matches(&[f64::INFINITY], &pair);
        let mut errors = Vec::new();
        for (g, m) in self.groups.iter().zip(&self.matching) {
            let ests = &self.evaluated[g.evaluated.clone()];
            let matched = &matches[m.first_gt..m.first_gt + g.gts.len()];
            errors.extend(
                g.gts
                    .iter()
                    .enumerate()
                    .filter(|(_, (_, v))| *v)
                    .map(|(k, _)| {
                        matched[k].map_or(f64::INFINITY, |e| {
                            error(&ests[e].errors[k].1, m.model, m.image)
                        })
                    }),
            );
        }
        errors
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
