//! The paper's learned refiner: DenseFusion's iterative pose refinement
//! network, run through ONNX Runtime (`--refine net:MODEL.onnx`).
//!
//! # The refiner's contract
//!
//! | name | type | shape | content |
//! |---|---|---|---|
//! | `points` (input) | f32 | `[B, N, 3]` | the observed points in the current estimate's model frame, `Rᵀ (p - t)`, **metres** |
//! | `colors` (input) | f32 | `[B, N, 3]` | RGB / 255 at the points |
//! | `obj_index` (input) | i64 | `[B]` | the object's row in the refiner's objects |
//! | `rotation` (output) | f32 | `[B, 4]` | the residual rotation `R_d`, a quaternion `(w, x, y, z)` (normalised here) |
//! | `translation` (output) | f32 | `[B, 3]` | the residual translation `t_d`, metres |
//!
//! One call is one iteration: the pose `(R, t)` becomes `(R R_d, R t_d + t)`
//! (the residual is in the current estimate's model frame, as DenseFusion's
//! `my_mat_final = my_mat @ my_mat_2`), and the next iteration sees the
//! points transformed by the new pose. `B` and `N` may be dynamic; a fixed
//! `N` must equal the points sampled. The metadata entry
//! [`REFINER_OBJECT_IDS_KEY`] (a JSON list of object ids, in `obj_index`
//! order, as `scripts/train_refiner.py` writes it) is required: it says
//! which objects the refiner knows, and each instance's `obj_index` is its
//! object's place in that list.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Quaternion, UnitQuaternion};
use ort::session::Session;
use ort::value::{Tensor, TensorElementType};
use serde::{Deserialize, Serialize};

use super::refine::{PoseRefiner, RefineInput, Refined};
use crate::backend::onnx::{
    SessionPool, check_input_names, output_names, read_metadata, show_shape, tensor_shape,
};
use crate::error::{Error, Result};
use crate::math::{Pose, Vector3};

/// The metadata key of the object ids a refiner was trained on.
pub const REFINER_OBJECT_IDS_KEY: &str = "posebench.refiner_obj_ids";

/// Iterations when `--refine net:MODEL.onnx` gives none (DenseFusion
/// evaluates with 2).
pub const DEFAULT_ITERATIONS: usize = 2;

/// The inputs of the contract: name, element type, rank.
const INPUTS: [(&str, TensorElementType, usize); 3] = [
    ("points", TensorElementType::Float32, 3),
    ("colors", TensorElementType::Float32, 3),
    ("obj_index", TensorElementType::Int64, 1),
];

/// The outputs of the contract: name and the size of their last dimension.
const OUTPUTS: [(&str, i64); 2] = [("rotation", 4), ("translation", 3)];

/// A learned refiner as the run's config names it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetRefinerSpec {
    /// The ONNX file.
    pub model: PathBuf,
    /// Refinement iterations per instance.
    pub iterations: usize,
}

impl NetRefinerSpec {
    /// The refiner in words, for outputs.
    pub fn describe(&self) -> String {
        format!(
            "net:{} (learned iterative refiner, {} iterations)",
            self.model.display(),
            self.iterations
        )
    }
}

/// A learned refiner, loaded and checked against its contract.
pub struct NetRefiner {
    path: PathBuf,
    sessions: SessionPool,
    iterations: usize,
    /// The row of each object the refiner knows.
    rows: BTreeMap<u32, i64>,
}

impl NetRefiner {
    /// Loads `spec.model`, checks it against the contract for `points`
    /// points per instance, and checks that it knows every object of
    /// `obj_ids`.
    pub fn load(spec: &NetRefinerSpec, points: usize, obj_ids: &[u32]) -> Result<Self> {
        let path = &spec.model;
        if spec.iterations == 0 {
            return Err(Error::setting(
                "refiner iterations",
                0,
                "must be at least 1",
            ));
        }
        let (mut sessions, session) = SessionPool::open(path)?;
        check_contract(&session, path, points)?;
        let objects: Vec<u32> =
            read_metadata(&session, path, REFINER_OBJECT_IDS_KEY, "a list of object ids")?
                .ok_or_else(|| {
                    Error::data(
                        path,
                        format!(
                            "the refiner's metadata has no '{REFINER_OBJECT_IDS_KEY}' (the object ids of its obj_index rows, \
                             which scripts/train_refiner.py writes)"
                        ),
                    )
                })?;
        let rows: BTreeMap<u32, i64> = objects
            .iter()
            .enumerate()
            .map(|(row, &id)| (id, row as i64))
            .collect();
        if let Some(missing) = obj_ids.iter().find(|id| !rows.contains_key(id)) {
            return Err(Error::data(
                path,
                format!(
                    "the refiner was trained on objects {objects:?}, not on object {missing}, which the dataset's targets need"
                ),
            ));
        }
        sessions.keep(session)?;
        Ok(NetRefiner {
            path: path.clone(),
            sessions,
            iterations: spec.iterations,
            rows,
        })
    }

