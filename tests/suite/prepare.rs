//! Data preparation end to end: farthest point sampling against a brute-force
//! oracle, the synthetic dataset (read back, scored 1.0 by its own ground
//! truth, identical for the same seed), rendered ground truth for the real
//! LM-O models, VSD against a per-pixel ray-casting oracle, and the training
//! samples file.

use crate::common;

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use assert_cmd::Command;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::TriMesh;
use posebench::dataset::{Dataset, ModelSet, open_dataset};
use posebench::estimates::Estimate;
use posebench::evaluation::evaluate;
use posebench::keypoints::{bounding_box_centre, farthest_point_sampling};
use posebench::math::{Camera, Point3, Pose, Vector3};
use posebench::mesh::{Mesh, load_mesh};
use posebench::progress::Silent;
use posebench::protocol::Protocol;
use proptest::prelude::*;
use serde_json::Value;

fn posebench() -> Command {
    Command::cargo_bin("posebench").unwrap()
}

/// Runs `posebench ARGS --dataset DATASET --out OUT`.
fn on_dataset(args: &[&str], dataset: &Path, out: &Path) -> assert_cmd::assert::Assert {
    posebench()
        .args(args)
        .arg("--dataset")
        .arg(dataset)
        .arg("--out")
        .arg(out)
        .assert()
}

/// Runs `posebench run-eval` with a results file.
fn run_eval(dataset: &Path, csv: &Path, out: &Path) -> assert_cmd::assert::Assert {
    on_dataset(
        &["run-eval", "--backend", &format!("poses:{}", csv.display())],
        dataset,
        out,
    )
}

/// The synthetic dataset, generated once for this test binary.
fn synth() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| common::generate_synth(&["--images", "12", "--train-images", "4"]))
        .1
}

/// O(N K²) oracle: at each step, recompute every vertex's distance to the
/// whole selected set from scratch.
fn brute_force_fps(points: &[Point3], seed: &Point3, k: usize) -> Vec<usize> {
    let mut selected = vec![*seed];
    let mut chosen = Vec::new();
    for _ in 0..k.min(points.len()) {
        let mut best: Option<(usize, f64)> = None;
        for (i, p) in points.iter().enumerate() {
            let d = selected
                .iter()
                .map(|s| (p - s).norm_squared())
                .fold(f64::INFINITY, f64::min);
            if best.is_none_or(|(_, b)| d > b) {
                best = Some((i, d));
            }
        }
        let (i, _) = best.unwrap();
        chosen.push(i);
        selected.push(points[i]);
    }
    chosen
}

proptest! {
    #[test]
    fn fps_equals_the_brute_force_oracle(
        coords in prop::collection::vec((-50i32..50, -50i32..50, -50i32..50), 1..200),
        k in 1usize..12,
    ) {
        // Integer grids make exact ties common, so the tie rule is exercised.
        let points: Vec<Point3> = coords.iter().map(|&(x, y, z)| Point3::new(x as f64, y as f64, z as f64)).collect();
        let centre = bounding_box_centre(&points);
        prop_assert_eq!(farthest_point_sampling(&points, &centre, k), brute_force_fps(&points, &centre, k));
    }
}

#[test]
fn fps_equals_the_oracle_on_the_real_lmo_models_and_the_cli_writes_them() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = open_dataset(&shared.join("lmo"), None).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("kp.json");
    on_dataset(&["prepare-data", "keypoints"], &shared.join("lmo"), &out).success();
    let file: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(file["k"], 8);
    assert_eq!(file["model_set"], "models");
    for (id, object) in &dataset.objects {
        let mesh = load_mesh(&object.model(ModelSet::Full).0.path).unwrap();
        let centre = bounding_box_centre(&mesh.vertices);
        let expected = brute_force_fps(&mesh.vertices, &centre, 8);
        let entry = &file["objects"][id.to_string()];
        let indices: Vec<usize> = entry["vertex_indices"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(indices, expected, "object {id}");
        let keypoints = entry["keypoints"].as_array().unwrap();
        assert_eq!(keypoints.len(), 9);
        assert_eq!(
            keypoints[8],
            serde_json::json!([centre.x, centre.y, centre.z])
        );
    }
}

