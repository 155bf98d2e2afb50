//! Published per-object results (`data/published/adds.csv`, built into the
//! binary), and their checks: every stated mean is recomputed from its rows,
//! and every per-object value that two primary sources give for one method
//! is compared.
//!
//! Published tables are transcribed by hand and are not always consistent,
//! so a report shows each [`Finding`] beside the table instead of trusting
//! the numbers.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};

/// The published ADD(-S) table shipped with posebench.
pub const BUILT_IN_ADDS: &str = include_str!("../data/published/adds.csv");

/// The name under which the built-in table is reported.
pub const BUILT_IN_ADDS_NAME: &str = "data/published/adds.csv";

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
}

impl Benchmark {
    /// The name in files (`linemod`, `occlusion`).
    pub fn name(self) -> &'static str {
        match self {
            Benchmark::Linemod => "linemod",
            Benchmark::Occlusion => "occlusion",
        }
    }

    fn parse(text: &str) -> Option<Self> {
        match text {
            "linemod" => Some(Benchmark::Linemod),
            "occlusion" => Some(Benchmark::Occlusion),
            _ => None,
        }
    }

    /// The objects of the benchmark, in the paper's row order.
    pub fn object_ids(self) -> &'static [u32] {
        match self {
            Benchmark::Linemod => &[1, 2, 4, 5, 6, 8, 9, 10, 11, 12, 13, 14, 15],
            Benchmark::Occlusion => &[1, 5, 6, 8, 9, 10, 11, 12],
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
    /// Accuracy (%) per object id.
    pub values: BTreeMap<u32, f64>,
    /// The mean as the source states it.
    pub stated_mean: Option<f64>,
}

impl PublishedColumn {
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
        /// The method.
        method: String,
        /// The source.
        source: String,
        /// As stated.
        stated: f64,
    },
    /// A per-object value that another primary source gives differently.
    ValueMismatch {
        /// The table.
        benchmark: Benchmark,
        /// The method.
        method: String,
        /// The object.
        obj_id: u32,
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
            } => format!(
                "{method}, object {obj_id}: {value:.1} in {source}, {other_value:.1} in {other_source}"
            ),
        }
    }

    /// The table the finding belongs to.
    pub fn benchmark(&self) -> Benchmark {
        match self {
            Finding::MeanMismatch { benchmark, .. }
            | Finding::MeanUnchecked { benchmark, .. }
            | Finding::ValueMismatch { benchmark, .. } => *benchmark,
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
    value: f64,
}

/// Parses a published-results CSV (`name` names it in errors).
pub fn parse_published(name: &Path, text: &str) -> Result<Vec<PublishedColumn>> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let mut columns: Vec<PublishedColumn> = Vec::new();
    for (i, row) in reader.deserialize::<Row>().enumerate() {
        let line = i + 2;
        let row = row.map_err(|e| Error::data(name, format!("line {line}: {e}")))?;
        let fail = |m: String| Error::data(name, format!("line {line}: {m}"));
        let benchmark = Benchmark::parse(&row.table)
            .ok_or_else(|| fail(format!("table '{}' is not linemod or occlusion", row.table)))?;
        if !(0.0..=100.0).contains(&row.value) {
            return Err(fail(format!("value {} is not a percentage", row.value)));
        }
        let position = columns.iter().position(|c| {
            c.benchmark == benchmark && c.method == row.method && c.source == row.source
        });
        let column = match position {
            Some(p) => &mut columns[p],
            None => {
                columns.push(PublishedColumn {
                    benchmark,
                    method: row.method.clone(),
                    label: row.label.clone(),
                    source: row.source.clone(),
                    values: BTreeMap::new(),
                    stated_mean: None,
                });
                columns.last_mut().expect("just pushed")
            }
        };
        match (row.object.as_str(), row.obj_id) {
            ("mean", None) => {
                if column.stated_mean.replace(row.value).is_some() {
                    return Err(fail(format!("a second mean for {}", row.method)));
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

/// The built-in published table.
pub fn built_in() -> Result<Vec<PublishedColumn>> {
    parse_published(Path::new(BUILT_IN_ADDS_NAME), BUILT_IN_ADDS)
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
                    method: c.method.clone(),
                    source: c.source.clone(),
                    stated,
                    recomputed,
                });
            }
            Some(_) => {}
            None => findings.push(Finding::MeanUnchecked {
                benchmark: c.benchmark,
                method: c.method.clone(),
                source: c.source.clone(),
                stated,
            }),
        }
    }
    for (i, a) in columns.iter().enumerate() {
        for b in &columns[i + 1..] {
            if a.benchmark != b.benchmark || a.method != b.method {
                continue;
            }
            for (id, &value) in &a.values {
                if let Some(&other) = b.values.get(id)
                    && (value - other).abs() > 1e-9
                {
                    findings.push(Finding::ValueMismatch {
                        benchmark: a.benchmark,
                        method: a.method.clone(),
                        obj_id: *id,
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
        let head = "table,method,label,source,obj_id,object,value\n";
        let err = |body: &str| {
            parse_published(Path::new("p.csv"), &format!("{head}{body}"))
                .unwrap_err()
                .to_string()
        };
        assert!(err("lm,A,A,s,1,ape,50\n").contains("line 2: table 'lm'"));
        assert!(err("linemod,A,A,s,3,bowl,50\n").contains("object 3 is not in the linemod table"));
        assert!(err("linemod,A,A,s,1,ape,150\n").contains("not a percentage"));
        assert!(err("linemod,A,A,s,1,ape,x\n").contains("line 2"));
        assert!(
            err("linemod,A,A,s,1,ape,5\nlinemod,A,A,s,1,ape,6\n")
                .contains("line 3: object 1 twice")
        );
    }
}
