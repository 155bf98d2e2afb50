//! Writing BOP dataset files: models with `models_info.json`, and per scene
//! `scene_gt.json`, `scene_gt_info.json`, `scene_camera.json`, with the keys
//! and conventions of the BOP toolkit (image ids as keys, sorted
//! numerically; poses row-major, mm).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::math::{Camera, Point3, Pose};
use crate::mesh::{Mesh, encode_ply};

/// One model to write: id, mesh and symmetries.
pub struct ModelToWrite<'a> {
    /// Object id.
    pub id: u32,
    /// The mesh.
    pub mesh: &'a Mesh,
    /// Discrete symmetries (row-major 4x4, without the identity).
    pub symmetries_discrete: &'a [[f64; 16]],
    /// Continuous symmetries as (axis, offset).
    pub symmetries_continuous: &'a [([f64; 3], [f64; 3])],
}

#[derive(Serialize)]
struct ContinuousSymmetryOut {
    axis: [f64; 3],
    offset: [f64; 3],
}

#[derive(Serialize)]
struct ModelInfoOut {
    diameter: f64,
    min_x: f64,
    min_y: f64,
    min_z: f64,
    size_x: f64,
    size_y: f64,
    size_z: f64,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    symmetries_discrete: Vec<[f64; 16]>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    symmetries_continuous: Vec<ContinuousSymmetryOut>,
}

/// The largest vertex-to-vertex distance (brute force, exact).
pub fn mesh_diameter(vertices: &[Point3]) -> f64 {
    use rayon::prelude::*;
    vertices
        .par_iter()
        .enumerate()
        .map(|(i, a)| {
            vertices[i + 1..]
                .iter()
                .map(|b| (a - b).norm_squared())
                .fold(0.0, f64::max)
        })
        .reduce(|| 0.0, f64::max)
        .sqrt()
}

/// Writes a JSON value (pretty, as the toolkit's files are readable).
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value)
        .map_err(|e| Error::data(path, format!("cannot encode JSON: {e}")))?;
    bytes.push(b'\n');
    std::fs::write(path, bytes).map_err(|e| Error::write(path, e))
}

/// Writes `obj_{id:06}.ply` files and `models_info.json` into `dir`.
pub fn write_models(dir: &Path, models: &[ModelToWrite<'_>]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::write(dir, e))?;
    let mut info = BTreeMap::new();
    for m in models {
        let path = dir.join(format!("obj_{:06}.ply", m.id));
        let bytes = encode_ply(m.mesh).map_err(|e| Error::write(&path, e))?;
        std::fs::write(&path, bytes).map_err(|e| Error::write(&path, e))?;
        let lo = m
            .mesh
            .vertices
            .iter()
            .fold(Point3::from([f64::MAX; 3]), |a, v| a.inf(v));
        let hi = m
            .mesh
            .vertices
            .iter()
            .fold(Point3::from([f64::MIN; 3]), |a, v| a.sup(v));
        info.insert(
            m.id,
            ModelInfoOut {
                diameter: mesh_diameter(&m.mesh.vertices),
                min_x: lo.x,
                min_y: lo.y,
                min_z: lo.z,
                size_x: hi.x - lo.x,
                size_y: hi.y - lo.y,
                size_z: hi.z - lo.z,
                symmetries_discrete: m.symmetries_discrete.to_vec(),
                symmetries_continuous: m
                    .symmetries_continuous
                    .iter()
                    .map(|&(axis, offset)| ContinuousSymmetryOut { axis, offset })
                    .collect(),
            },
        );
    }
    write_json(&dir.join("models_info.json"), &info)
}

/// A ground-truth pose entry of `scene_gt.json`.
#[derive(Clone, Debug, Serialize)]
pub struct SceneGtEntry {
    /// Rotation, row-major.
    #[serde(rename = "cam_R_m2c")]
    pub cam_r_m2c: [f64; 9],
    /// Translation (mm).
    pub cam_t_m2c: [f64; 3],
    /// Object id.
    pub obj_id: u32,
}

impl SceneGtEntry {
    /// The entry of an object at a pose.
    pub fn new(obj_id: u32, pose: &Pose) -> Self {
        SceneGtEntry {
            cam_r_m2c: pose.rotation_row_major(),
            cam_t_m2c: pose.translation.into(),
            obj_id,
        }
    }
}

/// An entry of `scene_gt_info.json`.
#[derive(Clone, Debug, Serialize)]
pub struct SceneGtInfoEntry {
    /// Bounding box `[x, y, w, h]` of the full (unoccluded) mask.
    pub bbox_obj: [i64; 4],
    /// Bounding box of the visible mask.
    pub bbox_visib: [i64; 4],
    /// Pixels of the full mask.
    pub px_count_all: u64,
    /// Pixels of the full mask with a valid depth measurement.
    pub px_count_valid: u64,
    /// Pixels of the visible mask.
    pub px_count_visib: u64,
    /// `px_count_visib / px_count_all` (0 when the object is not in view).
    pub visib_fract: f64,
}

/// An entry of `scene_camera.json`.
#[derive(Clone, Debug, Serialize)]
pub struct SceneCameraEntry {
    /// Intrinsics, row-major.
    #[serde(rename = "cam_K")]
    pub cam_k: [f64; 9],
    /// Depth units in mm.
    pub depth_scale: f64,
}

impl SceneCameraEntry {
    /// The entry of a camera.
    pub fn new(camera: &Camera) -> Self {
        SceneCameraEntry {
            cam_k: camera.k_row_major(),
            depth_scale: camera.depth_scale,
        }
    }
}

/// The dataset-wide `camera.json`.
#[derive(Serialize)]
pub struct CameraFile {
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// Depth units in mm.
    pub depth_scale: f64,
    /// Focal length x.
    pub fx: f64,
    /// Focal length y.
    pub fy: f64,
    /// Image height.
    pub height: u32,
    /// Image width.
    pub width: u32,
}

impl CameraFile {
    /// The file of a camera.
    pub fn new(camera: &Camera) -> Self {
        let (fx, fy, cx, cy) = camera.intrinsics();
        CameraFile {
            cx,
            cy,
            depth_scale: camera.depth_scale,
            fx,
            fy,
            height: camera.height,
            width: camera.width,
        }
    }
}

/// An entry of `test_targets_bop19.json`.
#[derive(Clone, Debug, Serialize, PartialEq, Eq, PartialOrd, Ord)]
pub struct TargetEntry {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Instances to find.
    pub inst_count: u32,
}
