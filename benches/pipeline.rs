//! Benchmarks of the method's pose module on one core: voting of K + 1 = 9
//! keypoints from N = 500 points plus the weighted pose fit, for one
//! instance, with the default adaptive stop and with the paper's fixed
//! M = 128 hypotheses, on vectors with 2 deg of angular noise and 20 %
//! outliers (the oracle's model). Before timing, the keypoint and pose
//! accuracy of both settings over 200 such instances is printed.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Rotation3, Unit};
use posebench::math::{Point3, Pose, Vector3};
use posebench::pipeline::pose_fit::fit_pose;
use posebench::pipeline::voting::{VotingSettings, vote_keypoint};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const POINTS: usize = 500;
const KEYPOINTS: usize = 9;

/// One instance: observed points, their vectors (point-major), the model
/// keypoints and the true pose.
struct Instance {
    points: Vec<Point3>,
    vectors: Vec<Vector3>,
    model_keypoints: Vec<Point3>,
    pose: Pose,
}

fn noisy(v: Vector3, rng: &mut ChaCha8Rng) -> Vector3 {
    let mut gaussian = || -> f64 { StandardNormal.sample(rng) };
    if gaussian() < -0.8416 {
        // P(N(0,1) < -0.8416) = 0.2: an outlier.
        return Vector3::new(gaussian(), gaussian(), gaussian()).normalize();
    }
    let sigma = 2f64.to_radians();
    let e = Vector3::new(gaussian(), gaussian(), gaussian()) * sigma;
    (v + (e - v * v.dot(&e))).normalize()
}

fn instance(seed: u64) -> Instance {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let axis = Unit::new_normalize(Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(0.1..1.0),
    ));
    let pose = Pose {
        rotation: Rotation3::from_axis_angle(&axis, rng.random_range(-3.0..3.0)).into_inner(),
        translation: Vector3::new(
            rng.random_range(-100.0..100.0),
            rng.random_range(-80.0..80.0),
            800.0,
        ),
    };
    let mut model_keypoints: Vec<Point3> = (0..KEYPOINTS - 1)
        .map(|_| {
            Point3::new(
                rng.random_range(-60.0..60.0),
                rng.random_range(-60.0..60.0),
                rng.random_range(-40.0..40.0),
            )
        })
        .collect();
    model_keypoints.push(Point3::origin());
    // Points on the visible half of a 60 mm sphere around the object.
    let points: Vec<Point3> = (0..POINTS)
        .map(|_| {
            let mut d = Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
            d = d.normalize();
            d.z = -d.z.abs();
            Point3::from(pose.translation + 60.0 * d)
        })
        .collect();
    let keypoints_cam: Vec<Point3> = model_keypoints
        .iter()
        .map(|k| pose.transform_point(k))
        .collect();
    let vectors = points
        .iter()
        .flat_map(|p| {
            keypoints_cam
                .iter()
                .map(move |k| (k - p).normalize())
                .collect::<Vec<_>>()
        })
        .map(|v| noisy(v, &mut rng))
        .collect();
    Instance {
        points,
        vectors,
        model_keypoints,
        pose,
    }
}

/// Votes every keypoint and fits the pose.
fn solve(inst: &Instance, settings: &VotingSettings) -> (Pose, Vec<Point3>, u32) {
    let mut scene = Vec::with_capacity(KEYPOINTS);
    let mut weights = Vec::with_capacity(KEYPOINTS);
    let mut hypotheses = 0;
    for k in 0..KEYPOINTS {
        let lines = inst.vectors.iter().skip(k).step_by(KEYPOINTS).copied();
        let v = vote_keypoint(&inst.points, lines, settings, k as u64).expect("voting");
        scene.push(v.position);
        weights.push(f64::from(v.votes));
        hypotheses += v.hypotheses;
    }
    let pose = fit_pose(&inst.model_keypoints, &scene, &weights).expect("pose");
    (pose, scene, hypotheses)
}

fn settings() -> [(&'static str, VotingSettings); 2] {
    [
        ("adaptive_default", VotingSettings::default()),
        (
            "fixed_m128",
            VotingSettings {
                confidence: 1.0,
                ..VotingSettings::default()
            },
        ),
    ]
}

fn report_accuracy() {
    let instances: Vec<Instance> = (0..200).map(instance).collect();
    for (name, s) in settings() {
        let (mut kp_err, mut t_err, mut r_err, mut hyp) =
            (Vec::new(), Vec::new(), Vec::new(), 0u64);
        for inst in &instances {
            let (pose, scene, h) = solve(inst, &s);
            hyp += u64::from(h);
            for (m, s) in inst.model_keypoints.iter().zip(&scene) {
                kp_err.push((inst.pose.transform_point(m) - s).norm());
            }
            t_err.push((pose.translation - inst.pose.translation).norm());
            let c = ((pose.rotation * inst.pose.rotation.transpose()).trace() - 1.0) / 2.0;
            r_err.push(c.clamp(-1.0, 1.0).acos().to_degrees());
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        eprintln!(
            "{name}: median keypoint error {:.3} mm, translation {:.3} mm, rotation {:.3} deg; {:.1} hypotheses per keypoint",
            median(&mut kp_err),
            median(&mut t_err),
            median(&mut r_err),
            hyp as f64 / (instances.len() * KEYPOINTS) as f64
        );
    }
}

fn vote_and_fit(c: &mut Criterion) {
    report_accuracy();
    let inst = instance(7);
    let mut group = c.benchmark_group("vote_and_fit_one_instance_n500_k9");
    for (name, s) in settings() {
        group.bench_function(name, |b| b.iter(|| solve(&inst, &s)));
    }
    group.finish();
}

criterion_group!(benches, vote_and_fit);
criterion_main!(benches);
