//! The Python module `posebench6d._posebench`: posebench's pose errors (the
//! BOP toolkit's `pose_error` functions over batches of poses), its
//! evaluation of a results file, and an in-memory scorer. The Python
//! package (`python/posebench6d/`) wraps these with the toolkit's argument
//! conventions; errors are raised as `posebench6d.PosebenchError` with the
//! command line's one-line messages.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use numpy::{
    PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods,
};
use posebench::dataset::{Dataset, ImageId, TargetSet};
use posebench::estimates::Estimate;
use posebench::evaluation::detection::{DetectedEstimate, DetectionPairErrors};
use posebench::evaluation::errors::PAIR_ERRORS;
use posebench::evaluation::{
    CRITERIA, Candidates, EvalModel, Evaluation, Scoring, VSD_TAU_COUNT, load_eval_models,
};
use posebench::math::{Camera, Matrix3, Point3, Pose, Vector3};
use posebench::metrics::nearest::NearestVertexIndex;
use posebench::metrics::pose_error;
use posebench::progress::Silent;
use posebench::protocol::{MissRule, Protocol, ProtocolSettings};
use posebench::report::{RunContext, RunReport, SummaryJson, detection_summary};
use posebench::run::{
    Backend, DetectionResults, RunConfig, Task, execute, execute_detection, scoring_setup,
};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

create_exception!(
    _posebench,
    PosebenchError,
    PyException,
    "Bad input or a bad setting: the message names the file or the value, in one line, as posebench's command line says it."
);

/// A library error as the command line says it: its causes joined by `: `, on one line.
fn library_error(e: posebench::Error) -> PyErr {
    let mut message = e.to_string();
    let mut source = std::error::Error::source(&e);
    while let Some(cause) = source {
        message.push_str(": ");
        message.push_str(&cause.to_string());
        source = cause.source();
    }
    PosebenchError::new_err(message.replace(['\n', '\r'], " "))
}

fn input_error(message: String) -> PyErr {
    PosebenchError::new_err(message)
}

/// Poses from rotations `(B, 3, 3)` and translations `(B, 3)`, each checked finite.
fn poses(
    r: &PyReadonlyArray3<'_, f64>,
    t: &PyReadonlyArray2<'_, f64>,
    name: &str,
) -> PyResult<Vec<Pose>> {
    let (rs, ts) = (r.shape(), t.shape());
    if rs[1..] != [3, 3] || ts[1] != 3 || rs[0] != ts[0] {
        return Err(input_error(format!(
            "R_{name} must be (B, 3, 3) and t_{name} (B, 3) with the same B; they are {rs:?} and {ts:?}"
        )));
    }
    let (r, t) = (r.as_array(), t.as_array());
    (0..rs[0])
        .map(|b| {
            let rotation = Matrix3::from_fn(|i, j| r[[b, i, j]]);
            let translation = Vector3::from_fn(|i, _| t[[b, i]]);
            let pose = Pose {
                rotation,
                translation,
            };
            if pose.is_finite() {
                Ok(pose)
            } else {
                Err(input_error(format!(
                    "pose {b} of R_{name}, t_{name} has a NaN or infinite value"
                )))
            }
        })
        .collect()
}

