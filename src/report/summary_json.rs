//! `summary.json`: the protocol, the counts, and every recall and average
//! recall of the run.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{RunContext, RunReport};
use crate::error::{Error, Result};
use crate::evaluation::{CRITERIA, Evaluation, ad_curve_thresholds};
use crate::metrics::matching::{Recall, bop19_mspd_thresholds, bop19_mssd_thresholds};
use crate::metrics::vsd::bop19_vsd_taus;
use crate::protocol::ProtocolSummary;

/// The run summary.
pub struct SummaryJson;

#[derive(Serialize)]
struct Summary<'a> {
    tool: String,
    protocol: &'static str,
    protocol_settings: ProtocolSummary,
    dataset: DatasetSummary,
    backend: &'a str,
    /// The shard (`I/N`) of a shard run: its scores are of its targets only.
    #[serde(skip_serializing_if = "Option::is_none")]
    shard: Option<String>,
    estimates: usize,
    targets: u64,
    evaluated: usize,
    missed: u64,
    per_object_targets: &'a BTreeMap<u32, u64>,
    per_object_missed: &'a BTreeMap<u32, u64>,
    /// Of the missed, those left out of the denominator (the `left-out`
    /// miss rule); `targets` does not count them.
    left_out: u64,
    per_object_left_out: &'a BTreeMap<u32, u64>,
    /// One entry per criterion of [`CRITERIA`] that has its own.
    #[serde(flatten)]
    criteria: CriteriaSummary<'a>,
    bop19: Bop19,
    /// ADD(-S) recall against the threshold (fraction of the diameter).
    ad_curve: Curve,
    models: BTreeMap<u32, ModelSummary>,
    /// The method's settings and counts, when its pipeline made the poses.
    pipeline: Option<PipelineSummary>,
    /// Warnings about likely wrong results (units, unmatched estimates,
    /// rendered depth).
    warnings: &'a [String],
}

#[derive(Serialize)]
struct Curve {
    thresholds: Vec<f64>,
    per_object: BTreeMap<u32, Vec<f64>>,
    mean_object: Vec<f64>,
    overall: Vec<f64>,
}

#[derive(Serialize)]
struct PipelineSummary {
    points: usize,
    seed: u64,
    hypotheses: usize,
    theta: f64,
    ransac_confidence: f64,
    vote_refine: bool,
    refine: String,
    icp_mean_iterations: Option<f64>,
    masks: String,
    keypoints: String,
    instances: usize,
    solved: usize,
    failed: usize,
}

#[derive(Serialize)]
struct DatasetSummary {
    path: String,
    format: &'static str,
    kind: &'static str,
    split: &'static str,
    /// Where the depth comes from, when posebench made the dataset or its depth.
    depth: Option<String>,
    provenance: Option<String>,
    /// The dataset's own names of its objects (`posebench.json`), where it
    /// names them: compare-methods labels the rows with them.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    object_names: BTreeMap<u32, String>,
    /// The scenes whose targets were scored.
    scenes: Vec<u32>,
}

#[derive(Serialize)]
struct RecallSummary {
    criterion: String,
    per_object: BTreeMap<u32, f64>,
    mean_object: f64,
    overall: f64,
    true_positives: u64,
}

impl RecallSummary {
    fn of(criterion: String, r: &Recall) -> Self {
        RecallSummary {
            criterion,
            per_object: r.per_object.clone(),
            mean_object: r.mean_object,
            overall: r.overall,
            true_positives: r.counts.values().map(|c| c.true_positives).sum(),
        }
    }
}

/// The score of a criterion that is not a recall.
#[derive(Serialize)]
struct ScoreSummary<'a> {
    criterion: String,
    per_object: &'a BTreeMap<u32, f64>,
    mean_object: f64,
    overall: f64,
}

/// The entries of the criteria: a recall for a binary criterion, a score
/// for another.
struct CriteriaSummary<'a>(&'a Evaluation);

