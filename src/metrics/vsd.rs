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
use crate::render::DepthWindow;

/// The BOP'19 misalignment tolerance `delta` for LM and LM-O (mm).
pub const VSD_DELTA_MM: f64 = 15.0;

/// The BOP'19 VSD misalignment tolerances tau (fractions of the diameter),
/// `np.arange(0.05, 0.51, 0.05)`; the correctness thresholds are the same values.
pub fn bop19_vsd_taus() -> Vec<f64> {
    super::matching::bop19_mssd_thresholds()
}

/// The test scene's depth image (mm, 0 = missing) seen as a distance image:
/// each pixel's distance is computed where VSD looks at it, not for the
/// whole image, with the same arithmetic as a whole distance image's.
#[derive(Clone, Copy, Debug)]
pub struct TestDistance<'a> {
    depth: &'a [f32],
    rays: Rays,
    width: usize,
    height: usize,
}

impl<'a> TestDistance<'a> {
    /// The depth image `depth` (row-major, `camera.width` columns) of `camera`.
    pub fn new(depth: &'a [f32], camera: &'a Camera) -> Self {
        let width = camera.width as usize;
        TestDistance {
            depth,
            rays: Rays::of(camera),
            width,
            height: depth.len().checked_div(width).unwrap_or(0),
        }
    }

    /// The distance (mm) at image pixel `(x, y)`, inside the image.
    #[inline]
    fn at(&self, x: usize, y: usize) -> f64 {
        self.rays.distance(self.depth[y * self.width + x], x, y)
    }
}

/// The distance image of a rendered model in the window it was rendered
/// in ([`crate::render::render_depth_window`]); 0 outside it.
#[derive(Clone, Debug)]
pub struct DistanceWindow {
    x0: usize,
    y0: usize,
    width: usize,
    height: usize,
    distance: Vec<f64>,
}

impl DistanceWindow {
    /// The distances of a render's depth, with the image's pixel coordinates.
    pub fn of(render: &DepthWindow, camera: &Camera) -> Self {
        let (x0, y0, width) = (
            render.x0 as usize,
            render.y0 as usize,
            render.width as usize,
        );
        DistanceWindow {
            x0,
            y0,
            width,
            height: render.height as usize,
            distance: window_distance(&render.depth, camera, x0, y0, width),
        }
    }

    /// The image rows and columns it covers, `[x0, x1) x [y0, y1)`.
    fn bounds(&self) -> [usize; 4] {
        [
            self.x0,
            self.x0 + self.width,
            self.y0,
            self.y0 + self.height,
        ]
    }

    /// The distance at image pixel `(x, y)`, 0 outside the window.
    #[inline]
    fn at(&self, x: usize, y: usize) -> f64 {
        if x >= self.x0 && y >= self.y0 && x < self.x0 + self.width && y < self.y0 + self.height {
            self.distance[(y - self.y0) * self.width + x - self.x0]
        } else {
            0.0
        }
    }
}

/// Distances of `depth`, a window of `width` columns at `(x0, y0)`, from the
/// image's pixel coordinates (integer, as the toolkit's
/// `depth_im_to_dist_im_fast` has them).
fn window_distance(depth: &[f32], camera: &Camera, x0: usize, y0: usize, width: usize) -> Vec<f64> {
    if width == 0 {
        return Vec::new();
    }
    let rays = Rays::of(camera);
    depth
        .iter()
        .enumerate()
        .map(|(i, &z)| rays.distance(z, x0 + i % width, y0 + i / width))
        .collect()
}

/// What back-projects a pixel: the principal point and the inverse focal
/// lengths, each inverse computed once (the same bits as computing it for
/// every pixel).
#[derive(Clone, Copy, Debug)]
struct Rays {
    cx: f64,
    cy: f64,
    inv_fx: f64,
    inv_fy: f64,
}

impl Rays {
    fn of(camera: &Camera) -> Self {
        let (fx, fy, cx, cy) = camera.intrinsics();
        Rays {
            cx,
            cy,
            inv_fx: 1.0 / fx,
            inv_fy: 1.0 / fy,
        }
    }