/// The ground truth of a dataset as estimates (score 1).
fn ground_truth_estimates(dataset: &Dataset) -> Vec<Estimate> {
    let mut out = Vec::new();
    for (&image, gt) in &dataset.images {
        for g in &gt.instances {
            out.push(Estimate {
                image,
                obj_id: g.obj_id,
                score: 1.0,
                pose: g.pose,
                time: -1.0,
                line: out.len() as u64 + 2,
            });
        }
    }
    out
}

#[test]
fn synthetic_dataset_is_read_back_and_its_ground_truth_scores_one_everywhere() {
    let root = synth();
    let dataset = open_dataset(root, None).unwrap();
    assert_eq!(dataset.objects.len(), 6);
    assert_eq!(dataset.objects[&10].full.info.symmetries_discrete.len(), 3);
    assert_eq!(
        dataset.objects[&11].full.info.symmetries_continuous.len(),
        1
    );
    assert_eq!(dataset.objects[&5].name(), "mug");
    assert!(
        dataset
            .provenance
            .as_ref()
            .unwrap()
            .depth
            .contains("synthetic")
    );
    // The lmo-style scene has real occlusion.
    let occluded = dataset
        .images
        .iter()
        .filter(|(id, _)| id.scene_id == 2)
        .flat_map(|(_, gt)| &gt.instances)
        .filter(|g| g.visib_fract.unwrap() < 0.7)
        .count();
    assert!(occluded >= 5, "only {occluded} instances are occluded");
    for image in dataset.images.values() {
        assert!(image.files.rgb.is_some() && image.files.depth.is_some());
        assert!(image.files.visible_masks.iter().all(Option::is_some));
    }
    for protocol in Protocol::all() {
        let settings = protocol.settings(&dataset, 0);
        let ev = evaluate(
            &dataset,
            &ground_truth_estimates(&dataset),
            root,
            &settings,
            &Silent,
        )
        .unwrap();
        for (c, r) in &ev.recall {
            assert_eq!(r.overall, 1.0, "{protocol:?} {c:?}");
            assert_eq!(r.mean_object, 1.0, "{protocol:?} {c:?}");
        }
        assert_eq!(
            (ev.ar_mssd, ev.ar_mspd, ev.ar_vsd),
            (1.0, 1.0, Some(1.0)),
            "{protocol:?}"
        );
        assert_eq!(ev.ar_bop(), Some(1.0));
        for e in &ev.evaluated {
            let (_, errors) = e
                .errors
                .iter()
                .find(|(_, s)| s.add == 0.0 || s.adds == 0.0)
                .unwrap();
            assert_eq!(errors.vsd, Some([0.0; 10]), "VSD of the ground truth is 0");
        }
    }
    // The training split reads too.
    let train =
        posebench::dataset::open_dataset_split(root, None, posebench::dataset::Split::Train)
            .unwrap();
    assert_eq!(train.images.len(), 8);
    assert!(!train.targets.is_empty());
}

fn tree_bytes(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.insert(
                    path.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&path).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn the_same_seed_gives_identical_files_at_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: &str, threads: &str| {
        let out = tmp.path().join(name);
        posebench()
            .args([
                "--threads",
                threads,
                "synth",
                "--images",
                "3",
                "--fused-images",
                "2",
                "--seed",
                seed,
                "--out",
            ])
            .arg(&out)
            .assert()
            .success();
        tree_bytes(&out)
    };
    let a = run("a", "7", "1");
    let b = run("b", "7", "2");
    let c = run("c", "8", "2");
    assert!(a.len() > 20);
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (path, bytes) in &a {
        assert!(bytes == &b[path], "{} differs between runs", path.display());
    }
    assert_ne!(
        a[Path::new("test/000002/depth/000000.png")],
        c[Path::new("test/000002/depth/000000.png")]
    );
    // An existing output folder is refused.
    posebench()
        .args(["synth", "--out"])
        .arg(tmp.path().join("a"))
        .assert()
        .code(2)
        .stderr(predicates::str::contains("already exists"));
}