/// Points `(N, 3)`, at least one, finite.
fn points(pts: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<Point3>> {
    let s = pts.shape();
    if s[1] != 3 || s[0] == 0 {
        return Err(input_error(format!(
            "pts must be (N, 3) with N >= 1; it is {s:?}"
        )));
    }
    let a = pts.as_array();
    let out: Vec<Point3> = (0..s[0])
        .map(|i| Point3::new(a[[i, 0]], a[[i, 1]], a[[i, 2]]))
        .collect();
    if out.iter().any(|p| !p.coords.iter().all(|v| v.is_finite())) {
        return Err(input_error("pts has a NaN or infinite value".to_string()));
    }
    Ok(out)
}

/// The camera of `K` (3 x 3); the image size does not enter the errors.
fn camera(k: Option<PyReadonlyArray2<'_, f64>>) -> PyResult<Camera> {
    let k = k.ok_or_else(|| input_error("K (the 3 x 3 camera matrix) is needed".to_string()))?;
    if k.shape() != [3, 3] {
        return Err(input_error(format!(
            "K must be 3 x 3; it is {:?}",
            k.shape()
        )));
    }
    let a = k.as_array();
    let mut cam = Camera::linemod();
    cam.k = Matrix3::from_fn(|i, j| a[[i, j]]);
    Ok(cam)
}

/// One pose error of a batch of estimate and ground-truth pairs: `kind` is
/// `add`, `adi`, `mssd`, `mspd`, `proj`, `re` or `te`. `syms_r` `(S, 3, 3)`
/// and `syms_t` `(S, 3)` are the symmetry transformations (the identity
/// among them) of MSSD and MSPD; `K` the camera of MSPD and proj. The
/// batch is computed in parallel with the GIL released.
#[pyfunction]
#[pyo3(signature = (kind, r_est, t_est, r_gt, t_gt, pts=None, k=None, syms_r=None, syms_t=None))]
#[allow(clippy::too_many_arguments)]
fn pose_errors<'py>(
    py: Python<'py>,
    kind: &str,
    r_est: PyReadonlyArray3<'py, f64>,
    t_est: PyReadonlyArray2<'py, f64>,
    r_gt: PyReadonlyArray3<'py, f64>,
    t_gt: PyReadonlyArray2<'py, f64>,
    pts: Option<PyReadonlyArray2<'py, f64>>,
    k: Option<PyReadonlyArray2<'py, f64>>,
    syms_r: Option<PyReadonlyArray3<'py, f64>>,
    syms_t: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let est = poses(&r_est, &t_est, "est")?;
    let gt = poses(&r_gt, &t_gt, "gt")?;
    if est.len() != gt.len() {
        return Err(input_error(format!(
            "{} estimated poses but {} ground-truth poses",
            est.len(),
            gt.len()
        )));
    }
    let needs_points = !matches!(kind, "re" | "te");
    let pts = match (&pts, needs_points) {
        (Some(p), true) => points(p)?,
        (None, true) => return Err(input_error(format!("{kind} needs pts (N, 3)"))),
        _ => Vec::new(),
    };
    let syms = match (syms_r, syms_t) {
        (Some(r), Some(t)) => poses(&r, &t, "sym")?,
        (None, None) => vec![Pose::identity()],
        _ => return Err(input_error("syms_r and syms_t go together".to_string())),
    };
    let cam = if matches!(kind, "mspd" | "proj") {
        Some(camera(k)?)
    } else {
        None
    };
    let pairs: Vec<(Pose, Pose)> = est.into_iter().zip(gt).collect();
    let values: Vec<f64> = py.detach(|| -> PyResult<Vec<f64>> {
        Ok(match kind {
            "add" => pairs
                .par_iter()
                .map(|(e, g)| pose_error::add(&pts, e, g))
                .collect(),
            "adi" => {
                let index = NearestVertexIndex::for_queries(&pts, pairs.len() * pts.len());
                pairs
                    .par_iter()
                    .map(|(e, g)| pose_error::adds_gt_to_est(&pts, &index, e, g))
                    .collect()
            }
            "mssd" => pairs
                .par_iter()
                .map(|(e, g)| pose_error::mssd(&pts, &syms, e, g))
                .collect(),
            "mspd" => {
                let cam = cam.as_ref().expect("the camera of mspd");
                pairs
                    .par_iter()
                    .map(|(e, g)| pose_error::mspd(&pts, &syms, cam, e, g))
                    .collect()
            }
            "proj" => {
                let cam = cam.as_ref().expect("the camera of proj");
                pairs
                    .par_iter()
                    .map(|(e, g)| pose_error::projection_error_px(&pts, cam, e, g))
                    .collect()
            }
            "re" => pairs
                .par_iter()
                .map(|(e, g)| pose_error::rotation_error_deg(e, g))
                .collect(),
            "te" => pairs
                .par_iter()
                .map(|(e, g)| pose_error::translation_error_mm(e, g))
                .collect(),
            other => {
                return Err(input_error(format!(
                    "unknown pose error '{other}' (add, adi, mssd, mspd, proj, re, te)"
                )));
            }
        })
    })?;
    Ok(PyArray1::from_vec(py, values))
}

/// The vertices of a mesh file (PLY or OBJ) as an `(N, 3)` array (mm).
#[pyfunction]
fn model_points<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let mesh = py
        .detach(|| posebench::mesh::load_mesh(&path))
        .map_err(library_error)?;
    let rows: Vec<Vec<f64>> = mesh.vertices.iter().map(|v| vec![v.x, v.y, v.z]).collect();
    PyArray2::from_vec2(py, &rows).map_err(|e| input_error(e.to_string()))
}

