//! The BOP dataset layout (every dataset of the catalogue, a BOP folder of
//! another name, and the project's synthetic data).
//!
//! Files read, with the names the dataset's [`DatasetParams`] give:
//! `models/models_info.json` and `models/obj_{id:06}.ply`, `models_eval/`
//! (optional, same files), the camera file (`camera.json`,
//! `camera_primesense.json`; optional, the image size), the targets file,
//! and per target scene of the split folder (`test`, `test_primesense`)
//! `scene_gt.json`, `scene_gt_info.json` (optional: visible fractions) and
//! `scene_camera.json` (per-image `cam_K` and `depth_scale`), or their
//! `_{sensor}` names in a multi-sensor layout; the images of the evaluated
//! modality (`rgb/`, `gray/`), `depth/` and `mask_visib/`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde::de::DeserializeOwned;

use super::records::{CameraRecord, ModelInfoRecord, PoseRecord, camera_matrix, gt_pose, parse_id};
use super::targets::{TargetRecord, TargetSet, targets_from_records};
use super::{
    Dataset, DatasetKind, DatasetParams, DatasetReader, FolderFiles, GtInstance, ImageFiles,
    ImageGt, ImageId, ImageLayout, ObjectInfo, ObjectModel, Split, Target, read_provenance,
};
use crate::error::{Error, Result, read_file};
use crate::math::Camera;

/// Name of the targets file of the BOP'19 protocol.
pub const TARGETS_FILE: &str = "test_targets_bop19.json";

/// Reader of BOP datasets.
pub struct BopReader;

#[derive(Deserialize)]
struct GtInfoRecord {
    visib_fract: f64,
}

#[derive(Deserialize)]
struct ImageSizeRecord {
    width: u32,
    height: u32,
}

/// Reads and deserializes a JSON file, naming the file, line and column in errors.
pub(crate) fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read_file(path)?;
    serde_json::from_slice(&bytes).map_err(|e| Error::data(path, format!("malformed JSON: {e}")))
}

/// Reads one model folder's info and mesh paths.
fn read_models(dir: &Path) -> Result<BTreeMap<u32, ObjectModel>> {
    let info_path = dir.join("models_info.json");
    let records: BTreeMap<String, ModelInfoRecord> = read_json(&info_path)?;
    let mut models = BTreeMap::new();
    for (key, record) in records {
        let id = parse_id(&info_path, &key)?;
        let info = record.into_info(&info_path, &key)?;
        let path = dir.join(format!("obj_{id:06}.ply"));
        if !path.is_file() {
            return Err(Error::read(
                &path,
                std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "model listed in models_info.json is missing",
                ),
            ));
        }
        models.insert(id, ObjectModel { path, info });
    }
    if models.is_empty() {
        return Err(Error::data(&info_path, "lists no objects"));
    }
    Ok(models)
}

impl DatasetReader for BopReader {
    fn name(&self) -> &'static str {
        "bop"
    }

    fn detect(&self, root: &Path) -> bool {
        root.join("models").join("models_info.json").is_file()
    }

    fn read(&self, root: &Path, kind: DatasetKind, split: Split) -> Result<Dataset> {
        let provenance = read_provenance(root)?;
        let full = read_models(&root.join("models"))?;
        let eval_dir = root.join("models_eval");
        let mut eval = if eval_dir.join("models_info.json").is_file() {
            read_models(&eval_dir)?
        } else {
            BTreeMap::new()
        };
        let objects = full
            .into_iter()
            .map(|(id, full)| {
                (
                    id,
                    ObjectInfo {
                        id,
                        full,
                        eval: eval.remove(&id),
                        label: provenance
                            .as_ref()
                            .and_then(|p| p.object_names.get(&id).cloned()),
                        catalogue_name: kind.object_name(id),
                    },
                )
            })
            .collect::<BTreeMap<_, _>>();

        let params = kind.params();
        let size = image_size(root, params)?;
        let mut images = BTreeMap::new();
        let targets = match split {
            Split::Test => read_test_targets(root, params, &objects, size, &mut images)?,
            Split::Train => read_train_targets(root, params, size, &mut images)?,
        };
        Ok(Dataset {
            root: root.to_path_buf(),
            format: self.name(),
            kind,
            objects,
            images,
            targets,
            target_set: match split {
                Split::Test => TargetSet::Bop19,
                Split::Train => TargetSet::Training,
            },
            split,
            provenance,
        })
    }
}

/// The image size `(width, height)`: the dataset's camera file's, else the
/// catalogue's.
fn image_size(root: &Path, params: &DatasetParams) -> Result<(u32, u32)> {
    let path = root.join(params.camera_file);
    if path.is_file() {
        let size: ImageSizeRecord = read_json(&path)?;
        return Ok((size.width, size.height));
    }
    params.image_size.ok_or_else(|| {
        Error::read(
            &path,
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "a dataset of no known name needs its camera file for the image size",
            ),
        )
    })
}

/// Reads the scenes that `test_targets_bop19.json` names, and its targets.
fn read_test_targets(
    root: &Path,
    params: &DatasetParams,
    objects: &BTreeMap<u32, ObjectInfo>,
    size: (u32, u32),
    images: &mut BTreeMap<ImageId, ImageGt>,
) -> Result<Vec<Target>> {
    let targets_path = root.join(TARGETS_FILE);
    let target_records: Vec<TargetRecord> = read_json(&targets_path)?;
    let mut scene_ids: Vec<u32> = target_records.iter().map(|t| t.scene_id).collect();
    scene_ids.sort_unstable();
    scene_ids.dedup();
    let split_dir = root.join(params.test_split);
    for scene_id in scene_ids {
        read_scene(
            &split_dir.join(format!("{scene_id:06}")),
            scene_id,
            &params.images,
            size,
            images,
        )?;
    }
    targets_from_records(&targets_path, &target_records, images, objects, false)
}

