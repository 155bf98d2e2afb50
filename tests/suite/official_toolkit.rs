//! The evaluator against the official BOP toolkit on real LM-O data:
//! MegaPose estimates (scores and every per-estimate error) and the ground
//! truth fed back as estimates.

use crate::common;

use std::collections::BTreeMap;
use std::path::Path;

use posebench::dataset::{DatasetKind, open_dataset};
use posebench::estimates::read_bop_results;
use posebench::evaluation::{Evaluation, evaluate};
use posebench::progress::Silent;
use posebench::protocol::Protocol;

fn run(shared: &Path, csv: &Path, protocol: Protocol) -> Evaluation {
    let dataset = open_dataset(&shared.join("lmo"), None).unwrap();
    assert_eq!(dataset.kind, DatasetKind::LMO);
    let estimates = read_bop_results(csv).unwrap();
    evaluate(
        &dataset,
        &estimates,
        csv,
        &protocol.settings(&dataset, 0),
        &Silent,
    )
    .unwrap()
}

/// Reads a toolkit JSON file; Python's `Infinity` (not JSON) becomes `null`.
fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("Infinity", "null");
    serde_json::from_str(&text).unwrap()
}

#[test]
fn megapose_average_recalls_equal_the_official_bop_scores() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let ev = run(&shared, &common::megapose_csv(&shared), Protocol::BOP);
    assert!(
        (ev.ar_mssd - 0.49411764705882344).abs() < 1e-9,
        "AR_MSSD {}",
        ev.ar_mssd
    );
    assert!(
        (ev.ar_mspd - 0.6067128027681661).abs() < 1e-9,
        "AR_MSPD {}",
        ev.ar_mspd
    );
    // Aimed at, and reached: the very same float.
    assert_eq!(ev.ar_mssd, 0.49411764705882344);
    assert_eq!(ev.ar_mspd, 0.6067128027681661);
    assert_eq!(ev.target_count(), 1445);
    assert_eq!(ev.evaluated.len(), 1205);
}

#[test]
fn megapose_add_s_recall_equals_the_official_scores_file() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let ev = run(&shared, &common::megapose_csv(&shared), Protocol::BOP);
    let official = json(&shared.join("peer/bop_toolkit_lmo/official_errors/scores_ad_th0.1.json"));
    let ad = &ev.recall["ad"];
    let expected: BTreeMap<u32, f64> = official["obj_recalls"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.parse().unwrap(), v.as_f64().unwrap()))
        .collect();
    assert_eq!(ad.per_object, expected);
    assert_eq!(
        ad.mean_object,
        official["mean_obj_recall"].as_f64().unwrap()
    );
    assert_eq!(ad.overall, official["recall"].as_f64().unwrap());
    assert_eq!(
        ad.counts.values().map(|c| c.true_positives).sum::<u64>(),
        official["tp_count"].as_u64().unwrap()
    );
    // The per-target outcomes add up to the same recall, and the ADD(-S)
    // curve passes through it at 0.1 x diameter.
    let hits = &ev.target_values["ad"];
    assert_eq!(hits.len(), 1445);
    assert_eq!(
        hits.iter().filter(|&&h| h == 1.0).count() as u64,
        official["tp_count"].as_u64().unwrap()
    );
    let th = posebench::evaluation::ad_curve_thresholds();
    assert_eq!(th[20], 0.1);
    assert_eq!(ev.ad_curve[20].per_object, expected);
    assert_eq!(ev.ad_curve[0].overall, 0.0);
    assert!(ev.ad_curve.windows(2).all(|w| w[0].overall <= w[1].overall));
    // The per-target AR shares average to the official ARs.
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!((mean(&ev.target_values["ar_mssd"]) - 0.49411764705882344).abs() < 1e-12);
    assert!((mean(&ev.target_values["ar_mspd"]) - 0.6067128027681661).abs() < 1e-12);
}