#[test]
fn fused_training_images_show_the_objects_over_backgrounds_partly_occluded() {
    let (_tmp, root) = common::generate_synth(&[
        "--images",
        "1",
        "--train-images",
        "2",
        "--fused-images",
        "12",
    ]);
    let provenance = common::json(&root.join("posebench.json"));
    assert!(
        provenance["generator"]
            .as_str()
            .unwrap()
            .contains("--fused-images 12")
    );
    assert!(
        provenance["scenes"]["000003"]
            .as_str()
            .unwrap()
            .contains("fused")
    );
    let dataset =
        posebench::dataset::open_dataset_split(&root, None, posebench::dataset::Split::Train)
            .unwrap();
    let scenes: std::collections::BTreeSet<u32> =
        dataset.images.keys().map(|id| id.scene_id).collect();
    assert_eq!(scenes, [1, 2, 3, 4].into());
    let mut occluded = 0;
    for (id, image) in dataset.images.iter().filter(|(id, _)| id.scene_id >= 3) {
        let rgb = image.read_rgb(*id).unwrap();
        let depth = image.read_depth(*id).unwrap();
        let mut anything = vec![false; depth.len()];
        for (gt_id, instance) in image.instances.iter().enumerate() {
            let visible = image.read_visible_mask(*id, gt_id).unwrap();
            let full_path = root.join(format!(
                "train/{:06}/mask/{:06}_{gt_id:06}.png",
                id.scene_id, id.im_id
            ));
            let full = posebench::image_io::read_mask_png(&full_path, None).unwrap();
            // What is visible is part of the object.
            assert!(visible.iter().zip(&full).all(|(&v, &f)| !v || f));
            for (a, &f) in anything.iter_mut().zip(&full) {
                *a |= f;
            }
            if id.scene_id == 3 && instance.visib_fract.unwrap() < 0.97 {
                occluded += 1;
            }
        }
        // The background is a texture with depth behind the objects, not a
        // flat colour.
        let background: Vec<[u8; 3]> = rgb
            .pixels
            .iter()
            .zip(&anything)
            .filter(|(_, a)| !**a)
            .map(|(p, _)| *p)
            .collect();
        let distinct: std::collections::BTreeSet<[u8; 3]> = background.iter().copied().collect();
        assert!(distinct.len() > 1000, "{id:?}: {} colours", distinct.len());
        let with_depth = depth
            .iter()
            .zip(&anything)
            .filter(|(z, a)| !**a && **z > 0.0)
            .count();
        assert!(with_depth * 10 > background.len() * 9, "{id:?}");
    }
    // Scene 3 has one target per image, alone but for its distractor: the
    // pasted occluders (60 % of them) hide part of it.
    assert!(occluded >= 3, "{occluded} of 12 scene-3 targets occluded");
}

fn ray_cast_depth(camera: &Camera, mesh: &Mesh, pose: &Pose) -> Vec<f64> {
    let vertices = mesh.vertices.iter().map(|v| {
        let p = pose.transform_point(v);
        PVec::new(p.x, p.y, p.z)
    });
    let shape = TriMesh::new(vertices.collect(), mesh.faces.clone()).unwrap();
    let k_inv = camera.k.try_inverse().unwrap();
    (0..(camera.width * camera.height) as usize)
        .map(|i| {
            let d = k_inv * Vector3::new((i % 640) as f64, (i / 640) as f64, 1.0);
            shape
                .cast_local_ray(&Ray::new(PVec::ZERO, PVec::new(d.x, d.y, d.z)), 1e5, false)
                .unwrap_or(0.0)
        })
        .collect()
}

/// VSD written out directly from its definition, on ray-cast depth.
fn oracle_vsd(
    camera: &Camera,
    test: &[f64],
    gt: &[f64],
    est: &[f64],
    diameter: f64,
    tau: f64,
) -> f64 {
    let dist = |z: f64, i: usize| {
        let x = ((i % 640) as f64 - camera.k[(0, 2)]) * z / camera.k[(0, 0)];
        let y = ((i / 640) as f64 - camera.k[(1, 2)]) * z / camera.k[(1, 1)];
        (x * x + y * y + z * z).sqrt()
    };
    let (mut union, mut bad) = (0usize, 0usize);
    for i in 0..test.len() {
        let (t, g, e) = (dist(test[i], i), dist(gt[i], i), dist(est[i], i));
        let vg = g > 0.0 && (g - t <= 15.0 || t == 0.0);
        let ve = e > 0.0 && (e - t <= 15.0 || t == 0.0 || vg);
        if vg || ve {
            union += 1;
            if !(vg && ve) || (g - e).abs() / diameter >= tau {
                bad += 1;
            }
        }
    }
    if union == 0 {
        1.0
    } else {
        bad as f64 / union as f64
    }
}

