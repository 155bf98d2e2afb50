//! `targets.csv` and `errors.csv`: their columns, rows, writers and
//! readers.
//!
//! `targets.csv` has one row per target (valid ground truth): its ids, its
//! visible fraction (empty where the dataset does not give it), and its
//! value under each criterion of [`CRITERIA`], in that order: the outcome of
//! a binary criterion (1 = matched by a correct estimate, 0 = not), its
//! share of the BOP'19 MSSD and MSPD thresholds it is matched at
//! (`ar_mssd`, `ar_mspd`: their mean over targets is the AR), the error (mm)
//! of the estimate matched to it for an AUC (`inf` without one). The rows of
//! two runs on the same dataset line up, which is what paired tests
//! (McNemar) and bootstrap intervals need.
//!
//! `errors.csv` has one row per evaluated estimate and ground-truth pair
//! (the pairs of the BOP toolkit's error files): the ids, the estimate's
//! score (empty for the identity pose that the `identity` miss rule scores
//! in place of a missing estimate), the visible fraction, the diameter,
//! one column per error of [`PAIR_ERRORS`], and the ten VSD errors (one per
//! BOP'19 tau, space-separated) when the dataset has depth.

use std::fmt::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{format_number, parse_number};
use crate::error::{Error, Result};
use crate::evaluation::CRITERIA;
use crate::evaluation::criteria::{Criterion, TargetValue};
use crate::evaluation::errors::PAIR_ERRORS;

/// The ids of a target, or of a pair's ground truth: the first columns of
/// both tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TargetIds {
    /// The scene.
    pub scene_id: u32,
    /// The image.
    pub im_id: u32,
    /// The object.
    pub obj_id: u32,
    /// The ground-truth instance in the image.
    pub gt_id: usize,
}

/// A row of `targets.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetRow {
    /// The target.
    pub ids: TargetIds,
    /// Its visible fraction, where the dataset gives it.
    pub visib_fract: Option<f64>,
    /// Its value under each criterion, in [`CRITERIA`] order; `None` for a
    /// criterion the file has no column of (a run of an older posebench).
    pub values: Vec<Option<f64>>,
}

/// The header line of `targets.csv`, with its newline.
pub fn targets_header() -> String {
    let mut header = String::from("scene_id,im_id,obj_id,gt_id,visib_fract");
    for c in CRITERIA {
        header.push(',');
        header.push_str(c.name());
    }
    header.push('\n');
    header
}

/// Appends the line of a target to a `targets.csv`: its `values` are under
/// every criterion of [`CRITERIA`], in order.
pub fn write_target_row(
    out: &mut String,
    ids: TargetIds,
    visib_fract: Option<f64>,
    values: &[f64],
) {
    // Writing to a String cannot fail.
    let _ = write!(
        out,
        "{},{},{},{},{}",
        ids.scene_id,
        ids.im_id,
        ids.obj_id,
        ids.gt_id,
        format_number(visib_fract)
    );
    for (c, &value) in CRITERIA.iter().zip(values) {
        let _ = match c.target_value() {
            TargetValue::Outcome => write!(out, ",{}", u8::from(value == 1.0)),
            TargetValue::Share => write!(out, ",{value}"),
            TargetValue::ErrorMm => write!(out, ",{}", format_number(Some(value))),
        };
    }
    out.push('\n');
}

/// A value of a `targets.csv` cell under `criterion`, checked against what
/// its values may be.
fn parse_value(criterion: &dyn Criterion, cell: &str) -> std::result::Result<f64, String> {
    let value = parse_number(cell)
        .ok()
        .flatten()
        .ok_or_else(|| format!("{} '{cell}' is not a number", criterion.name()))?;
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
    match parse_number(cell) {
        Ok(None) => Ok(None),
        Ok(Some(v)) if (0.0..=1.0).contains(&v) => Ok(Some(v)),
        _ => Err(format!(
            "visib_fract '{cell}' is not a fraction from 0 to 1"
        )),
    }
}

