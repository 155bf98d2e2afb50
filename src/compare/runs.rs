//! Run directories as `compare-methods` reads them: `summary.json` (the
//! protocol, the dataset kind, the scenes, the counts) and `targets.csv`
//! (each target's outcome under every criterion).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;

use super::{AccuracyCurve, Metric};
use crate::dataset::DatasetKind;
use crate::error::{Error, Result, read_file};
use crate::evaluation::Criterion;

/// One target's outcomes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetOutcome {
    /// `(scene_id, im_id, gt_id)`.
    pub target: (u32, u32, usize),
    /// Outcome per criterion, in [`Criterion::ALL`] order.
    pub hits: [bool; 5],
    /// Share of the MSSD and of the MSPD thresholds matched at.
    pub ar: [f64; 2],
}

impl TargetOutcome {
    /// The target's score under `metric`: 1 or 0 for a criterion, its AR
    /// share for an average recall.
    pub fn score(&self, metric: Metric) -> f64 {
        match metric {
            Metric::Hit(c) => {
                let i = Criterion::ALL.iter().position(|&x| x == c).unwrap_or(0);
                f64::from(u8::from(self.hits[i]))
            }
            Metric::ArMssd => self.ar[0],
            Metric::ArMspd => self.ar[1],
        }
    }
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
    /// Outcomes per object, in file order.
    pub outcomes: BTreeMap<u32, Vec<TargetOutcome>>,
    /// ADD(-S) recall (0 to 1) against the threshold.
    pub ad_curve: AccuracyCurve,
}

impl RunDirectory {
    /// What must agree between runs of one table.
    pub fn settings_key(&self) -> (String, String, Vec<u32>) {
        (
            self.protocol.clone(),
            self.protocol_settings.to_string(),
            self.scenes.clone(),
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
        } else if self.protocol_settings != other.protocol_settings {
            parts.push("protocol settings (models, points or symmetric objects)".to_string());
        }
        if self.scenes != other.scenes {
            parts.push(format!("scenes ({:?} vs {:?})", self.scenes, other.scenes));
        }
        parts.join(" and ")
    }

    /// The objects the metric treats as symmetric in this run.
    pub fn symmetric_for(&self, metric: Metric) -> Vec<u32> {
        if metric != Metric::Hit(Criterion::Ad) {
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

#[derive(Deserialize)]
struct TargetRow {
    scene_id: u32,
    im_id: u32,
    obj_id: u32,
    gt_id: usize,
    ad: u8,
    add: u8,
    adi: u8,
    proj: u8,
    rete: u8,
    ar_mssd: f64,
    ar_mspd: f64,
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

/// Reads the run directory `dir` under the label `name`.
pub fn read_run(name: &str, dir: &Path) -> Result<RunDirectory> {
    let summary_path = dir.join("summary.json");
    let targets_path = dir.join("targets.csv");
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
    let mut outcomes: BTreeMap<u32, Vec<TargetOutcome>> = BTreeMap::new();
    for (i, row) in reader.deserialize::<TargetRow>().enumerate() {
        let row = row.map_err(|e| Error::data(&targets_path, format!("line {}: {e}", i + 2)))?;
        let flags = [row.ad, row.add, row.adi, row.proj, row.rete];
        if flags.iter().any(|&f| f > 1) {
            return Err(Error::data(
                &targets_path,
                format!("line {}: outcomes must be 0 or 1", i + 2),
            ));
        }
        let ar = [row.ar_mssd, row.ar_mspd];
        if ar.iter().any(|a| !(0.0..=1.0).contains(a)) {
            return Err(Error::data(
                &targets_path,
                format!("line {}: AR shares must be between 0 and 1", i + 2),
            ));
        }
        outcomes.entry(row.obj_id).or_default().push(TargetOutcome {
            target: (row.scene_id, row.im_id, row.gt_id),
            hits: flags.map(|f| f == 1),
            ar,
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
        protocol: field("/protocol")?.as_str().unwrap_or_default().to_string(),
        protocol_settings: field("/protocol_settings")?.clone(),
        scenes,
        missed: counts(&summary_path, &summary, "per_object_missed")?,
        targets,
        outcomes,
    })
}