    /// One iteration over `batch` at `poses`: the residuals `(R_d, t_d)`
    /// (t_d in mm).
    fn residuals(
        &self,
        session: &mut Session,
        batch: &[RefineInput],
        poses: &[Pose],
    ) -> Result<Vec<(UnitQuaternion<f64>, Vector3)>> {
        let fault = |m: String| Error::data(&self.path, m);
        let b = batch.len();
        let n = batch[0].observation.sampled.points.len();
        let mut points = Vec::with_capacity(b * n * 3);
        let mut colors = Vec::with_capacity(b * n * 3);
        let mut obj_index = Vec::with_capacity(b);
        for (input, pose) in batch.iter().zip(poses) {
            let sampled = &input.observation.sampled;
            if sampled.points.len() != n || sampled.colors.len() != n {
                return Err(Error::Internal(
                    "instances of a refiner batch differ in N or lack colours".into(),
                ));
            }
            let inverse = pose.inverse();
            points.extend(sampled.points.iter().flat_map(|p| {
                let x = inverse.transform_point(p);
                [x.x, x.y, x.z].map(|c| (c / 1000.0) as f32)
            }));
            colors.extend(sampled.colors.iter().flatten().copied());
            obj_index.push(self.rows[&input.observation.obj_id]);
        }
        let tensor_error = |e: ort::Error| fault(format!("cannot build an input tensor: {e}"));
        let inputs = ort::inputs! {
            "points" => Tensor::from_array(([b, n, 3], points)).map_err(tensor_error)?,
            "colors" => Tensor::from_array(([b, n, 3], colors)).map_err(tensor_error)?,
            "obj_index" => Tensor::from_array(([b], obj_index)).map_err(tensor_error)?,
        };
        let outputs = session
            .run(inputs)
            .map_err(|e| fault(format!("inference failed: {e}")))?;
        let read = |name: &str, width: usize| -> Result<Vec<f32>> {
            let value = outputs
                .get(name)
                .ok_or_else(|| fault(format!("the refiner gave no output '{name}'")))?;
            let (shape, data) = value
                .try_extract_tensor::<f32>()
                .map_err(|e| fault(format!("output '{name}' is not an f32 tensor: {e}")))?;
            if **shape != [b as i64, width as i64] {
                return Err(fault(format!(
                    "output '{name}' has shape {} for a batch of {b}, expected [{b}, {width}]",
                    show_shape(shape)
                )));
            }
            Ok(data.to_vec())
        };
        let rotation = read("rotation", 4)?;
        let translation = read("translation", 3)?;
        rotation
            .chunks_exact(4)
            .zip(translation.chunks_exact(3))
            .map(|(q, t)| {
                let q = Quaternion::new(
                    f64::from(q[0]),
                    f64::from(q[1]),
                    f64::from(q[2]),
                    f64::from(q[3]),
                );
                let t = Vector3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2])) * 1000.0;
                if !(q.norm() > 0.0 && q.coords.iter().chain(t.iter()).all(|v| v.is_finite())) {
                    return Err(fault(
                        "the refiner gave a non-finite or zero residual".to_string(),
                    ));
                }
                Ok((UnitQuaternion::from_quaternion(q), t))
            })
            .collect()
    }
}

impl PoseRefiner for NetRefiner {
    fn name(&self) -> &'static str {
        "refine_net"
    }

    fn needs_colours(&self) -> bool {
        true
    }

    fn refine(&self, batch: &[RefineInput]) -> Result<Vec<Refined>> {
        if batch.is_empty() {
            return Ok(Vec::new());
        }
        let t = Instant::now();
        let mut poses: Vec<Pose> = batch.iter().map(|input| input.pose).collect();
        self.sessions.with_session(|session| {
            for _ in 0..self.iterations {
                let residuals = self.residuals(session, batch, &poses)?;
                for (pose, (rotation, translation)) in poses.iter_mut().zip(residuals) {
                    *pose = Pose {
                        rotation: pose.rotation * rotation.to_rotation_matrix().into_inner(),
                        translation: pose.rotation * translation + pose.translation,
                    };
                }
            }
            Ok(())
        })?;
        let seconds = t.elapsed().as_secs_f64() / batch.len() as f64;
        Ok(poses
            .into_iter()
            .map(|pose| Refined {
                pose,
                iterations: self.iterations,
                seconds,
            })
            .collect())
    }
}

/// Checks the refiner's inputs and outputs against the contract.
fn check_contract(session: &Session, path: &Path, points: usize) -> Result<()> {
    let fault = |m: String| Error::data(path, m);
    let expected: Vec<&str> = INPUTS.iter().map(|i| i.0).collect();
    check_input_names(
        session,
        path,
        &expected,
        "the refiner",
        "the refiner contract",
    )?;
    for input in session.inputs() {
        let Some(&(name, ty, rank)) = INPUTS.iter().find(|i| i.0 == input.name()) else {
            continue;
        };
        let shape =
            tensor_shape(input.dtype(), ty).map_err(|m| fault(format!("input '{name}': {m}")))?;
        let wrong = shape.len() != rank
            || (rank == 3 && shape[2] >= 0 && shape[2] != 3)
            || (rank == 3 && shape[1] >= 0 && shape[1] as usize != points);
        if wrong {
            let expected = if rank == 3 {
                format!("[B, {points}, 3]")
            } else {
                "[B]".to_string()
            };
            return Err(fault(format!(
                "input '{name}' has shape {}, the refiner contract's is {expected}",
                show_shape(&shape)
            )));
        }
    }
    for (name, width) in OUTPUTS {
        let output = session
            .outputs()
            .iter()
            .find(|o| o.name() == name)
            .ok_or_else(|| {
                fault(format!(
                    "the refiner has no output '{name}' (its outputs: {}); the refiner contract's are rotation [B, 4] and translation [B, 3]",
                    output_names(session)
                ))
            })?;
        let shape = tensor_shape(output.dtype(), TensorElementType::Float32)
            .map_err(|m| fault(format!("output '{name}': {m}")))?;
        if shape.len() != 2 || (shape[1] >= 0 && shape[1] != width) {
            return Err(fault(format!(
                "output '{name}' has shape {}, the refiner contract's is [B, {width}]",
                show_shape(&shape)
            )));
        }
    }
    Ok(())
}
