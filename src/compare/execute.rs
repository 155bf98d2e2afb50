//! `compare-methods` as a library call: a [`CompareConfig`] in, the report
//! as files in memory out ([`execute`]). Results files and re-scored runs
//! are scored through [`crate::run::execute`], so that a comparison scores
//! a file exactly as `run-eval` would.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::detection::{DETECTION_STEM, DetectionRun, detection_files, parse_detection_run};
use super::{
    CompareSettings, HtmlReport, JsonReport, Metric, RunDirectory, TABLE_FORMATS, Table, ablation,
    compare, read_run, visibility,
};
use crate::dataset::{Dataset, DatasetKind, TargetSet, open_dataset};
use crate::error::{Error, Result, read_file, read_text};
use crate::job::journal::{JOURNAL_FILE, read_journal};
use crate::output::FileSet;
use crate::progress::Progress;
use crate::protocol::{MissRule, Protocol};
use crate::published::{built_in, parse_published};
use crate::run::{Backend, RunConfig};
use crate::run_dir::{SUMMARY_FILE, is_detection_summary};
use crate::visualize::Selection;
use crate::visualize::gallery::{DrawRequest, DrawnGallery, draw_gallery, has_rgb};

/// A run to compare: its label and where its outcomes are.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSource {
    /// The label of its column.
    pub name: String,
    /// A run directory of run-eval, or a BOP results file to score.
    pub path: PathBuf,
}

impl RunSource {
    /// Parses `NAME=PATH`.
    pub fn parse(text: &str) -> Result<RunSource> {
        match text.split_once('=') {
            Some((name, path)) if !name.is_empty() && !path.is_empty() => Ok(RunSource {
                name: name.to_string(),
                path: PathBuf::from(path),
            }),
            _ => Err(Error::setting(
                "run",
                format!("'{text}'"),
                "is not NAME=DIR",
            )),
        }
    }
}

/// How results files and re-scored runs are scored: the settings of the
/// [`RunConfig`] that scores them.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoringConfig {
    /// The dataset of results files, and of re-scored runs (default: the
    /// dataset each run's `summary.json` names).
    pub dataset: Option<PathBuf>,
    /// The dataset's kind (default: from its folder's name, or for a
    /// re-scored run its own).
    pub dataset_kind: Option<DatasetKind>,
    /// The protocol.
    pub protocol: Protocol,
    /// The targets (default: the protocol's reference set).
    pub targets: Option<TargetSet>,
    /// The miss rule (default: the protocol's).
    pub misses: Option<MissRule>,
    /// Score every run directory's poses again under these settings (on
    /// the scenes, with the seed and the models its own run used).
    pub rescore: bool,
}

/// Everything a comparison is asked.
#[derive(Clone, Debug)]
pub struct CompareConfig {
    /// The runs beside the published columns.
    pub runs: Vec<RunSource>,
    /// The variants of an ablation study (tables without published columns).
    pub ablation: Vec<RunSource>,
    /// How results files and re-scored runs are scored.
    pub scoring: ScoringConfig,
    /// The tables' settings.
    pub settings: CompareSettings,
    /// Draw each run's gallery (its best, median and worst target per object).
    pub galleries: bool,
    /// A published table (the format of `data/published/adds.csv`) instead
    /// of the built-in one.
    pub published: Option<PathBuf>,
}

/// A comparison's report: its tables, and its files by relative path.
pub struct CompareReport {
    /// The tables, comparisons first, then ablations.
    pub tables: Vec<Table>,
    /// The tables in every format, `report.json`, the visibility CSVs,
    /// `index.html` with its plots and the galleries' pictures.
    pub files: FileSet,
    /// Warnings about likely wrong results of the runs scored here.
    pub warnings: Vec<String>,
    /// Why runs have no gallery.
    pub notes: Vec<String>,
}

impl CompareReport {
    /// The warnings, then the notes, each line labelled (`warning: `,
    /// `note: `), for the user to read beside the tables.
    pub fn messages(&self) -> impl Iterator<Item = String> + '_ {
        let warnings = self.warnings.iter().map(|w| format!("warning: {w}"));
        warnings.chain(self.notes.iter().map(|n| format!("note: {n}")))
    }
}

