//! Refinement stages after the pose fit: the plug point of the method's
//! last steps. A [`Refiner`] (the serialisable setting) builds a
//! [`PoseRefiner`], which refines the poses of a batch of instances at once
//! (the batches the direction model ran on), so a refiner that is itself a
//! network runs batched like the model. The pipeline applies the refiners
//! in order and times each by its name.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::icp::{IcpSettings, IcpTarget, refine_icp};
use super::refine_net::{DEFAULT_ITERATIONS, NetRefiner, NetRefinerSpec};
use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::math::Pose;
use crate::mesh::load_mesh;
use crate::observation::Observation;

/// A refinement stage, as the run's config names it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Refiner {
    /// Point-to-point ICP of the model against the observed points.
    Icp(IcpSettings),
    /// The paper's learned iterative refiner (an ONNX network).
    Net(NetRefinerSpec),
}

impl Refiner {
    /// The refiner in words, for outputs.
    pub fn describe(&self) -> String {
        match self {
            Refiner::Icp(icp) => format!(
                "icp (point-to-point, at most {} iterations, pairs within {} x diameter, stop below {} deg and {} mm)",
                icp.max_iterations, icp.max_distance_fraction, icp.tolerance, icp.tolerance
            ),
            Refiner::Net(net) => net.describe(),
        }
    }

    /// The refiner, set up for the objects `obj_ids` of `dataset`, on
    /// instances of `points` sampled points.
    pub fn build(
        &self,
        dataset: &Dataset,
        obj_ids: &BTreeSet<u32>,
        points: usize,
    ) -> Result<Box<dyn PoseRefiner>> {
        match self {
            Refiner::Icp(settings) => Ok(Box::new(IcpRefiner {
                settings: *settings,
                models: load_models(dataset, obj_ids)?,
            })),
            Refiner::Net(spec) => {
                let ids: Vec<u32> = obj_ids.iter().copied().collect();
                Ok(Box::new(NetRefiner::load(spec, points, &ids)?))
            }
        }
    }
}

/// The refiners of a `--refine` list, in order: `none`, or comma-separated
/// stages `icp` and `net:MODEL.onnx`, a `net` stage optionally followed by
/// `iterations=N` (default [`DEFAULT_ITERATIONS`]), as in
/// `net:refiner.onnx,iterations=3,icp`.
pub fn parse_refiners(spec: &str) -> Result<Vec<Refiner>> {
    let bad = |why: String| {
        Error::setting(
            "refine",
            format!("'{spec}'"),
            format!("is not a list of refinement stages: {why}"),
        )
    };
    let mut refiners = Vec::new();
    if spec == "none" {
        return Ok(refiners);
    }
    for part in spec.split(',') {
        if part == "icp" {
            refiners.push(Refiner::Icp(IcpSettings::default()));
        } else if let Some(model) = part.strip_prefix("net:") {
            if model.is_empty() {
                return Err(bad(
                    "net: needs the refiner's ONNX file, as in net:refiner.onnx".into(),
                ));
            }
            refiners.push(Refiner::Net(NetRefinerSpec {
                model: PathBuf::from(model),
                iterations: DEFAULT_ITERATIONS,
            }));
        } else if let Some(count) = part.strip_prefix("iterations=") {
            let Some(Refiner::Net(net)) = refiners.last_mut() else {
                return Err(bad(format!("'{part}' must follow a net:MODEL.onnx stage")));
            };
            net.iterations = match count.parse::<usize>() {
                Ok(n) if n >= 1 => n,
                _ => {
                    return Err(bad(format!(
                        "'{part}': iterations must be a whole number of at least 1"
                    )));
                }
            };
        } else {
            return Err(bad(format!(
                "unknown stage '{part}' (stages: icp, net:MODEL.onnx[,iterations=N]; or none)"
            )));
        }
    }
    if refiners.is_empty() {
        return Err(bad("no stage given (none, icp, net:MODEL.onnx)".into()));
    }
    Ok(refiners)
}

/// One instance to refine: what the method saw of it and its pose so far.
pub struct RefineInput<'a> {
    /// The instance's observation (its points, in the camera frame).
    pub observation: &'a Observation,
    /// The pose to refine.
    pub pose: Pose,
}

