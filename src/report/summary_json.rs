//! `summary.json`: the protocol, the counts, and every recall and average
//! recall of the run, as the run directory's format records them
//! ([`crate::run_dir::Summary`]).

use std::collections::{BTreeMap, BTreeSet};

use super::{PipelineContext, RunContext, RunReport};
use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::evaluation::{CRITERIA, EvalModel, Evaluation, ad_curve_thresholds};
use crate::metrics::matching::{bop19_mspd_thresholds, bop19_mssd_thresholds};
use crate::metrics::vsd::bop19_vsd_taus;
use crate::run_dir::{
    Bop19Summary, CriteriaScores, CriterionScore, Curve, DatasetSummary, FORMAT_VERSION,
    ModelSummary, PipelineSummary, Summary,
};

/// The run summary.
pub struct SummaryJson;

/// The scores of the criteria that have an entry of their own: a recall
/// for a binary criterion, a score for another.
fn criteria_scores(ev: &Evaluation) -> Result<CriteriaScores> {
    let mut scores = Vec::new();
    for c in CRITERIA.iter().filter(|c| c.in_summary()) {
        let missing = || Error::Internal(format!("no score of {}", c.name()));
        let (per_object, mean_object, overall, true_positives) = if c.is_binary() {
            let recall = ev.recall.get(c.name()).ok_or_else(missing)?;
            let true_positives = recall.counts.values().map(|c| c.true_positives).sum();
            let r = recall;
            (
                &r.per_object,
                r.mean_object,
                r.overall,
                Some(true_positives),
            )
        } else {
            let score = ev.scores.get(c.name()).ok_or_else(missing)?;
            (&score.per_object, score.mean_object, score.overall, None)
        };
        let score = CriterionScore {
            criterion: c.description(&ev.settings),
            per_object: per_object.clone(),
            mean_object,
            overall,
            true_positives,
        };
        scores.push((c.name().to_string(), score));
    }
    Ok(CriteriaScores(scores))
}

/// The dataset of a run as its summary records it (its scenes left empty:
/// each task records the scenes it scored).
pub(super) fn dataset_summary(dataset: &Dataset) -> DatasetSummary {
    DatasetSummary {
        path: Some(dataset.root.display().to_string()),
        format: dataset.format.to_string(),
        kind: dataset.kind.name().to_string(),
        bop_symmetric_objects: Some(dataset.symmetric_objects_source()),
        split: dataset.split.name().to_string(),
        depth: dataset.provenance.as_ref().map(|p| p.depth.clone()),
        provenance: dataset.provenance.as_ref().map(|p| p.generator.clone()),
        object_names: dataset.object_labels(),
        scenes: Vec::new(),
    }
}

/// The models a run scored with, as its summary records them.
pub(super) fn model_summaries(models: &BTreeMap<u32, EvalModel>) -> BTreeMap<u32, ModelSummary> {
    models
        .iter()
        .map(|(&id, m)| {
            (
                id,
                ModelSummary {
                    file: m.path.display().to_string(),
                    model_set: m.model_set.folder().to_string(),
                    diameter_mm: Some(m.diameter),
                    vertices: m.vertex_count,
                    points: m.points.len(),
                    symmetric: m.symmetric,
                    symmetry_transformations: m.symmetries.len(),
                },
            )
        })
        .collect()
}

impl SummaryJson {
    /// The summary of `run`, as its `summary.json` records it.
    pub fn summary(&self, run: &RunContext) -> Result<Summary> {
        let ev = run.evaluation;
        let s = &ev.settings;
        Ok(Summary {
            format_version: FORMAT_VERSION,
            tool: format!("posebench {}", env!("CARGO_PKG_VERSION")),
            protocol: s.protocol.name().to_string(),
            protocol_settings: s.summary(),
            dataset: DatasetSummary {
                scenes: run
                    .dataset
                    .targets
                    .iter()
                    .map(|t| t.image.scene_id)
                    .collect::<BTreeSet<u32>>()
                    .into_iter()
                    .collect(),
                ..dataset_summary(run.dataset)
            },
            warnings: run.warnings.to_vec(),
            backend: run.backend.clone(),
            poses_file: run.poses_file.clone(),
            shard: run.shard.map(|s| s.to_string()),
            estimates: ev.estimates_read,
            targets: ev.target_count(),
            evaluated: ev.evaluated.len(),
            missed: ev.missed_count(),
            per_object_targets: ev.targets.clone(),
            per_object_missed: ev.missed.clone(),
            left_out: ev.left_out.values().sum(),
            per_object_left_out: ev.left_out.clone(),
            criteria: criteria_scores(ev)?,
            bop19: Bop19Summary {
                ar_mssd: ev.ar_mssd,
                ar_mspd: ev.ar_mspd,
                ar_vsd: ev.ar_vsd,
                ar: ev.ar_bop(),
                vsd_taus: bop19_vsd_taus(),
                vsd_thresholds: bop19_vsd_taus(),
                vsd_recalls: ev.vsd_recalls.as_ref().map(|r| {
                    r.iter()
                        .map(|row| row.iter().map(|x| x.overall).collect())
                        .collect()
                }),
                mssd_thresholds: bop19_mssd_thresholds(),
                mssd_recalls: ev.mssd_recalls.iter().map(|r| r.overall).collect(),
                mspd_thresholds_px: bop19_mspd_thresholds(),
                mspd_recalls: ev.mspd_recalls.iter().map(|r| r.overall).collect(),
            },
            ad_curve: Curve {
                thresholds: ad_curve_thresholds(),
                per_object: ev.ad_curve_per_object(),
                mean_object: ev.ad_curve.iter().map(|r| r.mean_object).collect(),
                overall: ev.ad_curve.iter().map(|r| r.overall).collect(),
            },
            models: model_summaries(&ev.models),
            pipeline: run.pipeline.as_ref().map(pipeline_summary),
        })
    }
}

impl RunReport for SummaryJson {
    fn file_name(&self) -> &'static str {
        crate::run_dir::SUMMARY_FILE
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        self.summary(run)?.to_json()
    }
}

/// The method's settings and counts in `summary.json`, for a run whose
/// poses its pipeline made.
pub fn pipeline_summary(p: &PipelineContext) -> PipelineSummary {
    let v = &p.settings.voting;
    PipelineSummary {
        points: p.settings.points,
        seed: p.settings.seed,
        hypotheses: v.hypotheses,
        theta: v.theta,
        ransac_confidence: v.confidence,
        vote_refine: v.refine,
        refine: if p.settings.refiners.is_empty() {
            "none".to_string()
        } else {
            let described: Vec<String> = p.settings.refiners.iter().map(|r| r.describe()).collect();
            described.join(", then ")
        },
        icp_mean_iterations: {
            let iterations: Vec<usize> = p
                .run
                .solved
                .iter()
                .filter_map(|s| s.icp_iterations)
                .collect();
            (!iterations.is_empty())
                .then(|| iterations.iter().sum::<usize>() as f64 / iterations.len() as f64)
        },
        masks: p.settings.masks.describe(),
        keypoints: p.keypoints_source.clone(),
        instances: p.run.instance_count(),
        solved: p.run.solved.len(),
        failed: p.run.failures.len(),
    }
}
