//! Pose errors between an estimate and a ground-truth pose.
//!
//! Notation: model points `x_i` (i = 1..N), estimate `(R_e, t_e)`, ground
//! truth `(R_g, t_g)`. Each function computes what the BOP toolkit's
//! `pose_error.py` computes, in float64, with means summed as numpy does.
//!
//! The errors of one pair share its posed points: a [`PosedPair`] poses the
//! points by both poses once, its [`ProjectedPair`] projects them once; the
//! free functions are the same errors for a single use. Each of the two
//! passes also measures what the pair's errors under the identity need
//! (the distances that ADD and the projection error average, the largest
//! square that MSSD and MSPD take), so that no error reads the points
//! again unless the model has other symmetries.

use super::delaunay::DelaunayGraph;
use super::nearest::NearestVertexIndex;
use super::numpy_mean;
use super::voronoi_grid::VoronoiGrid;
use crate::math::{Camera, Point3, Pose};

/// Defines `$name`, which calls `$avx2` where the CPU has AVX2 and
/// `$portable` elsewhere, and `$avx2`: `$portable` (an `#[inline(always)]`
/// function of the same arguments, holding the body) compiled for AVX2.
/// Without FMA, so that every lane rounds as the portable code does: the
/// same bits on any CPU. The doc comments that open the invocation are
/// `$name`'s.
macro_rules! avx2_dispatch {
    ($(#[$attr:meta])* $vis:vis fn $name:ident / $avx2:ident => $portable:ident(
        $($arg:ident: $ty:ty),* $(,)?
    ) -> $ret:ty) => {
        $(#[$attr])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                return unsafe { $avx2($($arg),*) };
            }
            $portable($($arg),*)
        }

        #[doc = concat!("[`", stringify!($name), "`] compiled for AVX2.")]
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2($($arg: $ty),*) -> $ret {
            $portable($($arg),*)
        }
    };
}

/// The model points of one pair under the estimate and under the ground
/// truth (camera frame), each posed once for every error of the pair.
pub struct PosedPair<'a> {
    points: &'a [Point3],
    est: &'a Pose,
    gt: &'a Pose,
    est_points: Vec<Point3>,
    gt_points: Vec<Point3>,
    /// ADD, measured while posing.
    add: f64,
    /// The largest `|R_e x + t_e - (R_g x + t_g)|²`: MSSD's square under
    /// the identity.
    largest_square: f64,
}

impl<'a> PosedPair<'a> {
    /// Poses `points` (model frame) by `est` and by `gt`, and measures the
    /// distances between the two.
    pub fn new(points: &'a [Point3], est: &'a Pose, gt: &'a Pose) -> Self {
        let (est_points, gt_points, add, largest_square) = pose_pair(points, est, gt);
        PosedPair {
            points,
            est,
            gt,
            est_points,
            gt_points,
            add,
            largest_square,
        }
    }

    /// ADD (mm): `mean_i |(R_e x_i + t_e) - (R_g x_i + t_g)|`.
    pub fn add(&self) -> f64 {
        self.add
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
        min_farthest(symmetries, |sym, bound| {
            if is_identity(sym) {
                self.largest_square
            } else {
                let gt_sym = self.gt.compose(sym);
                largest_below(
                    (self.points.iter().zip(&self.est_points))
                        .map(|(x, e)| (e - gt_sym.transform_point(x)).norm_squared()),
                    bound,
                )
            }
        })
    }

    /// The pair's points projected into the image by `camera`, for the
    /// errors in pixels, and the pixel distances between the two.
    pub fn in_image<'p>(&'p self, camera: &'p Camera) -> ProjectedPair<'p> {
        let (est_pixels, projection_error, largest_square) =
            project_pair(&self.est_points, &self.gt_points, camera);
        ProjectedPair {
            pair: self,
            camera,
            est_pixels,
            projection_error,
            largest_square,
        }
    }
}

