//! The method of the paper as a pipeline: segmented RGB-D in, pose out.
//!
//! For each target instance: its visible mask (the dataset's, or a
//! predicted one), N points of its depth ([`crate::observation`]), the unit vectors
//! of a [`DirectionModel`] (in batches), RANSAC voting of each keypoint
//! ([`voting`]), the weighted least-squares pose from the model keypoints to
//! the voted ones ([`pose_fit`]), and optionally ICP against the observed
//! points ([`icp`]).
//!
//! A [`Pipeline`] solves a set of images at a time (the caller's blocks
//! bound the memory): their images are decoded and sampled in parallel, then
//! their instances go through the model in batches, in parallel. Every
//! random draw is seeded per instance, and batches are formed within the set
//! in a fixed order, so the poses do not depend on the thread count. An
//! instance that cannot be solved (no points, too few
//! voted keypoints, collinear keypoints) is a recorded failure with its
//! stage and reason; it gives no estimate, so it counts as a miss.

pub mod icp;
pub mod pose_fit;
pub mod refine;
pub mod refine_net;
pub mod voting;

pub use refine::Refiner;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::backend::DirectionModel;
use crate::dataset::{Dataset, ImageGt, ImageId};
use crate::error::{Error, Result};
use crate::estimates::Estimate;
use crate::image_io::{read_mask_png, read_segnet_label};
use crate::keypoints::KeypointsFile;
use crate::math::{Point3, Pose, Vector3};
use crate::observation::{Observation, RgbCrop, instance_seed, sample_points};
use pose_fit::fit_pose;
use refine::{PoseRefiner, RefineInput};
use voting::{VotedKeypoint, VotingSettings, vote_keypoint};

/// Mixed into the seed so that voting and point sampling draw independent streams.
const VOTING_STREAM: u64 = 0x766F_7469_6E67;

/// Where the instance masks come from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MaskSource {
    /// The dataset's visible masks (`mask_visib`, or `mask` of `Linemod_preprocessed`).
    Dataset,
    /// Predicted segmentations: `DIR/{scene_id:06}/{im_id:06}_{obj_id:06}.png`,
    /// non-zero pixels belong to the object; a missing file is a missed
    /// detection. One mask per object and image, so an object with several
    /// target instances in an image gets one estimate.
    Predicted(PathBuf),
    /// DenseFusion's predicted segmentations (`segnet_results`):
    /// `DIR/{obj_id:02}_label/{im_id:04}_label.png`, 8-bit grey, 255 = the
    /// object; a missing file is a missed detection.
    Segnet(PathBuf),
}

impl MaskSource {
    /// Predicted masks in `dir`: DenseFusion's `segnet_results` layout when
    /// `dir` holds an `NN_label` folder, else posebench's own.
    pub fn predicted(dir: PathBuf) -> Self {
        let segnet = std::fs::read_dir(&dir).is_ok_and(|entries| {
            entries.flatten().any(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                e.path().is_dir()
                    && name.len() == 8
                    && name.ends_with("_label")
                    && name[..2].bytes().all(|b| b.is_ascii_digit())
            })
        });
        if segnet {
            MaskSource::Segnet(dir)
        } else {
            MaskSource::Predicted(dir)
        }
    }

    /// The predicted mask file of an object in an image in the source's
    /// layout; `None` for the dataset's own masks.
    pub fn predicted_file(&self, image: ImageId, obj_id: u32) -> Option<PathBuf> {
        match self {
            MaskSource::Dataset => None,
            MaskSource::Predicted(dir) => Some(
                dir.join(format!("{:06}", image.scene_id))
                    .join(format!("{:06}_{obj_id:06}.png", image.im_id)),
            ),
            MaskSource::Segnet(dir) => Some(
                dir.join(format!("{obj_id:02}_label"))
                    .join(format!("{:04}_label.png", image.im_id)),
            ),
        }
    }

    /// Decodes a predicted mask file as the source's layout defines it.
    fn read_predicted(&self, path: &Path, size: (u32, u32)) -> Result<Vec<bool>> {
        match self {
            MaskSource::Segnet(_) => read_segnet_label(path, Some(size)),
            MaskSource::Dataset | MaskSource::Predicted(_) => read_mask_png(path, Some(size)),
        }
    }

    /// The source in words, as `summary.json` states it.
    pub fn describe(&self) -> String {
        match self {
            MaskSource::Dataset => "dataset visible masks".to_string(),
            MaskSource::Predicted(dir) => format!("predicted: {}", dir.display()),
            MaskSource::Segnet(dir) => {
                format!("predicted, DenseFusion's segnet_results: {}", dir.display())
            }
        }
    }
}

