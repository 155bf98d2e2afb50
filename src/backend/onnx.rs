//! The ONNX backend: a network run through ONNX Runtime (`ort`, loaded at
//! run time from the `onnxruntime` wheel on PyPI).
//!
//! # The input/output contract
//!
//! | name | type | shape | content |
//! |---|---|---|---|
//! | `points` (input) | f32 | `[B, N, 3]` | sampled points, camera frame, **metres** |
//! | `colors` (input) | f32 | `[B, N, 3]` | RGB / 255 at the points |
//! | `choose` (input) | i64 | `[B, N]` | each point's cell in the crop, `row * W + column` |
//! | `rgb` (input) | f32 | `[B, 3, H, W]` | the square crop around the mask, RGB / 255, planar |
//! | `obj_index` (input) | i64 | `[B]` | the object's row in the keypoints (objects by increasing id) |
//! | `directions` (output) | f32 | `[B, N, K + 1, 3]` | vectors from each point towards each keypoint, camera frame; keypoint K is the centre |
//!
//! `B` and `N` may be dynamic; a fixed `N` must equal the points sampled
//! (`--points`). `H` and `W` are read from the model; where they are
//! dynamic, [`DEFAULT_CROP_SIZE`] is used. The crop is the square of side
//! `max(w, h)` centred on the visible mask's box, resampled to `H x W` by
//! nearest neighbour, black outside the image
//! ([`crate::observation::SquareCrop`]).
//!
//! A model whose metadata has [`OBJECT_IDS_KEY`] (as `scripts/train.py`
//! writes it) is checked against the keypoints' objects
//! ([`OnnxModel::check_objects`]). A model whose metadata has
//! [`VOTING_KEY`] (as `scripts/export_onnx.py --voting-theta` writes it)
//! carries the voting settings it was tuned with on validation data
//! ([`tuned_voting`]); run-eval uses them where its flags do not say.
//!
//! # Where ONNX Runtime comes from
//!
//! The shared library is looked up, in order: `ORT_DYLIB_PATH` (a file), then
//! `.venv/lib/python3*/site-packages/onnxruntime/capi/` (the project's Python
//! environment, made by `scripts/setup_python.sh`) in the current folder and
//! in each folder above the executable.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ort::session::Session;
use ort::value::{Tensor, TensorElementType, ValueType};

use super::DirectionModel;
use crate::error::{Error, Result};
use crate::observation::Observation;

/// Crop size used when the model's `rgb` input has dynamic height or width.
pub const DEFAULT_CROP_SIZE: usize = 64;

/// The environment variable that names the ONNX Runtime library.
pub const DYLIB_VARIABLE: &str = "ORT_DYLIB_PATH";

/// Instances per network call.
pub const DEFAULT_BATCH: usize = 32;

/// How to install ONNX Runtime, for error messages.
const INSTALL_HINT: &str = "run `bash scripts/setup_python.sh` (installs onnxruntime==1.24.4 from PyPI into .venv) \
     or set ORT_DYLIB_PATH to a libonnxruntime shared library";

/// The inputs of the contract: name, element type, rank.
const INPUTS: [(&str, TensorElementType, usize); 5] = [
    ("points", TensorElementType::Float32, 3),
    ("colors", TensorElementType::Float32, 3),
    ("choose", TensorElementType::Int64, 2),
    ("rgb", TensorElementType::Float32, 4),
    ("obj_index", TensorElementType::Int64, 1),
];

/// The output of the contract.
const OUTPUT: &str = "directions";

/// A network in an ONNX file, checked against the contract.
pub struct OnnxModel {
    path: PathBuf,
    sessions: SessionPool,
    keypoint_count: usize,
    crop: (usize, usize),
    batch: usize,
    trained_objects: Option<Vec<u32>>,
}

/// The metadata key under which `scripts/train.py` records the object ids
/// a network was trained on, in `obj_index` order (a JSON list).
pub const OBJECT_IDS_KEY: &str = "posebench.keypoint_obj_ids";

/// The metadata key of the voting settings a network was tuned with
/// (`scripts/export_onnx.py --voting-theta COS [--vote-refine]`), a JSON
/// object `{"theta": COS, "refine": BOOL}`.
pub const VOTING_KEY: &str = "posebench.voting";

