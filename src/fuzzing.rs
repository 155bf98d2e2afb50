//! Entry points of the fuzz targets in `fuzz/` (cargo fuzz, libFuzzer).
//!
//! Each [`FuzzTarget`] hands arbitrary bytes to one of the project's readers
//! the way the command line meets them: as a file, inside a small valid
//! dataset where the reader needs one. It then uses what was read (scores it,
//! or scores estimates against it), so a value that parses but breaks a later
//! step is found too. A reader may refuse an input with an error; it must
//! never panic, hang, or allocate from a size field it has not checked.
//!
//! Targets that read one of several files take the first input byte as the
//! choice of file (modulo the number of files) and the rest as its content.
//! `tests/suite/fuzz_corpus.rs` replays the seed corpus (`fuzz/corpus/`) and every
//! past finding (`fuzz/regressions/`) through these same entry points.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::compare::{CompareSettings, TABLE_FORMATS, compare, read_run};
use crate::dataset::{
    Dataset, DatasetKind, ImageId, TargetSet, open_dataset, parse_split_list, select_targets,
};
use crate::error::{Error, Result, read_text};
use crate::estimates::check::{CheckScope, check_results_bytes};
use crate::estimates::{Estimate, open_bop_results, read_bop_results};
use crate::evaluation::detection::{MAX_ESTIMATES_PER_IMAGE, evaluate_detection};
use crate::evaluation::evaluate;
use crate::image_io::{read_depth_image, read_mask_png, read_rgb, read_segnet_label};
use crate::job::journal::{JOURNAL_FILE, Journal, read_journal};
use crate::keypoints::KeypointsFile;
use crate::mesh::load_mesh;
use crate::output::{Existing, publish};
use crate::progress::Silent;
use crate::protocol::Protocol;
use crate::published::parse_published;
use crate::report::{RunContext, run_files};
use crate::run_dir::{ERRORS_FILE, read_errors};

/// One fuzz target: a reader and the files it reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FuzzTarget {
    /// A PLY mesh (ASCII or binary; the header decides).
    Ply,
    /// A Wavefront OBJ mesh.
    Obj,
    /// One JSON file of a BOP dataset.
    BopJson,
    /// One file of a `Linemod_preprocessed` dataset (`gt.yml`, `info.yml`,
    /// `models_info.yml`, `test.txt`).
    LinemodYaml,
    /// A BOP results CSV, checked (`check-results`) and scored against the
    /// small dataset for both tasks: detection (repeated rows kept) and
    /// localization.
    ResultsCsv,
    /// A PNG read as a depth image, a mask and an RGB image.
    Png,
    /// A keypoints JSON file (`prepare-data keypoints`).
    KeypointsJson,
    /// A run directory's `summary.json` or `targets.csv` (compare-methods),
    /// its `errors.csv` (visualize), or a published-results CSV.
    RunFiles,
    /// A run's journal (`run-eval --resume`, `merge`), read and then opened
    /// to resume.
    Journal,
    /// A target set: a BOP targets file (`--targets FILE`) put in place of
    /// the small dataset's targets, or a split list (`test.txt`) of the small
    /// `Linemod_preprocessed`; either scored under every protocol.
    Targets,
    /// A segmentation label of DenseFusion's `segnet_results` (`--masks`).
    SegnetLabel,
    /// A published-results CSV, put beside a run in both comparison tables
    /// (the protocol marks included).
    Published,
}

impl FuzzTarget {
    /// Every target.
    pub const ALL: [FuzzTarget; 12] = [
        FuzzTarget::Ply,
        FuzzTarget::Obj,
        FuzzTarget::BopJson,
        FuzzTarget::LinemodYaml,
        FuzzTarget::ResultsCsv,
        FuzzTarget::Png,
        FuzzTarget::KeypointsJson,
        FuzzTarget::RunFiles,
        FuzzTarget::Journal,
        FuzzTarget::Targets,
        FuzzTarget::SegnetLabel,
        FuzzTarget::Published,
    ];

