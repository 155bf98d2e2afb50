//! Run directories as their readers (`compare-methods`, `--rescore`,
//! `visualize`) see them: [`RunDirectory`], from `summary.json` (the
//! protocol, the dataset kind, the scenes, the counts) and `targets.csv`
//! (each target's outcome under every criterion).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use super::{SUMMARY_FILE, Summary, TARGETS_FILE, parse_summary, parse_targets};
use crate::dataset::{Dataset, DatasetKind};
use crate::error::{Error, Result, read_file};
use crate::evaluation::criteria::{CRITERIA, Criterion};
use crate::evaluation::{Evaluation, ad_curve_thresholds};
use crate::protocol::AucAccuracy;
use crate::protocol::{Protocol, ProtocolSummary};

/// An accuracy curve: thresholds (fractions of the diameter) and the
/// accuracy at each, per object.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AccuracyCurve {
    /// The thresholds.
    pub thresholds: Vec<f64>,
    /// Accuracy at each threshold, per object.
    pub per_object: BTreeMap<u32, Vec<f64>>,
}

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
    /// The BOP results file of its poses.
    pub poses_file: PathBuf,
    /// The dataset's own names of its objects, where it names them (a
    /// synthetic dataset's); empty for LINEMOD's objects.
    pub object_names: BTreeMap<u32, String>,
    /// Protocol name.
    pub protocol: String,
    /// Protocol settings, as written.
    pub protocol_settings: ProtocolSummary,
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
    /// How the run's AUCs were computed.
    pub fn auc_accuracy(&self) -> Result<AucAccuracy> {
        let text = &self.protocol_settings.auc_accuracy;
        AucAccuracy::from_description(text).ok_or_else(|| {
            Error::data(
                self.dir.join("summary.json"),
                format!("protocol_settings.auc_accuracy: unknown rule '{text}'"),
            )
        })
    }

    /// The target set the run scored (`bop19`, `classic`, `all`, `file
    /// NAME`), `None` for a run of a posebench that did not record it.
    pub fn target_set(&self) -> Option<&str> {
        Some(self.protocol_settings.targets.as_str()).filter(|t| !t.is_empty())
    }

    /// The target set in words, for notes.
    pub fn target_set_description(&self) -> &str {
        Some(self.protocol_settings.targets_description.as_str())
            .filter(|t| !t.is_empty())
            .unwrap_or("targets not recorded (a run of an older posebench)")
    }

    /// The run's miss rule where it is not its protocol's own (`--misses`).
    pub fn misses_override(&self) -> Option<&str> {
        let rule = Some(self.protocol_settings.misses.as_str()).filter(|r| !r.is_empty())?;
        let own = Protocol::parse(&self.protocol).ok()?.rules().misses.name();
        (rule != own).then_some(rule)
    }

    /// The objects of the run's dataset that are not those the papers name
    /// under its kind's ids (LINEMOD's for lm and lmo, YCB-Video's for
    /// ycbv), whatever their ids (`"1 lblock, 5 mug"`: a synthetic dataset
    /// names them otherwise); `None` when it names none so.
    pub fn objects_unlike_the_papers(&self) -> Option<String> {
        let others: Vec<String> = self
            .object_names
            .iter()
            .filter(|&(&id, name)| self.kind.object_name(id) != Some(name.as_str()))
            .map(|(id, name)| format!("{id} {name}"))
            .collect();
        (!others.is_empty()).then(|| others.join(", "))
    }

    /// What must agree between runs of one table.
    pub fn settings_key(&self) -> (String, String, Vec<u32>, Option<String>) {
        (
            self.protocol.clone(),
            serde_json::to_string(&self.protocol_settings).unwrap_or_default(),
            self.scenes.clone(),
            self.objects_unlike_the_papers(),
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
            r.objects_unlike_the_papers().unwrap_or_else(|| {
                // Occlusion LINEMOD's objects are LINEMOD's.
                let owner = if r.kind.is_linemod() {
                    DatasetKind::LM
                } else {
                    r.kind
                };
                format!("{}'s", owner.params().title)
            })
        };
        if objects(self) != objects(other) {
            parts.push(format!("objects ({} vs {})", objects(self), objects(other)));
        }
        parts.join(" and ")
    }

    /// The values (1 or 0 for an outcome, a share, an error) under
    /// `criterion` of the targets `outcomes` of object `id`, or an error
    /// naming the run when its `targets.csv` lacks them.
    pub fn scores(
        &self,
        id: u32,
        outcomes: &[TargetOutcome],
        criterion: &dyn Criterion,
    ) -> Result<Vec<f64>> {
        let column = CRITERIA.iter().position(|c| c.name() == criterion.name());
        outcomes
            .iter()
            .map(|o| column.and_then(|i| o.values.get(i).copied().flatten()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| {
                Error::data(
                    self.dir.join(TARGETS_FILE),
                    format!(
                        "run {} has no column {} (object {id}): it was made by an older posebench; run it again",
                        self.name,
                        criterion.name()
                    ),
                )
            })
    }

    /// The objects `criterion` treats as symmetric in this run.
    pub fn symmetric_for(&self, criterion: &dyn Criterion) -> Vec<u32> {
        if !criterion.uses_symmetric_objects() {
            return Vec::new();
        }
        self.protocol_settings.symmetric_object_ids.clone()
    }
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
        let protocol_settings = evaluation.settings.summary();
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
            poses_file: source.to_path_buf(),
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

/// Reads the run directory `dir` under the label `name`.
pub fn read_run(name: &str, dir: &Path) -> Result<RunDirectory> {
    let summary_path = dir.join(SUMMARY_FILE);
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
    // A detection run has no targets.csv: say what it is first.
    parse_summary(&summary_path, &summary)?;
    let targets = read_file(&dir.join(TARGETS_FILE))?;
    parse_run(name, dir, &summary, &targets)
}

/// Parses a run from the bytes of its `summary.json` and `targets.csv`
/// (`dir` names the files in errors).
pub fn parse_run(name: &str, dir: &Path, summary: &[u8], targets: &[u8]) -> Result<RunDirectory> {
    let summary_path = dir.join(SUMMARY_FILE);
    let targets_path = dir.join(TARGETS_FILE);
    let summary: Summary = parse_summary(&summary_path, summary)?;
    let kind = DatasetKind::parse(&summary.dataset.kind)
        .map_err(|e| Error::data(&summary_path, format!("dataset.kind: {e}")))?;
    let mut outcomes: BTreeMap<u32, Vec<TargetOutcome>> = BTreeMap::new();
    for row in parse_targets(&targets_path, targets)? {
        outcomes
            .entry(row.ids.obj_id)
            .or_default()
            .push(TargetOutcome {
                target: (row.ids.scene_id, row.ids.im_id, row.ids.gt_id),
                visib_fract: row.visib_fract,
                values: row.values,
            });
    }
    let targets = summary.per_object_targets.clone();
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
    Ok(RunDirectory {
        name: name.to_string(),
        dir: dir.to_path_buf(),
        kind,
        dataset_root: summary.dataset.path.as_ref().map(PathBuf::from),
        poses_file: summary.poses_file(dir),
        object_names: summary.dataset.object_names.clone(),
        diameters: summary
            .models
            .iter()
            .filter_map(|(&id, m)| Some((id, m.diameter_mm?)))
            .collect(),
        ad_curve: AccuracyCurve {
            thresholds: summary.ad_curve.thresholds,
            per_object: summary.ad_curve.per_object,
        },
        protocol: summary.protocol,
        protocol_settings: summary.protocol_settings,
        scenes: summary.dataset.scenes,
        missed: summary.per_object_missed,
        targets,
        outcomes,
    })
}
