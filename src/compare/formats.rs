//! The files of a comparison report, one [`ReportFormat`] per table format
//! (Markdown, CSV, LaTeX) and [`JsonReport`] for everything at once.

use std::fmt::Write;

use serde_json::{Value, json};

use super::{ColumnKind, Metric, Table, TableKind};
use crate::output::csv_text_cell;

/// A per-table file format.
pub trait ReportFormat: Sync {
    /// The file extension (`md`, `csv`, `tex`).
    fn extension(&self) -> &'static str;
    /// The file's content for one table.
    fn render(&self, table: &Table) -> String;
}

/// Markdown: the table, then intervals, paired tests, checks and sources.
pub struct MarkdownTable;
/// CSV: one row per object plus the means, misses and nothing else.
pub struct CsvTable;
/// LaTeX (booktabs), names escaped.
pub struct LatexTable;

/// The per-table formats written for each table.
pub const TABLE_FORMATS: &[&dyn ReportFormat] = &[&MarkdownTable, &CsvTable, &LatexTable];

/// The heading of a benchmark's table.
fn title(table: &Table) -> String {
    let bench = table.benchmark.title();
    let what = if table.metric.is_binary() {
        "accuracy"
    } else {
        "score"
    };
    match table.kind {
        TableKind::Comparison => format!("{bench}: {} {what} (%)", metric_label(table.metric)),
        TableKind::Ablation => format!(
            "Ablation, {bench}: {} {what} (%) of each variant",
            metric_label(table.metric)
        ),
    }
}

/// The table's caption after its title: whether every column was scored
/// under the first run's rules, and what marks the ones that were not.
pub fn caption(table: &Table) -> String {
    let Some(reference) = &table.reference else {
        return "Published columns only: no run to compare their protocols with.".to_string();
    };
    let marked = match (table.unlike_published, table.mixed_runs) {
        (false, false) => {
            return format!("Like for like: every column was scored under {reference}.");
        }
        (true, false) => "cells marked ‡ (published columns)",
        (false, true) => "runs marked †",
        (true, true) => "cells marked ‡ (published columns) and runs marked †",
    };
    format!(
        "Mixes protocols: {marked} were scored under other rules or targets than the first run \
         ({reference}); the notes name each difference."
    )
}

/// A metric as papers name it.
pub fn metric_label(m: Metric) -> &'static str {
    m.0.label()
}

fn cell(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{v:.1}"))
}

/// `(label, cells, bold flags)` of the object rows, the mean row, the
/// frame-weighted row and the miss row.
fn grid(table: &Table, mark_cells: bool) -> Vec<(String, Vec<String>, Vec<bool>)> {
    let is_best = |v: Option<f64>, best: Option<f64>| matches!((v, best), (Some(v), Some(b)) if format!("{v:.1}") == format!("{b:.1}"));
    // A published cell scored under other rules than the first run: ‡.
    let marks: Vec<bool> = table
        .columns
        .iter()
        .map(|c| {
            mark_cells
                && matches!(
                    &c.kind,
                    ColumnKind::Published {
                        unlike: Some(_),
                        ..
                    }
                )
        })
        .collect();
    let marked = |text: String, mark: &bool| {
        if *mark && text != "–" {
            format!("{text} ‡")
        } else {
            text
        }
    };
    let mut rows = Vec::new();
    for &id in &table.rows {
        let best = table.best(id);
        let values: Vec<Option<f64>> = table
            .columns
            .iter()
            .map(|c| c.values.get(&id).copied())
            .collect();
        rows.push((
            table.object_label(id),
            values
                .iter()
                .zip(&marks)
                .map(|(&v, m)| marked(cell(v), m))
                .collect(),
            values.iter().map(|&v| is_best(v, best)).collect(),
        ));
    }
    let best = table.best_mean();
    rows.push((
        "Mean over objects".to_string(),
        table
            .columns
            .iter()
            .zip(&marks)
            .map(|(c, m)| marked(cell(c.mean), m))
            .collect(),
        table
            .columns
            .iter()
            .map(|c| is_best(c.mean, best))
            .collect(),
    ));
    let run_field = |f: &dyn Fn(&ColumnKind) -> Option<String>| -> Vec<String> {
        table
            .columns
            .iter()
            .map(|c| f(&c.kind).unwrap_or_else(|| "–".to_string()))
            .collect()
    };
    let none = vec![false; table.columns.len()];
    let over_all_targets: Vec<Option<f64>> = table
        .columns
        .iter()
        .map(|c| match &c.kind {
            ColumnKind::Run { frame_weighted, .. } => Some(*frame_weighted),
            ColumnKind::Published { all_targets, .. } => *all_targets,
        })
        .collect();
    if over_all_targets.iter().all(Option::is_none) {
        return rows;
    }
    rows.push((
        "Mean over frames (weighted)".to_string(),
        over_all_targets
            .iter()
            .zip(&marks)
            .map(|(&v, m)| marked(cell(v), m))
            .collect(),
        none.clone(),
    ));
    if !table
        .columns
        .iter()
        .any(|c| matches!(c.kind, ColumnKind::Run { .. }))
    {
        return rows;
    }
    rows.push((
        "Missed / targets".to_string(),
        run_field(&|k| match k {
            ColumnKind::Run {
                missed, targets, ..
            } => Some(format!(
                "{} / {}",
                missed.values().sum::<u64>(),
                targets.values().sum::<u64>()
            )),
            ColumnKind::Published { .. } => None,
        }),
        none,
    ));
    rows
}

