//! The models as a protocol evaluates with them: points, search structure,
//! diameter and symmetries, loaded once per object.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use rand::SeedableRng;
use rayon::prelude::*;

use crate::cache::Cache;
use crate::dataset::{Dataset, ModelSet, ObjectInfo};
use crate::error::{Error, Result};
use crate::math::{Point3, Pose};
use crate::mesh::{Mesh, load_mesh, load_mesh_vertices};
use crate::metrics::nearest::NearestVertexIndex;
use crate::metrics::symmetry::{BOP_MAX_SYM_DISC_STEP, symmetry_transformations};
use crate::protocol::{PointSelection, ProtocolSettings};

/// One object's model, prepared for the metrics.
#[derive(Clone)]
pub struct EvalModel {
    /// The mesh file read.
    pub path: PathBuf,
    /// The model set actually used.
    pub model_set: ModelSet,
    /// Diameter (mm): from the models-info file of that set, or the
    /// protocol's own table.
    pub diameter: f64,
    /// Vertices of the mesh.
    pub vertex_count: usize,
    /// The points the metrics use (model frame); for a protocol that draws
    /// vertices per frame, every vertex (each frame draws its own,
    /// [`EvalModel::frame_points`]).
    pub points: Vec<Point3>,
    /// Nearest-vertex index over `points`.
    pub index: NearestVertexIndex,
    /// The indices (into the mesh's vertices) of the points drawn once for
    /// the object, when the protocol draws them so.
    pub drawn: Option<Vec<usize>>,
    /// Symmetry transformations (identity first) for MSSD and MSPD.
    pub symmetries: Vec<Pose>,
    /// Whether ADD(-S) uses ADD-S for this object.
    pub symmetric: bool,
    /// The mesh itself (for rendering: VSD); without its faces where the
    /// scoring renders nothing (a dataset without depth, detection).
    pub mesh: Mesh,
}

/// Loads the models of `obj_ids` (in parallel) as `settings` asks, the
/// meshes whole.
pub fn load_eval_models(
    dataset: &Dataset,
    settings: &ProtocolSettings,
    obj_ids: &BTreeSet<u32>,
) -> Result<BTreeMap<u32, EvalModel>> {
    load_models(dataset, settings, obj_ids, usize::MAX, true)
}

/// [`load_eval_models`] for about `nearest_queries` nearest-vertex queries
/// per model (none, for detection, whose errors need no ADD-S, builds no
/// Delaunay graph), the meshes' faces read only `with_faces` (for
/// rendering).
pub(super) fn load_models(
    dataset: &Dataset,
    settings: &ProtocolSettings,
    obj_ids: &BTreeSet<u32>,
    nearest_queries: usize,
    with_faces: bool,
) -> Result<BTreeMap<u32, EvalModel>> {
    let mut files = obj_ids
        .iter()
        .map(|&obj_id| {
            let object = dataset.objects.get(&obj_id).ok_or_else(|| {
                Error::Config(format!("object {obj_id} has no model in the dataset"))
            })?;
            let path = mesh_file(object, settings);
            let size = std::fs::metadata(&path).map_or(0, |m| m.len());
            Ok((size, obj_id, object, path))
        })
        .collect::<Result<Vec<_>>>()?;
    // The largest files first, each thread taking the next model when it is
    // free: their Delaunay graphs take longest, and started first they leave
    // the small ones to even out the threads (the result does not depend on
    // the order).
    files.sort_unstable_by_key(|&(size, obj_id, _, _)| std::cmp::Reverse((size, obj_id)));
    let cache = Cache::from_environment();
    files
        .into_iter()
        .par_bridge()
        .map(|(_, obj_id, object, path)| {
            let (model, model_set) = object.model(settings.model_set);
            let mut mesh = if with_faces {
                load_mesh(&path)?
            } else {
                load_mesh_vertices(&path)?
            };
            if settings.models_dir.is_some() {
                // PVNet's meshes are in metres.
                for v in &mut mesh.vertices {
                    *v *= 1000.0;
                }
            }
            let drawn = match settings.points {
                PointSelection::DrawnPerObject { count } => Some(draw_vertices(
                    mesh.vertices.len(),
                    count,
                    object_seed(settings.seed, obj_id),
                )),
                PointSelection::AllVertices | PointSelection::DrawnPerFrame { .. } => None,
            };
            let points: Vec<Point3> = match &drawn {
                Some(indices) => indices.iter().map(|&i| mesh.vertices[i]).collect(),
                None => mesh.vertices.clone(),
            };
            Ok((
                obj_id,
                EvalModel {
                    path,
                    model_set,
                    diameter: settings.diameter(obj_id, model.info.diameter),
                    vertex_count: mesh.vertices.len(),
                    index: NearestVertexIndex::for_queries_cached(&points, nearest_queries, &cache),
                    points,
                    drawn,
                    symmetries: symmetry_transformations(&model.info, BOP_MAX_SYM_DISC_STEP),
                    symmetric: settings.symmetric_object_ids.contains(&obj_id),
                    mesh,
                },
            ))
        })
        .collect()
}

/// The mesh file of `object` under `settings`: in the protocol's own
/// models folder, or the dataset's model of the set it asks for.
fn mesh_file(object: &ObjectInfo, settings: &ProtocolSettings) -> PathBuf {
    match &settings.models_dir {
        Some(dir) => {
            let name = object.name();
            dir.join(&name).join(format!("{name}.ply"))
        }
        None => object.model(settings.model_set).0.path.clone(),
    }
}

/// The seed of an object's draw.
fn object_seed(seed: u64, obj_id: u32) -> u64 {
    seed ^ u64::from(obj_id).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// `count` distinct indices below `n` (all of them when `n <= count`),
/// drawn with `seed`, in increasing order.
fn draw_vertices(n: usize, count: usize, seed: u64) -> Vec<usize> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut chosen = rand::seq::index::sample(&mut rng, n, count.min(n)).into_vec();
    chosen.sort_unstable();
    chosen
}

/// The points one frame scores an object with, under a protocol that draws
/// them per frame.
pub struct FramePoints {
    /// The points (model frame).
    pub points: Vec<Point3>,
    /// Nearest-vertex index over `points`.
    pub index: NearestVertexIndex,
}

impl EvalModel {
    /// The indices (into the mesh's vertices) of [`EvalModel::frame_points`].
    pub fn frame_indices(&self, count: usize, seed: u64, im_id: u32, obj_id: u32) -> Vec<usize> {
        let frame_seed =
            object_seed(seed, obj_id) ^ (u64::from(im_id) + 1).wrapping_mul(0xD1B5_4A32_D192_ED03);
        draw_vertices(self.points.len(), count, frame_seed)
    }

    /// The vertices drawn for frame `im_id` when the protocol draws `count`
    /// per frame: they depend only on the seed, the frame number and the
    /// object, so every reader, layout and thread count sees the same.
    pub fn frame_points(&self, count: usize, seed: u64, im_id: u32, obj_id: u32) -> FramePoints {
        let indices = self.frame_indices(count, seed, im_id, obj_id);
        let points: Vec<Point3> = indices.iter().map(|&i| self.points[i]).collect();
        FramePoints {
            // One frame's estimates query it: too few for a Delaunay graph.
            index: NearestVertexIndex::for_queries(&points, points.len()),
            points,
        }
    }
}
