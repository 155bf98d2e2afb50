//! `compare-methods`: per-object tables like the paper's tables I (LINEMOD)
//! and III (Occlusion LINEMOD), one column per method: the published
//! baselines ([`crate::published`]) and the project's run directories, with
//! bootstrap intervals and paired McNemar tests between runs.
//!
//! [`ablation`] builds the paper's table II the same way: runs of one
//! method, each labelled by what it leaves out, without published columns.
//!
//! A run goes into the tables of its dataset kind (`lm` to LINEMOD, `lmo` to
//! Occlusion, `ycbv` to YCB-Video). Runs in one table must share the
//! protocol, its settings and the scored scenes; otherwise they are
//! refused, or with `allow_mixed` marked as mixed. The LINEMOD and
//! Occlusion tables are always built, with their published columns; the
//! YCB-Video ones when a run is on YCB-Video. Each benchmark has a table per
//! metric its papers report ([`Benchmark::metrics`]) unless one metric is
//! asked for.

mod detection;
mod execute;
mod formats;
mod html;
mod plots;
pub(crate) mod visibility;
mod visualize_run;

pub use crate::run_dir::{AccuracyCurve, RunDirectory, TargetOutcome, parse_run, read_run};
pub use detection::{DETECTION_STEM, DetectionRun, read_detection_run};
pub use execute::{CompareConfig, CompareReport, RunSource, ScoringConfig, execute, parse_metric};
pub use formats::{CsvTable, JsonReport, LatexTable, MarkdownTable, ReportFormat, TABLE_FORMATS};
pub use html::{HtmlReport, PLOTS_FOLDER, Page};
pub use visibility::VisibilityBins;
pub use visualize_run::{VisualizeConfig, VisualizeReport, visualize_run};

use std::collections::BTreeMap;

use crate::dataset::TargetSet;
use crate::error::{Error, Result};
use crate::evaluation::criteria::{ADD_OR_ADDS, CRITERIA, Criterion, criterion};
use crate::published::{Benchmark, Finding, PublishedColumn, check};
use crate::stats::{Interval, bootstrap_interval_of, discordant, mcnemar_exact};

/// What a table compares: one of the evaluation's criteria
/// ([`crate::evaluation::CRITERIA`]).
#[derive(Clone, Copy)]
pub struct Metric(pub &'static dyn Criterion);

impl Metric {
    /// Every metric, in the criteria's order.
    pub fn all() -> Vec<Metric> {
        CRITERIA.iter().map(|&c| Metric(c)).collect()
    }

    /// The metric named `name` (`ad`, `auc_adi`, ...).
    pub fn parse(name: &str) -> Option<Metric> {
        criterion(name).map(Metric)
    }

    /// ADD(-S), the metric of the published columns.
    pub fn add_or_adds() -> Metric {
        Metric(&ADD_OR_ADDS)
    }

    /// The name on the command line and in the run's files.
    pub fn name(self) -> &'static str {
        self.0.name()
    }

    /// Whether each target is right or wrong (paired tests need that).
    pub fn is_binary(self) -> bool {
        self.0.is_binary()
    }

    /// Whether this is ADD(-S), the metric of the published columns and of
    /// the accuracy-threshold curve.
    pub fn is_add_or_adds(self) -> bool {
        self == Metric::add_or_adds()
    }
}

impl PartialEq for Metric {
    fn eq(&self, other: &Metric) -> bool {
        self.name() == other.name()
    }
}

impl std::fmt::Debug for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Metric({})", self.name())
    }
}

/// Settings of a comparison.
#[derive(Clone, Debug)]
pub struct CompareSettings {
    /// What is compared; `None`: each benchmark's own metrics, a table each
    /// ([`Benchmark::metrics`]).
    pub metric: Option<Metric>,
    /// Bootstrap resamples per interval.
    pub resamples: usize,
    /// Seed of the bootstrap.
    pub seed: u64,
    /// Put runs of different protocols or scenes in one table, marked.
    pub allow_mixed: bool,
    /// Refuse a table in which any column was scored under other rules
    /// than its first run (a published column included).
    pub strict_protocol: bool,
}

