//! `posebench merge`: the shard directories of a sharded `run-eval` combined
//! into the whole run ([`posebench::run::merge`]), whose files are byte for
//! byte those of the run made at once (but `timings.json`, which adds up the
//! shards' times).

use std::path::PathBuf;

use anyhow::Context;

use super::run_eval::print_summary;

/// Arguments of `merge`.
#[derive(clap::Args)]
pub struct Args {
    /// The shard run directories: all N of one run, in any order.
    ///
    /// Each is the `--out DIR` of a `run-eval --shard I/N`.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,
    /// Output run directory (created; existing files are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also write the BOP toolkit's error files and scores_bop19.json.
    ///
    /// As run-eval --bop-layout does, for the whole run.
    #[arg(long)]
    pub bop_layout: bool,
}

/// Runs `merge` and prints the summary of the whole run.
pub fn run(args: Args) -> anyhow::Result<()> {
    let results = posebench::run::merge(&args.shards)?;
    results
        .write(&args.out, args.bop_layout)
        .with_context(|| format!("writing the run directory {}", args.out.display()))?;
    print_summary(&results.warnings, &results.summary_lines());
    println!("wrote {}", args.out.display());
    Ok(())
}
