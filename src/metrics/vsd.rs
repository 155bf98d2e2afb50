//! Visible Surface Discrepancy (VSD), BOP'19 variant, as the BOP toolkit's
//! `pose_error.vsd` computes it with `visib_mode = 'bop19'` and the `step`
//! cost:
//!
//! 1. depth images (test, model at the ground-truth pose, model at the
//!    estimate) become distance images: the length of the ray to each pixel's
//!    point, `sqrt(X² + Y² + Z²)` with `X = (u - cx) Z / fx`,
//!    `Y = (v - cy) Z / fy`;
//! 2. the ground truth is visible where it is rendered and not more than
//!    `delta` behind the test surface (or the test depth is missing); the
//!    estimate likewise, plus wherever the ground truth is visible and the
//!    estimate is rendered;
//! 3. for each tau, the error is the share of the union of both visible
//!    masks that is either outside their intersection or, inside it, has a
//!    distance difference of at least `tau` (distances divided by the
//!    diameter). An empty union gives 1.
//!
//! Comparisons with `delta` are made in float32, as the toolkit's casts do.

use crate::math::{Camera, Vector3};

/// The BOP'19 misalignment tolerance `delta` for LM and LM-O (mm).
pub const VSD_DELTA_MM: f64 = 15.0;

/// The BOP'19 VSD misalignment tolerances tau (fractions of the diameter),
/// `np.arange(0.05, 0.51, 0.05)`; the correctness thresholds are the same values.
pub fn bop19_vsd_taus() -> Vec<f64> {
    super::matching::bop19_mssd_thresholds()
}

/// Converts a depth image (mm, 0 = missing) into a distance image (mm).
pub fn depth_to_distance(depth: &[f32], camera: &Camera) -> Vec<f64> {
    let (fx, fy, cx, cy) = camera.intrinsics();
    let w = camera.width as usize;
    depth
        .iter()
        .enumerate()
        .map(|(i, &z)| {
            let z = f64::from(z);
            let x = ((i % w) as f64 - cx) * z * (1.0 / fx);
            let y = ((i / w) as f64 - cy) * z * (1.0 / fy);
            (x * x + y * y + z * z).sqrt()
        })
        .collect()
}

/// The toolkit's shortcut: whether the image projections of the bounding
/// spheres (radius `radius`) centred at `t_e` and `t_g` may overlap. When they
/// do not, VSD is 1 for every tau without rendering.
pub fn sphere_projections_overlap(radius: f64, t_e: &Vector3, t_g: &Vector3) -> bool {
    let p_e = t_e.xy() / t_e.z;
    let p_g = t_g.xy() / t_g.z;
    (p_e - p_g).norm() < radius * (1.0 / t_e.z + 1.0 / t_g.z)
}

/// Whether a model pixel is visible against the test surface (`bop19` mode).
#[inline]
fn visible(d_model: f64, d_test: f64, delta: f32) -> bool {
    d_model > 0.0 && ((d_model as f32 - d_test as f32) <= delta || d_test == 0.0)
}

/// VSD errors, one per tau, from the distance images of the test scene, the
/// model at the ground-truth pose and the model at the estimate.
pub fn vsd(
    dist_test: &[f64],
    dist_gt: &[f64],
    dist_est: &[f64],
    delta: f64,
    taus: &[f64],
    diameter: f64,
) -> Vec<f64> {
    let delta = delta as f32;
    let mut union = 0u64;
    let mut inter = 0u64;
    let mut dists = Vec::new();
    for ((&t, &g), &e) in dist_test.iter().zip(dist_gt).zip(dist_est) {
        let visib_gt = visible(g, t, delta);
        let visib_est = visible(e, t, delta) || (visib_gt && e > 0.0);
        if visib_gt || visib_est {
            union += 1;
        }
        if visib_gt && visib_est {
            inter += 1;
            dists.push((g - e).abs() / diameter);
        }
    }
    if union == 0 {
        return vec![1.0; taus.len()];
    }
    let complement = union - inter;
    taus.iter()
        .map(|&tau| {
            let costs = dists.iter().filter(|&&d| d >= tau).count() as u64;
            (costs + complement) as f64 / union as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_poses_give_zero_and_disjoint_ones_give_one() {
        let test = vec![1000.0, 1000.0, 0.0, 0.0];
        let gt = vec![1000.0, 1000.0, 0.0, 0.0];
        assert_eq!(
            vsd(&test, &gt, &gt, 15.0, &[0.05, 0.5], 100.0),
            vec![0.0, 0.0]
        );
        let est = vec![0.0, 0.0, 1000.0, 1000.0];
        assert_eq!(vsd(&test, &gt, &est, 15.0, &[0.05], 100.0), vec![1.0]);
        assert_eq!(
            vsd(&test, &[0.0; 4], &[0.0; 4], 15.0, &[0.05], 100.0),
            vec![1.0]
        );
    }

    #[test]
    fn occluded_estimate_pixels_do_not_count_and_depth_differences_do() {
        // Pixel 0: both visible, 10 mm apart; pixel 1: the estimate lies
        // 100 mm behind the test surface but the ground truth is visible
        // there, so it counts as visible; pixel 2: estimate hidden.
        let test = vec![1000.0, 1000.0, 900.0];
        let gt = vec![1010.0, 1000.0, 0.0];
        let est = vec![1000.0, 1100.0, 1000.0];
        let e = vsd(&test, &gt, &est, 15.0, &[0.05, 0.2, 2.0], 100.0);
        // Union = {0, 1}; dists 0.1 and 1.0.
        assert_eq!(e, vec![1.0, 0.5, 0.0]);
    }

    #[test]
    fn distance_is_the_ray_length() {
        let camera = Camera::linemod();
        let mut depth = vec![0f32; 640 * 480];
        depth[0] = 1000.0;
        let d = depth_to_distance(&depth, &camera);
        let x = -325.2611 * 1000.0 / 572.4114;
        let y = -242.04899 * 1000.0 / 573.57043;
        assert!((d[0] - (x * x + y * y + 1e6f64).sqrt()).abs() < 1e-9);
        assert_eq!(d[1], 0.0);
    }
}
