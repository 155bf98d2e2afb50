//! The files of a detection run (the BOP'24 task): `summary.json` (a
//! [`DetectionSummary`]), `table.md` (per-object average precisions),
//! `detections.csv` (one row per evaluated estimate and ground truth of its
//! object), the method's `poses.csv` when it made the estimates and, with the toolkit's layout, `RESULT/scores_bop24.json` as
//! `eval_bop24_pose.py` writes it.

use std::collections::BTreeSet;
use std::fmt::Write;
use std::path::PathBuf;

use super::PipelineContext;
use super::bop_layout::{python_float, result_name};
use super::summary_json::{dataset_summary, model_summaries, pipeline_summary};
use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::estimates::write_bop_results;
use crate::evaluation::detection::{
    DetectionError, DetectionEvaluation, MAX_ESTIMATES_PER_IMAGE, VISIB_GT_MIN,
    interpolation_recalls,
};
use crate::metrics::numpy_mean;
use crate::output::FileSet;
use crate::run_dir::{
    DETECTION_TASK, DETECTIONS_FILE, DetectionRow, DetectionScoresSummary, DetectionSummary,
    ErrorSummary, FORMAT_VERSION, ObjectSummary, POSES_FILE, PosesFile, SUMMARY_FILE,
    ThresholdSummary, detections_header,
};

/// What the files of a detection run are rendered from.
pub struct DetectionContext<'a> {
    /// The scores and evaluated estimates.
    pub evaluation: &'a DetectionEvaluation,
    /// The dataset.
    pub dataset: &'a Dataset,
    /// The backend as outputs name it.
    pub backend: String,
    /// The results file scored.
    pub poses_file: Option<PosesFile>,
    /// The target file whose images were scored.
    pub targets_file: String,
    /// Warnings about likely wrong results.
    pub warnings: &'a [String],
    /// The method's pipeline, when it made the estimates.
    pub pipeline: Option<PipelineContext<'a>>,
}

/// Every file of a detection run; with `bop_layout`, the toolkit's
/// `scores_bop24.json` too.
pub fn detection_files(run: &DetectionContext, bop_layout: bool) -> Result<FileSet> {
    let mut files = FileSet::new();
    files.add(SUMMARY_FILE, detection_summary(run).to_json()?);
    files.add("table.md", detection_table(run));
    files.add(DETECTIONS_FILE, detections_csv(run));
    if let Some(p) = &run.pipeline {
        let mut poses = Vec::new();
        write_bop_results(&mut poses, &p.run.estimates(p.omit_times))
            .map_err(|e| Error::Config(format!("rendering {POSES_FILE}: {e}")))?;
        files.add(POSES_FILE, poses);
    }
    if bop_layout {
        let name = match &run.poses_file {
            Some(PosesFile::ResultsFile(path)) => {
                result_name(path, run.dataset.kind.name(), run.dataset.split.name())
            }
            _ => result_name(
                POSES_FILE.as_ref(),
                run.dataset.kind.name(),
                run.dataset.split.name(),
            ),
        };
        files.add(
            PathBuf::from(name).join("scores_bop24.json"),
            scores_bop24(run),
        );
    }
    Ok(files)
}

/// The run's `summary.json`.
pub fn detection_summary(run: &DetectionContext) -> DetectionSummary {
    let ev = run.evaluation;
    let s = &ev.scores;
    let errors = s
        .errors
        .iter()
        .map(|e| {
            let per_object = e
                .per_object
                .iter()
                .map(|(&id, o)| {
                    let per_threshold = o
                        .per_threshold
                        .iter()
                        .map(|c| ThresholdSummary {
                            ap: c.average_precision,
                            precision: c.precision,
                            recall: c.recall,
                            true_positives: c.true_positives,
                            false_positives: c.false_positives,
                        })
                        .collect();
                    // The mean over the thresholds at each recall: the
                    // curve whose mean is the object's AP.
                    let precision_at_recall = (0..interpolation_recalls().len())
                        .map(|i| {
                            let at: Vec<f64> = (o.per_threshold.iter())
                                .map(|c| c.interpolated_precisions[i])
                                .collect();
                            numpy_mean(&at)
                        })
                        .collect();
                    (
                        id,
                        ObjectSummary {
                            ap: o.average_precision,
                            precision_at_recall,
                            per_threshold,
                        },
                    )
                })
                .collect();
            (
                e.error.name().to_string(),
                ErrorSummary {
                    unit: e.error.unit().to_string(),
                    thresholds: e.thresholds.clone(),
                    map: e.map,
                    per_object,
                },
            )
        })
        .collect();
    let mut dataset = dataset_summary(run.dataset);
    dataset.scenes = ev
        .images
        .iter()
        .map(|i| i.scene_id)
        .collect::<BTreeSet<u32>>()
        .into_iter()
        .collect();
    DetectionSummary {
        format_version: FORMAT_VERSION,
        task: DETECTION_TASK.to_string(),
        tool: format!("posebench {}", env!("CARGO_PKG_VERSION")),
        protocol: "bop".to_string(),
        dataset,
        backend: run.backend.clone(),
        poses_file: run.poses_file.clone(),
        targets_file: run.targets_file.clone(),
        images: ev.images.len(),
        estimates: ev.estimates_read,
        estimates_dropped: ev.estimates_dropped,
        max_estimates_per_image: MAX_ESTIMATES_PER_IMAGE,
        evaluated: ev.detected.len(),
        visib_gt_min: VISIB_GT_MIN,
        per_object_targets: s.targets.clone(),
        detection: DetectionScoresSummary {
            bop24_map: s.bop24_map,
            bop24_map_mssd: s.bop24_map_mssd,
            bop24_map_mspd: s.bop24_map_mspd,
            bop24_map_mssd_mm: s.bop24_map_mssd_mm,
            bop25_map: s.bop25_map,
            bop25_map_mm: s.bop25_map_mm,
            bop24_average_time_per_image: ev.average_time_per_image.unwrap_or(-1.0),
            errors,
        },
        models: model_summaries(&ev.models),
        pipeline: run.pipeline.as_ref().map(pipeline_summary),
        warnings: run.warnings.to_vec(),
    }
}

