//! The files that only a run of the method's pipeline writes: `poses.csv`
//! (the BOP results file), `keypoints.csv` (every voted keypoint and its
//! votes), `failures.csv` (instances without a pose, with the stage and the
//! reason) and `timings.json` (per-stage medians, p95 and shares).

use serde::Serialize;

use super::{RunContext, RunReport};
use crate::error::{Error, Result};
use crate::estimates::write_bop_results;
use crate::pipeline::{PipelineRun, PipelineSettings, Stage};

/// What a pipeline run adds to a run directory.
pub struct PipelineContext<'a> {
    /// The run.
    pub run: &'a PipelineRun,
    /// Its settings.
    pub settings: &'a PipelineSettings,
    /// Where the keypoints came from.
    pub keypoints_source: String,
    /// Write -1 in the time column, so that reruns give identical files.
    pub omit_times: bool,
    /// Worker threads.
    pub threads: usize,
}

/// `poses.csv`: the estimates in the BOP results format.
pub struct PosesCsv;

/// `keypoints.csv`: one row per voted keypoint.
pub struct KeypointsCsv;

/// `failures.csv`: one row per instance without a pose.
pub struct FailuresCsv;

/// `timings.json`: time per stage.
pub struct TimingsJson;

fn pipeline<'a>(run: &'a RunContext) -> Result<&'a PipelineContext<'a>> {
    run.pipeline
        .as_ref()
        .ok_or_else(|| Error::Internal("a pipeline file for a run without pipeline".into()))
}

impl RunReport for PosesCsv {
    fn file_name(&self) -> &'static str {
        "poses.csv"
    }

    fn applies(&self, run: &RunContext) -> bool {
        run.pipeline.is_some()
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let p = pipeline(run)?;
        let mut out = Vec::new();
        write_bop_results(&mut out, &p.run.estimates(p.omit_times))
            .map_err(|e| Error::Config(format!("rendering poses.csv: {e}")))?;
        Ok(out)
    }
}

impl RunReport for KeypointsCsv {
    fn file_name(&self) -> &'static str {
        "keypoints.csv"
    }

    fn applies(&self, run: &RunContext) -> bool {
        run.pipeline.is_some()
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let p = pipeline(run)?;
        let mut out =
            String::from("scene_id,im_id,obj_id,gt_id,keypoint,x_mm,y_mm,z_mm,votes,hypotheses\n");
        for s in &p.run.solved {
            for (k, voted) in s.keypoints.iter().enumerate() {
                let Some(v) = voted else { continue };
                out.push_str(&format!(
                    "{},{},{},{},{k},{},{},{},{},{}\n",
                    s.image.scene_id,
                    s.image.im_id,
                    s.obj_id,
                    s.gt_id,
                    v.position.x,
                    v.position.y,
                    v.position.z,
                    v.votes,
                    v.hypotheses
                ));
            }
        }
        Ok(out.into_bytes())
    }
}

impl RunReport for FailuresCsv {
    fn file_name(&self) -> &'static str {
        "failures.csv"
    }

    fn applies(&self, run: &RunContext) -> bool {
        run.pipeline.is_some()
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let p = pipeline(run)?;
        let mut writer = csv::Writer::from_writer(Vec::new());
        let fail = |e: csv::Error| Error::Config(format!("rendering failures.csv: {e}"));
        writer
            .write_record(["scene_id", "im_id", "obj_id", "gt_id", "stage", "reason"])
            .map_err(fail)?;
        for f in &p.run.failures {
            writer
                .write_record([
                    f.image.scene_id.to_string(),
                    f.image.im_id.to_string(),
                    f.obj_id.to_string(),
                    f.gt_id.to_string(),
                    f.stage.name().to_string(),
                    f.reason.clone(),
                ])
                .map_err(fail)?;
        }
        writer
            .into_inner()
            .map_err(|e| Error::Config(format!("rendering failures.csv: {e}")))
    }
}

#[derive(Serialize)]
struct Timings<'a> {
    threads: usize,
    images: usize,
    instances: usize,
    wall_seconds: f64,
    instances_per_second: f64,
    stages: Vec<StageTiming<'a>>,
}

#[derive(Serialize)]
struct StageTiming<'a> {
    stage: &'a str,
    per: &'static str,
    count: usize,
    median_ms: f64,
    p95_ms: f64,
    total_seconds: f64,
    /// This stage's part of the summed time of all stages.
    share: f64,
}

/// The `q` quantile of sorted `values` (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

impl RunReport for TimingsJson {
    fn file_name(&self) -> &'static str {
        "timings.json"
    }

    fn applies(&self, run: &RunContext) -> bool {
        run.pipeline.is_some()
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let p = pipeline(run)?;
        let all: f64 = p.run.stage_seconds.iter().flat_map(|s| &s.seconds).sum();
        let stages = p
            .run
            .stage_seconds
            .iter()
            .map(|stage| {
                let mut times = stage.seconds.clone();
                times.sort_by(f64::total_cmp);
                let total: f64 = times.iter().sum();
                StageTiming {
                    stage: &stage.stage,
                    per: if stage.stage == Stage::Load.name() {
                        "image"
                    } else {
                        "instance"
                    },
                    count: times.len(),
                    median_ms: 1000.0 * quantile(&times, 0.5),
                    p95_ms: 1000.0 * quantile(&times, 0.95),
                    total_seconds: total,
                    share: if all > 0.0 { total / all } else { 0.0 },
                }
            })
            .collect();
        let instances = p.run.instance_count();
        let timings = Timings {
            threads: p.threads,
            images: p.run.image_seconds.len(),
            instances,
            wall_seconds: p.run.wall_seconds,
            instances_per_second: if p.run.wall_seconds > 0.0 {
                instances as f64 / p.run.wall_seconds
            } else {
                0.0
            },
            stages,
        };
        let mut bytes = serde_json::to_vec_pretty(&timings)
            .map_err(|e| Error::Config(format!("rendering timings.json: {e}")))?;
        bytes.push(b'\n');
        Ok(bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::quantile;

    #[test]
    fn quantiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=20).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 10.0);
        assert_eq!(quantile(&v, 0.95), 19.0);
        assert_eq!(quantile(&[3.0], 0.95), 3.0);
    }
}
