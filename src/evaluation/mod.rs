//! Scoring saved pose estimates against a dataset's ground truth, as the BOP
//! toolkit's `eval_calc_errors.py` and `eval_calc_scores.py` do.
//!
//! 1. For each target (image, object, `inst_count`), the `inst_count`
//!    estimates of that object with the highest scores are evaluated (ties
//!    keep file order); the others are ignored (`candidates`, which keeps
//!    only these while the estimates stream in).
//! 2. Each evaluated estimate gets every error ([`errors`]) against every
//!    ground truth of its object in the image, in parallel over targets
//!    taken object by object ([`Scoring::score_images`], on any subset of
//!    the images).
//! 3. The valid ground truths of an image are, per target object, its
//!    `inst_count` most visible instances.
//! 4. For each criterion ([`criteria`]), estimates are matched greedily to
//!    valid ground truths (`crate::metrics::matching::greedy_match`) and
//!    every target gets its value; recall is matches over valid ground
//!    truths (`scores`). A target without an estimate counts as the
//!    protocol's miss rule says ([`crate::protocol::MissRule`]): wrong, left
//!    out of the denominator, or scored as the identity pose.

pub(crate) mod candidates;
pub mod criteria;
pub mod detection;
pub mod errors;
mod models;
pub(crate) mod scores;

pub use candidates::Candidates;
pub use criteria::{CRITERIA, Criterion, criterion};
pub use errors::{ErrorSet, EvaluatedEstimate, VSD_TAU_COUNT};
pub use models::{EvalModel, load_eval_models};
pub use scores::{
    Evaluation, Score, TargetHit, TargetRef, VertexDraw, ad_curve_thresholds, recall_of,
};

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use rayon::prelude::*;

use crate::cache::{Cache, Key};
use crate::dataset::{Dataset, ImageGt, ImageId, Target};
use crate::error::{Error, Result};
use crate::estimates::Estimate;
use crate::math::Pose;
use crate::metrics::vsd::{
    DistanceWindow, TestDistance, VSD_DELTA_MM, bop19_vsd_taus, sphere_projections_overlap, vsd,
};
use crate::progress::Progress;
use crate::protocol::{MissRule, PointSelection, ProtocolSettings};
use crate::render::{depth_window_cached, mesh_key, render_depth_window};
use candidates::inst_counts;
use errors::{ScoredPoints, pair_errors};
use scores::{Scored, TargetGroup, score_groups};

/// Images scored between two progress reports of [`evaluate_candidates`].
const PROGRESS_IMAGES: usize = 64;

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
    /// Where the ground truths' depth renders (VSD) are kept between runs.
    cache: Cache,
    /// Each model's key for its cached renders (VSD only).
    mesh_keys: BTreeMap<u32, Key>,
}

/// Whether every target's image of `dataset` has depth: then the scoring
/// computes VSD, rendering the models.
fn has_depth(dataset: &Dataset) -> bool {
    (dataset.targets.iter()).all(|t| dataset.images[&t.image].files.depth.is_some())
}

impl<'a> Scoring<'a> {
    /// Loads what scoring `dataset` under `settings` needs: the meshes'
    /// faces only where it renders (VSD, on a dataset with depth).
    pub fn new(dataset: &'a Dataset, settings: &ProtocolSettings) -> Result<Self> {
        let obj_ids: BTreeSet<u32> = dataset.targets.iter().map(|t| t.obj_id).collect();
        let with_faces = has_depth(dataset);
        let models = models::load_models(dataset, settings, &obj_ids, usize::MAX, with_faces)?;
        Self::with_models(dataset, settings, models)
    }

