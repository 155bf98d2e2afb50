//! SVG plots of a comparison table (plotters' SVG backend, text as SVG
//! `<text>`, no fonts needed): ADD(-S) accuracy against the threshold per
//! object, and per-object bars with the means.
//!
//! Every chart of a report colours a method the same ([`Colours`], a
//! colour-blind-safe palette assigned in the order methods first appear);
//! the legends are the page's, outside the data area.

use std::collections::BTreeMap;
use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::{Column, ColumnKind, Table};
use crate::error::{Error, Result};

/// Okabe and Ito's colour-blind-safe palette (black last), then Paul Tol's
/// muted scheme for reports with more methods.
const PALETTE: [RGBColor; 16] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(213, 94, 0),
    RGBColor(86, 180, 233),
    RGBColor(204, 121, 167),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
    RGBColor(51, 34, 136),
    RGBColor(136, 204, 238),
    RGBColor(68, 170, 153),
    RGBColor(17, 119, 51),
    RGBColor(153, 153, 51),
    RGBColor(221, 204, 119),
    RGBColor(204, 102, 119),
    RGBColor(136, 34, 85),
];

/// Font size asked for the plots' captions (plotters' SVG text comes out at
/// about 0.8 of the size asked: about 18 px).
const CAPTION_PX: u32 = 22;
/// Font size asked for tick labels and axis descriptions (about 14 px drawn).
const LABEL_PX: u32 = 17;

/// Points of a line plot.
type Line = Vec<(f64, f64)>;

/// One colour per method across every chart of a report: a method (a
/// column label without its ‡ or † mark) keeps the colour of its first
/// appearance in the tables.
pub struct Colours(BTreeMap<String, usize>);

impl Colours {
    /// The colours of the methods of `tables`, in the order they first appear.
    pub fn of(tables: &[Table]) -> Self {
        let mut map = BTreeMap::new();
        for c in tables.iter().flat_map(|t| &t.columns) {
            let next = map.len();
            map.entry(method_of(c)).or_insert(next);
        }
        Colours(map)
    }

    fn colour(&self, column: &Column) -> RGBColor {
        let i = self.0.get(&method_of(column)).copied().unwrap_or(0);
        PALETTE[i % PALETTE.len()]
    }

    /// The colour of a column as CSS (`#rrggbb`), for the page's legends.
    pub fn css(&self, column: &Column) -> String {
        let RGBColor(r, g, b) = self.colour(column);
        format!("#{r:02x}{g:02x}{b:02x}")
    }
}

/// The method a column shows: its label without the marks of the table.
fn method_of(column: &Column) -> String {
    column
        .label
        .trim_end_matches(" ‡")
        .trim_end_matches(" †")
        .to_string()
}

/// Whether a column has a mean but no per-object values (a source that
/// states only the mean).
pub fn mean_only(column: &Column) -> bool {
    column.values.is_empty() && column.mean.is_some()
}

fn plot_error<E: std::fmt::Debug>(e: E) -> Error {
    Error::Config(format!("drawing a plot: {e:?}"))
}

/// A chart of the line plots: f64 on both axes, drawn as SVG.
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The axes of a line plot.
struct Axes<'a> {
    x: Range<f64>,
    y: Range<f64>,
    x_desc: &'a str,
    y_desc: &'a str,
    /// Ticks along x.
    x_labels: usize,
    /// Decimals of the y ticks.
    y_decimals: usize,
}

/// A white chart on `root` titled `title`, its axes drawn and labelled.
fn line_chart<'a, 'b: 'a>(
    root: &'a DrawingArea<SVGBackend<'b>, Shift>,
    title: &str,
    axes: &Axes<'_>,
) -> Result<Chart<'a, 'b>> {
    root.fill(&WHITE).map_err(plot_error)?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", CAPTION_PX))
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(axes.x.clone(), axes.y.clone())
        .map_err(plot_error)?;
    let decimals = axes.y_decimals;
    chart
        .configure_mesh()
        .x_desc(axes.x_desc)
        .y_desc(axes.y_desc)
        .y_label_formatter(&|v| format!("{v:.decimals$}"))
        .label_style(("sans-serif", LABEL_PX))
        .axis_desc_style(("sans-serif", LABEL_PX))
        .x_labels(axes.x_labels)
        .y_labels(6)
        .draw()
        .map_err(plot_error)?;
    Ok(chart)
}