/// A refined pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refined {
    /// The refined pose.
    pub pose: Pose,
    /// Iterations the refiner took.
    pub iterations: usize,
    /// Seconds spent on this instance (a batched refiner shares its
    /// batch's time among its instances).
    pub seconds: f64,
}

/// A refinement stage, set up for a dataset.
pub trait PoseRefiner: Sync {
    /// The stage's name in timings (`icp`).
    fn name(&self) -> &'static str;
    /// Whether the stage reads the colours at the points (so the pipeline
    /// must decode the RGB image even for a model that does not).
    fn needs_colours(&self) -> bool {
        false
    }
    /// The refined poses of `batch`, in order.
    fn refine(&self, batch: &[RefineInput]) -> Result<Vec<Refined>>;
}

/// An object's model as ICP needs it.
struct RefinementModel {
    target: IcpTarget,
    diameter: f64,
}

/// Point-to-point ICP, one instance after another.
struct IcpRefiner {
    settings: IcpSettings,
    models: BTreeMap<u32, RefinementModel>,
}

impl PoseRefiner for IcpRefiner {
    fn name(&self) -> &'static str {
        "icp"
    }

    fn refine(&self, batch: &[RefineInput]) -> Result<Vec<Refined>> {
        batch
            .iter()
            .map(|input| {
                let t = Instant::now();
                let obj_id = input.observation.obj_id;
                let model = self.models.get(&obj_id).ok_or_else(|| {
                    Error::Internal(format!("ICP has no model of object {obj_id}"))
                })?;
                let refined = refine_icp(
                    input.pose,
                    &input.observation.sampled.points,
                    &model.target,
                    model.diameter,
                    &self.settings,
                );
                Ok(Refined {
                    pose: refined.pose,
                    iterations: refined.iterations,
                    seconds: t.elapsed().as_secs_f64(),
                })
            })
            .collect()
    }
}

/// Loads the full models of `obj_ids`, for ICP.
fn load_models(
    dataset: &Dataset,
    obj_ids: &BTreeSet<u32>,
) -> Result<BTreeMap<u32, RefinementModel>> {
    obj_ids
        .par_iter()
        .map(|&id| {
            let object = dataset
                .objects
                .get(&id)
                .ok_or_else(|| Error::Config(format!("object {id} has no model in the dataset")))?;
            let mesh = load_mesh(&object.full.path)?;
            Ok((
                id,
                RefinementModel {
                    target: IcpTarget::of(&mesh),
                    diameter: object.full.info.diameter,
                },
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net(model: &str, iterations: usize) -> Refiner {
        Refiner::Net(NetRefinerSpec {
            model: PathBuf::from(model),
            iterations,
        })
    }

    #[test]
    fn refine_lists_parse_in_order() {
        assert_eq!(parse_refiners("none").unwrap(), Vec::new());
        assert_eq!(
            parse_refiners("icp").unwrap(),
            vec![Refiner::Icp(IcpSettings::default())]
        );
        assert_eq!(
            parse_refiners("net:r.onnx").unwrap(),
            vec![net("r.onnx", DEFAULT_ITERATIONS)]
        );
        assert_eq!(
            parse_refiners("net:dir/r.onnx,iterations=4,icp").unwrap(),
            vec![net("dir/r.onnx", 4), Refiner::Icp(IcpSettings::default())]
        );
        assert_eq!(
            parse_refiners("icp,net:r.onnx").unwrap(),
            vec![Refiner::Icp(IcpSettings::default()), net("r.onnx", 2)]
        );
    }

    #[test]
    fn bad_refine_lists_say_what_is_wrong() {
        for (spec, expected) in [
            ("", "unknown stage ''"),
            ("icp,", "unknown stage ''"),
            ("bogus", "unknown stage 'bogus'"),
            ("net:", "needs the refiner's ONNX file"),
            ("iterations=3", "must follow a net:MODEL.onnx stage"),
            ("icp,iterations=3", "must follow a net:MODEL.onnx stage"),
            ("net:r.onnx,iterations=0", "at least 1"),
            ("net:r.onnx,iterations=x", "at least 1"),
            ("none,icp", "unknown stage 'none'"),
        ] {
            let message = parse_refiners(spec).unwrap_err().to_string();
            assert!(message.contains(expected), "{spec:?}: {message}");
        }
    }
}