impl ReportFormat for MarkdownTable {
    fn extension(&self) -> &'static str {
        "md"
    }

    fn render(&self, table: &Table) -> String {
        let mut out = format!("# {}\n\n{}\n\n", title(table), caption(table));
        if table.metric.0.uses_symmetric_objects() {
            out.push_str("Objects marked * are symmetric (ADD-S). ");
        }
        out.push_str("Best per row in bold. Each run's miss rule is its protocol's (Sources).");
        if table.columns.iter().any(|c| {
            matches!(
                c.kind,
                ColumnKind::Published {
                    all_targets: Some(_),
                    ..
                }
            )
        }) {
            out.push_str(
                " A published column's value over frames is its source's over all targets \
                 (the ALL row of the YCB-Video papers).",
            );
        }
        out.push_str("\n\n");
        let heads: Vec<&str> = table.columns.iter().map(|c| c.label.as_str()).collect();
        let _ = writeln!(out, "| Object | {} |", heads.join(" | "));
        let _ = writeln!(out, "|:--|{}", "--:|".repeat(heads.len()));
        for (label, cells, bold) in grid(table, true) {
            let cells: Vec<String> = cells
                .iter()
                .zip(bold)
                .map(|(c, b)| if b { format!("**{c}**") } else { c.clone() })
                .collect();
            let _ = writeln!(out, "| {label} | {} |", cells.join(" | "));
        }
        let runs: Vec<_> = table
            .columns
            .iter()
            .filter_map(|c| match &c.kind {
                ColumnKind::Run { intervals, .. } => Some((c, intervals)),
                ColumnKind::Published { .. } => None,
            })
            .collect();
        if !runs.is_empty() {
            let _ = writeln!(out, "\n## 95 % bootstrap intervals\n");
            let heads: Vec<String> = runs.iter().map(|(c, _)| c.label.clone()).collect();
            object_rows(&mut out, table, &heads, |id, j| {
                runs[j].1.get(&id).map_or_else(
                    || "–".to_string(),
                    |i| format!("{:.1}–{:.1}", i.low, i.high),
                )
            });
        }
        if !table.pairs.is_empty() {
            let _ = writeln!(out, "\n## Paired tests (exact McNemar, two-sided)\n");
            let _ = writeln!(
                out,
                "Each cell: targets only the first run gets right / only the second, and the p-value.\n"
            );
            let heads: Vec<String> = table
                .pairs
                .iter()
                .map(|p| format!("{} vs {}", p.first, p.second))
                .collect();
            object_rows(&mut out, table, &heads, |id, j| {
                table.pairs[j].per_object.get(&id).map_or_else(
                    || "–".to_string(),
                    |t| {
                        format!(
                            "{} / {}, {}",
                            t.only_first,
                            t.only_second,
                            p_text(t.p_value)
                        )
                    },
                )
            });
        }
        out.push_str(&super::visibility::markdown_section(table));
        if !table.findings.is_empty() {
            let _ = writeln!(out, "\n## Checks of the published numbers\n");
            for f in &table.findings {
                let _ = writeln!(out, "- {}", f.describe());
            }
        }
        if !table.notes.is_empty() {
            let _ = writeln!(out, "\n## Notes\n");
            for n in &table.notes {
                let _ = writeln!(out, "- {n}");
            }
        }
        let _ = writeln!(out, "\n## Sources\n");
        for c in &table.columns {
            let source = match &c.kind {
                ColumnKind::Published {
                    source, protocol, ..
                } => format!("{source}; {protocol}"),
                ColumnKind::Run { dir, protocol, .. } => format!("{dir}, protocol {protocol}"),
            };
            let _ = writeln!(out, "- {}: {source}", c.label);
        }
        out
    }
}