/// `table.md`: average precision (%) per object for each error, and the
/// BOP'24 scores.
fn detection_table(run: &DetectionContext) -> String {
    let s = &run.evaluation.scores;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# BOP'24 6D detection: average precision (%) on {} ({})\n",
        run.dataset.kind.name(),
        run.dataset.format
    );
    let _ = writeln!(
        out,
        "Estimates: `{}`, at most {MAX_ESTIMATES_PER_IMAGE} per image; images of `{}`; ground \
         truths under {} % visible are no targets. bop24_mAP {:.4} (mean of MSSD and MSPD), \
         bop25_mAP_mm {:.4}.\n",
        run.backend,
        run.targets_file,
        100.0 * VISIB_GT_MIN,
        s.bop24_map,
        s.bop25_map_mm
    );
    out.push_str(
        "| Object | Targets | AP MSSD | AP MSSD (mm) | AP MSPD |\n|:--|--:|--:|--:|--:|\n",
    );
    let ap = |e: DetectionError, id: u32| {
        s.errors[e as usize]
            .per_object
            .get(&id)
            .map_or_else(String::new, |o| {
                format!("{:.1}", 100.0 * o.average_precision)
            })
    };
    for (&id, &targets) in s.targets.iter().filter(|(_, n)| **n > 0) {
        let name = run
            .dataset
            .objects
            .get(&id)
            .map_or_else(|| id.to_string(), |o| o.name());
        let _ = writeln!(
            out,
            "| {name} ({id}) | {targets} | {} | {} | {} |",
            ap(DetectionError::Mssd, id),
            ap(DetectionError::MssdMm, id),
            ap(DetectionError::Mspd, id)
        );
    }
    let _ = writeln!(
        out,
        "| **mAP** | {} | **{:.1}** | **{:.1}** | **{:.1}** |",
        s.targets.values().sum::<usize>(),
        100.0 * s.bop24_map_mssd,
        100.0 * s.bop24_map_mssd_mm,
        100.0 * s.bop24_map_mspd
    );
    out
}

/// `detections.csv`.
fn detections_csv(run: &DetectionContext) -> String {
    let ev = run.evaluation;
    let mut out = String::with_capacity(120 * (ev.detected.len() + 1));
    out.push_str(&detections_header());
    for (k, d) in ev.detected.iter().enumerate() {
        let image = &run.dataset.images[&d.image];
        for &(gt_id, e) in &d.errors {
            let mut matched = [0; 3];
            for (m, scores) in matched.iter_mut().zip(&ev.scores.errors) {
                *m = scores
                    .matches
                    .iter()
                    .filter(|per| per[k] == Some(gt_id))
                    .count();
            }
            DetectionRow {
                ids: (d.image.scene_id, d.image.im_id, d.obj_id),
                gt_id,
                line: d.line,
                score: d.score,
                visib_fract: image.instances[gt_id].visib_fract,
                diameter_mm: ev.models[&d.obj_id].diameter,
                mssd_mm: e.mssd,
                mspd_px: e.mspd,
                re_deg: e.re,
                te_mm: e.te,
                matched,
            }
            .write(&mut out);
        }
    }
    out
}

/// `scores_bop24.json` as the toolkit's `save_json` writes a dict: keys
/// sorted, one per line, floats as Python writes them.
fn scores_bop24(run: &DetectionContext) -> Vec<u8> {
    let ev = run.evaluation;
    let s = &ev.scores;
    let entries = [
        (
            "bop24_average_time_per_image",
            ev.average_time_per_image.unwrap_or(-1.0),
        ),
        ("bop24_mAP", s.bop24_map),
        ("bop24_mAP_mspd", s.bop24_map_mspd),
        ("bop24_mAP_mssd", s.bop24_map_mssd),
        ("bop24_mAP_mssd_mm", s.bop24_map_mssd_mm),
        ("bop25_mAP", s.bop25_map),
        ("bop25_mAP_mm", s.bop25_map_mm),
    ];
    let mut out = String::from("{\n");
    for (i, (key, v)) in entries.iter().enumerate() {
        let _ = write!(out, "  \"{key}\": {}", python_float(*v));
        out.push_str(if i + 1 < entries.len() { ",\n" } else { "\n" });
    }
    out.push('}');
    out.into_bytes()
}