impl Serialize for CriteriaSummary<'_> {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::{Error as _, SerializeMap};
        let ev = self.0;
        let mut map = serializer.serialize_map(None)?;
        for c in CRITERIA.iter().filter(|c| c.in_summary()) {
            let missing = || S::Error::custom(format!("no score of {}", c.name()));
            if c.is_binary() {
                let recall = ev.recall.get(c.name()).ok_or_else(missing)?;
                map.serialize_entry(
                    c.name(),
                    &RecallSummary::of(c.description(&ev.settings), recall),
                )?;
            } else {
                let score = ev.scores.get(c.name()).ok_or_else(missing)?;
                let summary = ScoreSummary {
                    criterion: c.description(&ev.settings),
                    per_object: &score.per_object,
                    mean_object: score.mean_object,
                    overall: score.overall,
                };
                map.serialize_entry(c.name(), &summary)?;
            }
        }
        map.end()
    }
}

#[derive(Serialize)]
struct Bop19 {
    ar_mssd: f64,
    ar_mspd: f64,
    ar_vsd: Option<f64>,
    ar: Option<f64>,
    vsd_taus: Vec<f64>,
    vsd_thresholds: Vec<f64>,
    vsd_recalls: Option<Vec<Vec<f64>>>,
    mssd_thresholds: Vec<f64>,
    mssd_recalls: Vec<f64>,
    mspd_thresholds_px: Vec<f64>,
    mspd_recalls: Vec<f64>,
}

#[derive(Serialize)]
struct ModelSummary {
    file: String,
    model_set: &'static str,
    diameter_mm: f64,
    vertices: usize,
    points: usize,
    symmetric: bool,
    symmetry_transformations: usize,
}

impl RunReport for SummaryJson {
    fn file_name(&self) -> &'static str {
        "summary.json"
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let ev = run.evaluation;
        let s = &ev.settings;
        let summary = Summary {
            tool: format!("posebench {}", env!("CARGO_PKG_VERSION")),
            protocol: s.protocol.name(),
            protocol_settings: s.summary(),
            dataset: DatasetSummary {
                path: run.dataset.root.display().to_string(),
                format: run.dataset.format,
                kind: run.dataset.kind.name(),
                split: run.dataset.split.name(),
                depth: run.dataset.provenance.as_ref().map(|p| p.depth.clone()),
                provenance: run.dataset.provenance.as_ref().map(|p| p.generator.clone()),
                object_names: run.dataset.object_labels(),
                scenes: run
                    .dataset
                    .targets
                    .iter()
                    .map(|t| t.image.scene_id)
                    .collect::<std::collections::BTreeSet<u32>>()
                    .into_iter()
                    .collect(),
            },
            warnings: run.warnings,
            backend: &run.backend,
            shard: run.shard.map(|s| s.to_string()),
            estimates: ev.estimates_read,
            targets: ev.target_count(),
            evaluated: ev.evaluated.len(),
            missed: ev.missed_count(),
            per_object_targets: &ev.targets,
            per_object_missed: &ev.missed,
            left_out: ev.left_out.values().sum(),
            per_object_left_out: &ev.left_out,
            criteria: CriteriaSummary(ev),
            bop19: Bop19 {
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
            models: ev
                .models
                .iter()
                .map(|(&id, m)| {
                    (
                        id,
                        ModelSummary {
                            file: m.path.display().to_string(),
                            model_set: m.model_set.folder(),
                            diameter_mm: m.diameter,
                            vertices: m.vertex_count,
                            points: m.points.len(),
                            symmetric: m.symmetric,
                            symmetry_transformations: m.symmetries.len(),
                        },
                    )
                })
                .collect(),
            pipeline: run.pipeline.as_ref().map(|p| {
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
                        let described: Vec<String> =
                            p.settings.refiners.iter().map(|r| r.describe()).collect();
                        described.join(", then ")
                    },
                    icp_mean_iterations: {
                        let iterations: Vec<usize> = p
                            .run
                            .solved
                            .iter()
                            .filter_map(|s| s.icp_iterations)
                            .collect();
                        (!iterations.is_empty()).then(|| {
                            iterations.iter().sum::<usize>() as f64 / iterations.len() as f64
                        })
                    },
                    masks: p.settings.masks.describe(),
                    keypoints: p.keypoints_source.clone(),
                    instances: p.run.instance_count(),
                    solved: p.run.solved.len(),
                    failed: p.run.failures.len(),
                }
            }),
        };
        let mut bytes = serde_json::to_vec_pretty(&summary)
            .map_err(|e| Error::Config(format!("cannot serialize the summary: {e}")))?;
        bytes.push(b'\n');
        Ok(bytes)
    }
}