/// A [`PosedPair`]'s points projected into the image.
pub struct ProjectedPair<'a> {
    pair: &'a PosedPair<'a>,
    camera: &'a Camera,
    est_pixels: Vec<[f64; 2]>,
    /// The projection error, measured while projecting.
    projection_error: f64,
    /// The largest squared pixel distance: MSPD's square under the
    /// identity.
    largest_square: f64,
}

impl ProjectedPair<'_> {
    /// 2D projection error (px): mean pixel distance between the
    /// projections of the model points in the two poses.
    pub fn projection_error(&self) -> f64 {
        self.projection_error
    }

    /// MSPD (px): MSSD with projected pixel positions instead of 3D points;
    /// `symmetries` as for [`PosedPair::mssd`].
    pub fn mspd(&self, symmetries: &[Pose]) -> f64 {
        min_farthest(symmetries, |sym, bound| {
            if is_identity(sym) {
                self.largest_square
            } else {
                let gt_sym = self.pair.gt.compose(sym);
                largest_below(
                    (self.pair.points.iter().zip(&self.est_pixels)).map(|(x, &e)| {
                        squared_pixel_distance(e, self.camera.project(&gt_sym.transform_point(x)))
                    }),
                    bound,
                )
            }
        })
    }
}

/// A model's points posed by one pose and projected into the image, held
/// as columns (x, y, z, u, v) so that the errors between two such sets run
/// over contiguous numbers. Each value is the one [`Pose::transform_point`]
/// and [`Camera::project`] give, bit for bit.
pub struct PointsInImage {
    xyz: [Vec<f64>; 3],
    uv: [Vec<f64>; 2],
}

impl PointsInImage {
    /// Poses `points` (model frame) by `pose` and projects them by `camera`.
    pub fn new(points: &[Point3], pose: &Pose, camera: &Camera) -> Self {
        let n = points.len();
        let mut xyz = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let mut uv = [vec![0.0; n], vec![0.0; n]];
        {
            let [xs, ys, zs] = &mut xyz;
            let [us, vs] = &mut uv;
            pose_and_project(points, pose, camera, [xs, ys, zs], [us, vs]);
        }
        PointsInImage { xyz, uv }
    }
}

/// `y = R x + t` and `(K y)_{xy} / (K y)_z` of each of `points` into the
/// columns (each as long as `points`), each sum in the order of nalgebra's
/// matrix-vector product (tested against it). Where `K` is a pinhole
/// matrix (no skew, last row `0 0 1`) its zero terms are left out, which
/// changes no bit: adding an exact zero to a sum does not change it.
#[inline(always)]
fn pose_and_project(
    points: &[Point3],
    pose: &Pose,
    camera: &Camera,
    [xs, ys, zs]: [&mut [f64]; 3],
    [us, vs]: [&mut [f64]; 2],
) {
    let (r, t, k) = (&pose.rotation, &pose.translation, &camera.k);
    let columns = xs.iter_mut().zip(ys.iter_mut()).zip(zs.iter_mut());
    for (p, ((x, y), z)) in points.iter().zip(columns) {
        let row = |i: usize| r[(i, 0)] * p.x + r[(i, 1)] * p.y + r[(i, 2)] * p.z + t[i];
        (*x, *y, *z) = (row(0), row(1), row(2));
    }
    let pixels = us.iter_mut().zip(vs.iter_mut());
    let posed = xs.iter().zip(ys.iter().zip(zs.iter()));
    let pinhole = k[(0, 1)] == 0.0
        && k[(1, 0)] == 0.0
        && k[(2, 0)] == 0.0
        && k[(2, 1)] == 0.0
        && k[(2, 2)] == 1.0;
    if pinhole {
        let (fx, cx, fy, cy) = (k[(0, 0)], k[(0, 2)], k[(1, 1)], k[(1, 2)]);
        for ((u, v), (&x, (&y, &z))) in pixels.zip(posed) {
            (*u, *v) = ((fx * x + cx * z) / z, (fy * y + cy * z) / z);
        }
    } else {
        for ((u, v), (&x, (&y, &z))) in pixels.zip(posed) {
            let h = |i: usize| k[(i, 0)] * x + k[(i, 1)] * y + k[(i, 2)] * z;
            let hz = h(2);
            (*u, *v) = (h(0) / hz, h(1) / hz);
        }
    }
}

