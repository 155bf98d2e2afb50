//! Published per-object results (`data/published/adds.csv` for LINEMOD and
//! Occlusion LINEMOD, `data/published/ycbv.csv` for YCB-Video, built into
//! the binary), and their checks: every stated mean is recomputed from its
//! rows, and every value that two primary sources give for one method and
//! metric is compared.
//!
//! Published tables are transcribed by hand and are not always consistent,
//! so a report shows each [`Finding`] beside the table instead of trusting
//! the numbers.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::dataset::DatasetKind;
use crate::error::{Error, Result};
use crate::evaluation::criteria::{ADD_OR_ADDS, AUC_ADD_OR_ADDS, AUC_ADDS, Criterion, criterion};
use crate::protocol::PROTOCOLS;

/// The published tables shipped with posebench: each file's name, as
/// reports and errors name it, and its text.
pub const BUILT_IN: &[(&str, &str)] = &[
    (
        "data/published/adds.csv",
        include_str!("../data/published/adds.csv"),
    ),
    (
        "data/published/ycbv.csv",
        include_str!("../data/published/ycbv.csv"),
    ),
];

/// How far a stated mean (rounded to 0.1) may be from the mean of its
/// rows (each rounded to 0.1): half a unit for the mean's rounding and half
/// a unit for the rows'.
pub const MEAN_TOLERANCE: f64 = 0.1 + 1e-9;

/// Which benchmark table a column belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Benchmark {
    /// LINEMOD, 13 objects.
    Linemod,
    /// Occlusion LINEMOD, 8 objects.
    Occlusion,
    /// YCB-Video, 21 objects, scored by the areas under the ADD-S and
    /// ADD(-S) curves (PoseCNN's protocol).
    YcbVideo,
}

impl Benchmark {
    /// Every benchmark, in the order of reports.
    pub const ALL: [Benchmark; 3] = [
        Benchmark::Linemod,
        Benchmark::Occlusion,
        Benchmark::YcbVideo,
    ];

    /// The name in files (`linemod`, `occlusion`, `ycbv`).
    pub fn name(self) -> &'static str {
        match self {
            Benchmark::Linemod => "linemod",
            Benchmark::Occlusion => "occlusion",
            Benchmark::YcbVideo => "ycbv",
        }
    }

    /// The name in headings (`Occlusion LINEMOD`).
    pub fn title(self) -> &'static str {
        match self {
            Benchmark::Linemod => "LINEMOD",
            Benchmark::Occlusion => "Occlusion LINEMOD",
            Benchmark::YcbVideo => "YCB-Video",
        }
    }

    fn parse(text: &str) -> Option<Self> {
        Benchmark::ALL.into_iter().find(|b| b.name() == text)
    }

    /// The dataset whose runs go into this benchmark's tables.
    pub fn dataset_kind(self) -> DatasetKind {
        match self {
            Benchmark::Linemod => DatasetKind::LM,
            Benchmark::Occlusion => DatasetKind::LMO,
            Benchmark::YcbVideo => DatasetKind::YCBV,
        }
    }

    /// The benchmark of a dataset's runs, where it has one.
    pub fn of_dataset(kind: DatasetKind) -> Option<Benchmark> {
        Benchmark::ALL
            .into_iter()
            .find(|b| b.dataset_kind() == kind)
    }

    /// The objects of the benchmark, in the papers' row order.
    pub fn object_ids(self) -> &'static [u32] {
        match self {
            Benchmark::Linemod => &[1, 2, 4, 5, 6, 8, 9, 10, 11, 12, 13, 14, 15],
            Benchmark::Occlusion => &[1, 5, 6, 8, 9, 10, 11, 12],
            Benchmark::YcbVideo => &[
                1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21,
            ],
        }
    }

    /// The name papers give object `obj_id` (`ape`, `024_bowl`).
    pub fn object_name(self, obj_id: u32) -> Option<&'static str> {
        self.dataset_kind().object_name(obj_id)
    }

    /// The objects its published columns score with ADD-S (LINEMOD's
    /// eggbox and glue; PoseCNN's five for YCB-Video).
    pub fn published_symmetric_ids(self) -> &'static [u32] {
        match self {
            Benchmark::Linemod | Benchmark::Occlusion => &[10, 11],
            Benchmark::YcbVideo => &[13, 16, 19, 20, 21],
        }
    }

    /// Whether comparisons show its tables without a run on it: LINEMOD's
    /// and Occlusion's are the paper's tables I and III; YCB-Video's only
    /// come with a run.
    pub fn tabled_without_runs(self) -> bool {
        matches!(self, Benchmark::Linemod | Benchmark::Occlusion)
    }

    /// The metrics papers report on it, one table each: ADD(-S) accuracy
    /// for LINEMOD and Occlusion, the ADD-S and ADD(-S) AUCs for YCB-Video.
    pub fn metrics(self) -> &'static [&'static dyn Criterion] {
        static ACCURACY: &[&dyn Criterion] = &[&ADD_OR_ADDS];
        static AREAS: &[&dyn Criterion] = &[&AUC_ADDS, &AUC_ADD_OR_ADDS];
        match self {
            Benchmark::Linemod | Benchmark::Occlusion => ACCURACY,
            Benchmark::YcbVideo => AREAS,
        }
    }
}

