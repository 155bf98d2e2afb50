//! `posebench compare-methods`: per-object tables of runs beside the
//! published baselines.

use std::path::PathBuf;

use posebench::compare::{
    CompareConfig, CompareSettings, Metric, RunSource, ScoringConfig, execute, parse_metric,
};
use posebench::dataset::{DatasetKind, TargetSet};
use posebench::output::{Existing, publish};
use posebench::protocol::{MissRule, Protocol};

use super::progress::progress_bar;
use super::run_eval::parse_with;

/// Arguments of `compare-methods`.
#[derive(clap::Args)]
pub struct Args {
    /// A run to compare: NAME=DIR or NAME=FILE.csv (repeat).
    ///
    /// DIR is a run directory of run-eval; FILE.csv a BOP results file,
    /// scored here on `--dataset`. NAME labels its column.
    #[arg(long = "run", value_name = "NAME=DIR", value_parser = parse_with(RunSource::parse))]
    runs: Vec<RunSource>,
    /// A variant of an ablation study: NAME=DIR or NAME=FILE.csv (repeat).
    ///
    /// The variants make the ablation tables (like the paper's table II):
    /// ablation_linemod.{md,csv,tex} and ablation_occlusion.{md,csv,tex},
    /// a section each of index.html and report.json, with intervals and
    /// paired tests between every two variants, and no published columns.
    /// NAME says what the variant leaves out, as in `--ablation "w/o
    /// refine=results/no-refine"`.
    #[arg(long = "ablation", value_name = "NAME=DIR", value_parser = parse_with(RunSource::parse))]
    ablation: Vec<RunSource>,
    /// Dataset to score results files (and --rescore) on.
    ///
    /// Without it, --rescore scores each run on the dataset its
    /// summary.json names.
    #[arg(long, value_name = "DIR")]
    dataset: Option<PathBuf>,
    /// Dataset kind of --dataset (default: from its name).
    ///
    /// A dataset of the BOP toolkit's catalogue (lm, lmo, tless, ycbv, ...,
    /// or custom). Without it, the kind comes from the folder's name, its
    /// posebench.json, or a models_eval/models_info.json (custom).
    #[arg(long, value_name = "KIND", value_parser = parse_with(DatasetKind::parse))]
    dataset_kind: Option<DatasetKind>,
    /// Protocol of results files and --rescore.
    ///
    /// `bop`, `densefusion`, `pvn3d` or `pvnet` (docs/protocols.md).
    #[arg(long, value_name = "NAME", default_value = "bop", value_parser = parse_with(Protocol::parse))]
    protocol: Protocol,
    /// Targets of results files and --rescore.
    ///
    /// `bop19`, `classic`, `all` or a BOP targets FILE. Default: the protocol's reference set.
    #[arg(long, value_name = "SET", value_parser = parse_with(TargetSet::parse))]
    targets: Option<TargetSet>,
    /// Miss rule of results files and --rescore.
    ///
    /// `count`, `left-out` or `identity`. Default: the protocol's.
    #[arg(long, value_name = "RULE", value_parser = parse_with(MissRule::parse))]
    misses: Option<MissRule>,
    /// Score every run directory's poses again under --protocol.
    ///
    /// With --targets and --misses, on --dataset or the dataset its
    /// summary.json names: runs made under other rules are compared like
    /// for like without computing their poses again.
    #[arg(long)]
    rescore: bool,
    /// Refuse a table that mixes protocols or target sets.
    ///
    /// A column (a published one included) scored under another protocol
    /// or target set than the table's first run makes it an error.
    #[arg(long)]
    strict_protocol: bool,
    /// Output folder of the tables and the report.
    ///
    /// It gets linemod.{md,csv,tex}, occlusion.{md,csv,tex}, report.json,
    /// index.html with its plots/ (each plot as SVG) and gallery/ (the
    /// pictures of the galleries), and linemod_visibility.csv and
    /// occlusion_visibility.csv (accuracy against the visible fraction).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The criterion compared (default: each benchmark's own).
    ///
    /// A column of targets.csv, one table per benchmark; without it, each
    /// benchmark's own: ad for LINEMOD and Occlusion, auc_adi and auc_ad (a
    /// table each) for YCB-Video.
    ///
    /// ad (ADD(-S)), add, adi (ADD-S), proj (2D projection), rete (5 cm 5
    /// deg), ar_mssd, ar_mspd (BOP'19 average recalls), auc_adi, auc_ad
    /// (areas under the ADD-S and ADD(-S) accuracy curves up to 0.1 m),
    /// adi_2cm (ADD-S under 2 cm). The published columns exist for ad
    /// (LINEMOD, Occlusion), auc_adi, auc_ad and adi_2cm (YCB-Video).
    #[arg(long, value_name = "NAME", value_parser = parse_with(parse_metric))]
    metric: Option<Metric>,
    /// Allow runs of different settings or scenes in a table, marked.
    #[arg(long)]
    allow_mixed: bool,
    /// Bootstrap resamples per 95 % interval.
    #[arg(long, value_name = "N", default_value_t = 1000)]
    resamples: usize,
    /// Seed of the bootstrap.
    #[arg(long, value_name = "N", default_value_t = 0)]
    seed: u64,
    /// Leave out the galleries (pictures of each run's poses).
    ///
    /// Without it, each run directory whose dataset has RGB images gets a
    /// gallery in index.html: per object its best, median and worst
    /// estimate by ADD(-S) / diameter, drawn over the image, as thumbnails
    /// that open full size (files under gallery/).
    #[arg(long)]
    no_gallery: bool,
    /// Published table instead of the built-in ones.
    ///
    /// A CSV in the format of the built-in data/published/adds.csv or
    /// data/published/ycbv.csv (a `metric` column; without it, ad).
    #[arg(long, value_name = "FILE.csv")]
    published: Option<PathBuf>,
}

/// Runs `compare-methods`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = CompareConfig {
        runs: args.runs,
        ablation: args.ablation,
        scoring: ScoringConfig {
            dataset: args.dataset,
            dataset_kind: args.dataset_kind,
            protocol: args.protocol,
            targets: args.targets,
            misses: args.misses,
            rescore: args.rescore,
        },
        settings: CompareSettings {
            metric: args.metric,
            resamples: args.resamples,
            seed: args.seed,
            allow_mixed: args.allow_mixed,
            strict_protocol: args.strict_protocol,
        },
        galleries: !args.no_gallery,
        published: args.published,
    };
    let report = execute(&config, &progress_bar())?;
    for line in report.messages() {
        eprintln!("{line}");
    }
    publish(&report.files, &args.out, Existing::Update)?;
    for table in &report.tables {
        println!("{}", table.summary_line());
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