/// A ground truth's model points under each symmetry transformation,
/// posed and projected once for every estimate scored against it (6D
/// detection scores up to 100 estimates of an image against each of its
/// ground truths). Its errors ([`detection_errors`]) equal
/// [`PosedPair::mssd`] and [`ProjectedPair::mspd`] bit for bit.
pub struct SymmetricTarget {
    /// Per symmetry `S`: the points posed by `R_g S x_i + t_g`.
    per_symmetry: Vec<PointsInImage>,
}

impl SymmetricTarget {
    /// Poses `points` by `gt` under each of `symmetries` (which hold the
    /// identity, as for [`PosedPair::mssd`]) and projects them by `camera`.
    pub fn new(points: &[Point3], symmetries: &[Pose], gt: &Pose, camera: &Camera) -> Self {
        let per_symmetry = symmetries
            .iter()
            .map(|sym| {
                let pose = if is_identity(sym) {
                    *gt
                } else {
                    gt.compose(sym)
                };
                PointsInImage::new(points, &pose, camera)
            })
            .collect();
        SymmetricTarget { per_symmetry }
    }
}

/// Points posed at a time by [`detection_errors`]: five columns of them
/// (10 KB) stay in the first-level cache while every target reads them.
const ERROR_BLOCK: usize = 256;

/// Independent lanes of a running maximum: a maximum does not depend on
/// the order, and four lanes let the compiler keep them in registers.
const LANES: usize = 4;

avx2_dispatch! {
    /// The MSSD (mm) and MSPD (px) of the estimate `est` of the model whose
    /// points are `points` against each of `targets` (built over the same
    /// points): the points posed and projected block by block, each block
    /// compared with every target's symmetries while it is in the cache. Equal
    /// bit for bit to [`PosedPair::mssd`] and [`ProjectedPair::mspd`]: the same
    /// squares (`dx² + dy² (+ dz²)` in order), the largest kept, its root
    /// taken once.
    pub fn detection_errors / detection_errors_avx2 => detection_errors_portable(
        points: &[Point3],
        est: &Pose,
        camera: &Camera,
        targets: &[&SymmetricTarget],
    ) -> Vec<(f64, f64)>
}

#[inline(always)]
fn detection_errors_portable(
    points: &[Point3],
    est: &Pose,
    camera: &Camera,
    targets: &[&SymmetricTarget],
) -> Vec<(f64, f64)> {
    let pairs: Vec<&PointsInImage> = targets.iter().flat_map(|t| &t.per_symmetry).collect();
    let mut largest = vec![([f64::NEG_INFINITY; LANES], [f64::NEG_INFINITY; LANES]); pairs.len()];
    let mut xyz = [[0.0; ERROR_BLOCK]; 3];
    let mut uv = [[0.0; ERROR_BLOCK]; 2];
    for (b, block) in points.chunks(ERROR_BLOCK).enumerate() {
        let (start, m) = (b * ERROR_BLOCK, block.len());
        {
            let [xs, ys, zs] = &mut xyz;
            let [us, vs] = &mut uv;
            let (xs, ys, zs) = (&mut xs[..m], &mut ys[..m], &mut zs[..m]);
            pose_and_project(
                block,
                est,
                camera,
                [xs, ys, zs],
                [us, vs].map(|c| &mut c[..m]),
            );
        }
        for (gt, (l3, l2)) in pairs.iter().zip(largest.iter_mut()) {
            let gt3: [&[f64]; 3] = std::array::from_fn(|c| &gt.xyz[c][start..start + m]);
            let gt2: [&[f64]; 2] = std::array::from_fn(|c| &gt.uv[c][start..start + m]);
            update_largest(&xyz.each_ref().map(|c| &c[..m]), &gt3, l3);
            update_largest(&uv.each_ref().map(|c| &c[..m]), &gt2, l2);
        }
    }
    let mut errors = Vec::with_capacity(targets.len());
    let mut next = largest.iter();
    for target in targets {
        let (mut mssd, mut mspd) = (f64::INFINITY, f64::INFINITY);
        for (l3, l2) in next.by_ref().take(target.per_symmetry.len()) {
            mssd = mssd.min(farthest(l3.iter().copied()));
            mspd = mspd.min(farthest(l2.iter().copied()));
        }
        errors.push((mssd, mspd));
    }
    errors
}

