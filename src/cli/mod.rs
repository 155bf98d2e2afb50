//! Command-line definition and dispatch. One file per subcommand.
//!
//! Exit codes:
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 2 | a usage error or bad input (a missing or malformed file, an unknown id, an unusable setting) |
//! | 3 | an internal error: an invariant of posebench failed (a bug; please report it) |
//!
//! Errors are printed as one line on stderr, `error: ` followed by the
//! chain of causes. The library names its settings in words ("points");
//! here they become the flags that set them (`--points`).

mod cache;
mod check_results;
mod compare_methods;
mod demo;
mod merge;
mod prepare_data;
mod progress;
mod run_eval;
mod synth;
mod visualize;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Exit code of a usage error or bad input.
const EXIT_BAD_INPUT: u8 = 2;
/// Exit code of an internal error (a bug).
const EXIT_INTERNAL: u8 = 3;

/// The flag of each setting that library errors name.
const SETTING_FLAGS: &[(&str, &str)] = &[
    ("points", "--points"),
    ("hypotheses", "--hypotheses"),
    ("theta", "--theta"),
    ("RANSAC confidence", "--ransac-confidence"),
    ("batch size", "--batch-size"),
    ("crop size", "--crop-size"),
    ("images per scene", "--images"),
    ("dataset kind", "--dataset-kind"),
    ("allow mixed", "--allow-mixed"),
    ("strict protocol", "--strict-protocol"),
    ("targets", "--targets"),
    ("runs", "--run"),
    ("resamples", "--resamples"),
    ("dataset", "--dataset"),
    ("protocol", "--protocol"),
    ("miss rule", "--misses"),
    ("task", "--task"),
    ("metric", "--metric"),
    ("refine", "--refine"),
    ("refiner iterations", "--refine net:MODEL.onnx,iterations="),
];

/// posebench: trusted, fast evaluation of 6D object pose estimation on
/// LINEMOD and Occlusion LINEMOD.
#[derive(Parser)]
#[command(
    name = "posebench",
    version,
    about,
    long_about = None,
    after_help = "Example:\n  posebench demo    # the method on the embedded synthetic dataset; then `posebench run-eval -h`",
    after_long_help = "Examples:\n  \
        posebench demo\n  \
        posebench run-eval --dataset ../shared/lmo --backend poses:estimates.csv --out results/mine\n  \
        posebench compare-methods --run mine=results/mine --out results/report\n\n\
        Each subcommand's --help gives its options and examples; docs/run-eval.md gives every output file."
)]
struct Cli {
    /// Worker threads (default: one per core).
    ///
    /// Results do not depend on it: they are byte-identical at any count.
    #[arg(long, value_name = "N", global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Score a model backend's poses on a dataset and write a run directory.
    #[command(
        after_help = "Example:\n  \
            posebench run-eval --dataset ../shared/lmo --backend poses:estimates.csv --out results/mine",
        after_long_help = "Examples:\n  \
            posebench run-eval --dataset ../shared/lmo --backend poses:estimates.csv --out results/mine\n  \
            posebench run-eval --dataset results/demo/synthetic --backend oracle --protocol densefusion --out results/oracle\n  \
            posebench run-eval --dataset results/demo/synthetic --backend onnx:data/models/pkvnet-synth.onnx --refine icp --out results/net"
    )]
    RunEval(run_eval::Args),
    /// Check a BOP results file before scoring it: format, poses, ids, times.
    ///
    /// What the BOP toolkit checks (the name METHOD_DATASET-SPLIT.csv, the
    /// header, seven fields, numbers, one time per image) and what it does
    /// not (rotations off orthonormal, translations in metres, objects and
    /// images outside the dataset or its targets, images over 100
    /// estimates, repeated rows). Exit 0 when good, 2 with the problems.
    #[command(after_help = "Example:\n  \
        posebench check-results results/mine_lmo-test.csv --dataset ../shared/lmo --task detection")]
    CheckResults(check_results::Args),
    /// Combine the shard directories of a sharded run-eval into the whole run.
    #[command(after_help = "Example:\n  \
        posebench merge --out results/lmo results/lmo-1of2 results/lmo-2of2")]
    Merge(merge::Args),
    /// Per-object LINEMOD, Occlusion and YCB-Video tables beside the published baselines.
    ///
    /// Runs (run directories or BOP results files) beside the published
    /// columns, with bootstrap intervals, paired tests, and a mark on every
    /// comparison made under unlike rules.
    #[command(
        after_help = "Example:\n  \
            posebench compare-methods --run oracle=results/oracle --out results/report",
        after_long_help = "Examples:\n  \
            posebench compare-methods --run oracle=results/oracle --out results/report\n  \
            posebench compare-methods --dataset ../shared/lmo --run MegaPose=estimates.csv --run mine=results/mine --out results/report\n  \
            posebench compare-methods --run mine=results/mine --rescore --protocol pvnet --out results/like-pvnet"
    )]
    CompareMethods(compare_methods::Args),
    /// The method end to end on the synthetic dataset: both per-object tables.
    ///
    /// The dataset is made if missing; the shipped network runs on its
    /// lm-style and its lmo-style scene.
    #[command(
        after_help = "Example:\n  posebench demo --out results/demo",
        after_long_help = "Examples:\n  \
            posebench demo --out results/demo\n  \
            posebench demo --out results/demo --backend oracle --refine icp"
    )]
    Demo(demo::Args),
    /// Prepare data for the method: keypoints, rendered ground truth, training samples.
    #[command(after_help = "Examples:\n  \
        posebench prepare-data keypoints --dataset ../shared/lmo --out results/keypoints.json\n  \
        posebench prepare-data render-gt --dataset ../shared/lmo --out results/lmo-rendered\n  \
        posebench prepare-data samples --dataset results/demo/synthetic --out results/samples.npz")]
    PrepareData(prepare_data::Args),
    /// Write the synthetic RGB-D dataset (BOP layout) that the demo and the
    /// tests use.
    #[command(after_help = "Example:\n  posebench synth --out results/synthetic --images 30")]
    Synth(synth::Args),
    /// Draw a run's poses over the RGB images: overlays, contours, captions, a page.
    ///
    /// The model at the estimated pose is blended over the image with its
    /// contour, the ground truth's contour in a second colour, and the
    /// object, the image, ADD(-S) / diameter and pass or fail in a caption.
    #[command(
        after_help = "Example:\n  posebench visualize --run results/megapose-lmo --out results/megapose-pictures",
        after_long_help = "Examples:\n  \
            posebench visualize --run results/megapose-lmo --out results/megapose-pictures\n  \
            posebench visualize --run results/demo/lmo --select best:3 --objects 1,5 --out results/lmo-best\n  \
            posebench visualize --run results/megapose-lmo --images 2/3,2/8 --select all --out results/two-images"
    )]
    Visualize(visualize::Args),
    /// Show or clear the cache that run-eval keeps between runs.
    ///
    /// The folder (POSEBENCH_CACHE, else posebench in the user's cache
    /// folder) and, for each kind of entry (Delaunay graphs, Voronoi grids,
    /// depth windows), how many there are and their size. Deleting them is
    /// always safe: the next runs compute them again.
    #[command(after_help = "Examples:\n  posebench cache\n  posebench cache --clear")]
    Cache(cache::Args),
}