/// One method's column of a published table, from one source.
#[derive(Clone, Debug, PartialEq)]
pub struct PublishedColumn {
    /// The table.
    pub benchmark: Benchmark,
    /// The method.
    pub method: String,
    /// The column's heading (the method, qualified when two sources give it).
    pub label: String,
    /// Where the numbers come from.
    pub source: String,
    /// What the numbers measure: the name of a criterion
    /// ([`crate::evaluation::CRITERIA`]; `ad` is ADD(-S) accuracy).
    pub metric: &'static str,
    /// Score (%) per object id.
    pub values: BTreeMap<u32, f64>,
    /// The mean over objects as the source states it.
    pub stated_mean: Option<f64>,
    /// The score over all targets as the source states it (YCB-Video's
    /// "ALL" row, which weighs objects by their targets).
    pub stated_all: Option<f64>,
    /// The protocol the numbers were scored under (a name of
    /// [`crate::protocol::PROTOCOLS`]), `None` where the source does not say.
    pub protocol: Option<String>,
    /// The target set (`bop19`, `classic`, `all`), `None` where the source
    /// does not say.
    pub targets: Option<String>,
    /// What the protocol and target set rest on, or why they are unknown.
    pub protocol_basis: String,
}

impl PublishedColumn {
    /// Whether this is the column of `method`'s `metric` from another
    /// source than `other`.
    fn same_numbers_as(&self, other: &PublishedColumn) -> bool {
        self.benchmark == other.benchmark
            && self.method == other.method
            && self.metric == other.metric
    }

    /// The mean of the per-object values, when every object of the
    /// benchmark has one.
    pub fn recomputed_mean(&self) -> Option<f64> {
        let ids = self.benchmark.object_ids();
        let values: Option<Vec<f64>> = ids.iter().map(|id| self.values.get(id).copied()).collect();
        values.map(|v| v.iter().sum::<f64>() / v.len() as f64)
    }
}