/// Raises `lanes` to the largest squared distance between the points
/// `a[.][i]` and `b[.][i]` given as `D` columns of equal length: the square
/// summed over the columns in order.
#[inline(always)]
fn update_largest<const D: usize>(a: &[&[f64]; D], b: &[&[f64]; D], lanes: &mut [f64; LANES]) {
    let n = a[0].len();
    let a: [&[f64]; D] = std::array::from_fn(|c| &a[c][..n]);
    let b: [&[f64]; D] = std::array::from_fn(|c| &b[c][..n]);
    // In registers while the loop runs (a store per point otherwise).
    let mut local = *lanes;
    let full = n - n % LANES;
    for start in (0..full).step_by(LANES) {
        let mut squared = [0.0; LANES];
        for c in 0..D {
            let (a, b) = (&a[c][start..start + LANES], &b[c][start..start + LANES]);
            for k in 0..LANES {
                let d = a[k] - b[k];
                squared[k] += d * d;
            }
        }
        for k in 0..LANES {
            local[k] = if squared[k] > local[k] {
                squared[k]
            } else {
                local[k]
            };
        }
    }
    for i in full..n {
        let mut squared = 0.0;
        for c in 0..D {
            let d = a[c][i] - b[c][i];
            squared += d * d;
        }
        local[0] = if squared > local[0] {
            squared
        } else {
            local[0]
        };
    }
    *lanes = local;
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
/// toolkit's k-d tree measures it. Where the CPU has AVX2, the search is
/// compiled for it, as [`pose_pair`] is (its three-operand instructions
/// save moves), and measures the grid's lists with
/// [`VoronoiGrid::nearest_of_avx2`].
fn mean_nearest_distance(
    from: &[Point3],
    to: &[Point3],
    to_pose: &Pose,
    index: &NearestVertexIndex,
) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { mean_nearest_distance_avx2(from, to, to_pose, index) };
    }
    mean_nearest_distance_with(from, to, to_pose, index, VoronoiGrid::nearest_of)
}

/// [`mean_nearest_distance`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn mean_nearest_distance_avx2(
    from: &[Point3],
    to: &[Point3],
    to_pose: &Pose,
    index: &NearestVertexIndex,
) -> f64 {
    mean_nearest_distance_with(from, to, to_pose, index, |graph, list, q| {
        VoronoiGrid::nearest_of_avx2(graph, list, q)
    })
}

/// [`mean_nearest_distance`], the grid's lists measured by `scan`.
#[inline(always)]
fn mean_nearest_distance_with(
    from: &[Point3],
    to: &[Point3],
    to_pose: &Pose,
    index: &NearestVertexIndex,
    scan: impl Fn(&DelaunayGraph, &[u32], &Point3) -> u32,
) -> f64 {
    let to_model = to_pose.inverse();
    let mut d = vec![0.0; from.len()];
    index.nearest_each(
        |i| to_model.transform_point(&from[i]),
        |i, nearest| d[i] = (from[i] - to[nearest]).norm(),
        scan,
    );
    numpy_mean(&d)
}

