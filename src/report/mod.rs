//! The files of a run directory, one [`RunReport`] per file format.
//!
//! Reports render to bytes; [`run_files`] renders all of them into one
//! [`FileSet`], which [`crate::output::publish`] writes as a whole, so a
//! failed or interrupted run leaves the previous run directory as it was.

mod bop_layout;
mod detection;
mod errors_csv;
mod pipeline_files;
mod summary_json;
mod table_md;
mod targets_csv;
mod vertex_draws_csv;

pub use bop_layout::{bop_layout_files, python_float, result_name};
pub use detection::{DetectionContext, detection_files, detection_summary};
pub use errors_csv::ErrorsCsv;
pub use pipeline_files::{FailuresCsv, KeypointsCsv, PipelineContext, PosesCsv, TimingsJson};
pub use summary_json::{SummaryJson, pipeline_summary};
pub use table_md::{TableMarkdown, per_object_table};
pub use targets_csv::TargetsCsv;
pub use vertex_draws_csv::VertexDrawsCsv;

use crate::dataset::Dataset;
use crate::error::Result;
use crate::evaluation::Evaluation;
use crate::output::FileSet;

/// What a run report is made from.
pub struct RunContext<'a> {
    /// The evaluation.
    pub evaluation: &'a Evaluation,
    /// The dataset scored on.
    pub dataset: &'a Dataset,
    /// The backend, as given (`poses:FILE.csv`).
    pub backend: String,
    /// Where the run's poses are, as a BOP results file (none for poses
    /// given in memory).
    pub poses_file: Option<crate::run_dir::PosesFile>,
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

/// Renders every report of the run that applies to it: the files of its
/// run directory, by name.
pub fn run_files(run: &RunContext) -> Result<FileSet> {
    let mut files = FileSet::new();
    for report in RUN_REPORTS.iter().filter(|r| r.applies(run)) {
        files.add(report.file_name(), report.render(run)?);
    }
    Ok(files)
}
