//! Run directories as `compare-methods` reads them: `summary.json` (the
//! protocol, the dataset kind, the scenes, the counts) and `targets.csv`
//! (each target's outcome under every criterion).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;

use super::{AccuracyCurve, Metric};
use crate::dataset::{Dataset, DatasetKind, linemod_object_name};
use crate::error::{Error, Result, read_file};
use crate::evaluation::criteria::{CRITERIA, Criterion, TargetValue};
use crate::evaluation::{Evaluation, ad_curve_thresholds};
use crate::protocol::Protocol;

/// One target's values under every criterion.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetOutcome {
    /// `(scene_id, im_id, gt_id)`.
    pub target: (u32, u32, usize),
    /// The target's visible fraction; `None` where the dataset does not
    /// give it or the run's `targets.csv` has no such column (a run of an
    /// older posebench).
    pub visib_fract: Option<f64>,
    /// The value under each criterion, in [`CRITERIA`] order; `None` for a
    /// criterion the run's `targets.csv` has no column of (a run of an
    /// older posebench).
    pub values: Vec<Option<f64>>,
}

/// A run directory, read.
#[derive(Clone, Debug)]
pub struct RunDirectory {
    /// The label given on the command line.
    pub name: String,
    /// The folder.
    pub dir: PathBuf,
    /// Dataset kind (decides the table).
    pub kind: DatasetKind,
    /// The dataset folder it was scored on, as its `summary.json` names it.
    pub dataset_root: Option<PathBuf>,
    /// Where its poses came from (`poses:FILE.csv`, `oracle`, `onnx:...`).
    pub backend: String,
    /// The dataset's own names of its objects, where it names them (a
    /// synthetic dataset's); empty for LINEMOD's objects.
    pub object_names: BTreeMap<u32, String>,
    /// Protocol name.
    pub protocol: String,
    /// Protocol settings, as written.
    pub protocol_settings: Value,
    /// Scored scenes.
    pub scenes: Vec<u32>,
    /// Targets per object.
    pub targets: BTreeMap<u32, u64>,
    /// Missed targets per object.
    pub missed: BTreeMap<u32, u64>,
    /// Each object's diameter (mm) under the run's protocol; empty for a
    /// run whose `summary.json` does not list its models.
    pub diameters: BTreeMap<u32, f64>,
    /// Outcomes per object, in file order.
    pub outcomes: BTreeMap<u32, Vec<TargetOutcome>>,
    /// ADD(-S) recall (0 to 1) against the threshold.
    pub ad_curve: AccuracyCurve,
}

impl RunDirectory {
    /// The target set the run scored (`bop19`, `classic`, `all`, `file
    /// NAME`), `None` for a run of a posebench that did not record it.
    pub fn target_set(&self) -> Option<&str> {
        self.protocol_settings["targets"].as_str()
    }

    /// The target set in words, for notes.
    pub fn target_set_description(&self) -> &str {
        self.protocol_settings["targets_description"]
            .as_str()
            .unwrap_or("targets not recorded (a run of an older posebench)")
    }

    /// The run's miss rule where it is not its protocol's own (`--misses`).
    pub fn misses_override(&self) -> Option<&str> {
        let rule = self.protocol_settings["misses"].as_str()?;
        let own = Protocol::parse(&self.protocol)?.rules().misses.name();
        (rule != own).then_some(rule)
    }

    /// The BOP results file of the run's poses: the file of a `poses:` run,
    /// else the `poses.csv` the method wrote.
    pub fn poses_file(&self) -> PathBuf {
        match self.backend.strip_prefix("poses:") {
            Some(file) => PathBuf::from(file),
            None => self.dir.join("poses.csv"),
        }
    }

    /// The objects of the run's dataset that are not LINEMOD's, whatever
    /// their ids (`"1 lblock, 5 mug"`: the dataset names them otherwise);
    /// `None` when it names none so.
    pub fn objects_not_linemods(&self) -> Option<String> {
        let others: Vec<String> = self
            .object_names
            .iter()
            .filter(|&(&id, name)| linemod_object_name(id) != Some(name.as_str()))
            .map(|(id, name)| format!("{id} {name}"))
            .collect();
        (!others.is_empty()).then(|| others.join(", "))
    }

    /// What must agree between runs of one table.
    pub fn settings_key(&self) -> (String, String, Vec<u32>, Option<String>) {
        (
            self.protocol.clone(),
            self.protocol_settings.to_string(),
            self.scenes.clone(),
            self.objects_not_linemods(),
        )
    }

