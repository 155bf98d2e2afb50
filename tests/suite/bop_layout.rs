//! `run-eval --bop-layout`: the BOP toolkit's error files and
//! `scores_bop19.json`, compared value by value with the official files of
//! `../shared/peer/bop_toolkit_lmo/`.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use crate::common;
use crate::official_renderer::{OFFICIAL_AR_VSD, lmo_with_official_depth, rendered_depth};

/// The toolkit's name of the MegaPose results.
const RESULT: &str = "cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2";

fn json_list(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // The toolkit writes Infinity, which JSON lacks: read it as a string.
    let text = text.replace("Infinity", "\"Infinity\"");
    serde_json::from_str::<Value>(&text)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

/// The entries by their ids (the toolkit's scripts read them so; the
/// toolkit writes the objects of an image in the targets file's order,
/// posebench by id).
fn by_id(entries: Vec<Value>) -> BTreeMap<(u64, u64, u64, u64), Value> {
    let n = entries.len();
    let map: BTreeMap<_, _> = entries
        .into_iter()
        .map(|e| {
            let id = |k: &str| e[k].as_u64().unwrap();
            ((id("scene_id"), id("im_id"), id("obj_id"), id("est_id")), e)
        })
        .collect();
    assert_eq!(map.len(), n, "an entry twice");
    map
}

/// An error as written: a number, or the toolkit's `Infinity`.
fn error_value(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| {
        assert_eq!(v, "Infinity");
        f64::INFINITY
    })
}

/// Compares two error files entry by entry: the same entries, the same
/// scores and visible fractions, and errors whose share within `tolerance`
/// (relative, infinite equal to infinite) is at least `share`; returns how
/// many errors it compared.
pub(crate) fn compare_error_files(
    ours: &Path,
    official: &Path,
    tolerance: f64,
    share: f64,
) -> usize {
    let name = ours.display().to_string();
    let (ours, official) = (by_id(json_list(ours)), by_id(json_list(official)));
    assert!(ours.keys().eq(official.keys()), "the same entries");
    let (mut compared, mut close) = (0, 0);
    for (a, b) in ours.values().zip(official.values()) {
        assert_eq!(a["score"], b["score"]);
        assert_eq!(a["gt_visib_fracts"], b["gt_visib_fracts"]);
        let (ea, eb) = (
            a["errors"].as_object().unwrap(),
            b["errors"].as_object().unwrap(),
        );
        assert_eq!(ea.keys().collect::<Vec<_>>(), eb.keys().collect::<Vec<_>>());
        for (gt, values) in eb {
            let (x, y) = (error_value(&ea[gt][0]), error_value(&values[0]));
            compared += 1;
            if (x.is_infinite() && x == y) || (x - y).abs() <= tolerance * y.abs().max(1.0) {
                close += 1;
            }
        }
    }
    assert!(
        close as f64 >= share * compared as f64,
        "{name}: {close} of {compared} errors within {tolerance}"
    );
    compared
}

#[test]
fn the_bop_layout_error_files_equal_the_official_ones() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    common::run_eval_poses(
        &shared.join("lmo"),
        &common::megapose_csv(&shared),
        &run,
        &["--bop-layout"],
    );
    let official = shared.join("peer/bop_toolkit_lmo/official_errors");
    for error in ["ad", "add", "adi", "mssd", "mspd"] {
        let compared = compare_error_files(
            &run.join(RESULT)
                .join(format!("error={error}_ntop=-1/errors_000002.json")),
            &official.join(format!("errors_{error}.json")),
            1e-9,
            1.0,
        );
        assert!(compared > 1000, "{compared} errors");
    }
    for other in ["proj", "re", "te", "rete"] {
        assert!(
            run.join(RESULT)
                .join(format!("error={other}_ntop=-1/errors_000002.json"))
                .is_file()
        );
    }
    // Without depth there is no VSD: its recall and the AR are null.
    let scores: Value = serde_json::from_str(
        &std::fs::read_to_string(run.join(RESULT).join("scores_bop19.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(scores["bop19_average_recall_mssd"], 0.49411764705882344);
    assert_eq!(scores["bop19_average_recall_mspd"], 0.6067128027681661);
    assert!(
        scores["bop19_average_recall_vsd"].is_null() && scores["bop19_average_recall"].is_null()
    );
    // The mean over the results file's images of their time.
    let mut times = std::collections::BTreeMap::new();
    for line in std::fs::read_to_string(common::megapose_csv(&shared))
        .unwrap()
        .lines()
        .skip(1)
    {
        let cells: Vec<&str> = line.split(',').collect();
        times.insert(
            (cells[0].to_string(), cells[1].to_string()),
            cells[6].parse::<f64>().unwrap(),
        );
    }
    let mean = times.values().sum::<f64>() / times.len() as f64;
    let time = scores["bop19_average_time_per_image"].as_f64().unwrap();
    assert!((time - mean).abs() < 1e-9, "{time} vs {mean}");
    // Another protocol's candidates are not the toolkit's.
    let output = assert_cmd::Command::cargo_bin("posebench")
        .unwrap()
        .arg("run-eval")
        .arg("--dataset")
        .arg(shared.join("lmo"))
        .arg(format!(
            "--backend=poses:{}",
            common::megapose_csv(&shared).display()
        ))
        .args(["--protocol", "pvnet", "--bop-layout"])
        .arg("--out")
        .arg(tmp.path().join("pvnet"))
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert!(
        stderr.contains("--bop-layout: the BOP toolkit's layout needs the bop protocol"),
        "{stderr}"
    );
}

#[test]
fn with_depth_the_bop_layout_has_the_vsd_files_and_the_ar() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = lmo_with_official_depth(&shared, tmp.path());
    let run = tmp.path().join("run");
    common::run_eval_poses(
        &root,
        &common::megapose_csv(&shared),
        &run,
        &["--bop-layout"],
    );
    for tau in posebench::metrics::vsd::bop19_vsd_taus() {
        compare_error_files(
            &run.join(RESULT).join(format!(
                "error=vsd_ntop=-1_delta=15.000_tau={tau:.3}/errors_000002.json"
            )),
            &rendered_depth(&shared).join(format!("official_vsd/errors_vsd_tau={tau:.3}.json")),
            1e-3,
            0.999,
        );
    }
    let scores: Value = serde_json::from_str(
        &std::fs::read_to_string(run.join(RESULT).join("scores_bop19.json")).unwrap(),
    )
    .unwrap();
    let vsd = scores["bop19_average_recall_vsd"].as_f64().unwrap();
    assert!((vsd - OFFICIAL_AR_VSD).abs() < 1e-6, "{vsd}");
    let ar = scores["bop19_average_recall"].as_f64().unwrap();
    assert!((ar - (OFFICIAL_AR_VSD + 0.49411764705882344 + 0.6067128027681661) / 3.0).abs() < 1e-6);
}
