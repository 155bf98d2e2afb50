//! SVG plots of a comparison table (plotters' SVG backend, text as SVG
//! `<text>`, no fonts needed): ADD(-S) accuracy against the threshold per
//! object, and per-object bars with the means.
//!
//! Every chart of a report colours a method the same ([`Colours`], a
//! colour-blind-safe palette assigned in the order methods first appear);
//! the legends are the page's, outside the data area.

use std::collections::BTreeMap;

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
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(table.object_label(obj_id), ("sans-serif", CAPTION_PX))
            .margin(10)
            .x_label_area_size(44)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..0.2, 0.0..100.0)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("threshold (x diameter)")
            .y_desc("accuracy (%)")
            .label_style(("sans-serif", LABEL_PX))
            .axis_desc_style(("sans-serif", LABEL_PX))
            .x_labels(5)
            .y_labels(6)
            .draw()
            .map_err(plot_error)?;
        let n = curves.len() as u32;
        for (k, (column, line)) in curves.iter().enumerate() {
            let c = colours.colour(column);
            let width = 2 + 2 * (n - 1 - k as u32).min(3);
            chart
                .draw_series(LineSeries::new(line.iter().copied(), c.stroke_width(width)))
                .map_err(plot_error)?;
        }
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
