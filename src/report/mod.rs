//! The files of a run directory, one [`RunReport`] per file format.
//!
//! Reports render to bytes; [`write_run`] renders all of them first, then
//! writes each to a temporary name and renames it, so a failed or
//! interrupted run leaves no partial file.

mod bop_layout;
mod errors_csv;
mod pipeline_files;
mod summary_json;
mod table_md;
mod targets_csv;
mod vertex_draws_csv;

pub use bop_layout::{bop_layout_files, python_float, result_name};
pub use errors_csv::ErrorsCsv;
pub use pipeline_files::{FailuresCsv, KeypointsCsv, PipelineContext, PosesCsv, TimingsJson};
pub use summary_json::SummaryJson;
pub use table_md::TableMarkdown;
pub use targets_csv::TargetsCsv;
pub use vertex_draws_csv::VertexDrawsCsv;

use std::path::{Path, PathBuf};

use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::evaluation::Evaluation;
use crate::output::write_atomic;

/// What a run report is made from.
pub struct RunContext<'a> {
    /// The evaluation.
    pub evaluation: &'a Evaluation,
    /// The dataset scored on.
    pub dataset: &'a Dataset,
    /// The backend, as given (`poses:FILE.csv`).
    pub backend: String,
    /// The shard, when the run is one.
    pub shard: Option<crate::job::Shard>,
    /// The method's pipeline, when it produced the poses.
    pub pipeline: Option<PipelineContext<'a>>,
    /// Warnings about likely wrong results, one line each.
    pub warnings: &'a [String],
}

/// One file of a run directory.
pub trait RunReport: Sync {
    /// The file name inside the run directory.
    fn file_name(&self) -> &'static str;
    /// Whether the run writes this file (default: every run).
    fn applies(&self, _run: &RunContext) -> bool {
        true
    }
    /// The file's content.
    fn render(&self, run: &RunContext) -> Result<Vec<u8>>;
}

/// The files of a run directory (each written when it applies).
pub const RUN_REPORTS: &[&dyn RunReport] = &[
    &ErrorsCsv,
    &TargetsCsv,
    &SummaryJson,
    &TableMarkdown,
    &PosesCsv,
    &KeypointsCsv,
    &FailuresCsv,
    &TimingsJson,
    &VertexDrawsCsv,
];

/// Renders every report, then writes them into `out_dir` (created if
/// needed). Returns the paths written.
pub fn write_run(out_dir: &Path, run: &RunContext) -> Result<Vec<PathBuf>> {
    let rendered = RUN_REPORTS
        .iter()
        .filter(|r| r.applies(run))
        .map(|r| Ok((out_dir.join(r.file_name()), r.render(run)?)))
        .collect::<Result<Vec<_>>>()?;
    std::fs::create_dir_all(out_dir).map_err(|e| Error::write(out_dir, e))?;
    for (path, bytes) in &rendered {
        write_atomic(path, bytes)?;
    }
    Ok(rendered.into_iter().map(|(p, _)| p).collect())
}

/// Formats a float for CSV: shortest round-trip form, `inf` for infinity,
/// empty for a missing value.
fn csv_float(v: Option<f64>) -> String {
    match v {
        None => String::new(),
        Some(v) if v == f64::INFINITY => "inf".to_string(),
        Some(v) => v.to_string(),
    }
}
