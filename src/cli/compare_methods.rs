//! `posebench compare-methods`: per-object tables of runs beside the
//! published baselines.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use posebench::compare::gallery::{DrawRequest, DrawnGallery, draw_gallery, has_rgb};
use posebench::compare::{
    CompareSettings, HtmlReport, JsonReport, Metric, RunDirectory, TABLE_FORMATS, TableKind,
    ablation, compare, read_run, visibility,
};
use posebench::dataset::TargetSet;
use posebench::dataset::{Dataset, DatasetKind, open_dataset};
use posebench::estimates::open_bop_results;
use posebench::evaluation::criteria::criterion_names;
use posebench::evaluation::{Candidates, evaluate_candidates};
use posebench::output::write_atomic;
use posebench::protocol::{MissRule, Protocol};
use posebench::published::{built_in, parse_published};
use posebench::run::run_warnings;
use posebench::visualize::Selection;

use super::progress::progress_bar;

/// Arguments of `compare-methods`.
#[derive(clap::Args)]
pub struct Args {
    /// A run to compare: NAME=DIR or NAME=FILE.csv (repeat).
    ///
    /// DIR is a run directory of run-eval; FILE.csv a BOP results file,
    /// scored here on `--dataset`. NAME labels its column.
    #[arg(long = "run", value_name = "NAME=DIR", value_parser = parse_run_arg)]
    runs: Vec<(String, PathBuf)>,
    /// A variant of an ablation study: NAME=DIR or NAME=FILE.csv (repeat).
    ///
    /// The variants make the ablation tables (like the paper's table II):
    /// ablation_linemod.{md,csv,tex} and ablation_occlusion.{md,csv,tex},
    /// a section each of index.html and report.json, with intervals and
    /// paired tests between every two variants, and no published columns.
    /// NAME says what the variant leaves out, as in `--ablation "w/o
    /// refine=results/no-refine"`.
    #[arg(long = "ablation", value_name = "NAME=DIR", value_parser = parse_run_arg)]
    ablation: Vec<(String, PathBuf)>,
    /// Dataset to score results files (and --rescore) on.
    ///
    /// Without it, --rescore scores each run on the dataset its
    /// summary.json names.
    #[arg(long, value_name = "DIR")]
    dataset: Option<PathBuf>,
    /// Dataset kind of --dataset (default: from its name).
    ///
    /// `lm` or `lmo`. Without it, the kind comes from the folder's name or its
    /// posebench.json.
    #[arg(long, value_name = "lm|lmo", value_parser = super::run_eval::parse_kind)]
    dataset_kind: Option<DatasetKind>,
    /// Protocol of results files and --rescore.
    ///
    /// `bop`, `densefusion`, `pvn3d` or `pvnet` (README, "Protocols").
    #[arg(long, value_name = "NAME", default_value = "bop", value_parser = super::run_eval::parse_protocol)]
    protocol: Protocol,
    /// Targets of results files and --rescore.
    ///
    /// `bop19`, `classic`, `all` or a BOP targets FILE. Default: the protocol's reference set.
    #[arg(long, value_name = "SET", value_parser = super::run_eval::parse_targets)]
    targets: Option<TargetSet>,
    /// Miss rule of results files and --rescore.
    ///
    /// `count`, `left-out` or `identity`. Default: the protocol's.
    #[arg(long, value_name = "RULE", value_parser = super::run_eval::parse_misses)]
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
    /// The criterion compared (a column of targets.csv).
    ///
    /// ad (ADD(-S)), add, adi (ADD-S), proj (2D projection), rete (5 cm 5
    /// deg), ar_mssd, ar_mspd (BOP'19 average recalls), auc_adi, auc_ad
    /// (areas under the ADD-S and ADD(-S) accuracy curves up to 0.1 m). The
    /// published columns exist for ad only.
    #[arg(long, value_name = "NAME", default_value = "ad", value_parser = parse_metric)]
    metric: Metric,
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
    /// Published table instead of the built-in one.
    ///
    /// A CSV in the format of the built-in data/published/adds.csv.
    #[arg(long, value_name = "FILE.csv")]
    published: Option<PathBuf>,
}