#[test]
fn megapose_per_estimate_errors_equal_the_official_error_files() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let ev = run(&shared, &common::megapose_csv(&shared), Protocol::BOP);
    let ours = common::evaluated_pairs(&ev);
    for kind in ["ad", "add", "adi", "mssd", "mspd"] {
        let path = shared.join(format!(
            "peer/bop_toolkit_lmo/official_errors/errors_{kind}.json"
        ));
        let official = json(&path);
        let mut compared = 0;
        let mut finite = 0;
        for entry in official.as_array().unwrap() {
            let key = |gt: &str| common::official_pair_key(entry, gt);
            for (gt, values) in entry["errors"].as_object().unwrap() {
                let ours = ours
                    .get(&key(gt))
                    .unwrap_or_else(|| panic!("{kind}: no pair for {:?}", key(gt)));
                let mine = match kind {
                    "ad" => ours.ad,
                    "add" => ours.add,
                    "adi" => ours.adds,
                    "mssd" => ours.mssd,
                    _ => ours.mspd,
                };
                match values[0].as_f64() {
                    None => assert_eq!(mine, f64::INFINITY, "{kind} {:?}", key(gt)),
                    Some(theirs) => {
                        let rel = (mine - theirs).abs() / theirs.abs().max(1e-12);
                        assert!(
                            rel < 1e-6,
                            "{kind} {:?}: ours {mine}, official {theirs}",
                            key(gt)
                        );
                        finite += 1;
                    }
                }
                compared += 1;
            }
        }
        assert_eq!(
            compared,
            ours.len(),
            "{kind}: the same pairs as the official file"
        );
        assert!(finite > 1000, "{kind}: {finite} finite values compared");
    }
}

#[test]
fn ground_truth_as_estimates_scores_one_on_every_recall_and_average_recall() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    for protocol in Protocol::all() {
        let ev = run(&shared, &common::ground_truth_csv(&shared), protocol);
        assert_eq!(ev.missed_count(), 0);
        for (criterion, recall) in &ev.recall {
            assert_eq!(recall.overall, 1.0, "{protocol:?} {criterion:?}");
            assert_eq!(recall.mean_object, 1.0, "{protocol:?} {criterion:?}");
            assert!(recall.per_object.values().all(|&r| r == 1.0));
        }
        assert_eq!(ev.ar_mssd, 1.0, "{protocol:?}");
        assert_eq!(ev.ar_mspd, 1.0, "{protocol:?}");
    }
}

/// The area under the accuracy curve of `errors_mm` from 0 to 0.1 m by
/// brute force: the step curve that PVN3D's `VOCap` integrates (from each
/// sorted error within 0.1 m on, the accuracy of the targets up to it; the
/// last accuracy held to 0.1 m), sampled at the midpoints of `steps` equal
/// intervals.
fn brute_force_auc(errors_mm: &[f64], steps: usize) -> f64 {
    let n = errors_mm.len() as f64;
    let mut within: Vec<f64> = errors_mm
        .iter()
        .map(|e| e / 1000.0)
        .filter(|&e| e <= 0.1)
        .collect();
    within.sort_by(f64::total_cmp);
    let Some(&largest) = within.last() else {
        return 0.0;
    };
    let width = 0.1 / steps as f64;
    let area: f64 = (0..steps)
        .map(|i| {
            let t = (i as f64 + 0.5) * width;
            let below = within.iter().filter(|&&e| e < t).count();
            let accuracy = if t <= largest {
                below + 1
            } else {
                within.len()
            };
            accuracy as f64 / n * width
        })
        .sum();
    area / 0.1
}

