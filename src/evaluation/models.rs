//! The models as a protocol evaluates with them: points, search structure,
//! diameter and symmetries, loaded once per object.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use rand::SeedableRng;
use rayon::prelude::*;

use crate::dataset::{Dataset, ModelSet};
use crate::error::{Error, Result};
use crate::math::{Point3, Pose};
use crate::mesh::{Mesh, load_mesh};
use crate::metrics::nearest::NearestVertexIndex;
use crate::metrics::symmetry::{BOP_MAX_SYM_DISC_STEP, symmetry_transformations};
use crate::protocol::{PointSelection, ProtocolSettings};

/// One object's model, prepared for the metrics.
pub struct EvalModel {
    /// The mesh file read.
    pub path: PathBuf,
    /// The model set actually used.
    pub model_set: ModelSet,
    /// Diameter (mm) from the models-info file of that set.
    pub diameter: f64,
    /// Vertices of the mesh.
    pub vertex_count: usize,
    /// The points the metrics use (model frame).
    pub points: Vec<Point3>,
    /// Nearest-vertex index over `points`.
    pub index: NearestVertexIndex,
    /// Symmetry transformations (identity first) for MSSD and MSPD.
    pub symmetries: Vec<Pose>,
    /// Whether ADD(-S) uses ADD-S for this object.
    pub symmetric: bool,
    /// The mesh itself (for rendering: VSD).
    pub mesh: Mesh,
}

/// Loads the models of `obj_ids` (in parallel) as `settings` asks.
pub fn load_eval_models(
    dataset: &Dataset,
    settings: &ProtocolSettings,
    obj_ids: &BTreeSet<u32>,
) -> Result<BTreeMap<u32, EvalModel>> {
    obj_ids
        .par_iter()
        .map(|&obj_id| {
            let object = dataset.objects.get(&obj_id).ok_or_else(|| {
                Error::Config(format!("object {obj_id} has no model in the dataset"))
            })?;
            let (model, model_set) = object.model(settings.model_set);
            let mesh = load_mesh(&model.path)?;
            let points = select_points(&mesh.vertices, settings, obj_id);
            Ok((
                obj_id,
                EvalModel {
                    path: model.path.clone(),
                    model_set,
                    diameter: model.info.diameter,
                    vertex_count: mesh.vertices.len(),
                    index: NearestVertexIndex::new(&points),
                    points,
                    symmetries: symmetry_transformations(&model.info, BOP_MAX_SYM_DISC_STEP),
                    symmetric: settings.symmetric_object_ids.contains(&obj_id),
                    mesh,
                },
            ))
        })
        .collect()
}

/// The protocol's points of one object. A random selection depends only on
/// the seed and the object id, so every reader and thread count sees the
/// same points.
fn select_points(vertices: &[Point3], settings: &ProtocolSettings, obj_id: u32) -> Vec<Point3> {
    match settings.points {
        PointSelection::AllVertices => vertices.to_vec(),
        PointSelection::SeededRandom { count } => {
            let seed = settings.seed ^ (u64::from(obj_id)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut chosen =
                rand::seq::index::sample(&mut rng, vertices.len(), count.min(vertices.len()))
                    .into_vec();
            chosen.sort_unstable();
            chosen.into_iter().map(|i| vertices[i]).collect()
        }
    }
}