/// A threshold plot of one object and what the page says under it.
pub struct ThresholdPlot {
    /// The SVG.
    pub svg: String,
    /// The runs whose lines lie on each other, in words (empty when none do).
    pub coinciding: Vec<String>,
}

/// Accuracy against the threshold (0 to 0.2 x diameter) for one object:
/// one line per run with a curve, one marker at 0.1 per published value.
/// A line drawn later is narrower, so one that lies on an earlier one
/// leaves it visible around it; the plot names such runs. `None` when no
/// column has anything to draw for it.
pub fn threshold_plot(
    table: &Table,
    obj_id: u32,
    colours: &Colours,
) -> Result<Option<ThresholdPlot>> {
    let curves: Vec<(&Column, Line)> = table
        .columns
        .iter()
        .filter_map(|c| match &c.kind {
            ColumnKind::Run {
                curve: Some(curve), ..
            } => curve.per_object.get(&obj_id).map(|v| {
                let line = curve
                    .thresholds
                    .iter()
                    .copied()
                    .zip(v.iter().copied())
                    .collect();
                (c, line)
            }),
            _ => None,
        })
        .collect();
    let points: Vec<(&Column, f64)> = table
        .columns
        .iter()
        .filter(|c| matches!(c.kind, ColumnKind::Published { .. }))
        .filter_map(|c| c.values.get(&obj_id).map(|&v| (c, v)))
        .collect();
    if curves.is_empty() && points.is_empty() {
        return Ok(None);
    }
    let mut coinciding = Vec::new();
    for (i, (a, la)) in curves.iter().enumerate() {
        for (b, lb) in &curves[i + 1..] {
            if la.len() == lb.len() && la.iter().zip(lb).all(|(p, q)| (p.1 - q.1).abs() < 1e-9) {
                coinciding.push(format!(
                    "the lines of {} and {} coincide",
                    method_of(a),
                    method_of(b)
                ));
            }
        }
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (380, 280)).into_drawing_area();
        let axes = Axes {
            x: 0.0..0.2,
            y: 0.0..100.0,
            x_desc: "threshold (x diameter)",
            y_desc: "accuracy (%)",
            x_labels: 5,
            y_decimals: 0,
        };
        let mut chart = line_chart(&root, &table.object_label(obj_id), &axes)?;
        let lines: Vec<(RGBColor, &Line)> = (curves.iter())
            .map(|(column, line)| (colours.colour(column), line))
            .collect();
        draw_narrowing_lines(&mut chart, &lines)?;
        for (column, v) in &points {
            let c = colours.colour(column);
            chart
                .draw_series(std::iter::once(Circle::new((0.1, *v), 5, c.filled())))
                .map_err(plot_error)?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(Some(ThresholdPlot { svg, coinciding }))
}

/// Per-object bars and the means: one group per object and a last group of
/// the means (where a column that states only its mean shows), one bar per
/// column, coloured as [`Colours`] (the legend is the page's).
pub fn bar_plot(table: &Table, colours: &Colours) -> Result<String> {
    let n_cols = table.columns.len().max(1);
    let mut labels: Vec<String> = table
        .rows
        .iter()
        .map(|&id| table.object_label(id))
        .collect();
    labels.push("mean".to_string());
    let n_groups = labels.len();
    let mut svg = String::new();
    {
        let width = (140 + 28 * n_groups * n_cols.min(10)).clamp(560, 1500) as u32;
        let root = SVGBackend::with_string(&mut svg, (width, 340)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Per-object accuracy and the mean (%)",
                ("sans-serif", CAPTION_PX),
            )
            .margin(10)
            .x_label_area_size(44)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..n_groups as f64, 0.0..100.0)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            // Ticks every 0.5: the group's name under its middle.
            .x_labels(2 * n_groups + 1)
            .x_label_formatter(&|x| {
                let i = x.floor();
                if (x - i - 0.5).abs() < 1e-6 {
                    labels.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .label_style(("sans-serif", LABEL_PX))
            .axis_desc_style(("sans-serif", LABEL_PX))
            .y_desc("accuracy (%)")
            .y_labels(6)
            .draw()
            .map_err(plot_error)?;
        let bar = 0.8 / n_cols as f64;
        for (j, column) in table.columns.iter().enumerate() {
            let c = colours.colour(column);
            let values = table
                .rows
                .iter()
                .map(|id| column.values.get(id).copied())
                .chain(std::iter::once(column.mean));
            let bars = values.enumerate().filter_map(|(i, v)| {
                v.map(|v| {
                    let x0 = i as f64 + 0.1 + j as f64 * bar;
                    Rectangle::new([(x0, 0.0), (x0 + bar, v)], c.filled())
                })
            });
            chart.draw_series(bars).map_err(plot_error)?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// Draws the line of the `k`-th run of a chart with its markers and its
/// entry in the chart's own legend: a solid or dashed line and one of four
/// marker shapes, so that the runs stay apart in grey and for colour-blind
/// readers, in the method's colour.
fn marked_line<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    points: &[(f64, f64)],
    colour: RGBColor,
    k: usize,
    label: &str,
) -> Result<()> {
    let line = colour.stroke_width(2);
    if k.is_multiple_of(2) {
        chart
            .draw_series(LineSeries::new(points.iter().copied(), line))
            .map_err(plot_error)?;
    } else {
        chart
            .draw_series(DashedLineSeries::new(points.iter().copied(), 7, 4, line))
            .map_err(plot_error)?;
    }
    let filled = colour.filled();
    let key = move |(x, y): (i32, i32)| {
        EmptyElement::at((x, y)) + PathElement::new(vec![(-10, 0), (10, 0)], line)
    };
    match k % 4 {
        0 => chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, filled)))
            .map_err(plot_error)?
            .label(label)
            .legend(move |c| key(c) + Circle::new((0, 0), 4, filled)),
        1 => chart
            .draw_series(points.iter().map(|&p| TriangleMarker::new(p, 5, filled)))
            .map_err(plot_error)?
            .label(label)
            .legend(move |c| key(c) + TriangleMarker::new((0, 0), 5, filled)),
        2 => chart
            .draw_series(
                points
                    .iter()
                    .map(|&p| Cross::new(p, 4, colour.stroke_width(2))),
            )
            .map_err(plot_error)?
            .label(label)
            .legend(move |c| key(c) + Cross::new((0, 0), 4, colour.stroke_width(2))),
        _ => chart
            .draw_series(
                points
                    .iter()
                    .map(|&p| EmptyElement::at(p) + Rectangle::new([(-4, -4), (4, 4)], filled)),
            )
            .map_err(plot_error)?
            .label(label)
            .legend(move |c| key(c) + Rectangle::new([(-4, -4), (4, 4)], filled)),
    };
    Ok(())
}

/// Draws the chart's legend (its series' labels) inside the data area, so
/// that the SVG stands alone in a paper.
fn chart_legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", LABEL_PX))
        .draw()
        .map_err(plot_error)
}

/// The y axis of a visibility plot of `criterion`: its range and description.
fn visibility_axis(criterion: &str) -> (f64, String) {
    match criterion {
        "ad" => (100.0, "ADD(-S) accuracy (%)".to_string()),
        name => (
            1.0,
            format!("{} (0 to 1)", super::visibility::criterion_label(name)),
        ),
    }
}

/// Accuracy against the visible fraction: one line per run with its
/// markers at the middle of each non-empty bin, for object `obj_id` (all
/// objects together for `None`) under `criterion` (`ad`, `ar_mssd`,
/// `ar_mspd`). `None` when no run has a value to draw.
pub fn visibility_plot(
    table: &Table,
    obj_id: Option<u32>,
    criterion: &str,
    colours: &Colours,
) -> Result<Option<String>> {
    use super::visibility::{VISIBILITY_BINS, runs_with_bins};
    let (top, y_desc) = visibility_axis(criterion);
    let scale = top;
    let lines: Vec<(&str, Line)> = runs_with_bins(table)
        .into_iter()
        .filter_map(|(label, bins)| {
            let k = bins.criterion(criterion)?;
            let row = match obj_id {
                Some(id) => bins.per_object.get(&id)?,
                None => &bins.overall,
            };
            let line: Line = row
                .iter()
                .enumerate()
                .filter_map(|(b, bin)| {
                    bin.mean(k)
                        .map(|m| ((b as f64 + 0.5) / VISIBILITY_BINS as f64, scale * m))
                })
                .collect();
            (!line.is_empty()).then_some((label, line))
        })
        .collect();
    if lines.is_empty() {
        return Ok(None);
    }
    let title = match obj_id {
        Some(id) => table.object_label(id),
        None => "all objects".to_string(),
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (420, 300)).into_drawing_area();
        let axes = Axes {
            x: 0.0..1.0,
            y: 0.0..top * 1.04,
            x_desc: "visible fraction of the object",
            y_desc: &y_desc,
            x_labels: 6,
            y_decimals: if top > 1.0 { 0 } else { 1 },
        };
        let mut chart = line_chart(&root, &title, &axes)?;
        for (k, (label, line)) in lines.iter().enumerate() {
            let colour = colour_of_label(table, label, colours);
            marked_line(&mut chart, line, colour, k, label)?;
        }
        chart_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        root.present().map_err(plot_error)?;
    }
    Ok(Some(svg))
}

