//! `posebench cache`: where the cache of run-eval is, what each kind of
//! entry takes there, and `--clear` to delete them
//! ([`posebench::cache::Cache::usage`], [`posebench::cache::Cache::clear`]).

use anyhow::Context;
use posebench::cache::{Cache, KindUsage};

/// Arguments of `cache`.
#[derive(clap::Args)]
pub struct Args {
    /// Delete every entry (the next runs compute and write them again).
    ///
    /// Only the cache's own files go: entries and the temporary files of
    /// writes cut short, and the kind folders they leave empty.
    #[arg(long)]
    pub clear: bool,
}

/// Runs `cache`: prints the folder and each kind's entries and bytes
/// (those deleted, with `--clear`, and how many in all).
pub fn run(args: Args) -> anyhow::Result<()> {
    let cache = Cache::from_environment();
    let Some(dir) = cache.dir() else {
        println!(
            "no cache ({}=off): every run computes everything",
            Cache::ENVIRONMENT_VARIABLE
        );
        return Ok(());
    };
    let source = match std::env::var_os(Cache::ENVIRONMENT_VARIABLE) {
        Some(_) => format!("from {}", Cache::ENVIRONMENT_VARIABLE),
        None => "the user's cache folder".to_string(),
    };
    println!("cache {} ({source})", dir.display());
    let kinds = if args.clear {
        cache.clear()
    } else {
        cache.usage()
    }
    .with_context(|| format!("reading the cache folder {}", dir.display()))?;
    let total = KindUsage {
        folder: "total".into(),
        entries: kinds.iter().map(|k| k.entries).sum(),
        bytes: kinds.iter().map(|k| k.bytes).sum(),
    };
    for usage in kinds.iter().chain([&total]) {
        println!("  {}", line(usage));
    }
    if args.clear {
        println!(
            "deleted {} ({:.1} MB)",
            entries(total.entries),
            megabytes(total.bytes)
        );
    }
    Ok(())
}

/// `NAME  N entries  X.Y MB`.
fn line(usage: &KindUsage) -> String {
    format!(
        "{:<14} {:>14} {:>9.1} MB",
        usage.folder,
        entries(usage.entries),
        megabytes(usage.bytes)
    )
}

/// `N entries` (`1 entry`).
fn entries(count: usize) -> String {
    format!("{count} {}", if count == 1 { "entry" } else { "entries" })
}

/// Bytes in megabytes (10^6).
fn megabytes(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}
