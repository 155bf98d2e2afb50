//! The reference protocols by name. Each of `densefusion`, `pvn3d` and
//! `pvnet` gives exactly the per-object ADD(-S) counts of an independent
//! numpy transcription of its reference's loop
//! (`scripts/reference_protocols.py`), on MegaPose's LM-O estimates and on an
//! oracle run on the synthetic dataset in the `Linemod_preprocessed` layout
//! (with DenseFusion's `segnet_results` masks, one of them missing); the miss
//! rules have known answers; the target sets are the ones asked for.

use crate::common::{self, json};

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use serde_json::Value;

fn posebench() -> Command {
    Command::cargo_bin("posebench").unwrap()
}

/// The run-eval command on `dataset` with `backend` and `args` into `out`.
fn run_eval_command(dataset: &Path, backend: &str, out: &Path, args: &[&str]) -> Command {
    let mut command = posebench();
    command
        .arg("run-eval")
        .arg("--dataset")
        .arg(dataset)
        .arg(format!("--backend={backend}"))
        .arg("--out")
        .arg(out)
        .args(args);
    command
}

/// Runs run-eval (as [`run_eval_command`]); returns its summary.json.
fn run_eval(dataset: &Path, backend: &str, out: &Path, args: &[&str]) -> Value {
    run_eval_command(dataset, backend, out, args)
        .assert()
        .success();
    json(&out.join("summary.json"))
}

/// Runs run-eval (as [`run_eval_command`]), expects exit 2 without a
/// panic, and returns its stderr.
fn run_eval_fails(dataset: &Path, backend: &str, out: &Path, args: &[&str]) -> String {
    let assert = run_eval_command(dataset, backend, out, args)
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// The transcription's counts of `protocol` on the run `run` of `estimates`.
fn reference_counts(
    python: &Path,
    protocol: &str,
    dataset: &Path,
    estimates: &Path,
    run: &Path,
) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/reference_protocols.py");
    let output = std::process::Command::new(python)
        .arg(script)
        .args(["--protocol", protocol, "--dataset"])
        .arg(dataset)
        .arg("--estimates")
        .arg(estimates)
        .arg("--run")
        .arg(run)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

/// Every object's successes, denominator and misses in posebench's summary
/// equal the transcription's.
fn assert_same_counts(protocol: &str, summary: &Value, reference: &Value) {
    let reference = reference.as_object().unwrap();
    assert!(!reference.is_empty());
    let mut successes = 0;
    for (obj, counts) in reference {
        let counted = counts["counted"].as_u64().unwrap();
        assert_eq!(
            summary["per_object_targets"][obj].as_u64(),
            Some(counted),
            "{protocol} object {obj}: denominator"
        );
        assert_eq!(
            summary["per_object_missed"][obj].as_u64(),
            Some(counts["lost"].as_u64().unwrap()),
            "{protocol} object {obj}: misses"
        );
        let recall = summary["ad"]["per_object"][obj].as_f64().unwrap();
        let hits = counts["successes"].as_u64().unwrap();
        assert!(
            (recall * counted as f64 - hits as f64).abs() < 1e-9,
            "{protocol} object {obj}: posebench {recall} of {counted}, the transcription {hits}"
        );
        successes += hits;
        // PVNet's 2D projection and 5 cm 5 degree metrics on the same points.
        for (criterion, key) in [("proj", "proj_successes"), ("rete", "rete_successes")] {
            if let Some(hits) = counts.get(key) {
                let recall = summary[criterion]["per_object"][obj].as_f64().unwrap();
                assert!(
                    (recall * counted as f64 - hits.as_f64().unwrap()).abs() < 1e-9,
                    "{protocol} object {obj} {criterion}: posebench {recall} of {counted}, the transcription {hits}"
                );
            }
        }
    }
    assert_eq!(summary["ad"]["true_positives"].as_u64(), Some(successes));
}

#[test]
fn each_profile_matches_its_transcription_on_megapose_lmo_estimates() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let Some(python) = common::project_python(Some("scipy")) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let lmo = shared.join("lmo");
    let csv = common::megapose_csv(&shared);
    let backend = format!("poses:{}", csv.display());
    for (protocol, targets, expected_targets) in [
        ("densefusion", None, "all"),
        ("densefusion", Some("bop19"), "bop19"),
        ("pvn3d", None, "all"),
        ("pvnet", None, "all"),
    ] {
        let out = tmp.path().join(format!("{protocol}-{expected_targets}"));
        let mut args = vec!["--protocol", protocol];
        let flag;
        if let Some(t) = targets {
            flag = format!("--targets={t}");
            args.push(&flag);
        }
        let summary = run_eval(&lmo, &backend, &out, &args);
        assert_eq!(summary["protocol_settings"]["targets"], expected_targets);
        let reference = reference_counts(&python, protocol, &lmo, &csv, &out);
        assert_same_counts(protocol, &summary, &reference);
    }
    // Every annotated frame of the LM-O scene: 1517 instances, 240 of the
    // 1445 BOP'19 targets and 312 of them without a MegaPose estimate.
    let all = json(&tmp.path().join("pvn3d-all/summary.json"));
    assert_eq!(all["targets"], 1517);
    assert_eq!(all["missed"], 312);
    let bop19 = json(&tmp.path().join("densefusion-bop19/summary.json"));
    assert_eq!(bop19["missed"], 240);
    assert_eq!(bop19["left_out"], 240);
    assert_eq!(bop19["targets"], 1445 - 240);
}