fn parse_run_arg(s: &str) -> Result<(String, PathBuf), String> {
    match s.split_once('=') {
        Some((name, dir)) if !name.is_empty() && !dir.is_empty() => {
            Ok((name.to_string(), PathBuf::from(dir)))
        }
        _ => Err(format!("'{s}' is not NAME=DIR")),
    }
}

/// How results files and re-scored runs are scored.
struct Scoring<'a> {
    protocol: Protocol,
    targets: Option<&'a TargetSet>,
    misses: Option<MissRule>,
}

/// Scores a BOP results CSV on `dataset` (its targets set as `scoring`
/// asks) and reads it as a run.
fn score_results_file(
    name: &str,
    path: &Path,
    mut dataset: Dataset,
    scoring: &Scoring,
) -> anyhow::Result<RunDirectory> {
    let mut settings = scoring.protocol.settings(dataset.kind, 0);
    if let Some(rule) = scoring.misses {
        settings.misses = rule;
    }
    settings.select_targets(&mut dataset, scoring.targets)?;
    let candidates = Candidates::collect(&dataset, open_bop_results(path)?, path)?;
    let evaluation = evaluate_candidates(&dataset, &candidates, &settings, &progress_bar())?;
    for warning in run_warnings(&evaluation, &dataset) {
        eprintln!("warning: {name} ({}): {warning}", path.display());
    }
    Ok(RunDirectory::from_evaluation(
        name,
        path,
        &evaluation,
        &dataset,
    )?)
}

fn parse_metric(s: &str) -> Result<Metric, String> {
    Metric::parse(s).ok_or_else(|| format!("unknown metric '{s}' ({})", criterion_names()))
}

/// Runs `compare-methods`.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.resamples > 0, "--resamples must be at least 1");
    anyhow::ensure!(
        !args.runs.is_empty() || !args.ablation.is_empty(),
        "no runs to compare: give at least one --run NAME=DIR (a run directory of run-eval) or NAME=FILE.csv, \
         or --ablation NAME=DIR"
    );
    let published = match &args.published {
        Some(path) => parse_published(path, &posebench::error::read_text(path)?)?,
        None => built_in()?,
    };
    let scoring = Scoring {
        protocol: args.protocol,
        targets: args.targets.as_ref(),
        misses: args.misses,
    };
    // Each dataset is read once, however many runs it scores.
    let mut datasets: BTreeMap<PathBuf, Dataset> = BTreeMap::new();
    let runs = load_runs("--run", &args.runs, &args, &scoring, &mut datasets)?;
    let variants = load_runs("--ablation", &args.ablation, &args, &scoring, &mut datasets)?;
    let settings = CompareSettings {
        metric: args.metric,
        resamples: args.resamples,
        seed: args.seed,
        allow_mixed: args.allow_mixed,
        strict_protocol: args.strict_protocol,
    };
    let mut tables = compare(&published, &runs, &settings)?;
    tables.extend(ablation(&variants, &settings)?);
    let mut files = Vec::new();
    for table in &tables {
        for format in TABLE_FORMATS {
            let name = format!("{}.{}", table.file_stem(), format.extension());
            files.push((args.out.join(name), format.render(table)));
        }
    }
    for table in tables
        .iter()
        .filter(|t| !visibility::runs_with_bins(t).is_empty())
    {
        let name = format!("{}_visibility.csv", table.file_stem());
        files.push((args.out.join(name), visibility::csv(table)));
    }
    files.push((args.out.join("report.json"), JsonReport.render(&tables)));
    let mut pictures = Vec::new();
    let mut galleries = Vec::new();
    if !args.no_gallery {
        let all: Vec<&RunDirectory> = runs.iter().chain(&variants).collect();
        for (i, run) in all.iter().enumerate() {
            match gallery_of(run, i, &args, &mut datasets)? {
                Ok(drawn) => {
                    pictures.extend(drawn.files);
                    galleries.push(drawn.gallery);
                }
                Err(why) => eprintln!("note: no gallery of {}: {why}", run.name),
            }
        }
    }
    let page = HtmlReport.render_page(&tables, &galleries)?;
    files.push((args.out.join("index.html"), page.html));
    files.extend(
        page.svg_files
            .into_iter()
            .map(|(name, svg)| (args.out.join(name), svg)),
    );
    for (path, text) in files.iter().map(|(p, t)| (p.clone(), t.as_bytes())).chain(
        pictures
            .iter()
            .map(|(name, b)| (args.out.join(name), b.as_slice())),
    ) {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
        }
        write_atomic(&path, text)?;
    }
    for table in &tables {
        let runs = table
            .columns
            .iter()
            .filter(|c| matches!(c.kind, posebench::compare::ColumnKind::Run { .. }))
            .count();
        match table.kind {
            TableKind::Comparison => println!(
                "{}: {} published columns, {runs} runs, {} checks of the published numbers",
                table.benchmark.name(),
                table.columns.len() - runs,
                table.findings.len()
            ),
            TableKind::Ablation => println!(
                "{}: {runs} variants, {} paired tests",
                table.file_stem(),
                table.pairs.len()
            ),
        }
    }
    println!("wrote {}", args.out.display());
    Ok(())
}

