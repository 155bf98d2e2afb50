//! run-eval with the method's pipeline, end to end through the binary: the
//! oracle on the synthetic dataset (exact and noisy), determinism at any
//! thread count, predicted masks, recorded failures, the demo, and the ONNX
//! backend against onnxruntime in Python.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use assert_cmd::Command;
use posebench::backend::DirectionModel;
use posebench::backend::onnx::OnnxModel;
use posebench::dataset::ImageId;
use posebench::math::Point3;
use posebench::observation::{Observation, RgbCrop, SampledPoints};
use serde_json::Value;

fn posebench() -> Command {
    Command::cargo_bin("posebench").unwrap()
}

/// The synthetic dataset (default size), generated once for this test binary.
fn synth() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| common::generate_synth(&[])).1
}

/// Runs `run-eval --dataset DATASET --out OUT ARGS`.
fn run_eval(dataset: &Path, out: &Path, args: &[&str]) -> assert_cmd::assert::Assert {
    posebench()
        .arg("run-eval")
        .arg("--dataset")
        .arg(dataset)
        .arg("--out")
        .arg(out)
        .args(args)
        .assert()
}

fn summary(run: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap()
}

fn ad(run: &Path) -> (f64, f64) {
    let s = summary(run);
    (
        s["ad"]["mean_object"].as_f64().unwrap(),
        s["ad"]["overall"].as_f64().unwrap(),
    )
}

