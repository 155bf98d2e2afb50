//! Datasets: object models, ground-truth poses, cameras and evaluation
//! targets, read from a folder by one [`DatasetReader`] per layout.
//!
//! Readers:
//! - [`BopReader`]: BOP datasets (every dataset of the catalogue, a BOP
//!   folder of another name, and the project's own synthetic data),
//!   `models/`, `models_eval/`, `<split>/<scene>/`.
//! - [`LinemodPreprocessedReader`]: DenseFusion's `Linemod_preprocessed`.
//!
//! [`open_dataset`] detects the layout. The catalogue of datasets (their
//! parameters as the BOP toolkit gives them, symmetric objects, names) is
//! in `catalogue`, the records both layouts
//! write in `records`, `posebench.json` in `provenance`.

mod bop;
pub(crate) mod bop_write;
mod catalogue;
mod linemod_preprocessed;
mod provenance;
mod records;
mod targets;

pub use bop::{BopReader, TARGETS_FILE};
pub use catalogue::{
    CUSTOM, DATASETS, DatasetKind, DatasetParams, IdRanges, ImageLayout, SymmetricObjectsSource,
    linemod_object_name,
};
pub use linemod_preprocessed::LinemodPreprocessedReader;
pub use provenance::{PROVENANCE_FILE, Provenance, read_provenance};
pub use targets::{TargetSet, parse_split_list, parse_targets_file, select_targets};

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::image_io::{RgbImage, read_depth_image, read_mask_png, read_rgb};
use crate::math::{Camera, Pose, Vector3};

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
    /// The name papers give the object, where the catalogue has it.
    pub catalogue_name: Option<&'static str>,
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

    /// A display name: the dataset's own name, else the catalogue's name
    /// where it has one, else `obj_ID`.
    pub fn name(&self) -> String {
        if let Some(label) = &self.label {
            return label.clone();
        }
        self.catalogue_name
            .map_or_else(|| format!("obj_{:06}", self.id), str::to_string)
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
    /// The colour image (the grey one of a grey dataset, such as ITODD).
    pub rgb: Option<PathBuf>,
    /// The depth image (16-bit PNG, units of the camera's `depth_scale`).
    pub depth: Option<PathBuf>,
    /// The visible mask of each instance, by `gt_id`.
    pub visible_masks: Vec<Option<PathBuf>>,
}

/// The files of one folder, listed once: which of its paths are files,
/// for a folder of many images, at the cost of one listing rather than one
/// `stat` a file (LM-O's test scene: 2,100 of them).
struct FolderFiles {
    dir: PathBuf,
    names: std::collections::HashSet<std::ffi::OsString>,
}

impl FolderFiles {
    /// Lists `dir`; a folder that cannot be read (a missing one) has no
    /// files. Links count where they lead to a file.
    fn list(dir: PathBuf) -> Self {
        let names = std::fs::read_dir(&dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()) || e.path().is_file())
            .map(|e| e.file_name())
            .collect();
        FolderFiles { dir, names }
    }

    /// `dir/name`, where it is a file.
    fn file(&self, name: &str) -> Option<PathBuf> {
        self.names
            .contains(std::ffi::OsStr::new(name))
            .then(|| self.dir.join(name))
    }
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
        let path = self.files.depth.as_deref().ok_or_else(|| {
            Error::Config(format!(
                "scene {} image {}: the dataset has no depth image for it (posebench prepare-data \
                 render-gt renders depth and masks from the ground truth into a copy of a BOP dataset)",
                id.scene_id, id.im_id
            ))
        })?;
        read_depth_image(path, self.camera.depth_scale, Some(self.size()))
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

/// A dataset in memory: everything but the meshes and images.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The dataset folder.
    pub root: PathBuf,
    /// The reader that read it (`bop`, `linemod_preprocessed`).
    pub format: &'static str,
    /// Which dataset of the catalogue it is.
    pub kind: DatasetKind,
    /// Objects by id.
    pub objects: BTreeMap<u32, ObjectInfo>,
    /// Ground truth by image.
    pub images: BTreeMap<ImageId, ImageGt>,
    /// Evaluation targets, sorted.
    pub targets: Vec<Target>,
    /// Which set `targets` is.
    pub target_set: TargetSet,
    /// The split read.
    pub split: Split,
    /// How posebench made or changed the dataset, when it did.
    pub provenance: Option<Provenance>,
}

