//! BOP'24 6D detection against the official toolkit's `eval_bop24_pose.py`:
//! its values for MegaPose's LM-O file and the ground truth (the shared
//! toolkit's README and its own tests), files made to exercise each rule
//! and scored by the shared toolkit (`tests/fixtures/detection/`), and
//! answers known without it.

use crate::common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use posebench::dataset::{Dataset, ImageId, open_dataset};
use posebench::estimates::{Estimate, open_bop_results};
use posebench::evaluation::detection::{DetectionEvaluation, evaluate_detection};
use posebench::math::Pose;
use posebench::progress::Silent;
use posebench::protocol::Protocol;
use posebench::run::{Backend, RunConfig, execute_detection};

fn lmo(shared: &Path) -> Dataset {
    open_dataset(&shared.join("lmo"), None).unwrap()
}

fn target_images(dataset: &Dataset) -> BTreeSet<ImageId> {
    dataset.targets.iter().map(|t| t.image).collect()
}

fn score_estimates(
    dataset: &Dataset,
    images: &BTreeSet<ImageId>,
    estimates: Vec<Estimate>,
) -> DetectionEvaluation {
    let settings = Protocol::BOP.settings(dataset, 0);
    evaluate_detection(
        dataset,
        &settings,
        images,
        estimates.into_iter().map(Ok),
        Path::new("in memory"),
        &Silent,
    )
    .unwrap()
}

fn score(dataset: &Dataset, csv: &Path) -> DetectionEvaluation {
    let settings = Protocol::BOP.settings(dataset, 0);
    evaluate_detection(
        dataset,
        &settings,
        &target_images(dataset),
        open_bop_results(csv).unwrap().keep_repeats(),
        csv,
        &Silent,
    )
    .unwrap()
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/detection")
        .join(name)
}

#[test]
fn megapose_detection_scores_equal_the_toolkit() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = lmo(&shared);
    let s = score(&dataset, &common::megapose_csv(&shared)).scores;
    // The toolkit's own test values, to the last bit.
    assert_eq!(s.bop24_map, 0.5042672464610656);
    assert_eq!(s.bop24_map_mssd, 0.44000810549674874);
    assert_eq!(s.bop24_map_mspd, 0.5685263874253823);
    assert_eq!(s.bop25_map_mm, 0.10325256804363071);
    assert_eq!(s.bop25_map, s.bop24_map_mssd);
}

#[test]
fn ground_truth_as_detections_scores_as_the_toolkit() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = lmo(&shared);
    let s = score(&dataset, &common::ground_truth_csv(&shared)).scores;
    // Below 1: the BOP'19 targets leave out ground truths that detection counts.
    assert_eq!(s.bop24_map, 0.9678217821782178);
}

/// Scores `csv` with `run-eval --task detection --bop-layout` as a library
/// call and returns its `scores_bop24.json`.
fn scores_bop24_of(shared: &Path, csv: &Path) -> Vec<u8> {
    let mut config = RunConfig::new(
        shared.join("lmo"),
        Backend::Poses {
            file: csv.to_path_buf(),
        },
    );
    config.dataset_kind = None;
    let results = execute_detection(&config, &Silent).unwrap();
    let files = results.files(true).unwrap();
    let name = csv.file_stem().unwrap().to_string_lossy().into_owned();
    files
        .get(&Path::new(&name).join("scores_bop24.json"))
        .unwrap()
        .to_vec()
}

/// The `"key": value` pairs of a toolkit scores file.
fn values(bytes: &[u8]) -> Vec<(String, f64)> {
    let v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
    v.as_object()
        .unwrap()
        .iter()
        .map(|(k, x)| (k.clone(), x.as_f64().unwrap()))
        .collect()
}

#[test]
fn files_made_for_each_rule_score_as_the_toolkit_scores_them() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    for name in ["rules_lmo-test", "ties_lmo-test"] {
        let ours = scores_bop24_of(&shared, &fixture(&format!("{name}.csv")));
        let theirs = std::fs::read(fixture(&format!("{name}.scores_bop24.json"))).unwrap();
        for ((key, a), (key_b, b)) in values(&ours).into_iter().zip(values(&theirs)) {
            assert_eq!(key, key_b);
            assert!(
                (a - b).abs() <= 1e-12,
                "{name} {key}: {a} vs the toolkit's {b}"
            );
        }
        assert_eq!(
            String::from_utf8(ours).unwrap(),
            String::from_utf8(theirs).unwrap(),
            "{name}: scores_bop24.json as the toolkit writes it"
        );
    }
    let megapose = scores_bop24_of(&shared, &common::megapose_csv(&shared));
    let name = "cnos-fastsammegapose_lmo-test.scores_bop24.json";
    assert_eq!(megapose, std::fs::read(fixture(name)).unwrap());
}