/// Settings of the pipeline.
#[derive(Clone, Debug)]
pub struct PipelineSettings {
    /// Points sampled per instance (the paper's N).
    pub points: usize,
    /// Seed of the point sampling and the voting.
    pub seed: u64,
    /// The voting.
    pub voting: VotingSettings,
    /// Refiners applied after the pose fit, in order (none: the fitted pose).
    pub refiners: Vec<Refiner>,
    /// Where the masks come from.
    pub masks: MaskSource,
}

/// A fixed stage of the pipeline, for timings and failures (the refiners
/// after them are timed by their own names).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Stage {
    /// Decoding the RGB, depth and mask images (per image).
    Load,
    /// Sampling and back-projecting the points, cropping the RGB.
    Sample,
    /// The direction model (batch time shared among its instances).
    Network,
    /// Keypoint voting.
    Voting,
    /// The weighted least-squares pose.
    Pose,
}

impl Stage {
    /// The stage's name in outputs.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Load => "load",
            Stage::Sample => "sample",
            Stage::Network => "network",
            Stage::Voting => "voting",
            Stage::Pose => "pose",
        }
    }
}

/// The seconds of one stage, by its name: per image for `load`, per
/// instance for the others.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageSeconds {
    /// The stage's name ([`Stage::name`], or a refiner's).
    pub stage: String,
    /// The seconds of each image or instance.
    pub seconds: Vec<f64>,
}

/// One solved instance: its pose and how it was found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolvedInstance {
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// The ground-truth instance whose mask was used.
    pub gt_id: usize,
    /// The estimated pose.
    pub pose: Pose,
    /// Confidence: the votes of all keypoints over `points * (K + 1)`.
    pub score: f64,
    /// Each keypoint's vote (`None` where voting failed).
    pub keypoints: Vec<Option<VotedKeypoint>>,
    /// Iterations of the refiners, when refined.
    pub icp_iterations: Option<usize>,
}

/// An instance the pipeline could not solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InstanceFailure {
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// The ground-truth instance it is for.
    pub gt_id: usize,
    /// Where it failed.
    pub stage: Stage,
    /// Why.
    pub reason: String,
}

/// The result of a pipeline run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PipelineRun {
    /// The solved instances, by image and `gt_id`.
    pub solved: Vec<SolvedInstance>,
    /// The failed instances, by image and `gt_id`.
    pub failures: Vec<InstanceFailure>,
    /// Seconds per image spent on each image (load and all its instances).
    pub image_seconds: BTreeMap<ImageId, f64>,
    /// Seconds of each stage, in the pipeline's order.
    pub stage_seconds: Vec<StageSeconds>,
    /// Wall time of the whole run (s).
    pub wall_seconds: f64,
}

impl PipelineRun {
    /// The solved poses as estimates; `time` is the image's seconds, or -1
    /// when `omit_times`.
    pub fn estimates(&self, omit_times: bool) -> Vec<Estimate> {
        self.solved
            .iter()
            .map(|s| Estimate {
                image: s.image,
                obj_id: s.obj_id,
                score: s.score,
                pose: s.pose,
                time: if omit_times {
                    -1.0
                } else {
                    self.image_seconds.get(&s.image).copied().unwrap_or(-1.0)
                },
                line: 0,
            })
            .collect()
    }

    /// Appends `later`, the run of images after this run's: the lists
    /// follow each other and the wall times add up.
    pub fn append(&mut self, later: PipelineRun) {
        self.solved.extend(later.solved);
        self.failures.extend(later.failures);
        self.image_seconds.extend(later.image_seconds);
        for stage in later.stage_seconds {
            self.push_seconds(&stage.stage, stage.seconds);
        }
        self.wall_seconds += later.wall_seconds;
    }

    /// Instances attempted.
    pub fn instance_count(&self) -> usize {
        self.solved.len() + self.failures.len()
    }

    /// Adds `seconds` to the stage named `stage` (a new last stage if it is
    /// not there yet).
    fn push_seconds(&mut self, stage: &str, seconds: impl IntoIterator<Item = f64>) {
        match self.stage_seconds.iter_mut().find(|s| s.stage == stage) {
            Some(s) => s.seconds.extend(seconds),
            None => self.stage_seconds.push(StageSeconds {
                stage: stage.to_string(),
                seconds: seconds.into_iter().collect(),
            }),
        }
    }
}

/// Everything one instance needs after the model has run.
struct Solver<'a> {
    keypoints: &'a KeypointsFile,
    settings: &'a PipelineSettings,
}