/// The per-pair errors and per-target values of an evaluation, as arrays.
fn arrays<'py>(
    py: Python<'py>,
    ev: &Evaluation,
    dataset: &Dataset,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let pairs = PyDict::new(py);
    let rows: Vec<(
        &posebench::evaluation::EvaluatedEstimate,
        usize,
        &posebench::evaluation::ErrorSet,
    )> = ev
        .evaluated
        .iter()
        .flat_map(|e| e.errors.iter().map(move |(g, s)| (e, *g, s)))
        .collect();
    let ints = |f: &dyn Fn(
        &(
            &posebench::evaluation::EvaluatedEstimate,
            usize,
            &posebench::evaluation::ErrorSet,
        ),
    ) -> i64|
     -> Vec<i64> { rows.iter().map(f).collect() };
    pairs.set_item(
        "scene_id",
        PyArray1::from_vec(py, ints(&|r| i64::from(r.0.image.scene_id))),
    )?;
    pairs.set_item(
        "im_id",
        PyArray1::from_vec(py, ints(&|r| i64::from(r.0.image.im_id))),
    )?;
    pairs.set_item(
        "obj_id",
        PyArray1::from_vec(py, ints(&|r| i64::from(r.0.obj_id))),
    )?;
    pairs.set_item("gt_id", PyArray1::from_vec(py, ints(&|r| r.1 as i64)))?;
    let score: Vec<f64> = rows
        .iter()
        .map(|r| if r.0.substitute { f64::NAN } else { r.0.score })
        .collect();
    pairs.set_item("est_score", PyArray1::from_vec(py, score))?;
    let visib: Vec<f64> = rows
        .iter()
        .map(|r| {
            dataset.images[&r.0.image].instances[r.1]
                .visib_fract
                .unwrap_or(f64::NAN)
        })
        .collect();
    pairs.set_item("visib_fract", PyArray1::from_vec(py, visib))?;
    for column in PAIR_ERRORS {
        let v: Vec<f64> = rows.iter().map(|r| (column.value)(r.2)).collect();
        pairs.set_item(column.name, PyArray1::from_vec(py, v))?;
    }
    if rows.iter().all(|r| r.2.vsd.is_some()) && !rows.is_empty() {
        let vsd: Vec<Vec<f64>> = rows
            .iter()
            .map(|r| r.2.vsd.map_or_else(Vec::new, |v| v.to_vec()))
            .collect();
        let vsd = PyArray2::from_vec2(py, &vsd).map_err(|e| input_error(e.to_string()))?;
        debug_assert_eq!(vsd.shape()[1], VSD_TAU_COUNT);
        pairs.set_item("vsd", vsd)?;
    }
    let targets = PyDict::new(py);
    let list = &ev.target_list;
    let ids = |f: &dyn Fn(&posebench::evaluation::TargetRef) -> i64| -> Vec<i64> {
        list.iter().map(f).collect()
    };
    targets.set_item(
        "scene_id",
        PyArray1::from_vec(py, ids(&|t| i64::from(t.image.scene_id))),
    )?;
    targets.set_item(
        "im_id",
        PyArray1::from_vec(py, ids(&|t| i64::from(t.image.im_id))),
    )?;
    targets.set_item(
        "obj_id",
        PyArray1::from_vec(py, ids(&|t| i64::from(t.obj_id))),
    )?;
    targets.set_item("gt_id", PyArray1::from_vec(py, ids(&|t| t.gt_id as i64)))?;
    let visib: Vec<f64> = list
        .iter()
        .map(|t| {
            dataset.images[&t.image].instances[t.gt_id]
                .visib_fract
                .unwrap_or(f64::NAN)
        })
        .collect();
    targets.set_item("visib_fract", PyArray1::from_vec(py, visib))?;
    for c in CRITERIA {
        if let Some(values) = ev.target_values.get(c.name()) {
            targets.set_item(c.name(), PyArray1::from_vec(py, values.clone()))?;
        }
    }
    Ok((pairs, targets))
}

/// The `summary.json` of an evaluation, as text.
fn summary_json(ev: &Evaluation, dataset: &Dataset, backend: String) -> PyResult<String> {
    let context = RunContext {
        evaluation: ev,
        dataset,
        backend,
        poses_file: None,
        shard: None,
        pipeline: None,
        warnings: &[],
    };
    let bytes = SummaryJson.render(&context).map_err(library_error)?;
    String::from_utf8(bytes).map_err(|e| input_error(e.to_string()))
}

fn parse_protocol(name: &str) -> PyResult<Protocol> {
    Protocol::parse(name).map_err(library_error)
}