/// Parses the bytes of a `targets.csv` (`path` names it in errors). The
/// columns of the criteria a run has always had must be there; the others
/// may be missing (a run of an older posebench).
pub fn parse_targets(path: &Path, bytes: &[u8]) -> Result<Vec<TargetRow>> {
    let mut reader = csv::Reader::from_reader(bytes);
    let header = header_of(path, &mut reader)?;
    let columns: Vec<Option<usize>> = CRITERIA
        .iter()
        .map(|c| header.iter().position(|h| h == c.name()))
        .collect();
    if let Some((missing, _)) = CRITERIA
        .iter()
        .zip(&columns)
        .find(|(c, column)| column.is_none() && !c.may_be_missing_from_older_runs())
    {
        return Err(Error::data(
            path,
            format!("line 1: no column {}", missing.name()),
        ));
    }
    let visib_column = header.iter().position(|h| h == "visib_fract");
    read_rows(path, reader, &header, |record, ids, at_line| {
        let values = CRITERIA
            .iter()
            .zip(&columns)
            .map(|(c, column)| {
                column
                    .map(|at| parse_value(*c, record.get(at).unwrap_or_default()))
                    .transpose()
            })
            .collect::<std::result::Result<Vec<_>, String>>()
            .map_err(at_line)?;
        let visib_fract = visib_column
            .map(|at| parse_visib_fract(record.get(at).unwrap_or_default()))
            .transpose()
            .map_err(at_line)?
            .flatten();
        Ok(TargetRow {
            ids,
            visib_fract,
            values,
        })
    })
}

/// The header of a CSV file of the run directory.
fn header_of<R: std::io::Read>(
    path: &Path,
    reader: &mut csv::Reader<R>,
) -> Result<csv::StringRecord> {
    reader
        .headers()
        .cloned()
        .map_err(|e| Error::data(path, format!("line 1: {e}")))
}

/// The rows of `reader` after its `header`, each made by `row` from its
/// record, its ids and the error maker of its line.
fn read_rows<R: std::io::Read, T>(
    path: &Path,
    mut reader: csv::Reader<R>,
    header: &csv::StringRecord,
    mut row: impl FnMut(&csv::StringRecord, TargetIds, &dyn Fn(String) -> Error) -> Result<T>,
) -> Result<Vec<T>> {
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let line = i + 2;
        let at_line = |e: String| Error::data(path, format!("line {line}: {e}"));
        let record = record.map_err(|e| at_line(e.to_string()))?;
        let ids: TargetIds = record
            .deserialize(Some(header))
            .map_err(|e| at_line(e.to_string()))?;
        rows.push(row(&record, ids, &at_line)?);
    }
    Ok(rows)
}

/// The columns of `errors.csv` before the per-pair errors.
const PAIR_COLUMNS: &str = "scene_id,im_id,obj_id,gt_id,est_score,visib_fract,diameter_mm";

/// The header line of `errors.csv`, with its newline.
pub fn errors_header() -> String {
    let mut header = String::from(PAIR_COLUMNS);
    for column in PAIR_ERRORS {
        header.push(',');
        header.push_str(column.name);
    }
    header.push_str(",vsd\n");
    header
}

/// A row of `errors.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct PairRow {
    /// The ground truth.
    pub ids: TargetIds,
    /// The estimate's score; `None` for the identity pose a miss rule
    /// scores in place of a missing estimate.
    pub est_score: Option<f64>,
    /// The ground truth's visible fraction, where the dataset gives it.
    pub visib_fract: Option<f64>,
    /// The object's diameter (mm) under the run's protocol.
    pub diameter_mm: f64,
    /// The errors, in [`PAIR_ERRORS`] order.
    pub errors: Vec<f64>,
    /// The ten VSD errors, when the dataset has depth.
    pub vsd: Option<Vec<f64>>,
}

impl PairRow {
    /// The error of the column `name` (`ad_mm`).
    pub fn error(&self, name: &str) -> Option<f64> {
        let at = PAIR_ERRORS.iter().position(|c| c.name == name)?;
        self.errors.get(at).copied()
    }

    /// Appends the row's line to an `errors.csv`.
    pub fn write(&self, out: &mut String) {
        let f = |v: f64| format_number(Some(v));
        // Writing to a String cannot fail.
        let _ = write!(
            out,
            "{},{},{},{},{},{},{}",
            self.ids.scene_id,
            self.ids.im_id,
            self.ids.obj_id,
            self.ids.gt_id,
            format_number(self.est_score),
            format_number(self.visib_fract),
            f(self.diameter_mm),
        );
        for &e in &self.errors {
            out.push(',');
            out.push_str(&f(e));
        }
        let vsd = self.vsd.as_ref().map_or_else(String::new, |v| {
            v.iter().map(f64::to_string).collect::<Vec<_>>().join(" ")
        });
        let _ = writeln!(out, ",{vsd}");
    }
}