#[test]
fn vsd_agrees_with_a_direct_per_pixel_implementation() {
    let root = synth();
    let dataset = open_dataset(root, None).unwrap();
    let settings = Protocol::BOP.settings(&dataset, 0);
    // Three estimates of the lm-style scene, each off by a few degrees and mm.
    let mut estimates = Vec::new();
    for (i, (&image, gt)) in dataset
        .images
        .iter()
        .filter(|(id, _)| id.scene_id == 1)
        .take(3)
        .enumerate()
    {
        let g = gt.instances[0];
        let turn =
            nalgebra::Rotation3::from_euler_angles(0.05 * (i + 1) as f64, -0.03, 0.02).into_inner();
        let pose = Pose {
            rotation: g.pose.rotation * turn,
            translation: g.pose.translation + Vector3::new(4.0, -3.0, 6.0 * i as f64),
        };
        estimates.push(Estimate {
            image,
            obj_id: g.obj_id,
            score: 1.0,
            pose,
            time: -1.0,
            line: i as u64 + 2,
        });
    }
    let ev = evaluate(&dataset, &estimates, root, &settings, &Silent).unwrap();
    for e in &ev.evaluated {
        let image = &dataset.images[&e.image];
        let camera = &image.camera;
        let model = &ev.models[&e.obj_id];
        let test: Vec<f64> =
            posebench::image_io::read_depth_image(image.files.depth.as_ref().unwrap(), 1.0, None)
                .unwrap()
                .into_iter()
                .map(f64::from)
                .collect();
        let (gt_id, errors) = e.errors[0];
        let gt = ray_cast_depth(camera, &model.mesh, &image.instances[gt_id].pose);
        let est = ray_cast_depth(camera, &model.mesh, &e.pose);
        let vsd = errors.vsd.unwrap();
        for (k, tau) in posebench::metrics::vsd::bop19_vsd_taus()
            .into_iter()
            .enumerate()
        {
            let oracle = oracle_vsd(camera, &test, &gt, &est, model.diameter, tau);
            assert!(
                (vsd[k] - oracle).abs() < 0.01,
                "tau {tau}: {} vs oracle {oracle}",
                vsd[k]
            );
        }
        assert!(
            vsd[0] > 0.0 && vsd[0] < 1.0,
            "a near miss has a VSD between 0 and 1: {:?}",
            vsd
        );
    }
}

