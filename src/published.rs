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
use crate::protocol::PROTOCOLS;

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
    protocol: String,
    targets: String,
    protocol_basis: String,
}

/// The target sets a published column may name.
const PUBLISHED_TARGET_SETS: &[&str] = &["bop19", "classic", "all"];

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
        let benchmark = Benchmark::parse(&row.table)
            .ok_or_else(|| fail(format!("table '{}' is not linemod or occlusion", row.table)))?;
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
        let head =
            "table,method,label,source,obj_id,object,value,protocol,targets,protocol_basis\n";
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
    }
}