/// An image's observations, before the model.
struct ObservedImage {
    image: ImageId,
    load_seconds: f64,
    observations: Vec<(Observation, f64)>,
    failures: Vec<InstanceFailure>,
}

/// The outcome of one instance after the model, with the seconds of each
/// stage it went through (by name, in order).
struct Outcome {
    result: std::result::Result<SolvedInstance, InstanceFailure>,
    seconds: Vec<(&'static str, f64)>,
}

/// The method's pipeline, set up for one dataset, model and keypoints: any
/// set of images can then be solved on its own ([`Pipeline::solve_images`]).
/// Batches are formed only within the images given, in a fixed order, and
/// every random draw is seeded per instance, so the poses of a set of images
/// depend neither on the thread count nor on what else is solved.
pub struct Pipeline<'a> {
    dataset: &'a Dataset,
    model: &'a dyn DirectionModel,
    solver: Solver<'a>,
    refiners: Vec<Box<dyn PoseRefiner>>,
    object_rows: BTreeMap<u32, usize>,
    wanted: BTreeMap<ImageId, Vec<(usize, u32)>>,
}

impl<'a> Pipeline<'a> {
    /// Checks that `model`, `keypoints` and `settings` fit `dataset` and
    /// loads what refinement needs.
    pub fn new(
        dataset: &'a Dataset,
        model: &'a dyn DirectionModel,
        keypoints: &'a KeypointsFile,
        settings: &'a PipelineSettings,
    ) -> Result<Self> {
        if settings.points == 0 {
            return Err(Error::setting("points", 0, "must be at least 1"));
        }
        if model.keypoint_count() != keypoints.k + 1 {
            return Err(Error::Config(format!(
                "the model predicts {} vectors per point but the keypoints are K + 1 = {}",
                model.keypoint_count(),
                keypoints.k + 1
            )));
        }
        let wanted = dataset.target_instances();
        for (_, obj_id) in wanted.values().flatten() {
            if !keypoints.objects.contains_key(obj_id) {
                return Err(Error::Config(format!(
                    "the keypoints have no object {obj_id}, which the dataset's targets need"
                )));
            }
        }
        let obj_ids: BTreeSet<u32> = wanted.values().flatten().map(|&(_, o)| o).collect();
        let refiners = settings
            .refiners
            .iter()
            .map(|r| r.build(dataset, &obj_ids, settings.points))
            .collect::<Result<_>>()?;
        Ok(Pipeline {
            dataset,
            model,
            solver: Solver {
                keypoints,
                settings,
            },
            refiners,
            object_rows: object_rows(keypoints),
            wanted,
        })
    }

    /// Solves the target instances of `images` (images without targets are
    /// skipped): their decoding and sampling in parallel, then the model in
    /// batches, in parallel. `wall_seconds` of the result is this call's.
    pub fn solve_images(&self, images: &[ImageId]) -> Result<PipelineRun> {
        let start = Instant::now();
        let settings = self.solver.settings;
        let model = self.model;
        let colours =
            model.crop_size().is_some() || self.refiners.iter().any(|r| r.needs_colours());
        let observed: Vec<ObservedImage> = images
            .par_iter()
            .filter_map(|id| self.wanted.get(id).map(|list| (id, list)))
            .map(|(id, list)| {
                observe_image(
                    *id,
                    &self.dataset.images[id],
                    list,
                    &self.object_rows,
                    model.crop_size(),
                    colours,
                    settings,
                )
            })
            .collect::<Result<_>>()?;
        let flat: Vec<&(Observation, f64)> = observed
            .iter()
            .flat_map(|o| o.observations.iter())
            .collect();
        let outcomes: Vec<Vec<(Outcome, f64)>> = flat
            .par_chunks(model.batch_size().max(1))
            .map(|batch| {
                let observations: Vec<&Observation> = batch.iter().map(|o| &o.0).collect();
                let t = Instant::now();
                let vectors = model.predict(&observations)?;
                let network = t.elapsed().as_secs_f64() / batch.len() as f64;
                if vectors.len() != batch.len() {
                    return Err(Error::Config(format!(
                        "the model answered {} instances for a batch of {}",
                        vectors.len(),
                        batch.len()
                    )));
                }
                let mut outcomes: Vec<Outcome> = observations
                    .iter()
                    .zip(vectors)
                    .map(|(o, v)| self.solver.solve(o, &v))
                    .collect::<Result<_>>()?;
                self.refine(&observations, &mut outcomes)?;
                Ok(outcomes.into_iter().map(|o| (o, network)).collect())
            })
            .collect::<Result<_>>()?;
        let mut run = PipelineRun::default();
        let mut outcomes = outcomes.into_iter().flatten();
        for image in observed {
            let mut seconds = image.load_seconds;
            run.push_seconds(Stage::Load.name(), [image.load_seconds]);
            let mut failures = image.failures;
            let mut solved = Vec::new();
            for (_, sample_seconds) in &image.observations {
                let (outcome, network) = outcomes
                    .next()
                    .ok_or_else(|| Error::Internal("an outcome is missing".into()))?;
                match outcome.result {
                    Ok(s) => solved.push(s),
                    Err(f) => failures.push(f),
                }
                run.push_seconds(Stage::Sample.name(), [*sample_seconds]);
                run.push_seconds(Stage::Network.name(), [network]);
                for &(stage, s) in &outcome.seconds {
                    run.push_seconds(stage, [s]);
                }
                seconds +=
                    sample_seconds + network + outcome.seconds.iter().map(|(_, s)| s).sum::<f64>();
            }
            failures.sort_by_key(|f| f.gt_id);
            run.failures.extend(failures);
            run.solved.extend(solved);
            run.image_seconds.insert(image.image, seconds);
        }
        run.wall_seconds = start.elapsed().as_secs_f64();
        Ok(run)
    }
}

