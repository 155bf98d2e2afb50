//! Benchmarks: ADD-S with the parry3d index against brute force at 5,000
//! model points, and the whole MegaPose LM-O evaluation (ad, add, adi, mssd,
//! mspd, proj, rete and all scores), reading included.

use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Rotation3, Vector3};
use posebench::dataset::open_dataset;
use posebench::estimates::read_bop_results;
use posebench::evaluation::evaluate;
use posebench::math::{Point3, Pose};
use posebench::metrics::nearest::NearestVertexIndex;
use posebench::metrics::pose_error::adds_gt_to_est;
use posebench::progress::Silent;
use posebench::protocol::Protocol;
use rand::{RngExt, SeedableRng};

/// 5,000 points on an ellipsoid surface (a model-like distribution).
fn model_points() -> Vec<Point3> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    (0..5000)
        .map(|_| {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            Point3::new(50.0 * v.x, 35.0 * v.y, 25.0 * v.z)
        })
        .collect()
}

fn brute_force_adds(points: &[Point3], est: &Pose, gt: &Pose) -> f64 {
    let posed: Vec<Point3> = points.iter().map(|x| est.transform_point(x)).collect();
    let sum: f64 = points
        .iter()
        .map(|x| {
            let y = gt.transform_point(x);
            posed
                .iter()
                .map(|p| (p - y).norm_squared())
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .sum();
    sum / points.len() as f64
}

fn adds(c: &mut Criterion) {
    let points = model_points();
    let index = NearestVertexIndex::new(&points);
    let gt = Pose {
        rotation: Rotation3::from_euler_angles(0.2, 0.4, 0.1).into_inner(),
        translation: Vector3::new(10.0, 0.0, 800.0),
    };
    let est = Pose {
        rotation: Rotation3::from_euler_angles(0.23, 0.38, 0.12).into_inner(),
        translation: Vector3::new(13.0, -2.0, 806.0),
    };
    let mut group = c.benchmark_group("adds_5000_points");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(3));
    group.bench_function("parry3d_bvh", |b| {
        b.iter(|| adds_gt_to_est(&points, &index, &est, &gt))
    });
    group.bench_function("brute_force", |b| {
        b.iter(|| brute_force_adds(&points, &est, &gt))
    });
    group.finish();
}

fn megapose_lmo(c: &mut Criterion) {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    let csv = shared.join("peer/bop_toolkit_lmo/cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv");
    if !csv.is_file() {
        eprintln!("skipping the MegaPose benchmark: ../shared not found");
        return;
    }
    let mut group = c.benchmark_group("megapose_lmo");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    group.bench_function("read_and_evaluate_bop_protocol", |b| {
        b.iter(|| {
            let dataset = open_dataset(&shared.join("lmo"), None).unwrap();
            let estimates = read_bop_results(&csv).unwrap();
            evaluate(
                &dataset,
                &estimates,
                &csv,
                &Protocol::BOP.settings(dataset.kind, 0),
                &Silent,
            )
            .unwrap()
            .ar_mssd
        })
    });
    group.finish();
}

criterion_group!(benches, adds, megapose_lmo);
criterion_main!(benches);
