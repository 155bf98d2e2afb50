//! The keypoints file: per object, K farthest-point keypoints and the centre
//! (mm, model frame), with the method and the model files they come from.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, ModelSet};
use crate::error::{Error, Result, read_file};
use crate::keypoints::{FPS_METHOD, ObjectKeypoints};
use crate::mesh::load_mesh;

/// One object's entry of a keypoints file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeypointEntry {
    /// The model file sampled.
    pub model: PathBuf,
    /// K + 1 keypoints (the centre last), mm, model frame.
    pub keypoints: Vec<[f64; 3]>,
    /// The bounding-box centre (the last keypoint).
    pub centre: [f64; 3],
    /// Vertex indices of the first K keypoints.
    pub vertex_indices: Vec<usize>,
}

/// A keypoints file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeypointsFile {
    /// How the keypoints were chosen.
    pub method: String,
    /// Number of farthest-point keypoints per object (the centre comes on top).
    pub k: usize,
    /// The model set sampled (`models` or `models_eval`).
    pub model_set: String,
    /// Units and frame of the coordinates.
    pub units: String,
    /// Keypoints by object id.
    pub objects: BTreeMap<u32, KeypointEntry>,
}

impl KeypointsFile {
    /// Samples the keypoints of every object of `dataset` on the models of `set`.
    pub fn sample(dataset: &Dataset, set: ModelSet, k: usize) -> Result<Self> {
        if k == 0 {
            return Err(Error::Config(
                "the number of keypoints must be at least 1".to_string(),
            ));
        }
        let objects = dataset
            .objects
            .par_iter()
            .map(|(&id, object)| {
                let (model, _) = object.model(set);
                let mesh = load_mesh(&model.path)?;
                let kp = ObjectKeypoints::sample(&mesh.vertices, k).ok_or_else(|| {
                    Error::data(
                        &model.path,
                        format!(
                            "mesh has {} vertices, fewer than the {k} keypoints asked for",
                            mesh.vertices.len()
                        ),
                    )
                })?;
                Ok((
                    id,
                    KeypointEntry {
                        model: model.path.clone(),
                        keypoints: kp.keypoints,
                        centre: kp.centre,
                        vertex_indices: kp.vertex_indices,
                    },
                ))
            })
            .collect::<Result<_>>()?;
        Ok(KeypointsFile {
            method: FPS_METHOD.to_string(),
            k,
            model_set: set.folder().to_string(),
            units: "mm, model frame".to_string(),
            objects,
        })
    }

    /// Reads a keypoints file and checks that every object has K + 1 finite keypoints.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = read_file(path)?;
        let file: KeypointsFile = serde_json::from_slice(&bytes)
            .map_err(|e| Error::data(path, format!("malformed keypoints JSON: {e}")))?;
        for (id, entry) in &file.objects {
            if entry.keypoints.len() != file.k + 1 {
                return Err(Error::data(
                    path,
                    format!(
                        "object {id}: {} keypoints, expected k + 1 = {}",
                        entry.keypoints.len(),
                        file.k + 1
                    ),
                ));
            }
            if !entry.keypoints.iter().flatten().all(|v| v.is_finite()) {
                return Err(Error::data(
                    path,
                    format!("object {id}: a keypoint is NaN or infinite"),
                ));
            }
        }
        Ok(file)
    }

    /// The file as pretty JSON.
    pub fn to_json(&self) -> Vec<u8> {
        let mut bytes = serde_json::to_vec_pretty(self).unwrap_or_default();
        bytes.push(b'\n');
        bytes
    }
}
