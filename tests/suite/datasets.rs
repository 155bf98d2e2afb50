//! Datasets beyond LINEMOD: the catalogue's kinds and a BOP folder of no
//! known name, read with the symmetric objects its models info records.

use std::path::Path;

use posebench::dataset::{DatasetKind, open_dataset};
use posebench::protocol::Protocol;

use crate::common;

/// Runs `run-eval` on the poses of `csv` with `extra`, which must refuse
/// it as bad input (exit code 2, nothing written); its stderr.
fn refused_run_eval(dataset: &Path, csv: &Path, extra: &[&str], tmp: &Path) -> String {
    let out = tmp.join("refused");
    let output = assert_cmd::Command::cargo_bin("posebench")
        .unwrap()
        .arg("run-eval")
        .arg("--dataset")
        .arg(dataset)
        .arg(format!("--backend=poses:{}", csv.display()))
        .args(extra)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(!out.exists(), "a refused run writes nothing");
    String::from_utf8(output.stderr).unwrap()
}

/// A copy of the shared LM-O data under another folder name.
fn renamed_lmo(shared: &Path, tmp: &Path, name: &str) -> std::path::PathBuf {
    let root = tmp.join(name);
    common::copy_tree(&shared.join("lmo"), &root);
    root
}

#[test]
fn a_folder_of_no_known_name_takes_its_symmetric_objects_from_models_info() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = renamed_lmo(&shared, tmp.path(), "scans");
    let dataset = open_dataset(&root, None).unwrap();
    assert_eq!(dataset.kind, DatasetKind::CUSTOM);
    // LM-O's models_eval records discrete symmetries for eggbox and glue
    // only: the toolkit's own list for lmo.
    assert_eq!(dataset.symmetric_object_ids(), [10, 11].into());
    assert!(dataset.symmetric_objects_source().contains("models_info"));

    // Scored alike to the lmo folder: the same errors and scores.
    let csv = common::megapose_csv(&shared);
    let (custom_out, lmo_out) = (tmp.path().join("custom"), tmp.path().join("lmo-run"));
    common::run_eval_poses(&root, &csv, &custom_out, &[]);
    common::run_eval_poses(&shared.join("lmo"), &csv, &lmo_out, &[]);
    assert_eq!(
        std::fs::read(custom_out.join("errors.csv")).unwrap(),
        std::fs::read(lmo_out.join("errors.csv")).unwrap()
    );
    let (custom, lmo) = (
        common::json(&custom_out.join("summary.json")),
        common::json(&lmo_out.join("summary.json")),
    );
    assert_eq!(custom["dataset"]["kind"], "custom");
    assert!(
        custom["dataset"]["bop_symmetric_objects"]
            .as_str()
            .unwrap()
            .contains("models_eval/models_info.json")
    );
    assert!(
        lmo["dataset"]["bop_symmetric_objects"]
            .as_str()
            .unwrap()
            .contains("list for lmo")
    );
    assert_eq!(custom["bop19"], lmo["bop19"]);
    assert_eq!(custom["criteria"], lmo["criteria"]);

    // Without symmetries recorded, no object is symmetric: eggbox and glue
    // are scored with ADD, and MSSD has no symmetry to use.
    let info_path = root.join("models_eval/models_info.json");
    let mut info = common::json(&info_path);
    for record in info.as_object_mut().unwrap().values_mut() {
        record
            .as_object_mut()
            .unwrap()
            .remove("symmetries_discrete");
    }
    std::fs::write(&info_path, serde_json::to_vec(&info).unwrap()).unwrap();
    let plain = open_dataset(&root, None).unwrap();
    assert!(plain.symmetric_object_ids().is_empty());
    let settings = Protocol::BOP.settings(&plain, 0);
    assert!(settings.symmetric_object_ids.is_empty());
    let plain_out = tmp.path().join("plain");
    common::run_eval_poses(&root, &csv, &plain_out, &[]);
    let plain = common::json(&plain_out.join("summary.json"));
    assert_eq!(
        plain["protocol_settings"]["symmetric_object_ids"],
        serde_json::json!([])
    );
    let ar = |s: &serde_json::Value| s["bop19"]["ar_mssd"].as_f64().unwrap();
    assert!(ar(&plain) < ar(&lmo), "{} vs {}", ar(&plain), ar(&lmo));
}

