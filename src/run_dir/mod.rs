//! The run directory's format, in one place: the typed records of
//! `summary.json` ([`Summary`]), `targets.csv` ([`TargetRow`]) and
//! `errors.csv` ([`PairRow`]), with both their writers and their readers,
//! and a run directory as its readers see it ([`RunDirectory`]).
//! `poses.csv` is a BOP results file ([`crate::estimates`]). The report
//! module writes these records; `compare-methods`, `--rescore` and
//! `visualize` read them back through this module only.
//!
//! `summary.json` states the [`FORMAT_VERSION`] it was written in; a run of
//! a newer format is refused with both versions named, and one without a
//! version (format 1, before it was stated) is read as it was written.

mod detection;
mod reader;
mod summary;
mod tables;

pub use detection::{
    DETECTION_TASK, DETECTIONS_FILE, DetectionRow, DetectionScoresSummary, DetectionSummary,
    ErrorSummary, ObjectSummary, ThresholdSummary, detections_header, is_detection_summary,
    parse_detection_summary,
};
pub use reader::{AccuracyCurve, RunDirectory, TargetOutcome, parse_run, read_run};
pub use summary::{
    Bop19Summary, CriteriaScores, CriterionScore, Curve, DatasetSummary, ModelSummary,
    PipelineSummary, PosesFile, Summary, parse_summary, read_summary,
};
pub use tables::{
    PairRow, TargetIds, TargetRow, errors_header, parse_errors, parse_targets, read_errors,
    targets_header, write_target_row,
};

/// The format of the run directories this posebench writes. Format 1 had
/// no `format_version` and no `poses_file` in its `summary.json`.
pub const FORMAT_VERSION: u32 = 2;

/// The run's summary.
pub const SUMMARY_FILE: &str = "summary.json";
/// Each target's value under every criterion.
pub const TARGETS_FILE: &str = "targets.csv";
/// Each evaluated estimate and ground-truth pair's errors.
pub const ERRORS_FILE: &str = "errors.csv";
/// The poses the method made (a BOP results file).
pub const POSES_FILE: &str = "poses.csv";

/// A number in the run's CSV files: the shortest form that reads back to
/// the same value, `inf` for infinity, empty for none.
pub fn format_number(v: Option<f64>) -> String {
    match v {
        None => String::new(),
        Some(v) if v == f64::INFINITY => INFINITY.to_string(),
        Some(v) => v.to_string(),
    }
}

/// A number of the run's CSV files as [`format_number`] writes it: empty
/// is `None`; anything else that is not a number is `Err`.
pub fn parse_number(cell: &str) -> std::result::Result<Option<f64>, String> {
    match cell {
        "" => Ok(None),
        INFINITY => Ok(Some(f64::INFINITY)),
        _ => cell
            .parse()
            .map(Some)
            .map_err(|_| format!("'{cell}' is not a number")),
    }
}

/// How the CSV files spell infinity (an error without an estimate).
const INFINITY: &str = "inf";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_back_as_written() {
        for v in [
            None,
            Some(0.0),
            Some(1.5),
            Some(-2.25e-7),
            Some(f64::INFINITY),
        ] {
            assert_eq!(parse_number(&format_number(v)), Ok(v));
        }
        assert!(parse_number("x").is_err());
    }
}
