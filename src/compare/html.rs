//! `index.html`: one self-contained page (inline CSS and SVG, no scripts,
//! nothing fetched) with both tables, their intervals, paired tests and
//! checks, and the plots.

use std::fmt::Write;

use super::formats::{TABLE_FORMATS, metric_label};
use super::plots::{
    Colours, HISTOGRAM_BIN, HISTOGRAM_MAX, bar_plot, histogram_plot, mean_only, threshold_plot,
    visibility_plot,
};
use super::visibility::{VISIBILITY_CRITERIA, criterion_label, markdown_section, runs_with_bins};
use super::{Column, ColumnKind, Table};
use crate::error::Result;
use crate::visualize::gallery::Gallery;

/// The folder of the SVG files beside the page.
pub const PLOTS_FOLDER: &str = "plots";

/// A page and the files it links to: each plot as an SVG file too (for a
/// paper), under [`PLOTS_FOLDER`].
pub struct Page {
    /// The HTML.
    pub html: String,
    /// `(path relative to the page, SVG)`.
    pub svg_files: Vec<(String, String)>,
}

impl Page {
    /// Adds `section` (HTML) at the end of the page's body.
    pub fn add_section(&mut self, section: &str) {
        let end = self.html.rfind("</body>").unwrap_or(self.html.len());
        self.html.insert_str(end, section);
    }
}

/// A figure of the page: the plot inline, a link to its SVG file, and its
/// file recorded in `files`.
fn figure(
    out: &mut String,
    files: &mut Vec<(String, String)>,
    name: &str,
    svg: String,
    caption: &str,
) {
    let path = format!("{PLOTS_FOLDER}/{name}.svg");
    let _ = writeln!(
        out,
        "<figure>{svg}<figcaption>{} <a href=\"{path}\">SVG</a></figcaption></figure>",
        esc(caption)
    );
    files.push((path, svg));
}

/// The section of accuracy against the visible fraction: all objects under
/// each tallied criterion, then ADD(-S) per object; with `counts`, the
/// tables of each bin's targets after them (a page without the Markdown
/// report, which has them).
fn visibility_section(
    out: &mut String,
    files: &mut Vec<(String, String)>,
    table: &Table,
    colours: &Colours,
    counts: bool,
) -> Result<()> {
    let runs = runs_with_bins(table);
    if runs.is_empty() {
        return Ok(());
    }
    let _ = writeln!(
        out,
        "<section class=\"visibility\"><h3>Accuracy against the visible fraction</h3>\n<p>Targets in bins of 0.1 of their visible fraction (BOP's <code>visib_fract</code>); each marker is a bin's value at its middle; the ADD(-S) tables give each bin's targets.</p>"
    );
    out.push_str("<div class=\"plots\">\n");
    let stem = table.file_stem();
    for criterion in VISIBILITY_CRITERIA {
        if let Some(svg) = visibility_plot(table, None, criterion, colours)? {
            let caption = format!(
                "{} against the visible fraction, all objects.",
                criterion_label(criterion)
            );
            figure(
                out,
                files,
                &format!("{stem}_visibility_{criterion}_all"),
                svg,
                &caption,
            );
        }
    }
    for &id in &table.rows {
        if let Some(svg) = visibility_plot(table, Some(id), "ad", colours)? {
            let caption = format!(
                "ADD(-S) accuracy against the visible fraction, {}.",
                table.object_label(id)
            );
            figure(
                out,
                files,
                &format!("{stem}_visibility_ad_{id}"),
                svg,
                &caption,
            );
        }
    }
    out.push_str("</div>\n");
    if counts {
        out.push_str(&markdown_to_html(&markdown_section(table)));
    }
    out.push_str("</section>\n");
    Ok(())
}

/// The section of error histograms, one per object.
fn histogram_section(
    out: &mut String,
    files: &mut Vec<(String, String)>,
    table: &Table,
    colours: &Colours,
) -> Result<()> {
    let mut plots = String::new();
    let stem = table.file_stem();
    for &id in &table.rows {
        if let Some(svg) = histogram_plot(table, id, colours)? {
            let caption = format!(
                "ADD(-S) / diameter of the targets of {}.",
                table.object_label(id)
            );
            figure(
                &mut plots,
                files,
                &format!("{stem}_errors_{id}"),
                svg,
                &caption,
            );
        }
    }
    if plots.is_empty() {
        return Ok(());
    }
    let _ = writeln!(
        out,
        "<section class=\"histograms\"><h3>Error distributions: ADD(-S) / diameter</h3>\n<p>Each target's ADD(-S) error over the object's diameter, in bins of {HISTOGRAM_BIN}; the dashed line is the 0.1 threshold; the legend counts the targets over {HISTOGRAM_MAX} or without an estimate.</p>\n<div class=\"plots\">\n{plots}</div></section>"
    );
    Ok(())
}

