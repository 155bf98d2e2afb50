//! The catalogue of datasets: every BOP dataset the toolkit's
//! `dataset_params.py` knows, as data ([`DatasetParams`], listed in
//! [`DATASETS`]), with their object ids, the symmetric objects that ADD-S
//! uses, split folders, scenes, image size and file layout; and the
//! objects' names where the papers use them.

use std::collections::BTreeSet;
use std::path::Path;

use crate::error::{Error, Result};

/// Inclusive ranges of ids (`&[(1, 15)]` is 1 to 15).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IdRanges(pub &'static [(u32, u32)]);

impl IdRanges {
    /// Whether `id` is in one of the ranges.
    pub fn contains(self, id: u32) -> bool {
        self.0
            .iter()
            .any(|&(first, last)| (first..=last).contains(&id))
    }

    /// Every id, in order.
    pub fn ids(self) -> impl Iterator<Item = u32> {
        self.0.iter().flat_map(|&(first, last)| first..=last)
    }
}

/// Which objects ADD(-S) scores with ADD-S on a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SymmetricObjectsSource {
    /// The toolkit's list for the dataset (`symmetric_obj_ids` of
    /// `dataset_params.get_model_params`).
    Listed(&'static [u32]),
    /// The objects whose `models_eval/models_info.json` record has
    /// symmetries (a dataset the catalogue does not know).
    ModelsInfo,
}

/// The images a dataset's evaluation reads: its colour or grey modality,
/// the file extensions, and, for the multi-sensor layouts (BOP'24
/// industrial datasets), the sensor whose files (`scene_gt_{sensor}.json`,
/// `{modality}_{sensor}/`) are evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ImageLayout {
    /// `rgb` or `gray`: the folder of the images.
    pub modality: &'static str,
    /// The images' extension (`png`, `jpg`, `tif`).
    pub image_ext: &'static str,
    /// The depth images' extension.
    pub depth_ext: &'static str,
    /// The evaluated sensor of a multi-sensor layout; `None` for the
    /// classic one (`scene_gt.json`, `rgb/`, `depth/`).
    pub sensor: Option<&'static str>,
}

impl ImageLayout {
    /// The classic layout: `rgb/*.png`, `depth/*.png`.
    const CLASSIC: ImageLayout = ImageLayout {
        modality: "rgb",
        image_ext: "png",
        depth_ext: "png",
        sensor: None,
    };

    /// A scene file's name in this layout (`scene_gt` gives
    /// `scene_gt.json`, or `scene_gt_{sensor}.json`).
    pub fn scene_file(&self, stem: &str) -> String {
        match self.sensor {
            Some(sensor) => format!("{stem}_{sensor}.json"),
            None => format!("{stem}.json"),
        }
    }

    /// An image folder's name in this layout (`depth`, or `depth_{sensor}`).
    pub fn folder(&self, stem: &str) -> String {
        match self.sensor {
            Some(sensor) => format!("{stem}_{sensor}"),
            None => stem.to_string(),
        }
    }
}

/// The parameters of one dataset, as the BOP toolkit's
/// `dataset_params.py` gives them for its evaluation (the test split of the
/// sensor it evaluates).
#[derive(Debug, PartialEq, Eq, Hash)]
pub struct DatasetParams {
    /// The short name (the folder name, and the name in result files).
    pub name: &'static str,
    /// The name papers write.
    pub title: &'static str,
    /// Every object id (empty: any).
    pub object_ids: IdRanges,
    /// The objects ADD(-S) scores with ADD-S.
    pub symmetric: SymmetricObjectsSource,
    /// The folder of the test split (`test`, `test_primesense`).
    pub test_split: &'static str,
    /// The folder of the training split (`train`, `train_primesense`).
    pub train_split: &'static str,
    /// The test scenes (empty: any).
    pub test_scene_ids: IdRanges,
    /// The image size `(width, height)` of the evaluated sensor, where the
    /// catalogue knows it (a camera file in the folder overrides it).
    pub image_size: Option<(u32, u32)>,
    /// The camera file at the dataset's root (`camera.json`,
    /// `camera_primesense.json`).
    pub camera_file: &'static str,
    /// The images' layout.
    pub images: ImageLayout,
    /// The objects' names, by id from 1, where the papers use them.
    pub object_names: &'static [&'static str],
    /// Why posebench cannot read the dataset, where it cannot.
    pub unreadable: Option<&'static str>,
}