/// The colour of the column labelled `label`.
fn colour_of_label(table: &Table, label: &str, colours: &Colours) -> RGBColor {
    table
        .columns
        .iter()
        .find(|c| c.label == label)
        .map_or(PALETTE[0], |c| colours.colour(c))
}

/// Width of a bin of the error histograms (fraction of the diameter).
pub const HISTOGRAM_BIN: f64 = 0.02;
/// The largest ADD(-S) / diameter the error histograms show; larger errors
/// and targets without an estimate are counted beside the plot.
pub const HISTOGRAM_MAX: f64 = 0.5;

/// Counts of `fractions` per histogram bin, and how many lie beyond
/// [`HISTOGRAM_MAX`] or have no estimate.
pub fn histogram_counts(fractions: &[f64]) -> (Vec<u64>, u64) {
    let bins = (HISTOGRAM_MAX / HISTOGRAM_BIN).round() as usize;
    let mut counts = vec![0; bins];
    let mut beyond = 0;
    for &f in fractions {
        if f.is_finite() && f < HISTOGRAM_MAX {
            counts[((f / HISTOGRAM_BIN).floor() as usize).min(bins - 1)] += 1;
        } else {
            beyond += 1;
        }
    }
    (counts, beyond)
}

/// The histogram of ADD(-S) / diameter of object `obj_id`: one outline per
/// run (steps, its colour, solid or dashed), bins of [`HISTOGRAM_BIN`] up
/// to [`HISTOGRAM_MAX`], and a vertical line at the 0.1 threshold. The
/// legend gives each run's count beyond the range. `None` when no run has
/// errors of the object.
pub fn histogram_plot(table: &Table, obj_id: u32, colours: &Colours) -> Result<Option<String>> {
    let runs: Vec<(&Column, Vec<u64>, u64)> = table
        .columns
        .iter()
        .filter_map(|c| match &c.kind {
            ColumnKind::Run {
                add_s_fractions, ..
            } => add_s_fractions.get(&obj_id).map(|f| {
                let (counts, beyond) = histogram_counts(f);
                (c, counts, beyond)
            }),
            _ => None,
        })
        .collect();
    if runs.is_empty() {
        return Ok(None);
    }
    let top = runs
        .iter()
        .flat_map(|(_, counts, _)| counts.iter().copied())
        .max()
        .unwrap_or(0)
        .max(1) as f64;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (420, 300)).into_drawing_area();
        let axes = Axes {
            x: 0.0..HISTOGRAM_MAX,
            y: 0.0..top * 1.8,
            x_desc: "ADD(-S) / diameter",
            y_desc: "targets",
            x_labels: 6,
            y_decimals: 0,
        };
        let mut chart = line_chart(&root, &table.object_label(obj_id), &axes)?;
        let threshold = BLACK.mix(0.7).stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(
                [(0.1, 0.0), (0.1, top * 1.8)],
                5,
                4,
                threshold,
            ))
            .map_err(plot_error)?
            .label("0.1 x diameter")
            .legend(move |(x, y)| PathElement::new(vec![(x - 10, y), (x + 10, y)], threshold));
        for (k, (column, counts, beyond)) in runs.iter().enumerate() {
            let colour = colours.colour(column);
            let mut steps = vec![(0.0, 0.0)];
            for (b, &n) in counts.iter().enumerate() {
                let (x0, x1) = (b as f64 * HISTOGRAM_BIN, (b + 1) as f64 * HISTOGRAM_BIN);
                steps.extend([(x0, n as f64), (x1, n as f64)]);
            }
            steps.push((HISTOGRAM_MAX, 0.0));
            let style = colour.stroke_width(2 + u32::from(k == 0));
            let label = format!(
                "{} ({beyond} over {HISTOGRAM_MAX} or none)",
                method_of(column)
            );
            if k.is_multiple_of(2) {
                chart
                    .draw_series(LineSeries::new(steps, style))
                    .map_err(plot_error)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x - 10, y), (x + 10, y)], style));
            } else {
                chart
                    .draw_series(DashedLineSeries::new(steps, 6, 4, style))
                    .map_err(plot_error)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x - 10, y), (x - 2, y)], style));
            }
        }
        chart_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        root.present().map_err(plot_error)?;
    }
    Ok(Some(svg))
}