/// Voting settings recorded in a network: the vote threshold suits the
/// network's angular error, so it is chosen for each network on validation
/// data (the paper's 0.999 suits a network of about a degree).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunedVoting {
    /// The vote threshold on the cosine (`--theta`).
    pub theta: f64,
    /// Re-fit each voted keypoint over its voters (`--vote-refine`).
    pub refine: bool,
}

/// The voting settings the model at `path` records ([`VOTING_KEY`]), when
/// it records them.
pub fn tuned_voting(path: &Path) -> Result<Option<TunedVoting>> {
    let (_, session) = SessionPool::open(path)?;
    let tuned: Option<TunedVoting> = read_metadata(
        &session,
        path,
        VOTING_KEY,
        r#"voting settings ({"theta": cosine, "refine": true or false})"#,
    )?;
    match tuned {
        Some(t) if !(-1.0..=1.0).contains(&t.theta) => Err(Error::data(
            path,
            format!(
                "metadata '{VOTING_KEY}': theta {} is not a cosine (between -1 and 1)",
                t.theta
            ),
        )),
        _ => Ok(tuned),
    }
}

/// Finds the ONNX Runtime shared library (see the module documentation).
pub fn find_onnxruntime() -> Result<PathBuf> {
    if let Some(value) = std::env::var_os(DYLIB_VARIABLE) {
        let path = PathBuf::from(value);
        if path.is_file() {
            return Ok(path);
        }
        return Err(Error::Config(format!(
            "{DYLIB_VARIABLE}={} is not a file: {INSTALL_HINT}",
            path.display()
        )));
    }
    project_roots()
        .iter()
        .find_map(|root| library_in_venv(&root.join(".venv")))
        .ok_or_else(|| {
            Error::Config(format!(
                "the ONNX Runtime library was not found (no {DYLIB_VARIABLE}, no .venv with onnxruntime here or above the executable): {INSTALL_HINT}"
            ))
        })
}

/// Where the project's files are looked for: the current folder, then each
/// folder above the executable (so `target/release/posebench` finds the
/// checkout it was built in).
fn project_roots() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = std::env::current_dir().into_iter().collect();
    if let Ok(exe) = std::env::current_exe() {
        roots.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
    }
    roots
}

/// `relative` from the current folder when it is a file there, else the
/// first under the project roots that is (the current folder, then each
/// folder above the executable): for files that
/// ship with the project, such as the trained model in `data/models/`.
pub fn find_project_file(relative: &Path) -> Option<PathBuf> {
    if relative.is_file() {
        return Some(relative.to_path_buf());
    }
    project_roots()
        .into_iter()
        .map(|root| root.join(relative))
        .find(|path| path.is_file())
}

/// The library of the `onnxruntime` wheel in a virtual environment.
fn library_in_venv(venv: &Path) -> Option<PathBuf> {
    let lib = std::fs::read_dir(venv.join("lib")).ok()?;
    let mut found: Vec<PathBuf> = lib
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("python"))
        .flat_map(|e| {
            let capi = e.path().join("site-packages/onnxruntime/capi");
            std::fs::read_dir(capi).into_iter().flatten().flatten()
        })
        .map(|e| e.path())
        .filter(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
            name.is_some_and(|n| {
                n.starts_with("libonnxruntime.so.")
                    || (n.starts_with("libonnxruntime.") && n.ends_with(".dylib"))
                    || n == "onnxruntime.dll"
            })
        })
        .collect();
    found.sort();
    found.pop()
}

/// Loads ONNX Runtime and builds its environment, once per process.
fn environment() -> Result<ort::environment::Environment> {
    static LOADED: OnceLock<std::result::Result<ort::environment::Environment, String>> =
        OnceLock::new();
    LOADED
        .get_or_init(|| {
            let path = find_onnxruntime().map_err(|e| e.to_string())?;
            let builder = ort::init_from(&path).map_err(|e| {
                format!(
                    "cannot load ONNX Runtime from {}: {e}; {INSTALL_HINT}",
                    path.display()
                )
            })?;
            builder
                .with_name("posebench")
                .build()
                .map_err(|e| format!("ONNX Runtime from {}: {e}", path.display()))
        })
        .clone()
        .map_err(Error::Config)
}