const LINEMOD_NAMES: [&str; 15] = [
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

const YCBV_NAMES: [&str; 21] = [
    "002_master_chef_can",
    "003_cracker_box",
    "004_sugar_box",
    "005_tomato_soup_can",
    "006_mustard_bottle",
    "007_tuna_fish_can",
    "008_pudding_box",
    "009_gelatin_box",
    "010_potted_meat_can",
    "011_banana",
    "019_pitcher_base",
    "021_bleach_cleanser",
    "024_bowl",
    "025_mug",
    "035_power_drill",
    "036_wood_block",
    "037_scissors",
    "040_large_marker",
    "051_large_clamp",
    "052_extra_large_clamp",
    "061_foam_brick",
];

/// A dataset of the classic layout with one camera file.
const fn classic(
    name: &'static str,
    title: &'static str,
    object_ids: &'static [(u32, u32)],
    symmetric: &'static [u32],
    test_scene_ids: &'static [(u32, u32)],
    image_size: (u32, u32),
) -> DatasetParams {
    DatasetParams {
        name,
        title,
        object_ids: IdRanges(object_ids),
        symmetric: SymmetricObjectsSource::Listed(symmetric),
        test_split: "test",
        train_split: "train",
        test_scene_ids: IdRanges(test_scene_ids),
        image_size: Some(image_size),
        camera_file: "camera.json",
        images: ImageLayout::CLASSIC,
        object_names: &[],
        unreadable: None,
    }
}

/// A dataset of the multi-sensor layout, evaluated on one sensor's images.
const fn multi_sensor(
    base: DatasetParams,
    sensor: &'static str,
    modality: &'static str,
    ext: &'static str,
) -> DatasetParams {
    DatasetParams {
        images: ImageLayout {
            modality,
            image_ext: ext,
            depth_ext: ext,
            sensor: Some(sensor),
        },
        ..base
    }
}

/// Every dataset of the BOP toolkit's `dataset_params.py` (commit cea62d6),
/// then [`CUSTOM`].
pub static DATASETS: &[DatasetParams] = &[
    DatasetParams {
        object_names: &LINEMOD_NAMES,
        ..classic(
            "lm",
            "LINEMOD",
            &[(1, 15)],
            &[3, 7, 10, 11],
            &[(1, 15)],
            (640, 480),
        )
    },
    DatasetParams {
        object_names: &LINEMOD_NAMES,
        ..classic(
            "lmo",
            "Occlusion LINEMOD",
            &[(1, 1), (5, 6), (8, 12)],
            &[10, 11],
            &[(2, 2)],
            (640, 480),
        )
    },
    DatasetParams {
        test_split: "test_primesense",
        train_split: "train_primesense",
        camera_file: "camera_primesense.json",
        ..classic(
            "tless",
            "T-LESS",
            &[(1, 30)],
            &[
                1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23,
                24, 25, 26, 27, 28, 29, 30,
            ],
            &[(1, 20)],
            (720, 540),
        )
    },
    DatasetParams {
        train_split: "train_render",
        ..classic("tudl", "TUD-L", &[(1, 3)], &[], &[(1, 3)], (640, 480))
    },
    classic(
        "tyol",
        "TYO-L",
        &[(1, 21)],
        &[3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 15, 16, 17, 18, 19, 21],
        &[(1, 21)],
        (640, 480),
    ),
    classic(
        "ruapc",
        "RU-APC",
        &[(1, 14)],
        &[8, 9, 12, 13],
        &[(1, 14)],
        (640, 480),
    ),
    classic(
        "icmi",
        "IC-MI",
        &[(1, 6)],
        &[1, 2, 6],
        &[(1, 6)],
        (640, 480),
    ),
    classic("icbin", "IC-BIN", &[(1, 2)], &[1], &[(1, 3)], (640, 480)),
    DatasetParams {
        images: ImageLayout {
            modality: "gray",
            image_ext: "tif",
            depth_ext: "tif",
            sensor: None,
        },
        ..classic(
            "itodd",
            "ITODD",
            &[(1, 28)],
            &[
                2, 3, 4, 5, 7, 8, 9, 11, 12, 14, 17, 18, 19, 23, 24, 25, 27, 28,
            ],
            &[(1, 1)],
            (1280, 960),
        )
    },
    DatasetParams {
        test_split: "test_primesense",
        train_split: "train_pbr",
        camera_file: "camera_primesense.json",
        ..classic(
            "hb",
            "HomebrewedDB",
            &[(1, 33)],
            &[6, 10, 11, 12, 13, 14, 18, 24, 29],
            &[(1, 13)],
            (640, 480),
        )
    },
    DatasetParams {
        test_split: "test_primesense",
        train_split: "train_pbr",
        camera_file: "camera_primesense.json",
        ..classic(
            "hbs",
            "HomebrewedDB (BOP'19 subset)",
            &[
                (1, 1),
                (3, 4),
                (8, 10),
                (12, 12),
                (15, 15),
                (17, 19),
                (22, 23),
                (29, 29),
                (32, 33),
            ],
            &[10, 12, 18, 29],
            &[(3, 3), (5, 5), (13, 13)],
            (640, 480),
        )
    },
    DatasetParams {
        train_split: "train_real",
        camera_file: "camera_uw.json",
        object_names: &YCBV_NAMES,
        ..classic(
            "ycbv",
            "YCB-Video",
            &[(1, 21)],
            &[1, 13, 14, 16, 18, 19, 20, 21],
            &[(48, 59)],
            (640, 480),
        )
    },
    classic("hope", "HOPE", &[(1, 28)], &[], &[(1, 40)], (1920, 1080)),
    classic(
        "hopev2",
        "HOPEv2",
        &[(1, 28)],
        &[],
        &[(1, 47)],
        (1920, 1080),
    ),
    DatasetParams {
        images: ImageLayout {
            modality: "rgb",
            image_ext: "jpg",
            depth_ext: "png",
            sensor: None,
        },
        ..classic(
            "handal",
            "HANDAL",
            &[(1, 40)],
            &[26, 35, 36, 37, 38, 39, 40],
            &[(11, 71)],
            (1920, 1440),
        )
    },
    DatasetParams {
        unreadable: Some(
            "HOT3D's Aria and Quest 3 cameras are fisheye models, not pinhole cameras, and its \
             scenes mix sensors",
        ),
        ..classic(
            "hot3d",
            "HOT3D",
            &[(1, 33)],
            &[1, 2, 3, 5, 22, 24, 25, 29, 30, 32],
            &[(1288, 1848), (3365, 3831)],
            (1408, 1408),
        )
    },
    multi_sensor(
        classic(
            "ipd",
            "IPD",
            &[(0, 1), (4, 4), (8, 8), (10, 11), (14, 14), (18, 20)],
            &[8, 14, 18, 19, 20],
            &[(0, 14)],
            (2064, 1544),
        ),
        "photoneo",
        "rgb",
        "png",
    ),
    multi_sensor(
        classic(
            "xyzibd",
            "XYZ-IBD",
            &[(1, 2), (4, 6), (8, 17)],
            &[1, 2, 5, 8, 9, 11, 12, 16, 17],
            &[
                (1, 4),
                (6, 9),
                (11, 14),
                (16, 19),
                (21, 24),
                (26, 29),
                (31, 34),
                (36, 39),
                (41, 44),
                (46, 49),
                (51, 54),
                (56, 59),
                (61, 64),
                (66, 69),
                (71, 74),
            ],
            (1440, 1080),
        ),
        "xyz",
        "gray",
        "png",
    ),
    multi_sensor(
        classic(
            "itoddmv",
            "ITODD-MV",
            &[(1, 28)],
            &[
                2, 3, 4, 5, 7, 8, 9, 11, 12, 14, 17, 18, 19, 23, 24, 25, 27, 28,
            ],
            &[(1, 1)],
            (1280, 960),
        ),
        "3dlong",
        "gray",
        "tif",
    ),
    CUSTOM,
];

/// A BOP dataset that the catalogue does not know: its symmetric objects
/// are those with symmetries in `models_eval/models_info.json`, its image
/// size is its `camera.json`'s.
pub const CUSTOM: DatasetParams = DatasetParams {
    name: "custom",
    title: "a BOP dataset of no known name",
    object_ids: IdRanges(&[]),
    symmetric: SymmetricObjectsSource::ModelsInfo,
    test_split: "test",
    train_split: "train",
    test_scene_ids: IdRanges(&[]),
    image_size: None,
    camera_file: "camera.json",
    images: ImageLayout::CLASSIC,
    object_names: &[],
    unreadable: None,
};

/// Which dataset a folder is: a handle on its [`DatasetParams`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DatasetKind(&'static DatasetParams);

impl PartialOrd for DatasetKind {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for DatasetKind {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.name().cmp(other.name())
    }
}

impl DatasetKind {
    /// LINEMOD (BOP `lm`, or DenseFusion's `Linemod_preprocessed`).
    pub const LM: DatasetKind = DatasetKind(&DATASETS[0]);
    /// Occlusion LINEMOD (BOP `lmo`).
    pub const LMO: DatasetKind = DatasetKind(&DATASETS[1]);
    /// T-LESS (BOP `tless`).
    pub const TLESS: DatasetKind = DatasetKind(&DATASETS[2]);
    /// YCB-Video (BOP `ycbv`).
    pub const YCBV: DatasetKind = DatasetKind(&DATASETS[11]);

    /// A dataset of no known name ([`CUSTOM`]).
    pub const CUSTOM: DatasetKind = DatasetKind(&CUSTOM);

    /// The dataset's parameters.
    pub fn params(self) -> &'static DatasetParams {
        self.0
    }

    /// The short name (`lm`, `tless`, `custom`).
    pub fn name(self) -> &'static str {
        self.0.name
    }

    /// Whether this is LINEMOD or Occlusion LINEMOD, the datasets of the
    /// classic protocols.
    pub fn is_linemod(self) -> bool {
        self == Self::LM || self == Self::LMO
    }

    fn find(name: &str) -> Option<DatasetKind> {
        DATASETS
            .iter()
            .find(|p| p.name.eq_ignore_ascii_case(name))
            .map(DatasetKind)
    }

    /// Parses a short name of [`DATASETS`] (in any case); another name is an
    /// error that lists them.
    pub fn parse(name: &str) -> Result<Self> {
        Self::find(name).ok_or_else(|| {
            let names: Vec<&str> = DATASETS.iter().map(|p| p.name).collect();
            Error::unknown_name("dataset kind", name, "dataset kinds", &names)
        })
    }

    /// Infers the kind from a dataset folder's name: a short name of the
    /// catalogue other than `custom` (`hbs` shares `hb`'s folder, so a
    /// folder names it only as `hb`), or `Linemod_preprocessed` (LINEMOD),
    /// case-insensitive.
    pub fn infer_from_folder(root: &Path) -> Option<Self> {
        let name = root.file_name()?.to_str()?.to_ascii_lowercase();
        match name.as_str() {
            "linemod_preprocessed" => Some(DatasetKind::LM),
            "custom" | "hbs" => None,
            other => Self::find(other),
        }
    }

    /// The symmetric objects of the catalogue's list, where it lists them.
    pub fn listed_symmetric_object_ids(self) -> Option<BTreeSet<u32>> {
        match self.0.symmetric {
            SymmetricObjectsSource::Listed(ids) => Some(ids.iter().copied().collect()),
            SymmetricObjectsSource::ModelsInfo => None,
        }
    }

    /// The name papers give an object of this dataset, where the
    /// catalogue has it.
    pub fn object_name(self, obj_id: u32) -> Option<&'static str> {
        self.0
            .object_names
            .get((obj_id as usize).checked_sub(1)?)
            .copied()
    }
}

