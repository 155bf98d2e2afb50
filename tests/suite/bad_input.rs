//! The bad-input matrix: the binary on broken inputs of every kind it reads.
//! For each: exit code 2, one line on stderr that names the file and the
//! fault, no panic, and no output written.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use assert_cmd::Command;

/// A small synthetic dataset, made once; each case breaks a copy of it.
fn synth() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| common::generate_synth(&["--images", "2"]))
        .1
}

/// What a case runs: the posebench arguments, with `{ds}` for the broken
/// dataset copy, `{dir}` for the case's folder and `{out}` for the output
/// that must not appear.
struct Case {
    name: &'static str,
    /// Breaks the dataset copy at `ds` or writes files into `dir`.
    prepare: fn(ds: &Path, dir: &Path),
    args: &'static [&'static str],
    /// The file the message must name (its last path component).
    file: &'static str,
    /// Text the message must contain.
    fault: &'static str,
}

const POSE_HEADER: &str = "scene_id,im_id,obj_id,score,R,t,time\n";
const IDENTITY_ROW: &str = "1,0,1,1,1 0 0 0 1 0 0 0 1,0 0 500,-1\n";

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

fn poses(dir: &Path, rows: &str) {
    write(&dir.join("poses.csv"), &format!("{POSE_HEADER}{rows}"));
}

fn truncate(path: &Path, keep: usize) {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(path, &bytes[..keep.min(bytes.len())]).unwrap();
}

fn png_of_size(path: &Path, width: u32, height: u32) {
    image::GrayImage::new(width, height).save(path).unwrap();
}

const RUN_ORACLE: &[&str] = &[
    "run-eval",
    "--dataset",
    "{ds}",
    "--backend",
    "oracle",
    "--out",
    "{out}",
];
const RUN_POSES: &[&str] = &[
    "run-eval",
    "--dataset",
    "{ds}",
    "--backend",
    "poses:{dir}/poses.csv",
    "--out",
    "{out}",
];

fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "missing dataset folder",
            prepare: |ds, _| std::fs::remove_dir_all(ds).unwrap(),
            args: RUN_ORACLE,
            file: "ds",
            fault: "no such dataset folder",
        },
        Case {
            name: "empty camera.json",
            prepare: |ds, _| write(&ds.join("camera.json"), ""),
            args: RUN_ORACLE,
            file: "camera.json",
            fault: "malformed JSON",
        },
        Case {
            name: "truncated scene_gt.json",
            prepare: |ds, _| truncate(&ds.join("test/000001/scene_gt.json"), 40),
            args: RUN_ORACLE,
            file: "scene_gt.json",
            fault: "malformed JSON",
        },
        Case {
            name: "scene_gt_info.json that is not JSON",
            prepare: |ds, _| {
                write(
                    &ds.join("test/000001/scene_gt_info.json"),
                    "{\"0\": [{\"visib_fract\": }",
                )
            },
            args: RUN_ORACLE,
            file: "scene_gt_info.json",
            fault: "malformed JSON",
        },
        Case {
            name: "models_info.json without a diameter",
            prepare: |ds, _| {
                let path = ds.join("models/models_info.json");
                let text = std::fs::read_to_string(&path).unwrap();
                write(&path, &text.replacen("\"diameter\"", "\"diametre\"", 1));
            },
            args: RUN_ORACLE,
            file: "models_info.json",
            fault: "diameter",
        },
        Case {
            name: "truncated binary PLY",
            prepare: |ds, _| truncate(&ds.join("models/obj_000001.ply"), 500),
            args: RUN_ORACLE,
            file: "obj_000001.ply",
            fault: "malformed PLY",
        },
        Case {
            name: "empty PLY",
            prepare: |ds, _| write(&ds.join("models/obj_000001.ply"), ""),
            args: RUN_ORACLE,
            file: "obj_000001.ply",
            fault: "PLY",
        },
        Case {
            name: "PLY face index out of range",
            prepare: |ds, _| {
                write(
                    &ds.join("models/obj_000001.ply"),
                    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                     property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
                     end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
                )
            },
            args: RUN_ORACLE,
            file: "obj_000001.ply",
            fault: "7",
        },
        Case {
            name: "PLY header with a vertex count far beyond the file",
            prepare: |ds, _| {
                let mut bytes =
                    b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\n\
                    property float x\nproperty float y\nproperty float z\nend_header\n"
                        .to_vec();
                bytes.extend_from_slice(&[0u8; 24]);
                std::fs::write(ds.join("models/obj_000001.ply"), bytes).unwrap();
            },
            args: RUN_ORACLE,
            file: "obj_000001.ply",
            fault: "PLY",
        },
        Case {
            name: "depth PNG that is not a PNG",
            prepare: |ds, _| write(&ds.join("test/000001/depth/000000.png"), "not a png"),
            args: RUN_ORACLE,
            file: "000000.png",
            fault: "cannot decode",
        },
        Case {
            name: "depth image of another size than the camera",
            prepare: |ds, _| png_of_size(&ds.join("test/000001/depth/000000.png"), 20, 10),
            args: RUN_ORACLE,
            file: "000000.png",
            fault: "20",
        },
        Case {
            name: "mask that does not match the depth's size",
            prepare: |ds, _| {
                png_of_size(&ds.join("test/000001/mask_visib/000000_000000.png"), 32, 24)
            },
            args: RUN_ORACLE,
            file: "000000_000000.png",
            fault: "32",
        },
        Case {
            name: "missing results CSV",
            prepare: |_, _| {},
            args: RUN_POSES,
            file: "poses.csv",
            fault: "No such file",
        },
        Case {
            name: "empty results CSV",
            prepare: |_, dir| write(&dir.join("poses.csv"), ""),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "is empty",
        },
        Case {
            name: "wrong CSV header",
            prepare: |_, dir| write(&dir.join("poses.csv"), "scene,image\n1,0\n"),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "header",
        },
        Case {
            name: "CSV row with a missing field",
            prepare: |_, dir| poses(dir, "1,0,1,1,1 0 0 0 1 0 0 0 1,0 0 500\n"),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "line 2",
        },
        Case {
            name: "NaN in a pose",
            prepare: |_, dir| poses(dir, "1,0,1,1,NaN 0 0 0 1 0 0 0 1,0 0 500,-1\n"),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "NaN",
        },
        Case {
            name: "non-orthonormal rotation",
            prepare: |_, dir| poses(dir, "1,0,1,1,2 0 0 0 1 0 0 0 1,0 0 500,-1\n"),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "not orthonormal",
        },
        Case {
            name: "rotation with eight values",
            prepare: |_, dir| poses(dir, "1,0,1,1,1 0 0 0 1 0 0 0,0 0 500,-1\n"),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "expected 9",
        },
        Case {
            name: "scene id that is not an integer",
            prepare: |_, dir| poses(dir, "one,0,1,1,1 0 0 0 1 0 0 0 1,0 0 500,-1\n"),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "not a non-negative integer",
        },
        Case {
            name: "unknown object id",
            prepare: |_, dir| poses(dir, "1,0,99,1,1 0 0 0 1 0 0 0 1,0 0 500,-1\n"),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "object id 99",
        },
        Case {
            name: "duplicate rows",
            prepare: |_, dir| poses(dir, &format!("{IDENTITY_ROW}{IDENTITY_ROW}")),
            args: RUN_POSES,
            file: "poses.csv",
            fault: "repeats line 2",
        },
        Case {
            name: "malformed keypoints file",
            prepare: |_, dir| write(&dir.join("keypoints.json"), "{\"k\": 8, \"objects\": "),
            args: &[
                "run-eval",
                "--dataset",
                "{ds}",
                "--backend",
                "oracle",
                "--keypoints",
                "{dir}/keypoints.json",
                "--out",
                "{out}",
            ],
            file: "keypoints.json",
            fault: "malformed keypoints JSON",
        },
        Case {
            name: "predicted mask that is not a PNG",
            prepare: |_, dir| {
                let masks = dir.join("masks/000001");
                std::fs::create_dir_all(&masks).unwrap();
                write(&masks.join("000000_000001.png"), "no png");
            },
            args: &[
                "run-eval",
                "--dataset",
                "{ds}",
                "--backend",
                "oracle",
                "--masks",
                "{dir}/masks",
                "--out",
                "{out}",
            ],
            file: "000000_000001.png",
            fault: "cannot decode",
        },
        Case {
            name: "ONNX file that is not a model",
            prepare: |_, dir| write(&dir.join("model.onnx"), "not an onnx model"),
            args: &[
                "run-eval",
                "--dataset",
                "{ds}",
                "--backend",
                "onnx:{dir}/model.onnx",
                "--out",
                "{out}",
            ],
            file: "model.onnx",
            fault: "cannot load the model",
        },
        Case {
            name: "output folder under a regular file",
            prepare: |_, dir| write(&dir.join("occupied"), "a file"),
            args: &[
                "run-eval",
                "--dataset",
                "{ds}",
                "--backend",
                "oracle",
                "--out",
                "{dir}/occupied/run",
            ],
            file: "occupied",
            fault: "Not a directory",
        },
        Case {
            name: "samples with a missing keypoints file",
            prepare: |_, _| {},
            args: &[
                "prepare-data",
                "samples",
                "--dataset",
                "{ds}",
                "--keypoints",
                "{dir}/absent.json",
                "--out",
                "{out}",
            ],
            file: "absent.json",
            fault: "No such file",
        },
        Case {
            name: "compare-methods with a malformed results file",
            prepare: |_, dir| write(&dir.join("poses.csv"), "scene_id,im_id\n"),
            args: &[
                "compare-methods",
                "--dataset",
                "{ds}",
                "--run",
                "broken={dir}/poses.csv",
                "--out",
                "{out}",
            ],
            file: "poses.csv",
            fault: "header",
        },
    ]
}

