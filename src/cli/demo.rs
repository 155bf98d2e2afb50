//! `posebench demo`: the method end to end on the synthetic dataset.
//!
//! Generates the synthetic test set if it is missing (by default the shipped
//! networks' held-out one: `synth --seed 101 --images 300`, never used in
//! their training or model selection), runs run-eval with the shipped
//! network ([`SHIPPED_MODEL`], or `--backend`) on its `lm`-style scene (1)
//! and its `lmo`-style scene (2), and prints both per-object tables.

use std::path::{Path, PathBuf};

use anyhow::Context;
use posebench::backend::onnx::find_project_file;
use posebench::dataset::{DatasetKind, PROVENANCE_FILE, read_provenance};
use posebench::report::per_object_table;
use posebench::run::RunConfig;
use posebench::synth::{SynthConfig, generate};

use super::progress::progress_bar;
use super::run_eval::{self, MethodArgs};

/// The trained network that ships with posebench (model card beside it).
pub const SHIPPED_MODEL: &str = "data/models/pkvnet-synth.onnx";

/// The seed of the demo's test set: the shipped networks' held-out set
/// (their model cards' `held_out_seed_101`).
pub const DEMO_DATASET_SEED: u64 = 101;

/// Images per scene of the demo's test set: 300 lm-style and about 1,800
/// lmo-style targets, enough to tell one point of ADD(-S) apart.
pub const DEMO_IMAGES: usize = 300;

/// Arguments of `demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Folder of the demo.
    ///
    /// It holds the dataset (`synthetic/`, made if missing) and the two run
    /// directories (`lm/`, `lmo/`).
    #[arg(long, value_name = "DIR", default_value = "results/demo")]
    out: PathBuf,
    /// Seed of the synthetic test set (`synth --seed`).
    ///
    /// The default, 101, is the shipped networks' held-out test set.
    #[arg(long, value_name = "N", default_value_t = DEMO_DATASET_SEED)]
    dataset_seed: u64,
    /// Images per scene of the synthetic test set.
    #[arg(long, value_name = "N", default_value_t = DEMO_IMAGES)]
    images: usize,
    /// Backend, as run-eval takes it (default: the shipped network).
    ///
    /// The shipped network is `onnx:data/models/pkvnet-synth.onnx`, looked
    /// up in the current folder and above the executable.
    #[arg(long, value_name = "KIND:ARG")]
    backend: Option<String>,
    #[command(flatten)]
    method: MethodArgs,
}

/// Runs `demo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let dataset = args.out.join("synthetic");
    ensure_dataset(
        &dataset,
        &SynthConfig {
            seed: args.dataset_seed,
            test_images: args.images,
            ..SynthConfig::default()
        },
    )?;
    let spec = match &args.backend {
        Some(backend) => {
            println!("backend: {backend}");
            backend.clone()
        }
        None => {
            let model = find_project_file(Path::new(SHIPPED_MODEL)).with_context(|| {
                format!(
                    "the shipped network {SHIPPED_MODEL} is not in the current folder or above the executable: \
                     run the demo from the posebench checkout, or pass --backend (for example --backend oracle)"
                )
            })?;
            println!(
                "backend: onnx:{}, the network of the paper trained on the synthetic dataset's training split \
                 (model card: data/models/README.md), through the method's voting and pose fitting",
                model.display()
            );
            format!("onnx:{}", model.display())
        }
    };
    let backend = args.method.backend(&spec)?;
    for (scene, kind, name) in [
        (1, DatasetKind::LM, "lm-style scene 000001"),
        (2, DatasetKind::LMO, "lmo-style scene 000002"),
    ] {
        let out = args.out.join(kind.name());
        let config = RunConfig {
            dataset_kind: Some(kind),
            scenes: vec![scene],
            ..RunConfig::new(&dataset, backend.clone())
        };
        println!("\n## {name}\n");
        let results = posebench::run::execute(&config, &progress_bar())?;
        results
            .write(&out, false)
            .with_context(|| format!("writing the run directory {}", out.display()))?;
        run_eval::print_summary(&results.warnings, &results.summary_lines());
        println!("\n{}", per_object_table(&results.context()).trim_end());
        println!("run directory: {}", out.display());
    }
    Ok(())
}

/// Makes the synthetic dataset of `config` at `dir` unless it is there; a
/// dataset there made otherwise is an error (the demo would report on
/// another test set than it says).
fn ensure_dataset(dir: &Path, config: &SynthConfig) -> anyhow::Result<()> {
    let wanted = config.command_line();
    if let Some(provenance) = read_provenance(dir)? {
        if !provenance.generator.ends_with(&wanted) {
            anyhow::bail!(
                "{}: this dataset was made by `{}`, the demo's is `posebench {wanted}`: \
                 remove the folder, pass another --out, or pass the dataset's --dataset-seed and --images",
                dir.join(PROVENANCE_FILE).display(),
                provenance.generator
            );
        }
        println!(
            "dataset: {} (already there: `posebench {wanted}`)",
            dir.display()
        );
        return Ok(());
    }
    let summary = generate(dir, config, &progress_bar())?;
    println!(
        "dataset: wrote {} (`posebench {wanted}`: {} images, {} targets)",
        dir.display(),
        summary.images,
        summary.targets
    );
    Ok(())
}