/// Draws `lines` in order, each narrower than the one before, so that a
/// line lying on an earlier one leaves it visible around it.
fn draw_narrowing_lines(chart: &mut Chart, lines: &[(RGBColor, &Line)]) -> Result<()> {
    let n = lines.len() as u32;
    for (k, (colour, line)) in lines.iter().enumerate() {
        let width = 2 + 2 * (n - 1 - k as u32).min(3);
        chart
            .draw_series(LineSeries::new(
                line.iter().copied(),
                colour.stroke_width(width),
            ))
            .map_err(plot_error)?;
    }
    Ok(())
}

/// A precision-recall plot: one line per run (`(palette index, precision
/// at each recall 0, 0.01, ..., 1)`), titled `title`; a later line is
/// narrower, so one on an earlier one leaves it visible.
pub fn precision_recall_plot(title: &str, lines: &[(usize, &[f64])]) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (380, 280)).into_drawing_area();
        let axes = Axes {
            x: 0.0..1.0,
            y: 0.0..100.0,
            x_desc: "recall",
            y_desc: "precision (%)",
            x_labels: 6,
            y_decimals: 0,
        };
        let mut chart = line_chart(&root, title, &axes)?;
        let curves: Vec<(RGBColor, Line)> = (lines.iter())
            .map(|(colour, precisions)| {
                let last = precisions.len().saturating_sub(1).max(1) as f64;
                let points = (precisions.iter().enumerate())
                    .map(|(i, p)| (i as f64 / last, 100.0 * p))
                    .collect();
                (PALETTE[colour % PALETTE.len()], points)
            })
            .collect();
        let lines: Vec<(RGBColor, &Line)> = curves.iter().map(|(c, l)| (*c, l)).collect();
        draw_narrowing_lines(&mut chart, &lines)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// The CSS colour (`#rrggbb`) of palette entry `index`.
pub fn palette_css(index: usize) -> String {
    let RGBColor(r, g, b) = PALETTE[index % PALETTE.len()];
    format!("#{r:02x}{g:02x}{b:02x}")
}

#[cfg(test)]
mod tests {
    use super::histogram_counts;

    #[test]
    fn histogram_bins_are_a_fiftieth_of_the_diameter_up_to_a_half() {
        let (counts, beyond) =
            histogram_counts(&[0.0, 0.019, 0.02, 0.1, 0.499, 0.5, 2.0, f64::INFINITY]);
        assert_eq!(counts.len(), 25);
        assert_eq!((counts[0], counts[1], counts[5], counts[24]), (2, 1, 1, 1));
        assert_eq!(counts.iter().sum::<u64>(), 5);
        assert_eq!(beyond, 3);
    }
}
