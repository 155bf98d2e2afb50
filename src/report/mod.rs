//! The files of a run directory, one [`RunReport`] per file format, and
//! atomic writing.
//!
//! Reports render to bytes; [`write_run`] renders all of them first, then
//! writes each to a temporary name and renames it, so a failed or
//! interrupted run leaves no partial file.

mod errors_csv;
mod pipeline_files;
mod summary_json;
mod table_md;
mod targets_csv;

pub use errors_csv::ErrorsCsv;
pub use pipeline_files::{FailuresCsv, KeypointsCsv, PipelineContext, PosesCsv, TimingsJson};
pub use summary_json::SummaryJson;
pub use table_md::TableMarkdown;
pub use targets_csv::TargetsCsv;

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::dataset::Dataset;
use crate::error::{Error, Result};
use crate::evaluation::Evaluation;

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

/// Writes `bytes` to `path` through a temporary file in the same folder and
/// a rename, so readers see either the old file or the whole new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = readable_temp_file(dir).map_err(|e| Error::write(path, e))?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.as_file().sync_all())
        .map_err(|e| Error::write(path, e))?;
    tmp.persist(path).map_err(|e| Error::write(path, e.error))?;
    Ok(())
}

/// Starts writing a new output folder `out`, which must not exist: returns a
/// hidden staging folder beside it, to be moved into place by
/// [`publish_folder`] once complete, so an interrupted run leaves no
/// half-written `out` (the staging folder is removed if dropped).
pub fn stage_folder(out: &Path) -> Result<tempfile::TempDir> {
    if out.exists() {
        return Err(Error::Config(format!(
            "{} already exists: choose a new folder or remove it",
            out.display()
        )));
    }
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| Error::write(parent, e))?;
    tempfile::Builder::new()
        .prefix(".posebench-")
        .tempdir_in(parent)
        .map_err(|e| Error::write(parent, e))
}

/// Moves a complete staging folder from [`stage_folder`] to `out`.
pub fn publish_folder(staging: tempfile::TempDir, out: &Path) -> Result<()> {
    let kept = staging.keep();
    std::fs::rename(&kept, out).map_err(|e| Error::write(out, e))
}

/// A temporary file in `dir` that, once renamed, is readable like any
/// other output (`rw-r--r--` on Unix, not the temporary file's private mode).
pub fn readable_temp_file(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let mut builder = tempfile::Builder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    builder.tempfile_in(dir)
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