/// Where a column comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum ColumnKind {
    /// A published table.
    Published {
        /// The source.
        source: String,
        /// The protocol and targets it was scored under, in words.
        protocol: String,
        /// Its value over all targets, as the source states it.
        all_targets: Option<f64>,
        /// Why its cells are not like for like with the table's first run,
        /// when they are not (cells marked ‡).
        unlike: Option<String>,
    },
    /// A run directory of this project.
    Run {
        /// Where the outcomes come from, in words (a run directory, or a
        /// results file scored by compare-methods).
        dir: String,
        /// Protocol and targets, in words.
        protocol: String,
        /// Targets per object.
        targets: BTreeMap<u32, u64>,
        /// Missed targets per object.
        missed: BTreeMap<u32, u64>,
        /// Frame-weighted accuracy (%).
        frame_weighted: f64,
        /// 95 % bootstrap interval per object (%).
        intervals: BTreeMap<u32, Interval>,
        /// Scored with other settings than the table's first run.
        mixed: bool,
        /// ADD(-S) accuracy (%) against the threshold (fraction of the
        /// diameter), per object; for the ADD(-S) metric only.
        curve: Option<AccuracyCurve>,
        /// Its targets by visible fraction, when it recorded them.
        visibility: Option<Box<VisibilityBins>>,
        /// Each target's ADD(-S) / diameter, per object (the error
        /// histograms); empty when the run lacks them.
        add_s_fractions: BTreeMap<u32, Vec<f64>>,
    },
}

/// One column of a table.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    /// Its heading.
    pub label: String,
    /// Accuracy (%) per object.
    pub values: BTreeMap<u32, f64>,
    /// The mean to print: the stated one for a published column, the
    /// unweighted mean over the run's objects for a run (a note says so
    /// when the run lacks some of the table's objects).
    pub mean: Option<f64>,
    /// Where it comes from.
    pub kind: ColumnKind,
}

/// A McNemar test of two runs on one object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairedTest {
    /// Targets only the first run gets right.
    pub only_first: u64,
    /// Targets only the second run gets right.
    pub only_second: u64,
    /// Two-sided exact p-value.
    pub p_value: f64,
}

/// Two runs compared object by object.
#[derive(Clone, Debug, PartialEq)]
pub struct PairComparison {
    /// The first run's label.
    pub first: String,
    /// The second run's label.
    pub second: String,
    /// Per object.
    pub per_object: BTreeMap<u32, PairedTest>,
}

/// What a table is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableKind {
    /// Methods side by side with the published baselines (the paper's
    /// tables I and III).
    Comparison,
    /// Runs of one method labelled by what they leave out, without
    /// published columns (the paper's table II).
    Ablation,
}

/// One table of the report.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// A comparison or an ablation.
    pub kind: TableKind,
    /// LINEMOD or Occlusion.
    pub benchmark: Benchmark,
    /// What is compared.
    pub metric: Metric,
    /// Object ids, in the paper's order (and objects only runs have, after).
    pub rows: Vec<u32>,
    /// Object ids treated as symmetric (ADD-S) by the metric.
    pub symmetric: Vec<u32>,
    /// The first run's dataset's own object names, where it names them (a
    /// synthetic dataset's); LINEMOD's names label the other rows.
    pub object_names: BTreeMap<u32, String>,
    /// The columns: published first, then runs in the given order.
    pub columns: Vec<Column>,
    /// What the checks of the published columns found.
    pub findings: Vec<Finding>,
    /// McNemar tests between every pair of runs on the same targets.
    pub pairs: Vec<PairComparison>,
    /// Notes (mixed settings, runs on other targets).
    pub notes: Vec<String>,
    /// Whether some published columns were scored under other rules or
    /// targets than the first run (their cells marked ‡).
    pub unlike_published: bool,
    /// Whether some runs were scored under other settings than the first
    /// (marked †).
    pub mixed_runs: bool,
    /// The protocol and targets of the first run, in words (`None` without runs).
    pub reference: Option<String>,
}