    /// The target's name: its binary in `fuzz/` and its corpus folder.
    pub fn name(self) -> &'static str {
        match self {
            FuzzTarget::Ply => "ply",
            FuzzTarget::Obj => "obj",
            FuzzTarget::BopJson => "bop_json",
            FuzzTarget::LinemodYaml => "linemod_yaml",
            FuzzTarget::ResultsCsv => "results_csv",
            FuzzTarget::Png => "png",
            FuzzTarget::KeypointsJson => "keypoints_json",
            FuzzTarget::RunFiles => "run_files",
            FuzzTarget::Journal => "journal",
            FuzzTarget::Targets => "targets",
            FuzzTarget::SegnetLabel => "segnet_label",
            FuzzTarget::Published => "published",
        }
    }

    /// Feeds `data` to the target's reader. `Err` is the reader refusing the
    /// input, which is fine; a panic is a finding.
    pub fn run(self, data: &[u8]) -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::write(std::env::temp_dir(), e))?;
        let dir = dir.path();
        match self {
            FuzzTarget::Ply => load_mesh(&put(dir, "model.ply", data)?).map(drop),
            FuzzTarget::Obj => load_mesh(&put(dir, "model.obj", data)?).map(drop),
            FuzzTarget::BopJson => {
                let (file, content) = choose(BOP_FILES, data);
                let root = write_fixture(dir, BOP_FIXTURE)?;
                put(&root, file, content)?;
                score_ground_truth(&open_dataset(&root, FIXTURE_KIND)?)
            }
            FuzzTarget::LinemodYaml => {
                let (file, content) = choose(LINEMOD_FILES, data);
                let root = write_fixture(dir, LINEMOD_FIXTURE)?;
                put(&root, file, content)?;
                score_ground_truth(&open_dataset(&root, FIXTURE_KIND)?)
            }
            FuzzTarget::ResultsCsv => {
                let dataset = open_dataset(&write_fixture(dir, BOP_FIXTURE)?, FIXTURE_KIND)?;
                let path = put(dir, "results.csv", data)?;
                let settings = Protocol::BOP.settings(&dataset, 0);
                // The checks, the detection task's reader (repeated rows
                // kept) and scoring, then the localization task's.
                let images: BTreeSet<ImageId> = dataset.images.keys().copied().collect();
                let scope = CheckScope {
                    dataset: &dataset,
                    target_images: &images,
                    targets_name: "the fixture's images",
                    per_image_limit: Some(MAX_ESTIMATES_PER_IMAGE),
                };
                drop(check_results_bytes(&path, data, &scope).report(20));
                let mut estimates = open_bop_results(&path)?.keep_repeats();
                let detection = evaluate_detection(
                    &dataset,
                    &settings,
                    &images,
                    &mut estimates,
                    &path,
                    &Silent,
                );
                let estimates = read_bop_results(&path)?;
                let localization = evaluate(&dataset, &estimates, &path, &settings, &Silent);
                detection.and(localization).map(drop)
            }
            FuzzTarget::Png => {
                let path = put(dir, "image.png", data)?;
                // As the datasets read them (the camera's size), and of any size.
                let sized = read_depth_image(&path, 0.1, Some((8, 6)));
                let depth = read_depth_image(&path, 0.1, None);
                let mask = read_mask_png(&path, None);
                let rgb = read_rgb(&path, None);
                sized.and(depth).and(mask).and(rgb).map(drop)
            }
            FuzzTarget::KeypointsJson => {
                KeypointsFile::read(&put(dir, "keypoints.json", data)?).map(|k| drop(k.to_json()))
            }
            FuzzTarget::RunFiles => {
                let (file, content) = choose(RUN_FILES, data);
                if file == "published.csv" {
                    let path = put(dir, file, content)?;
                    return parse_published(&path, &read_text(&path)?).map(drop);
                }
                let run = write_fixture_run(dir)?;
                let path = put(&run, file, content)?;
                if file == ERRORS_FILE {
                    return read_errors(&path).map(drop);
                }
                read_run("fuzzed", &run).map(drop)
            }
            FuzzTarget::Journal => {
                let path = put(dir, JOURNAL_FILE, data)?;
                let content = read_journal(&path)?;
                Journal::resume(&path, &content.header).map(drop)
            }
            FuzzTarget::Targets => {
                let (file, content) = choose(TARGET_FILES, data);
                let dataset = if file == "targets.json" || file == "keyframe.txt" {
                    let mut dataset =
                        open_dataset(&write_fixture(dir, BOP_FIXTURE)?, FIXTURE_KIND)?;
                    let path = put(dir, file, content)?;
                    let set = match file {
                        "keyframe.txt" => TargetSet::Keyframes(path),
                        _ => TargetSet::File(path),
                    };
                    select_targets(&mut dataset, &set)?;
                    dataset
                } else {
                    let root = write_fixture(dir, LINEMOD_FIXTURE)?;
                    let path = put(&root, file, content)?;
                    parse_split_list(&path, &read_text(&path)?)?;
                    open_dataset(&root, FIXTURE_KIND)?
                };
                let estimates = ground_truth_estimates(&dataset);
                for protocol in Protocol::all() {
                    let mut settings = protocol.settings(&dataset, 0);
                    settings.targets = dataset.target_set.clone();
                    evaluate(&dataset, &estimates, &dataset.root, &settings, &Silent)?;
                }
                Ok(())
            }
            FuzzTarget::SegnetLabel => {
                let path = put(dir, "0000_label.png", data)?;
                let sized = read_segnet_label(&path, Some((8, 6)));
                read_segnet_label(&path, None).and(sized).map(drop)
            }
            FuzzTarget::Published => {
                let path = put(dir, "published.csv", data)?;
                let published = parse_published(&path, &read_text(&path)?)?;
                let run = read_run("fuzzed", &write_fixture_run(dir)?)?;
                let settings = CompareSettings {
                    metric: None,
                    resamples: 10,
                    seed: 0,
                    allow_mixed: false,
                    strict_protocol: false,
                };
                for table in compare(&published, &[run], &settings)? {
                    for format in TABLE_FORMATS {
                        format.render(&table);
                    }
                }
                Ok(())
            }
        }
    }
}