/// Whether `pose` is exactly the identity (the first symmetry
/// transformation), under which `gt ∘ pose` poses as `gt` does.
fn is_identity(pose: &Pose) -> bool {
    *pose == Pose::identity()
}

avx2_dispatch! {
    /// The points posed by `est` and by `gt`, the mean of their distances (ADD)
    /// and the largest square (MSSD's under the identity): [`PosedPair::new`].
    /// Compiled for AVX2 too, chosen at run time, whose wider lanes pose and
    /// take roots faster; without FMA, so that every bit is the same.
    fn pose_pair / pose_pair_avx2 => pose_pair_portable(
        points: &[Point3],
        est: &Pose,
        gt: &Pose,
    ) -> (Vec<Point3>, Vec<Point3>, f64, f64)
}

#[inline(always)]
fn pose_pair_portable(
    points: &[Point3],
    est: &Pose,
    gt: &Pose,
) -> (Vec<Point3>, Vec<Point3>, f64, f64) {
    let est_points: Vec<Point3> = mapped(points, |x| est.transform_point(x));
    let gt_points: Vec<Point3> = mapped(points, |x| gt.transform_point(x));
    let squares = zipped(&est_points, &gt_points, |e, g| (e - g).norm_squared());
    let (add, largest_square) = mean_root_and_largest(squares);
    (est_points, gt_points, add, largest_square)
}

avx2_dispatch! {
    /// The posed points projected by `camera` (the estimate's kept), the mean
    /// of the pixel distances (the projection error) and their largest square
    /// (MSPD's under the identity): [`PosedPair::in_image`]. Compiled for AVX2
    /// too, as [`pose_pair`].
    fn project_pair / project_pair_avx2 => project_pair_portable(
        est: &[Point3],
        gt: &[Point3],
        camera: &Camera,
    ) -> (Vec<[f64; 2]>, f64, f64)
}

#[inline(always)]
fn project_pair_portable(
    est: &[Point3],
    gt: &[Point3],
    camera: &Camera,
) -> (Vec<[f64; 2]>, f64, f64) {
    let est_pixels = mapped(est, |y| camera.project(y));
    let gt_pixels = mapped(gt, |y| camera.project(y));
    let squares = zipped(&est_pixels, &gt_pixels, |&e, &g| {
        squared_pixel_distance(e, g)
    });
    let (mean, largest) = mean_root_and_largest(squares);
    (est_pixels, mean, largest)
}

/// `f` of each of `a`, in order: what `a.iter().map(f).collect()` gives,
/// written out so that it inlines into the AVX2 copies of the kernels
/// (`collect`'s loop is a function of its own, compiled for the default
/// target: 11.7 to 9.5 ns a point for a pair's errors on a loaded machine).
#[inline(always)]
fn mapped<A, B>(a: &[A], f: impl Fn(&A) -> B) -> Vec<B> {
    let mut out = Vec::with_capacity(a.len());
    for (slot, x) in out.spare_capacity_mut().iter_mut().zip(a) {
        slot.write(f(x));
    }
    // SAFETY: the capacity is at least `a.len()`, so the loop wrote each of
    // the first `a.len()` slots.
    unsafe { out.set_len(a.len()) };
    out
}

/// `f` of each pair of `a` and `b`, in order, as [`mapped`].
#[inline(always)]
fn zipped<A, B, C>(a: &[A], b: &[B], f: impl Fn(&A, &B) -> C) -> Vec<C> {
    let n = a.len().min(b.len());
    let mut out = Vec::with_capacity(n);
    for (slot, (x, y)) in out.spare_capacity_mut().iter_mut().zip(a.iter().zip(b)) {
        slot.write(f(x, y));
    }
    // SAFETY: the capacity is at least `n`, so the loop wrote each of the
    // first `n` slots.
    unsafe { out.set_len(n) };
    out
}

