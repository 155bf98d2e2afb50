//! A detection run (the BOP'24 task) as a library call: a [`RunConfig`] of
//! saved poses in, the scores and the run directory's files out
//! ([`execute_detection`]).
//!
//! Its images are those of the dataset's `test_targets_bop24.json`, or
//! where the dataset has none (or the config names a target set) those of
//! the target set, as the toolkit's own LM-O test scores the BOP'19
//! targets; `summary.json` names the file.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::check::{check_and_parse_with, check_warning, scorable};
use super::{
    Backend, MethodConfig, MethodSetup, RunConfig, describe_backend, load_model, method_setup,
    scoring_setup,
};
use crate::dataset::{Dataset, ImageId, TargetSet};
use crate::error::{Error, Result};
use crate::estimates::check::ProblemKind;
use crate::estimates::open_bop_results;
use crate::evaluation::detection::{DetectionEvaluation, evaluate_detection};
use crate::output::{Existing, FileSet, publish};
use crate::pipeline::{Pipeline, PipelineRun};
use crate::progress::Progress;
use crate::report::{DetectionContext, PipelineContext, detection_files};
use crate::run_dir::{POSES_FILE, PosesFile};

/// The BOP'24 target file of a BOP dataset.
pub const BOP24_TARGETS_FILE: &str = "test_targets_bop24.json";

/// The task a run scores.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Task {
    /// BOP'19 6D localization: the number of instances is known (`n_top`
    /// -1), scored by recall.
    #[default]
    Localization,
    /// BOP'24 6D detection: every estimate counts, scored by mean average
    /// precision.
    Detection,
}

impl Task {
    /// Parses `localization` or `detection`.
    pub fn parse(text: &str) -> Result<Task> {
        match text {
            "localization" => Ok(Task::Localization),
            "detection" => Ok(Task::Detection),
            _ => Err(Error::unknown_name(
                "task",
                text,
                "tasks",
                &["localization", "detection"],
            )),
        }
    }
}

/// What a detection run produced, in memory.
pub struct DetectionResults {
    /// The config that made it.
    pub config: RunConfig,
    /// The dataset, its scenes filtered.
    pub dataset: Dataset,
    /// The scores and evaluated estimates.
    pub evaluation: DetectionEvaluation,
    /// The target file whose images were scored.
    pub targets_file: String,
    /// Warnings about likely wrong results.
    pub warnings: Vec<String>,
    /// The method's run and settings, when its pipeline made the estimates.
    pub method: Option<(PipelineRun, MethodSetup)>,
    /// Worker threads of the run.
    pub threads: usize,
}

/// Images the method solves between two progress updates.
const METHOD_BLOCK_IMAGES: usize = 16;

/// Scores the estimates of `config` as BOP'24 detections: a results file's
/// rows, or the method's estimates of the target instances of each image
/// (one per instance, as for localization, each with the method's score).
/// The config's protocol must be `bop` and it sets no miss rule (detection
/// has no misses: a ground truth without an estimate lowers recall).
pub fn execute_detection(config: &RunConfig, progress: &dyn Progress) -> Result<DetectionResults> {
    config.validate()?;
    if let Some(rule) = config.misses {
        return Err(Error::setting(
            "miss rule",
            rule.name(),
            "has no meaning for detection, where every estimate counts and a ground truth \
             without one lowers recall",
        ));
    }
    let (dataset, settings) = scoring_setup(config)?;
    let (images, targets_file) = detection_images(config, &dataset)?;
    let mut warnings = Vec::new();
    let (evaluation, method) = match &config.backend {
        Backend::Poses { file } => {
            let (checked, parsed) = check_and_parse_with(config, Task::Detection, &dataset)?;
            let told = [ProblemKind::Repeated, ProblemKind::OverLimit];
            warnings.extend(check_warning(&checked, &told));
            let evaluation = match scorable(&checked, parsed, Task::Detection) {
                Some(parsed) => {
                    let estimates = parsed.into_iter().map(Ok);
                    evaluate_detection(&dataset, &settings, &images, estimates, file, progress)?
                }
                None => {
                    let estimates = open_bop_results(file)?.keep_repeats();
                    evaluate_detection(&dataset, &settings, &images, estimates, file, progress)?
                }
            };
            let repeated = checked.counts().get(&ProblemKind::Repeated).copied();
            if let Some(repeated) = repeated {
                warnings.push(format!(
                    "{repeated} rows of {} repeat an earlier row (the same image, object, score \
                     and pose): each is scored, as the toolkit scores it",
                    file.display()
                ));
            }
            (evaluation, None)
        }
        Backend::Method(m) => {
            let (run, setup) = solve_detection_images(m, config.seed, &dataset, &images, progress)?;
            let estimates = run.estimates(m.omit_times).into_iter().map(Ok);
            let source = Path::new(POSES_FILE);
            let evaluation =
                evaluate_detection(&dataset, &settings, &images, estimates, source, progress)?;
            (evaluation, Some((run, setup)))
        }
    };
    if evaluation.estimates_dropped > 0 {
        warnings.push(format!(
            "{} estimates beyond the {} with the highest scores in their image were dropped, \
             as the toolkit drops them",
            evaluation.estimates_dropped,
            crate::evaluation::detection::MAX_ESTIMATES_PER_IMAGE
        ));
    }
    Ok(DetectionResults {
        config: config.clone(),
        dataset,
        evaluation,
        targets_file,
        warnings,
        method,
        threads: rayon::current_num_threads(),
    })
}