/// Splits `data` into the file its first byte picks and the rest.
fn choose<'a>(files: &[&'static str], data: &'a [u8]) -> (&'static str, &'a [u8]) {
    match data.split_first() {
        Some((&pick, rest)) => (files[usize::from(pick) % files.len()], rest),
        None => (files[0], data),
    }
}

/// Writes `bytes` to `dir/name` (folders created) and returns the path.
fn put(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf> {
    let path = dir.join(name);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::write(parent, e))?;
    }
    std::fs::write(&path, bytes).map_err(|e| Error::write(&path, e))?;
    Ok(path)
}

/// Writes a fixture's files under `dir/dataset` and returns that folder.
fn write_fixture(dir: &Path, files: &[(&str, &str)]) -> Result<PathBuf> {
    let root = dir.join("dataset");
    for (name, content) in files {
        put(&root, name, content.as_bytes())?;
    }
    Ok(root)
}

/// Scores the ground truth of `dataset` as its own estimates, which uses
/// every value the reader accepted (poses, cameras, models, symmetries).
fn score_ground_truth(dataset: &Dataset) -> Result<()> {
    let estimates = ground_truth_estimates(dataset);
    let settings = Protocol::BOP.settings(dataset, 0);
    evaluate(dataset, &estimates, &dataset.root, &settings, &Silent).map(drop)
}

/// Every ground-truth pose of `dataset` as an estimate of score 1.
fn ground_truth_estimates(dataset: &Dataset) -> Vec<Estimate> {
    dataset
        .images
        .iter()
        .flat_map(|(&image, gt)| {
            gt.instances.iter().map(move |g| Estimate {
                image,
                obj_id: g.obj_id,
                score: 1.0,
                pose: g.pose,
                time: -1.0,
                line: 0,
            })
        })
        .collect()
}

/// Writes a valid run directory (the fixture's ground truth scored) under
/// `dir/run` and returns it.
fn write_fixture_run(dir: &Path) -> Result<PathBuf> {
    let dataset = open_dataset(&write_fixture(dir, BOP_FIXTURE)?, FIXTURE_KIND)?;
    let estimates = ground_truth_estimates(&dataset);
    let settings = Protocol::BOP.settings(&dataset, 0);
    let evaluation = evaluate(&dataset, &estimates, &dataset.root, &settings, &Silent)?;
    let run = dir.join("run");
    let files = run_files(&RunContext {
        evaluation: &evaluation,
        dataset: &dataset,
        backend: "poses:ground-truth".to_string(),
        poses_file: None,
        shard: None,
        pipeline: None,
        warnings: &[],
    })?;
    publish(&files, &run, Existing::Update)?;
    Ok(run)
}

/// The kind the fixtures are read as (their folder names do not tell).
const FIXTURE_KIND: Option<DatasetKind> = Some(DatasetKind::LMO);

/// The files of [`BOP_FIXTURE`] that the BOP JSON target replaces.
const BOP_FILES: &[&str] = &[
    "camera.json",
    "models/models_info.json",
    "test_targets_bop19.json",
    "test/000001/scene_gt.json",
    "test/000001/scene_gt_info.json",
    "test/000001/scene_camera.json",
];

/// The files of [`LINEMOD_FIXTURE`] that the Linemod target replaces.
const LINEMOD_FILES: &[&str] = &[
    "data/01/gt.yml",
    "data/01/info.yml",
    "models/models_info.yml",
    "data/01/test.txt",
];

/// The files of the targets target: a BOP targets file, the split list of
/// [`LINEMOD_FIXTURE`], or a YCB-Video keyframe list of [`BOP_FIXTURE`]'s
/// frames.
const TARGET_FILES: &[&str] = &["targets.json", "data/01/test.txt", "keyframe.txt"];