impl Table {
    /// The name of its files (`linemod`, `ablation_occlusion`,
    /// `ycbv_auc_adi`: a benchmark with several metrics names the table's)
    /// and of its section of the page.
    pub fn file_stem(&self) -> String {
        match self.benchmark.metrics() {
            [_] => self.benchmark_stem(),
            _ => format!("{}_{}", self.benchmark_stem(), self.metric.name()),
        }
    }

    /// The name of what its benchmark's tables of this kind share, whatever
    /// their metric (`ycbv`, `ablation_linemod`): their visibility CSV.
    pub fn benchmark_stem(&self) -> String {
        match self.kind {
            TableKind::Comparison => self.benchmark.name().to_string(),
            TableKind::Ablation => format!("ablation_{}", self.benchmark.name()),
        }
    }

    /// What the table holds, in one line (`linemod: 7 published columns,
    /// 2 runs, 3 checks of the published numbers`).
    pub fn summary_line(&self) -> String {
        let runs = self
            .columns
            .iter()
            .filter(|c| matches!(c.kind, ColumnKind::Run { .. }))
            .count();
        match self.kind {
            TableKind::Comparison => format!(
                "{}: {} published columns, {runs} runs, {} checks of the published numbers",
                self.file_stem(),
                self.columns.len() - runs,
                self.findings.len()
            ),
            TableKind::Ablation => format!(
                "{}: {runs} variants, {} paired tests",
                self.file_stem(),
                self.pairs.len()
            ),
        }
    }

    /// The best value of a row, for bold type.
    pub fn best(&self, obj_id: u32) -> Option<f64> {
        self.columns
            .iter()
            .filter_map(|c| c.values.get(&obj_id).copied())
            .fold(None, |best, v| Some(best.map_or(v, |b: f64| b.max(v))))
    }

    /// The best mean, for bold type.
    pub fn best_mean(&self) -> Option<f64> {
        self.columns
            .iter()
            .filter_map(|c| c.mean)
            .fold(None, |best, v| Some(best.map_or(v, |b: f64| b.max(v))))
    }

    /// The row label of an object.
    pub fn object_label(&self, obj_id: u32) -> String {
        let name = match self.object_names.get(&obj_id) {
            Some(name) => name.clone(),
            None => self
                .benchmark
                .object_name(obj_id)
                .map_or_else(|| format!("object {obj_id}"), str::to_string),
        };
        if self.symmetric.contains(&obj_id) {
            format!("{name}*")
        } else {
            name
        }
    }
}

/// Refuses runs on a dataset that has no benchmark table, naming them.
fn check_benchmarks(runs: &[RunDirectory]) -> Result<()> {
    let lacking: Vec<String> = runs
        .iter()
        .filter(|r| Benchmark::of_dataset(r.kind).is_none())
        .map(|r| format!("{} ({})", r.dir.display(), r.kind))
        .collect();
    if lacking.is_empty() {
        return Ok(());
    }
    Err(Error::Config(format!(
        "compare-methods has per-object tables for LINEMOD (lm), Occlusion LINEMOD (lmo) and \
         YCB-Video (ycbv) only; these runs are on other datasets: {}",
        lacking.join(", ")
    )))
}

/// The runs of `benchmark`, in the given order.
fn runs_of(runs: &[RunDirectory], benchmark: Benchmark) -> Vec<&RunDirectory> {
    runs.iter()
        .filter(|r| Benchmark::of_dataset(r.kind) == Some(benchmark))
        .collect()
}

/// The metrics of `benchmark`'s tables: the one asked for, else its own.
fn metrics_of(benchmark: Benchmark, settings: &CompareSettings) -> Vec<Metric> {
    match settings.metric {
        Some(metric) => vec![metric],
        None => benchmark.metrics().iter().map(|&c| Metric(c)).collect(),
    }
}

/// The ablation tables of `runs` (each labelled by what it leaves out, as
/// the paper's "w/o refine", "w/o fuse data", "with both"): one per
/// benchmark and metric that has such runs, the runs in the given order,
/// with their intervals and the paired tests between every two of them, and
/// no published columns. The runs of a table must be scored under the same
/// rules, as in [`compare`].
pub fn ablation(runs: &[RunDirectory], settings: &CompareSettings) -> Result<Vec<Table>> {
    tables(TableKind::Ablation, &[], &[], runs, settings)
}

