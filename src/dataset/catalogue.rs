//! The LINEMOD catalogue: the dataset kinds, their symmetric objects as
//! the BOP toolkit lists them, and the objects' names.

use std::collections::BTreeSet;
use std::path::Path;

use crate::error::{Error, Result};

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

    /// Parses `lm` or `lmo` (in any case); another name is an error that
    /// lists them.
    pub fn parse(name: &str) -> Result<Self> {
        match name.to_ascii_lowercase().as_str() {
            "lm" => Ok(DatasetKind::Lm),
            "lmo" => Ok(DatasetKind::Lmo),
            _ => Err(Error::unknown_name(
                "dataset kind",
                name,
                "dataset kinds",
                &["lm", "lmo"],
            )),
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
            other => DatasetKind::parse(other).ok(),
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
