//! SVG plots of a comparison table (plotters' SVG backend, text as SVG
//! `<text>`, no fonts needed): ADD(-S) accuracy against the threshold per
//! object, and per-object bars.

use plotters::prelude::*;

use super::{ColumnKind, Table};
use crate::error::{Error, Result};

/// Colours of the columns, in order (repeated when there are more).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Points of a line plot.
type Line = Vec<(f64, f64)>;

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn plot_error<E: std::fmt::Debug>(e: E) -> Error {
    Error::Config(format!("drawing a plot: {e:?}"))
}

/// Accuracy against the threshold (0 to 0.2 x diameter) for one object:
/// one line per run with a curve, one marker at 0.1 per published value.
/// `None` when no column has anything to draw for it.
pub fn threshold_plot(table: &Table, obj_id: u32) -> Result<Option<String>> {
    let curves: Vec<(usize, &str, Line)> = table
        .columns
        .iter()
        .enumerate()
        .filter_map(|(i, c)| match &c.kind {
            ColumnKind::Run {
                curve: Some(curve), ..
            } => curve.per_object.get(&obj_id).map(|v| {
                let line = curve
                    .thresholds
                    .iter()
                    .copied()
                    .zip(v.iter().copied())
                    .collect();
                (i, c.label.as_str(), line)
            }),
            _ => None,
        })
        .collect();
    let points: Vec<(usize, &str, f64)> = table
        .columns
        .iter()
        .enumerate()
        .filter(|(_, c)| matches!(c.kind, ColumnKind::Published { .. }))
        .filter_map(|(i, c)| c.values.get(&obj_id).map(|&v| (i, c.label.as_str(), v)))
        .collect();
    if curves.is_empty() && points.is_empty() {
        return Ok(None);
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (360, 260)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(table.object_label(obj_id), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(40)
            .build_cartesian_2d(0.0..0.2, 0.0..100.0)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("threshold (x diameter)")
            .y_desc("accuracy (%)")
            .x_labels(5)
            .y_labels(6)
            .draw()
            .map_err(plot_error)?;
        for (i, label, line) in &curves {
            let c = colour(*i);
            chart
                .draw_series(LineSeries::new(line.iter().copied(), c.stroke_width(2)))
                .map_err(plot_error)?
                .label(label.to_string())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 14, y)], c.stroke_width(2))
                });
        }
        for (i, label, v) in &points {
            let c = colour(*i);
            chart
                .draw_series(std::iter::once(Circle::new((0.1, *v), 4, c.filled())))
                .map_err(plot_error)?
                .label(label.to_string())
                .legend(move |(x, y)| Circle::new((x + 7, y), 4, c.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 10))
            .draw()
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(Some(svg))
}

/// The colour of column `i` as CSS (`#rrggbb`), for legends outside the plots.
pub fn css_colour(i: usize) -> String {
    let RGBColor(r, g, b) = colour(i);
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// Per-object bars: one group per object, one bar per column, coloured as
/// [`css_colour`] (the legend is the page's).
pub fn bar_plot(table: &Table) -> Result<String> {
    let n_cols = table.columns.len().max(1);
    let n_rows = table.rows.len().max(1);
    let mut svg = String::new();
    {
        let width = (120 + 28 * n_rows * n_cols.min(10)).clamp(480, 1400) as u32;
        let root = SVGBackend::with_string(&mut svg, (width, 320)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Per-object accuracy (%)", ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(40)
            .build_cartesian_2d(0.0..n_rows as f64, 0.0..100.0)
            .map_err(plot_error)?;
        let labels: Vec<String> = table
            .rows
            .iter()
            .map(|&id| table.object_label(id))
            .collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            // Ticks every 0.5: the object's name under the middle of its group.
            .x_labels(2 * n_rows + 1)
            .x_label_formatter(&|x| {
                let i = x.floor();
                if (x - i - 0.5).abs() < 1e-6 {
                    labels.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc("accuracy (%)")
            .y_labels(6)
            .draw()
            .map_err(plot_error)?;
        let bar = 0.8 / n_cols as f64;
        for (j, column) in table.columns.iter().enumerate() {
            let c = colour(j);
            let bars = table.rows.iter().enumerate().filter_map(|(i, id)| {
                column.values.get(id).map(|&v| {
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