#[test]
fn the_fixture_files_exercise_the_rules_they_are_for() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = lmo(&shared);
    let csv = fixture("rules_lmo-test.csv");
    let mut reader = open_bop_results(&csv).unwrap().keep_repeats();
    let rows: Vec<Estimate> = (&mut reader).map(Result::unwrap).collect();
    assert!(reader.repeated() > 0, "repeated rows");
    let ev = score(&dataset, &csv);
    assert!(ev.estimates_dropped > 0, "an image beyond the limit");
    assert!(
        ev.detected.len() < rows.len() - ev.estimates_dropped,
        "unevaluated estimates"
    );
    let low = ev.detected.iter().any(|d| {
        d.errors.iter().any(|(g, _)| {
            dataset.images[&d.image].instances[*g]
                .visib_fract
                .is_some_and(|v| v < 0.1)
        })
    });
    assert!(low, "estimates of ground truths under 10 % visible");
    let ties = open_bop_results(&fixture("ties_lmo-test.csv")).unwrap();
    assert!(ties.map(Result::unwrap).all(|e| e.score == 1.0));
}

/// Every ground truth of the scored images as an estimate, its pose moved
/// by `shift` mm, with `score`.
fn ground_truth_estimates(
    dataset: &Dataset,
    images: &BTreeSet<ImageId>,
    shift: f64,
    score: f64,
) -> Vec<Estimate> {
    let mut estimates = Vec::new();
    for id in images {
        for gt in &dataset.images[id].instances {
            let mut pose: Pose = gt.pose;
            pose.translation.x += shift;
            estimates.push(Estimate {
                image: *id,
                obj_id: gt.obj_id,
                score,
                pose,
                time: -1.0,
                line: 0,
            });
        }
    }
    estimates
}

#[test]
fn known_answers_every_estimate_right_every_estimate_wrong_a_false_positive_first() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = lmo(&shared);
    let images = target_images(&dataset);
    let right = score_estimates(
        &dataset,
        &images,
        ground_truth_estimates(&dataset, &images, 0.0, 1.0),
    );
    assert_eq!(right.scores.bop24_map, 1.0);
    assert_eq!(right.scores.bop25_map_mm, 1.0);
    assert_eq!(right.average_time_per_image, None);
    let wrong = score_estimates(
        &dataset,
        &images,
        ground_truth_estimates(&dataset, &images, 1000.0, 1.0),
    );
    assert_eq!(wrong.scores.bop24_map, 0.0);
    // One image: a false positive above each true detection halves the
    // precision at every recall (AP 0.5); below it, AP is 1.
    let one: BTreeSet<ImageId> = images.iter().take(1).copied().collect();
    let single = dataset.images[one.first().unwrap()]
        .instances
        .iter()
        .filter(|g| g.visib_fract.unwrap() >= 0.1)
        .map(|g| g.obj_id)
        .collect::<Vec<_>>();
    let objects: BTreeSet<u32> = single.iter().copied().collect();
    assert_eq!(objects.len(), single.len(), "one instance per object");
    let mut estimates = ground_truth_estimates(&dataset, &one, 500.0, 0.9);
    estimates.extend(ground_truth_estimates(&dataset, &one, 0.0, 0.5));
    let first = score_estimates(&dataset, &one, estimates);
    assert_eq!(first.scores.bop24_map, 0.5);
    let mut estimates = ground_truth_estimates(&dataset, &one, 500.0, 0.5);
    estimates.extend(ground_truth_estimates(&dataset, &one, 0.0, 0.9));
    let after = score_estimates(&dataset, &one, estimates);
    assert_eq!(after.scores.bop24_map, 1.0);
    let curve = &after.scores.errors[0]
        .per_object
        .values()
        .next()
        .unwrap()
        .per_threshold[0];
    assert_eq!((curve.true_positives, curve.false_positives), (1, 1));
    assert_eq!((curve.precision, curve.recall), (0.5, 1.0));
}

