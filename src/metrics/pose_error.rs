//! Pose errors between an estimate and a ground-truth pose.
//!
//! Notation: model points `x_i` (i = 1..N), estimate `(R_e, t_e)`, ground
//! truth `(R_g, t_g)`. Each function computes what the BOP toolkit's
//! `pose_error.py` computes, in float64, with means summed as numpy does.
//!
//! The errors of one pair share its posed points: a [`PosedPair`] poses the
//! points by both poses once, its [`ProjectedPair`] projects them once; the
//! free functions are the same errors for a single use.

use super::nearest::NearestVertexIndex;
use super::numpy_mean;
use crate::math::{Camera, Point3, Pose};

/// The model points of one pair under the estimate and under the ground
/// truth (camera frame), each posed once for every error of the pair.
pub struct PosedPair<'a> {
    points: &'a [Point3],
    est: &'a Pose,
    gt: &'a Pose,
    est_points: Vec<Point3>,
    gt_points: Vec<Point3>,
}

impl<'a> PosedPair<'a> {
    /// Poses `points` (model frame) by `est` and by `gt`.
    pub fn new(points: &'a [Point3], est: &'a Pose, gt: &'a Pose) -> Self {
        PosedPair {
            points,
            est,
            gt,
            est_points: points.iter().map(|x| est.transform_point(x)).collect(),
            gt_points: points.iter().map(|x| gt.transform_point(x)).collect(),
        }
    }

    /// ADD (mm): `mean_i |(R_e x_i + t_e) - (R_g x_i + t_g)|`.
    pub fn add(&self) -> f64 {
        let d: Vec<f64> = (self.est_points.iter().zip(&self.gt_points))
            .map(|(e, g)| (e - g).norm())
            .collect();
        numpy_mean(&d)
    }

    /// ADD-S as BOP computes it (`adi`, mm): the mean over the
    /// ground-truth-posed points of the distance to the nearest
    /// estimate-posed point. `index` must be built over the pair's points.
    pub fn adds_gt_to_est(&self, index: &NearestVertexIndex) -> f64 {
        mean_nearest_distance(&self.gt_points, &self.est_points, self.est, index)
    }

    /// ADD-S as DenseFusion computes it (mm): the mean over the
    /// estimate-posed points of the distance to the nearest
    /// ground-truth-posed point. `index` must be built over the pair's
    /// points.
    pub fn adds_est_to_gt(&self, index: &NearestVertexIndex) -> f64 {
        mean_nearest_distance(&self.est_points, &self.gt_points, self.gt, index)
    }

    /// MSSD (mm): the minimum over the symmetry transformations `S` of the
    /// maximum vertex distance `|R_e x + t_e - (R_g S x + t_g)|`.
    /// `symmetries` must hold the identity (see
    /// [`super::symmetry::symmetry_transformations`]).
    pub fn mssd(&self, symmetries: &[Pose]) -> f64 {
        min_over_symmetries(symmetries, |sym| {
            if is_identity(sym) {
                farthest((self.est_points.iter().zip(&self.gt_points)).map(|(e, g)| (e - g).norm()))
            } else {
                let gt_sym = self.gt.compose(sym);
                farthest(
                    (self.points.iter().zip(&self.est_points))
                        .map(|(x, e)| (e - gt_sym.transform_point(x)).norm()),
                )
            }
        })
    }

    /// The pair's points projected into the image by `camera`, for the
    /// errors in pixels.
    pub fn in_image<'p>(&'p self, camera: &'p Camera) -> ProjectedPair<'p> {
        let project = |points: &[Point3]| points.iter().map(|y| camera.project(y)).collect();
        ProjectedPair {
            pair: self,
            camera,
            est_pixels: project(&self.est_points),
            gt_pixels: project(&self.gt_points),
        }
    }
}

/// A [`PosedPair`]'s points projected into the image.
pub struct ProjectedPair<'a> {
    pair: &'a PosedPair<'a>,
    camera: &'a Camera,
    est_pixels: Vec<[f64; 2]>,
    gt_pixels: Vec<[f64; 2]>,
}

impl ProjectedPair<'_> {
    /// 2D projection error (px): mean pixel distance between the
    /// projections of the model points in the two poses.
    pub fn projection_error(&self) -> f64 {
        let d: Vec<f64> = (self.est_pixels.iter().zip(&self.gt_pixels))
            .map(|(&e, &g)| pixel_distance(e, g))
            .collect();
        numpy_mean(&d)
    }

    /// MSPD (px): MSSD with projected pixel positions instead of 3D points;
    /// `symmetries` as for [`PosedPair::mssd`].
    pub fn mspd(&self, symmetries: &[Pose]) -> f64 {
        min_over_symmetries(symmetries, |sym| {
            if is_identity(sym) {
                farthest(
                    (self.est_pixels.iter().zip(&self.gt_pixels))
                        .map(|(&e, &g)| pixel_distance(e, g)),
                )
            } else {
                let gt_sym = self.pair.gt.compose(sym);
                farthest(
                    (self.pair.points.iter().zip(&self.est_pixels)).map(|(x, &e)| {
                        pixel_distance(e, self.camera.project(&gt_sym.transform_point(x)))
                    }),
                )
            }
        })
    }
}