/// Reads every scene of `train/`; every instance that is at least 10 %
/// visible (or of unknown visibility) is a target.
fn read_train_targets(
    root: &Path,
    params: &DatasetParams,
    size: (u32, u32),
    images: &mut BTreeMap<ImageId, ImageGt>,
) -> Result<Vec<Target>> {
    let dir = root.join(params.train_split);
    let gt_file = params.images.scene_file("scene_gt");
    let entries = std::fs::read_dir(&dir).map_err(|e| Error::read(&dir, e))?;
    let mut scene_ids = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::read(&dir, e))?;
        if let Some(id) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.parse::<u32>().ok())
            && entry.path().join(&gt_file).is_file()
        {
            scene_ids.push(id);
        }
    }
    scene_ids.sort_unstable();
    if scene_ids.is_empty() {
        return Err(Error::data(
            &dir,
            format!("has no scene folder with a {gt_file}"),
        ));
    }
    for &scene_id in &scene_ids {
        read_scene(
            &dir.join(format!("{scene_id:06}")),
            scene_id,
            &params.images,
            size,
            images,
        )?;
    }
    let mut counts: BTreeMap<(ImageId, u32), u32> = BTreeMap::new();
    for (&image, gt) in images.iter() {
        for g in &gt.instances {
            if g.visib_fract.is_none_or(|v| v >= 0.1) {
                *counts.entry((image, g.obj_id)).or_default() += 1;
            }
        }
    }
    Ok(counts
        .into_iter()
        .map(|((image, obj_id), inst_count)| Target {
            image,
            obj_id,
            inst_count,
        })
        .collect())
}

/// Reads one scene folder's ground truth into `images`.
fn read_scene(
    dir: &Path,
    scene_id: u32,
    layout: &ImageLayout,
    (width, height): (u32, u32),
    images: &mut BTreeMap<ImageId, ImageGt>,
) -> Result<()> {
    let gt_path = dir.join(layout.scene_file("scene_gt"));
    let gt: BTreeMap<String, Vec<PoseRecord>> = read_json(&gt_path)?;
    let info_path: PathBuf = dir.join(layout.scene_file("scene_gt_info"));
    let info: Option<BTreeMap<String, Vec<GtInfoRecord>>> = if info_path.is_file() {
        Some(read_json(&info_path)?)
    } else {
        None
    };
    let camera_path = dir.join(layout.scene_file("scene_camera"));
    let cameras: BTreeMap<String, CameraRecord> = read_json(&camera_path)?;
    let image_files = FolderFiles::list(dir.join(layout.folder(layout.modality)));
    let depth_files = FolderFiles::list(dir.join(layout.folder("depth")));
    let mask_files = FolderFiles::list(dir.join(layout.folder("mask_visib")));
    for (key, records) in gt {
        let im_id = parse_id(&gt_path, &key)?;
        let camera = cameras.get(&key).ok_or_else(|| {
            Error::data(
                &camera_path,
                format!("has no camera for image {key} of scene_gt.json"),
            )
        })?;
        let camera = Camera {
            k: camera_matrix(&camera_path, &format!("image {key}"), &camera.cam_k)?,
            width,
            height,
            depth_scale: camera.depth_scale,
        };
        let visib = match &info {
            Some(info) => {
                let list = info.get(&key).ok_or_else(|| {
                    Error::data(
                        &info_path,
                        format!("has no entry for image {key} of scene_gt.json"),
                    )
                })?;
                if list.len() != records.len() {
                    return Err(Error::data(
                        &info_path,
                        format!(
                            "image {key} has {} entries but scene_gt.json has {}",
                            list.len(),
                            records.len()
                        ),
                    ));
                }
                list.iter().map(|r| Some(r.visib_fract)).collect()
            }
            None => vec![None; records.len()],
        };
        let mut instances = Vec::with_capacity(records.len());
        for (gt_id, (r, visib_fract)) in records.iter().zip(visib).enumerate() {
            let pose = gt_pose(
                &gt_path,
                &format!("image {key}, instance {gt_id}"),
                &r.cam_r_m2c,
                &r.cam_t_m2c,
            )?;
            instances.push(GtInstance {
                obj_id: r.obj_id,
                pose,
                visib_fract,
            });
        }
        let name = format!("{im_id:06}");
        let files = ImageFiles {
            // The layout's extension, else the other of PNG and JPEG (BOP's
            // PBR images are JPEG).
            rgb: std::iter::once(layout.image_ext)
                .chain(
                    ["png", "jpg"]
                        .into_iter()
                        .filter(|&e| e != layout.image_ext),
                )
                .find_map(|ext| image_files.file(&format!("{name}.{ext}"))),
            depth: depth_files.file(&format!("{name}.{}", layout.depth_ext)),
            visible_masks: (0..instances.len())
                .map(|gt_id| mask_files.file(&format!("{name}_{gt_id:06}.png")))
                .collect(),
        };
        images.insert(
            ImageId { scene_id, im_id },
            ImageGt {
                camera,
                instances,
                files,
            },
        );
    }
    Ok(())
}
