//! DenseFusion's `Linemod_preprocessed` reader: a tree written from the LM-O
//! ground truth must give exactly the scores of the BOP reader on the same
//! poses, under both protocols.

use crate::common::{self, json};

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use posebench::dataset::{DatasetKind, open_dataset};
use posebench::estimates::{Estimate, read_bop_results};
use posebench::evaluation::{Evaluation, evaluate};
use posebench::progress::Silent;
use posebench::protocol::Protocol;

/// Writes `Linemod_preprocessed/` under `tmp` from the LM-O scene 2, with the
/// meshes and models info of `model_folder` (`models` or `models_eval`).
/// Each object folder holds the frames where that object is a target, and
/// every frame lists the poses of all LM-O objects, as folder 02 does.
fn write_tree(shared: &Path, tmp: &Path, model_folder: &str) -> std::path::PathBuf {
    let lmo = shared.join("lmo");
    let root = tmp.join("Linemod_preprocessed");
    std::fs::create_dir_all(root.join("models")).unwrap();
    let info = json(&lmo.join(model_folder).join("models_info.json"));
    for id in info.as_object().unwrap().keys() {
        let id: u32 = id.parse().unwrap();
        std::fs::copy(
            lmo.join(model_folder).join(format!("obj_{id:06}.ply")),
            root.join(format!("models/obj_{id:02}.ply")),
        )
        .unwrap();
    }
    std::fs::write(
        root.join("models/models_info.yml"),
        common::models_info_yml(&info),
    )
    .unwrap();

    let scene = lmo.join("test/000002");
    let gt = json(&scene.join("scene_gt.json"));
    let cameras = json(&scene.join("scene_camera.json"));
    let targets = json(&lmo.join("test_targets_bop19.json"));
    let mut frames: BTreeMap<u64, Vec<u64>> = BTreeMap::new();
    for t in targets.as_array().unwrap() {
        frames
            .entry(t["obj_id"].as_u64().unwrap())
            .or_default()
            .push(t["im_id"].as_u64().unwrap());
    }
    for (obj, ims) in frames {
        let dir = root.join(format!("data/{obj:02}"));
        std::fs::create_dir_all(&dir).unwrap();
        let (mut test, mut gt_yml, mut info_yml) = (String::new(), String::new(), String::new());
        for im in ims {
            let _ = writeln!(test, "{im:04}");
            let _ = writeln!(gt_yml, "{im}:");
            for g in gt[im.to_string()].as_array().unwrap() {
                let _ = writeln!(
                    gt_yml,
                    "- cam_R_m2c: {}\n  cam_t_m2c: {}\n  obj_bb: [0, 0, 10, 10]\n  obj_id: {}",
                    common::json_list(&g["cam_R_m2c"]),
                    common::json_list(&g["cam_t_m2c"]),
                    g["obj_id"]
                );
            }
            let cam = &cameras[im.to_string()];
            let _ = writeln!(
                info_yml,
                "{im}:\n  cam_K: {}\n  depth_scale: {}",
                common::json_list(&cam["cam_K"]),
                cam["depth_scale"]
            );
        }
        std::fs::write(dir.join("test.txt"), test).unwrap();
        std::fs::write(dir.join("gt.yml"), gt_yml).unwrap();
        std::fs::write(dir.join("info.yml"), info_yml).unwrap();
    }
    root
}

fn assert_same_scores(a: &Evaluation, b: &Evaluation) {
    assert_eq!(a.recall, b.recall);
    assert_eq!(a.ar_mssd, b.ar_mssd);
    assert_eq!(a.ar_mspd, b.ar_mspd);
    assert_eq!(a.targets, b.targets);
    assert_eq!(a.missed, b.missed);
    let errors = |ev: &Evaluation| -> BTreeMap<(u32, u32, u64), Vec<_>> {
        ev.evaluated
            .iter()
            .map(|e| {
                (
                    (e.image.im_id, e.obj_id, e.score.to_bits()),
                    e.errors.iter().map(|(_, x)| *x).collect(),
                )
            })
            .collect()
    };
    assert_eq!(errors(a), errors(b));
}