    /// The distance of the point at depth `z` seen at image pixel `(u, v)`.
    #[inline]
    fn distance(&self, z: f32, u: usize, v: usize) -> f64 {
        if z == 0.0 {
            return 0.0;
        }
        let z = f64::from(z);
        let x = (u as f64 - self.cx) * z * self.inv_fx;
        let y = (v as f64 - self.cy) * z * self.inv_fy;
        (x * x + y * y + z * z).sqrt()
    }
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

/// VSD errors, one per tau, from the test scene's distances and the windows
/// of the model rendered at the ground-truth pose and at the estimate.
/// Pixels outside both windows see neither model and count for nothing, so
/// only the windows' union is visited; the taus (ascending) are counted in
/// the same pass.
pub fn vsd(
    test: &TestDistance<'_>,
    gt: &DistanceWindow,
    est: &DistanceWindow,
    delta: f64,
    taus: &[f64],
    diameter: f64,
) -> Vec<f64> {
    let delta = delta as f32;
    let mut union = 0u64;
    let mut inter = 0u64;
    // costs_from[k]: pixels whose distance reaches taus[k - 1] but not taus[k].
    let mut costs_from = vec![0u64; taus.len() + 1];
    let [gx0, gx1, gy0, gy1] = gt.bounds();
    let [ex0, ex1, ey0, ey1] = est.bounds();
    let (x0, x1) = (gx0.min(ex0), gx1.max(ex1).min(test.width));
    let (y0, y1) = (gy0.min(ey0), gy1.max(ey1).min(test.height));
    for y in y0..y1 {
        for x in x0..x1 {
            let (g, e) = (gt.at(x, y), est.at(x, y));
            if g == 0.0 && e == 0.0 {
                continue;
            }
            let t = test.at(x, y);
            let visib_gt = visible(g, t, delta);
            let visib_est = visible(e, t, delta) || (visib_gt && e > 0.0);
            if visib_gt || visib_est {
                union += 1;
            }
            if visib_gt && visib_est {
                inter += 1;
                let d = (g - e).abs() / diameter;
                costs_from[taus.partition_point(|&tau| tau <= d)] += 1;
            }
        }
    }
    if union == 0 {
        return vec![1.0; taus.len()];
    }
    let complement = union - inter;
    // Pixels with d >= taus[k]: those counted at k + 1 and above.
    let mut at_least = 0u64;
    let mut errors = vec![0.0; taus.len()];
    for k in (0..taus.len()).rev() {
        at_least += costs_from[k + 1];
        errors[k] = (at_least + complement) as f64 / union as f64;
    }
    errors
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-row image's distances as a window over all of it.
    fn row(distance: &[f64]) -> DistanceWindow {
        DistanceWindow {
            x0: 0,
            y0: 0,
            width: distance.len(),
            height: 1,
            distance: distance.to_vec(),
        }
    }

    /// A `width` x `height` camera so long-sighted that a pixel's distance
    /// is its depth, to the last bit (its rays are 1e-9 rad off the axis).
    fn far_sighted(width: usize, height: usize) -> Camera {
        Camera {
            k: crate::math::Matrix3::new(1e12, 0.0, 0.0, 0.0, 1e12, 0.0, 0.0, 0.0, 1.0),
            width: width as u32,
            height: height as u32,
            depth_scale: 1.0,
        }
    }

    fn depth(distance: &[f64]) -> Vec<f32> {
        distance.iter().map(|&d| d as f32).collect()
    }

    fn vsd_row(test: &[f64], gt: &[f64], est: &[f64], taus: &[f64]) -> Vec<f64> {
        let camera = far_sighted(test.len(), 1);
        let depth = depth(test);
        let test = TestDistance::new(&depth, &camera);
        assert_eq!(test.at(0, 0), f64::from(depth[0]));
        vsd(&test, &row(gt), &row(est), 15.0, taus, 100.0)
    }

    #[test]
    fn identical_poses_give_zero_and_disjoint_ones_give_one() {
        let test = vec![1000.0, 1000.0, 0.0, 0.0];
        let gt = vec![1000.0, 1000.0, 0.0, 0.0];
        assert_eq!(vsd_row(&test, &gt, &gt, &[0.05, 0.5]), vec![0.0, 0.0]);
        let est = vec![0.0, 0.0, 1000.0, 1000.0];
        assert_eq!(vsd_row(&test, &gt, &est, &[0.05]), vec![1.0]);
        assert_eq!(vsd_row(&test, &[0.0; 4], &[0.0; 4], &[0.05]), vec![1.0]);
    }

    #[test]
    fn occluded_estimate_pixels_do_not_count_and_depth_differences_do() {
        // Pixel 0: both visible, 10 mm apart; pixel 1: the estimate lies
        // 100 mm behind the test surface but the ground truth is visible
        // there, so it counts as visible; pixel 2: estimate hidden.
        let test = vec![1000.0, 1000.0, 900.0];
        let gt = vec![1010.0, 1000.0, 0.0];
        let est = vec![1000.0, 1100.0, 1000.0];
        let e = vsd_row(&test, &gt, &est, &[0.05, 0.1, 0.2, 2.0]);
        // Union = {0, 1}; dists 0.1 (reaches 0.1: a cost there) and 1.0.
        assert_eq!(e, vec![1.0, 1.0, 0.5, 0.0]);
    }

    #[test]
    fn windows_anywhere_give_what_whole_images_give() {
        // A 4 x 3 image; the ground truth in columns 1-2 of rows 0-1, the
        // estimate in column 2-3 of rows 1-2.
        let (w, h) = (4, 3);
        let test: Vec<f64> = (0..w * h).map(|i| 990.0 + i as f64).collect();
        let mut gt_full = vec![0.0; w * h];
        let mut est_full = vec![0.0; w * h];
        for (x, y, d) in [
            (1, 0, 1000.0),
            (2, 0, 1001.0),
            (1, 1, 1002.0),
            (2, 1, 1003.0),
        ] {
            gt_full[y * w + x] = d;
        }
        for (x, y, d) in [
            (2, 1, 1010.0),
            (3, 1, 995.0),
            (2, 2, 1000.0),
            (3, 2, 1030.0),
        ] {
            est_full[y * w + x] = d;
        }
        let whole = |d: &[f64]| DistanceWindow {
            x0: 0,
            y0: 0,
            width: w,
            height: h,
            distance: d.to_vec(),
        };
        let window = |d: &[f64], x0: usize, y0: usize, ww: usize, hh: usize| DistanceWindow {
            x0,
            y0,
            width: ww,
            height: hh,
            distance: (0..ww * hh)
                .map(|i| d[(y0 + i / ww) * w + x0 + i % ww])
                .collect(),
        };
        let taus = bop19_vsd_taus();
        let camera = far_sighted(w, h);
        let depth = depth(&test);
        let test = TestDistance::new(&depth, &camera);
        let expected = vsd(
            &test,
            &whole(&gt_full),
            &whole(&est_full),
            15.0,
            &taus,
            50.0,
        );
        let windowed = vsd(
            &test,
            &window(&gt_full, 1, 0, 2, 2),
            &window(&est_full, 2, 1, 2, 2),
            15.0,
            &taus,
            50.0,
        );
        assert_eq!(expected, windowed);
        // Not a trivial case: the error falls between the taus.
        assert!(
            expected[0] > expected[9] && expected[9] > 0.0,
            "{expected:?}"
        );
    }

    #[test]
    fn distance_is_the_ray_length() {
        let camera = Camera::linemod();
        let mut depth = vec![0f32; 640 * 480];
        depth[0] = 1000.0;
        depth[641] = 1234.5;
        let test = TestDistance::new(&depth, &camera);
        let x = -325.2611 * 1000.0 / 572.4114;
        let y = -242.04899 * 1000.0 / 573.57043;
        assert!((test.at(0, 0) - (x * x + y * y + 1e6f64).sqrt()).abs() < 1e-9);
        assert_eq!(test.at(1, 0), 0.0);
        // Where VSD looks and over a whole window, the same bits.
        let whole = window_distance(&depth, &camera, 0, 0, 640);
        assert_eq!(test.at(0, 0).to_bits(), whole[0].to_bits());
        assert_eq!(test.at(1, 1).to_bits(), whole[641].to_bits());
    }
}