/// Builds the report of `config`: reads (or scores) every run, builds the
/// comparison and ablation tables, renders them and draws the galleries.
pub fn execute(config: &CompareConfig, progress: &dyn Progress) -> Result<CompareReport> {
    if config.settings.resamples == 0 {
        return Err(Error::setting("resamples", 0, "must be at least 1"));
    }
    if config.runs.is_empty() && config.ablation.is_empty() {
        return Err(Error::NeedsSetting {
            message: "no runs to compare".into(),
            setting: "runs",
            remedy:
                "NAME=DIR (a run directory of run-eval) or NAME=FILE.csv, or --ablation NAME=DIR"
                    .into(),
        });
    }
    let published = match &config.published {
        Some(path) => parse_published(path, &read_text(path)?)?,
        None => built_in()?,
    };
    let mut warnings = Vec::new();
    let mut notes = Vec::new();
    let mut detection_runs = Vec::new();
    let mut load = |what, list| {
        load_runs(
            what,
            list,
            &config.scoring,
            &mut warnings,
            &mut detection_runs,
            progress,
        )
    };
    let runs = load("run", &config.runs)?;
    let variants = load("variant", &config.ablation)?;
    let mut tables = if runs.is_empty() && variants.is_empty() {
        Vec::new()
    } else {
        compare(&published, &runs, &config.settings)?
    };
    tables.extend(ablation(&variants, &config.settings)?);
    let mut files = table_files(&tables);
    let detection_section =
        if detection_runs.is_empty() {
            None
        } else {
            if config.scoring.rescore {
                notes.push(
                    "detection runs are shown as they were scored (--rescore scores localization \
                 runs)"
                        .to_string(),
                );
            }
            let (detection_files, section) = detection_files(&detection_runs, !tables.is_empty())?;
            for (name, bytes) in detection_files.files() {
                files.add(name.clone(), bytes.clone());
            }
            for table in &tables {
                notes.push(format!(
                "{}: the detection runs ({}) are in {DETECTION_STEM}.md, scored by another task",
                table.file_stem(),
                detection_runs.iter().map(|r| r.name.as_str()).collect::<Vec<_>>().join(", ")
            ));
            }
            Some(section)
        };
    let mut galleries = Vec::new();
    if config.galleries {
        let mut datasets = BTreeMap::new();
        for (i, run) in runs.iter().chain(&variants).enumerate() {
            match gallery_of(run, i, &config.scoring, &mut datasets, progress)? {
                Ok(drawn) => {
                    for (name, bytes) in drawn.files {
                        files.add(name, bytes);
                    }
                    galleries.push(drawn.gallery);
                }
                Err(why) => notes.push(format!("no gallery of {}: {why}", run.name)),
            }
        }
    }
    let mut page = HtmlReport.render_page(&tables, &galleries)?;
    if let Some(section) = detection_section {
        page.add_section(&section);
    }
    files.add("index.html", page.html);
    for (name, svg) in page.svg_files {
        files.add(name, svg);
    }
    Ok(CompareReport {
        tables,
        files,
        warnings,
        notes,
    })
}

/// Every table in every format, the visibility CSVs and `report.json`.
fn table_files(tables: &[Table]) -> FileSet {
    let mut files = FileSet::new();
    for table in tables {
        for format in TABLE_FORMATS {
            let name = format!("{}.{}", table.file_stem(), format.extension());
            files.add(name, format.render(table));
        }
    }
    // The tables of one benchmark share their runs and so their bins
    // (YCB-Video's two AUC tables): one file each.
    for table in tables
        .iter()
        .filter(|t| !visibility::runs_with_bins(t).is_empty())
    {
        let name = format!("{}_visibility.csv", table.benchmark_stem());
        files.add(name, visibility::csv(table));
    }
    files.add("report.json", JsonReport.render(tables));
    files
}

/// Reads the runs of `list` (`what`: "run" or "variant"), scoring results
/// files and, with `rescore`, every run's poses; their names unique. The
/// detection runs among them go to `detection`.
fn load_runs(
    what: &str,
    list: &[RunSource],
    scoring: &ScoringConfig,
    warnings: &mut Vec<String>,
    detection: &mut Vec<DetectionRun>,
    progress: &dyn Progress,
) -> Result<Vec<RunDirectory>> {
    let mut runs: Vec<RunDirectory> = Vec::new();
    for RunSource { name, path } in list {
        let taken = runs.iter().any(|r| &r.name == name);
        if taken || detection.iter().any(|r| &r.name == name) {
            return Err(Error::Config(format!("{what} {name} is given twice")));
        }
        let summary = path.join(SUMMARY_FILE);
        if summary.is_file() {
            let bytes = read_file(&summary)?;
            if is_detection_summary(&bytes) {
                detection.push(parse_detection_run(name, path, &bytes)?);
                continue;
            }
        }
        let run = if path.is_file() {
            let dataset = scoring.dataset.clone().ok_or_else(|| Error::NeedsSetting {
                message: format!(
                    "{what} {name}={} is a results file: a dataset is needed to score it",
                    path.display()
                ),
                setting: "dataset",
                remedy: "DIR".into(),
            })?;
            let config = RunConfig {
                dataset_kind: scoring.dataset_kind,
                ..scoring.run_config(dataset, path.clone())
            };
            score(name, path, &config, warnings, progress)?
        } else if scoring.rescore {
            let run = read_run(name, path)?;
            let config = scoring.rescore_config(&run)?;
            score(name, &run.poses_file, &config, warnings, progress)?
        } else {
            read_run(name, path)?
        };
        runs.push(run);
    }
    Ok(runs)
}

