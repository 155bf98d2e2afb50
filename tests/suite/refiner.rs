//! The paper's learned refiner (`--refine net:MODEL.onnx`): the stage
//! applies the residuals as its contract says, a refiner of another
//! contract is a clean error, the training script trains and exports one
//! that equals PyTorch's refinement, and the shipped refiner reduces the
//! error of perturbed ground-truth poses on held-out synthetic instances.

use crate::common;

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector3};
use posebench::dataset::{Dataset, ModelSet, open_dataset};
use posebench::keypoints::{DEFAULT_KEYPOINT_COUNT, KeypointsFile};
use posebench::math::Pose;
use posebench::observation::Observation;
use posebench::pipeline::refine::{PoseRefiner, RefineInput};
use posebench::pipeline::refine_net::{NetRefiner, NetRefinerSpec};
use posebench::pipeline::voting::VotingSettings;
use posebench::pipeline::{MaskSource, PipelineSettings, observe};
use rand::{RngExt, SeedableRng};
use serde_json::Value;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn shipped_refiner() -> PathBuf {
    root().join("data/models/pkvnet-refiner-synth.onnx")
}

fn posebench() -> Command {
    Command::cargo_bin("posebench").unwrap()
}

/// Every target instance of `dataset` as the pipeline observes it, with
/// the colours at the points, and its ground-truth pose.
fn observations(dataset: &Dataset, points: usize) -> Vec<(Observation, Pose)> {
    let keypoints = KeypointsFile::sample(dataset, ModelSet::Full, DEFAULT_KEYPOINT_COUNT).unwrap();
    let settings = PipelineSettings {
        points,
        seed: 0,
        voting: VotingSettings::default(),
        refiners: Vec::new(),
        masks: MaskSource::Dataset,
    };
    let mut out = Vec::new();
    for (id, image) in &dataset.images {
        for o in observe(dataset, *id, &keypoints, Some((32, 32)), &settings).unwrap() {
            let pose = image.instances[o.gt_id].pose;
            out.push((o, pose));
        }
    }
    out
}

/// `pose` moved by a rotation of up to `max_deg` about a random axis
/// (applied in the camera frame) and up to `max_mm` per axis.
fn perturbed(pose: &Pose, rng: &mut rand_chacha::ChaCha8Rng, max_deg: f64, max_mm: f64) -> Pose {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
    .normalize();
    let angle = rng.random_range(0.0..max_deg).to_radians();
    let delta = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
    let shift = Vector3::new(
        rng.random_range(-max_mm..max_mm),
        rng.random_range(-max_mm..max_mm),
        rng.random_range(-max_mm..max_mm),
    );
    Pose {
        rotation: delta.matrix() * pose.rotation,
        translation: pose.translation + shift,
    }
}

/// The refiner's batch: each observation at its start pose.
fn refine_inputs<'a>(observed: &'a [(Observation, Pose)], starts: &[Pose]) -> Vec<RefineInput<'a>> {
    observed
        .iter()
        .zip(starts)
        .map(|((o, _), &pose)| RefineInput {
            observation: o,
            pose,
        })
        .collect()
}