/// The files the run-files target replaces (the last is read alone).
const RUN_FILES: &[&str] = &["summary.json", "targets.csv", "published.csv", "errors.csv"];

/// A tetrahedron, 10 mm a side, as an ASCII PLY.
const TETRAHEDRON_PLY: &str = "ply\nformat ascii 1.0\nelement vertex 4\n\
property float x\nproperty float y\nproperty float z\nelement face 4\n\
property list uchar int vertex_indices\nend_header\n\
0 0 0\n10 0 0\n0 10 0\n0 0 10\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

/// The smallest BOP test set: one symmetric object, one image with two
/// instances of it, one target.
const BOP_FIXTURE: &[(&str, &str)] = &[
    (
        "camera.json",
        r#"{"cx": 32.0, "cy": 24.0, "depth_scale": 1.0, "fx": 60.0, "fy": 60.0, "height": 48, "width": 64}"#,
    ),
    (
        "models/models_info.json",
        r#"{"1": {"diameter": 14.142135623730951, "min_x": 0.0, "min_y": 0.0, "min_z": 0.0, "size_x": 10.0, "size_y": 10.0, "size_z": 10.0,
 "symmetries_discrete": [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]],
 "symmetries_continuous": [{"axis": [0.0, 0.0, 1.0], "offset": [0.0, 0.0, 0.0]}]}}"#,
    ),
    ("models/obj_000001.ply", TETRAHEDRON_PLY),
    (
        "test_targets_bop19.json",
        r#"[{"scene_id": 1, "im_id": 0, "obj_id": 1, "inst_count": 2}]"#,
    ),
    (
        "test/000001/scene_gt.json",
        r#"{"0": [{"cam_R_m2c": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], "cam_t_m2c": [0.0, 0.0, 200.0], "obj_id": 1},
 {"cam_R_m2c": [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], "cam_t_m2c": [20.0, 5.0, 250.0], "obj_id": 1}]}"#,
    ),
    (
        "test/000001/scene_gt_info.json",
        r#"{"0": [{"visib_fract": 1.0}, {"visib_fract": 0.5}]}"#,
    ),
    (
        "test/000001/scene_camera.json",
        r#"{"0": {"cam_K": [60.0, 0.0, 32.0, 0.0, 60.0, 24.0, 0.0, 0.0, 1.0], "depth_scale": 1.0}}"#,
    ),
];

/// The smallest `Linemod_preprocessed`: object 1, two test frames.
const LINEMOD_FIXTURE: &[(&str, &str)] = &[
    (
        "models/models_info.yml",
        "1:\n  diameter: 14.142135623730951\n  symmetries_discrete:\n  - [0, 1, 0, 0, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 0, 1]\n",
    ),
    ("models/obj_01.ply", TETRAHEDRON_PLY),
    ("data/01/test.txt", "0000\n0003\n"),
    (
        "data/01/gt.yml",
        "0:\n- cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n  cam_t_m2c: [0, 0, 200]\n  obj_bb: [0, 0, 10, 10]\n  obj_id: 1\n\
3:\n- cam_R_m2c: [0, -1, 0, 1, 0, 0, 0, 0, 1]\n  cam_t_m2c: [20, 5, 250]\n  obj_bb: [0, 0, 10, 10]\n  obj_id: 1\n",
    ),
    (
        "data/01/info.yml",
        "0:\n  cam_K: [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0]\n  depth_scale: 1.0\n\
3:\n  cam_K: [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0]\n  depth_scale: 1.0\n",
    ),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fixture_is_valid_and_scores() {
        let dir = tempfile::tempdir().unwrap();
        for fixture in [BOP_FIXTURE, LINEMOD_FIXTURE] {
            let sub = tempfile::tempdir_in(dir.path()).unwrap();
            score_ground_truth(
                &open_dataset(&write_fixture(sub.path(), fixture).unwrap(), FIXTURE_KIND).unwrap(),
            )
            .unwrap();
        }
        write_fixture_run(dir.path()).unwrap();
    }

    #[test]
    fn the_first_byte_picks_the_file() {
        assert_eq!(choose(RUN_FILES, b"\x01abc"), ("targets.csv", &b"abc"[..]));
        assert_eq!(choose(RUN_FILES, b"\x06"), ("published.csv", &b""[..]));
        assert_eq!(choose(RUN_FILES, b"\x03x"), ("errors.csv", &b"x"[..]));
        assert_eq!(choose(RUN_FILES, b""), ("summary.json", &b""[..]));
    }
}