#[test]
fn scores_do_not_depend_on_the_thread_count() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = lmo(&shared);
    let csv = fixture("rules_lmo-test.csv");
    let in_pool = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| score(&dataset, &csv))
    };
    let (one, four) = (in_pool(1), in_pool(4));
    assert_eq!(one.scores, four.scores);
    assert_eq!(one.detected, four.detected);
}

#[test]
fn run_eval_task_detection_writes_a_detection_run_that_localization_readers_refuse() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let run = out.path().join("run");
    common::run_eval_poses(
        &shared.join("lmo"),
        &fixture("ties_lmo-test.csv"),
        &run,
        &["--task", "detection"],
    );
    let summary = common::json(&run.join("summary.json"));
    assert_eq!(summary["task"], "detection");
    assert_eq!(summary["targets_file"], "test_targets_bop19.json");
    assert_eq!(summary["detection"]["bop24_mAP"], 0.06340296086477873);
    let per_object = &summary["detection"]["errors"]["mssd"]["per_object"]["1"];
    assert_eq!(per_object["per_threshold"].as_array().unwrap().len(), 10);
    let table = std::fs::read_to_string(run.join("table.md")).unwrap();
    assert!(table.contains("| **mAP** |"), "{table}");
    let csv = std::fs::read_to_string(run.join("detections.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 398,
        "one row per estimate and ground truth"
    );
    // visualize draws a localization run's targets; a detection run has none.
    let refused = assert_cmd::Command::cargo_bin("posebench")
        .unwrap()
        .arg("visualize")
        .arg("--run")
        .arg(&run)
        .arg("--out")
        .arg(out.path().join("pictures"))
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&refused.get_output().stderr).into_owned();
    assert!(stderr.contains("is a detection run"), "{stderr}");
}

#[test]
fn detection_refuses_what_it_cannot_score_by_name() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let csv = fixture("ties_lmo-test.csv");
    for (extra, says) in [
        (
            vec!["--task", "detect"],
            "the tasks are localization, detection",
        ),
        (vec!["--task", "detection", "--misses", "count"], "--misses"),
        (
            vec!["--task", "detection", "--protocol", "pvnet"],
            "bop protocol only",
        ),
        (
            vec!["--task", "detection", "--shard", "1/2"],
            "neither --resume nor --shard",
        ),
    ] {
        let output = assert_cmd::Command::cargo_bin("posebench")
            .unwrap()
            .arg("run-eval")
            .arg("--dataset")
            .arg(shared.join("lmo"))
            .arg(format!("--backend=poses:{}", csv.display()))
            .args(&extra)
            .arg("--out")
            .arg(out.path().join("run"))
            .assert()
            .failure();
        let stderr = String::from_utf8_lossy(&output.get_output().stderr).into_owned();
        assert!(stderr.contains(says), "{extra:?}: {stderr}");
    }
}

#[test]
fn the_methods_detections_score_as_its_poses_file_does() {
    let (_tmp, dataset) = common::generate_synth(&["--images", "4"]);
    let out = tempfile::tempdir().unwrap();
    let run = |name: &str, backend: &str| {
        assert_cmd::Command::cargo_bin("posebench")
            .unwrap()
            .args([
                "run-eval",
                "--task",
                "detection",
                "--bop-layout",
                "--omit-times",
            ])
            .arg("--dataset")
            .arg(&dataset)
            .arg(format!("--backend={backend}"))
            .arg("--out")
            .arg(out.path().join(name))
            .assert()
            .success();
        let dir = out.path().join(name);
        let summary = common::json(&dir.join("summary.json"));
        let scores = std::fs::read(dir.join("posebench_lm-test/scores_bop24.json")).unwrap();
        (dir, summary, scores)
    };
    let (method_dir, method, method_scores) =
        run("method", "oracle:sigma_deg=8,outliers=0.4,seed=3");
    assert_eq!(method["poses_file"]["in_run_directory"], "poses.csv");
    let pipeline = &method["pipeline"];
    assert!(pipeline["instances"].as_u64().unwrap() > 0, "{pipeline}");
    let map = method["detection"]["bop24_mAP"].as_f64().unwrap();
    assert!(
        map > 0.0 && map < 1.0,
        "noisy votes score between 0 and 1: {map}"
    );
    let poses = method_dir.join("poses.csv");
    let (_, saved, saved_scores) = run("saved", &format!("poses:{}", poses.display()));
    assert_eq!(method["detection"], saved["detection"]);
    assert_eq!(method_scores, saved_scores);
    assert!(saved.get("pipeline").is_none());
}