/// A gallery: per object, its drawn targets as thumbnails that open the
/// full-size pictures.
fn gallery_section(out: &mut String, gallery: &Gallery) {
    let _ = writeln!(
        out,
        "<section class=\"gallery\"><h3>Gallery: {}</h3>\n<p>The model at the estimated pose over the image (blue, with its contour) and the ground truth's contour (vermillion). Click a picture for its full size.</p>",
        esc(&gallery.run)
    );
    if let Some(skipped) = gallery.skipped_text() {
        let _ = writeln!(out, "<p class=\"note\">{}.</p>", esc(&skipped));
    }
    if gallery.is_empty() {
        out.push_str("<p class=\"note\">Nothing drawn: none of the run's targets is in an image with RGB.</p>\n");
    }
    for (id, items) in &gallery.items {
        let name = items
            .first()
            .map_or_else(String::new, |i| i.object_name.clone());
        let _ = writeln!(
            out,
            "<h4>{} (object {id})</h4>\n<div class=\"thumbs\">",
            esc(&name)
        );
        for item in items {
            let _ = writeln!(
                out,
                "<figure><a href=\"{}\"><img src=\"{}\" width=\"160\" height=\"160\" alt=\"{}\"></a><figcaption>{}</figcaption></figure>",
                esc(&item.picture),
                esc(&item.thumbnail),
                esc(&format!("{name}, {}", item.describe())),
                esc(&item.describe())
            );
        }
        out.push_str("</div>\n");
    }
    out.push_str("</section>\n");
}

/// Escapes text for HTML.
pub(super) fn esc(s: &str) -> String {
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
        if let Some(h) = line.strip_prefix("### ") {
            let _ = writeln!(out, "<h4>{}</h4>", esc(h));
        } else if let Some(h) = line.strip_prefix("## ") {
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

/// The page's style sheet.
const STYLE: &str = "\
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
             .thumbs { display: flex; flex-wrap: wrap; gap: 0.6em; }\n\
             .thumbs figcaption { max-width: 160px; font-size: 0.8em; }\n\
             p.note { color: #555; }\n";

/// The page's head and the opening of its body, titled `title`.
fn page_head(title: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>\n{STYLE}</style>\n</head>\n<body>\n<h1>{}</h1>\n",
        esc(title),
        esc(title)
    )
}

/// The report page.
pub struct HtmlReport;

impl HtmlReport {
    /// Renders the page for `tables` (without galleries or SVG files).
    pub fn render(&self, tables: &[Table]) -> Result<String> {
        Ok(self.render_page(tables, &[])?.html)
    }

    /// Renders the page for `tables` with the galleries of their runs
    /// (matched by label), and the SVG files of its plots.
    pub fn render_page(&self, tables: &[Table], galleries: &[Gallery]) -> Result<Page> {
        let mut out = page_head("posebench comparison");
        let mut svg_files = Vec::new();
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
            visibility_section(&mut out, &mut svg_files, table, &colours, false)?;
            histogram_section(&mut out, &mut svg_files, table, &colours)?;
            for column in &table.columns {
                if let Some(g) = galleries
                    .iter()
                    .find(|g| column.label.trim_end_matches(" †") == g.run)
                {
                    gallery_section(&mut out, g);
                }
            }
            out.push_str("</section>\n");
        }
        out.push_str("</body>\n</html>\n");
        Ok(Page {
            html: out,
            svg_files,
        })
    }

    /// The page of one run (`visualize`): its drawn targets, its accuracy
    /// against the visible fraction and its error histograms; `table` is
    /// the run's table (an ablation of it alone).
    pub fn run_page(&self, table: &Table, gallery: &Gallery) -> Result<Page> {
        let mut out = page_head(&format!("posebench: {}", gallery.run));
        let mut svg_files = Vec::new();
        let colours = Colours::of(std::slice::from_ref(table));
        if let Some(reference) = &table.reference {
            let _ = writeln!(out, "<p>Protocol: {}.</p>", esc(reference));
        }
        gallery_section(&mut out, gallery);
        visibility_section(&mut out, &mut svg_files, table, &colours, true)?;
        histogram_section(&mut out, &mut svg_files, table, &colours)?;
        out.push_str("</body>\n</html>\n");
        Ok(Page {
            html: out,
            svg_files,
        })
    }
}
