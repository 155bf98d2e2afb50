//! Target sets as data ([`TargetSet`]): which (image, object, count)
//! triples a run scores. A reader gives its layout's own set (BOP'19 for
//! the BOP layout, the classic split for `Linemod_preprocessed`);
//! [`select_targets`] puts another in its place.
//!
//! - `bop19`: `test_targets_bop19.json` of a BOP dataset.
//! - `classic`: the classic LINEMOD test split, the per-object frame lists
//!   that DenseFusion's `test.txt`, PVNet and BB8 use. No public copy of
//!   the lists was found to ship, so they are read from a user's
//!   `Linemod_preprocessed/data/NN/test.txt` ([`parse_split_list`]).
//! - `all`: every annotated instance of the scenes read (the 1214-frame
//!   Occlusion LINEMOD set that the Occlusion papers score).
//! - a file: targets in BOP's format (`[{scene_id, im_id, obj_id,
//!   inst_count}]`).
//! - `keyframes:FILE`: YCB-Video's keyframes (`image_sets/keyframe.txt` of
//!   a YCB-Video copy, `VVVV/FFFFFF` per line: video `VVVV` is the BOP
//!   scene, frame `FFFFFF` the image), every annotated object of each.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Dataset, ImageGt, ImageId, ObjectInfo, Target};
use crate::error::{Error, Result, read_file};

/// A set of evaluation targets.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetSet {
    /// The BOP'19 targets (`test_targets_bop19.json`).
    Bop19,
    /// The classic LINEMOD test split (`test.txt` of each object folder).
    Classic,
    /// Every annotated instance of the scenes read.
    All,
    /// Targets in BOP's format, from this file.
    File(PathBuf),
    /// YCB-Video's keyframes listed in this `keyframe.txt`.
    Keyframes(PathBuf),
    /// The training split's instances that are at least 10 % visible.
    Training,
}

impl TargetSet {
    /// Parses `bop19`, `classic`, `all`, `keyframes:FILE`, or a path to a
    /// targets file; an empty text is an error that lists them.
    pub fn parse(text: &str) -> Result<TargetSet> {
        Ok(match text {
            "" => {
                return Err(Error::unknown_name(
                    "targets",
                    text,
                    "target sets",
                    &[
                        "bop19",
                        "classic",
                        "all",
                        "keyframes:FILE",
                        "a BOP targets FILE",
                    ],
                ));
            }
            "bop19" => TargetSet::Bop19,
            "classic" => TargetSet::Classic,
            "all" => TargetSet::All,
            text => match text.strip_prefix("keyframes:") {
                Some(path) => TargetSet::Keyframes(PathBuf::from(path)),
                None => TargetSet::File(PathBuf::from(text)),
            },
        })
    }

    /// The short name in outputs (`bop19`, `classic`, `all`, `file NAME`,
    /// `training`): equal names are the same set.
    pub fn name(&self) -> String {
        match self {
            TargetSet::Bop19 => "bop19".to_string(),
            TargetSet::Classic => "classic".to_string(),
            TargetSet::All => "all".to_string(),
            TargetSet::File(path) => format!(
                "file {}",
                path.file_name().map_or_else(
                    || path.display().to_string(),
                    |n| n.to_string_lossy().into_owned()
                )
            ),
            TargetSet::Keyframes(_) => "keyframes".to_string(),
            TargetSet::Training => "training".to_string(),
        }
    }

    /// The set in words, as tables and notes name it.
    pub fn describe(&self) -> String {
        match self {
            TargetSet::Bop19 => "BOP'19 targets".to_string(),
            TargetSet::Classic => "classic LINEMOD test split".to_string(),
            TargetSet::All => "every annotated frame".to_string(),
            TargetSet::File(path) => format!("targets of {}", path.display()),
            TargetSet::Keyframes(path) => {
                format!("YCB-Video keyframes of {}", path.display())
            }
            TargetSet::Training => "training instances at least 10 % visible".to_string(),
        }
    }
}

/// One record of a BOP targets file.
#[derive(Deserialize)]
pub(crate) struct TargetRecord {
    pub(crate) scene_id: u32,
    im_id: u32,
    obj_id: u32,
    inst_count: u32,
}

/// Parses a split list (`test.txt`): one frame number per non-empty line
/// (`path` names the file in errors).
pub fn parse_split_list(path: &Path, text: &str) -> Result<Vec<u32>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| {
            l.trim().parse::<u32>().map_err(|_| {
                Error::data(
                    path,
                    format!("line {}: '{}' is not a frame number", n + 1, l.trim()),
                )
            })
        })
        .collect()
}

/// The targets of BOP target records (from `path`, named in errors),
/// checked against the images and objects read, sorted. With
/// `need_instances`, each target's image must annotate its object.
pub(crate) fn targets_from_records(
    path: &Path,
    records: &[TargetRecord],
    images: &BTreeMap<ImageId, ImageGt>,
    objects: &BTreeMap<u32, ObjectInfo>,
    need_instances: bool,
) -> Result<Vec<Target>> {
    let mut targets = Vec::with_capacity(records.len());
    for (i, t) in records.iter().enumerate() {
        let image = ImageId {
            scene_id: t.scene_id,
            im_id: t.im_id,
        };
        let what = format!(
            "target {i} (scene {}, image {}, object {})",
            t.scene_id, t.im_id, t.obj_id
        );
        let Some(gt) = images.get(&image) else {
            return Err(Error::data(
                path,
                format!("{what}: the dataset has no such image (scene_gt.json or gt.yml)"),
            ));
        };
        if !objects.contains_key(&t.obj_id) {
            return Err(Error::data(
                path,
                format!("{what}: the dataset's models info has no such object"),
            ));
        }
        if t.inst_count == 0 {
            return Err(Error::data(path, format!("{what}: inst_count is 0")));
        }
        if need_instances && !gt.instances.iter().any(|g| g.obj_id == t.obj_id) {
            return Err(Error::data(
                path,
                format!("{what}: the image has no ground truth of that object"),
            ));
        }
        targets.push(Target {
            image,
            obj_id: t.obj_id,
            inst_count: t.inst_count,
        });
    }
    targets.sort();
    if let Some(w) = targets
        .windows(2)
        .find(|w| w[0].image == w[1].image && w[0].obj_id == w[1].obj_id)
    {
        return Err(Error::data(
            path,
            format!(
                "scene {} image {} object {} is listed twice",
                w[0].image.scene_id, w[0].image.im_id, w[0].obj_id
            ),
        ));
    }
    Ok(targets)
}