/// A Markdown table with one row per object of `table` and the columns
/// `heads`; `cell(obj_id, column)` gives each cell.
fn object_rows(
    out: &mut String,
    table: &Table,
    heads: &[String],
    cell: impl Fn(u32, usize) -> String,
) {
    let _ = writeln!(out, "| Object | {} |", heads.join(" | "));
    let _ = writeln!(out, "|:--|{}", "--:|".repeat(heads.len()));
    for &id in &table.rows {
        let cells: Vec<String> = (0..heads.len()).map(|j| cell(id, j)).collect();
        let _ = writeln!(
            out,
            "| {} | {} |",
            table.object_label(id),
            cells.join(" | ")
        );
    }
}

/// A p-value as printed: three decimals, or `p < 0.001`.
fn p_text(p: f64) -> String {
    if p < 0.001 {
        "p < 0.001".to_string()
    } else {
        format!("p = {p:.3}")
    }
}

impl ReportFormat for CsvTable {
    fn extension(&self) -> &'static str {
        "csv"
    }

    fn render(&self, table: &Table) -> String {
        let mut out = String::from("object");
        for c in &table.columns {
            out.push(',');
            out.push_str(&csv_text_cell(&c.label));
        }
        out.push('\n');
        for (label, cells, _) in grid(table, false) {
            out.push_str(&csv_text_cell(&label));
            for c in cells {
                out.push(',');
                out.push_str(&csv_text_cell(if c == "–" { "" } else { &c }));
            }
            out.push('\n');
        }
        out.push_str("Protocol and targets");
        for c in &table.columns {
            let rules = match &c.kind {
                ColumnKind::Published { protocol, .. } | ColumnKind::Run { protocol, .. } => {
                    protocol
                }
            };
            out.push(',');
            out.push_str(&csv_text_cell(rules));
        }
        out.push('\n');
        let _ = writeln!(out, "Caption,{}", csv_text_cell(&caption(table)));
        out
    }
}

/// Escapes LaTeX's special characters.
pub fn latex_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '\\' => out.push_str("\\textbackslash{}"),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(ch);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            '–' => out.push_str("--"),
            '†' => out.push_str("\\textdagger{}"),
            '‡' => out.push_str("\\textdaggerdbl{}"),
            _ => out.push(ch),
        }
    }
    out
}

impl ReportFormat for LatexTable {
    fn extension(&self) -> &'static str {
        "tex"
    }

    fn render(&self, table: &Table) -> String {
        let n = table.columns.len();
        let mut out =
            String::from("% Needs \\usepackage{booktabs}.\n\\begin{table}\n\\centering\n");
        let _ = writeln!(
            out,
            "\\caption{{{}. {}}}",
            latex_escape(&title(table)),
            latex_escape(&caption(table))
        );
        let _ = writeln!(out, "\\begin{{tabular}}{{l{}}}\n\\toprule", "r".repeat(n));
        let heads: Vec<String> = table
            .columns
            .iter()
            .map(|c| latex_escape(&c.label))
            .collect();
        let _ = writeln!(out, "Object & {} \\\\\n\\midrule", heads.join(" & "));
        let rows = grid(table, true);
        let objects = table.rows.len();
        for (i, (label, cells, bold)) in rows.into_iter().enumerate() {
            if i == objects {
                out.push_str("\\midrule\n");
            }
            let cells: Vec<String> = cells
                .iter()
                .zip(bold)
                .map(|(c, b)| {
                    let c = latex_escape(c);
                    if b { format!("\\textbf{{{c}}}") } else { c }
                })
                .collect();
            let _ = writeln!(out, "{} & {} \\\\", latex_escape(&label), cells.join(" & "));
        }
        out.push_str("\\bottomrule\n\\end{tabular}\n\\end{table}\n");
        out
    }
}