impl Dataset {
    /// The dataset's own names of its objects, where it gives them
    /// ([`ObjectInfo::label`]; a synthetic dataset's).
    pub fn object_labels(&self) -> BTreeMap<u32, String> {
        self.objects
            .iter()
            .filter_map(|(&id, o)| Some((id, o.label.clone()?)))
            .collect()
    }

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

    /// The objects ADD(-S) scores with ADD-S under the BOP toolkit's rule:
    /// the catalogue's list for the dataset, or, for a dataset of no known
    /// name, the objects whose evaluation model (the full one where there is
    /// none) has symmetries in its models-info file.
    pub fn symmetric_object_ids(&self) -> BTreeSet<u32> {
        match self.kind.listed_symmetric_object_ids() {
            Some(ids) => ids,
            None => self
                .objects
                .values()
                .filter(|o| {
                    let info = &o.model(ModelSet::Eval).0.info;
                    !(info.symmetries_discrete.is_empty() && info.symmetries_continuous.is_empty())
                })
                .map(|o| o.id)
                .collect(),
        }
    }

    /// Where [`Dataset::symmetric_object_ids`] comes from, in words.
    pub fn symmetric_objects_source(&self) -> String {
        match self.kind.params().symmetric {
            SymmetricObjectsSource::Listed(_) => format!(
                "the BOP toolkit's list for {} (dataset_params.py)",
                self.kind.name()
            ),
            SymmetricObjectsSource::ModelsInfo => {
                "the objects with symmetries in models_eval/models_info.json (a dataset of no known name)"
                    .to_string()
            }
        }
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
/// kind (unless `kind` is given: from the folder name, else its
/// `posebench.json`, else [`DatasetKind::CUSTOM`] for a BOP folder with
/// `models_eval/models_info.json`).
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
        None => read_provenance(root)?
            .and_then(|p| p.kind.as_deref().and_then(|k| DatasetKind::parse(k).ok())),
    };
    let custom = reader.name() == BopReader.name()
        && root.join("models_eval").join("models_info.json").is_file();
    let kind = match kind {
        Some(kind) => kind,
        None if custom => DatasetKind::CUSTOM,
        None => {
            let names: Vec<&str> = DATASETS.iter().map(|p| p.name).collect();
            return Err(Error::NeedsSetting {
                message: format!(
                    "cannot tell the dataset kind from the folder name '{}', and it has no \
                     models_eval/models_info.json to read the symmetric objects from",
                    root.file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default()
                ),
                setting: "dataset kind",
                remedy: names.join(", "),
            });
        }
    };
    if let Some(why) = kind.params().unreadable {
        return Err(Error::data(
            root,
            format!(
                "posebench cannot read {} ({}): {why}",
                kind.name(),
                kind.params().title
            ),
        ));
    }
    reader.read(root, kind, split)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_listing_names_its_files_and_links_to_files_only() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::write(root.join("000001.png"), b"png").unwrap();
        std::fs::create_dir(root.join("000002.png")).unwrap();
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(root.join("000001.png"), root.join("000003.png")).unwrap();
            std::os::unix::fs::symlink(root.join("gone.png"), root.join("000004.png")).unwrap();
        }
        let files = FolderFiles::list(root.to_path_buf());
        assert_eq!(files.file("000001.png"), Some(root.join("000001.png")));
        assert_eq!(files.file("000002.png"), None, "a folder is no file");
        assert_eq!(files.file("000005.png"), None);
        #[cfg(unix)]
        {
            assert_eq!(files.file("000003.png"), Some(root.join("000003.png")));
            assert_eq!(files.file("000004.png"), None, "a dangling link is no file");
        }
        let missing = FolderFiles::list(root.join("absent"));
        assert_eq!(missing.file("000001.png"), None);
    }
}