#[test]
fn compare_methods_puts_detection_runs_in_ap_tables_marked_as_another_task() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let megapose = common::megapose_csv(&shared);
    let ground_truth = common::ground_truth_csv(&shared);
    let mut run_dirs = Vec::new();
    for (name, csv, task) in [
        ("mp", &megapose, "detection"),
        ("gt", &ground_truth, "detection"),
        ("loc", &megapose, "localization"),
    ] {
        let dir = out.path().join(name);
        common::run_eval_poses(&shared.join("lmo"), csv, &dir, &["--task", task]);
        run_dirs.push(dir);
    }
    let compare = |runs: &[(&str, &PathBuf)], report: &Path| {
        let mut cmd = assert_cmd::Command::cargo_bin("posebench").unwrap();
        cmd.arg("compare-methods");
        for (name, dir) in runs {
            cmd.arg("--run").arg(format!("{name}={}", dir.display()));
        }
        let output = cmd.arg("--out").arg(report).assert().success();
        String::from_utf8_lossy(&output.get_output().stderr).into_owned()
    };
    // Detection runs alone: their table, unmarked, and no ADD(-S) table.
    let alone = out.path().join("alone");
    compare(&[("MegaPose", &run_dirs[0]), ("GT", &run_dirs[1])], &alone);
    let md = std::fs::read_to_string(alone.join("detection_ap.md")).unwrap();
    assert!(
        md.contains("| Object | MegaPose MSSD | MegaPose MSSD mm | MegaPose MSPD | GT MSSD |"),
        "{md}"
    );
    assert!(!md.contains("Another task"), "{md}");
    assert!(!alone.join("occlusion.md").exists());
    // The cells are the runs' APs; the curves' means are the APs.
    let summary = common::json(&run_dirs[0].join("summary.json"));
    let errors = &summary["detection"]["errors"];
    let csv = std::fs::read_to_string(alone.join("detection_ap.csv")).unwrap();
    let ape: Vec<&str> = csv
        .lines()
        .find(|l| l.starts_with("ape (1),"))
        .unwrap()
        .split(',')
        .collect();
    for (k, key) in ["mssd", "mssd_mm", "mspd"].iter().enumerate() {
        let ap = errors[key]["per_object"]["1"]["AP"].as_f64().unwrap();
        assert_eq!(ape[1 + k], format!("{:.1}", 100.0 * ap));
        for (id, object) in errors[key]["per_object"].as_object().unwrap() {
            let curve: Vec<f64> = object["precision_at_recall"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(curve.len(), 101);
            let mean = curve.iter().sum::<f64>() / 101.0;
            let ap = object["AP"].as_f64().unwrap();
            assert!((mean - ap).abs() < 1e-12, "{key} {id}: {mean} {ap}");
        }
    }
    let mean_row = csv.lines().find(|l| l.starts_with("mAP,")).unwrap();
    assert!(
        mean_row.starts_with("mAP,44.0,10.3,56.9,96.8,96.8,96.8"),
        "{mean_row}"
    );
    let html = std::fs::read_to_string(alone.join("index.html")).unwrap();
    let section = &html[html.find("id=\"detection_ap\"").unwrap()..];
    assert_eq!(
        section.matches("<svg").count(),
        16,
        "MSSD and MSPD curves of 8 objects"
    );
    for ext in ["tex", "json"] {
        assert!(alone.join(format!("detection_ap.{ext}")).is_file());
    }
    // Beside a localization run: both kinds of table, each marked.
    let mixed = out.path().join("mixed");
    let stderr = compare(
        &[("MegaPose", &run_dirs[0]), ("MegaPose-loc", &run_dirs[2])],
        &mixed,
    );
    let md = std::fs::read_to_string(mixed.join("detection_ap.md")).unwrap();
    assert!(md.contains("Another task than the ADD(-S) tables"), "{md}");
    assert!(mixed.join("occlusion.md").is_file());
    assert!(
        stderr.contains("occlusion: the detection runs (MegaPose) are in detection_ap.md, scored by another task"),
        "{stderr}"
    );
}
