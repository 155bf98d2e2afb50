//! Command-line definition and dispatch. One file per subcommand.
//!
//! Exit codes: 0 success; 2 a usage error or bad input (a missing or
//! malformed file, an unknown id, an unusable setting). Errors are printed as
//! one line on stderr, `error: ` followed by the chain of causes.

mod compare_methods;
mod demo;
mod merge;
mod prepare_data;
mod progress;
mod run_eval;
mod synth;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Exit code of a usage error or bad input.
const EXIT_BAD_INPUT: u8 = 2;

/// posebench: trusted, fast evaluation of 6D object pose estimation on
/// LINEMOD and Occlusion LINEMOD.
#[derive(Parser)]
#[command(name = "posebench", version, about, long_about = None)]
struct Cli {
    /// Worker threads (default: one per core). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Score a model backend's poses on a dataset and write a run directory.
    RunEval(run_eval::Args),
    /// Combine the shard directories of a sharded run-eval into the whole run.
    Merge(merge::Args),
    /// Per-object LINEMOD and Occlusion tables of runs beside the published
    /// baselines, with intervals and paired tests.
    CompareMethods(compare_methods::Args),
    /// The method end to end on the synthetic dataset (made if missing):
    /// both per-object tables.
    Demo(demo::Args),
    /// Prepare data for the method: keypoints, rendered ground truth, training samples.
    PrepareData(prepare_data::Args),
    /// Write the synthetic RGB-D dataset (BOP layout) that the demo and the
    /// tests use.
    Synth(synth::Args),
}

/// Parses the command line, runs the subcommand and returns the exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let message = format!("{e:#}").replace(['\n', '\r'], " ");
            eprintln!("error: {message}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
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
        Command::CompareMethods(args) => compare_methods::run(args),
        Command::PrepareData(args) => prepare_data::run(args),
        Command::Synth(args) => synth::run(args),
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn the_command_line_definition_is_consistent() {
        super::Cli::command().debug_assert();
    }
}
