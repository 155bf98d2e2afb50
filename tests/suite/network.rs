//! The paper's network: the shipped trained model through the ONNX backend
//! (the contract's shapes, unit vectors, and the accuracy its model card
//! states), and a smoke run of the training script (train, export, check
//! against onnxruntime, evaluate with run-eval), seeded and repeatable.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use assert_cmd::Command;
use posebench::backend::DirectionModel;
use posebench::backend::onnx::OnnxModel;
use posebench::dataset::open_dataset;
use posebench::keypoints::DEFAULT_KEYPOINT_COUNT;
use posebench::keypoints::KeypointsFile;
use posebench::pipeline::voting::VotingSettings;
use posebench::pipeline::{MaskSource, PipelineSettings, observe};
use serde_json::Value;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn shipped_model() -> PathBuf {
    root().join("data/models/pkvnet-synth.onnx")
}

fn model_card() -> Value {
    let path = root().join("data/models/pkvnet-synth.json");
    serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap()
}

/// The demo's synthetic dataset (the default `posebench synth`).
fn synth() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| common::generate_synth(&[])).1
}

fn posebench() -> Command {
    Command::cargo_bin("posebench").unwrap()
}

fn summary(run: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn the_shipped_model_is_small_and_follows_the_contract() {
    if common::project_python(None).is_none() {
        return;
    }
    let size = std::fs::metadata(shipped_model()).unwrap().len();
    assert!(size <= 10 * 1024 * 1024, "{size} bytes");
    let dataset = open_dataset(synth(), None).unwrap();
    let keypoints = KeypointsFile::sample(
        &dataset,
        posebench::dataset::ModelSet::Full,
        DEFAULT_KEYPOINT_COUNT,
    )
    .unwrap();
    let n = 500;
    let model = OnnxModel::load(&shipped_model(), DEFAULT_KEYPOINT_COUNT + 1, n, 32).unwrap();
    let objects: Vec<u32> = keypoints.objects.keys().copied().collect();
    assert_eq!(model.trained_objects(), Some(&objects[..]));
    model.check_objects(&objects).unwrap();
    assert!(model.check_objects(&objects[1..]).is_err());
    let settings = PipelineSettings {
        points: n,
        seed: 0,
        voting: VotingSettings::default(),
        refiners: Vec::new(),
        masks: MaskSource::Dataset,
    };
    // A few instances of the lmo-style scene: six objects in one image.
    let image = *dataset.images.keys().find(|id| id.scene_id == 2).unwrap();
    let observations = observe(&dataset, image, &keypoints, model.crop_size(), &settings).unwrap();
    assert!(observations.len() >= 3);
    let batch: Vec<_> = observations.iter().collect();
    let together = model.predict(&batch).unwrap();
    assert_eq!(together.len(), observations.len());
    for (i, vectors) in together.iter().enumerate() {
        // N x (K + 1) unit vectors, point-major.
        assert_eq!(vectors.len(), n * (DEFAULT_KEYPOINT_COUNT + 1));
        for v in vectors {
            let norm = v.iter().map(|c| c * c).sum::<f32>().sqrt();
            assert!((norm - 1.0).abs() < 1e-4, "instance {i}: norm {norm}");
        }
        // The same vectors at batch 1, up to the order in which ONNX
        // Runtime's kernels sum at another batch size.
        let alone = model.predict(&[batch[i]]).unwrap();
        let worst = alone[0]
            .iter()
            .flatten()
            .zip(vectors.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 5e-4, "instance {i}: batch 1 differs by {worst}");
    }
}

#[test]
fn the_shipped_model_scores_what_its_model_card_says() {
    if common::project_python(None).is_none() {
        return;
    }
    let card = model_card();
    let entries = card["evaluation"].as_array().unwrap();
    assert!(!entries.is_empty());
    let tmp = tempfile::tempdir().unwrap();
    for (i, entry) in entries.iter().enumerate() {
        let out = tmp.path().join(format!("run{i}"));
        let scene = entry["scene"].as_u64().unwrap().to_string();
        let mut cmd = posebench();
        cmd.args(["run-eval", "--dataset"])
            .arg(synth())
            .arg("--backend")
            .arg(format!("onnx:{}", shipped_model().display()))
            .args(["--scenes", &scene, "--out"])
            .arg(&out);
        if let Some(refine) = entry["refine"].as_str() {
            cmd.args(["--refine", refine]);
        }
        cmd.assert().success();
        let s = summary(&out);
        let label = format!("scene {scene}, refine {}", entry["refine"]);
        assert_eq!(s["targets"], entry["targets"], "{label}");
        // The voting settings the card states are the ones the network
        // records (posebench.voting), which run-eval used.
        assert_eq!(s["pipeline"]["theta"], card["voting"]["theta"], "{label}");
        assert_eq!(
            s["pipeline"]["vote_refine"], card["voting"]["refine"],
            "{label}"
        );
        let measured = s["ad"]["mean_object"].as_f64().unwrap();
        let stated = entry["ad_mean_object"].as_f64().unwrap();
        assert!(
            measured >= stated - 1e-9,
            "{label}: ADD(-S) {measured}, the model card says {stated}"
        );
        for (obj, value) in entry["ad_per_object"].as_object().unwrap() {
            let got = s["ad"]["per_object"][obj].as_f64().unwrap();
            assert!(
                got >= value.as_f64().unwrap() - 1e-9,
                "{label}, object {obj}: {got} < {value}"
            );
        }
    }
}

#[test]
fn the_library_and_the_command_line_vote_alike_with_the_shipped_network() {
    if common::project_python(None).is_none() {
        return;
    }
    // The library with its defaults (MethodConfig::new) and run-eval with
    // default flags both vote with the settings the network records.
    let tmp = tempfile::tempdir().unwrap();
    let model = posebench::backend::ModelSpec::Onnx(shipped_model());
    let method = posebench::run::MethodConfig {
        omit_times: true,
        ..posebench::run::MethodConfig::new(model)
    };
    let config = posebench::run::RunConfig {
        scenes: vec![1],
        ..posebench::run::RunConfig::new(synth(), posebench::run::Backend::Method(Box::new(method)))
    };
    let library = tmp.path().join("library");
    posebench::run::execute(&config, &posebench::progress::Silent)
        .unwrap()
        .write(&library, false)
        .unwrap();
    let cli = tmp.path().join("cli");
    posebench()
        .args(["run-eval", "--dataset"])
        .arg(synth())
        .arg("--backend")
        .arg(format!("onnx:{}", shipped_model().display()))
        .args(["--scenes", "1", "--omit-times", "--out"])
        .arg(&cli)
        .assert()
        .success();
    let poses = |dir: &Path| std::fs::read(dir.join("poses.csv")).unwrap();
    assert_eq!(poses(&library), poses(&cli));
    let card = model_card();
    assert_eq!(
        summary(&library)["pipeline"]["theta"],
        card["voting"]["theta"]
    );
    assert_eq!(
        summary(&library)["pipeline"]["vote_refine"],
        card["voting"]["refine"]
    );
}

/// Runs `scripts/train.py ARGS --out OUT` with the project's Python.
fn train(python: &Path, args: &[&str], out: &Path) -> std::process::Output {
    common::run_script(python, "scripts/train.py", args, out)
}

#[test]
fn the_training_script_trains_exports_and_its_model_runs_in_run_eval() {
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
    let samples_arg = samples.to_str().unwrap();
    let tiny = [
        "--samples",
        samples_arg,
        "--epochs",
        "2",
        "--max-iterations",
        "3",
        "--batch-size",
        "4",
        "--points",
        "64",
        "--width",
        "4",
        "--global-width",
        "16",
        "--embedding",
        "4",
        "--cnn-width",
        "4",
        "--cnn-stages",
        "2",
        "--threads",
        "1",
        "--seed",
        "3",
    ];
    let mut onnx_files = Vec::new();
    for run in ["a", "b"] {
        let out = tmp.path().join(run);
        let output = train(&python, &tiny, &out);
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(
            output.status.success(),
            "{stdout}\n{}",
            String::from_utf8_lossy(&output.stderr)
        );
        assert!(stdout.contains("onnxruntime matches PyTorch"), "{stdout}");
        let log = std::fs::read_to_string(out.join("training_log.csv")).unwrap();
        let header = log.lines().next().unwrap();
        assert!(header.starts_with("epoch,iterations,lr,train_loss,val_loss,val_angle_mean_deg"));
        let summary: Value =
            serde_json::from_slice(&std::fs::read(out.join("training.json")).unwrap()).unwrap();
        assert_eq!(summary["iterations"], 3);
        assert!(summary["onnx_max_difference"].as_f64().unwrap() <= 1e-4);
        onnx_files.push(std::fs::read(out.join("model.onnx")).unwrap());
    }
    // The same seed gives the same network, byte for byte.
    assert!(
        onnx_files[0] == onnx_files[1],
        "two runs with one seed differ"
    );
    // The export records nothing of the machine it was made on (the
    // exporter's stack traces name the source files by absolute path).
    let checkout = root().to_str().unwrap().as_bytes();
    for bytes in [&onnx_files[0], &std::fs::read(shipped_model()).unwrap()] {
        assert!(
            !bytes.windows(checkout.len()).any(|w| w == checkout),
            "an ONNX file names the checkout's path"
        );
    }

    // run-eval evaluates the export (N = 64 points) end to end.
    let run = tmp.path().join("eval");
    posebench()
        .args(["run-eval", "--dataset"])
        .arg(&data)
        .arg("--backend")
        .arg(format!(
            "onnx:{}",
            tmp.path().join("a/model.onnx").display()
        ))
        .args(["--points", "64", "--out"])
        .arg(&run)
        .assert()
        .success();
    let s = summary(&run);
    assert_eq!(s["pipeline"]["instances"], s["targets"]);

    // A samples file without the crops is refused, naming the file.
    let broken = tmp.path().join("broken.npz");
    let script = "import numpy as np, sys; d = dict(np.load(sys.argv[1])); d.pop('rgb'); np.savez(sys.argv[2], **d)";
    let status = std::process::Command::new(&python)
        .args(["-c", script, samples_arg, broken.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = train(
        &python,
        &["--samples", broken.to_str().unwrap()],
        &tmp.path().join("c"),
    );
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("broken.npz") && stderr.contains("missing arrays rgb"),
        "{stderr}"
    );
}
