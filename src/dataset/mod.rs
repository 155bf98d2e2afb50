//! Datasets: object models, ground-truth poses, cameras and evaluation
//! targets, read from a folder by one [`DatasetReader`] per layout.
//!
//! Readers:
//! - [`BopReader`]: BOP datasets (`lm`, `lmo`, and the project's own
//!   synthetic data), `models/`, `models_eval/`, `test/<scene>/`.
//! - [`LinemodPreprocessedReader`]: DenseFusion's `Linemod_preprocessed`.
//!
//! [`open_dataset`] detects the layout.

mod bop;
pub mod bop_write;
mod linemod_preprocessed;

pub use bop::{BopReader, TARGETS_FILE};
pub use linemod_preprocessed::LinemodPreprocessedReader;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::image_io::{RgbImage, read_depth_png, read_mask_png, read_rgb};
use crate::math::{Camera, Pose, Vector3};

/// Which LINEMOD variant a dataset is; it decides the symmetric-object list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DatasetKind {
    /// LINEMOD (BOP `lm`, or DenseFusion's `Linemod_preprocessed`).
    Lm,
    /// Occlusion LINEMOD (BOP `lmo`).
    Lmo,
}

impl DatasetKind {
    /// The short name (`lm`, `lmo`).
    pub fn name(self) -> &'static str {
        match self {
            DatasetKind::Lm => "lm",
            DatasetKind::Lmo => "lmo",
        }
    }

    /// Parses `lm` or `lmo`.
    pub fn parse(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "lm" => Some(DatasetKind::Lm),
            "lmo" => Some(DatasetKind::Lmo),
            _ => None,
        }
    }

    /// The BOP toolkit's symmetric objects for this dataset (`lm`: bowl, cup,
    /// eggbox, glue; `lmo`: eggbox, glue). ADD(-S) uses ADD-S for these.
    pub fn bop_symmetric_object_ids(self) -> BTreeSet<u32> {
        match self {
            DatasetKind::Lm => [3, 7, 10, 11].into(),
            DatasetKind::Lmo => [10, 11].into(),
        }
    }

    /// Infers the kind from a dataset folder's name: `lm`, `lmo`, or
    /// `Linemod_preprocessed` (LINEMOD), case-insensitive.
    pub fn infer_from_folder(root: &Path) -> Option<Self> {
        let name = root.file_name()?.to_str()?.to_ascii_lowercase();
        match name.as_str() {
            "linemod_preprocessed" => Some(DatasetKind::Lm),
            other => DatasetKind::parse(other),
        }
    }
}

/// The name of a LINEMOD object id (1 to 15), as the papers write it.
pub fn linemod_object_name(obj_id: u32) -> Option<&'static str> {
    const NAMES: [&str; 15] = [
        "ape",
        "benchvise",
        "bowl",
        "cam",
        "can",
        "cat",
        "cup",
        "driller",
        "duck",
        "eggbox",
        "glue",
        "holepuncher",
        "iron",
        "lamp",
        "phone",
    ];
    NAMES.get((obj_id as usize).checked_sub(1)?).copied()
}

/// A continuous rotational symmetry of a model (BOP `symmetries_continuous`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContinuousSymmetry {
    /// The rotation axis (model frame).
    pub axis: Vector3,
    /// A point on the axis (mm, model frame).
    pub offset: Vector3,
}

/// What a dataset says about one model file (`models_info`).
#[derive(Clone, Debug, PartialEq)]
pub struct ModelInfo {
    /// Largest vertex-to-vertex distance (mm).
    pub diameter: f64,
    /// Discrete symmetry transformations (without the identity).
    pub symmetries_discrete: Vec<Pose>,
    /// Continuous symmetries.
    pub symmetries_continuous: Vec<ContinuousSymmetry>,
}

/// One model file of an object and its info.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectModel {
    /// The mesh file.
    pub path: PathBuf,
    /// Diameter and symmetries from the models-info file next to it.
    pub info: ModelInfo,
}

/// Which model files to evaluate with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ModelSet {
    /// The full-resolution `models/`.
    Full,
    /// The BOP evaluation meshes `models_eval/` (the full models where a
    /// dataset has none).
    Eval,
}