#[test]
fn a_named_kind_overrides_the_folder_name_and_classic_protocols_stay_on_linemod() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = renamed_lmo(&shared, tmp.path(), "scans");
    let dataset = open_dataset(&root, Some(DatasetKind::LMO)).unwrap();
    assert_eq!(dataset.kind, DatasetKind::LMO);
    assert_eq!(
        dataset.symmetric_objects_source(),
        "the BOP toolkit's list for lmo (dataset_params.py)"
    );
    assert!(
        Protocol::parse("densefusion")
            .unwrap()
            .check_dataset(DatasetKind::CUSTOM)
            .is_err()
    );
    assert!(Protocol::BOP.check_dataset(DatasetKind::CUSTOM).is_ok());
    // A tless folder is read from test_primesense/ with camera_primesense.json.
    let tless = tmp.path().join("tless");
    common::copy_tree(&shared.join("lmo"), &tless);
    let err = open_dataset(&tless, None).unwrap_err().to_string();
    assert!(err.contains("test_primesense"), "{err}");
    std::fs::rename(tless.join("test"), tless.join("test_primesense")).unwrap();
    let read = open_dataset(&tless, None).unwrap();
    assert_eq!(read.kind.name(), "tless");
    assert_eq!(read.symmetric_object_ids(), (1..=30).collect());
    // The LM-O camera.json is not T-LESS's camera file: the catalogue's size.
    let image = read.images.values().next().unwrap();
    assert_eq!(image.size(), (720, 540));
}

/// The hash of a dataset folder's files as `scripts/style_fixtures.sh`
/// writes it: every file but `posebench.json`, by relative path.
fn dataset_hash(root: &Path) -> String {
    use sha2::Digest;
    fn files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                files(&path, out);
            } else {
                out.push(path);
            }
        }
    }
    let mut all = Vec::new();
    files(root, &mut all);
    let mut relative: Vec<String> = all
        .iter()
        .map(|p| p.strip_prefix(root).unwrap().to_str().unwrap().to_string())
        .filter(|r| r != "posebench.json")
        .collect();
    relative.sort();
    let mut hash = sha2::Sha256::new();
    for r in relative {
        hash.update(r.as_bytes());
        hash.update([0]);
        hash.update(std::fs::read(root.join(&r)).unwrap());
    }
    hash.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn synthetic_tless_and_ycbv_styles_score_as_the_official_toolkit() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/styles");
    for style in ["tless", "ycbv"] {
        let fixture = fixtures.join(style);
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join(style);
        common::synth(&root, style, 3, 6);
        let expected = std::fs::read_to_string(fixture.join("dataset.sha256")).unwrap();
        assert_eq!(
            dataset_hash(&root),
            expected.trim(),
            "{style}: the synthetic dataset's files changed; if on purpose, run \
             bash scripts/style_fixtures.sh to score the new files with the official toolkit"
        );
        let csv = fixture.join(format!("synth_{style}-test.csv"));
        let run = tmp.path().join("run");
        common::run_eval_poses(&root, &csv, &run, &["--bop-layout"]);
        let result = run.join(format!("synth_{style}-test"));
        let mut compared = 0;
        for dir in std::fs::read_dir(fixture.join("errors")).unwrap() {
            let dir = dir.unwrap().path();
            let name = dir.file_name().unwrap().to_str().unwrap().to_string();
            for file in std::fs::read_dir(&dir).unwrap() {
                let file = file.unwrap().path();
                let ours = result.join(&name).join(file.file_name().unwrap());
                // VSD within a pixel's share: the toolkit's OpenGL renderer
                // and posebench's differ on a pixel here and there (one of
                // the 290 VSD errors of the tless file, 1.1e-4).
                let tolerance = if name.starts_with("error=vsd") {
                    1e-3
                } else {
                    1e-9
                };
                compared += crate::bop_layout::compare_error_files(&ours, &file, tolerance, 1.0);
            }
        }
        // 5 errors and 10 VSD taus over 34 estimates.
        assert!(compared >= 15 * 34, "{style}: {compared} errors");

        // The scores to the digit; the 100 AR_VSD recalls each to the digit,
        // their mean to the last bits (the toolkit's script averages them in
        // the file system's order).
        let official = common::json(&fixture.join("scores.json"));
        let summary = common::json(&run.join("summary.json"));
        let bop19 = &summary["bop19"];
        assert_eq!(
            bop19["ar_mssd"], official["bop19_average_recall_mssd"],
            "{style}"
        );
        assert_eq!(
            bop19["ar_mspd"], official["bop19_average_recall_mspd"],
            "{style}"
        );
        let taus = bop19["vsd_taus"].as_array().unwrap();
        for (i, tau) in taus.iter().enumerate() {
            for (j, th) in bop19["vsd_thresholds"]
                .as_array()
                .unwrap()
                .iter()
                .enumerate()
            {
                let key = |v: &serde_json::Value| format!("{:.3}", v.as_f64().unwrap());
                assert_eq!(
                    bop19["vsd_recalls"][i][j],
                    official["vsd_recalls"][key(tau)][key(th)],
                    "{style}: tau {tau}, threshold {th}"
                );
            }
        }
        let ar_vsd = bop19["ar_vsd"].as_f64().unwrap();
        let theirs = official["ar_vsd"].as_f64().unwrap();
        assert!(
            (ar_vsd - theirs).abs() < 1e-15,
            "{style}: {ar_vsd} vs {theirs}"
        );
    }
}