/// Something the checks found in the published data.
#[derive(Clone, Debug, PartialEq)]
pub enum Finding {
    /// A stated mean that its rows do not give.
    MeanMismatch {
        /// The column.
        benchmark: Benchmark,
        /// The metric.
        metric: &'static str,
        /// The method.
        method: String,
        /// The source.
        source: String,
        /// As stated.
        stated: f64,
        /// The mean of the rows.
        recomputed: f64,
    },
    /// A stated mean without the rows to check it.
    MeanUnchecked {
        /// The column.
        benchmark: Benchmark,
        /// The metric.
        metric: &'static str,
        /// The method.
        method: String,
        /// The source.
        source: String,
        /// As stated.
        stated: f64,
    },
    /// A value that another primary source gives differently.
    ValueMismatch {
        /// The table.
        benchmark: Benchmark,
        /// The metric.
        metric: &'static str,
        /// The method.
        method: String,
        /// The object, `None` for the value over all targets.
        obj_id: Option<u32>,
        /// One source and its value.
        source: String,
        /// Its value.
        value: f64,
        /// The other source.
        other_source: String,
        /// Its value.
        other_value: f64,
    },
}

impl Finding {
    /// The finding in one sentence.
    pub fn describe(&self) -> String {
        match self {
            Finding::MeanMismatch {
                method,
                source,
                stated,
                recomputed,
                ..
            } => format!(
                "{method} ({source}): the stated mean {stated:.1} is not the mean of its rows, {recomputed:.2}"
            ),
            Finding::MeanUnchecked {
                method,
                source,
                stated,
                ..
            } => format!(
                "{method} ({source}): only the mean {stated:.1} is given, so it cannot be checked"
            ),
            Finding::ValueMismatch {
                method,
                obj_id,
                source,
                value,
                other_source,
                other_value,
                ..
            } => {
                let what =
                    obj_id.map_or_else(|| "all targets".to_string(), |id| format!("object {id}"));
                format!(
                    "{method}, {what}: {value:.1} in {source}, {other_value:.1} in {other_source}"
                )
            }
        }
    }

    /// The table the finding belongs to, and its metric.
    pub fn table(&self) -> (Benchmark, &'static str) {
        match self {
            Finding::MeanMismatch {
                benchmark, metric, ..
            }
            | Finding::MeanUnchecked {
                benchmark, metric, ..
            }
            | Finding::ValueMismatch {
                benchmark, metric, ..
            } => (*benchmark, metric),
        }
    }
}

#[derive(Deserialize)]
struct Row {
    table: String,
    method: String,
    label: String,
    source: String,
    obj_id: Option<u32>,
    object: String,
    /// Absent from files of the LINEMOD format: ADD(-S) accuracy.
    #[serde(default = "add_or_adds_name")]
    metric: String,
    value: f64,
    protocol: String,
    targets: String,
    protocol_basis: String,
}

fn add_or_adds_name() -> String {
    ADD_OR_ADDS.name().to_string()
}

/// The target sets a published column may name (`keyframes`: YCB-Video's
/// 2,949 test keyframes).
pub const PUBLISHED_TARGET_SETS: &[&str] = &["bop19", "classic", "all", "keyframes"];

/// `None` for `unknown`, else the name, checked against `known`.
fn known_or_unknown(
    what: &str,
    text: &str,
    known: &[&str],
) -> std::result::Result<Option<String>, String> {
    match text {
        "unknown" => Ok(None),
        name if known.contains(&name) => Ok(Some(name.to_string())),
        other => Err(format!(
            "{what} '{other}' is not unknown or one of {}",
            known.join(", ")
        )),
    }
}