    /// Scoring of `dataset` under `settings` with the models of its target
    /// objects already loaded ([`load_eval_models`]): what a scorer that
    /// scores many sets of estimates on one dataset builds each time.
    pub fn with_models(
        dataset: &'a Dataset,
        settings: &ProtocolSettings,
        models: BTreeMap<u32, EvalModel>,
    ) -> Result<Self> {
        let with_depth = has_depth(dataset);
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
        let mesh_keys = if with_depth {
            models
                .par_iter()
                .map(|(&obj_id, m)| (obj_id, mesh_key(&m.mesh)))
                .collect()
        } else {
            BTreeMap::new()
        };
        Ok(Scoring {
            dataset,
            settings: settings.clone(),
            valid: valid_ground_truths(dataset),
            models,
            targets_by_image,
            inst_counts: inst_counts(dataset),
            with_depth,
            cache: Cache::from_environment(),
            mesh_keys,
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
    ///
    /// The targets are scored object by object, in parallel, so that a
    /// thread measures one model's estimates one after another while that
    /// model's points, graph and grid stay in its caches (where other work
    /// shares the machine's caches, LM-O's five errors took 15 % less time
    /// than image by image, 0.61 against 0.72 s; on a quiet machine, as
    /// long); then each image's VSD, which reads the image's depth once.
    pub fn score_images(
        &self,
        images: &[ImageId],
        candidates: &Candidates,
    ) -> Result<Vec<EvaluatedEstimate>> {
        let targets: Vec<(ImageId, &Target)> = images
            .iter()
            .flat_map(|&id| {
                let of_image = self.targets_by_image.get(&id).into_iter().flatten();
                of_image.map(move |&t| (id, t))
            })
            .collect();
        let mut by_object: Vec<usize> = (0..targets.len()).collect();
        by_object.sort_by_key(|&k| targets[k].1.obj_id);
        let mut scored: Vec<(usize, Vec<EvaluatedEstimate>)> = by_object
            .par_iter()
            .map(|&k| (k, self.score_target(targets[k].0, targets[k].1, candidates)))
            .collect();
        scored.sort_unstable_by_key(|&(k, _)| k);
        let mut per_image: Vec<(ImageId, Vec<EvaluatedEstimate>)> = Vec::new();
        for (k, evaluated) in scored {
            let id = targets[k].0;
            match per_image.last_mut() {
                Some((last, of_image)) if *last == id => of_image.extend(evaluated),
                _ => per_image.push((id, evaluated)),
            }
        }
        if self.with_depth {
            per_image
                .par_iter_mut()
                .filter(|(_, evaluated)| !evaluated.is_empty())
                .try_for_each(|(id, evaluated)| {
                    self.add_vsd(*id, &self.dataset.images[id], evaluated)
                })?;
        }
        Ok(per_image.into_iter().flat_map(|(_, e)| e).collect())
    }

    /// Every error of each kept estimate of `target` (in image `id`), and
    /// of the identity poses the miss rule puts in place of missing ones,
    /// against each ground truth of its object, VSD left for
    /// [`Self::add_vsd`].
    fn score_target(
        &self,
        id: ImageId,
        target: &Target,
        candidates: &Candidates,
    ) -> Vec<EvaluatedEstimate> {
        let image = &self.dataset.images[&id];
        let model = &self.models[&target.obj_id];
        let kept = candidates.of_target(id, target.obj_id);
        let substitutes = match self.settings.misses {
            MissRule::Identity => (target.inst_count as usize).saturating_sub(kept.len()),
            MissRule::Count | MissRule::LeftOut => 0,
        };
        if kept.is_empty() && substitutes == 0 {
            return Vec::new();
        }
        let frame = match self.settings.points {
            PointSelection::DrawnPerFrame { count } => {
                Some(model.frame_points(count, self.settings.seed, id.im_id, target.obj_id))
            }
            PointSelection::AllVertices | PointSelection::DrawnPerObject { .. } => None,
        };
        let points = match &frame {
            Some(f) => ScoredPoints {
                points: &f.points,
                index: &f.index,
            },
            None => ScoredPoints {
                points: &model.points,
                index: &model.index,
            },
        };
        let identity = Estimate {
            image: id,
            obj_id: target.obj_id,
            score: f64::MIN,
            pose: Pose::identity(),
            time: -1.0,
            line: 0,
        };
        let scored = kept
            .iter()
            .map(|e| (e, false))
            .chain(std::iter::repeat_n((&identity, true), substitutes));
        let mut evaluated = Vec::new();
        for (est, substitute) in scored {
            let errors = image
                .instances
                .iter()
                .enumerate()
                .filter(|(_, g)| g.obj_id == est.obj_id)
                .map(|(gt_id, g)| {
                    (
                        gt_id,
                        pair_errors(model, &points, image, &self.settings, est, &g.pose),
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
                substitute,
            });
        }
        evaluated
    }

    /// Computes the VSD of every evaluated pair of one image: the test depth
    /// is decoded once, each ground truth rendered once (or read from the
    /// cache, where an earlier run rendered it), each estimate once (and
    /// only when some ground truth's sphere projection overlaps it).
    fn add_vsd(
        &self,
        id: ImageId,
        image: &ImageGt,
        evaluated: &mut [EvaluatedEstimate],
    ) -> Result<()> {
        let camera = &image.camera;
        let taus = bop19_vsd_taus();
        let depth = image.read_depth(id)?;
        let test = TestDistance::new(&depth, camera);
        let mut gt_dist: BTreeMap<usize, DistanceWindow> = BTreeMap::new();
        for ev in evaluated {
            let model = &self.models[&ev.obj_id];
            let radius = 0.5 * model.diameter;
            let est_pose = ev.pose;
            let mut est_dist: Option<DistanceWindow> = None;
            for (gt_id, errors) in &mut ev.errors {
                let gt_pose = image.instances[*gt_id].pose;
                let mut vsd_errors = [1.0; VSD_TAU_COUNT];
                // A substitute identity pose sits at the camera centre: wrong.
                if !ev.substitute
                    && sphere_projections_overlap(
                        radius,
                        &est_pose.translation,
                        &gt_pose.translation,
                    )
                {
                    let g = gt_dist.entry(*gt_id).or_insert_with(|| {
                        let mesh_key = &self.mesh_keys[&ev.obj_id];
                        DistanceWindow::of(
                            &depth_window_cached(
                                camera,
                                &model.mesh,
                                mesh_key,
                                &gt_pose,
                                &self.cache,
                            ),
                            camera,
                        )
                    });
                    let e = est_dist.get_or_insert_with(|| {
                        DistanceWindow::of(
                            &render_depth_window(camera, &model.mesh, &est_pose).into(),
                            camera,
                        )
                    });
                    vsd_errors.copy_from_slice(&vsd(
                        &test,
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
        let mut left_out: BTreeMap<u32, u64> = BTreeMap::new();
        let mut next = 0;
        for target in dataset.targets.iter().filter(|t| images.contains(&t.image)) {
            let mut gts: Vec<(usize, bool)> = dataset.images[&target.image]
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
            if self.settings.misses == MissRule::LeftOut && start == next {
                let lost = gts.iter().filter(|(_, valid)| *valid).count() as u64;
                *left_out.entry(target.obj_id).or_default() += lost;
                for gt in &mut gts {
                    gt.1 = false;
                }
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
        let vertex_draws = self.vertex_draws(&groups);
        Ok(score_groups(
            dataset,
            &self.settings,
            Scored {
                groups,
                evaluated,
                left_out,
                vertex_draws,
            },
            self.models,
            self.with_depth,
            estimates_read,
        ))
    }

    /// The vertices each object, or each scored frame and object, was
    /// scored with, when the protocol draws them.
    fn vertex_draws(&self, groups: &[TargetGroup]) -> Vec<VertexDraw> {
        match self.settings.points {
            PointSelection::AllVertices => Vec::new(),
            PointSelection::DrawnPerObject { .. } => self
                .models
                .iter()
                .filter_map(|(&obj_id, m)| {
                    m.drawn.as_ref().map(|v| VertexDraw {
                        image: None,
                        obj_id,
                        vertices: v.clone(),
                    })
                })
                .collect(),
            PointSelection::DrawnPerFrame { count } => groups
                .iter()
                .filter(|g| !g.evaluated.is_empty())
                .map(|g| VertexDraw {
                    image: Some(g.image),
                    obj_id: g.obj_id,
                    vertices: self.models[&g.obj_id].frame_indices(
                        count,
                        self.settings.seed,
                        g.image.im_id,
                        g.obj_id,
                    ),
                })
                .collect(),
        }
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
    for chunk in images.chunks(PROGRESS_IMAGES) {
        evaluated.extend(scoring.score_images(chunk, candidates)?);
        progress.advance(chunk.len() as u64);
    }
    progress.end();
    scoring.aggregate(&images.into_iter().collect(), evaluated, candidates.read)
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