/// PoseCNN's `VOCap` (YCB_Video_toolbox, plot_accuracy_keyframe.m),
/// transcribed: errors in metres above 0.1 set to infinity, sorted, the
/// accuracy `cumsum(ones) / n` in doubles, the finite ones kept,
/// `mrec = [0; rec; 0.1]`, `mpre = [0; prec; prec(end)]` made monotonic,
/// the area over the steps where `mrec` changes, times 10.
fn toolbox_vocap(errors_mm: &[f64]) -> f64 {
    let mut d: Vec<f64> = errors_mm
        .iter()
        .map(|e| e / 1000.0)
        .map(|e| if e > 0.1 { f64::INFINITY } else { e })
        .collect();
    d.sort_by(f64::total_cmp);
    let n = d.len() as f64;
    let accuracy: Vec<f64> = (1..=d.len()).map(|k| k as f64 / n).collect();
    let kept: Vec<usize> = (0..d.len()).filter(|&i| d[i].is_finite()).collect();
    if kept.is_empty() {
        return 0.0;
    }
    let mut mrec = vec![0.0];
    mrec.extend(kept.iter().map(|&i| d[i]));
    mrec.push(0.1);
    let mut mpre = vec![0.0];
    mpre.extend(kept.iter().map(|&i| accuracy[i]));
    mpre.push(*mpre.last().unwrap());
    for i in 1..mpre.len() {
        mpre[i] = mpre[i].max(mpre[i - 1]);
    }
    let mut ap = 0.0;
    for i in 1..mrec.len() {
        if mrec[i] != mrec[i - 1] {
            ap += (mrec[i] - mrec[i - 1]) * mpre[i];
        }
    }
    ap * 10.0
}