/// Builds the tables from the published columns and the runs: LINEMOD's
/// and Occlusion's always, YCB-Video's when a run is on it.
pub fn compare(
    published: &[PublishedColumn],
    runs: &[RunDirectory],
    settings: &CompareSettings,
) -> Result<Vec<Table>> {
    tables(
        TableKind::Comparison,
        published,
        &check(published),
        runs,
        settings,
    )
}

/// The tables of `kind`, one per benchmark shown and metric: a benchmark
/// with runs is shown, and a comparison shows the paper's tables without
/// them ([`Benchmark::tabled_without_runs`]).
fn tables(
    kind: TableKind,
    published: &[PublishedColumn],
    findings: &[Finding],
    runs: &[RunDirectory],
    settings: &CompareSettings,
) -> Result<Vec<Table>> {
    check_benchmarks(runs)?;
    let mut tables = Vec::new();
    for benchmark in Benchmark::ALL {
        let runs = runs_of(runs, benchmark);
        let shown =
            !runs.is_empty() || (kind == TableKind::Comparison && benchmark.tabled_without_runs());
        if !shown {
            continue;
        }
        for metric in metrics_of(benchmark, settings) {
            let table = TableInputs {
                kind,
                benchmark,
                metric,
                published,
                findings,
            };
            tables.push(table.build(&runs, settings)?);
        }
    }
    Ok(tables)
}

/// What one table is made of, besides its runs.
struct TableInputs<'a> {
    kind: TableKind,
    benchmark: Benchmark,
    metric: Metric,
    published: &'a [PublishedColumn],
    findings: &'a [Finding],
}