impl std::fmt::Display for DatasetKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The name of a LINEMOD object id (1 to 15), as the papers write it.
pub fn linemod_object_name(obj_id: u32) -> Option<&'static str> {
    DatasetKind::LM.object_name(obj_id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kind_is_inferred_from_folder_names() {
        let infer = |p: &str| DatasetKind::infer_from_folder(Path::new(p)).map(DatasetKind::name);
        assert_eq!(infer("data/lmo"), Some("lmo"));
        assert_eq!(infer("x/LM"), Some("lm"));
        assert_eq!(infer("Linemod_preprocessed"), Some("lm"));
        assert_eq!(infer("datasets/tless"), Some("tless"));
        assert_eq!(infer("ycbv"), Some("ycbv"));
        assert_eq!(infer("hb"), Some("hb"));
        assert_eq!(infer("hbs"), None);
        assert_eq!(infer("custom"), None);
        assert_eq!(infer("my_scans"), None);
    }

    #[test]
    fn symmetric_lists_follow_the_bop_toolkit() {
        let listed = |name: &str| {
            DatasetKind::parse(name)
                .unwrap()
                .listed_symmetric_object_ids()
                .unwrap()
        };
        assert_eq!(listed("lm"), [3, 7, 10, 11].into());
        assert_eq!(listed("lmo"), [10, 11].into());
        assert_eq!(listed("ycbv"), [1, 13, 14, 16, 18, 19, 20, 21].into());
        assert_eq!(listed("tless"), (1..=30).collect());
        assert!(listed("tudl").is_empty());
        assert_eq!(DatasetKind::CUSTOM.listed_symmetric_object_ids(), None);
    }

    #[test]
    fn the_catalogue_is_consistent() {
        let mut names = BTreeSet::new();
        for p in DATASETS {
            assert!(names.insert(p.name), "{} twice", p.name);
            if let SymmetricObjectsSource::Listed(ids) = p.symmetric {
                for &id in ids {
                    assert!(p.object_ids.contains(id), "{}: symmetric {id}", p.name);
                }
            }
            for &(first, last) in p.object_ids.0.iter().chain(p.test_scene_ids.0) {
                assert!(first <= last, "{}", p.name);
            }
            if !p.object_names.is_empty() {
                let last = p.object_ids.ids().max().unwrap();
                assert!(p.object_names.len() >= last as usize, "{}", p.name);
            }
        }
        assert_eq!(
            DatasetKind::parse("TLESS").unwrap().params().test_split,
            "test_primesense"
        );
        assert_eq!(
            DatasetKind::parse("xyzibd")
                .unwrap()
                .params()
                .test_scene_ids
                .ids()
                .count(),
            60
        );
        assert!(DatasetKind::parse("nope").is_err());
        let named = [
            DatasetKind::LM,
            DatasetKind::LMO,
            DatasetKind::TLESS,
            DatasetKind::YCBV,
        ];
        assert_eq!(named.map(DatasetKind::name), ["lm", "lmo", "tless", "ycbv"]);
        assert_eq!(DatasetKind::CUSTOM.name(), "custom");
    }

    #[test]
    fn object_names_cover_the_papers_ids() {
        assert_eq!(linemod_object_name(1), Some("ape"));
        assert_eq!(linemod_object_name(15), Some("phone"));
        assert_eq!(linemod_object_name(0), None);
        assert_eq!(linemod_object_name(16), None);
        let ycbv = DatasetKind::parse("ycbv").unwrap();
        assert_eq!(ycbv.object_name(13), Some("024_bowl"));
        assert_eq!(ycbv.object_name(21), Some("061_foam_brick"));
    }
}