#[test]
fn every_broken_input_gives_exit_2_and_one_line_naming_the_file_and_the_fault() {
    let has_onnxruntime = common::project_python(None).is_some();
    let cases = cases();
    assert!(cases.len() >= 25, "{} cases", cases.len());
    let mut failures = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        if case.name.starts_with("ONNX") && !has_onnxruntime {
            continue;
        }
        let tmp = tempfile::tempdir().unwrap();
        let ds = tmp.path().join("ds");
        common::copy_tree(synth(), &ds);
        (case.prepare)(&ds, tmp.path());
        let out = tmp.path().join("out");
        let fill = |a: &&str| {
            a.replace("{ds}", ds.to_str().unwrap())
                .replace("{dir}", tmp.path().to_str().unwrap())
                .replace("{out}", out.to_str().unwrap())
        };
        let args: Vec<String> = case.args.iter().map(fill).collect();
        let output = Command::cargo_bin("posebench")
            .unwrap()
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        let line = stderr.trim_end();
        let problems: Vec<&str> = [
            (output.status.code() != Some(2), "exit code is not 2"),
            (line.lines().count() != 1, "not one line"),
            (!line.starts_with("error: "), "no 'error: ' prefix"),
            (!line.contains(case.file), "does not name the file"),
            (!line.contains(case.fault), "does not name the fault"),
            (stderr.contains("panicked"), "panicked"),
            (out.exists(), "wrote output"),
        ]
        .into_iter()
        .filter_map(|(bad, what)| bad.then_some(what))
        .collect();
        eprintln!("CASE {i} {}: {line}", case.name);
        if !problems.is_empty() {
            failures.push(format!(
                "case {i} ({}): {} [exit {:?}]\n{stderr}",
                case.name,
                problems.join(", "),
                output.status.code()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