#[test]
fn the_exact_oracle_scores_100_percent_on_both_synthetic_scenes() {
    let tmp = tempfile::tempdir().unwrap();
    for (scene, kind) in [("1", "lm"), ("2", "lmo")] {
        let out = tmp.path().join(kind);
        run_eval(
            synth(),
            &out,
            &[
                "--backend",
                "oracle",
                "--scenes",
                scene,
                "--dataset-kind",
                kind,
            ],
        )
        .success();
        assert_eq!(ad(&out), (1.0, 1.0), "scene {scene}");
        let s = summary(&out);
        assert_eq!(s["pipeline"]["failed"], 0);
        assert_eq!(s["missed"], 0);
        // Every keypoint of every instance was voted; the files agree.
        let solved = s["pipeline"]["solved"].as_u64().unwrap() as usize;
        let keypoints = std::fs::read_to_string(out.join("keypoints.csv")).unwrap();
        assert_eq!(keypoints.lines().count(), 1 + 9 * solved);
        let poses = std::fs::read_to_string(out.join("poses.csv")).unwrap();
        assert_eq!(poses.lines().count(), 1 + solved);
        let timings: Value =
            serde_json::from_slice(&std::fs::read(out.join("timings.json")).unwrap()).unwrap();
        let stages: Vec<&str> = timings["stages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["stage"].as_str().unwrap())
            .collect();
        assert_eq!(stages, ["load", "sample", "network", "voting", "pose"]);
    }
}

#[test]
fn the_noisy_oracle_stays_above_95_percent_on_the_lm_style_scene() {
    let tmp = tempfile::tempdir().unwrap();
    for refine in [&[][..], &["--vote-refine", "--refine", "icp"][..]] {
        let out = tmp.path().join("run");
        let mut args = vec![
            "--backend",
            "oracle:sigma_deg=2,outliers=0.2,seed=3",
            "--scenes",
            "1",
        ];
        args.extend_from_slice(refine);
        run_eval(synth(), &out, &args).success();
        let (mean, overall) = ad(&out);
        assert!(
            mean >= 0.95 && overall >= 0.95,
            "{refine:?}: {mean} {overall}"
        );
    }
}

#[test]
fn one_and_two_threads_give_byte_identical_files() {
    let tmp = tempfile::tempdir().unwrap();
    let files = [
        "poses.csv",
        "errors.csv",
        "keypoints.csv",
        "failures.csv",
        "summary.json",
        "table.md",
    ];
    for protocol in ["bop", "densefusion"] {
        let run = |threads: &str, extra: &[&str]| {
            let out = tmp
                .path()
                .join(format!("{protocol}-{threads}-{}", extra.len()));
            let mut args = vec![
                "--threads",
                threads,
                "--backend",
                "oracle:sigma_deg=5,outliers=0.3,seed=1",
                "--protocol",
                protocol,
                "--vote-refine",
                "--refine",
                "icp",
                "--seed",
                "4",
            ];
            args.extend_from_slice(extra);
            run_eval(synth(), &out, &args).success();
            out
        };
        let (one, two) = (run("1", &["--omit-times"]), run("2", &["--omit-times"]));
        for file in files {
            let a = std::fs::read(one.join(file)).unwrap();
            assert_eq!(
                a,
                std::fs::read(two.join(file)).unwrap(),
                "{protocol}: {file}"
            );
        }
        // With measured times only the time column differs.
        let timed = run("2", &[]);
        let strip = |p: &Path| -> Vec<String> {
            std::fs::read_to_string(p.join("poses.csv"))
                .unwrap()
                .lines()
                .map(|l| l.rsplit_once(',').unwrap().0.to_string())
                .collect()
        };
        assert_eq!(strip(&one), strip(&timed));
        let times = std::fs::read_to_string(timed.join("poses.csv")).unwrap();
        assert!(times.lines().skip(1).all(|l| !l.ends_with(",-1")));
    }
}

#[test]
fn predicted_masks_are_read_and_missing_ones_are_misses() {
    let tmp = tempfile::tempdir().unwrap();
    // The dataset's own visible masks, laid out as predictions.
    let masks = tmp.path().join("masks");
    let gt: Value =
        serde_json::from_slice(&std::fs::read(synth().join("test/000001/scene_gt.json")).unwrap())
            .unwrap();
    std::fs::create_dir_all(masks.join("000001")).unwrap();
    let mut copied = 0;
    for (im_id, instances) in gt.as_object().unwrap() {
        let im: u32 = im_id.parse().unwrap();
        let first = &instances[0];
        let obj = first["obj_id"].as_u64().unwrap();
        if im.is_multiple_of(2) {
            std::fs::copy(
                synth().join(format!("test/000001/mask_visib/{im:06}_000000.png")),
                masks.join(format!("000001/{im:06}_{obj:06}.png")),
            )
            .unwrap();
            copied += 1;
        }
    }
    let args = ["--backend", "oracle", "--scenes", "1", "--omit-times"];
    let reference = tmp.path().join("reference");
    run_eval(synth(), &reference, &args).success();
    let predicted = tmp.path().join("predicted");
    let mut with_masks = args.to_vec();
    let masks_arg = masks.display().to_string();
    with_masks.extend_from_slice(&["--masks", &masks_arg]);
    run_eval(synth(), &predicted, &with_masks).success();
    let s = summary(&predicted);
    assert_eq!(s["pipeline"]["solved"], copied);
    assert_eq!(s["missed"].as_u64().unwrap(), 30 - copied);
    let failures = std::fs::read_to_string(predicted.join("failures.csv")).unwrap();
    assert_eq!(failures.lines().count() as u64, 1 + 30 - copied);
    assert!(failures.contains("no predicted mask"));
    // The poses of the images with a mask are those of the dataset's masks.
    let rows = |p: &Path| -> Vec<String> {
        std::fs::read_to_string(p.join("poses.csv"))
            .unwrap()
            .lines()
            .map(str::to_string)
            .collect()
    };
    let reference_rows = rows(&reference);
    for row in rows(&predicted) {
        assert!(reference_rows.contains(&row), "{row}");
    }
}

#[test]
fn instances_that_cannot_be_solved_are_recorded_failures() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    run_eval(
        synth(),
        &out,
        &["--backend", "oracle", "--points", "2", "--scenes", "1"],
    )
    .success();
    let s = summary(&out);
    assert_eq!(s["pipeline"]["solved"], 0);
    assert_eq!(s["pipeline"]["failed"], 30);
    assert_eq!(s["missed"], 30);
    let failures = std::fs::read_to_string(out.join("failures.csv")).unwrap();
    assert_eq!(failures.lines().count(), 31);
    assert!(
        failures
            .lines()
            .nth(1)
            .unwrap()
            .contains(",pose,fewer than three weighted correspondences; keypoint 0: fewer than three points with a usable vector"),
        "{failures}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("poses.csv"))
            .unwrap()
            .lines()
            .count(),
        1
    );
}

