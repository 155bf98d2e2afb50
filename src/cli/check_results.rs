//! `posebench check-results`: what the BOP toolkit checks in a results file
//! before it scores it, and what it does not, against a dataset. The work
//! is the library's ([`posebench::run::check_results_file`]).

use std::path::PathBuf;

use posebench::dataset::{DatasetKind, TargetSet};
use posebench::protocol::Protocol;
use posebench::run::{Backend, RunConfig, Task, check_results_file};

use super::run_eval::parse_with;

/// Problems printed; the rest are counted.
const MAX_PRINTED: usize = 20;

/// Arguments of `check-results`.
#[derive(clap::Args)]
pub struct Args {
    /// The BOP results file (METHOD_DATASET-SPLIT.csv).
    #[arg(value_name = "FILE.csv")]
    pub file: PathBuf,
    /// Dataset folder the estimates are of.
    #[arg(long, value_name = "DIR")]
    pub dataset: PathBuf,
    /// Task the file is for: localization or detection.
    ///
    /// `detection` checks against the images of test_targets_bop24.json
    /// (or the BOP'19 targets) and counts images over 100 estimates.
    #[arg(long, value_name = "TASK", default_value = "localization", value_parser = parse_with(Task::parse))]
    pub task: Task,
    /// Targets: bop19, classic, all, keyframes:FILE or a BOP targets FILE
    /// (as run-eval).
    #[arg(long, value_name = "SET", value_parser = parse_with(TargetSet::parse))]
    pub targets: Option<TargetSet>,
    /// Dataset kind (default: from the folder's name).
    #[arg(long, value_name = "KIND", value_parser = parse_with(DatasetKind::parse))]
    pub dataset_kind: Option<DatasetKind>,
    /// Only these scenes, comma-separated ids (default: all).
    #[arg(long, value_delimiter = ',', value_name = "IDS")]
    pub scenes: Vec<u32>,
}

/// Runs `check-results`: the summary when the file is good; else its
/// problems (at most 20, the rest counted) and an error (exit code 2).
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = RunConfig {
        dataset: args.dataset,
        protocol: Protocol::BOP,
        dataset_kind: args.dataset_kind,
        seed: 0,
        scenes: args.scenes,
        targets: args.targets,
        misses: None,
        models: None,
        backend: Backend::Poses { file: args.file },
    };
    let check = check_results_file(&config, args.task)?;
    for line in check.report(MAX_PRINTED) {
        println!("{line}");
    }
    anyhow::ensure!(
        check.is_good(),
        "{} has {} ({})",
        check.path.display(),
        check.problem_count(),
        check.counts_line()
    );
    Ok(())
}