fn parse_misses(name: Option<&str>) -> PyResult<Option<MissRule>> {
    name.map(MissRule::parse).transpose().map_err(library_error)
}

fn parse_targets(name: Option<&str>) -> PyResult<Option<TargetSet>> {
    name.map(TargetSet::parse)
        .transpose()
        .map_err(library_error)
}

/// Scores the BOP results file `results` on `dataset` as `run-eval
/// --backend poses:RESULTS --task TASK` does: the `summary.json` text, and
/// the per-pair errors and per-target values as dicts of arrays (for the
/// detection task, the pairs of each evaluated estimate and ground truth
/// of its object, and no per-target values).
#[pyfunction]
#[pyo3(signature = (dataset, results, protocol="bop", targets=None, misses=None, scenes=None, task="localization"))]
#[allow(clippy::too_many_arguments)]
fn evaluate<'py>(
    py: Python<'py>,
    dataset: PathBuf,
    results: PathBuf,
    protocol: &str,
    targets: Option<&str>,
    misses: Option<&str>,
    scenes: Option<Vec<u32>>,
    task: &str,
) -> PyResult<(String, Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let mut config = RunConfig::new(
        dataset,
        Backend::Poses {
            file: results.clone(),
        },
    );
    config.protocol = parse_protocol(protocol)?;
    config.targets = parse_targets(targets)?;
    config.misses = parse_misses(misses)?;
    config.scenes = scenes.unwrap_or_default();
    if Task::parse(task).map_err(library_error)? == Task::Detection {
        let run = py
            .detach(|| execute_detection(&config, &Silent))
            .map_err(library_error)?;
        let summary = detection_summary(&run.context())
            .to_json()
            .map_err(library_error)?;
        let summary = String::from_utf8(summary).map_err(|e| input_error(e.to_string()))?;
        return Ok((summary, detection_arrays(py, &run)?, PyDict::new(py)));
    }
    let run = py
        .detach(|| execute(&config, &Silent))
        .map_err(library_error)?;
    let bytes = SummaryJson.render(&run.context()).map_err(library_error)?;
    let summary = String::from_utf8(bytes).map_err(|e| input_error(e.to_string()))?;
    let (pairs, targets) = arrays(py, &run.evaluation, &run.dataset)?;
    Ok((summary, pairs, targets))
}

/// The pairs of a detection run as arrays: the ids, the estimate's score
/// and line, the ground truth's visible fraction and the errors.
fn detection_arrays<'py>(py: Python<'py>, run: &DetectionResults) -> PyResult<Bound<'py, PyDict>> {
    let rows: Vec<_> = (run.evaluation.detected.iter())
        .flat_map(|e| e.errors.iter().map(move |(g, errors)| (e, *g, errors)))
        .collect();
    let pairs = PyDict::new(py);
    let ints = |f: &dyn Fn(&(&DetectedEstimate, usize, &DetectionPairErrors)) -> i64| {
        PyArray1::from_vec(py, rows.iter().map(f).collect())
    };
    let floats = |f: &dyn Fn(&(&DetectedEstimate, usize, &DetectionPairErrors)) -> f64| {
        PyArray1::from_vec(py, rows.iter().map(f).collect())
    };
    pairs.set_item("scene_id", ints(&|r| i64::from(r.0.image.scene_id)))?;
    pairs.set_item("im_id", ints(&|r| i64::from(r.0.image.im_id)))?;
    pairs.set_item("obj_id", ints(&|r| i64::from(r.0.obj_id)))?;
    pairs.set_item("gt_id", ints(&|r| r.1 as i64))?;
    pairs.set_item("line", ints(&|r| r.0.line as i64))?;
    pairs.set_item("est_score", floats(&|r| r.0.score))?;
    pairs.set_item(
        "visib_fract",
        floats(&|r| {
            run.dataset.images[&r.0.image].instances[r.1]
                .visib_fract
                .unwrap_or(f64::NAN)
        }),
    )?;
    pairs.set_item("mssd_mm", floats(&|r| r.2.mssd))?;
    pairs.set_item("mspd_px", floats(&|r| r.2.mspd))?;
    pairs.set_item("re_deg", floats(&|r| r.2.re))?;
    pairs.set_item("te_mm", floats(&|r| r.2.te))?;
    Ok(pairs)
}

/// A scorer built once per dataset (its targets, models and indexes), that
/// scores batches of estimates given as arrays, without files.
#[pyclass(module = "posebench6d._posebench")]
struct Scorer {
    dataset: Dataset,
    settings: ProtocolSettings,
    models: BTreeMap<u32, EvalModel>,
}