#[test]
fn bad_method_settings_exit_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, message) in [
        (
            &["--backend", "oracle:sigma_deg=-1"][..],
            "sigma_deg: -1 is negative",
        ),
        (
            &["--backend", "oracle", "--theta", "2"][..],
            "--theta 2 is not a cosine",
        ),
        (
            &["--backend", "oracle", "--ransac-confidence", "0"][..],
            "--ransac-confidence 0",
        ),
        (
            &["--backend", "oracle", "--scenes", "9"][..],
            "no targets in scenes [9]",
        ),
        (&["--backend", "onnx:missing.onnx"][..], "missing.onnx"),
    ] {
        let out = tmp.path().join("run");
        let assert = run_eval(synth(), &out, args).code(2);
        let stderr = String::from_utf8(assert.get_output().stderr.clone()).unwrap();
        assert!(stderr.contains(message), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(!out.exists());
    }
}

/// Runs `demo ARGS` on a copy of the test dataset (the default `synth`,
/// named by `--dataset-seed 0 --images 30`, so that the demo does not
/// generate its own held-out set); returns the demo folder and what it
/// printed.
fn demo(args: &[&str]) -> (tempfile::TempDir, PathBuf, String) {
    let tmp = tempfile::tempdir().unwrap();
    let demo = tmp.path().join("demo");
    std::fs::create_dir_all(&demo).unwrap();
    common::copy_tree(synth(), &demo.join("synthetic"));
    let assert = posebench()
        .args(["demo", "--dataset-seed", "0", "--images", "30", "--out"])
        .arg(&demo)
        .args(args)
        .assert()
        .success();
    let stdout = String::from_utf8(assert.get_output().stdout.clone()).unwrap();
    assert!(stdout.contains("## lm-style scene 000001"));
    assert!(stdout.contains("## lmo-style scene 000002"));
    assert_eq!(stdout.matches("| **Mean over objects** |").count(), 2);
    (tmp, demo, stdout)
}

#[test]
fn the_demo_runs_the_shipped_network_by_default_and_prints_both_tables() {
    if common::project_python(None).is_none() {
        return;
    }
    let (_tmp, demo, stdout) = demo(&[]);
    assert!(
        stdout.contains("backend: onnx:data/models/pkvnet-synth.onnx, the network of the paper"),
        "{stdout}"
    );
    let card: Value = serde_json::from_slice(
        &std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("data/models/pkvnet-synth.json"))
            .unwrap(),
    )
    .unwrap();
    for (kind, scene) in [("lm", 1), ("lmo", 2)] {
        let stated = card["evaluation"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["scene"] == scene && e["refine"].is_null())
            .unwrap()["ad_mean_object"]
            .as_f64()
            .unwrap();
        let s = summary(&demo.join(kind));
        assert!(s["backend"].as_str().unwrap().starts_with("onnx:"));
        let (mean, _) = ad(&demo.join(kind));
        assert!(mean >= stated - 1e-9, "{kind}: {mean} < {stated}");
    }
}

#[test]
fn the_demo_refuses_a_dataset_other_than_the_one_it_names() {
    let tmp = tempfile::tempdir().unwrap();
    let demo = tmp.path().join("demo");
    std::fs::create_dir_all(&demo).unwrap();
    common::copy_tree(synth(), &demo.join("synthetic"));
    // The demo's own test set is the held-out one (seed 101, 300 images);
    // the copy is the default synth (seed 0, 30 images).
    let assert = posebench()
        .args(["demo", "--backend", "oracle", "--out"])
        .arg(&demo)
        .assert()
        .code(2);
    let stderr = String::from_utf8(assert.get_output().stderr.clone()).unwrap();
    assert!(
        stderr.contains("posebench.json: this dataset was made by `posebench")
            && stderr.contains("synth --seed 0 --images 30")
            && stderr.contains("the demo's is `posebench synth --seed 101 --images 300"),
        "{stderr}"
    );
    assert!(!demo.join("lm").exists());
}