/// The row of each object in the keypoints (a network's `obj_index`).
fn object_rows(keypoints: &KeypointsFile) -> BTreeMap<u32, usize> {
    keypoints
        .objects
        .keys()
        .enumerate()
        .map(|(row, &id)| (id, row))
        .collect()
}

/// What a model reads of the target instances of image `id`, exactly as
/// [`Pipeline::solve_images`] builds it (with an RGB crop of `crop_size` when given);
/// instances without points are left out. For benchmarks and tests of
/// direction models.
pub fn observe(
    dataset: &Dataset,
    id: ImageId,
    keypoints: &KeypointsFile,
    crop_size: Option<(usize, usize)>,
    settings: &PipelineSettings,
) -> Result<Vec<Observation>> {
    let wanted = dataset.target_instances();
    let Some(list) = wanted.get(&id) else {
        return Ok(Vec::new());
    };
    let observed = observe_image(
        id,
        &dataset.images[&id],
        list,
        &object_rows(keypoints),
        crop_size,
        crop_size.is_some(),
        settings,
    )?;
    Ok(observed.observations.into_iter().map(|(o, _)| o).collect())
}

/// Decodes one image and samples its instances: with an RGB crop of
/// `crop_size` when given, with the colours at the points when `colours`.
fn observe_image(
    id: ImageId,
    image: &ImageGt,
    wanted: &[(usize, u32)],
    object_rows: &BTreeMap<u32, usize>,
    crop_size: Option<(usize, usize)>,
    colours: bool,
    settings: &PipelineSettings,
) -> Result<ObservedImage> {
    let t = Instant::now();
    let camera = &image.camera;
    let depth = image.read_depth(id)?;
    let rgb = if colours || crop_size.is_some() {
        Some(image.read_rgb(id)?)
    } else {
        None
    };
    let mut failures = Vec::new();
    let mut masks = Vec::with_capacity(wanted.len());
    for &(gt_id, obj_id) in wanted {
        let fail = |reason: String| InstanceFailure {
            image: id,
            obj_id,
            gt_id,
            stage: Stage::Load,
            reason,
        };
        match settings.masks.predicted_file(id, obj_id) {
            None => masks.push((gt_id, obj_id, image.read_visible_mask(id, gt_id)?)),
            // One predicted mask per object and image: it serves the
            // object's first target instance only.
            Some(_) if masks.iter().any(|m: &(usize, u32, _)| m.1 == obj_id) => {}
            Some(path) if path.is_file() => {
                let mask = settings.masks.read_predicted(&path, image.size())?;
                masks.push((gt_id, obj_id, mask));
            }
            Some(path) => failures.push(fail(format!("no predicted mask {}", path.display()))),
        }
    }
    let load_seconds = t.elapsed().as_secs_f64();
    let mut observations = Vec::with_capacity(masks.len());
    for (gt_id, obj_id, mask) in masks {
        let t = Instant::now();
        match sample_points(
            camera,
            &depth,
            rgb.as_ref(),
            &mask,
            settings.points,
            instance_seed(settings.seed, id, gt_id),
        ) {
            Ok(sampled) => {
                let crop = crop_size
                    .zip(rgb.as_ref())
                    .map(|((h, w), rgb)| RgbCrop::of(rgb, &sampled, h, w));
                observations.push((
                    Observation {
                        image: id,
                        obj_id,
                        obj_index: object_rows[&obj_id],
                        gt_id,
                        sampled,
                        crop,
                    },
                    t.elapsed().as_secs_f64(),
                ));
            }
            Err(none) => failures.push(InstanceFailure {
                image: id,
                obj_id,
                gt_id,
                stage: Stage::Sample,
                reason: none.reason().to_string(),
            }),
        }
    }
    Ok(ObservedImage {
        image: id,
        load_seconds,
        observations,
        failures,
    })
}

