//! Each metric against a brute-force oracle on random models and poses.

use nalgebra::{Rotation3, Unit};
use posebench::dataset::{ContinuousSymmetry, ModelInfo};
use posebench::math::{Camera, Point3, Pose, Vector3};
use posebench::metrics::nearest::NearestVertexIndex;
use posebench::metrics::pose_error::*;
use posebench::metrics::symmetry::{BOP_MAX_SYM_DISC_STEP, symmetry_transformations};
use proptest::prelude::*;

fn point() -> impl Strategy<Value = Point3> {
    (-60.0..60.0f64, -60.0..60.0f64, -60.0..60.0f64).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

fn pose_near(center_z: f64) -> impl Strategy<Value = Pose> {
    (point(), -3.2..3.2f64, -30.0..30.0f64, -30.0..30.0f64).prop_map(
        move |(axis, angle, tx, ty)| {
            let axis = Unit::new_normalize(axis.coords + Vector3::new(1e-3, 0.0, 0.0));
            Pose {
                rotation: Rotation3::from_axis_angle(&axis, angle).into_inner(),
                translation: Vector3::new(tx, ty, center_z),
            }
        },
    )
}

/// `k` with a skew term: the general projection, not the pinhole one.
fn skewed(mut k: posebench::math::Matrix3) -> posebench::math::Matrix3 {
    k[(0, 1)] = 0.5;
    k
}

fn brute_adds(points: &[Point3], from: &Pose, to: &Pose) -> f64 {
    let d: Vec<f64> = points
        .iter()
        .map(|x| {
            let y = from.transform_point(x);
            points
                .iter()
                .map(|v| (y - to.transform_point(v)).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    d.iter().sum::<f64>() / d.len() as f64
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn add_and_add_s_equal_their_brute_force_definitions(
        points in prop::collection::vec(point(), 1..300),
        est in pose_near(700.0),
        gt in pose_near(750.0),
    ) {
        let index = NearestVertexIndex::new(&points);
        let brute_add = points.iter().map(|x| (est.transform_point(x) - gt.transform_point(x)).norm()).sum::<f64>()
            / points.len() as f64;
        prop_assert!(close(add(&points, &est, &gt), brute_add));
        prop_assert!(close(adds_gt_to_est(&points, &index, &est, &gt), brute_adds(&points, &gt, &est)));
        prop_assert!(close(adds_est_to_gt(&points, &index, &est, &gt), brute_adds(&points, &est, &gt)));
        // ADD-S never exceeds ADD, and both vanish at the ground truth.
        prop_assert!(adds_gt_to_est(&points, &index, &est, &gt) <= add(&points, &est, &gt) + 1e-9);
        prop_assert_eq!(adds_gt_to_est(&points, &index, &gt, &gt), 0.0);
    }

    #[test]
    fn rotation_and_translation_errors_equal_the_angle_of_the_relative_rotation(
        est in pose_near(500.0),
        gt in pose_near(520.0),
    ) {
        let relative = Rotation3::from_matrix_unchecked(est.rotation * gt.rotation.transpose());
        prop_assert!((rotation_error_deg(&est, &gt) - relative.angle().to_degrees()).abs() < 1e-6);
        prop_assert!(close(translation_error_mm(&est, &gt), (est.translation - gt.translation).norm()));
    }

    #[test]
    fn projection_mssd_and_mspd_equal_their_brute_force_definitions(
        points in prop::collection::vec(point(), 1..200),
        est in pose_near(800.0),
        gt in pose_near(820.0),
        with_continuous in any::<bool>(),
    ) {
        let camera = Camera::linemod();
        let project = |p: &Point3| {
            let u = camera.k[(0, 0)] * p.x / p.z + camera.k[(0, 2)];
            let v = camera.k[(1, 1)] * p.y / p.z + camera.k[(1, 2)];
            [u, v]
        };
        let px = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        let brute_proj = points.iter().map(|x| px(project(&est.transform_point(x)), project(&gt.transform_point(x)))).sum::<f64>()
            / points.len() as f64;
        prop_assert!((projection_error_px(&points, &camera, &est, &gt) - brute_proj).abs() < 1e-7 * (1.0 + brute_proj));

        let flip = Pose { rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI).into_inner(), translation: Vector3::new(0.0, 0.0, 4.0) };
        let info = ModelInfo {
            diameter: 100.0,
            symmetries_discrete: vec![flip],
            symmetries_continuous: if with_continuous {
                vec![ContinuousSymmetry { axis: Vector3::new(0.0, 1.0, 0.0), offset: Vector3::zeros() }]
            } else {
                vec![]
            },
        };
        let syms = symmetry_transformations(&info, BOP_MAX_SYM_DISC_STEP);
        prop_assert_eq!(syms.len(), if with_continuous { 2 * 315 } else { 2 });
        let brute_mssd = syms.iter().map(|s| {
            points.iter().map(|x| (est.transform_point(x) - gt.transform_point(&s.transform_point(x))).norm()).fold(0.0, f64::max)
        }).fold(f64::INFINITY, f64::min);
        let brute_mspd = syms.iter().map(|s| {
            points.iter().map(|x| px(project(&est.transform_point(x)), project(&gt.transform_point(&s.transform_point(x))))).fold(0.0, f64::max)
        }).fold(f64::INFINITY, f64::min);
        prop_assert!((mssd(&points, &syms, &est, &gt) - brute_mssd).abs() < 1e-9 * (1.0 + brute_mssd));
        prop_assert!((mspd(&points, &syms, &camera, &est, &gt) - brute_mspd).abs() < 1e-7 * (1.0 + brute_mspd));
        // A pose moved by a symmetry has zero MSSD and MSPD.
        let sym_est = gt.compose(&flip);
        prop_assert!(mssd(&points, &syms, &sym_est, &gt) < 1e-9);
        prop_assert!(mspd(&points, &syms, &camera, &sym_est, &gt) < 1e-7);
        // Detection's columns and per-ground-truth cache: the same bits.
        // Two targets (the second its ground truth moved), so that blocks
        // and lanes serve several; models longer than a block too.
        let moved = Pose { translation: gt.translation + Vector3::new(7.0, -3.0, 11.0), ..gt };
        let long: Vec<Point3> = points.iter().cycle().take(points.len() * 3 + 1).copied().collect();
        for (points, camera) in [(&points, camera), (&long, Camera { k: skewed(camera.k), ..camera })] {
            let targets = [
                SymmetricTarget::new(points, &syms, &gt, &camera),
                SymmetricTarget::new(points, &syms, &moved, &camera),
            ];
            for e in [est, sym_est] {
                let errors = detection_errors(points, &e, &camera, &[&targets[0], &targets[1]]);
                for ((got_mssd, got_mspd), g) in errors.into_iter().zip([gt, moved]) {
                    prop_assert_eq!(got_mssd.to_bits(), mssd(points, &syms, &e, &g).to_bits());
                    prop_assert_eq!(got_mspd.to_bits(), mspd(points, &syms, &camera, &e, &g).to_bits());
                }
            }
        }
    }
}

/// An object of the synthetic dataset, by name.
fn synthetic(name: &str) -> posebench::synth::SynthObject {
    posebench::synth::synthetic_objects()
        .into_iter()
        .find(|o| o.name == name)
        .unwrap()
}

/// The distance from `q` to the nearest of `vertices`, by brute force.
fn brute_force_nearest(vertices: &[Point3], q: &Point3) -> f64 {
    vertices
        .iter()
        .map(|v| (v - q).norm_squared())
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

#[test]
fn near_coincident_vertices_do_not_stop_a_nearest_walk() {
    // The synthetic duck's revolved surfaces have seam and pole vertices
    // 1e-15 mm apart (sin(pi) is not 0): their Voronoi cells are too thin
    // for rounded distances, and a walk once stopped there, up to 4.7 mm
    // from the nearest vertex (236 of 20,000 queries), which made ADD-S on
    // the duck differ from the toolkit's.
    let duck = synthetic("duck");
    let vertices = &duck.mesh.vertices;
    let index = NearestVertexIndex::new(vertices);
    let mut state: u64 = 12;
    let mut uniform = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..20_000 {
        let i = (uniform() * vertices.len() as f64) as usize % vertices.len();
        let offset = Vector3::new(uniform() - 0.5, uniform() - 0.5, uniform() - 0.5) * 20.0;
        let q = vertices[i] + offset;
        let (d, _) = index.nearest(&q, &[i]);
        let exact = brute_force_nearest(vertices, &q);
        assert!(
            (d - exact).abs() <= 1e-12 * exact,
            "query {q:?}: {d} vs {exact}"
        );
    }
}

#[test]
fn a_cylinder_turned_about_its_axis_has_mssd_zero() {
    let can = synthetic("can");
    let info = ModelInfo {
        diameter: 1.0,
        symmetries_discrete: can
            .symmetries_discrete
            .iter()
            .map(Pose::from_row_major_4x4)
            .collect(),
        symmetries_continuous: can
            .symmetries_continuous
            .iter()
            .map(|&(axis, offset)| ContinuousSymmetry {
                axis: Vector3::from(axis),
                offset: Vector3::from(offset),
            })
            .collect(),
    };
    let syms = symmetry_transformations(&info, BOP_MAX_SYM_DISC_STEP);
    // The half turn about x, times 315 turns about the axis.
    assert_eq!(syms.len(), 2 * 315);
    let points = &can.mesh.vertices;
    let turn = |axis: Vector3, angle: f64| Pose {
        rotation: Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle).into_inner(),
        translation: Vector3::zeros(),
    };
    let gt = Pose {
        translation: Vector3::new(20.0, -10.0, 800.0),
        ..turn(Vector3::new(0.3, -1.0, 0.2), 0.7)
    };
    let step = std::f64::consts::TAU / 315.0;
    let turned = |angle: f64| gt.compose(&turn(Vector3::z(), angle));
    for k in [1, 17, 158, 314] {
        let e = mssd(points, &syms, &turned(k as f64 * step), &gt);
        assert!(e < 1e-9, "turned by {k} steps: MSSD {e}");
    }
    // Between two steps, at most the arc of half a step at the can's
    // radius (32 mm); about another axis, large.
    let e = mssd(points, &syms, &turned(0.5 * step), &gt);
    assert!(e > 0.0 && e <= 32.0 * 0.5 * step + 1e-9, "{e}");
    let tilted = gt.compose(&turn(Vector3::x(), 0.3));
    assert!(mssd(points, &syms, &tilted, &gt) > 10.0);
}