fn rotation_error_deg(a: &Pose, b: &Pose) -> f64 {
    let cos = 0.5 * ((a.rotation * b.rotation.transpose()).trace() - 1.0);
    cos.clamp(-1.0, 1.0).acos().to_degrees()
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn synth_objects() -> Vec<u32> {
    vec![1, 5, 6, 8, 10, 11]
}

#[test]
fn the_refiner_stage_composes_its_residuals_as_the_contract_says() {
    let Some(models) = common::onnx_models() else {
        return;
    };
    let (_tmp, data) = common::generate_synth(&["--images", "2", "--train-images", "0"]);
    let dataset = open_dataset(&data, None).unwrap();
    let observed = observations(&dataset, 200);
    assert!(observed.len() >= 6);
    let spec = NetRefinerSpec {
        model: models.join("refiner.onnx"),
        iterations: 2,
    };
    let refiner = NetRefiner::load(&spec, 200, &synth_objects()).unwrap();
    assert!(refiner.needs_colours());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let starts: Vec<Pose> = observed
        .iter()
        .map(|(_, gt)| perturbed(gt, &mut rng, 20.0, 30.0))
        .collect();
    let batch = refine_inputs(&observed, &starts);
    let refined = refiner.refine(&batch).unwrap();
    assert_eq!(refined.len(), batch.len());
    // The test refiner's residual: rotation the constant quaternion (2, 0.1,
    // -0.05, 0.02), normalised; translation the mean of the points in the
    // current estimate's frame. So after each iteration t is the centroid
    // of the observed points and R is the start's times the constant's power.
    let constant = UnitQuaternion::from_quaternion(Quaternion::new(2.0, 0.1, -0.05, 0.02))
        .to_rotation_matrix()
        .into_inner();
    for ((r, start), (o, _)) in refined.iter().zip(&starts).zip(&observed) {
        let n = o.sampled.points.len() as f64;
        let centroid = o
            .sampled
            .points
            .iter()
            .fold(Vector3::zeros(), |s, p| s + p.coords)
            / n;
        assert!(
            (r.pose.translation - centroid).norm() < 1e-3,
            "{} vs {centroid}",
            r.pose.translation
        );
        let expected = start.rotation * constant * constant;
        assert!((r.pose.rotation - expected).abs().max() < 1e-6);
        assert_eq!(r.iterations, 2);
    }
}

#[test]
fn a_refiner_of_another_contract_is_a_clean_error() {
    let Some(models) = common::onnx_models() else {
        return;
    };
    let (_tmp, data) = common::generate_synth(&["--images", "1", "--train-images", "0"]);
    let keypoint_model = root().join("data/models/pkvnet-synth.onnx");
    let cases: [(PathBuf, &str); 5] = [
        (
            keypoint_model,
            "the refiner's inputs are [points, colors, choose, rgb, obj_index], the refiner contract's are [points, colors, obj_index]",
        ),
        (
            models.join("refiner_wrong_output.onnx"),
            "output 'translation' has shape [?, 4], the refiner contract's is [B, 3]",
        ),
        (
            models.join("refiner_no_objects.onnx"),
            "the refiner's metadata has no 'posebench.refiner_obj_ids'",
        ),
        (
            models.join("refiner_other_objects.onnx"),
            "the refiner was trained on objects [1, 2], not on object 5",
        ),
        (models.join("missing.onnx"), "no such file"),
    ];
    let tmp = tempfile::tempdir().unwrap();
    for (i, (model, expected)) in cases.iter().enumerate() {
        let out = tmp.path().join(format!("run{i}"));
        let output = posebench()
            .args(["run-eval", "--dataset"])
            .arg(&data)
            .args(["--backend", "oracle", "--refine"])
            .arg(format!("net:{}", model.display()))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(&model.display().to_string()) && stderr.contains(expected),
            "{stderr}"
        );
        assert!(!out.exists(), "a failed run left {}", out.display());
    }
    // A list that is not one.
    let output = posebench()
        .args(["run-eval", "--dataset"])
        .arg(&data)
        .args([
            "--backend",
            "oracle",
            "--refine",
            "icp,iterations=2",
            "--out",
        ])
        .arg(tmp.path().join("bad"))
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("--refine 'icp,iterations=2' is not a list of refinement stages")
            && stderr.contains("must follow a net:MODEL.onnx stage"),
        "{stderr}"
    );
}

#[test]
fn run_eval_runs_the_learned_refiner_then_icp() {
    let Some(models) = common::onnx_models() else {
        return;
    };
    let (_tmp, data) = common::generate_synth(&["--images", "2", "--train-images", "0"]);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    posebench()
        .args(["run-eval", "--dataset"])
        .arg(&data)
        .args(["--backend", "oracle", "--refine"])
        .arg(format!(
            "net:{},iterations=3,icp",
            models.join("refiner.onnx").display()
        ))
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let summary = common::json(&out.join("summary.json"));
    let refine = summary["pipeline"]["refine"].as_str().unwrap();
    assert!(
        refine.contains("learned iterative refiner, 3 iterations") && refine.contains(", then icp"),
        "{refine}"
    );
    let timings = std::fs::read_to_string(out.join("timings.json")).unwrap();
    assert!(
        timings.contains("refine_net") && timings.contains("icp"),
        "{timings}"
    );
}