/// The numpy mean of the roots of `squares` (the distances themselves, in
/// their order) and the largest square (`-inf` for none), as
/// [`largest_below`] finds it: a square that is not a number is passed
/// over, by the lanes' comparisons as by `f64::max`.
#[inline(always)]
fn mean_root_and_largest(squares: Vec<f64>) -> (f64, f64) {
    let mut lanes = [f64::NEG_INFINITY; LANES];
    let mut blocks = squares.chunks_exact(LANES);
    for block in blocks.by_ref() {
        for k in 0..LANES {
            lanes[k] = if block[k] > lanes[k] {
                block[k]
            } else {
                lanes[k]
            };
        }
    }
    let rest = blocks.remainder().iter().copied();
    let largest = lanes
        .into_iter()
        .chain(rest)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut roots = squares;
    for d in &mut roots {
        *d = d.sqrt();
    }
    (numpy_mean(&roots), largest)
}

/// The largest of the distances whose squares are `squared`: the root of
/// the largest square, which is the largest root (the square root is
/// monotonic and correctly rounded), one root instead of one per point.
fn farthest(squared: impl Iterator<Item = f64>) -> f64 {
    let largest = squared.fold(f64::NEG_INFINITY, f64::max);
    if largest == f64::NEG_INFINITY {
        largest
    } else {
        largest.sqrt()
    }
}

/// `min_S sqrt(max_i d_i(S)²)`, each symmetry's squared distances given by
/// `squared(S, bound)` through [`largest_below`]: a symmetry's scan stops
/// once its largest square reaches the least one so far (it cannot be the
/// minimum), which a model with a continuous symmetry (630 transformations)
/// mostly does within its first points. The same bits as the full scans:
/// the minimum of the squares is the same, and the square root is
/// monotonic and correctly rounded.
fn min_farthest(symmetries: &[Pose], squared: impl Fn(&Pose, f64) -> f64) -> f64 {
    let least = symmetries
        .iter()
        .fold(f64::INFINITY, |least, sym| least.min(squared(sym, least)));
    if least == f64::NEG_INFINITY {
        least
    } else {
        least.sqrt()
    }
}

/// The largest of `squares`, or a value at least `bound` as soon as one
/// reaches it (the caller then drops it); `-inf` for none.
fn largest_below(squares: impl Iterator<Item = f64>, bound: f64) -> f64 {
    let mut largest = f64::NEG_INFINITY;
    for d in squares {
        largest = largest.max(d);
        if largest >= bound {
            break;
        }
    }
    largest
}

