//! Detection runs (the BOP'24 task) in a comparison: per-object average
//! precision tables, one column per run and error, in Markdown, CSV,
//! LaTeX and JSON, and a page section with each object's precision-recall
//! curves. A detection run is scored by another task than the ADD(-S)
//! tables' localization runs and published columns: where both are in a
//! report, each table says so.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use super::formats::latex_escape;
use super::html::esc;
use super::plots::{palette_css, precision_recall_plot};
use crate::dataset::linemod_object_name;
use crate::error::{Error, Result, read_file};
use crate::output::{FileSet, csv_text_cell};
use crate::run_dir::{DetectionSummary, SUMMARY_FILE, parse_detection_summary};

/// The errors of the table, in order: the summary's key and the column's
/// label.
const ERRORS: [(&str, &str); 3] = [("mssd", "MSSD"), ("mssd_mm", "MSSD mm"), ("mspd", "MSPD")];

/// The file stem of the detection tables.
pub const DETECTION_STEM: &str = "detection_ap";

/// A detection run of a comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectionRun {
    /// Its label.
    pub name: String,
    /// Its run directory.
    pub dir: PathBuf,
    /// Its `summary.json`.
    pub summary: DetectionSummary,
}

/// Reads the detection run `name` in `dir`.
pub fn read_detection_run(name: &str, dir: &Path) -> Result<DetectionRun> {
    let path = dir.join(SUMMARY_FILE);
    parse_detection_run(name, dir, &read_file(&path)?)
}

/// The detection run `name` in `dir` whose `summary.json` holds `bytes`.
pub fn parse_detection_run(name: &str, dir: &Path, bytes: &[u8]) -> Result<DetectionRun> {
    Ok(DetectionRun {
        name: name.to_string(),
        dir: dir.to_path_buf(),
        summary: parse_detection_summary(&dir.join(SUMMARY_FILE), bytes)?,
    })
}

/// The detection tables of `runs` (at least one), their files
/// (`detection_ap.{md,csv,tex,json}`) and the page's section; `beside` says
/// what else the report holds (ADD(-S) tables of localization runs or
/// published columns), which the tables then mark as another task.
pub fn detection_files(
    runs: &[DetectionRun],
    beside_localization: bool,
) -> Result<(FileSet, String)> {
    let first = runs
        .first()
        .ok_or_else(|| Error::Internal("detection tables of no run".into()))?;
    let dataset = &first.summary.dataset.kind;
    for run in runs {
        if &run.summary.dataset.kind != dataset {
            return Err(Error::Config(format!(
                "detection runs of different datasets: {} is of {}, {} of {}",
                first.name, dataset, run.name, run.summary.dataset.kind
            )));
        }
    }
    let table = ApTable::new(runs, beside_localization);
    let mut files = FileSet::new();
    files.add(format!("{DETECTION_STEM}.md"), table.markdown());
    files.add(format!("{DETECTION_STEM}.csv"), table.csv());
    files.add(format!("{DETECTION_STEM}.tex"), table.latex());
    files.add(format!("{DETECTION_STEM}.json"), table.json()?);
    Ok((files, table.html(runs)?))
}

/// The per-object AP table: rows of objects, a column per run and error.
struct ApTable<'a> {
    runs: &'a [DetectionRun],
    /// Objects with targets in any run, in order.
    objects: Vec<u32>,
    caption: String,
}

impl<'a> ApTable<'a> {
    fn new(runs: &'a [DetectionRun], beside_localization: bool) -> Self {
        let mut objects: Vec<u32> = (runs.iter())
            .flat_map(|r| r.summary.per_object_targets.iter())
            .filter(|(_, n)| **n > 0)
            .map(|(id, _)| *id)
            .collect();
        objects.sort_unstable();
        objects.dedup();
        let s = &runs[0].summary;
        let mut caption = format!(
            "BOP'24 6D detection on {}: average precision (%) per object (MSSD at 0.05 to 0.5 \
             of the diameter, MSSD at 2 to 20 mm, MSPD at 5 to 50 px; at most {} estimates per \
             image; ground truths under {} % visible ignored; images of {}). Task: detection, \
             scored by mean average precision.",
            s.dataset.kind,
            s.max_estimates_per_image,
            100.0 * s.visib_gt_min,
            s.targets_file
        );
        if beside_localization {
            caption.push_str(
                " Another task than the ADD(-S) tables of this report (localization, scored by \
                 recall): their numbers are not comparable with these.",
            );
        }
        ApTable {
            runs,
            objects,
            caption,
        }
    }

    /// The header cells after the object's.
    fn headers(&self) -> Vec<String> {
        (self.runs.iter())
            .flat_map(|r| {
                ERRORS
                    .iter()
                    .map(move |(_, label)| format!("{} {label}", r.name))
            })
            .collect()
    }

    /// The rows: label and cells (percent, one decimal; `–` without
    /// targets), the objects then the mAP row.
    fn rows(&self) -> Vec<(String, Vec<String>)> {
        let cell =
            |v: Option<f64>| v.map_or_else(|| "–".to_string(), |v| format!("{:.1}", 100.0 * v));
        let mut rows: Vec<(String, Vec<String>)> = (self.objects.iter())
            .map(|&id| {
                let cells = (self.runs.iter())
                    .flat_map(|r| {
                        ERRORS.iter().map(move |(key, _)| {
                            cell(
                                r.summary
                                    .detection
                                    .errors
                                    .get(*key)
                                    .and_then(|e| e.per_object.get(&id).map(|o| o.ap)),
                            )
                        })
                    })
                    .collect();
                (format!("{} ({id})", object_name(id)), cells)
            })
            .collect();
        let means = (self.runs.iter())
            .flat_map(|r| {
                ERRORS
                    .iter()
                    .map(move |(key, _)| cell(r.summary.detection.errors.get(*key).map(|e| e.map)))
            })
            .collect();
        rows.push(("mAP".to_string(), means));
        rows
    }