impl ModelSet {
    /// The folder name (`models`, `models_eval`).
    pub fn folder(self) -> &'static str {
        match self {
            ModelSet::Full => "models",
            ModelSet::Eval => "models_eval",
        }
    }
}

/// An object of the dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectInfo {
    /// Object id (BOP ids; equal to the LINEMOD folder numbers).
    pub id: u32,
    /// The full-resolution model.
    pub full: ObjectModel,
    /// The evaluation model, where the dataset has one.
    pub eval: Option<ObjectModel>,
    /// The dataset's own name for the object, where it gives one.
    pub label: Option<String>,
}

impl ObjectInfo {
    /// The model of a set, and the set actually used (`Eval` falls back to
    /// `Full` when the dataset has no evaluation models).
    pub fn model(&self, set: ModelSet) -> (&ObjectModel, ModelSet) {
        match (set, &self.eval) {
            (ModelSet::Eval, Some(eval)) => (eval, ModelSet::Eval),
            _ => (&self.full, ModelSet::Full),
        }
    }

    /// A display name: the dataset's own name, else the LINEMOD name where
    /// the id has one, else `obj_ID`.
    pub fn name(&self) -> String {
        if let Some(label) = &self.label {
            return label.clone();
        }
        linemod_object_name(self.id).map_or_else(|| format!("obj_{:06}", self.id), str::to_string)
    }
}

/// Identifies an image: scene and image id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ImageId {
    /// Scene id (BOP scene folder, or LINEMOD object folder).
    pub scene_id: u32,
    /// Image id within the scene.
    pub im_id: u32,
}

/// One annotated object instance in an image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GtInstance {
    /// Object id.
    pub obj_id: u32,
    /// Ground-truth pose.
    pub pose: Pose,
    /// Visible fraction of the object surface, where the dataset gives it.
    pub visib_fract: Option<f64>,
}

/// The image files of one image that exist in the dataset.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImageFiles {
    /// The colour image.
    pub rgb: Option<PathBuf>,
    /// The depth image (16-bit PNG, units of the camera's `depth_scale`).
    pub depth: Option<PathBuf>,
    /// The visible mask of each instance, by `gt_id`.
    pub visible_masks: Vec<Option<PathBuf>>,
}

/// Returns `path` when it is a file.
fn existing(path: PathBuf) -> Option<PathBuf> {
    path.is_file().then_some(path)
}

/// The ground truth of one image.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageGt {
    /// Camera of the image.
    pub camera: Camera,
    /// Annotated instances, in file order (their index is the BOP `gt_id`).
    pub instances: Vec<GtInstance>,
    /// The image's files.
    pub files: ImageFiles,
}

impl ImageGt {
    /// The image size `(width, height)` that every file of the image has.
    pub fn size(&self) -> (u32, u32) {
        (self.camera.width, self.camera.height)
    }

    /// A file the dataset lacks, as an error naming the image.
    fn missing(id: ImageId, what: &str) -> Error {
        Error::Config(format!(
            "scene {} image {}: the dataset has no {what} for it",
            id.scene_id, id.im_id
        ))
    }

    /// Decodes the RGB image (`id` is this image's id, for errors).
    pub fn read_rgb(&self, id: ImageId) -> Result<RgbImage> {
        let path = self
            .files
            .rgb
            .as_deref()
            .ok_or_else(|| Self::missing(id, "RGB image"))?;
        read_rgb(path, Some(self.size()))
    }

    /// Decodes the depth image, in mm (0 = no depth).
    pub fn read_depth(&self, id: ImageId) -> Result<Vec<f32>> {
        let path = self
            .files
            .depth
            .as_deref()
            .ok_or_else(|| Self::missing(id, "depth image"))?;
        read_depth_png(path, self.camera.depth_scale, Some(self.size()))
    }

    /// Decodes the visible mask of instance `gt_id`.
    pub fn read_visible_mask(&self, id: ImageId, gt_id: usize) -> Result<Vec<bool>> {
        let path = self
            .files
            .visible_masks
            .get(gt_id)
            .and_then(Option::as_ref)
            .ok_or_else(|| Self::missing(id, &format!("visible mask of instance {gt_id}")))?;
        read_mask_png(path, Some(self.size()))
    }
}