/// `dx² + dy²`, the square of the pixel distance as numpy's
/// `linalg.norm(a - b, axis=1)` computes it, `sqrt(dx² + dy²)` (no
/// `hypot`, whose rescaling costs time and can differ in the last bit).
#[inline]
fn squared_pixel_distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Seeded points about the origin, poses in front of a LINEMOD camera.
    fn pairs() -> Vec<(Vec<Point3>, Pose, Pose)> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let pose = |rng: &mut rand_chacha::ChaCha8Rng| {
            let axis = nalgebra::Unit::new_normalize(crate::math::Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                1.0,
            ));
            let angle = rng.random_range(-3.0..3.0);
            Pose {
                rotation: nalgebra::Rotation3::from_axis_angle(&axis, angle).into_inner(),
                translation: crate::math::Vector3::new(
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-50.0..50.0),
                    rng.random_range(500.0..900.0),
                ),
            }
        };
        (0..20)
            .map(|k| {
                let n = [1, 3, 4, 5, 7, 8, 9, 300][k % 8];
                let points = (0..n)
                    .map(|_| {
                        Point3::new(
                            rng.random_range(-60.0..60.0),
                            rng.random_range(-60.0..60.0),
                            rng.random_range(-60.0..60.0),
                        )
                    })
                    .collect();
                (points, pose(&mut rng), pose(&mut rng))
            })
            .collect()
    }

    #[test]
    fn the_errors_measured_while_posing_are_the_bits_of_their_definitions() {
        let camera = Camera::linemod();
        for (points, est, gt) in pairs() {
            let posed = PosedPair::new(&points, &est, &gt);
            let e: Vec<Point3> = points.iter().map(|x| est.transform_point(x)).collect();
            let g: Vec<Point3> = points.iter().map(|x| gt.transform_point(x)).collect();
            let norms: Vec<f64> = e.iter().zip(&g).map(|(e, g)| (e - g).norm()).collect();
            assert_eq!(posed.add().to_bits(), numpy_mean(&norms).to_bits());
            let largest = norms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(posed.mssd(&[Pose::identity()]).to_bits(), largest.to_bits());
            let (pe, pg): (Vec<[f64; 2]>, Vec<[f64; 2]>) = (
                e.iter().map(|y| camera.project(y)).collect(),
                g.iter().map(|y| camera.project(y)).collect(),
            );
            let pixels: Vec<f64> = (pe.iter().zip(&pg))
                .map(|(&a, &b)| squared_pixel_distance(a, b).sqrt())
                .collect();
            let projected = posed.in_image(&camera);
            assert_eq!(
                projected.projection_error().to_bits(),
                numpy_mean(&pixels).to_bits()
            );
            let largest = pixels.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(
                projected.mspd(&[Pose::identity()]).to_bits(),
                largest.to_bits()
            );
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_passes_give_the_portable_bits() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: the portable passes alone run");
            return;
        }
        let bits = |v: &[Point3]| -> Vec<u64> {
            v.iter()
                .flat_map(|p| p.coords.iter().map(|c| c.to_bits()))
                .collect::<Vec<_>>()
        };
        let camera = Camera::linemod();
        for (points, est, gt) in pairs() {
            let portable = pose_pair_portable(&points, &est, &gt);
            // SAFETY: the CPU has AVX2, checked above.
            let avx2 = unsafe { pose_pair_avx2(&points, &est, &gt) };
            assert_eq!(bits(&portable.0), bits(&avx2.0));
            assert_eq!(bits(&portable.1), bits(&avx2.1));
            assert_eq!(
                (portable.2.to_bits(), portable.3.to_bits()),
                (avx2.2.to_bits(), avx2.3.to_bits())
            );
            let portable = project_pair_portable(&avx2.0, &avx2.1, &camera);
            // SAFETY: as above.
            let projected = unsafe { project_pair_avx2(&avx2.0, &avx2.1, &camera) };
            let pixel_bits =
                |v: &[[f64; 2]]| -> Vec<u64> { v.iter().flatten().map(|c| c.to_bits()).collect() };
            assert_eq!(pixel_bits(&portable.0), pixel_bits(&projected.0));
            assert_eq!(
                (portable.1.to_bits(), portable.2.to_bits()),
                (projected.1.to_bits(), projected.2.to_bits())
            );
        }
        // ADD-S, by the walks (a graph, no grid) and by the grid's lists
        // (an index kept in a cache folder).
        let folder = tempfile::tempdir().unwrap();
        let cache = crate::cache::Cache::at(folder.path());
        for (points, est, gt) in pairs() {
            let (e, g, _, _) = pose_pair_portable(&points, &est, &gt);
            for index in [
                NearestVertexIndex::new(&points),
                NearestVertexIndex::for_queries_cached(&points, usize::MAX, &cache),
            ] {
                let portable =
                    mean_nearest_distance_with(&g, &e, &est, &index, VoronoiGrid::nearest_of);
                // SAFETY: as above.
                let avx2 = unsafe { mean_nearest_distance_avx2(&g, &e, &est, &index) };
                assert_eq!(portable.to_bits(), avx2.to_bits());
            }
        }
    }
}
