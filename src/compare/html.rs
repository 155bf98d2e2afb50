//! `index.html`: one self-contained page (inline CSS and SVG, no scripts,
//! nothing fetched) with both tables, their intervals, paired tests and
//! checks, and the plots.

use std::fmt::Write;

use super::formats::{TABLE_FORMATS, metric_label};
use super::plots::{Colours, bar_plot, mean_only, threshold_plot};
use super::{Column, ColumnKind, Table};
use crate::error::Result;

/// Escapes text for HTML.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A Markdown table (`| a | b |` lines) as an HTML table; `**x**` is bold.
fn markdown_table(lines: &[&str]) -> String {
    let mut out = String::from("<table>\n");
    for (i, line) in lines.iter().enumerate() {
        if i == 1 {
            continue; // the alignment row
        }
        let cells: Vec<&str> = line
            .trim()
            .trim_matches('|')
            .split('|')
            .map(str::trim)
            .collect();
        let tag = if i == 0 { "th" } else { "td" };
        out.push_str("<tr>");
        for c in cells {
            let text = match c.strip_prefix("**").and_then(|c| c.strip_suffix("**")) {
                Some(bold) => format!("<b>{}</b>", esc(bold)),
                None => esc(c),
            };
            let _ = write!(out, "<{tag}>{text}</{tag}>");
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</table>\n");
    out
}

/// The Markdown report of a table as HTML: headings, tables, lists.
fn markdown_to_html(markdown: &str) -> String {
    let lines: Vec<&str> = markdown.lines().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        if line.starts_with('|') {
            let start = i;
            while i < lines.len() && lines[i].starts_with('|') {
                i += 1;
            }
            out.push_str(&markdown_table(&lines[start..i]));
            continue;
        }
        if let Some(h) = line.strip_prefix("## ") {
            let _ = writeln!(out, "<h3>{}</h3>", esc(h));
        } else if let Some(h) = line.strip_prefix("# ") {
            let _ = writeln!(out, "<h2>{}</h2>", esc(h));
        } else if let Some(item) = line.strip_prefix("- ") {
            let _ = writeln!(out, "<p class=\"item\">{}</p>", esc(item));
        } else if !line.is_empty() {
            let _ = writeln!(out, "<p>{}</p>", esc(line));
        }
        i += 1;
    }
    out
}

/// A legend of `columns`, outside the plots: each method's colour square
/// (a line for a run with a curve, when `lines`), and "mean only" for a
/// column that states only its mean.
fn legend<'a>(columns: impl Iterator<Item = &'a Column>, colours: &Colours) -> String {
    let mut out = String::from("<p class=\"legend\">");
    for c in columns {
        let mark = if mean_only(c) { " (mean only)" } else { "" };
        let _ = write!(
            out,
            "<span><i style=\"background:{}\"></i>{}{mark}</span> ",
            colours.css(c),
            esc(&c.label)
        );
    }
    out.push_str("</p>\n");
    out
}

/// The report page.
pub struct HtmlReport;

impl HtmlReport {
    /// Renders the page for `tables`.
    pub fn render(&self, tables: &[Table]) -> Result<String> {
        let mut out = String::from(
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>posebench comparison</title>\n<style>\n\
             body { font-family: sans-serif; margin: 2em; color: #222; }\n\
             table { border-collapse: collapse; margin: 1em 0; }\n\
             th, td { border-bottom: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }\n\
             th:first-child, td:first-child { text-align: left; }\n\
             .plots { display: flex; flex-wrap: wrap; gap: 0.5em; }\n\
             p.item::before { content: \"\\2022  \"; }\n\
             .legend { font-size: 1.05em; }\n\
             .legend span { margin-right: 1em; white-space: nowrap; }\n\
             figure { margin: 0; }\n\
             figcaption { font-size: 0.9em; color: #444; max-width: 380px; }\n\
             .legend i { display: inline-block; width: 0.8em; height: 0.8em; margin-right: 0.3em; }\n\
             </style>\n</head>\n<body>\n<h1>posebench comparison</h1>\n",
        );
        let colours = Colours::of(tables);
        let markdown = TABLE_FORMATS
            .iter()
            .find(|f| f.extension() == "md")
            .copied();
        for table in tables {
            let _ = writeln!(out, "<section id=\"{}\">", table.file_stem());
            if let Some(md) = markdown {
                out.push_str(&markdown_to_html(&md.render(table)));
            }
            let _ = writeln!(
                out,
                "<h3>Per-object {}</h3>",
                esc(metric_label(table.metric))
            );
            out.push_str(&legend(table.columns.iter(), &colours));
            out.push_str("<div class=\"plots\">\n");
            out.push_str(&bar_plot(table, &colours)?);
            out.push_str("</div>\n");
            let has_curves = table
                .columns
                .iter()
                .any(|c| matches!(c.kind, ColumnKind::Run { curve: Some(_), .. }));
            if has_curves {
                out.push_str("<h3>ADD(-S) accuracy against the threshold</h3>\n<p>Lines: runs (a later line is narrower, so a line on another leaves it visible); dots: published values at 0.1 x diameter.</p>\n");
                out.push_str(&legend(
                    table.columns.iter().filter(|c| !mean_only(c)),
                    &colours,
                ));
                out.push_str("<div class=\"plots\">\n");
                for &id in &table.rows {
                    if let Some(plot) = threshold_plot(table, id, &colours)? {
                        out.push_str("<figure>");
                        out.push_str(&plot.svg);
                        if !plot.coinciding.is_empty() {
                            let _ = write!(
                                out,
                                "<figcaption>{}: {}.</figcaption>",
                                esc(&table.object_label(id)),
                                esc(&plot.coinciding.join("; "))
                            );
                        }
                        out.push_str("</figure>\n");
                    }
                }
                out.push_str("</div>\n");
            }
            out.push_str("</section>\n");
        }
        out.push_str("</body>\n</html>\n");
        Ok(out)
    }
}