/// Reads the `errors.csv` at `path`.
pub fn read_errors(path: &Path) -> Result<Vec<PairRow>> {
    let file = std::fs::File::open(path).map_err(|e| Error::read(path, e))?;
    parse_errors(path, std::io::BufReader::new(file))
}

/// Parses an `errors.csv` (`path` names it in errors).
pub fn parse_errors(path: &Path, source: impl std::io::Read) -> Result<Vec<PairRow>> {
    let mut reader = csv::Reader::from_reader(source);
    let header = header_of(path, &mut reader)?;
    let column = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::data(path, format!("line 1: no column {name}")))
    };
    let cells = ["est_score", "visib_fract", "diameter_mm", "vsd"].map(|name| column(name).ok());
    let error_columns = PAIR_ERRORS
        .iter()
        .map(|c| column(c.name))
        .collect::<Result<Vec<usize>>>()?;
    read_rows(path, reader, &header, |record, ids, at_line| {
        let cell = |at: Option<usize>| at.and_then(|at| record.get(at)).unwrap_or_default();
        let number =
            |name: &str, text: &str| parse_number(text).map_err(|e| at_line(format!("{name} {e}")));
        let [score, visib, diameter, vsd] = cells;
        let errors = PAIR_ERRORS
            .iter()
            .zip(&error_columns)
            .map(|(c, &at)| {
                number(c.name, record.get(at).unwrap_or_default())?
                    .ok_or_else(|| at_line(format!("{} is empty", c.name)))
            })
            .collect::<Result<Vec<f64>>>()?;
        let vsd_text = cell(vsd);
        Ok(PairRow {
            ids,
            est_score: number("est_score", cell(score))?,
            visib_fract: number("visib_fract", cell(visib))?,
            diameter_mm: number("diameter_mm", cell(diameter))?.unwrap_or(f64::NAN),
            errors,
            vsd: (!vsd_text.is_empty())
                .then(|| {
                    vsd_text
                        .split(' ')
                        .map(|v| number("vsd", v).map(|v| v.unwrap_or(f64::NAN)))
                        .collect::<Result<Vec<f64>>>()
                })
                .transpose()?,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_rows_read_back_as_written() {
        let ids = TargetIds {
            scene_id: 2,
            im_id: 7,
            obj_id: 5,
            gt_id: 1,
        };
        let values: Vec<f64> = CRITERIA
            .iter()
            .map(|c| match c.target_value() {
                TargetValue::Outcome => 1.0,
                TargetValue::Share => 0.25,
                TargetValue::ErrorMm => f64::INFINITY,
            })
            .collect();
        let mut text = targets_header();
        write_target_row(&mut text, ids, Some(0.5), &values);
        write_target_row(&mut text, ids, None, &values);
        let rows = parse_targets(Path::new("t.csv"), text.as_bytes()).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].ids, ids);
        assert_eq!(rows[0].visib_fract, Some(0.5));
        assert_eq!(rows[1].visib_fract, None);
        let read: Vec<f64> = rows[0].values.iter().map(|v| v.unwrap()).collect();
        assert_eq!(read, values);
    }

    #[test]
    fn pair_rows_read_back_as_written() {
        let row = PairRow {
            ids: TargetIds {
                scene_id: 1,
                im_id: 2,
                obj_id: 3,
                gt_id: 0,
            },
            est_score: None,
            visib_fract: Some(0.75),
            diameter_mm: 102.5,
            errors: (0..PAIR_ERRORS.len()).map(|i| i as f64 * 0.5).collect(),
            vsd: Some(vec![0.25; 10]),
        };
        let mut text = errors_header();
        row.write(&mut text);
        let read = parse_errors(Path::new("e.csv"), text.as_bytes()).unwrap();
        assert_eq!(read, vec![row.clone()]);
        assert_eq!(read[0].error("add_mm"), Some(0.0));
        let bad = text.replace("102.5", "wide");
        let e = parse_errors(Path::new("e.csv"), bad.as_bytes()).unwrap_err();
        assert!(
            e.to_string()
                .contains("line 2: diameter_mm 'wide' is not a number"),
            "{e}"
        );
    }
}
