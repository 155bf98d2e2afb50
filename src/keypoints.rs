//! Keypoints of an object model by farthest point sampling (FPS), as PVNet
//! and GDR-Net pick them: the selected set starts with the bounding-box
//! centre, then K times the vertex farthest from everything selected so far
//! joins it (ties go to the lowest vertex index). The K sampled vertices are
//! the keypoints; the centre is appended as keypoint K.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, ModelSet};
use crate::error::{Error, Result, read_file};
use crate::math::Point3;
use crate::mesh::load_mesh;

/// The name of the method, as written to keypoint files.
pub const FPS_METHOD: &str =
    "farthest point sampling over model vertices, seeded from the bounding-box centre";

/// Default number of farthest-point keypoints (the paper's K = 8).
pub const DEFAULT_KEYPOINT_COUNT: usize = 8;

/// The centre of the axis-aligned bounding box of `points` (the origin for
/// an empty set).
pub fn bounding_box_centre(points: &[Point3]) -> Point3 {
    let Some(first) = points.first() else {
        return Point3::origin();
    };
    let (mut lo, mut hi) = (first.coords, first.coords);
    for p in points {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    Point3::from((lo + hi) * 0.5)
}

/// Indices of `k` vertices chosen by farthest point sampling, starting from a
/// selected set that holds only `seed` (which is not a vertex). Each step
/// takes the vertex whose squared distance to the selected set is largest,
/// the lowest index on ties. O(N K). Fewer than `k` indices only when there
/// are fewer than `k` vertices.
pub fn farthest_point_sampling(vertices: &[Point3], seed: &Point3, k: usize) -> Vec<usize> {
    let mut nearest: Vec<f64> = vertices.iter().map(|v| (v - seed).norm_squared()).collect();
    let mut chosen = Vec::with_capacity(k.min(vertices.len()));
    for _ in 0..k.min(vertices.len()) {
        let mut best = 0;
        for (i, &d) in nearest.iter().enumerate() {
            if d > nearest[best] {
                best = i;
            }
        }
        chosen.push(best);
        let picked = vertices[best];
        for (d, v) in nearest.iter_mut().zip(vertices) {
            *d = d.min((v - picked).norm_squared());
        }
    }
    chosen
}

/// The keypoints of one object: K farthest-point vertices and the centre.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectKeypoints {
    /// Number of farthest-point keypoints (the centre comes on top).
    pub k: usize,
    /// The K keypoints and then the centre, in mm in the model frame.
    pub keypoints: Vec<[f64; 3]>,
    /// The bounding-box centre (mm, model frame); the last keypoint.
    pub centre: [f64; 3],
    /// Vertex indices of the K keypoints in the mesh they were sampled from.
    pub vertex_indices: Vec<usize>,
}

impl ObjectKeypoints {
    /// Samples `k` keypoints on `vertices`. Errors when the mesh has fewer
    /// than `k` vertices.
    pub fn sample(vertices: &[Point3], k: usize) -> Option<Self> {
        if vertices.len() < k {
            return None;
        }
        let centre = bounding_box_centre(vertices);
        let vertex_indices = farthest_point_sampling(vertices, &centre, k);
        let mut keypoints: Vec<[f64; 3]> = vertex_indices
            .iter()
            .map(|&i| vertices[i].coords.into())
            .collect();
        keypoints.push(centre.coords.into());
        Some(ObjectKeypoints {
            k,
            keypoints,
            centre: centre.coords.into(),
            vertex_indices,
        })
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ties_go_to_the_lowest_index() {
        // Four corners of a square around the centre: all equally far.
        let square = [
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(-1.0, 1.0, 0.0),
            Point3::new(-1.0, -1.0, 0.0),
            Point3::new(1.0, -1.0, 0.0),
        ];
        let centre = bounding_box_centre(&square);
        assert_eq!(centre, Point3::origin());
        // The centre stays selected, so every corner stays at squared
        // distance 2 from the set: all tie at every step, lowest index first.
        assert_eq!(
            farthest_point_sampling(&square, &centre, 4),
            vec![0, 1, 2, 3]
        );
        // From a far seed: the farthest corner 2, then its opposite 0, then
        // 1 and 3 tie and 1 wins.
        let far = Point3::new(10.0, 10.0, 0.0);
        assert_eq!(farthest_point_sampling(&square, &far, 3), vec![2, 0, 1]);
    }

    #[test]
    fn the_centre_is_the_last_keypoint() {
        let pts = [Point3::new(0.0, 0.0, 0.0), Point3::new(2.0, 4.0, 6.0)];
        let kp = ObjectKeypoints::sample(&pts, 1).unwrap();
        assert_eq!(kp.keypoints, vec![[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]);
        assert_eq!(kp.centre, [1.0, 2.0, 3.0]);
        assert!(ObjectKeypoints::sample(&pts, 3).is_none());
    }
}