/// The sessions of one ONNX file: each call takes an idle one (or opens
/// one), so calls from several threads run in parallel; each session has
/// one intra-op thread (the callers run one per worker).
pub(crate) struct SessionPool {
    path: PathBuf,
    idle: Mutex<Vec<Session>>,
}

impl SessionPool {
    /// Opens `path` (which must exist) and returns the pool with a first
    /// session, to check the model's contract on.
    pub(crate) fn open(path: &Path) -> Result<(Self, Session)> {
        if !path.is_file() {
            return Err(Error::read(
                path,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
            ));
        }
        let pool = SessionPool {
            path: path.to_path_buf(),
            idle: Mutex::new(Vec::new()),
        };
        let session = pool.new_session()?;
        Ok((pool, session))
    }

    /// Gives `session` to the pool.
    pub(crate) fn keep(&mut self, session: Session) -> Result<()> {
        self.idle.get_mut().map_err(|_| poisoned())?.push(session);
        Ok(())
    }

    /// Runs `f` on an idle session.
    pub(crate) fn with_session<T>(&self, f: impl FnOnce(&mut Session) -> Result<T>) -> Result<T> {
        let idle = self.idle.lock().map_err(|_| poisoned())?.pop();
        let mut session = match idle {
            Some(s) => s,
            None => self.new_session()?,
        };
        let result = f(&mut session);
        self.idle.lock().map_err(|_| poisoned())?.push(session);
        result
    }

    fn new_session(&self) -> Result<Session> {
        let fail = |e: String| {
            Error::data(
                &self.path,
                format!("ONNX Runtime cannot load the model: {e}"),
            )
        };
        let environment = environment()?;
        Session::builder(&environment)
            .map_err(|e| fail(e.to_string()))?
            .with_intra_threads(1)
            .map_err(|e| fail(e.to_string()))?
            .commit_from_file(&self.path)
            .map_err(|e| fail(e.to_string()))
    }
}

/// The model's metadata entry `key` as JSON of type `T`, when it has one.
pub(crate) fn read_metadata<T: serde::de::DeserializeOwned>(
    session: &Session,
    path: &Path,
    key: &str,
    what: &str,
) -> Result<Option<T>> {
    let metadata = session
        .metadata()
        .map_err(|e| Error::data(path, format!("cannot read the model's metadata: {e}")))?;
    metadata
        .custom(key)
        .map(|text| {
            serde_json::from_str(&text).map_err(|e| {
                Error::data(
                    path,
                    format!("metadata '{key}' is not {what} ({e}): {text}"),
                )
            })
        })
        .transpose()
}

impl OnnxModel {
    /// Loads `path` and checks its inputs and output against the contract,
    /// for `keypoint_count` (K + 1) keypoints and `points` points per
    /// instance.
    pub fn load(path: &Path, keypoint_count: usize, points: usize, batch: usize) -> Result<Self> {
        let (sessions, session) = SessionPool::open(path)?;
        let mut model = OnnxModel {
            path: path.to_path_buf(),
            sessions,
            keypoint_count,
            crop: (DEFAULT_CROP_SIZE, DEFAULT_CROP_SIZE),
            batch: batch.max(1),
            trained_objects: None,
        };
        model.crop = model.check_contract(&session, points)?;
        model.trained_objects =
            read_metadata(&session, path, OBJECT_IDS_KEY, "a list of object ids")?;
        model.sessions.keep(session)?;
        Ok(model)
    }

    /// The object ids the network was trained on, in `obj_index` order, when
    /// its metadata records them ([`OBJECT_IDS_KEY`]).
    pub fn trained_objects(&self) -> Option<&[u32]> {
        self.trained_objects.as_deref()
    }

    /// Checks that the network was trained on `objects` (the keypoints'
    /// object ids, in `obj_index` order), when its metadata says.
    pub fn check_objects(&self, objects: &[u32]) -> Result<()> {
        match self.trained_objects() {
            Some(trained) if trained != objects => Err(Error::data(
                &self.path,
                format!(
                    "the network was trained on objects {trained:?} (its obj_index rows), but the keypoints are of objects {objects:?}"
                ),
            )),
            _ => Ok(()),
        }
    }

