//! The method's geometry against known answers: keypoint voting from exact
//! lines (with and without outliers), the weighted Kabsch fit, ICP from a
//! perturbed pose, over random poses (proptest).

use nalgebra::{Rotation3, Unit};
use posebench::math::{Point3, Pose, Vector3};
use posebench::mesh::Mesh;
use posebench::metrics::nearest::NearestVertexIndex;
use posebench::pipeline::icp::{IcpSettings, IcpTarget, refine_icp};
use posebench::pipeline::pose_fit::fit_pose;
use posebench::pipeline::voting::{VotingFailure, VotingSettings, vote_keypoint};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A pose from an axis (not normalised), an angle (rad) and a translation (mm).
fn pose_from(axis: [f64; 3], angle: f64, t: [f64; 3]) -> Pose {
    let axis = Unit::new_normalize(Vector3::from(axis));
    Pose {
        rotation: Rotation3::from_axis_angle(&axis, angle).into_inner(),
        translation: Vector3::from(t),
    }
}

fn random_points(rng: &mut ChaCha8Rng, n: usize, centre: Point3, half: f64) -> Vec<Point3> {
    (0..n)
        .map(|_| {
            centre
                + Vector3::new(
                    rng.random_range(-half..half),
                    rng.random_range(-half..half),
                    rng.random_range(-half..half),
                )
        })
        .collect()
}

fn axis_strategy() -> impl Strategy<Value = [f64; 3]> {
    [-1.0..1.0f64, -1.0..1.0f64, 0.1..1.0f64]
}

