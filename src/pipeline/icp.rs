//! Point-to-point ICP refinement of a pose against the observed points.
//!
//! The observed points see only the visible surface, so correspondences go
//! from each observed point to its nearest point of the model (every
//! observed point has a counterpart on the model; most of the model has none
//! in the observation). The nearest point is on the mesh surface (a `parry3d`
//! `TriMesh` projection, so the vertex spacing does not bias the fit), or the
//! nearest vertex for a model without faces; either structure is built once
//! per model in the model frame, and an observed point `q` is mapped into the
//! model frame of the current pose (`Rᵀ (q - t)`) and searched there.
//! Pairs farther apart than `max_distance` are left out. Each iteration fits
//! the pose to the pairs ([`fit_pose`]); iterations stop when the update
//! moves the model by less than `tolerance` (rotation in degrees and
//! translation in mm), after `max_iterations`, or when fewer than three
//! pairs remain (the last good pose is kept).

use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::TriMesh;

use super::pose_fit::fit_pose;
use crate::math::{Point3, Pose};
use crate::mesh::Mesh;
use crate::metrics::nearest::NearestVertexIndex;
use crate::metrics::pose_error::{rotation_error_deg, translation_error_mm};

/// Settings of the ICP refinement.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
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
            tolerance: 1e-2,
        }
    }
}

/// What the observed points are fitted to: a model's surface, or its
/// vertices when it has no faces.
pub enum IcpTarget {
    /// The triangle surface.
    Surface(TriMesh),
    /// The vertices and their search structure.
    Vertices(Vec<Point3>, NearestVertexIndex),
}

impl IcpTarget {
    /// The target of a mesh: its surface when it has faces.
    pub fn of(mesh: &Mesh) -> Self {
        if !mesh.faces.is_empty() {
            let vertices = mesh
                .vertices
                .iter()
                .map(|v| PVec::new(v.x, v.y, v.z))
                .collect();
            if let Ok(surface) = TriMesh::new(vertices, mesh.faces.clone()) {
                return IcpTarget::Surface(surface);
            }
        }
        IcpTarget::Vertices(
            mesh.vertices.clone(),
            NearestVertexIndex::new(&mesh.vertices),
        )
    }

    /// The nearest model point to `q` (model frame) and its distance;
    /// `hint` carries the last vertex found between calls.
    fn nearest(&self, q: &Point3, hint: &mut usize) -> (f64, Point3) {
        match self {
            IcpTarget::Surface(surface) => {
                let projected = surface
                    .project_local_point(PVec::new(q.x, q.y, q.z), false)
                    .point;
                let p = Point3::new(projected.x, projected.y, projected.z);
                ((p - q).norm(), p)
            }
            IcpTarget::Vertices(vertices, index) => {
                let (distance, nearest) = index.nearest(q, &[*hint]);
                *hint = nearest;
                (distance, vertices[nearest])
            }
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

/// Refines `pose` so that the model (`target`) fits `observed` (camera
/// frame, mm). `diameter` is the object's (mm).
pub fn refine_icp(
    pose: Pose,
    observed: &[Point3],
    target: &IcpTarget,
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
            let (distance, nearest) =
                target.nearest(&current.inverse_transform_point(q), &mut hint);
            if distance <= max_distance {
                model_side.push(nearest);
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