/// Which part of a dataset to read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Split {
    /// The test images, with the dataset's evaluation targets.
    Test,
    /// The training images; every instance with a visible fraction of at
    /// least 0.1 (or unknown) is a target.
    Train,
}

impl Split {
    /// The name (`test`, `train`), which is also the BOP folder name.
    pub fn name(self) -> &'static str {
        match self {
            Split::Test => "test",
            Split::Train => "train",
        }
    }

    /// Parses `test` or `train`.
    pub fn parse(name: &str) -> Option<Self> {
        [Split::Test, Split::Train]
            .into_iter()
            .find(|s| s.name() == name)
    }
}

/// One evaluation target: find `inst_count` instances of an object in an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Target {
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// Number of instances to find.
    pub inst_count: u32,
}

/// Name of the file in a dataset folder that says how posebench made or
/// changed it (synthetic data, rendered depth).
pub const PROVENANCE_FILE: &str = "posebench.json";

/// How posebench made or changed a dataset (`posebench.json`); every report
/// on such a dataset repeats it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The command that wrote the dataset.
    pub generator: String,
    /// The dataset kind (`lm` or `lmo`) to assume when the folder name does
    /// not tell.
    #[serde(default)]
    pub kind: Option<String>,
    /// Where the depth images come from.
    pub depth: String,
    /// Display names of the objects.
    #[serde(default)]
    pub object_names: BTreeMap<u32, String>,
    /// What each scene is.
    #[serde(default)]
    pub scenes: BTreeMap<String, String>,
}

/// Reads a dataset folder's `posebench.json`, if it has one.
pub(crate) fn read_provenance(root: &Path) -> Result<Option<Provenance>> {
    let path = root.join(PROVENANCE_FILE);
    if path.is_file() {
        Ok(Some(bop::read_json(&path)?))
    } else {
        Ok(None)
    }
}

/// A dataset in memory: everything but the meshes and images.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The dataset folder.
    pub root: PathBuf,
    /// The reader that read it (`bop`, `linemod_preprocessed`).
    pub format: &'static str,
    /// The LINEMOD variant.
    pub kind: DatasetKind,
    /// Objects by id.
    pub objects: BTreeMap<u32, ObjectInfo>,
    /// Ground truth by image.
    pub images: BTreeMap<ImageId, ImageGt>,
    /// Evaluation targets, sorted.
    pub targets: Vec<Target>,
    /// The split read.
    pub split: Split,
    /// How posebench made or changed the dataset, when it did.
    pub provenance: Option<Provenance>,
}

impl Dataset {
    /// The ground-truth instances that the targets ask for, per image:
    /// `(gt_id, obj_id)`, sorted by `gt_id`. For each target, the
    /// `inst_count` most visible instances of its object (ties keep the
    /// ground-truth order), as the BOP toolkit's valid ground truths.
    pub fn target_instances(&self) -> BTreeMap<ImageId, Vec<(usize, u32)>> {
        let mut out: BTreeMap<ImageId, Vec<(usize, u32)>> = BTreeMap::new();
        for t in &self.targets {
            let image = &self.images[&t.image];
            let mut candidates: Vec<usize> = (0..image.instances.len())
                .filter(|&g| image.instances[g].obj_id == t.obj_id)
                .collect();
            let visib = |g: usize| image.instances[g].visib_fract.unwrap_or(0.0);
            candidates.sort_by(|&a, &b| visib(b).total_cmp(&visib(a)));
            candidates.truncate(t.inst_count as usize);
            out.entry(t.image)
                .or_default()
                .extend(candidates.into_iter().map(|g| (g, t.obj_id)));
        }
        for list in out.values_mut() {
            list.sort_unstable();
        }
        out
    }

    /// Keeps only the images and targets of the given scenes.
    pub fn retain_scenes(&mut self, scenes: &BTreeSet<u32>) {
        self.images.retain(|id, _| scenes.contains(&id.scene_id));
        self.targets.retain(|t| scenes.contains(&t.image.scene_id));
    }
}