#[test]
fn the_posecnn_protocol_scores_ycb_video_by_the_toolbox_rule() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/styles/ycbv");
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ycbv");
    common::synth(&root, "ycbv", 3, 6);
    let csv = fixture.join("synth_ycbv-test.csv");
    let (posecnn, bop) = (tmp.path().join("posecnn"), tmp.path().join("bop"));
    common::run_eval_poses(&root, &csv, &posecnn, &["--protocol", "posecnn"]);
    common::run_eval_poses(&root, &csv, &bop, &[]);
    let summary = common::json(&posecnn.join("summary.json"));
    let settings = &summary["protocol_settings"];
    // PoseCNN's five symmetric objects, not BOP's eight.
    assert_eq!(
        settings["symmetric_object_ids"],
        serde_json::json!([13, 16, 19, 20, 21])
    );
    assert!(
        settings["auc_accuracy"]
            .as_str()
            .unwrap()
            .contains("float64")
    );
    let bop_summary = common::json(&bop.join("summary.json"));
    assert_eq!(
        bop_summary["protocol_settings"]["symmetric_object_ids"],
        serde_json::json!([1, 13, 14, 16, 18, 19, 20, 21])
    );
    assert!(
        bop_summary["protocol_settings"]["auc_accuracy"]
            .as_str()
            .unwrap()
            .contains("float32")
    );

    // The AUCs and ADD-S < 2 cm, per object and over all targets, against
    // the transcription, from each target's matched error (a miss is
    // infinite: beyond the curve).
    let targets = std::fs::read_to_string(posecnn.join("targets.csv")).unwrap();
    let mut lines = targets.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (obj, adi, ad, two_cm) = (
        column("obj_id"),
        column("auc_adi"),
        column("auc_ad"),
        column("adi_2cm"),
    );
    let mut per_object: std::collections::BTreeMap<u32, Vec<(f64, f64, f64)>> = Default::default();
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let number = |i: usize| cells[i].parse::<f64>().unwrap();
        per_object
            .entry(cells[obj].parse().unwrap())
            .or_default()
            .push((number(adi), number(ad), number(two_cm)));
    }
    let all: Vec<(f64, f64, f64)> = per_object.values().flatten().copied().collect();
    assert!(
        all.iter().any(|t| t.0.is_infinite()),
        "a miss among the targets"
    );
    for (criterion, pick) in [("auc_adi", 0), ("auc_ad", 1)] {
        let errors = |rows: &[(f64, f64, f64)]| -> Vec<f64> {
            rows.iter()
                .map(|t| if pick == 0 { t.0 } else { t.1 })
                .collect()
        };
        let score = &summary[criterion];
        let overall = score["overall"].as_f64().unwrap();
        assert!(
            (overall - toolbox_vocap(&errors(&all))).abs() < 1e-12,
            "{criterion}"
        );
        for (id, rows) in &per_object {
            let ours = score["per_object"][id.to_string()].as_f64().unwrap();
            assert!(
                (ours - toolbox_vocap(&errors(rows))).abs() < 1e-12,
                "{criterion} {id}"
            );
        }
    }
    // ADD-S < 2 cm is the share of targets whose matched ADD-S is under 20 mm.
    let below = all.iter().filter(|t| t.0 < 20.0).count() as f64 / all.len() as f64;
    assert!((summary["adi_2cm"]["overall"].as_f64().unwrap() - below).abs() < 1e-12);
    assert!(all.iter().all(|t| t.2 == f64::from(u8::from(t.0 < 20.0))));

    // The master chef can (1) is symmetric for BOP, not for PoseCNN: its
    // ADD(-S) is ADD-S under bop and ADD under posecnn; the wood block (16)
    // is symmetric for both.
    let columns = |run: &Path, id: &str| -> Vec<(String, String)> {
        std::fs::read_to_string(run.join("targets.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .filter(|l| l.split(',').nth(obj) == Some(id))
            .map(|l| {
                let cells: Vec<&str> = l.split(',').collect();
                (cells[ad].to_string(), cells[adi].to_string())
            })
            .collect()
    };
    let same = |rows: &[(String, String)]| rows.iter().all(|(a, b)| a == b);
    assert!(!same(&columns(&posecnn, "1")));
    assert!(same(&columns(&bop, "1")));
    assert!(same(&columns(&posecnn, "16")) && same(&columns(&bop, "16")));

    // PoseCNN's protocol is YCB-Video's.
    let tless = tmp.path().join("tless");
    common::synth(&tless, "tless", 0, 1);
    let stderr = refused_run_eval(&tless, &csv, &["--protocol", "posecnn"], tmp.path());
    assert!(
        stderr.contains("is defined on ycbv, not on tless"),
        "{stderr}"
    );
}

#[test]
fn the_keyframe_set_is_read_from_keyframe_txt_and_scored_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ycbv");
    common::synth(&root, "ycbv", 3, 4);
    let keyframes = tmp.path().join("keyframe.txt");
    let frames: Vec<String> = [48, 49]
        .iter()
        .flat_map(|v| (0..4).map(move |f| format!("{v:04}/{f:06}")))
        .collect();
    std::fs::write(&keyframes, frames.join("\n") + "\n").unwrap();
    let csv = tmp.path().join("gt_ycbv-test.csv");
    let mut rows = vec!["scene_id,im_id,obj_id,score,R,t,time".to_string()];
    let mut instances = 0;
    for scene in [48, 49] {
        let gt = common::json(&root.join(format!("test/{scene:06}/scene_gt.json")));
        for (im, list) in gt.as_object().unwrap() {
            for g in list.as_array().unwrap() {
                let join = |k: &str| {
                    g[k].as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.to_string())
                        .collect::<Vec<_>>()
                        .join(" ")
                };
                rows.push(format!(
                    "{scene},{im},{},1,{},{},0.1",
                    g["obj_id"],
                    join("cam_R_m2c"),
                    join("cam_t_m2c")
                ));
                instances += 1;
            }
        }
    }
    std::fs::write(&csv, rows.join("\n") + "\n").unwrap();
    let run = tmp.path().join("run");
    let targets = format!("--targets=keyframes:{}", keyframes.display());
    common::run_eval_poses(&root, &csv, &run, &["--protocol", "posecnn", &targets]);
    let summary = common::json(&run.join("summary.json"));
    assert_eq!(summary["protocol_settings"]["targets"], "keyframes");
    // Every annotated instance of the 8 frames, even those under 10 %
    // visible (the BOP'19 set leaves them out); the ground truth scores 1.
    assert_eq!(summary["targets"].as_u64().unwrap(), instances);
    assert_eq!(summary["auc_adi"]["overall"], 1.0);
    assert_eq!(summary["adi_2cm"]["overall"], 1.0);

    // A frame the dataset lacks, and a line that is no frame.
    for (text, needle) in [
        (
            "0048/000000\n0050/000001\n",
            "the dataset has 1 of them (the first missing: scene 50",
        ),
        ("0048/000000\n48-1\n", "line 2: '48-1' is not VIDEO/FRAME"),
    ] {
        std::fs::write(&keyframes, text).unwrap();
        let stderr = refused_run_eval(
            &root,
            &csv,
            &["--protocol", "posecnn", &targets],
            tmp.path(),
        );
        assert!(
            stderr.contains("keyframe.txt") && stderr.contains(needle),
            "{stderr}"
        );
    }
}