#[test]
fn the_refiner_training_script_exports_what_pytorch_refines() {
    let Some(python) = common::project_python(Some("torch")) else {
        return;
    };
    let (_tmp_data, data) = common::generate_synth(&["--images", "2", "--train-images", "3"]);
    let tmp = tempfile::tempdir().unwrap();
    let samples = tmp.path().join("train.npz");
    posebench()
        .args(["prepare-data", "samples", "--split", "train", "--dataset"])
        .arg(&data)
        .args(["--points", "96", "--crop-size", "32", "--out"])
        .arg(&samples)
        .assert()
        .success();
    let out = tmp.path().join("refiner");
    let args = [
        "--samples",
        samples.to_str().unwrap(),
        "--epochs",
        "1",
        "--max-iterations",
        "3",
        "--batch-size",
        "4",
        "--points",
        "64",
        "--width",
        "8",
        "--global-width",
        "32",
        "--threads",
        "1",
        "--seed",
        "2",
    ];
    let output = common::run_script(&python, "scripts/train_refiner.py", &args, &out);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(stdout.contains("onnxruntime matches PyTorch"), "{stdout}");
    let summary = common::json(&out.join("training.json"));
    assert_eq!(summary["iterations"], 3);
    assert!(summary["onnx_max_difference"].as_f64().unwrap() <= 1e-4);

    // The stage's refined poses equal PyTorch's refine_step on the same
    // points, colours and start poses (two iterations).
    let dataset = open_dataset(&data, None).unwrap();
    let observed = observations(&dataset, 64);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let starts: Vec<Pose> = observed
        .iter()
        .map(|(_, gt)| perturbed(gt, &mut rng, 10.0, 10.0))
        .collect();
    let rows: Vec<usize> = observed
        .iter()
        .map(|(o, _)| {
            synth_objects()
                .iter()
                .position(|&id| id == o.obj_id)
                .unwrap()
        })
        .collect();
    let input = serde_json::json!({
        "points": observed.iter().map(|(o, _)| o.sampled.points.iter().map(|p| [p.x / 1000.0, p.y / 1000.0, p.z / 1000.0]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "colors": observed.iter().map(|(o, _)| o.sampled.colors.clone()).collect::<Vec<_>>(),
        "obj_index": rows,
        "R": starts.iter().map(|p| p.rotation_row_major()).collect::<Vec<_>>(),
        "t": starts.iter().map(|p| [p.translation.x / 1000.0, p.translation.y / 1000.0, p.translation.z / 1000.0]).collect::<Vec<_>>(),
    });
    let input_path = tmp.path().join("input.json");
    std::fs::write(&input_path, input.to_string()).unwrap();
    let script = r#"
import json, sys, torch
sys.path.insert(0, sys.argv[3])
from pkvnet.refiner import PoseRefiner, RefinerConfig, refine_step
checkpoint = torch.load(sys.argv[1], weights_only=True)
refiner = PoseRefiner(RefinerConfig(**checkpoint["config"]))
refiner.load_state_dict(checkpoint["state_dict"])
refiner.eval()
d = json.load(open(sys.argv[2]))
f = lambda k, dtype=torch.float32: torch.tensor(d[k], dtype=dtype)
r, t = f("R").view(-1, 3, 3), f("t")
with torch.no_grad():
    for _ in range(2):
        r, t = refine_step(refiner, f("points"), f("colors"), f("obj_index", torch.int64), r, t)
print(json.dumps({"R": r.reshape(-1, 9).tolist(), "t": (t * 1000).tolist()}))
"#;
    let output = std::process::Command::new(&python)
        .args(["-c", script])
        .arg(out.join("refiner.pt"))
        .arg(&input_path)
        .arg(root().join("scripts"))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let torch: Value = serde_json::from_slice(&output.stdout).unwrap();
    let spec = NetRefinerSpec {
        model: out.join("refiner.onnx"),
        iterations: 2,
    };
    let refiner = NetRefiner::load(&spec, 64, &synth_objects()).unwrap();
    let batch = refine_inputs(&observed, &starts);
    let refined = refiner.refine(&batch).unwrap();
    for (i, r) in refined.iter().enumerate() {
        let rotation = r.pose.rotation_row_major();
        for k in 0..9 {
            let expected = torch["R"][i][k].as_f64().unwrap();
            assert!(
                (rotation[k] - expected).abs() < 1e-4,
                "instance {i}: R {rotation:?}"
            );
        }
        for k in 0..3 {
            let expected = torch["t"][i][k].as_f64().unwrap();
            // 1e-4 m of the network's output, in mm.
            assert!(
                (r.pose.translation[k] - expected).abs() < 0.1,
                "instance {i}: t {} vs {expected}",
                r.pose.translation[k]
            );
        }
    }
}

#[test]
fn the_shipped_refiner_reduces_the_error_of_perturbed_ground_truth_poses() {
    if common::project_python(None).is_none() {
        return;
    }
    let size = std::fs::metadata(shipped_refiner()).unwrap().len();
    assert!(size <= 5 * 1024 * 1024, "{size} bytes");
    // Held out: a seed the training never saw.
    let (_tmp, data) =
        common::generate_synth(&["--seed", "11", "--images", "10", "--train-images", "0"]);
    let dataset = open_dataset(&data, None).unwrap();
    let observed = observations(&dataset, 500);
    assert!(observed.len() >= 60, "{}", observed.len());
    let spec = NetRefinerSpec {
        model: shipped_refiner(),
        iterations: 2,
    };
    let refiner = NetRefiner::load(&spec, 500, &synth_objects()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let starts: Vec<Pose> = observed
        .iter()
        .map(|(_, gt)| perturbed(gt, &mut rng, 10.0, 10.0))
        .collect();
    let batch = refine_inputs(&observed, &starts);
    let refined = refiner.refine(&batch).unwrap();
    // The rotation of a symmetric object (10, 11) is free about its
    // symmetries under the ADD-S loss: its rotation error says nothing.
    let errors = |poses: &[Pose]| {
        let rotation = median(
            poses
                .iter()
                .zip(&observed)
                .filter(|(_, (o, _))| ![10, 11].contains(&o.obj_id))
                .map(|(p, (_, gt))| rotation_error_deg(p, gt))
                .collect(),
        );
        let translation = median(
            poses
                .iter()
                .zip(&observed)
                .map(|(p, (_, gt))| (p.translation - gt.translation).norm())
                .collect(),
        );
        (rotation, translation)
    };
    let before = errors(&starts);
    let after = errors(&refined.iter().map(|r| r.pose).collect::<Vec<_>>());
    eprintln!("median rotation, translation error: before {before:?}, after {after:?}");
    assert!(
        after.0 < before.0 && after.1 < before.1,
        "before {before:?}, after {after:?}"
    );
}