#[test]
fn render_gt_gives_lmo_depth_and_masks_marked_as_rendered() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("lmo");
    on_dataset(&["prepare-data", "render-gt"], &shared.join("lmo"), &out).success();
    let dataset = open_dataset(&out, None).unwrap();
    assert_eq!(dataset.targets.len(), 1445);
    assert!(dataset.images.values().all(|i| i.files.depth.is_some()));
    assert!(
        dataset
            .provenance
            .as_ref()
            .unwrap()
            .depth
            .starts_with("rendered")
    );
    // The input is untouched: no depth appeared there.
    assert!(!shared.join("lmo/test/000002/depth").exists());
    let run = tmp.path().join("run");
    let assert = run_eval(&out, &common::ground_truth_csv(&shared), &run).success();
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    assert!(
        stderr.contains("warning: the dataset's depth is rendered from the ground-truth poses"),
        "{stderr}"
    );
    let summary: Value =
        serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap();
    assert!(
        summary["warnings"][0]
            .as_str()
            .unwrap()
            .contains("not sensed")
    );
    assert_eq!(summary["bop19"]["ar_vsd"], 1.0);
    assert_eq!(summary["bop19"]["ar"], 1.0);
    assert!(
        summary["dataset"]["depth"]
            .as_str()
            .unwrap()
            .starts_with("rendered")
    );
    let table = std::fs::read_to_string(run.join("table.md")).unwrap();
    assert!(table.contains("depth: rendered"));

    // The method with exact vectors recovers every pose of LM-O.
    let method = tmp.path().join("oracle");
    on_dataset(&["run-eval", "--backend", "oracle"], &out, &method).success();
    let summary: Value =
        serde_json::from_slice(&std::fs::read(method.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["pipeline"]["failed"], 0, "{}", summary["pipeline"]);
    assert_eq!(summary["ad"]["mean_object"], 1.0);
    assert_eq!(summary["ad"]["overall"], 1.0);

    // The real-data report: MegaPose and the ground-truth file, scored on
    // the fly, beside the project's own pipeline run, in the Occlusion table.
    let report = tmp.path().join("report");
    posebench()
        .arg("compare-methods")
        .arg("--dataset")
        .arg(shared.join("lmo"))
        .arg(format!(
            "--run=MegaPose={}",
            common::megapose_csv(&shared).display()
        ))
        .arg(format!(
            "--run=GT={}",
            common::ground_truth_csv(&shared).display()
        ))
        .arg(format!("--run=posebench oracle={}", method.display()))
        .arg("--out")
        .arg(&report)
        .assert()
        .success();
    let md = std::fs::read_to_string(report.join("occlusion.md")).unwrap();
    // The published columns were not scored under bop on BOP'19 targets: marked.
    assert!(md.contains("| Object | PoseCNN ‡ | Pix2Pose ‡ | PVNet ‡ | DPOD ‡ | Paper ‡ | MegaPose | GT | posebench oracle |"), "{md}");
    assert!(md.contains("| Mean over objects | 24.9 ‡ | 32.0 ‡ | 40.8 ‡ | 47.3 ‡ | 52.6 ‡ | 44.9 | **100.0** | **100.0** |"), "{md}");
    assert!(
        md.contains("| Missed / targets | – | – | – | – | – | 240 / 1445 | 0 / 1445 | 0 / 1445 |")
    );
    assert!(md.contains("MegaPose vs GT"));
    assert!(md.contains("the stated mean 52.6 is not the mean of its rows, 53.02"));
}

/// Reads one array of an `.npz`: shape and values as f64.
fn npz_array(path: &Path, name: &str) -> (Vec<u64>, Vec<f64>) {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    let mut bytes = Vec::new();
    zip.by_name(&format!("{name}.npy"))
        .unwrap()
        .read_to_end(&mut bytes)
        .unwrap();
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    let shape = npy.shape().to_vec();
    let values = match npy.dtype() {
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Float => npy
            .into_vec::<f32>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect(),
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Uint => npy
            .into_vec::<u8>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect(),
        _ => npy
            .into_vec::<i64>()
            .unwrap()
            .into_iter()
            .map(|v| v as f64)
            .collect(),
    };
    (shape, values)
}

