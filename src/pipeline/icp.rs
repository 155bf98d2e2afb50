//! Point-to-point ICP refinement of a pose against the observed points.
//!
//! The observed points see only the visible surface, so correspondences go
//! from each observed point to its nearest model vertex (every observed
//! point has a counterpart on the model; most model vertices have none in
//! the observation). Nearest vertices come from a `parry3d` BVH built once
//! per model in the model frame; an observed point `q` is mapped into the
//! model frame of the current pose (`Rᵀ (q - t)`) and searched there.
//! Pairs farther apart than `max_distance` are left out. Each iteration fits
//! the pose to the pairs ([`fit_pose`]); iterations stop when the update
//! moves the model by less than `tolerance` (rotation in degrees and
//! translation in mm), after `max_iterations`, or when fewer than three
//! pairs remain (the last good pose is kept).

use super::pose_fit::fit_pose;
use crate::math::{Point3, Pose};
use crate::metrics::nearest::NearestVertexIndex;
use crate::metrics::pose_error::{rotation_error_deg, translation_error_mm};

/// Settings of the ICP refinement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpSettings {
    /// Iteration cap.
    pub max_iterations: usize,
    /// Largest pair distance, as a fraction of the object's diameter.
    pub max_distance_fraction: f64,
    /// Stop when an update rotates by less than this (deg) and translates
    /// by less than this (mm).
    pub tolerance: f64,
}

impl Default for IcpSettings {
    fn default() -> Self {
        IcpSettings {
            max_iterations: 30,
            max_distance_fraction: 0.1,
            tolerance: 1e-3,
        }
    }
}

/// The refined pose and the iterations run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpResult {
    /// The refined pose.
    pub pose: Pose,
    /// Iterations run.
    pub iterations: usize,
}

/// Refines `pose` so that the model (`vertices`, indexed by `index`) fits
/// `observed` (camera frame, mm). `diameter` is the object's (mm).
pub fn refine_icp(
    pose: Pose,
    observed: &[Point3],
    vertices: &[Point3],
    index: &NearestVertexIndex,
    diameter: f64,
    settings: &IcpSettings,
) -> IcpResult {
    let max_distance = settings.max_distance_fraction * diameter;
    let mut current = pose;
    let mut hint = 0usize;
    let mut model_side = Vec::with_capacity(observed.len());
    let mut scene_side = Vec::with_capacity(observed.len());
    for iteration in 1..=settings.max_iterations {
        model_side.clear();
        scene_side.clear();
        for q in observed {
            let (distance, nearest) = index.nearest(&current.inverse_transform_point(q), &[hint]);
            hint = nearest;
            if distance <= max_distance {
                model_side.push(vertices[nearest]);
                scene_side.push(*q);
            }
        }
        let weights = vec![1.0; model_side.len()];
        let Ok(next) = fit_pose(&model_side, &scene_side, &weights) else {
            return IcpResult {
                pose: current,
                iterations: iteration - 1,
            };
        };
        let moved_deg = rotation_error_deg(&next, &current);
        let moved_mm = translation_error_mm(&next, &current);
        current = next;
        if moved_deg < settings.tolerance && moved_mm < settings.tolerance {
            return IcpResult {
                pose: current,
                iterations: iteration,
            };
        }
    }
    IcpResult {
        pose: current,
        iterations: settings.max_iterations,
    }
}