#[test]
fn the_demo_runs_the_oracle_when_asked() {
    let (_tmp, demo, stdout) = demo(&["--backend", "oracle:sigma_deg=2,outliers=0.2,seed=0"]);
    assert!(stdout.contains("backend: oracle:sigma_deg=2,outliers=0.2,seed=0"));
    for kind in ["lm", "lmo"] {
        let (mean, _) = ad(&demo.join(kind));
        assert!(mean >= 0.95, "{kind}: {mean}");
    }
}

fn json_values(v: &Value) -> (Vec<usize>, Vec<f64>) {
    let shape = v["shape"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_u64().unwrap() as usize)
        .collect();
    let values = v["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    (shape, values)
}

#[test]
fn the_onnx_backend_gives_what_onnxruntime_in_python_gives() {
    let Some(dir) = common::onnx_models() else {
        return;
    };
    let reference: Value =
        serde_json::from_slice(&std::fs::read(dir.join("reference.json")).unwrap()).unwrap();
    let input = |name: &str| json_values(&reference["inputs"][name]);
    let (shape, points) = input("points");
    let (b, n) = (shape[0], shape[1]);
    let (_, colors) = input("colors");
    let (_, choose) = input("choose");
    let (rgb_shape, rgb) = input("rgb");
    let (_, obj_index) = input("obj_index");
    let (h, w) = (rgb_shape[2], rgb_shape[3]);
    let observations: Vec<Observation> = (0..b)
        .map(|i| Observation {
            image: ImageId {
                scene_id: 1,
                im_id: i as u32,
            },
            obj_id: 1,
            obj_index: obj_index[i] as usize,
            gt_id: 0,
            sampled: SampledPoints {
                // Metres in the file; the backend takes millimetres.
                points: (0..n)
                    .map(|j| {
                        let p = &points[(i * n + j) * 3..][..3];
                        Point3::new(p[0] * 1000.0, p[1] * 1000.0, p[2] * 1000.0)
                    })
                    .collect(),
                colors: (0..n)
                    .map(|j| {
                        let c = &colors[(i * n + j) * 3..][..3];
                        [c[0] as f32, c[1] as f32, c[2] as f32]
                    })
                    .collect(),
                pixels: vec![0; n],
                mask_box: [0, 0, 1, 1],
            },
            crop: Some(RgbCrop {
                height: h,
                width: w,
                planes: rgb[i * 3 * h * w..][..3 * h * w]
                    .iter()
                    .map(|&v| v as f32)
                    .collect(),
                choose: choose[i * n..][..n].iter().map(|&v| v as i64).collect(),
            }),
        })
        .collect();
    let model = OnnxModel::load(&dir.join("tiny.onnx"), 9, n, 32).unwrap();
    assert_eq!(model.crop_size(), Some((32, 32)));
    let batch: Vec<&Observation> = observations.iter().collect();
    let (out_shape, expected) = json_values(&reference["directions"]);
    assert_eq!(out_shape, [b, n, 9, 3]);
    // Whole batch, and one instance at a time: the same numbers.
    let whole = model.predict(&batch).unwrap();
    let single: Vec<Vec<[f32; 3]>> = batch
        .iter()
        .flat_map(|o| model.predict(&[*o]).unwrap())
        .collect();
    for got in [whole, single] {
        let flat: Vec<f64> = got
            .iter()
            .flatten()
            .flatten()
            .map(|&v| f64::from(v))
            .collect();
        assert_eq!(flat.len(), expected.len());
        let worst = flat
            .iter()
            .zip(&expected)
            .map(|(a, e)| (a - e).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-5, "largest difference {worst}");
        // Unit vectors, as the model normalises them.
        for v in got.iter().flatten() {
            let norm = v.iter().map(|c| c * c).sum::<f32>().sqrt();
            assert!((norm - 1.0).abs() < 1e-5);
        }
    }
}

#[test]
fn a_network_that_records_its_voting_settings_votes_with_them_unless_the_flags_say() {
    let Some(dir) = common::onnx_models() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let voting = |model: &str, args: &[&str]| {
        let out = tmp.path().join(model);
        let backend = format!("onnx:{}", dir.join(model).display());
        run_eval(
            synth(),
            &out,
            &[&["--backend", &backend, "--scenes", "1"], args].concat(),
        )
        .success();
        let s = summary(&out)["pipeline"].clone();
        std::fs::remove_dir_all(&out).unwrap();
        (
            s["theta"].as_f64().unwrap(),
            s["vote_refine"].as_bool().unwrap(),
        )
    };
    // tuned.onnx records theta 0.9 and vote refinement (posebench.voting).
    assert_eq!(voting("tuned.onnx", &[]), (0.9, true));
    assert_eq!(voting("tuned.onnx", &["--theta", "0.99"]), (0.99, true));
    assert_eq!(
        voting("tuned.onnx", &["--vote-refine", "false"]),
        (0.9, false)
    );
    // A network without them votes with the paper's.
    assert_eq!(voting("tiny.onnx", &[]), (0.999, false));
    assert_eq!(voting("tiny.onnx", &["--vote-refine"]), (0.999, true));
    // Settings that are no cosine: an error that names the file and the key.
    let bad = tmp.path().join("bad");
    let backend = format!("onnx:{}", dir.join("bad_voting.onnx").display());
    let assert = run_eval(synth(), &bad, &["--backend", &backend]).code(2);
    let stderr = String::from_utf8(assert.get_output().stderr.clone()).unwrap();
    assert!(
        stderr.contains("bad_voting.onnx")
            && stderr.contains("metadata 'posebench.voting': theta 2 is not a cosine"),
        "{stderr}"
    );
    assert!(!bad.exists());
}

#[test]
fn run_eval_runs_an_onnx_model_and_refuses_one_that_breaks_the_contract() {
    let Some(dir) = common::onnx_models() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let backend = format!("onnx:{}", dir.join("tiny.onnx").display());
    let mut poses = Vec::new();
    for threads in ["1", "2"] {
        let args = [
            "--backend",
            &backend,
            "--batch-size",
            "8",
            "--omit-times",
            "--threads",
            threads,
        ];
        run_eval(synth(), &out, &args).success();
        let s = summary(&out);
        assert_eq!(s["pipeline"]["instances"], 209);
        assert_eq!(s["backend"], backend.as_str());
        poses.push(std::fs::read(out.join("poses.csv")).unwrap());
    }
    // The network's poses do not depend on the thread count either.
    assert_eq!(poses[0], poses[1]);
    for (model, message) in [
        (
            "wrong_names.onnx",
            "the model's inputs are [xyz, colors, choose, rgb, obj_index], the contract's are [points, colors, choose, rgb, obj_index]",
        ),
        (
            "wrong_shape.onnx",
            "input 'points' has shape [?, ?, 4]: dimension 2 must be 3",
        ),
        (
            "wrong_keypoints.onnx",
            "output 'directions' has shape [?, ?, 5, 3], expected [B, N, 9, 3]",
        ),
    ] {
        let bad = tmp.path().join("bad");
        let backend = format!("onnx:{}", dir.join(model).display());
        let assert = run_eval(synth(), &bad, &["--backend", &backend]).code(2);
        let stderr = String::from_utf8(assert.get_output().stderr.clone()).unwrap();
        assert!(
            stderr.contains(model) && stderr.contains(message),
            "{stderr}"
        );
        assert_eq!(stderr.lines().count(), 1);
        assert!(!stderr.contains("panicked"));
        assert!(!bad.exists());
    }
    // No ONNX Runtime: a message that says how to install it.
    let bad = tmp.path().join("bad");
    let assert = posebench()
        .env("ORT_DYLIB_PATH", tmp.path().join("no-such-library.so"))
        .args(["run-eval", "--backend", &backend, "--out"])
        .arg(&bad)
        .arg("--dataset")
        .arg(synth())
        .assert()
        .code(2);
    let stderr = String::from_utf8(assert.get_output().stderr.clone()).unwrap();
    assert!(
        stderr.contains("is not a file") && stderr.contains("bash scripts/setup_python.sh"),
        "{stderr}"
    );
}