#[test]
fn samples_have_the_documented_shapes_and_unit_vectors_that_point_at_the_keypoints() {
    let root = synth();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("train.npz");
    on_dataset(
        &[
            "prepare-data",
            "samples",
            "--split",
            "train",
            "--points",
            "64",
        ],
        root,
        &out,
    )
    .success();
    let manifest: Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("train.json")).unwrap()).unwrap();
    let m = manifest["instances"].as_u64().unwrap();
    assert!(m > 5);
    assert_eq!(manifest["points_per_instance"], 64);
    let (shape, points) = npz_array(&out, "points");
    assert_eq!(shape, vec![m, 64, 3]);
    let (shape, dirs) = npz_array(&out, "directions");
    assert_eq!(shape, vec![m, 64, 9, 3]);
    assert_eq!(npz_array(&out, "choose").0, vec![m, 64]);
    assert_eq!(npz_array(&out, "colors").0, vec![m, 64, 3]);
    assert_eq!(npz_array(&out, "crop").0, vec![m, 4]);
    // The network's crop (scripts/check_samples.py checks each cell against
    // the documented formula).
    let (rgb_shape, rgb) = npz_array(&out, "rgb");
    assert_eq!(rgb_shape, vec![m, 3, 64, 64]);
    assert!(rgb.iter().any(|&v| v > 0.0) && rgb.iter().all(|&v| v <= 255.0));
    let (shape, cells) = npz_array(&out, "crop_choose");
    assert_eq!(shape, vec![m, 64]);
    assert!(cells.iter().all(|&c| (0.0..4096.0).contains(&c)));
    let (_, r) = npz_array(&out, "R");
    let (_, t) = npz_array(&out, "t");
    let (kp_shape, kp) = npz_array(&out, "keypoints");
    assert_eq!(kp_shape, vec![6, 9, 3]);
    let (_, obj_index) = npz_array(&out, "obj_index");
    for i in 0..m as usize {
        let rot = nalgebra::Matrix3::from_row_slice(&r[9 * i..9 * i + 9]);
        let tr = Vector3::new(t[3 * i], t[3 * i + 1], t[3 * i + 2]);
        let o = obj_index[i] as usize;
        for p in 0..64 {
            let q = 3 * (i * 64 + p);
            let point = Vector3::new(points[q], points[q + 1], points[q + 2]);
            for k in 0..9 {
                let c = 3 * (o * 9 + k);
                let keypoint = rot * Vector3::new(kp[c], kp[c + 1], kp[c + 2]) + tr;
                let d = 3 * ((i * 64 + p) * 9 + k);
                let v = Vector3::new(dirs[d], dirs[d + 1], dirs[d + 2]);
                assert!((v.norm() - 1.0).abs() < 1e-5, "unit length");
                let to_keypoint = (keypoint - point).normalize();
                assert!(
                    v.dot(&to_keypoint) > 1.0 - 1e-5,
                    "points from p to the keypoint"
                );
            }
        }
    }
    // numpy reads it with the same shapes (where the project's Python environment exists).
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    if python.is_file() {
        let status = std::process::Command::new(&python)
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/check_samples.py"))
            .arg(&out)
            .status()
            .unwrap();
        assert!(status.success(), "scripts/check_samples.py failed");
    } else if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI needs .venv (bash scripts/setup_python.sh) to check the .npz with numpy");
    }
}

#[test]
fn empty_masks_and_missing_depth_are_recorded_failures_and_faceless_models_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("synth");
    common::copy_tree(synth(), &root);
    // Empty the first visible mask, and remove the depth under the second.
    let scene = root.join("test/000001");
    posebench::image_io::write_mask_png(
        &scene.join("mask_visib/000000_000000.png"),
        640,
        480,
        &vec![false; 640 * 480],
    )
    .unwrap();
    let mask =
        posebench::image_io::read_mask_png(&scene.join("mask_visib/000001_000000.png"), None)
            .unwrap();
    let mut depth =
        posebench::image_io::read_depth_image(&scene.join("depth/000001.png"), 1.0, None).unwrap();
    for (d, m) in depth.iter_mut().zip(&mask) {
        if *m {
            *d = 0.0;
        }
    }
    posebench::image_io::write_png_u16(
        &scene.join("depth/000001.png"),
        640,
        480,
        depth.iter().map(|&d| d as u16).collect(),
    )
    .unwrap();
    let out = tmp.path().join("s.npz");
    on_dataset(&["prepare-data", "samples"], &root, &out).success();
    let manifest: Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("s.json")).unwrap()).unwrap();
    let reasons: Vec<&str> = manifest["failures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["reason"].as_str().unwrap())
        .collect();
    assert_eq!(
        reasons,
        vec!["empty visible mask", "no depth inside the visible mask"]
    );

    // A model without faces cannot be rendered for VSD: a clear error.
    let mut mesh = load_mesh(&root.join("models_eval/obj_000001.ply")).unwrap();
    mesh.faces.clear();
    std::fs::write(
        root.join("models_eval/obj_000001.ply"),
        posebench::mesh::encode_ply(&mesh).unwrap(),
    )
    .unwrap();
    let csv = tmp.path().join("gt.csv");
    let dataset = open_dataset(&root, None).unwrap();
    let mut file = std::fs::File::create(&csv).unwrap();
    posebench::estimates::write_bop_results(&mut file, &ground_truth_estimates(&dataset)).unwrap();
    run_eval(&root, &csv, &tmp.path().join("run"))
        .code(2)
        .stderr(predicates::str::contains(
            "obj_000001.ply: mesh has no faces",
        ));
    assert!(!tmp.path().join("run").exists());
}