#[test]
fn both_readers_give_identical_scores_for_the_same_poses() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let csv = common::megapose_csv(&shared);
    let estimates = read_bop_results(&csv).unwrap();
    // In Linemod_preprocessed the scene is the object's folder.
    let remapped: Vec<Estimate> = estimates
        .iter()
        .map(|e| Estimate {
            image: posebench::dataset::ImageId {
                scene_id: e.obj_id,
                ..e.image
            },
            ..*e
        })
        .collect();
    let bop = open_dataset(&shared.join("lmo"), None).unwrap();
    for (protocol, model_folder) in [
        (Protocol::BOP, "models_eval"),
        (Protocol::DENSEFUSION, "models"),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let lp = open_dataset(&write_tree(&shared, tmp.path(), model_folder), None).unwrap();
        assert_eq!(lp.format, "linemod_preprocessed");
        assert_eq!(lp.kind, DatasetKind::LM);
        assert_eq!(lp.targets.len(), bop.targets.len());
        let a = evaluate(&bop, &estimates, &csv, &protocol.settings(&bop, 3), &Silent).unwrap();
        let b = evaluate(&lp, &remapped, &csv, &protocol.settings(&lp, 3), &Silent).unwrap();
        assert!(a.evaluated.len() > 1000);
        assert_same_scores(&a, &b);
    }
}

#[test]
fn the_folder_02_rule_picks_the_benchvise_pose_among_all_objects() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("Linemod_preprocessed");
    std::fs::create_dir_all(root.join("models")).unwrap();
    std::fs::create_dir_all(root.join("data/02")).unwrap();
    std::fs::write(
        root.join("models/obj_02.ply"),
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n10 0 0\n0 10 0\n",
    )
    .unwrap();
    std::fs::write(
        root.join("models/models_info.yml"),
        "2: {diameter: 14.142}\n",
    )
    .unwrap();
    std::fs::write(root.join("data/02/test.txt"), "0004\n").unwrap();
    let pose = |t: f64| {
        format!(
            "cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n  cam_t_m2c: [{t}, 0, 1000]\n  obj_bb: [0, 0, 1, 1]"
        )
    };
    std::fs::write(
        root.join("data/02/gt.yml"),
        format!(
            "4:\n- {}\n  obj_id: 1\n- {}\n  obj_id: 2\n- {}\n  obj_id: 5\n",
            pose(1.0),
            pose(2.0),
            pose(5.0)
        ),
    )
    .unwrap();
    std::fs::write(
        root.join("data/02/info.yml"),
        "4:\n  cam_K: [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0]\n  depth_scale: 1.0\n",
    )
    .unwrap();
    let ds = open_dataset(&root, None).unwrap();
    assert_eq!(ds.targets.len(), 1);
    let target = ds.targets[0];
    assert_eq!(
        (
            target.image.scene_id,
            target.image.im_id,
            target.obj_id,
            target.inst_count
        ),
        (2, 4, 2, 1)
    );
    let image = &ds.images[&target.image];
    let benchvise: Vec<_> = image.instances.iter().filter(|g| g.obj_id == 2).collect();
    assert_eq!(benchvise.len(), 1);
    assert_eq!(benchvise[0].pose.translation.x, 2.0);

    // A frame without the folder's object is an error naming gt.yml.
    std::fs::write(
        root.join("data/02/gt.yml"),
        format!("4:\n- {}\n  obj_id: 1\n", pose(1.0)),
    )
    .unwrap();
    let err = open_dataset(&root, None).unwrap_err().to_string();
    assert!(
        err.contains("gt.yml") && err.contains("frame 4 has no pose with obj_id 2"),
        "{err}"
    );
}