/// A table of `kind`: a comparison has a row for every object of the
/// benchmark, an ablation only for its runs' objects.
impl TableInputs<'_> {
    fn build(&self, runs: &[&RunDirectory], settings: &CompareSettings) -> Result<Table> {
        let TableInputs {
            kind,
            benchmark,
            metric,
            published,
            findings,
        } = *self;
        let mut rows: Vec<u32> = match kind {
            TableKind::Comparison => benchmark.object_ids().to_vec(),
            TableKind::Ablation => Vec::new(),
        };
        for r in runs {
            for id in r.outcomes.keys() {
                if !rows.contains(id) {
                    rows.push(*id);
                }
            }
        }
        let mut columns = Vec::new();
        let mut notes = Vec::new();
        let reference = runs.first();
        if let Some(r) = reference
            && let Some(objects) = r.objects_unlike_the_papers()
        {
            notes.push(format!(
                "the rows are the objects of {}'s dataset ({objects}), not {}'s, whatever their ids",
                r.name,
                benchmark.title()
            ));
        }
        for p in published
            .iter()
            .filter(|p| p.benchmark == benchmark && p.metric == metric.name())
        {
            let unlike = reference.and_then(|r| unlike_published(r, p));
            if let Some(why) = &unlike {
                if settings.strict_protocol {
                    return Err(Error::Config(format!(
                        "the {} table is not like for like, and strict protocol refuses it: {why} \
                         (without it, the table marks such cells ‡)",
                        benchmark.name()
                    )));
                }
                notes.push(format!("{} (cells marked ‡): {why}", p.label));
            }
            columns.push(Column {
                label: if unlike.is_some() {
                    format!("{} ‡", p.label)
                } else {
                    p.label.clone()
                },
                values: p.values.clone(),
                mean: p.stated_mean,
                kind: ColumnKind::Published {
                    source: p.source.clone(),
                    protocol: published_rules(p),
                    all_targets: p.stated_all,
                    unlike,
                },
            });
        }
        let reference_key = reference.map(|r| r.settings_key());
        for r in runs {
            let mixed = reference_key
                .as_ref()
                .is_some_and(|k| *k != r.settings_key());
            if mixed && settings.strict_protocol {
                return Err(Error::Config(format!(
                    "the {} table is not like for like, and strict protocol refuses it: runs {} and {} \
                     differ in {}",
                    benchmark.name(),
                    runs[0].name,
                    r.name,
                    runs[0].difference(r)
                )));
            }
            if mixed && !settings.allow_mixed {
                return Err(Error::NeedsSetting {
                    message: format!(
                        "runs {} and {} of the {} table differ in {}",
                        runs[0].name,
                        r.name,
                        benchmark.name(),
                        runs[0].difference(r)
                    ),
                    setting: "allow mixed",
                    remedy: "to put them side by side, marked".to_string(),
                });
            }
            if mixed {
                notes.push(format!(
                    "{} (marked †) differs from {} in {}",
                    r.name,
                    runs[0].name,
                    runs[0].difference(r)
                ));
            }
            let lacking = benchmark
                .object_ids()
                .iter()
                .filter(|id| !r.outcomes.contains_key(id))
                .count();
            if lacking > 0 && kind == TableKind::Comparison {
                notes.push(format!(
                    "{} has no targets of {lacking} of the table's {} objects: its means are over its own objects",
                    r.name,
                    benchmark.object_ids().len()
                ));
            }
            columns.push(run_column(r, &rows, metric, settings, mixed)?);
        }
        let mut pairs = Vec::new();
        if !metric.is_binary() && runs.len() > 1 {
            notes.push(format!(
                "paired tests need right-or-wrong outcomes: none for {}",
                metric.0.label()
            ));
        }
        for (i, a) in runs.iter().enumerate().filter(|_| metric.is_binary()) {
            for b in &runs[i + 1..] {
                match paired(a, b, metric) {
                    Some(p) => pairs.push(p),
                    None => notes.push(format!(
                        "{} and {} were scored on different targets: no paired test",
                        a.name, b.name
                    )),
                }
            }
        }
        let symmetric = runs
            .first()
            .map(|r| r.symmetric_for(metric.0))
            .unwrap_or_else(|| benchmark.published_symmetric_ids().to_vec());
        let unlike_published = columns.iter().any(|c| {
            matches!(
                &c.kind,
                ColumnKind::Published {
                    unlike: Some(_),
                    ..
                }
            )
        });
        let mixed_runs = columns
            .iter()
            .any(|c| matches!(&c.kind, ColumnKind::Run { mixed: true, .. }));
        Ok(Table {
            kind,
            benchmark,
            metric,
            rows,
            symmetric,
            object_names: reference
                .map(|r| r.object_names.clone())
                .unwrap_or_default(),
            unlike_published,
            mixed_runs,
            reference: reference.map(|r| run_rules(r)),
            columns,
            findings: findings
                .iter()
                .filter(|f| f.table() == (benchmark, metric.name()))
                .cloned()
                .collect(),
            pairs,
            notes,
        })
    }
}

/// A run's protocol and targets in words (`bop, BOP'19 targets`), and its
/// miss rule where it is not the protocol's.
fn run_rules(r: &RunDirectory) -> String {
    match r.misses_override() {
        Some(rule) => format!(
            "{} with misses {rule}, {}",
            r.protocol,
            r.target_set_description()
        ),
        None => format!("{}, {}", r.protocol, r.target_set_description()),
    }
}

/// A published column's protocol and targets in words, `unknown` where
/// its source does not say.
fn published_rules(p: &PublishedColumn) -> String {
    let targets = match p.targets.as_deref() {
        Some("keyframes") => "YCB-Video's 2,949 test keyframes".to_string(),
        Some(name) => TargetSet::parse(name)
            .map_or_else(|_| "targets unknown".to_string(), |set| set.describe()),
        None => "targets unknown".to_string(),
    };
    format!(
        "{}, {targets}",
        p.protocol.as_deref().unwrap_or("protocol unknown")
    )
}