    /// Checks names, element types and shapes; returns the crop size.
    fn check_contract(&self, session: &Session, points: usize) -> Result<(usize, usize)> {
        let fault = |m: String| Error::data(&self.path, m);
        let expected: Vec<&str> = INPUTS.iter().map(|i| i.0).collect();
        check_input_names(session, &self.path, &expected, "the model", "the contract")?;
        let mut shapes = std::collections::BTreeMap::new();
        for input in session.inputs() {
            let (_, ty, rank) = INPUTS
                .iter()
                .find(|i| i.0 == input.name())
                .copied()
                .ok_or_else(|| fault(format!("unexpected input {}", input.name())))?;
            let shape = tensor_shape(input.dtype(), ty)
                .map_err(|m| fault(format!("input '{}': {m}", input.name())))?;
            if shape.len() != rank {
                return Err(fault(format!(
                    "input '{}' has shape {}, the contract's has rank {rank}",
                    input.name(),
                    show_shape(&shape)
                )));
            }
            shapes.insert(input.name().to_string(), shape);
        }
        let expect_dim = |name: &str, axis: usize, value: usize, what: &str| -> Result<()> {
            let d = shapes[name][axis];
            if d >= 0 && d as usize != value {
                return Err(fault(format!(
                    "input '{name}' has shape {}: dimension {axis} must be {value} ({what})",
                    show_shape(&shapes[name])
                )));
            }
            Ok(())
        };
        expect_dim("points", 2, 3, "x, y, z")?;
        expect_dim("colors", 2, 3, "r, g, b")?;
        expect_dim("rgb", 1, 3, "r, g, b planes")?;
        for name in ["points", "colors", "choose"] {
            expect_dim(name, 1, points, "the points sampled per instance")?;
        }
        let output = session
            .outputs()
            .iter()
            .find(|o| o.name() == OUTPUT)
            .ok_or_else(|| {
                fault(format!(
                    "the model has no output '{OUTPUT}' (its outputs: {})",
                    output_names(session)
                ))
            })?;
        let out_shape = tensor_shape(output.dtype(), TensorElementType::Float32)
            .map_err(|m| fault(format!("output '{OUTPUT}': {m}")))?;
        if out_shape.len() != 4
            || (out_shape[3] >= 0 && out_shape[3] != 3)
            || (out_shape[2] >= 0 && out_shape[2] as usize != self.keypoint_count)
        {
            return Err(fault(format!(
                "output '{OUTPUT}' has shape {}, expected [B, N, {}, 3] (K + 1 keypoints)",
                show_shape(&out_shape),
                self.keypoint_count
            )));
        }
        let rgb = &shapes["rgb"];
        let side = |d: i64| if d > 0 { d as usize } else { DEFAULT_CROP_SIZE };
        Ok((side(rgb[2]), side(rgb[3])))
    }