/// `report.json`: every table with its columns, intervals, tests, checks.
pub struct JsonReport;

impl JsonReport {
    /// The report as pretty JSON.
    pub fn render(&self, tables: &[Table]) -> String {
        let tables: Vec<Value> = tables
            .iter()
            .map(|t| {
                let columns: Vec<Value> = t
                    .columns
                    .iter()
                    .map(|c| {
                        let mut v = json!({
                            "label": c.label,
                            "values": c.values,
                            "mean": c.mean,
                        });
                        match &c.kind {
                            ColumnKind::Published {
                                source,
                                protocol,
                                all_targets,
                                unlike,
                            } => {
                                v["kind"] = json!("published");
                                v["source"] = json!(source);
                                v["protocol"] = json!(protocol);
                                v["all_targets"] = json!(all_targets);
                                v["like_for_like"] = json!(unlike.is_none());
                                v["unlike"] = json!(unlike);
                            }
                            ColumnKind::Run {
                                dir,
                                protocol,
                                targets,
                                missed,
                                frame_weighted,
                                intervals,
                                mixed,
                                curve,
                                visibility,
                                ..
                            } => {
                                v["kind"] = json!("run");
                                v["dir"] = json!(dir);
                                v["protocol"] = json!(protocol);
                                v["targets"] = json!(targets);
                                v["missed"] = json!(missed);
                                v["frame_weighted"] = json!(frame_weighted);
                                v["intervals_95"] = json!(
                                    intervals
                                        .iter()
                                        .map(|(k, i)| (k.to_string(), [i.low, i.high]))
                                        .collect::<std::collections::BTreeMap<_, _>>()
                                );
                                v["mixed"] = json!(mixed);
                                v["curve"] = json!(curve.as_ref().map(|c| json!({
                                    "thresholds": c.thresholds,
                                    "per_object": c.per_object,
                                })));
                                v["visibility"] = json!(visibility.as_ref().map(|b| {
                                    let bins = |row: &[super::visibility::Bin]| -> Vec<Value> {
                                        row.iter()
                                            .map(|bin| json!({"targets": bin.targets, "sums": bin.sums}))
                                            .collect()
                                    };
                                    json!({
                                        "criteria": b.criteria,
                                        "bins": super::visibility::VISIBILITY_BINS,
                                        "per_object": b.per_object.iter().map(|(k, row)| (k.to_string(), json!(bins(row)))).collect::<serde_json::Map<_, _>>(),
                                        "overall": bins(&b.overall),
                                        "unknown": b.unknown,
                                    })
                                }));
                            }
                        }
                        v
                    })
                    .collect();
                json!({
                    "kind": match t.kind {
                        TableKind::Comparison => "comparison",
                        TableKind::Ablation => "ablation",
                    },
                    "file": t.file_stem(),
                    "benchmark": t.benchmark.name(),
                    "caption": caption(t),
                    "mixes_protocols": t.unlike_published || t.mixed_runs,
                    "metric": t.metric.name(),
                    "rows": t.rows,
                    "symmetric": t.symmetric,
                    "columns": columns,
                    "paired_tests": t.pairs.iter().map(|p| json!({
                        "first": p.first,
                        "second": p.second,
                        "per_object": p.per_object.iter().map(|(k, x)| (k.to_string(), json!({
                            "only_first": x.only_first,
                            "only_second": x.only_second,
                            "p_value": x.p_value,
                        }))).collect::<serde_json::Map<_, _>>(),
                    })).collect::<Vec<_>>(),
                    "published_checks": t.findings.iter().map(|f| f.describe()).collect::<Vec<_>>(),
                    "notes": t.notes,
                })
            })
            .collect();
        let mut text = serde_json::to_string_pretty(&json!({
            "tool": format!("posebench {}", env!("CARGO_PKG_VERSION")),
            "tables": tables,
        }))
        .unwrap_or_default();
        text.push('\n');
        text
    }
}

#[cfg(test)]
mod tests {
    use super::latex_escape;

    #[test]
    fn latex_special_characters_are_escaped() {
        assert_eq!(
            latex_escape("A_1 & 50% #2 {x} ~ ^ \\ † –"),
            "A\\_1 \\& 50\\% \\#2 \\{x\\} \\textasciitilde{} \\textasciicircum{} \\textbackslash{} \\textdagger{} --"
        );
    }
}
