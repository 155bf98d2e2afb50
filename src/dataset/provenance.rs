//! `posebench.json`: how posebench made or changed a dataset folder.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Result;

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
    /// Objects that have a model but appear in no image (a synthetic
    /// dataset in another dataset's style has a model for each of that
    /// dataset's object ids, as the toolkit loads them all).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unseen_objects: Vec<u32>,
}

/// Reads a dataset folder's `posebench.json`, if it has one.
pub fn read_provenance(root: &Path) -> Result<Option<Provenance>> {
    let path = root.join(PROVENANCE_FILE);
    if path.is_file() {
        Ok(Some(super::bop::read_json(&path)?))
    } else {
        Ok(None)
    }
}