    fn markdown(&self) -> String {
        let mut out = format!("{}\n\n| Object |", self.caption);
        for h in self.headers() {
            let _ = write!(out, " {h} |");
        }
        out.push_str("\n|:--|");
        out.push_str(&"--:|".repeat(self.headers().len()));
        out.push('\n');
        for (label, cells) in self.rows() {
            let _ = writeln!(out, "| {label} | {} |", cells.join(" | "));
        }
        out.push('\n');
        for r in self.runs {
            let d = &r.summary.detection;
            let _ = writeln!(
                out,
                "- {}: bop24_mAP {:.4} (MSSD {:.4}, MSPD {:.4}), bop25_mAP_mm {:.4}; {} estimates, \
                 `{}`",
                r.name,
                d.bop24_map,
                d.bop24_map_mssd,
                d.bop24_map_mspd,
                d.bop25_map_mm,
                r.summary.estimates,
                r.summary.backend
            );
        }
        out
    }

    fn csv(&self) -> String {
        let mut out = String::from("object");
        for h in self.headers() {
            let _ = write!(out, ",{}", csv_text_cell(&h));
        }
        out.push('\n');
        for (label, cells) in self.rows() {
            let cells: Vec<String> = (cells.iter())
                .map(|c| if c == "–" { String::new() } else { c.clone() })
                .collect();
            let _ = writeln!(out, "{},{}", csv_text_cell(&label), cells.join(","));
        }
        out
    }

    fn latex(&self) -> String {
        let n = self.headers().len();
        let mut out = format!(
            "\\begin{{table}}\n\\centering\n\\caption{{{}}}\n\\begin{{tabular}}{{l{}}}\n\\hline\nObject",
            latex_escape(&self.caption),
            "r".repeat(n)
        );
        for h in self.headers() {
            let _ = write!(out, " & {}", latex_escape(&h));
        }
        out.push_str(" \\\\\n\\hline\n");
        let rows = self.rows();
        for (i, (label, cells)) in rows.iter().enumerate() {
            if i + 1 == rows.len() {
                out.push_str("\\hline\n");
            }
            let cells: Vec<String> = cells.iter().map(|c| latex_escape(c)).collect();
            let _ = writeln!(out, "{} & {} \\\\", latex_escape(label), cells.join(" & "));
        }
        out.push_str("\\hline\n\\end{tabular}\n\\end{table}\n");
        out
    }

    fn json(&self) -> Result<Vec<u8>> {
        let runs: Vec<serde_json::Value> = (self.runs.iter())
            .map(|r| {
                serde_json::json!({
                    "name": r.name,
                    "dir": r.dir,
                    "backend": r.summary.backend,
                    "targets_file": r.summary.targets_file,
                    "estimates": r.summary.estimates,
                    "detection": r.summary.detection,
                })
            })
            .collect();
        let value = serde_json::json!({
            "task": "detection",
            "caption": self.caption,
            "objects": self.objects,
            "runs": runs,
        });
        let mut bytes = serde_json::to_vec_pretty(&value)
            .map_err(|e| Error::Internal(format!("cannot serialize the detection table: {e}")))?;
        bytes.push(b'\n');
        Ok(bytes)
    }

    /// The page's section: the table, a legend and per object its MSSD
    /// and MSPD precision-recall curves (averaged over the thresholds).
    fn html(&self, runs: &[DetectionRun]) -> Result<String> {
        let mut out = format!(
            "<section id=\"{DETECTION_STEM}\">\n<h2>BOP'24 6D detection</h2>\n<p>{}</p>\n<table>\n<tr><th>Object</th>",
            esc(&self.caption)
        );
        for h in self.headers() {
            let _ = write!(out, "<th>{}</th>", esc(&h));
        }
        out.push_str("</tr>\n");
        for (label, cells) in self.rows() {
            let _ = write!(out, "<tr><td>{}</td>", esc(&label));
            for c in cells {
                let _ = write!(out, "<td>{}</td>", esc(&c));
            }
            out.push_str("</tr>\n");
        }
        out.push_str("</table>\n<h3>Precision against recall</h3>\n<p>At each recall, the interpolated precision averaged over the error's thresholds (the area under a line is the object's AP).</p>\n<p class=\"legend\">");
        for (i, r) in runs.iter().enumerate() {
            let _ = write!(
                out,
                "<span style=\"color:{}\">&#9632;</span> {} ",
                palette_css(i),
                esc(&r.name)
            );
        }
        out.push_str("</p>\n<div class=\"plots\">\n");
        for &id in &self.objects {
            for (key, label) in [ERRORS[0], ERRORS[2]] {
                let lines: Vec<(usize, &[f64])> = (runs.iter().enumerate())
                    .filter_map(|(i, r)| {
                        let o = r.summary.detection.errors.get(key)?.per_object.get(&id)?;
                        (!o.precision_at_recall.is_empty())
                            .then_some((i, o.precision_at_recall.as_slice()))
                    })
                    .collect();
                if lines.is_empty() {
                    continue;
                }
                let title = format!("{} ({id}), {label}", object_name(id));
                out.push_str("<figure>");
                out.push_str(&precision_recall_plot(&title, &lines)?);
                out.push_str("</figure>\n");
            }
        }
        out.push_str("</div>\n</section>\n");
        Ok(out)
    }
}

/// The object's LINEMOD name, else `object ID`.
fn object_name(id: u32) -> String {
    linemod_object_name(id).map_or_else(|| format!("object {id}"), str::to_string)
}