/// Parses a BOP targets file's bytes (`path` names it in errors) into
/// targets of `dataset`.
pub fn parse_targets_file(path: &Path, bytes: &[u8], dataset: &Dataset) -> Result<Vec<Target>> {
    let records: Vec<TargetRecord> = serde_json::from_slice(bytes)
        .map_err(|e| Error::data(path, format!("malformed JSON: {e}")))?;
    targets_from_records(path, &records, &dataset.images, &dataset.objects, true)
}

/// The targets of YCB-Video's keyframes (`keyframe.txt`'s bytes; `path`
/// names it in errors): every annotated object of each frame. Every frame
/// must be in the dataset: a part of the set scored under its name would
/// not be the keyframes' score.
fn keyframe_targets(path: &Path, bytes: &[u8], dataset: &Dataset) -> Result<Vec<Target>> {
    let text = std::str::from_utf8(bytes).map_err(|_| Error::data(path, "is not UTF-8 text"))?;
    let mut frames = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let frame = line.split_once('/').and_then(|(video, frame)| {
            Some(ImageId {
                scene_id: video.parse().ok()?,
                im_id: frame.parse().ok()?,
            })
        });
        frames.push(frame.ok_or_else(|| {
            Error::data(
                path,
                format!("line {}: '{line}' is not VIDEO/FRAME (0048/000001)", n + 1),
            )
        })?);
    }
    let missing: Vec<&ImageId> = frames
        .iter()
        .filter(|f| !dataset.images.contains_key(f))
        .collect();
    if let Some(first) = missing.first() {
        return Err(Error::data(
            path,
            format!(
                "lists {} frames and the dataset has {} of them (the first missing: scene {} \
                 image {}); the keyframe set is scored whole, on YCB-Video's own test images",
                frames.len(),
                frames.len() - missing.len(),
                first.scene_id,
                first.im_id
            ),
        ));
    }
    frames.sort();
    frames.dedup();
    Ok(annotated_instances(dataset, frames.iter()))
}

/// Every annotated instance of the dataset's images whose object has a
/// model: one target per image and object, counting its instances.
fn every_annotated_instance(dataset: &Dataset) -> Vec<Target> {
    annotated_instances(dataset, dataset.images.keys())
}

/// The annotated instances of `images` whose object has a model: one
/// target per image and object, counting its instances.
fn annotated_instances<'a>(
    dataset: &Dataset,
    images: impl Iterator<Item = &'a ImageId>,
) -> Vec<Target> {
    let mut counts: BTreeMap<(ImageId, u32), u32> = BTreeMap::new();
    for (&image, gt) in images.map(|id| (id, &dataset.images[id])) {
        for g in gt
            .instances
            .iter()
            .filter(|g| dataset.objects.contains_key(&g.obj_id))
        {
            *counts.entry((image, g.obj_id)).or_default() += 1;
        }
    }
    counts
        .into_iter()
        .map(|((image, obj_id), inst_count)| Target {
            image,
            obj_id,
            inst_count,
        })
        .collect()
}

/// Puts the target set `set` in place of the dataset's own, or says why
/// this dataset cannot give it.
pub fn select_targets(dataset: &mut Dataset, set: &TargetSet) -> Result<()> {
    if *set == dataset.target_set {
        return Ok(());
    }
    let unavailable = |problem: String| Error::Setting {
        setting: "targets",
        value: set.name(),
        problem,
    };
    let targets = match set {
        TargetSet::Bop19 => {
            return Err(unavailable(format!(
                "is not in the {} layout (no test_targets_bop19.json; its targets are the {})",
                dataset.format,
                dataset.target_set.describe()
            )));
        }
        TargetSet::Classic => {
            return Err(unavailable(format!(
                "is read from DenseFusion's Linemod_preprocessed (data/NN/test.txt), and this is \
                 a {} dataset: no public copy of the per-object lists ships with posebench; score \
                 a Linemod_preprocessed folder, or give the targets as a BOP targets file",
                dataset.format
            )));
        }
        TargetSet::Training => {
            return Err(unavailable("come with the training split only".to_string()));
        }
        TargetSet::All if dataset.target_set == TargetSet::Classic => {
            return Err(unavailable(
                "is not in Linemod_preprocessed, which holds the classic split's frames only \
                 (every annotated LINEMOD frame includes its training frames)"
                    .to_string(),
            ));
        }
        TargetSet::All => every_annotated_instance(dataset),
        TargetSet::File(path) => parse_targets_file(path, &read_file(path)?, dataset)?,
        TargetSet::Keyframes(path) => keyframe_targets(path, &read_file(path)?, dataset)?,
    };
    if targets.is_empty() {
        return Err(unavailable("holds no targets".to_string()));
    }
    dataset.targets = targets;
    dataset.target_set = set.clone();
    Ok(())
}