proptest! {
    // A fixed seed: the same cases on every run, so CI is reproducible.
    #![proptest_config(ProptestConfig {
        cases: 64,
        rng_seed: RngSeed::Fixed(20_261_212),
        ..ProptestConfig::default()
    })]

    #[test]
    fn voting_recovers_a_keypoint_from_exact_lines(
        kx in -150.0..150.0f64, ky in -150.0..150.0f64, kz in 400.0..1200.0f64,
        seed in 0u64..1000, refine in any::<bool>(),
    ) {
        let keypoint = Point3::new(kx, ky, kz);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let points = random_points(&mut rng, 200, Point3::new(0.0, 0.0, 700.0), 100.0);
        let vectors = points.iter().map(|p| (keypoint - p).normalize());
        let settings = VotingSettings { refine, ..VotingSettings::default() };
        let voted = vote_keypoint(&points, vectors, &settings, seed).unwrap();
        prop_assert!((voted.position - keypoint).norm() < 1e-6, "{:?}", voted.position - keypoint);
        prop_assert_eq!(voted.votes, 200);
        // All lines are inliers: the adaptive stop draws a single hypothesis.
        prop_assert_eq!(voted.hypotheses, 1);
    }

    #[test]
    fn voting_finds_the_keypoint_among_half_outliers(seed in 0u64..1000) {
        let keypoint = Point3::new(30.0, -20.0, 650.0);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let points = random_points(&mut rng, 500, Point3::new(0.0, 0.0, 700.0), 80.0);
        let outlier: Vec<bool> = (0..points.len()).map(|_| rng.random_bool(0.5)).collect();
        let vectors: Vec<Vector3> = points
            .iter()
            .zip(&outlier)
            .map(|(p, &o)| {
                if o {
                    Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
                } else {
                    (keypoint - p).normalize()
                }
            })
            .collect();
        let inliers = outlier.iter().filter(|&&o| !o).count() as u32;
        for (confidence, refine) in [(0.99, false), (1.0, false), (0.99, true)] {
            let settings = VotingSettings { confidence, refine, ..VotingSettings::default() };
            let voted = vote_keypoint(&points, vectors.iter().copied(), &settings, seed).unwrap();
            // Every point within the vote cone of all inliers gets their
            // votes, and outliers add chance votes, so the winner may be a
            // hypothesis with an outlier among its three lines: near the
            // keypoint, not exactly on it (the worst case seen: 1.13 mm).
            let tolerance = 2.0;
            prop_assert!((voted.position - keypoint).norm() < tolerance, "{confidence} {refine}: {}", (voted.position - keypoint).norm());
            // Every inlier votes; an outlier votes only by chance.
            prop_assert!(voted.votes >= inliers);
            if confidence == 1.0 {
                prop_assert_eq!(voted.hypotheses, 128);
            }
        }
    }

    #[test]
    fn weighted_kabsch_recovers_a_known_pose_exactly(
        axis in axis_strategy(), angle in -3.1..3.1f64,
        t in [-200.0..200.0f64, -200.0..200.0f64, 300.0..1500.0f64],
        seed in 0u64..1000, planar in any::<bool>(),
    ) {
        let truth = pose_from(axis, angle, t);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut model = random_points(&mut rng, 9, Point3::origin(), 100.0);
        if planar {
            // Coplanar keypoints: the case where an unguarded fit reflects.
            for p in &mut model {
                p.z = 0.0;
            }
        }
        let scene: Vec<Point3> = model.iter().map(|m| truth.transform_point(m)).collect();
        let weights: Vec<f64> = (0..9).map(|_| rng.random_range(1.0..500.0)).collect();
        let fitted = fit_pose(&model, &scene, &weights).unwrap();
        prop_assert!((fitted.rotation - truth.rotation).abs().max() < 1e-9);
        prop_assert!((fitted.translation - truth.translation).abs().max() < 1e-7);
        prop_assert!((fitted.rotation.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn icp_pulls_a_perturbed_pose_back_onto_the_observed_surface(
        axis in axis_strategy(), angle in -3.1..3.1f64, seed in 0u64..1000,
    ) {
        // A closed box surface, observed completely and exactly.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let vertices: Vec<Point3> = (0..3000)
            .map(|_| {
                let mut p = Vector3::new(
                    rng.random_range(-40.0..40.0),
                    rng.random_range(-25.0..25.0),
                    rng.random_range(-15.0..15.0),
                );
                let face = rng.random_range(0..3usize);
                let extent = [40.0, 25.0, 15.0][face];
                p[face] = if rng.random_bool(0.5) { extent } else { -extent };
                Point3::from(p)
            })
            .collect();
        let truth = pose_from(axis, angle, [10.0, -5.0, 700.0]);
        let observed: Vec<Point3> = vertices.iter().step_by(6).map(|v| truth.transform_point(v)).collect();
        let off = pose_from([0.3, 1.0, -0.2], 2f64.to_radians(), [0.0; 3]);
        let start = Pose {
            rotation: truth.rotation * off.rotation,
            translation: truth.translation + Vector3::new(2.0, -1.5, 1.0),
        };
        let settings = IcpSettings { tolerance: 1e-9, max_iterations: 100, ..IcpSettings::default() };
        let target = IcpTarget::Vertices(vertices.clone(), NearestVertexIndex::new(&vertices));
        let refined = refine_icp(start, &observed, &target, 100.0, &settings);
        prop_assert!((refined.pose.translation - truth.translation).norm() < 1e-6,
            "{:?}", refined.pose.translation - truth.translation);
        prop_assert!((refined.pose.rotation - truth.rotation).abs().max() < 1e-8);
    }
}

/// A box of half-extents 40 x 25 x 15 mm as 8 vertices and 12 triangles.
fn box_mesh() -> Mesh {
    let vertices: Vec<Point3> = (0..8)
        .map(|i| {
            let s = |bit: u32| if i >> bit & 1 == 1 { 1.0 } else { -1.0 };
            Point3::new(40.0 * s(0), 25.0 * s(1), 15.0 * s(2))
        })
        .collect();
    let quads = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    Mesh {
        vertices,
        normals: None,
        colors: None,
        faces,
    }
}

#[test]
fn surface_icp_fits_points_between_the_vertices() {
    // Points on three faces of a box that has only its 8 corners as
    // vertices: only the surface, not the vertices, can fit them.
    let mesh = box_mesh();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let truth = pose_from([0.2, -0.4, 1.0], 0.7, [15.0, -10.0, 650.0]);
    let on_faces: Vec<Point3> = (0..600)
        .map(|i| {
            let mut p = Vector3::new(
                rng.random_range(-40.0..40.0),
                rng.random_range(-25.0..25.0),
                rng.random_range(-15.0..15.0),
            );
            let face = i % 3;
            p[face] = -[40.0, 25.0, 15.0][face];
            truth.transform_point(&Point3::from(p))
        })
        .collect();
    let start = Pose {
        rotation: truth.rotation * pose_from([1.0, 0.5, 0.2], 2f64.to_radians(), [0.0; 3]).rotation,
        translation: truth.translation + Vector3::new(1.5, 2.0, -1.0),
    };
    let settings = IcpSettings {
        tolerance: 1e-9,
        max_iterations: 200,
        ..IcpSettings::default()
    };
    let target = IcpTarget::of(&mesh);
    assert!(matches!(target, IcpTarget::Surface(_)));
    let refined = refine_icp(start, &on_faces, &target, 100.0, &settings);
    assert!(
        (refined.pose.translation - truth.translation).norm() < 1e-5,
        "{:?}",
        refined
    );
    assert!((refined.pose.rotation - truth.rotation).abs().max() < 1e-7);
}

#[test]
fn degenerate_input_is_a_failure_not_a_nan() {
    let settings = VotingSettings::default();
    let points = vec![Point3::new(0.0, 0.0, 500.0), Point3::new(1.0, 0.0, 500.0)];
    let towards = |p: &Point3| (Point3::new(0.0, 0.0, 600.0) - p).normalize();
    assert_eq!(
        vote_keypoint(&points, points.iter().map(towards), &settings, 0),
        Err(VotingFailure::TooFewVectors)
    );
    // Zero and NaN vectors are not usable.
    let three = vec![points[0], points[1], Point3::new(0.0, 1.0, 500.0)];
    let vectors = [
        Vector3::zeros(),
        Vector3::x(),
        Vector3::new(f64::NAN, 0.0, 1.0),
    ];
    assert_eq!(
        vote_keypoint(&three, vectors.into_iter(), &settings, 0),
        Err(VotingFailure::TooFewVectors)
    );
    // Parallel lines meet nowhere.
    let line_points: Vec<Point3> = (0..10)
        .map(|i| Point3::new(f64::from(i), 0.0, 500.0))
        .collect();
    assert_eq!(
        vote_keypoint(
            &line_points,
            line_points.iter().map(|_| Vector3::z()),
            &settings,
            0
        ),
        Err(VotingFailure::ParallelLines)
    );
}

#[test]
fn the_same_seed_draws_the_same_hypotheses() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let keypoint = Point3::new(0.0, 40.0, 640.0);
    let points = random_points(&mut rng, 300, Point3::new(0.0, 0.0, 700.0), 80.0);
    let vectors: Vec<Vector3> = points
        .iter()
        .map(|p| {
            (keypoint - p).normalize()
                + 0.05
                    * Vector3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        0.0,
                    )
        })
        .collect();
    let settings = VotingSettings::default();
    let a = vote_keypoint(&points, vectors.iter().copied(), &settings, 11).unwrap();
    let b = vote_keypoint(&points, vectors.iter().copied(), &settings, 11).unwrap();
    assert_eq!(a, b);
}
