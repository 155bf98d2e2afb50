//! BOP'24 6D detection against the official toolkit's `eval_bop24_pose.py`:
//! its values for MegaPose's LM-O file and the ground truth (the shared
//! toolkit's README and its own tests), and files made to exercise each
//! rule, scored by the shared toolkit (their scores are fixtures in
//! `tests/data/detection/`).

use crate::common;

use std::collections::BTreeSet;
use std::path::Path;

use posebench::dataset::{Dataset, ImageId, open_dataset};
use posebench::estimates::open_bop_results;
use posebench::evaluation::detection::{DetectionEvaluation, evaluate_detection};
use posebench::progress::Silent;
use posebench::protocol::Protocol;

fn lmo(shared: &Path) -> Dataset {
    open_dataset(&shared.join("lmo"), None).unwrap()
}

fn score(dataset: &Dataset, csv: &Path) -> DetectionEvaluation {
    let images: BTreeSet<ImageId> = dataset.targets.iter().map(|t| t.image).collect();
    let settings = Protocol::BOP.settings(dataset.kind, 0);
    evaluate_detection(
        dataset,
        &settings,
        &images,
        open_bop_results(csv).unwrap(),
        csv,
        &Silent,
    )
    .unwrap()
}

#[test]
fn megapose_detection_scores_equal_the_toolkit() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = lmo(&shared);
    let s = score(&dataset, &common::megapose_csv(&shared)).scores;
    assert_eq!(s.bop24_map, 0.5042672464610656);
    assert_eq!(s.bop24_map_mssd, 0.44000810549674874);
    assert_eq!(s.bop24_map_mspd, 0.5685263874253823);
    assert_eq!(s.bop25_map_mm, 0.10325256804363071);
}

#[test]
fn ground_truth_as_detections_scores_as_the_toolkit() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = lmo(&shared);
    let s = score(&dataset, &common::ground_truth_csv(&shared)).scores;
    assert_eq!(s.bop24_map, 0.9678217821782178);
}