impl Solver<'_> {
    /// Votes and fits one instance (the refiners come after, over the
    /// batch).
    fn solve(&self, o: &Observation, vectors: &[[f32; 3]]) -> Result<Outcome> {
        let entry = &self.keypoints.objects[&o.obj_id];
        let k1 = entry.keypoints.len();
        let n = o.sampled.points.len();
        if vectors.len() != n * k1 {
            return Err(Error::Config(format!(
                "the model gave {} vectors for {n} points x {k1} keypoints",
                vectors.len()
            )));
        }
        let fail = |stage: Stage, reason: String| InstanceFailure {
            image: o.image,
            obj_id: o.obj_id,
            gt_id: o.gt_id,
            stage,
            reason,
        };
        let t = Instant::now();
        let seed = instance_seed(self.settings.seed ^ VOTING_STREAM, o.image, o.gt_id);
        let mut voted = Vec::with_capacity(k1);
        let mut reasons = Vec::new();
        for k in 0..k1 {
            let lines = vectors
                .iter()
                .skip(k)
                .step_by(k1)
                .map(|v| Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])));
            let keypoint_seed =
                seed.wrapping_add((k as u64 + 1).wrapping_mul(0xA076_1D64_78BD_642F));
            match vote_keypoint(
                &o.sampled.points,
                lines,
                &self.settings.voting,
                keypoint_seed,
            ) {
                Ok(v) => voted.push(Some(v)),
                Err(e) => {
                    voted.push(None);
                    reasons.push(format!("keypoint {k}: {}", e.reason()));
                }
            }
        }
        let voting_seconds = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let model_points: Vec<Point3> = entry.keypoints.iter().map(|&k| Point3::from(k)).collect();
        let scene_points: Vec<Point3> = voted
            .iter()
            .map(|v| v.map_or_else(Point3::origin, |v| v.position))
            .collect();
        let weights: Vec<f64> = voted
            .iter()
            .map(|v| v.map_or(0.0, |v| f64::from(v.votes)))
            .collect();
        let fitted = fit_pose(&model_points, &scene_points, &weights);
        let seconds = vec![
            (Stage::Voting.name(), voting_seconds),
            (Stage::Pose.name(), t.elapsed().as_secs_f64()),
        ];
        let pose = match fitted {
            Ok(pose) => pose,
            Err(e) => {
                reasons.insert(0, e.reason().to_string());
                return Ok(Outcome {
                    result: Err(fail(Stage::Pose, reasons.join("; "))),
                    seconds,
                });
            }
        };
        let total_votes: f64 = weights.iter().sum();
        Ok(Outcome {
            result: Ok(SolvedInstance {
                image: o.image,
                obj_id: o.obj_id,
                gt_id: o.gt_id,
                pose,
                score: total_votes / (n * k1) as f64,
                keypoints: voted,
                icp_iterations: None,
            }),
            seconds,
        })
    }
}

impl Pipeline<'_> {
    /// Applies the refiners in order to the solved instances of a batch
    /// (`observations[i]` is the observation of `outcomes[i]`), each refiner
    /// over the whole batch at once.
    fn refine(&self, observations: &[&Observation], outcomes: &mut [Outcome]) -> Result<()> {
        for refiner in &self.refiners {
            let (inputs, solved): (Vec<RefineInput>, Vec<usize>) = outcomes
                .iter()
                .enumerate()
                .filter_map(|(i, o)| {
                    let pose = o.result.as_ref().ok()?.pose;
                    Some((
                        RefineInput {
                            observation: observations[i],
                            pose,
                        },
                        i,
                    ))
                })
                .unzip();
            let refined = refiner.refine(&inputs)?;
            if refined.len() != solved.len() {
                return Err(Error::Internal(format!(
                    "refiner {} answered {} instances for {}",
                    refiner.name(),
                    refined.len(),
                    solved.len()
                )));
            }
            for (r, i) in refined.into_iter().zip(solved) {
                let outcome = &mut outcomes[i];
                if let Ok(s) = &mut outcome.result {
                    s.pose = r.pose;
                    *s.icp_iterations.get_or_insert(0) += r.iterations;
                }
                outcome.seconds.push((refiner.name(), r.seconds));
            }
        }
        Ok(())
    }
}