/// Writes an ASCII PLY (vertices and faces) of `mesh` to `path`, as
/// `Linemod_preprocessed` ships its models.
fn write_ascii_ply(mesh: &posebench::mesh::Mesh, path: &Path) {
    let mut text = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\n\
         property float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.faces.len()
    );
    for v in &mesh.vertices {
        let _ = writeln!(text, "{} {} {}", v.x, v.y, v.z);
    }
    for f in &mesh.faces {
        let _ = writeln!(text, "3 {} {} {}", f[0], f[1], f[2]);
    }
    std::fs::write(path, text).unwrap();
}

/// Writes scene 1 of the synthetic dataset `synth` (one object per image)
/// as `Linemod_preprocessed` under `dir`, every frame a test frame of its
/// object, and DenseFusion's `segnet_results` from the visible masks
/// (8-bit, 255 = the object). Returns the dataset and the segnet folder.
fn write_linemod_preprocessed(synth: &Path, dir: &Path) -> (PathBuf, PathBuf) {
    let root = dir.join("Linemod_preprocessed");
    let segnet = dir.join("segnet_results");
    std::fs::create_dir_all(root.join("models")).unwrap();
    let info = json(&synth.join("models/models_info.json"));
    for id in info.as_object().unwrap().keys() {
        let id: u32 = id.parse().unwrap();
        let mesh =
            posebench::mesh::load_mesh(&synth.join(format!("models/obj_{id:06}.ply"))).unwrap();
        write_ascii_ply(&mesh, &root.join(format!("models/obj_{id:02}.ply")));
    }
    std::fs::write(
        root.join("models/models_info.yml"),
        common::models_info_yml(&info),
    )
    .unwrap();
    let scene = synth.join("test/000001");
    let gt = json(&scene.join("scene_gt.json"));
    let cameras = json(&scene.join("scene_camera.json"));
    let mut images: Vec<(u32, &Value)> = gt
        .as_object()
        .unwrap()
        .iter()
        .map(|(im, g)| (im.parse().unwrap(), g))
        .collect();
    images.sort_by_key(|(im, _)| *im);
    for (im, instances) in images {
        let g = &instances[0];
        let obj = g["obj_id"].as_u64().unwrap();
        let folder = root.join(format!("data/{obj:02}"));
        for sub in ["rgb", "depth", "mask"] {
            std::fs::create_dir_all(folder.join(sub)).unwrap();
        }
        let name = format!("{im:04}.png");
        std::fs::copy(
            scene.join(format!("rgb/{im:06}.png")),
            folder.join("rgb").join(&name),
        )
        .unwrap();
        std::fs::copy(
            scene.join(format!("depth/{im:06}.png")),
            folder.join("depth").join(&name),
        )
        .unwrap();
        let mask = scene.join(format!("mask_visib/{im:06}_000000.png"));
        std::fs::copy(&mask, folder.join("mask").join(&name)).unwrap();
        let label = image::open(&mask).unwrap().to_luma8();
        let label = image::GrayImage::from_fn(label.width(), label.height(), |x, y| {
            image::Luma([if label.get_pixel(x, y)[0] > 0 { 255 } else { 0 }])
        });
        let labels = segnet.join(format!("{obj:02}_label"));
        std::fs::create_dir_all(&labels).unwrap();
        label
            .save(labels.join(format!("{im:04}_label.png")))
            .unwrap();
        let append = |file: &str, text: String| {
            use std::io::Write;
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(folder.join(file))
                .unwrap();
            f.write_all(text.as_bytes()).unwrap();
        };
        append("test.txt", format!("{im:04}\n"));
        append(
            "gt.yml",
            format!(
                "{im}:\n- cam_R_m2c: {}\n  cam_t_m2c: {}\n  obj_bb: [0, 0, 10, 10]\n  obj_id: {obj}\n",
                common::json_list(&g["cam_R_m2c"]),
                common::json_list(&g["cam_t_m2c"])
            ),
        );
        let cam = &cameras[im.to_string()];
        append(
            "info.yml",
            format!(
                "{im}:\n  cam_K: {}\n  depth_scale: {}\n",
                common::json_list(&cam["cam_K"]),
                cam["depth_scale"]
            ),
        );
    }
    (root, segnet)
}