#[test]
fn the_method_runs_on_the_tless_and_ycbv_styles() {
    for style in ["tless", "ycbv"] {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join(style);
        common::synth(&root, style, 5, 3);
        let run = tmp.path().join("run");
        assert_cmd::Command::cargo_bin("posebench")
            .unwrap()
            .arg("run-eval")
            .arg("--dataset")
            .arg(&root)
            .args(["--backend", "oracle", "--out"])
            .arg(&run)
            .assert()
            .success();
        let summary = common::json(&run.join("summary.json"));
        assert_eq!(summary["dataset"]["kind"], style);
        // Noise-free ground-truth directions: every pose right.
        assert_eq!(summary["ad"]["overall"], 1.0, "{style}");
        assert_eq!(summary["bop19"]["ar_mssd"], 1.0, "{style}");
        // Keypoints on every model of the dataset (a model per object id).
        let keypoints = tmp.path().join("keypoints.json");
        assert_cmd::Command::cargo_bin("posebench")
            .unwrap()
            .args(["prepare-data", "keypoints", "--dataset"])
            .arg(&root)
            .arg("--out")
            .arg(&keypoints)
            .assert()
            .success();
        let expected = if style == "tless" { 30 } else { 21 };
        let count = common::json(&keypoints)["objects"]
            .as_object()
            .unwrap()
            .len();
        assert_eq!(count, expected, "{style}");
    }
}

/// Moves `from` to `to` inside `dir`.
fn rename(dir: &Path, from: &str, to: &str) {
    std::fs::rename(dir.join(from), dir.join(to)).unwrap();
}