/// Parses a published-results CSV (`name` names it in errors).
pub fn parse_published(name: &Path, text: &str) -> Result<Vec<PublishedColumn>> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let mut columns: Vec<PublishedColumn> = Vec::new();
    for (i, row) in reader.deserialize::<Row>().enumerate() {
        let line = i + 2;
        let row = row.map_err(|e| Error::data(name, format!("line {line}: {e}")))?;
        let fail = |m: String| Error::data(name, format!("line {line}: {m}"));
        let benchmark = Benchmark::parse(&row.table).ok_or_else(|| {
            fail(format!(
                "table '{}' is not linemod, occlusion or ycbv",
                row.table
            ))
        })?;
        let metric = criterion(&row.metric)
            .ok_or_else(|| fail(format!("metric '{}' is not a criterion's name", row.metric)))?
            .name();
        if !(0.0..=100.0).contains(&row.value) {
            return Err(fail(format!("value {} is not a percentage", row.value)));
        }
        let protocols: Vec<&str> = PROTOCOLS.iter().map(|p| p.name).collect();
        let protocol = known_or_unknown("protocol", &row.protocol, &protocols).map_err(fail)?;
        let targets =
            known_or_unknown("targets", &row.targets, PUBLISHED_TARGET_SETS).map_err(fail)?;
        if row.protocol_basis.trim().is_empty() {
            return Err(fail(
                "protocol_basis is empty: say what the protocol rests on, or why it is unknown"
                    .to_string(),
            ));
        }
        let position = columns.iter().position(|c| {
            c.benchmark == benchmark
                && c.metric == metric
                && c.method == row.method
                && c.source == row.source
        });
        let column = match position {
            Some(p) => &mut columns[p],
            None => {
                columns.push(PublishedColumn {
                    benchmark,
                    method: row.method.clone(),
                    label: row.label.clone(),
                    source: row.source.clone(),
                    metric,
                    values: BTreeMap::new(),
                    stated_mean: None,
                    stated_all: None,
                    protocol: protocol.clone(),
                    targets: targets.clone(),
                    protocol_basis: row.protocol_basis.clone(),
                });
                columns.last_mut().expect("just pushed")
            }
        };
        if (&column.protocol, &column.targets, &column.protocol_basis)
            != (&protocol, &targets, &row.protocol_basis)
        {
            return Err(fail(format!(
                "{} ({}): protocol, targets and protocol_basis differ from the column's first row",
                row.method, row.source
            )));
        }
        match (row.object.as_str(), row.obj_id) {
            ("mean", None) => {
                if column.stated_mean.replace(row.value).is_some() {
                    return Err(fail(format!("a second mean for {}", row.method)));
                }
            }
            ("all", None) => {
                if column.stated_all.replace(row.value).is_some() {
                    return Err(fail(format!(
                        "a second value over all targets for {}",
                        row.method
                    )));
                }
            }
            (_, Some(id)) if benchmark.object_ids().contains(&id) => {
                if column.values.insert(id, row.value).is_some() {
                    return Err(fail(format!("object {id} twice for {}", row.method)));
                }
            }
            (_, Some(id)) => {
                return Err(fail(format!(
                    "object {id} is not in the {} table",
                    benchmark.name()
                )));
            }
            (object, None) => {
                return Err(fail(format!("object '{object}' has no obj_id")));
            }
        }
    }
    Ok(columns)
}

/// The built-in published tables, every file's columns.
pub fn built_in() -> Result<Vec<PublishedColumn>> {
    let mut columns = Vec::new();
    for (name, text) in BUILT_IN {
        columns.extend(parse_published(Path::new(name), text)?);
    }
    Ok(columns)
}