    /// Runs one batch through a session.
    fn run_batch(
        &self,
        session: &mut Session,
        batch: &[&Observation],
    ) -> Result<Vec<Vec<[f32; 3]>>> {
        let fault = |m: String| Error::data(&self.path, m);
        let b = batch.len();
        let n = batch.first().map_or(0, |o| o.sampled.points.len());
        let (h, w) = self.crop;
        let mut points = Vec::with_capacity(b * n * 3);
        let mut colors = Vec::with_capacity(b * n * 3);
        let mut choose = Vec::with_capacity(b * n);
        let mut rgb = Vec::with_capacity(b * 3 * h * w);
        let mut obj_index = Vec::with_capacity(b);
        for o in batch {
            let crop = o
                .crop
                .as_ref()
                .ok_or_else(|| Error::Internal("an instance without its RGB crop".into()))?;
            if o.sampled.points.len() != n {
                return Err(Error::Internal("instances of a batch differ in N".into()));
            }
            points.extend(
                o.sampled
                    .points
                    .iter()
                    .flat_map(|p| [p.x, p.y, p.z].map(|c| (c / 1000.0) as f32)),
            );
            colors.extend(o.sampled.colors.iter().flatten().copied());
            choose.extend_from_slice(&crop.choose);
            rgb.extend_from_slice(&crop.planes);
            obj_index.push(o.obj_index as i64);
        }
        let tensor_error = |e: ort::Error| fault(format!("cannot build an input tensor: {e}"));
        let inputs = ort::inputs! {
            "points" => Tensor::from_array(([b, n, 3], points)).map_err(tensor_error)?,
            "colors" => Tensor::from_array(([b, n, 3], colors)).map_err(tensor_error)?,
            "choose" => Tensor::from_array(([b, n], choose)).map_err(tensor_error)?,
            "rgb" => Tensor::from_array(([b, 3, h, w], rgb)).map_err(tensor_error)?,
            "obj_index" => Tensor::from_array(([b], obj_index)).map_err(tensor_error)?,
        };
        let outputs = session
            .run(inputs)
            .map_err(|e| fault(format!("inference failed: {e}")))?;
        let value = outputs
            .get(OUTPUT)
            .ok_or_else(|| fault(format!("the model gave no output '{OUTPUT}'")))?;
        let (shape, data) = value
            .try_extract_tensor::<f32>()
            .map_err(|e| fault(format!("output '{OUTPUT}' is not an f32 tensor: {e}")))?;
        let k = self.keypoint_count;
        if **shape != [b as i64, n as i64, k as i64, 3] {
            return Err(fault(format!(
                "output '{OUTPUT}' has shape {} for a batch of {b} instances of {n} points, expected [{b}, {n}, {k}, 3]",
                show_shape(shape)
            )));
        }
        Ok(data
            .chunks_exact(n * k * 3)
            .map(|instance| {
                instance
                    .chunks_exact(3)
                    .map(|v| [v[0], v[1], v[2]])
                    .collect()
            })
            .collect())
    }
}

/// Checks that the model at `path` has exactly the inputs `expected`, in
/// any order; `who` and `contract` name the model and its contract in the
/// message ("the model", "the contract").
pub(crate) fn check_input_names(
    session: &Session,
    path: &Path,
    expected: &[&str],
    who: &str,
    contract: &str,
) -> Result<()> {
    let names: Vec<&str> = session.inputs().iter().map(|i| i.name()).collect();
    if names.len() != expected.len() || expected.iter().any(|e| !names.contains(e)) {
        return Err(Error::data(
            path,
            format!(
                "{who}'s inputs are [{}], {contract}'s are [{}]",
                names.join(", "),
                expected.join(", ")
            ),
        ));
    }
    Ok(())
}

/// The names of a model's outputs, comma-separated, for messages.
pub(crate) fn output_names(session: &Session) -> String {
    session
        .outputs()
        .iter()
        .map(|o| o.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The shape of a tensor type with the wanted element type.
pub(crate) fn tensor_shape(
    dtype: &ValueType,
    wanted: TensorElementType,
) -> std::result::Result<Vec<i64>, String> {
    match dtype {
        ValueType::Tensor { ty, shape, .. } if *ty == wanted => Ok(shape.to_vec()),
        ValueType::Tensor { ty, .. } => {
            Err(format!("element type {ty}, the contract's is {wanted}"))
        }
        other => Err(format!("{other} is not a tensor")),
    }
}

/// A shape as `[B, N, 3]`, dynamic dimensions as `?`.
pub(crate) fn show_shape(shape: &[i64]) -> String {
    let dims: Vec<String> = shape
        .iter()
        .map(|&d| {
            if d < 0 {
                "?".to_string()
            } else {
                d.to_string()
            }
        })
        .collect();
    format!("[{}]", dims.join(", "))
}

fn poisoned() -> Error {
    Error::Internal("a thread panicked while holding the ONNX sessions".to_string())
}

impl DirectionModel for OnnxModel {
    fn keypoint_count(&self) -> usize {
        self.keypoint_count
    }

    fn crop_size(&self) -> Option<(usize, usize)> {
        Some(self.crop)
    }

    fn batch_size(&self) -> usize {
        self.batch
    }

    fn predict(&self, batch: &[&Observation]) -> Result<Vec<Vec<[f32; 3]>>> {
        if batch.is_empty() {
            return Ok(Vec::new());
        }
        self.sessions
            .with_session(|session| self.run_batch(session, batch))
    }
}