#[test]
fn each_profile_matches_its_transcription_on_an_oracle_run_in_the_linemod_preprocessed_layout() {
    let Some(python) = common::project_python(Some("scipy")) else {
        return;
    };
    let (_synth_dir, synth) = common::generate_synth(&["--images", "24"]);
    let tmp = tempfile::tempdir().unwrap();
    let (root, segnet) = write_linemod_preprocessed(&synth, tmp.path());
    // A lost detection: DenseFusion's segmentation found nothing in frame 0.
    let lost = segnet.join("01_label/0000_label.png");
    std::fs::remove_file(&lost).unwrap();
    let segnet_arg = format!("--masks={}", segnet.display());
    for protocol in ["densefusion", "pvn3d", "pvnet"] {
        let out = tmp.path().join(protocol);
        let summary = run_eval(
            &root,
            "oracle:sigma_deg=25,outliers=0.3,seed=4",
            &out,
            &["--protocol", protocol, &segnet_arg, "--omit-times"],
        );
        assert_eq!(summary["protocol_settings"]["targets"], "classic");
        assert_eq!(
            summary["missed"], 1,
            "{protocol}: the frame without a label"
        );
        let reference = reference_counts(&python, protocol, &root, &out.join("poses.csv"), &out);
        assert_same_counts(protocol, &summary, &reference);
        let ad = summary["ad"]["per_object"].as_object().unwrap();
        assert!(
            ad.values().any(|v| v.as_f64().unwrap() < 1.0),
            "{protocol}: the noise must make some poses wrong for the counts to say much"
        );
        let masks = summary["pipeline"]["masks"].as_str().unwrap();
        assert!(masks.contains("segnet_results"), "{masks}");
    }
    let df = json(&tmp.path().join("densefusion/summary.json"));
    assert_eq!(df["left_out"], 1);
}

/// Writes 10 targets of object 1 (ape) of LM-O scene 2 and a results file
/// with 6 correct estimates (the ground truth), 2 wrong ones (a metre away)
/// and 2 targets without one.
fn ten_targets(shared: &Path, dir: &Path) -> (PathBuf, PathBuf) {
    let gt = json(&shared.join("lmo/test/000002/scene_gt.json"));
    let mut images: Vec<(u32, Value)> = gt
        .as_object()
        .unwrap()
        .iter()
        .filter_map(|(im, list)| {
            let ape = list.as_array().unwrap().iter().find(|g| g["obj_id"] == 1)?;
            Some((im.parse().unwrap(), ape.clone()))
        })
        .collect();
    images.sort_by_key(|(im, _)| *im);
    images.truncate(10);
    let targets: Vec<Value> = images
        .iter()
        .map(
            |(im, _)| serde_json::json!({"scene_id": 2, "im_id": im, "obj_id": 1, "inst_count": 1}),
        )
        .collect();
    let targets_path = dir.join("ten_targets.json");
    std::fs::write(&targets_path, serde_json::to_vec(&targets).unwrap()).unwrap();
    let mut csv = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    for (i, (im, g)) in images.iter().enumerate().take(8) {
        let r: Vec<String> = g["cam_R_m2c"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.to_string())
            .collect();
        let mut t: Vec<f64> = g["cam_t_m2c"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        if i >= 6 {
            t[2] += 1000.0;
        }
        let t: Vec<String> = t.iter().map(f64::to_string).collect();
        let _ = writeln!(csv, "2,{im},1,1,{},{},-1", r.join(" "), t.join(" "));
    }
    let results = dir.join("results.csv");
    std::fs::write(&results, csv).unwrap();
    (targets_path, results)
}

#[test]
fn miss_rules_have_known_answers() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (targets, results) = ten_targets(&shared, tmp.path());
    let lmo = shared.join("lmo");
    let backend = format!("poses:{}", results.display());
    let targets_arg = format!("--targets={}", targets.display());
    for (protocol, misses, accuracy, denominator) in [
        ("densefusion", None, 0.75, 8),
        ("densefusion", Some("count"), 0.6, 10),
        ("bop", None, 0.6, 10),
        ("bop", Some("left-out"), 0.75, 8),
        ("pvn3d", None, 0.6, 10),
        ("pvnet", None, 0.6, 10),
    ] {
        let out = tmp
            .path()
            .join(format!("{protocol}-{}", misses.unwrap_or("default")));
        let mut args = vec!["--protocol", protocol, &targets_arg];
        let flag;
        if let Some(m) = misses {
            flag = format!("--misses={m}");
            args.push(&flag);
        }
        let summary = run_eval(&lmo, &backend, &out, &args);
        let what = format!("{protocol} {misses:?}");
        assert_eq!(summary["ad"]["per_object"]["1"], accuracy, "{what}");
        assert_eq!(summary["targets"], denominator, "{what}");
        assert_eq!(summary["missed"], 2, "{what}: the summary keeps the misses");
        assert_eq!(
            summary["protocol_settings"]["targets"], "file ten_targets.json",
            "{what}"
        );
    }
    // PVN3D scores the identity pose for the 2 misses: rows without a score.
    let errors = std::fs::read_to_string(tmp.path().join("pvn3d-default/errors.csv")).unwrap();
    let substitutes = errors
        .lines()
        .filter(|l| l.split(',').nth(4) == Some(""))
        .count();
    assert_eq!(substitutes, 2, "{errors}");
    let df = json(&tmp.path().join("densefusion-default/summary.json"));
    assert_eq!(df["protocol_settings"]["misses"], "left-out");
    assert!(
        df["protocol_settings"]["misses_rule"]
            .as_str()
            .unwrap()
            .contains("left out of the denominator")
    );
}