/// Checks published columns: stated means against their rows, and values
/// of one method from two sources against each other.
pub fn check(columns: &[PublishedColumn]) -> Vec<Finding> {
    let mut findings = Vec::new();
    for c in columns {
        let Some(stated) = c.stated_mean else {
            continue;
        };
        match c.recomputed_mean() {
            Some(recomputed) if (recomputed - stated).abs() > MEAN_TOLERANCE => {
                findings.push(Finding::MeanMismatch {
                    benchmark: c.benchmark,
                    metric: c.metric,
                    method: c.method.clone(),
                    source: c.source.clone(),
                    stated,
                    recomputed,
                });
            }
            Some(_) => {}
            None => findings.push(Finding::MeanUnchecked {
                benchmark: c.benchmark,
                metric: c.metric,
                method: c.method.clone(),
                source: c.source.clone(),
                stated,
            }),
        }
    }
    for (i, a) in columns.iter().enumerate() {
        for b in &columns[i + 1..] {
            if !a.same_numbers_as(b) {
                continue;
            }
            let pairs = a
                .values
                .iter()
                .map(|(&id, &v)| (Some(id), Some(v), b.values.get(&id).copied()))
                .chain([(None, a.stated_all, b.stated_all)]);
            for (obj_id, value, other) in pairs {
                if let (Some(value), Some(other)) = (value, other)
                    && (value - other).abs() > 1e-9
                {
                    findings.push(Finding::ValueMismatch {
                        benchmark: a.benchmark,
                        metric: a.metric,
                        method: a.method.clone(),
                        obj_id,
                        source: a.source.clone(),
                        value,
                        other_source: b.source.clone(),
                        other_value: other,
                    });
                }
            }
        }
    }
    findings
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_rows_name_the_line() {
        let head =
            "table,method,label,source,obj_id,object,value,protocol,targets,protocol_basis\n";
        let with_metric = |body: &str| {
            let head = "table,method,label,source,obj_id,object,metric,value,protocol,targets,protocol_basis\n";
            parse_published(Path::new("p.csv"), &format!("{head}{body}"))
        };
        let err = |body: &str| {
            parse_published(Path::new("p.csv"), &format!("{head}{body}"))
                .unwrap_err()
                .to_string()
        };
        let p = ",bop,bop19,b";
        assert!(err(&format!("lm,A,A,s,1,ape,50{p}\n")).contains("line 2: table 'lm'"));
        assert!(
            err(&format!("linemod,A,A,s,3,bowl,50{p}\n"))
                .contains("object 3 is not in the linemod table")
        );
        assert!(err(&format!("linemod,A,A,s,1,ape,150{p}\n")).contains("not a percentage"));
        assert!(err(&format!("linemod,A,A,s,1,ape,x{p}\n")).contains("line 2"));
        assert!(
            err(&format!(
                "linemod,A,A,s,1,ape,5{p}\nlinemod,A,A,s,1,ape,6{p}\n"
            ))
            .contains("line 3: object 1 twice")
        );
        assert!(err("linemod,A,A,s,1,ape,5,bopp,bop19,b\n").contains("line 2: protocol 'bopp'"));
        assert!(err("linemod,A,A,s,1,ape,5,bop,split,b\n").contains("targets 'split'"));
        assert!(err("linemod,A,A,s,1,ape,5,bop,bop19, \n").contains("protocol_basis is empty"));
        assert!(
            err(&format!(
                "linemod,A,A,s,1,ape,5{p}\nlinemod,A,A,s,2,benchvise,6,pvnet,bop19,b\n"
            ))
            .contains("line 3: A (s): protocol, targets")
        );
        let bad = with_metric("ycbv,A,A,s,1,x,auc,50,posecnn,keyframes,b\n").unwrap_err();
        assert!(bad.to_string().contains("metric 'auc' is not a criterion"));
        let bad = with_metric("ycbv,A,A,s,22,x,auc_ad,50,posecnn,keyframes,b\n").unwrap_err();
        assert!(
            bad.to_string()
                .contains("object 22 is not in the ycbv table")
        );
        let twice = "ycbv,A,A,s,,all,auc_ad,50,posecnn,keyframes,b\n";
        let bad = with_metric(&format!("{twice}{twice}")).unwrap_err();
        assert!(
            bad.to_string()
                .contains("line 3: a second value over all targets")
        );
        // One method's two metrics from one source are two columns.
        let two = with_metric(
            "ycbv,A,A,s,,all,auc_ad,50,posecnn,keyframes,b\nycbv,A,A,s,,all,auc_adi,60,posecnn,keyframes,b\n",
        )
        .unwrap();
        assert_eq!(two.len(), 2);
        assert_eq!((two[0].metric, two[0].stated_all), ("auc_ad", Some(50.0)));
        assert_eq!((two[1].metric, two[1].stated_all), ("auc_adi", Some(60.0)));
    }
}
