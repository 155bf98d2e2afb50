//! Refinement stages after the pose fit: the plug point of the method's
//! last steps. A [`Refiner`] (the serialisable setting) builds a
//! [`PoseRefiner`], which refines the poses of a batch of instances at once
//! (the batches the direction model ran on), so a refiner that is itself a
//! network runs batched like the model. The pipeline applies the refiners
//! in order and times each by its name.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::icp::{IcpSettings, IcpTarget, refine_icp};
use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::math::Pose;
use crate::mesh::load_mesh;
use crate::observation::Observation;

/// A refinement stage, as the run's config names it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Refiner {
    /// Point-to-point ICP of the model against the observed points.
    Icp(IcpSettings),
}

impl Refiner {
    /// The refiner in words, for outputs.
    pub fn describe(&self) -> String {
        match self {
            Refiner::Icp(icp) => format!(
                "icp (point-to-point, at most {} iterations, pairs within {} x diameter, stop below {} deg and {} mm)",
                icp.max_iterations, icp.max_distance_fraction, icp.tolerance, icp.tolerance
            ),
        }
    }

    /// The refiner, set up for the objects `obj_ids` of `dataset`.
    pub fn build(
        &self,
        dataset: &Dataset,
        obj_ids: &BTreeSet<u32>,
    ) -> Result<Box<dyn PoseRefiner>> {
        match self {
            Refiner::Icp(settings) => Ok(Box::new(IcpRefiner {
                settings: *settings,
                models: load_models(dataset, obj_ids)?,
            })),
        }
    }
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