#[test]
fn target_sets_the_layout_lacks_are_refused_or_noted() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let lmo = shared.join("lmo");
    let backend = format!("poses:{}", common::megapose_csv(&shared).display());
    // Asked for: the classic split is not in a BOP dataset.
    let stderr = run_eval_fails(
        &lmo,
        &backend,
        &tmp.path().join("classic"),
        &["--targets=classic"],
    );
    assert!(
        stderr.contains("--targets classic") && stderr.contains("Linemod_preprocessed"),
        "{stderr}"
    );
    // A profile's default that the layout lacks falls back, with a note.
    let (lp_dir, lp) = {
        let (_synth_dir, synth) = common::generate_synth(&["--images", "6"]);
        let dir = tempfile::tempdir().unwrap();
        let (root, _) = write_linemod_preprocessed(&synth, dir.path());
        (dir, root)
    };
    let _keep = lp_dir;
    let out = tmp.path().join("bop-on-lp");
    let gt = tmp.path().join("gt.csv");
    std::fs::write(&gt, "scene_id,im_id,obj_id,score,R,t,time\n").unwrap();
    let summary = run_eval(&lp, &format!("poses:{}", gt.display()), &out, &[]);
    assert_eq!(summary["protocol_settings"]["targets"], "classic");
    let note = summary["protocol_settings"]["targets_note"]
        .as_str()
        .unwrap();
    assert!(
        note.contains(
            "bop scores the BOP'19 targets (bop19), which this linemod_preprocessed dataset lacks"
        ),
        "{note}"
    );
}

#[test]
fn pvnet_scores_with_meshes_in_pvnets_layout_when_given() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let lmo = shared.join("lmo");
    // The dataset's own meshes written as PVNet ships its own: NAME/NAME.ply, metres.
    let meshes = tmp.path().join("pvnet-meshes");
    for (id, name) in [
        (1, "ape"),
        (5, "can"),
        (6, "cat"),
        (8, "driller"),
        (9, "duck"),
        (10, "eggbox"),
        (11, "glue"),
        (12, "holepuncher"),
    ] {
        let mut mesh =
            posebench::mesh::load_mesh(&lmo.join(format!("models/obj_{id:06}.ply"))).unwrap();
        for v in &mut mesh.vertices {
            *v /= 1000.0;
        }
        std::fs::create_dir_all(meshes.join(name)).unwrap();
        write_ascii_ply(&mesh, &meshes.join(name).join(format!("{name}.ply")));
    }
    let backend = format!("poses:{}", common::megapose_csv(&shared).display());
    let own = run_eval(
        &lmo,
        &backend,
        &tmp.path().join("own"),
        &["--protocol=pvnet"],
    );
    let models = format!("--models={}", meshes.display());
    let given = run_eval(
        &lmo,
        &backend,
        &tmp.path().join("given"),
        &["--protocol=pvnet", &models],
    );
    for criterion in ["ad", "proj", "rete"] {
        let (a, b) = (
            &own[criterion]["per_object"],
            &given[criterion]["per_object"],
        );
        for (obj, value) in a.as_object().unwrap() {
            let other = b[obj].as_f64().unwrap();
            assert!(
                (value.as_f64().unwrap() - other).abs() < 1e-9,
                "{criterion} object {obj}"
            );
        }
    }
    assert!(
        given["protocol_settings"]["model_set"]
            .as_str()
            .unwrap()
            .contains("PVNet's layout")
    );
    std::fs::remove_file(meshes.join("glue/glue.ply")).unwrap();
    let stderr = run_eval_fails(
        &lmo,
        &backend,
        &tmp.path().join("missing"),
        &["--protocol=pvnet", &models],
    );
    assert!(stderr.contains("glue.ply"), "{stderr}");
}
