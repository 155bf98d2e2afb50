//! The evaluator against the official BOP toolkit on real LM-O data:
//! MegaPose estimates (scores and every per-estimate error) and the ground
//! truth fed back as estimates.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use posebench::dataset::{DatasetKind, open_dataset};
use posebench::estimates::read_bop_results;
use posebench::evaluation::{Criterion, Evaluation, evaluate};
use posebench::progress::Silent;
use posebench::protocol::Protocol;

fn run(shared: &Path, csv: &Path, protocol: Protocol) -> Evaluation {
    let dataset = open_dataset(&shared.join("lmo"), None).unwrap();
    assert_eq!(dataset.kind, DatasetKind::Lmo);
    let estimates = read_bop_results(csv).unwrap();
    evaluate(
        &dataset,
        &estimates,
        csv,
        &protocol.settings(dataset.kind, 0),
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
    let ev = run(&shared, &common::megapose_csv(&shared), Protocol::Bop);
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
    let ev = run(&shared, &common::megapose_csv(&shared), Protocol::Bop);
    let official = json(&shared.join("peer/bop_toolkit_lmo/official_errors/scores_ad_th0.1.json"));
    let ad = &ev.recall[&Criterion::Ad];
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
    let hits = &ev.target_hits[&Criterion::Ad];
    assert_eq!(hits.len(), 1445);
    assert_eq!(
        hits.iter().filter(|h| h.hit).count() as u64,
        official["tp_count"].as_u64().unwrap()
    );
    let th = posebench::evaluation::ad_curve_thresholds();
    assert_eq!(th[20], 0.1);
    assert_eq!(ev.ad_curve[20].per_object, expected);
    assert_eq!(ev.ad_curve[0].overall, 0.0);
    assert!(ev.ad_curve.windows(2).all(|w| w[0].overall <= w[1].overall));
    // The per-target AR shares average to the official ARs.
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!((mean(&ev.target_ar[0]) - 0.49411764705882344).abs() < 1e-12);
    assert!((mean(&ev.target_ar[1]) - 0.6067128027681661).abs() < 1e-12);
}

#[test]
fn megapose_per_estimate_errors_equal_the_official_error_files() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let ev = run(&shared, &common::megapose_csv(&shared), Protocol::Bop);
    // (scene, image, object, gt_id, score bits) -> our errors.
    let ours: BTreeMap<(u64, u64, u64, usize, u64), _> = ev
        .evaluated
        .iter()
        .flat_map(|e| {
            e.errors.iter().map(move |(gt_id, errs)| {
                (
                    (
                        e.image.scene_id as u64,
                        e.image.im_id as u64,
                        e.obj_id as u64,
                        *gt_id,
                        e.score.to_bits(),
                    ),
                    *errs,
                )
            })
        })
        .collect();
    for kind in ["ad", "add", "adi", "mssd", "mspd"] {
        let path = shared.join(format!(
            "peer/bop_toolkit_lmo/official_errors/errors_{kind}.json"
        ));
        let official = json(&path);
        let mut compared = 0;
        let mut finite = 0;
        for entry in official.as_array().unwrap() {
            let key = |gt: &str| {
                (
                    entry["scene_id"].as_u64().unwrap(),
                    entry["im_id"].as_u64().unwrap(),
                    entry["obj_id"].as_u64().unwrap(),
                    gt.parse::<usize>().unwrap(),
                    entry["score"].as_f64().unwrap().to_bits(),
                )
            };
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
    for protocol in Protocol::ALL {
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