#[test]
fn megapose_auc_equals_a_brute_force_integral_and_pvn3ds_numpy_code() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let ev = run(&shared, &common::megapose_csv(&shared), Protocol::BOP);
    let mut by_object: BTreeMap<(&str, u32), Vec<f64>> = BTreeMap::new();
    for name in ["auc_adi", "auc_ad"] {
        let values = &ev.target_values[name];
        assert_eq!(values.len(), 1445);
        for (t, &e) in ev.target_list.iter().zip(values) {
            by_object.entry((name, t.obj_id)).or_default().push(e);
        }
        let score = &ev.scores[name];
        for (&(n, id), errors) in by_object.iter().filter(|((n, _), _)| *n == name) {
            let brute = brute_force_auc(errors, 200_000);
            let ours = score.per_object[&id];
            assert!(
                (ours - brute).abs() < 2e-4,
                "{n} object {id}: {ours} vs {brute}"
            );
        }
        // Errors are those of the estimates matched to the targets: the
        // ADD-S of each (one instance per object here) or infinity.
        let direct: Vec<f64> = ev
            .target_list
            .iter()
            .map(|t| {
                ev.evaluated
                    .iter()
                    .find(|e| e.image == t.image && e.obj_id == t.obj_id)
                    .map_or(f64::INFINITY, |e| {
                        let errors = &e.errors.iter().find(|(g, _)| *g == t.gt_id).unwrap().1;
                        if name == "auc_adi" {
                            errors.adds
                        } else {
                            errors.ad
                        }
                    })
            })
            .collect();
        assert_eq!(values, &direct, "{name}");
    }
    // PVN3D's cal_auc and VOCap, transcribed in numpy, give the same
    // per-object areas to the last digit.
    let Some(python) = common::project_python(None) else {
        return;
    };
    let input: Vec<String> = by_object
        .iter()
        .map(|((name, id), errors)| {
            let list: Vec<String> = errors.iter().map(|e| format!("{:?}", e / 1000.0)).collect();
            format!("{name} {id} {}", list.join(" ").replace("inf", "Infinity"))
        })
        .collect();
    let script = r#"
import sys
import numpy as np

def voc_ap(rec, prec):
    idx = np.where(rec != np.inf)
    if len(idx[0]) == 0:
        return 0
    rec, prec = rec[idx], prec[idx]
    mrec = np.array([0.0] + list(rec) + [0.1])
    mpre = np.array([0.0] + list(prec) + [prec[-1]])
    for i in range(1, prec.shape[0]):
        mpre[i] = max(mpre[i], mpre[i - 1])
    i = np.where(mrec[1:] != mrec[0:-1])[0] + 1
    return np.sum((mrec[i] - mrec[i - 1]) * mpre[i]) * 10

for line in sys.stdin.read().splitlines():
    name, obj, *errors = line.split()
    d = np.array([float(e) for e in errors])
    d[np.where(d > 0.1)] = np.inf
    d = np.sort(d)
    n = len(errors)
    acc = np.cumsum(np.ones((1, n)), dtype=np.float32) / n
    print(name, obj, repr(float(voc_ap(d, acc))))
"#;
    use std::io::Write;
    let mut child = std::process::Command::new(python)
        .args(["-c", script])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.join("\n").as_bytes())
        .unwrap();
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success());
    let text = String::from_utf8(output.stdout).unwrap();
    assert_eq!(text.lines().count(), by_object.len());
    for line in text.lines() {
        let parts: Vec<&str> = line.split_whitespace().collect();
        let (name, id, numpy): (&str, u32, f64) = (
            parts[0],
            parts[1].parse().unwrap(),
            parts[2].parse().unwrap(),
        );
        assert_eq!(ev.scores[name].per_object[&id], numpy, "{name} object {id}");
    }
}

#[test]
fn ground_truth_as_estimates_scores_one_under_every_criterion() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    for protocol in Protocol::all() {
        let ev = run(&shared, &common::ground_truth_csv(&shared), protocol);
        for (name, score) in &ev.scores {
            assert_eq!(score.overall, 1.0, "{protocol:?} {name}");
            assert_eq!(score.mean_object, 1.0, "{protocol:?} {name}");
        }
        assert_eq!(
            ev.scores.len() + ev.recall.len(),
            posebench::evaluation::CRITERIA.len()
        );
    }
}