/// ADD (mm); see [`PosedPair::add`].
pub fn add(points: &[Point3], est: &Pose, gt: &Pose) -> f64 {
    PosedPair::new(points, est, gt).add()
}

/// ADD-S as BOP computes it (`adi`, mm); see [`PosedPair::adds_gt_to_est`].
pub fn adds_gt_to_est(points: &[Point3], index: &NearestVertexIndex, est: &Pose, gt: &Pose) -> f64 {
    PosedPair::new(points, est, gt).adds_gt_to_est(index)
}

/// ADD-S as DenseFusion computes it (mm); see
/// [`PosedPair::adds_est_to_gt`].
pub fn adds_est_to_gt(points: &[Point3], index: &NearestVertexIndex, est: &Pose, gt: &Pose) -> f64 {
    PosedPair::new(points, est, gt).adds_est_to_gt(index)
}

/// Rotation error (degrees): `acos((trace(R_e R_gᵀ) - 1) / 2)`, the cosine
/// clamped to [-1, 1].
pub fn rotation_error_deg(est: &Pose, gt: &Pose) -> f64 {
    let cos = 0.5 * ((est.rotation * gt.rotation.transpose()).trace() - 1.0);
    180.0 * cos.clamp(-1.0, 1.0).acos() / std::f64::consts::PI
}

/// Translation error (mm): `|t_g - t_e|`.
pub fn translation_error_mm(est: &Pose, gt: &Pose) -> f64 {
    (gt.translation - est.translation).norm()
}

/// 2D projection error (px); see [`ProjectedPair::projection_error`].
pub fn projection_error_px(points: &[Point3], camera: &Camera, est: &Pose, gt: &Pose) -> f64 {
    PosedPair::new(points, est, gt)
        .in_image(camera)
        .projection_error()
}

/// MSSD (mm); see [`PosedPair::mssd`].
pub fn mssd(points: &[Point3], symmetries: &[Pose], est: &Pose, gt: &Pose) -> f64 {
    PosedPair::new(points, est, gt).mssd(symmetries)
}

/// MSPD (px); see [`ProjectedPair::mspd`].
pub fn mspd(points: &[Point3], symmetries: &[Pose], camera: &Camera, est: &Pose, gt: &Pose) -> f64 {
    PosedPair::new(points, est, gt)
        .in_image(camera)
        .mspd(symmetries)
}

/// The mean over `from` of the distance to the nearest of `to`, the points
/// of one model posed by `to_pose`, with `index` built over that model.
///
/// The search runs in the model frame (each query mapped back by the
/// inverse pose; see [`NearestVertexIndex::nearest_each`]); the distance to
/// the vertex found is then measured in the camera frame, exactly as the
/// toolkit's k-d tree measures it.
fn mean_nearest_distance(
    from: &[Point3],
    to: &[Point3],
    to_pose: &Pose,
    index: &NearestVertexIndex,
) -> f64 {
    let to_model = to_pose.inverse();
    let mut d = vec![0.0; from.len()];
    index.nearest_each(
        |i| to_model.transform_point(&from[i]),
        |i, nearest| d[i] = (from[i] - to[nearest]).norm(),
    );
    numpy_mean(&d)
}

/// Whether `pose` is exactly the identity (the first symmetry
/// transformation), under which `gt ∘ pose` poses as `gt` does.
fn is_identity(pose: &Pose) -> bool {
    *pose == Pose::identity()
}

/// The largest of `distances`.
fn farthest(distances: impl Iterator<Item = f64>) -> f64 {
    distances.fold(f64::NEG_INFINITY, f64::max)
}

/// `min_S per_symmetry(S)`.
fn min_over_symmetries(symmetries: &[Pose], per_symmetry: impl Fn(&Pose) -> f64) -> f64 {
    symmetries
        .iter()
        .map(per_symmetry)
        .fold(f64::INFINITY, f64::min)
}

/// `|a - b|` as numpy's `linalg.norm(a - b, axis=1)` computes it:
/// `sqrt(dx² + dy²)` (no `hypot`, whose rescaling costs time and can differ
/// in the last bit).
#[inline]
fn pixel_distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}
