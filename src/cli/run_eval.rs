//! `posebench run-eval`: score a backend's poses and write a run directory
//! (`errors.csv`, `summary.json`, `table.md`).

use std::path::PathBuf;

use anyhow::Context;
use posebench::backend::BackendSpec;
use posebench::dataset::{DatasetKind, open_dataset};
use posebench::estimates::read_bop_results;
use posebench::evaluation::{Criterion, evaluate};
use posebench::protocol::Protocol;
use posebench::report::{RunContext, write_run};

use super::progress::progress_bar;

/// Arguments of `run-eval`.
#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder: BOP (`lm`, `lmo`) or DenseFusion's `Linemod_preprocessed`.
    #[arg(long, value_name = "DIR")]
    dataset: PathBuf,
    /// Where the poses come from: `poses:FILE.csv` (a BOP results file).
    #[arg(long, value_name = "KIND:ARG")]
    backend: String,
    /// Output run directory (created; existing files are replaced).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Evaluation protocol: `bop` (models_eval, every vertex, ADD-S ground
    /// truth to estimate) or `densefusion` (models, 500 seeded vertices,
    /// ADD-S estimate to ground truth, symmetric {10, 11}).
    #[arg(long, default_value = "bop", value_parser = parse_protocol)]
    protocol: Protocol,
    /// Dataset kind (`lm` or `lmo`); decides the symmetric objects. Default:
    /// inferred from the dataset folder's name.
    #[arg(long, value_parser = parse_kind)]
    dataset_kind: Option<DatasetKind>,
    /// Seed of the random vertex selection (densefusion protocol).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn parse_protocol(s: &str) -> Result<Protocol, String> {
    Protocol::parse(s).ok_or_else(|| format!("unknown protocol '{s}' (bop or densefusion)"))
}

pub(super) fn parse_kind(s: &str) -> Result<DatasetKind, String> {
    DatasetKind::parse(s).ok_or_else(|| format!("unknown dataset kind '{s}' (lm or lmo)"))
}

/// Runs `run-eval`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let backend = BackendSpec::parse(&args.backend)?;
    if args.out.is_file() {
        anyhow::bail!("--out {} is a file, not a folder", args.out.display());
    }
    let dataset = open_dataset(&args.dataset, args.dataset_kind)?;
    let settings = args.protocol.settings(dataset.kind, args.seed);
    let BackendSpec::Poses(estimates_path) = &backend;
    let estimates = read_bop_results(estimates_path)?;
    let evaluation = evaluate(
        &dataset,
        &estimates,
        estimates_path,
        &settings,
        &progress_bar(),
    )?;
    let run = RunContext {
        evaluation: &evaluation,
        dataset: &dataset,
        backend: backend.describe(),
    };
    write_run(&args.out, &run)
        .with_context(|| format!("writing the run directory {}", args.out.display()))?;

    let ad = &evaluation.recall[&Criterion::Ad];
    println!(
        "{} estimates, {} targets ({} missed), protocol {}: ADD(-S) {:.2}% (mean over objects), {:.2}% (over targets); \
         AR_MSSD {:.4}, AR_MSPD {:.4}",
        evaluation.estimates_read,
        evaluation.target_count(),
        evaluation.missed_count(),
        settings.protocol.name(),
        100.0 * ad.mean_object,
        100.0 * ad.overall,
        evaluation.ar_mssd,
        evaluation.ar_mspd
    );
    if let (Some(vsd), Some(ar)) = (evaluation.ar_vsd, evaluation.ar_bop()) {
        println!("AR_VSD {vsd:.4}, BOP AR (mean of VSD, MSSD, MSPD) {ar:.4}");
    }
    if let Some(p) = &dataset.provenance {
        println!("dataset depth: {}", p.depth);
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
