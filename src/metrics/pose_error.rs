//! Pose errors between an estimate and a ground-truth pose.
//!
//! Notation: model points `x_i` (i = 1..N), estimate `(R_e, t_e)`, ground
//! truth `(R_g, t_g)`. Each function computes what the BOP toolkit's
//! `pose_error.py` computes, in float64, with means summed as numpy does.

use super::nearest::NearestVertexIndex;
use super::numpy_mean;
use crate::math::{Camera, Point3, Pose};

/// ADD (mm): `mean_i |(R_e x_i + t_e) - (R_g x_i + t_g)|`.
pub fn add(points: &[Point3], est: &Pose, gt: &Pose) -> f64 {
    let d: Vec<f64> = points
        .iter()
        .map(|x| (est.transform_point(x) - gt.transform_point(x)).norm())
        .collect();
    numpy_mean(&d)
}

/// ADD-S as BOP computes it (`adi`, mm): the mean over the ground-truth-posed
/// points of the distance to the nearest estimate-posed point. `index` must
/// be built over `points`.
///
/// The search runs in the estimate's model frame (each query mapped back by
/// the inverse pose); the distance to the vertex found is then measured in
/// the camera frame, exactly as the toolkit's k-d tree measures it.
pub fn adds_gt_to_est(points: &[Point3], index: &NearestVertexIndex, est: &Pose, gt: &Pose) -> f64 {
    let to_model = est.inverse();
    let mut d = vec![0.0; points.len()];
    let mut previous = 0;
    for &i in index.coherent_order() {
        let y = gt.transform_point(&points[i]);
        let (_, nearest) = index.nearest(&to_model.transform_point(&y), &[i, previous]);
        d[i] = (y - est.transform_point(&points[nearest])).norm();
        previous = nearest;
    }
    numpy_mean(&d)
}

/// ADD-S as DenseFusion computes it (mm): the mean over the estimate-posed
/// points of the distance to the nearest ground-truth-posed point.
pub fn adds_est_to_gt(points: &[Point3], index: &NearestVertexIndex, est: &Pose, gt: &Pose) -> f64 {
    adds_gt_to_est(points, index, gt, est)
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

/// 2D projection error (px): mean pixel distance between the projections of
/// the model points in the two poses.
pub fn projection_error_px(points: &[Point3], camera: &Camera, est: &Pose, gt: &Pose) -> f64 {
    let d: Vec<f64> = points
        .iter()
        .map(|x| {
            pixel_distance(
                camera.project(&est.transform_point(x)),
                camera.project(&gt.transform_point(x)),
            )
        })
        .collect();
    numpy_mean(&d)
}

/// MSSD (mm): the minimum over the symmetry transformations `S` of the
/// maximum vertex distance `|R_e x + t_e - (R_g S x + t_g)|`. `symmetries`
/// must hold the identity (see [`super::symmetry::symmetry_transformations`]).
pub fn mssd(points: &[Point3], symmetries: &[Pose], est: &Pose, gt: &Pose) -> f64 {
    let posed_est: Vec<Point3> = points.iter().map(|x| est.transform_point(x)).collect();
    min_over_symmetries(points, symmetries, gt, |i, y| (posed_est[i] - y).norm())
}

/// MSPD (px): MSSD with projected pixel positions instead of 3D points.
pub fn mspd(points: &[Point3], symmetries: &[Pose], camera: &Camera, est: &Pose, gt: &Pose) -> f64 {
    let proj_est: Vec<[f64; 2]> = points
        .iter()
        .map(|x| camera.project(&est.transform_point(x)))
        .collect();
    min_over_symmetries(points, symmetries, gt, |i, y| {
        pixel_distance(proj_est[i], camera.project(y))
    })
}

/// `min_S max_i distance(i, R_g S x_i + t_g)`.
fn min_over_symmetries(
    points: &[Point3],
    symmetries: &[Pose],
    gt: &Pose,
    distance: impl Fn(usize, &Point3) -> f64,
) -> f64 {
    symmetries
        .iter()
        .map(|sym| {
            let gt_sym = gt.compose(sym);
            points
                .iter()
                .enumerate()
                .map(|(i, x)| distance(i, &gt_sym.transform_point(x)))
                .fold(f64::NEG_INFINITY, f64::max)
        })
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