#[pymethods]
impl Scorer {
    #[new]
    #[pyo3(signature = (dataset, protocol="bop", targets=None, misses=None))]
    fn new(
        py: Python<'_>,
        dataset: PathBuf,
        protocol: &str,
        targets: Option<&str>,
        misses: Option<&str>,
    ) -> PyResult<Self> {
        // The backend is not read: the scorer's estimates come as arrays.
        let config = RunConfig {
            protocol: parse_protocol(protocol)?,
            misses: parse_misses(misses)?,
            targets: parse_targets(targets)?,
            ..RunConfig::new(
                dataset,
                Backend::Poses {
                    file: PathBuf::new(),
                },
            )
        };
        py.detach(|| -> posebench::Result<Scorer> {
            let (dataset, settings) = scoring_setup(&config)?;
            let obj_ids: BTreeSet<u32> = dataset.targets.iter().map(|t| t.obj_id).collect();
            let models = load_eval_models(&dataset, &settings, &obj_ids)?;
            Ok(Scorer {
                dataset,
                settings,
                models,
            })
        })
        .map_err(library_error)
    }

    /// The number of targets.
    #[getter]
    fn target_count(&self) -> usize {
        self.dataset.targets.len()
    }

    /// Scores one batch of estimates: `scene_id`, `im_id`, `obj_id` and
    /// `score` of length B, `R` (B, 3, 3) and `t` (B, 3) in mm. Returns the
    /// `summary.json` text and the per-pair and per-target arrays.
    #[allow(clippy::too_many_arguments)]
    fn score<'py>(
        &self,
        py: Python<'py>,
        scene_id: PyReadonlyArray1<'py, i64>,
        im_id: PyReadonlyArray1<'py, i64>,
        obj_id: PyReadonlyArray1<'py, i64>,
        score: PyReadonlyArray1<'py, f64>,
        r: PyReadonlyArray3<'py, f64>,
        t: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(String, Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let n = r.shape()[0];
        for (name, len) in [
            ("scene_id", scene_id.len()),
            ("im_id", im_id.len()),
            ("obj_id", obj_id.len()),
            ("score", score.len()),
        ] {
            if len != n {
                return Err(input_error(format!(
                    "{name} has {len} values but R has {n} poses"
                )));
            }
        }
        let poses = poses(&r, &t, "est")?;
        let (scene_id, im_id, obj_id, score) = (
            scene_id.as_array(),
            im_id.as_array(),
            obj_id.as_array(),
            score.as_array(),
        );
        let id = |v: i64, what: &str| -> PyResult<u32> {
            u32::try_from(v)
                .map_err(|_| input_error(format!("{what} {v} is not an id (0 or more)")))
        };
        let estimates: Vec<Estimate> = (0..n)
            .map(|i| {
                Ok(Estimate {
                    image: ImageId {
                        scene_id: id(scene_id[i], "scene_id")?,
                        im_id: id(im_id[i], "im_id")?,
                    },
                    obj_id: id(obj_id[i], "obj_id")?,
                    score: score[i],
                    pose: poses[i],
                    time: -1.0,
                    line: i as u64 + 2,
                })
            })
            .collect::<PyResult<_>>()?;
        let source = Path::new("the estimates given to Scorer.score");
        let evaluation = py
            .detach(|| -> posebench::Result<Evaluation> {
                let scoring =
                    Scoring::with_models(&self.dataset, &self.settings, self.models.clone())?;
                let candidates =
                    Candidates::collect(&self.dataset, estimates.into_iter().map(Ok), source)?;
                let images: Vec<ImageId> = scoring.images().collect();
                let evaluated = scoring.score_images(&images, &candidates)?;
                scoring.aggregate(&images.into_iter().collect(), evaluated, candidates.read)
            })
            .map_err(library_error)?;
        let summary = summary_json(
            &evaluation,
            &self.dataset,
            "arrays given to posebench6d.Scorer".to_string(),
        )?;
        let (pairs, targets) = arrays(py, &evaluation, &self.dataset)?;
        Ok((summary, pairs, targets))
    }
}

/// The module.
#[pymodule]
fn _posebench(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PosebenchError", m.py().get_type::<PosebenchError>())?;
    m.add_function(wrap_pyfunction!(pose_errors, m)?)?;
    m.add_function(wrap_pyfunction!(model_points, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_class::<Scorer>()?;
    Ok(())
}
