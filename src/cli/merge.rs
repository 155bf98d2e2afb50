//! `posebench merge`: the shard directories of a sharded `run-eval` combined
//! into the whole run, whose files are byte for byte those of the run made
//! at once (but `timings.json`, which adds up the shards' times).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context;
use posebench::evaluation::Scoring;
use posebench::job::journal::{JOURNAL_FILE, JournalContent, JournalHeader, read_journal};
use posebench::job::{owned_blocks, plan_blocks};

use super::run_eval::{self, Prepared, args_of_settings, block_instances, run_settings};

/// Arguments of `merge`.
#[derive(clap::Args)]
pub struct Args {
    /// The shard run directories (`run-eval --shard I/N --out DIR`): all N
    /// of one run, in any order.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,
    /// Output run directory (created; existing files are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Runs `merge` and prints the summary of the whole run.
pub fn run(args: Args) -> anyhow::Result<()> {
    let outcome = execute(&args)?;
    run_eval::print_summary(&outcome);
    println!("wrote {}", args.out.display());
    Ok(())
}

/// Merges without printing.
fn execute(args: &Args) -> anyhow::Result<run_eval::Outcome> {
    let shards: Vec<(PathBuf, JournalContent)> = args
        .shards
        .iter()
        .map(|dir| {
            let path = dir.join(JOURNAL_FILE);
            Ok((path.clone(), read_journal(&path)?))
        })
        .collect::<anyhow::Result<_>>()?;
    let (first_path, first) = &shards[0];
    let Some(count) = first.header.shard.map(|s| s.count) else {
        anyhow::bail!(
            "{}: not a shard's journal (the run had no --shard I/N)",
            first_path.display()
        );
    };
    let mut seen: BTreeMap<usize, &PathBuf> = BTreeMap::new();
    for (path, content) in &shards {
        if let Some(difference) = first.header.difference(&content.header) {
            anyhow::bail!(
                "{}: not a shard of the run of {}: it has {difference}",
                path.display(),
                first_path.display()
            );
        }
        let shard = content
            .header
            .shard
            .filter(|s| s.count == count)
            .with_context(|| format!("{}: not one of {count} shards", path.display()))?;
        if let Some(other) = seen.insert(shard.index, path) {
            anyhow::bail!(
                "{}: shard {shard} is given twice (also {})",
                path.display(),
                other.display()
            );
        }
        let owned = owned_blocks(content.header.block_count, Some(shard));
        let done = content.waves.iter().map(|w| w.blocks.len()).sum::<usize>();
        if done != owned.len() {
            anyhow::bail!(
                "{}: shard {shard} is incomplete ({done} of its {} blocks): finish it with run-eval --resume",
                path.display(),
                owned.len()
            );
        }
    }
    let missing: Vec<String> = (1..=count)
        .filter(|i| !seen.contains_key(i))
        .map(|i| format!("{i}/{count}"))
        .collect();
    anyhow::ensure!(
        missing.is_empty(),
        "shards {} are missing",
        missing.join(", ")
    );

    let mut run_args = args_of_settings(&first.header.settings).with_context(|| {
        format!(
            "{}: the run's settings are unreadable",
            first_path.display()
        )
    })?;
    run_args.out = args.out.clone();
    let prepared = Prepared::new(&run_args)?;
    let now = JournalHeader {
        settings: run_settings(&run_args, &prepared.backend)?,
        ..first.header.clone()
    };
    if let Some(difference) = first.header.difference(&now) {
        anyhow::bail!(
            "{}: the inputs changed since the shards ran: they now have {difference}",
            first_path.display()
        );
    }
    let scoring = Scoring::new(&prepared.dataset, &prepared.protocol)?;
    let blocks = plan_blocks(&scoring, block_instances(&run_args, &prepared.backend));
    anyhow::ensure!(
        blocks.len() == first.header.block_count,
        "{}: the dataset now has {} blocks of images, the shards {}: has it changed?",
        run_args.dataset.display(),
        blocks.len(),
        first.header.block_count
    );
    let estimates_read = first.header.estimates_read;
    let waves = shards.into_iter().flat_map(|(_, c)| c.waves).collect();
    let all = owned_blocks(blocks.len(), None);
    run_eval::finish(
        &run_args,
        &prepared,
        scoring,
        &blocks,
        &all,
        waves,
        estimates_read,
    )
}