/// Why published column `p` is not like for like with run `r`, or `None`
/// when it was scored under the run's protocol on the run's target set.
fn unlike_published(r: &RunDirectory, p: &PublishedColumn) -> Option<String> {
    if let Some(objects) = r.objects_unlike_the_papers() {
        return Some(format!(
            "run {}: its dataset's objects are not {}'s ({objects}); {} column: {}'s objects",
            r.name,
            p.benchmark.title(),
            p.label,
            p.benchmark.title()
        ));
    }
    let same_protocol =
        p.protocol.as_deref() == Some(r.protocol.as_str()) && r.misses_override().is_none();
    let same_targets = p.targets.is_some() && p.targets.as_deref() == r.target_set();
    if same_protocol && same_targets {
        return None;
    }
    let unknown = if p.protocol.is_none() || p.targets.is_none() {
        format!(" ({})", p.protocol_basis)
    } else {
        String::new()
    };
    Some(format!(
        "run {}: {}; {} column: {}{unknown}",
        r.name,
        run_rules(r),
        p.label,
        published_rules(p)
    ))
}

fn run_column(
    r: &RunDirectory,
    rows: &[u32],
    metric: Metric,
    settings: &CompareSettings,
    mixed: bool,
) -> Result<Column> {
    let mut values = BTreeMap::new();
    let mut intervals = BTreeMap::new();
    let auc = r.auc_accuracy()?;
    let aggregate = metric.0.aggregate(auc);
    let mut per_object = Vec::new();
    for (&id, outcomes) in &r.outcomes {
        let scores = r.scores(id, outcomes, metric.0)?;
        values.insert(id, aggregate.percent(&scores));
        if let Some(i) = bootstrap_interval_of(
            &scores,
            settings.resamples,
            0.95,
            settings.seed ^ u64::from(id).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            |sample| aggregate.score(sample),
        ) {
            intervals.insert(
                id,
                Interval {
                    low: 100.0 * i.low,
                    high: 100.0 * i.high,
                },
            );
        }
        per_object.push(scores);
    }
    let in_rows: Vec<f64> = rows
        .iter()
        .filter_map(|id| values.get(id).copied())
        .collect();
    let mean = (!in_rows.is_empty()).then(|| in_rows.iter().sum::<f64>() / in_rows.len() as f64);
    Ok(Column {
        label: if mixed {
            format!("{} †", r.name)
        } else {
            r.name.clone()
        },
        values,
        mean,
        kind: ColumnKind::Run {
            dir: if r.dir.is_file() {
                format!(
                    "results file {}, scored by compare-methods",
                    r.dir.display()
                )
            } else {
                format!("run directory {}", r.dir.display())
            },
            protocol: run_rules(r),
            targets: r.targets.clone(),
            missed: r.missed.clone(),
            frame_weighted: aggregate.percent_of_parts(&per_object),
            intervals,
            mixed,
            curve: metric.is_add_or_adds().then(|| AccuracyCurve {
                thresholds: r.ad_curve.thresholds.clone(),
                per_object: r
                    .ad_curve
                    .per_object
                    .iter()
                    .map(|(&id, v)| (id, v.iter().map(|x| 100.0 * x).collect()))
                    .collect(),
            }),
            visibility: VisibilityBins::of(r).map(Box::new),
            add_s_fractions: visibility::add_s_fractions(r),
        },
    })
}

/// The McNemar tests of two runs, object by object, when they were scored
/// on exactly the same targets.
fn paired(a: &RunDirectory, b: &RunDirectory, metric: Metric) -> Option<PairComparison> {
    if a.outcomes.keys().ne(b.outcomes.keys()) {
        return None;
    }
    let mut per_object = BTreeMap::new();
    for (id, oa) in &a.outcomes {
        let ob = &b.outcomes[id];
        if oa.len() != ob.len() || oa.iter().zip(ob).any(|(x, y)| x.target != y.target) {
            return None;
        }
        let hits = |run: &RunDirectory, outcomes| -> Option<Vec<bool>> {
            let scores = run.scores(*id, outcomes, metric.0).ok()?;
            Some(scores.iter().map(|&s| s == 1.0).collect())
        };
        let (ha, hb) = (hits(a, oa)?, hits(b, ob)?);
        let (only_first, only_second) = discordant(&ha, &hb);
        per_object.insert(
            *id,
            PairedTest {
                only_first,
                only_second,
                p_value: mcnemar_exact(only_first, only_second),
            },
        );
    }
    Some(PairComparison {
        first: a.name.clone(),
        second: b.name.clone(),
        per_object,
    })
}
