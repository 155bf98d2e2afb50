//! The checks of a results file before a run scores it
//! ([`crate::estimates::check`]), against the dataset and targets the run
//! would score: `posebench check-results`, and run-eval's warning.

use std::collections::BTreeSet;

use super::detection::detection_images;
use super::{Backend, RunConfig, Task, scoring_setup};
use crate::dataset::{Dataset, ImageId};
use crate::error::{Error, Result};
use crate::estimates::Estimate;
use crate::estimates::check::{
    CheckScope, Problem, ProblemKind, ResultsCheck, check_and_parse_results, counts_line,
    problem_count,
};
use crate::evaluation::detection::MAX_ESTIMATES_PER_IMAGE;

/// Checks the results file of `config` (whose backend must be saved poses)
/// for `task`: against the dataset, scenes and target set the run would
/// score (for detection, its images; the per-image limit too).
pub fn check_results_file(config: &RunConfig, task: Task) -> Result<ResultsCheck> {
    config.validate()?;
    let (dataset, _) = scoring_setup(config)?;
    check_with(config, task, &dataset)
}

/// [`check_results_file`] on the dataset the run has opened.
pub(super) fn check_with(
    config: &RunConfig,
    task: Task,
    dataset: &Dataset,
) -> Result<ResultsCheck> {
    Ok(check_and_parse_with(config, task, dataset)?.0)
}

/// [`check_with`], and the estimates of the rows that parse.
pub(super) fn check_and_parse_with(
    config: &RunConfig,
    task: Task,
    dataset: &Dataset,
) -> Result<(ResultsCheck, Vec<Estimate>)> {
    let Backend::Poses { file } = &config.backend else {
        return Err(Error::setting(
            "backend",
            super::describe_backend(&config.backend),
            "has no results file to check (check-results reads poses:FILE.csv)",
        ));
    };
    let (images, targets_name): (BTreeSet<ImageId>, String) = match task {
        Task::Localization => (
            dataset.targets.iter().map(|t| t.image).collect(),
            dataset.target_set.name(),
        ),
        Task::Detection => detection_images(config, dataset)?,
    };
    let scope = CheckScope {
        dataset,
        target_images: &images,
        targets_name: &targets_name,
        per_image_limit: (task == Task::Detection).then_some(MAX_ESTIMATES_PER_IMAGE),
    };
    check_and_parse_results(file, &scope)
}

/// The estimates that a run of `task` scores from its checked results
/// file: those the check parsed, where the file has no problem that ends
/// reading it; `None` where it has one (a row the reader refuses, or for
/// localization a repeated row), so that the run reads the file with the
/// reader, whose error names the first fault.
pub(super) fn scorable(
    check: &ResultsCheck,
    parsed: Vec<Estimate>,
    task: Task,
) -> Option<Vec<Estimate>> {
    let ends_reading = |kind: ProblemKind| {
        kind.stops_scoring() || (task == Task::Localization && kind == ProblemKind::Repeated)
    };
    (!check.problems.iter().any(|p| ends_reading(p.kind))).then_some(parsed)
}

/// run-eval's warning about a checked results file: the problems that did
/// not stop the run, counted per kind, with the first. The file name is
/// left out: it matters to the toolkit, which reads the dataset from it,
/// not to posebench; so are the kinds in `told` (which the run's own
/// warnings tell).
pub(super) fn check_warning(check: &ResultsCheck, told: &[ProblemKind]) -> Option<String> {
    let problems: Vec<&Problem> = (check.problems.iter())
        .filter(|p| p.kind != ProblemKind::FileName && !told.contains(&p.kind))
        .collect();
    let first = problems.first()?;
    let verb = if problems.len() == 1 { "does" } else { "do" };
    Some(format!(
        "{} has {} that {verb} not stop scoring ({}); the first, {first}; posebench \
         check-results lists them all",
        check.path.display(),
        problem_count(problems.len()),
        counts_line(problems.iter().copied())
    ))
}