impl ScoringConfig {
    /// The run that scores the results file `poses` on `dataset` under
    /// these settings.
    fn run_config(&self, dataset: PathBuf, poses: PathBuf) -> RunConfig {
        RunConfig {
            protocol: self.protocol,
            targets: self.targets.clone(),
            misses: self.misses,
            ..RunConfig::new(dataset, Backend::Poses { file: poses })
        }
    }

    /// The run that scores the poses of `run` again: on this dataset or
    /// the run's, on the run's scenes, with its seed and models (from its
    /// journal, where it has one).
    fn rescore_config(&self, run: &RunDirectory) -> Result<RunConfig> {
        let poses = run.poses_file.clone();
        if !poses.is_file() {
            return Err(Error::data(
                &poses,
                format!(
                    "missing: re-scoring {} needs the run's poses",
                    run.dir.display()
                ),
            ));
        }
        let dataset = self
            .dataset
            .clone()
            .or_else(|| run.dataset_root.clone())
            .ok_or_else(|| Error::data(run.dir.join(SUMMARY_FILE), "names no dataset"))?;
        let own = own_config(&run.dir)?;
        Ok(RunConfig {
            dataset_kind: self.dataset_kind.or(Some(run.kind)),
            seed: own.as_ref().map_or(0, |c| c.seed),
            scenes: own
                .as_ref()
                .map_or_else(|| run.scenes.clone(), |c| c.scenes.clone()),
            models: own.and_then(|c| c.models),
            ..self.run_config(dataset, poses)
        })
    }
}

/// The config a run directory's journal records, if it has a journal.
fn own_config(dir: &Path) -> Result<Option<RunConfig>> {
    let journal = dir.join(JOURNAL_FILE);
    if !journal.is_file() {
        return Ok(None);
    }
    let content = read_journal(&journal)?;
    RunConfig::from_fingerprint(&content.header.settings, &journal).map(Some)
}

/// Scores `config` (poses from `source`) and reads it as the run `name`.
fn score(
    name: &str,
    source: &Path,
    config: &RunConfig,
    warnings: &mut Vec<String>,
    progress: &dyn Progress,
) -> Result<RunDirectory> {
    let results = crate::run::execute(config, progress)?;
    warnings.extend(
        results
            .warnings
            .iter()
            .map(|w| format!("{name} ({}): {w}", source.display())),
    );
    RunDirectory::from_evaluation(name, source, &results.evaluation, &results.dataset)
}

/// The gallery of the `index`-th run (best, median and worst target of
/// each object), or why it has none.
fn gallery_of(
    run: &RunDirectory,
    index: usize,
    scoring: &ScoringConfig,
    datasets: &mut BTreeMap<PathBuf, Dataset>,
    progress: &dyn Progress,
) -> Result<std::result::Result<DrawnGallery, String>> {
    if !run.dir.is_dir() {
        return Ok(Err(
            "a results file scored here (run-eval makes a run directory that has one)".into(),
        ));
    }
    if scoring.rescore {
        return Ok(Err("its poses were scored again here (--rescore)".into()));
    }
    let Some(root) = scoring.dataset.clone().or_else(|| run.dataset_root.clone()) else {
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
    Ok(Ok(draw_gallery(run, dataset, &request, progress)?))
}

/// The metric named `name`, or an error that lists them.
pub fn parse_metric(name: &str) -> Result<Metric> {
    Metric::parse(name).ok_or_else(|| {
        let names: Vec<&str> = Metric::all().into_iter().map(Metric::name).collect();
        Error::unknown_name("metric", name, "metrics", &names)
    })
}