/// The gallery of the `index`-th run (best, median and worst target of
/// each object), or why it has none.
fn gallery_of(
    run: &RunDirectory,
    index: usize,
    args: &Args,
    datasets: &mut BTreeMap<PathBuf, Dataset>,
) -> anyhow::Result<Result<DrawnGallery, String>> {
    if !run.dir.is_dir() {
        return Ok(Err(
            "a results file scored here (run-eval makes a run directory that has one)".into(),
        ));
    }
    if args.rescore {
        return Ok(Err("its poses were scored again here (--rescore)".into()));
    }
    let Some(root) = args.dataset.clone().or_else(|| run.dataset_root.clone()) else {
        return Ok(Err("its summary.json names no dataset".into()));
    };
    if !root.is_dir() {
        return Ok(Err(format!(
            "its dataset {} is not there (pass --dataset)",
            root.display()
        )));
    }
    if !datasets.contains_key(&root) {
        datasets.insert(root.clone(), open_dataset(&root, Some(run.kind))?);
    }
    let dataset = &datasets[&root];
    if !has_rgb(dataset) {
        return Ok(Err(format!(
            "its dataset {} has no RGB images",
            root.display()
        )));
    }
    let slug: String = run
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect();
    let request = DrawRequest {
        selections: vec![
            Selection::Best(1),
            Selection::Median(1),
            Selection::Worst(1),
        ],
        objects: None,
        images: None,
        folder: format!("gallery/{index}-{slug}"),
    };
    Ok(Ok(draw_gallery(run, dataset, &request, &progress_bar())?))
}

/// Reads the runs of `flag` (run directories, or results files scored on
/// `--dataset`), their names unique.
fn load_runs(
    flag: &str,
    list: &[(String, PathBuf)],
    args: &Args,
    scoring: &Scoring,
    datasets: &mut BTreeMap<PathBuf, Dataset>,
) -> anyhow::Result<Vec<RunDirectory>> {
    let mut dataset_at = |root: &Path, kind: Option<DatasetKind>| -> anyhow::Result<Dataset> {
        if !datasets.contains_key(root) {
            datasets.insert(root.to_path_buf(), open_dataset(root, kind)?);
        }
        Ok(datasets[root].clone())
    };
    let mut runs = Vec::new();
    for (name, path) in list {
        anyhow::ensure!(
            runs.iter().all(|r: &RunDirectory| &r.name != name),
            "{flag} {name}= is given twice"
        );
        if path.is_file() {
            let root = args.dataset.as_ref().with_context(|| {
                format!(
                    "{flag} {name}={} is a results file: --dataset is needed to score it",
                    path.display()
                )
            })?;
            let dataset = dataset_at(root, args.dataset_kind)?;
            runs.push(score_results_file(name, path, dataset, scoring)?);
        } else if args.rescore {
            let run = read_run(name, path)?;
            let poses = run.poses_file();
            anyhow::ensure!(
                poses.is_file(),
                "{}: --rescore needs the run's poses, {}, which is missing",
                path.display(),
                poses.display()
            );
            let root =
                args.dataset.clone().or(run.dataset_root).with_context(|| {
                    format!("{}: summary.json names no dataset", path.display())
                })?;
            let dataset = dataset_at(&root, args.dataset_kind.or(Some(run.kind)))
                .with_context(|| format!("--rescore of {name}: its dataset"))?;
            runs.push(score_results_file(name, &poses, dataset, scoring)?);
        } else {
            runs.push(read_run(name, path)?);
        }
    }
    Ok(runs)
}
