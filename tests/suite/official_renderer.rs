//! The renderer and VSD against the BOP toolkit's own renderer, on the
//! depth it rendered for LM-O (`../shared/peer/bop_toolkit_lmo/rendered_depth/`,
//! see its README): `render-gt` reproduces that depth, and VSD on it gives
//! the toolkit's per-pair errors and AR_VSD.

use crate::common;

use std::path::{Path, PathBuf};

use posebench::dataset::open_dataset;
use posebench::estimates::read_bop_results;
use posebench::evaluation::evaluate;
use posebench::image_io::read_depth_image;
use posebench::prepare::render_gt::render_ground_truth;
use posebench::progress::Silent;
use posebench::protocol::Protocol;

/// The official AR_VSD of MegaPose on the rendered depth (the folder's README).
pub const OFFICIAL_AR_VSD: f64 = 0.40674740484429067;

pub fn rendered_depth(shared: &Path) -> PathBuf {
    shared.join("peer/bop_toolkit_lmo/rendered_depth")
}

/// A BOP folder `lmo` holding everything of `../shared/lmo` (linked) and
/// the official renderer's depth as `test/000002/depth`.
pub fn lmo_with_official_depth(shared: &Path, tmp: &Path) -> PathBuf {
    let lmo = shared.join("lmo");
    let root = tmp.join("lmo");
    let scene = root.join("test/000002");
    std::fs::create_dir_all(&scene).unwrap();
    let link = |from: PathBuf, to: PathBuf| {
        if from.exists() {
            std::os::unix::fs::symlink(from.canonicalize().unwrap(), to).unwrap();
        }
    };
    for name in [
        "models",
        "models_eval",
        "camera.json",
        "test_targets_bop19.json",
    ] {
        link(lmo.join(name), root.join(name));
    }
    for name in [
        "scene_gt.json",
        "scene_gt_info.json",
        "scene_camera.json",
        "rgb",
    ] {
        link(lmo.join("test/000002").join(name), scene.join(name));
    }
    link(rendered_depth(shared).join("depth"), scene.join("depth"));
    root
}

#[test]
fn vsd_on_the_official_depth_equals_the_official_errors_and_ar_vsd() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = lmo_with_official_depth(&shared, tmp.path());
    let dataset = open_dataset(&root, None).unwrap();
    let csv = common::megapose_csv(&shared);
    let ev = evaluate(
        &dataset,
        &read_bop_results(&csv).unwrap(),
        &csv,
        &Protocol::BOP.settings(&dataset, 0),
        &Silent,
    )
    .unwrap();
    let ours = common::evaluated_pairs(&ev);
    let taus = posebench::metrics::vsd::bop19_vsd_taus();
    let mut worst = 0f64;
    let mut shares = Vec::new();
    for (k, tau) in taus.iter().enumerate() {
        let path =
            rendered_depth(&shared).join(format!("official_vsd/errors_vsd_tau={tau:.3}.json"));
        let official: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let (mut compared, mut close) = (0usize, 0usize);
        for entry in official.as_array().unwrap() {
            for (gt, values) in entry["errors"].as_object().unwrap() {
                let key = common::official_pair_key(entry, gt);
                let mine = ours
                    .get(&key)
                    .unwrap_or_else(|| panic!("no pair {key:?}"))
                    .vsd
                    .expect("VSD on a dataset with depth")[k];
                let theirs = values[0].as_f64().unwrap();
                compared += 1;
                worst = worst.max((mine - theirs).abs());
                if (mine - theirs).abs() <= 1e-3 {
                    close += 1;
                }
            }
        }
        assert_eq!(compared, ours.len(), "tau {tau}: the same pairs");
        shares.push((*tau, close as f64 / compared as f64, compared));
    }
    eprintln!(
        "VSD: largest difference from the official per-pair errors {worst:.2e}; share within 1e-3 per tau {shares:?}"
    );
    for (tau, share, compared) in shares {
        assert!(
            share >= 0.999,
            "tau {tau}: only {share:.4} of {compared} VSD errors within 1e-3 of the official ones"
        );
    }
    let ar_vsd = ev.ar_vsd.expect("the dataset has depth");
    assert!(
        (ar_vsd - OFFICIAL_AR_VSD).abs() < 1e-6,
        "AR_VSD {ar_vsd}, official {OFFICIAL_AR_VSD}"
    );
}

#[test]
fn render_gt_reproduces_the_official_renderers_depth() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rendered");
    let dataset = open_dataset(&shared.join("lmo"), None).unwrap();
    render_ground_truth(&dataset, &out, &Silent).unwrap();
    let official_dir = rendered_depth(&shared).join("depth");
    let (mut official_fg, mut within_1mm, mut union, mut agree) = (0u64, 0u64, 0u64, 0u64);
    let mut images = 0;
    for entry in std::fs::read_dir(&official_dir).unwrap() {
        let path = entry.unwrap().path();
        let official = read_depth_image(&path, 1.0, None).unwrap();
        let ours_path = out
            .join("test/000002/depth")
            .join(path.file_name().unwrap());
        let ours = read_depth_image(&ours_path, 1.0, None).unwrap();
        assert_eq!(official.len(), ours.len(), "{}", path.display());
        for (&theirs, &mine) in official.iter().zip(&ours) {
            if theirs > 0.0 || mine > 0.0 {
                union += 1;
                if (theirs > 0.0) == (mine > 0.0) {
                    agree += 1;
                }
            }
            if theirs > 0.0 {
                official_fg += 1;
                if mine > 0.0 && (theirs - mine).abs() <= 1.0 {
                    within_1mm += 1;
                }
            }
        }
        images += 1;
    }
    assert_eq!(images, 200);
    let reproduced = within_1mm as f64 / official_fg as f64;
    let agreement = agree as f64 / union as f64;
    eprintln!(
        "render-gt: {} of {official_fg} official depth pixels off by more than 1 mm, \
         {} of {union} foreground pixels disagree",
        official_fg - within_1mm,
        union - agree
    );
    assert!(reproduced >= 0.999, "only {reproduced:.5} within 1 mm");
    assert!(agreement >= 0.9995, "foreground agreement {agreement:.5}");
}