    /// What differs from `other`, in words.
    pub fn difference(&self, other: &RunDirectory) -> String {
        let mut parts = Vec::new();
        if self.protocol != other.protocol {
            parts.push(format!(
                "protocol ({} vs {})",
                self.protocol, other.protocol
            ));
        } else if self.target_set() != other.target_set() {
            parts.push(format!(
                "targets ({} vs {})",
                self.target_set_description(),
                other.target_set_description()
            ));
        } else if self.protocol_settings != other.protocol_settings {
            parts.push(
                "protocol settings (models, points, symmetric objects or miss rule)".to_string(),
            );
        }
        if self.scenes != other.scenes {
            parts.push(format!("scenes ({:?} vs {:?})", self.scenes, other.scenes));
        }
        let objects = |r: &RunDirectory| {
            r.objects_not_linemods()
                .unwrap_or_else(|| "LINEMOD's".to_string())
        };
        if objects(self) != objects(other) {
            parts.push(format!("objects ({} vs {})", objects(self), objects(other)));
        }
        parts.join(" and ")
    }

    /// The values (1 or 0 for an outcome, a share, an error) under `metric`
    /// of the targets `outcomes` of object `id`,
    /// or an error naming the run when its `targets.csv` lacks them.
    pub fn scores(&self, id: u32, outcomes: &[TargetOutcome], metric: Metric) -> Result<Vec<f64>> {
        let column = CRITERIA.iter().position(|c| c.name() == metric.name());
        outcomes
            .iter()
            .map(|o| column.and_then(|i| o.values.get(i).copied().flatten()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| {
                Error::data(
                    self.dir.join("targets.csv"),
                    format!(
                        "run {} has no column {} (object {id}): it was made by an older posebench; run it again",
                        self.name,
                        metric.name()
                    ),
                )
            })
    }

    /// The objects the metric treats as symmetric in this run.
    pub fn symmetric_for(&self, metric: Metric) -> Vec<u32> {
        if !metric.0.uses_symmetric_objects() {
            return Vec::new();
        }
        self.protocol_settings["symmetric_object_ids"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_u64().map(|v| v as u32))
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// The ids of a `targets.csv` row.
#[derive(Deserialize)]
struct TargetIds {
    scene_id: u32,
    im_id: u32,
    obj_id: u32,
    gt_id: usize,
}

/// A value of a `targets.csv` cell under `criterion`, checked against what
/// its values may be.
fn parse_value(criterion: &dyn Criterion, cell: &str) -> std::result::Result<f64, String> {
    let value: f64 = match cell {
        "inf" => f64::INFINITY,
        _ => cell
            .parse()
            .map_err(|_| format!("{} '{cell}' is not a number", criterion.name()))?,
    };
    let fits = match criterion.target_value() {
        TargetValue::Outcome => value == 0.0 || value == 1.0,
        TargetValue::Share => (0.0..=1.0).contains(&value),
        TargetValue::ErrorMm => value >= 0.0,
    };
    if fits {
        Ok(value)
    } else {
        Err(match criterion.target_value() {
            TargetValue::Outcome => "outcomes must be 0 or 1".to_string(),
            TargetValue::Share => "AR shares must be between 0 and 1".to_string(),
            TargetValue::ErrorMm => format!("{} errors must be 0 or more", criterion.name()),
        })
    }
}

/// A `visib_fract` cell: empty (not given) or a fraction from 0 to 1.
fn parse_visib_fract(cell: &str) -> std::result::Result<Option<f64>, String> {
    if cell.is_empty() {
        return Ok(None);
    }
    match cell.parse::<f64>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(Some(v)),
        _ => Err(format!(
            "visib_fract '{cell}' is not a fraction from 0 to 1"
        )),
    }
}

/// The diameters of the models `summary.json` lists (`models.ID.diameter_mm`).
fn diameters(summary: &Value) -> BTreeMap<u32, f64> {
    summary["models"]
        .as_object()
        .map(|models| {
            models
                .iter()
                .filter_map(|(k, v)| Some((k.parse().ok()?, v["diameter_mm"].as_f64()?)))
                .collect()
        })
        .unwrap_or_default()
}

fn counts(path: &Path, summary: &Value, key: &str) -> Result<BTreeMap<u32, u64>> {
    let object = summary[key]
        .as_object()
        .ok_or_else(|| Error::data(path, format!("no object '{key}'")))?;
    object
        .iter()
        .map(|(k, v)| {
            let id = k
                .parse::<u32>()
                .map_err(|_| Error::data(path, format!("{key}: '{k}' is not an object id")))?;
            let n = v
                .as_u64()
                .ok_or_else(|| Error::data(path, format!("{key}.{k} is not a count")))?;
            Ok((id, n))
        })
        .collect()
}

impl RunDirectory {
    /// An evaluation made in memory (a results file scored by
    /// compare-methods) as the run directory it would have written:
    /// exactly what [`read_run`] would read back from its `summary.json`
    /// and `targets.csv`. `source` is the results file.
    pub fn from_evaluation(
        name: &str,
        source: &Path,
        evaluation: &Evaluation,
        dataset: &Dataset,
    ) -> Result<RunDirectory> {
        let protocol_settings = serde_json::to_value(evaluation.settings.summary())
            .map_err(|e| Error::Internal(format!("cannot state the protocol: {e}")))?;
        let columns: Vec<Option<&Vec<f64>>> = CRITERIA
            .iter()
            .map(|c| evaluation.target_values.get(c.name()))
            .collect();
        let mut outcomes: BTreeMap<u32, Vec<TargetOutcome>> = BTreeMap::new();
        for (i, t) in evaluation.target_list.iter().enumerate() {
            outcomes.entry(t.obj_id).or_default().push(TargetOutcome {
                target: (t.image.scene_id, t.image.im_id, t.gt_id),
                visib_fract: dataset.images[&t.image].instances[t.gt_id].visib_fract,
                values: columns.iter().map(|c| c.map(|v| v[i])).collect(),
            });
        }
        let scenes: BTreeSet<u32> = dataset.targets.iter().map(|t| t.image.scene_id).collect();
        Ok(RunDirectory {
            name: name.to_string(),
            dir: source.to_path_buf(),
            kind: dataset.kind,
            dataset_root: Some(dataset.root.clone()),
            backend: format!("poses:{}", source.display()),
            object_names: dataset.object_labels(),
            protocol: evaluation.settings.protocol.name().to_string(),
            protocol_settings,
            scenes: scenes.into_iter().collect(),
            targets: evaluation.targets.clone(),
            missed: evaluation.missed.clone(),
            diameters: evaluation
                .models
                .iter()
                .map(|(&id, m)| (id, m.diameter))
                .collect(),
            outcomes,
            ad_curve: AccuracyCurve {
                thresholds: ad_curve_thresholds(),
                per_object: evaluation.ad_curve_per_object(),
            },
        })
    }
}

/// The dataset's object names of a `summary.json` (`dataset.object_names`,
/// absent for a dataset that does not name its objects).
fn object_names(path: &Path, summary: &Value) -> Result<BTreeMap<u32, String>> {
    let Some(names) = summary.pointer("/dataset/object_names") else {
        return Ok(BTreeMap::new());
    };
    let malformed = || {
        Error::data(
            path,
            format!("dataset.object_names is not a map of object ids to names: {names}"),
        )
    };
    names
        .as_object()
        .ok_or_else(malformed)?
        .iter()
        .map(|(id, name)| {
            Ok((
                id.parse().map_err(|_| malformed())?,
                name.as_str().ok_or_else(malformed)?.to_string(),
            ))
        })
        .collect()
}

/// Reads the run directory `dir` under the label `name`.
pub fn read_run(name: &str, dir: &Path) -> Result<RunDirectory> {
    let summary_path = dir.join("summary.json");
    let targets_path = dir.join("targets.csv");
    if !summary_path.is_file() {
        return Err(Error::data(
            &summary_path,
            format!(
                "missing: {} is not a run directory (run-eval --out makes one)",
                dir.display()
            ),
        ));
    }
    let summary = read_file(&summary_path)?;
    let targets = read_file(&targets_path)?;
    parse_run(name, dir, &summary, &targets)
}

/// Parses a run from the bytes of its `summary.json` and `targets.csv`
/// (`dir` names the files in errors).
pub fn parse_run(name: &str, dir: &Path, summary: &[u8], targets: &[u8]) -> Result<RunDirectory> {
    let summary_path = dir.join("summary.json");
    let targets_path = dir.join("targets.csv");
    let summary: Value = serde_json::from_slice(summary)
        .map_err(|e| Error::data(&summary_path, format!("malformed JSON: {e}")))?;
    let field = |key: &str| -> Result<&Value> {
        summary
            .pointer(key)
            .filter(|v| !v.is_null())
            .ok_or_else(|| {
                Error::data(
                    &summary_path,
                    format!("no '{key}' (is this a posebench run directory?)"),
                )
            })
    };
    let kind_name = field("/dataset/kind")?.as_str().unwrap_or_default();
    let kind = DatasetKind::parse(kind_name).ok_or_else(|| {
        Error::data(
            &summary_path,
            format!("dataset kind '{kind_name}' is not lm or lmo"),
        )
    })?;
    let scenes = field("/dataset/scenes")?
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|v| v.as_u64().map(|v| v as u32))
                .collect()
        })
        .unwrap_or_default();
    let mut reader = csv::Reader::from_reader(targets);
    let header = reader
        .headers()
        .map_err(|e| Error::data(&targets_path, format!("line 1: {e}")))?
        .clone();
    // The column of each criterion; the first criteria are in every run.
    let columns: Vec<Option<usize>> = CRITERIA
        .iter()
        .map(|c| header.iter().position(|h| h == c.name()))
        .collect();
    if let Some(missing) = CRITERIA
        .iter()
        .zip(&columns)
        .find(|(c, column)| column.is_none() && c.is_binary())
    {
        return Err(Error::data(
            &targets_path,
            format!("line 1: no column {}", missing.0.name()),
        ));
    }
    let visib_column = header.iter().position(|h| h == "visib_fract");
    let mut outcomes: BTreeMap<u32, Vec<TargetOutcome>> = BTreeMap::new();
    for (i, record) in reader.records().enumerate() {
        let line = i + 2;
        let record = record.map_err(|e| Error::data(&targets_path, format!("line {line}: {e}")))?;
        let ids: TargetIds = record
            .deserialize(Some(&header))
            .map_err(|e| Error::data(&targets_path, format!("line {line}: {e}")))?;
        let values = CRITERIA
            .iter()
            .zip(&columns)
            .map(|(c, column)| {
                column
                    .map(|at| parse_value(*c, record.get(at).unwrap_or_default()))
                    .transpose()
            })
            .collect::<std::result::Result<Vec<_>, String>>()
            .map_err(|e| Error::data(&targets_path, format!("line {line}: {e}")))?;
        let visib_fract = visib_column
            .map(|at| parse_visib_fract(record.get(at).unwrap_or_default()))
            .transpose()
            .map_err(|e| Error::data(&targets_path, format!("line {line}: {e}")))?
            .flatten();
        outcomes.entry(ids.obj_id).or_default().push(TargetOutcome {
            target: (ids.scene_id, ids.im_id, ids.gt_id),
            visib_fract,
            values,
        });
    }
    let targets = counts(&summary_path, &summary, "per_object_targets")?;
    for (id, list) in &outcomes {
        if targets.get(id) != Some(&(list.len() as u64)) {
            return Err(Error::data(
                &targets_path,
                format!(
                    "object {id} has {} rows but summary.json counts {:?} targets",
                    list.len(),
                    targets.get(id)
                ),
            ));
        }
    }
    let numbers = |v: &Value| -> Vec<f64> {
        v.as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default()
    };
    let curve = field("/ad_curve")?;
    let ad_curve = AccuracyCurve {
        thresholds: numbers(&curve["thresholds"]),
        per_object: curve["per_object"]
            .as_object()
            .map(|o| {
                o.iter()
                    .filter_map(|(k, v)| Some((k.parse().ok()?, numbers(v))))
                    .collect()
            })
            .unwrap_or_default(),
    };
    Ok(RunDirectory {
        ad_curve,
        name: name.to_string(),
        dir: dir.to_path_buf(),
        kind,
        dataset_root: summary
            .pointer("/dataset/path")
            .and_then(Value::as_str)
            .map(PathBuf::from),
        backend: summary["backend"].as_str().unwrap_or_default().to_string(),
        object_names: object_names(&summary_path, &summary)?,
        protocol: field("/protocol")?.as_str().unwrap_or_default().to_string(),
        protocol_settings: field("/protocol_settings")?.clone(),
        scenes,
        missed: counts(&summary_path, &summary, "per_object_missed")?,
        diameters: diameters(&summary),
        targets,
        outcomes,
    })
}