/// The method's estimates for the target instances of `images`, solved in
/// blocks of images with progress.
fn solve_detection_images(
    config: &MethodConfig,
    seed: u64,
    dataset: &Dataset,
    images: &BTreeSet<ImageId>,
    progress: &dyn Progress,
) -> Result<(PipelineRun, MethodSetup)> {
    let setup = method_setup(config, seed, dataset)?;
    let run = {
        let model = load_model(&config.model, config.batch_size, &setup, dataset)?;
        let pipeline = Pipeline::new(dataset, model.as_ref(), &setup.keypoints, &setup.settings)?;
        let images: Vec<ImageId> = images.iter().copied().collect();
        progress.begin("running the method", images.len() as u64);
        let mut run = pipeline.solve_images(&[])?;
        for block in images.chunks(METHOD_BLOCK_IMAGES) {
            run.append(pipeline.solve_images(block)?);
            progress.advance(block.len() as u64);
        }
        progress.end();
        run
    };
    Ok((run, setup))
}

/// The images a detection run scores and the target file they come from.
pub(super) fn detection_images(
    config: &RunConfig,
    dataset: &Dataset,
) -> Result<(BTreeSet<ImageId>, String)> {
    let bop24 = dataset.root.join(BOP24_TARGETS_FILE);
    if config.targets.is_none() && bop24.is_file() {
        #[derive(Deserialize)]
        struct Entry {
            scene_id: u32,
            im_id: u32,
        }
        let bytes = std::fs::read(&bop24).map_err(|e| Error::read(&bop24, e))?;
        let entries: Vec<Entry> = serde_json::from_slice(&bytes)
            .map_err(|e| Error::data(&bop24, format!("not a BOP targets list: {e}")))?;
        let scenes: BTreeSet<u32> = dataset.targets.iter().map(|t| t.image.scene_id).collect();
        let mut images = BTreeSet::new();
        for e in entries.iter().filter(|e| scenes.contains(&e.scene_id)) {
            let id = ImageId {
                scene_id: e.scene_id,
                im_id: e.im_id,
            };
            if !dataset.images.contains_key(&id) {
                return Err(Error::data(
                    &bop24,
                    format!(
                        "scene {} image {} has no ground truth in the dataset",
                        id.scene_id, id.im_id
                    ),
                ));
            }
            images.insert(id);
        }
        return Ok((images, BOP24_TARGETS_FILE.to_string()));
    }
    let images = dataset.targets.iter().map(|t| t.image).collect();
    let name = match dataset.target_set {
        TargetSet::Bop19 => "test_targets_bop19.json".to_string(),
        _ => dataset.target_set.name(),
    };
    Ok((images, name))
}

impl DetectionResults {
    /// What the files of the run directory are rendered from.
    pub fn context(&self) -> DetectionContext<'_> {
        let poses_file = Some(match &self.config.backend {
            Backend::Poses { file } => PosesFile::ResultsFile(file.clone()),
            Backend::Method(_) => PosesFile::InRunDirectory(POSES_FILE.to_string()),
        });
        let pipeline = self.method.as_ref().map(|(run, setup)| PipelineContext {
            run,
            settings: &setup.settings,
            keypoints_source: setup.keypoints_source.clone(),
            omit_times: matches!(&self.config.backend, Backend::Method(m) if m.omit_times),
            threads: self.threads,
        });
        DetectionContext {
            evaluation: &self.evaluation,
            dataset: &self.dataset,
            backend: describe_backend(&self.config.backend),
            poses_file,
            targets_file: self.targets_file.clone(),
            warnings: &self.warnings,
            pipeline,
        }
    }

    /// The files of the run directory; with `bop_layout`, the toolkit's
    /// `scores_bop24.json` too.
    pub fn files(&self, bop_layout: bool) -> Result<FileSet> {
        detection_files(&self.context(), bop_layout)
    }

    /// Writes the run directory `out` as a whole (see
    /// [`super::RunResults::write`]). Returns the paths written.
    pub fn write(&self, out: &Path, bop_layout: bool) -> Result<Vec<PathBuf>> {
        let files = self.files(bop_layout)?;
        publish(&files, out, Existing::Update)?;
        Ok(files.paths_in(out))
    }

    /// The summary in a few lines, as run-eval prints it.
    pub fn summary_lines(&self) -> Vec<String> {
        let ev = &self.evaluation;
        let s = &ev.scores;
        vec![format!(
            "{} estimates ({} evaluated) in {} images of {}, BOP'24 detection: bop24_mAP {:.4} \
             (MSSD {:.4}, MSPD {:.4}), bop25_mAP_mm {:.4}",
            ev.estimates_read,
            ev.detected.len(),
            ev.images.len(),
            self.targets_file,
            s.bop24_map,
            s.bop24_map_mssd,
            s.bop24_map_mspd,
            s.bop25_map_mm
        )]
    }
}