/// A dataset layout.
pub trait DatasetReader: Sync {
    /// Short name of the layout.
    fn name(&self) -> &'static str;
    /// True when `root` looks like this layout.
    fn detect(&self, root: &Path) -> bool;
    /// Reads one split of the dataset at `root` as the given kind.
    fn read(&self, root: &Path, kind: DatasetKind, split: Split) -> Result<Dataset>;
}

/// The dataset layouts the project reads, in detection order.
pub const DATASET_READERS: &[&dyn DatasetReader] = &[&LinemodPreprocessedReader, &BopReader];

/// Opens the test split of a dataset folder: detects its layout and its
/// kind (from the folder name, else its `posebench.json`, unless `kind` is
/// given).
pub fn open_dataset(root: &Path, kind: Option<DatasetKind>) -> Result<Dataset> {
    open_dataset_split(root, kind, Split::Test)
}

/// Opens one split of a dataset folder; see [`open_dataset`].
pub fn open_dataset_split(root: &Path, kind: Option<DatasetKind>, split: Split) -> Result<Dataset> {
    if !root.is_dir() {
        return Err(Error::read(
            root,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such dataset folder"),
        ));
    }
    let reader = DATASET_READERS.iter().find(|r| r.detect(root)).ok_or_else(|| {
        Error::data(
            root,
            "not a dataset folder: expected a BOP dataset (models/models_info.json) or DenseFusion's \
             Linemod_preprocessed (data/ and models/models_info.yml)",
        )
    })?;
    let kind = match kind.or_else(|| DatasetKind::infer_from_folder(root)) {
        Some(kind) => Some(kind),
        None => read_provenance(root)?.and_then(|p| p.kind.as_deref().and_then(DatasetKind::parse)),
    };
    let kind = match kind {
        Some(kind) => kind,
        None => {
            return Err(Error::NeedsSetting {
                message: format!(
                    "cannot tell the dataset kind from the folder name '{}'",
                    root.file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default()
                ),
                setting: "dataset kind",
                remedy: "lm or lmo".to_string(),
            });
        }
    };
    reader.read(root, kind, split)
}

/// A ground-truth pose entry as both BOP (`scene_gt.json`) and DenseFusion
/// (`gt.yml`) write it (other keys, such as `obj_bb`, are ignored).
#[derive(Deserialize)]
struct PoseRecord {
    #[serde(rename = "cam_R_m2c")]
    cam_r_m2c: Vec<f64>,
    cam_t_m2c: Vec<f64>,
    obj_id: u32,
}

/// A camera entry as both BOP (`scene_camera.json`) and DenseFusion
/// (`info.yml`) write it.
#[derive(Deserialize)]
struct CameraRecord {
    #[serde(rename = "cam_K")]
    cam_k: Vec<f64>,
    #[serde(default = "unit_depth_scale")]
    depth_scale: f64,
}

fn unit_depth_scale() -> f64 {
    1.0
}

/// Models-info entry as both BOP (`.json`) and DenseFusion (`.yml`) write it.
#[derive(Deserialize)]
struct ModelInfoRecord {
    diameter: f64,
    #[serde(default)]
    symmetries_discrete: Vec<Vec<f64>>,
    #[serde(default)]
    symmetries_continuous: Vec<ContinuousSymmetryRecord>,
}

#[derive(Deserialize)]
struct ContinuousSymmetryRecord {
    axis: Vec<f64>,
    offset: Vec<f64>,
}