/// Parses the command line, runs the subcommand and returns the exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let (message, code) = describe_error(&e);
            eprintln!("error: {}", message.replace(['\n', '\r'], " "));
            ExitCode::from(code)
        }
    }
}

/// The one-line message of an error (its causes joined by `: `, settings
/// named by their flags) and its exit code.
fn describe_error(error: &anyhow::Error) -> (String, u8) {
    let mut code = EXIT_BAD_INPUT;
    let causes: Vec<String> = error
        .chain()
        .map(|cause| match cause.downcast_ref::<posebench::Error>() {
            Some(e) => {
                if matches!(e, posebench::Error::Internal(_)) {
                    code = EXIT_INTERNAL;
                }
                describe_library_error(e)
            }
            None => cause.to_string(),
        })
        .collect();
    (causes.join(": "), code)
}

/// A library error as the command line says it: with flags.
fn describe_library_error(error: &posebench::Error) -> String {
    let flag = |setting: &str| {
        SETTING_FLAGS
            .iter()
            .find(|(name, _)| *name == setting)
            .map_or_else(|| setting.to_string(), |(_, flag)| (*flag).to_string())
    };
    match error {
        posebench::Error::Setting {
            setting,
            value,
            problem,
        } => format!("{} {value} {problem}", flag(setting)),
        posebench::Error::NeedsSetting {
            message,
            setting,
            remedy,
        } => format!("{message} (pass {} {remedy})", flag(setting)),
        posebench::Error::OtherRun { .. } => {
            format!("{error}; run without --resume to start over")
        }
        posebench::Error::IncompleteShard { .. } => {
            format!("{error}: finish it with run-eval --resume")
        }
        posebench::Error::Internal(_) => {
            format!("{error} (a bug in posebench: please report it with the command that gave it)")
        }
        _ => error.to_string(),
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    if let Some(threads) = cli.threads {
        anyhow::ensure!(threads > 0, "--threads must be at least 1");
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()?;
    }
    match cli.command {
        Command::RunEval(args) => run_eval::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Merge(args) => merge::run(args),
        Command::CheckResults(args) => check_results::run(args),
        Command::CompareMethods(args) => compare_methods::run(args),
        Command::PrepareData(args) => prepare_data::run(args),
        Command::Synth(args) => synth::run(args),
        Command::Visualize(args) => visualize::run(args),
        Command::Cache(args) => cache::run(args),
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn the_command_line_definition_is_consistent() {
        super::Cli::command().debug_assert();
    }

    #[test]
    fn library_errors_name_flags_and_internal_ones_exit_3() {
        let setting = anyhow::Error::new(posebench::Error::setting("theta", 2, "is not a cosine"));
        assert_eq!(
            super::describe_error(&setting),
            (
                "--theta 2 is not a cosine".to_string(),
                super::EXIT_BAD_INPUT
            )
        );
        let internal =
            anyhow::Error::new(posebench::Error::Internal("an outcome is missing".into()))
                .context("writing x");
        let (message, code) = super::describe_error(&internal);
        assert_eq!(code, super::EXIT_INTERNAL);
        assert!(
            message.starts_with("writing x: internal error: an outcome is missing"),
            "{message}"
        );
        let kind = anyhow::Error::new(posebench::Error::NeedsSetting {
            message: "cannot tell".into(),
            setting: "dataset kind",
            remedy: "lm or lmo".into(),
        });
        assert_eq!(
            super::describe_error(&kind).0,
            "cannot tell (pass --dataset-kind lm or lmo)"
        );
    }
}