#[test]
fn the_multi_sensor_and_grey_tiff_layouts_read_as_the_classic_one() {
    // A tless-style dataset laid out as XYZ-IBD's evaluated sensor
    // (scene_gt_xyz.json, gray_xyz/, depth_xyz/, mask_visib_xyz/) and as
    // ITODD (gray/*.tif, depth/*.tif): the same errors, VSD included.
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("tless");
    common::synth(&root, "tless", 4, 2);
    let csv = tmp.path().join("synth_tless-test.csv");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/perturbed_estimates.py");
    let made = std::process::Command::new("python3")
        .arg(&script)
        .arg(&root)
        .arg("test_primesense")
        .arg(&csv)
        .status()
        .unwrap();
    assert!(made.success());
    let reference = tmp.path().join("reference");
    common::run_eval_poses(&root, &csv, &reference, &[]);

    let xyz = tmp.path().join("xyzibd");
    common::copy_tree(&root, &xyz);
    std::fs::copy(xyz.join("camera_primesense.json"), xyz.join("camera.json")).unwrap();
    rename(&xyz, "test_primesense", "test");
    for scene in ["000001", "000002"] {
        let dir = xyz.join("test").join(scene);
        for stem in ["scene_gt", "scene_gt_info", "scene_camera"] {
            rename(&dir, &format!("{stem}.json"), &format!("{stem}_xyz.json"));
        }
        for (from, to) in [
            ("rgb", "gray_xyz"),
            ("depth", "depth_xyz"),
            ("mask_visib", "mask_visib_xyz"),
        ] {
            rename(&dir, from, to);
        }
    }
    let xyz_run = tmp.path().join("xyz-run");
    common::run_eval_poses(&xyz, &csv, &xyz_run, &["--dataset-kind", "xyzibd"]);

    let itodd = tmp.path().join("itodd");
    common::copy_tree(&root, &itodd);
    std::fs::copy(
        itodd.join("camera_primesense.json"),
        itodd.join("camera.json"),
    )
    .unwrap();
    rename(&itodd, "test_primesense", "test");
    for scene in ["000001", "000002"] {
        let dir = itodd.join("test").join(scene);
        std::fs::create_dir_all(dir.join("gray")).unwrap();
        for (folder, grey) in [("rgb", true), ("depth", false)] {
            for entry in std::fs::read_dir(dir.join(folder)).unwrap() {
                let path = entry.unwrap().path();
                let image = image::open(&path).unwrap();
                let name = path.with_extension("tif");
                let name = name.file_name().unwrap();
                if grey {
                    image.to_luma8().save(dir.join("gray").join(name)).unwrap();
                } else {
                    image
                        .to_luma16()
                        .save(dir.join("depth").join(name))
                        .unwrap();
                    std::fs::remove_file(&path).unwrap();
                }
            }
        }
        std::fs::remove_dir_all(dir.join("rgb")).unwrap();
    }
    let itodd_run = tmp.path().join("itodd-run");
    common::run_eval_poses(&itodd, &csv, &itodd_run, &["--dataset-kind", "itodd"]);

    // Every column but ADD(-S), whose symmetric objects are each
    // dataset's own.
    let errors = |run: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(run.join("errors.csv")).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let ad = header.iter().position(|h| *h == "ad_mm").unwrap();
        text.lines()
            .map(|l| {
                let mut cells: Vec<&str> = l.split(',').collect();
                cells.remove(ad);
                cells.join(",")
            })
            .collect()
    };
    assert!(errors(&reference).len() > 10);
    assert_eq!(errors(&xyz_run), errors(&reference));
    assert_eq!(errors(&itodd_run), errors(&reference));
    let ar_vsd = |run: &Path| common::json(&run.join("summary.json"))["bop19"]["ar_vsd"].clone();
    assert!(ar_vsd(&reference).is_number());
    assert_eq!(ar_vsd(&xyz_run), ar_vsd(&reference));
    assert_eq!(ar_vsd(&itodd_run), ar_vsd(&reference));
}