impl ModelInfoRecord {
    /// Validates the record of object `key` in `path`.
    fn into_info(self, path: &Path, key: &str) -> Result<ModelInfo> {
        if !(self.diameter.is_finite() && self.diameter > 0.0) {
            return Err(Error::data(
                path,
                format!(
                    "object {key}: diameter {} is not a positive number",
                    self.diameter
                ),
            ));
        }
        let mut symmetries_discrete = Vec::new();
        for (i, m) in self.symmetries_discrete.iter().enumerate() {
            let m: &[f64; 16] = m.as_slice().try_into().map_err(|_| {
                Error::data(
                    path,
                    format!(
                        "object {key}: symmetries_discrete[{i}] has {} values, expected 16",
                        m.len()
                    ),
                )
            })?;
            let pose = Pose::from_row_major_4x4(m);
            if let Some(fault) = pose.rotation_fault() {
                return Err(Error::data(
                    path,
                    format!("object {key}: symmetries_discrete[{i}]: {fault}"),
                ));
            }
            symmetries_discrete.push(pose);
        }
        let mut symmetries_continuous = Vec::new();
        for (i, s) in self.symmetries_continuous.iter().enumerate() {
            let (Ok(axis), Ok(offset)) = (
                <[f64; 3]>::try_from(s.axis.as_slice()),
                <[f64; 3]>::try_from(s.offset.as_slice()),
            ) else {
                return Err(Error::data(
                    path,
                    format!(
                        "object {key}: symmetries_continuous[{i}] needs 3-value axis and offset"
                    ),
                ));
            };
            let axis = Vector3::from(axis);
            let axis_ok = axis.norm().is_finite() && axis.norm() > 0.0;
            if !axis_ok || !offset.iter().all(|v| v.is_finite()) {
                return Err(Error::data(
                    path,
                    format!("object {key}: symmetries_continuous[{i}] has a zero or NaN axis"),
                ));
            }
            symmetries_continuous.push(ContinuousSymmetry {
                axis,
                offset: Vector3::from(offset),
            });
        }
        Ok(ModelInfo {
            diameter: self.diameter,
            symmetries_discrete,
            symmetries_continuous,
        })
    }
}

/// Parses a rotation and translation of a ground-truth record.
fn gt_pose(path: &Path, what: &str, r: &[f64], t: &[f64]) -> Result<Pose> {
    let r: &[f64; 9] = r.try_into().map_err(|_| {
        Error::data(
            path,
            format!("{what}: cam_R_m2c has {} values, expected 9", r.len()),
        )
    })?;
    let t: &[f64; 3] = t.try_into().map_err(|_| {
        Error::data(
            path,
            format!("{what}: cam_t_m2c has {} values, expected 3", t.len()),
        )
    })?;
    let pose = Pose::from_row_major(r, t);
    if let Some(fault) = pose.rotation_fault() {
        return Err(Error::data(path, format!("{what}: {fault}")));
    }
    Ok(pose)
}

/// Parses a camera matrix record.
fn camera_matrix(path: &Path, what: &str, k: &[f64]) -> Result<crate::math::Matrix3> {
    let k: &[f64; 9] = k.try_into().map_err(|_| {
        Error::data(
            path,
            format!("{what}: cam_K has {} values, expected 9", k.len()),
        )
    })?;
    if !k.iter().all(|v| v.is_finite()) || k[0] <= 0.0 || k[4] <= 0.0 {
        return Err(Error::data(
            path,
            format!("{what}: cam_K is not a valid camera matrix"),
        ));
    }
    Ok(Camera::k_from_row_major(k))
}

/// Parses a decimal id key of a JSON or YAML map.
fn parse_id(path: &Path, key: &str) -> Result<u32> {
    key.trim().parse().map_err(|_| {
        Error::data(
            path,
            format!("key '{key}' is not a non-negative integer id"),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kind_is_inferred_from_folder_names() {
        assert_eq!(
            DatasetKind::infer_from_folder(Path::new("data/lmo")),
            Some(DatasetKind::Lmo)
        );
        assert_eq!(
            DatasetKind::infer_from_folder(Path::new("x/LM")),
            Some(DatasetKind::Lm)
        );
        assert_eq!(
            DatasetKind::infer_from_folder(Path::new("Linemod_preprocessed")),
            Some(DatasetKind::Lm)
        );
        assert_eq!(DatasetKind::infer_from_folder(Path::new("ycbv")), None);
    }

    #[test]
    fn symmetric_lists_follow_the_bop_toolkit() {
        assert_eq!(
            DatasetKind::Lm.bop_symmetric_object_ids(),
            [3, 7, 10, 11].into()
        );
        assert_eq!(DatasetKind::Lmo.bop_symmetric_object_ids(), [10, 11].into());
    }

    #[test]
    fn linemod_names_cover_ids_one_to_fifteen() {
        assert_eq!(linemod_object_name(1), Some("ape"));
        assert_eq!(linemod_object_name(15), Some("phone"));
        assert_eq!(linemod_object_name(0), None);
        assert_eq!(linemod_object_name(16), None);
    }
}
