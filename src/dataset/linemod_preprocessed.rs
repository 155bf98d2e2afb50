//! DenseFusion's `Linemod_preprocessed` layout.
//!
//! Files read: `models/models_info.yml` and `models/obj_{id:02}.ply`, and per
//! object folder `data/{id:02}/`: `test.txt` (test frame numbers), `gt.yml`
//! (per frame a list of `{cam_R_m2c, cam_t_m2c, obj_bb, obj_id}`) and
//! `info.yml` (per frame `{cam_K, depth_scale}`).
//!
//! Each object folder is one scene whose id is the folder number; its targets
//! are the test frames, one instance of the folder's object each. A frame's
//! pose of that object is the entry whose `obj_id` equals the folder number:
//! this is DenseFusion's folder-02 rule (folder `02` holds the poses of every
//! LM-O object, and benchvise is the one with `obj_id == 2`), applied to all
//! folders. The layout has no visible fractions and no evaluation models.

use std::collections::BTreeMap;
use std::path::Path;

use serde::de::DeserializeOwned;

use super::records::{CameraRecord, ModelInfoRecord, PoseRecord, camera_matrix, gt_pose};
use super::{
    Dataset, DatasetKind, DatasetReader, FolderFiles, GtInstance, ImageFiles, ImageGt, ImageId,
    ObjectInfo, ObjectModel, Split, Target, TargetSet, parse_split_list,
};
use crate::error::{Error, Result, read_text};
use crate::math::Camera;

/// Reader of DenseFusion's `Linemod_preprocessed`.
pub struct LinemodPreprocessedReader;

/// Reads and deserializes a YAML file, naming the file in errors.
fn read_yaml<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = read_text(path)?;
    serde_saphyr::from_str(&text).map_err(|e| Error::data(path, format!("malformed YAML: {e}")))
}

impl DatasetReader for LinemodPreprocessedReader {
    fn name(&self) -> &'static str {
        "linemod_preprocessed"
    }

    fn detect(&self, root: &Path) -> bool {
        root.join("data").is_dir() && root.join("models").join("models_info.yml").is_file()
    }

    fn read(&self, root: &Path, kind: DatasetKind, split: Split) -> Result<Dataset> {
        let info_path = root.join("models").join("models_info.yml");
        let records: BTreeMap<u32, ModelInfoRecord> = read_yaml(&info_path)?;
        let mut objects = BTreeMap::new();
        for (id, record) in records {
            let info = record.into_info(&info_path, &id.to_string())?;
            let path = root.join("models").join(format!("obj_{id:02}.ply"));
            if !path.is_file() {
                return Err(Error::read(
                    &path,
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "model listed in models_info.yml is missing",
                    ),
                ));
            }
            objects.insert(
                id,
                ObjectInfo {
                    id,
                    full: ObjectModel { path, info },
                    eval: None,
                    label: None,
                    catalogue_name: kind.object_name(id),
                },
            );
        }

        let mut images = BTreeMap::new();
        let mut targets = Vec::new();
        for &obj_id in objects.keys() {
            let dir = root.join("data").join(format!("{obj_id:02}"));
            if !dir.is_dir() {
                continue;
            }
            read_object_folder(&dir, obj_id, split, &mut images, &mut targets)?;
        }
        if targets.is_empty() {
            return Err(Error::data(
                root,
                format!(
                    "no data/NN folder with a {}.txt for any object of models_info.yml",
                    split.name()
                ),
            ));
        }
        targets.sort();
        Ok(Dataset {
            root: root.to_path_buf(),
            format: self.name(),
            kind,
            objects,
            images,
            targets,
            target_set: match split {
                Split::Test => TargetSet::Classic,
                Split::Train => TargetSet::Training,
            },
            split,
            provenance: None,
        })
    }
}

/// Reads the frames of one split (`test.txt` or `train.txt`) of one object folder.
fn read_object_folder(
    dir: &Path,
    obj_id: u32,
    split: Split,
    images: &mut BTreeMap<ImageId, ImageGt>,
    targets: &mut Vec<Target>,
) -> Result<()> {
    let test_path = dir.join(format!("{}.txt", split.name()));
    let frames = parse_split_list(&test_path, &read_text(&test_path)?)?;
    let gt_path = dir.join("gt.yml");
    let gt: BTreeMap<u32, Vec<PoseRecord>> = read_yaml(&gt_path)?;
    let info_path = dir.join("info.yml");
    let info: BTreeMap<u32, CameraRecord> = read_yaml(&info_path)?;
    let lm = Camera::linemod();
    let [rgb_files, depth_files, mask_files] =
        ["rgb", "depth", "mask"].map(|folder| FolderFiles::list(dir.join(folder)));
    for frame in frames {
        let records = gt.get(&frame).ok_or_else(|| {
            Error::data(
                &gt_path,
                format!("has no frame {frame} listed in {}.txt", split.name()),
            )
        })?;
        let cam = info
            .get(&frame)
            .ok_or_else(|| Error::data(&info_path, format!("has no frame {frame}")))?;
        let camera = Camera {
            k: camera_matrix(&info_path, &format!("frame {frame}"), &cam.cam_k)?,
            width: lm.width,
            height: lm.height,
            depth_scale: cam.depth_scale,
        };
        let mut instances = Vec::with_capacity(records.len());
        for (i, r) in records.iter().enumerate() {
            let pose = gt_pose(
                &gt_path,
                &format!("frame {frame}, entry {i}"),
                &r.cam_r_m2c,
                &r.cam_t_m2c,
            )?;
            instances.push(GtInstance {
                obj_id: r.obj_id,
                pose,
                visib_fract: None,
            });
        }
        let inst_count = instances.iter().filter(|g| g.obj_id == obj_id).count() as u32;
        if inst_count == 0 {
            return Err(Error::data(
                &gt_path,
                format!("frame {frame} has no pose with obj_id {obj_id}"),
            ));
        }
        let image = ImageId {
            scene_id: obj_id,
            im_id: frame,
        };
        let name = format!("{frame:04}.png");
        let mask = mask_files.file(&name);
        let files = ImageFiles {
            rgb: rgb_files.file(&name),
            depth: depth_files.file(&name),
            visible_masks: instances
                .iter()
                .map(|g| mask.clone().filter(|_| g.obj_id == obj_id))
                .collect(),
        };
        images.insert(
            image,
            ImageGt {
                camera,
                instances,
                files,
            },
        );
        targets.push(Target {
            image,
            obj_id,
            inst_count,
        });
    }
    Ok(())
}
