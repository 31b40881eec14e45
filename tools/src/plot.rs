//! SVG figures of the study (plotters, SVG backend: no fonts or Python needed).
//!
//! Owns: chart layout only; the data come from [`crate::study`].

use std::path::Path;

use plotters::prelude::*;

use crate::study::Range;

/// Distinguishable line colours (Tableau 10).
const COLOURS: [RGBColor; 10] = [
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

fn colour(k: usize) -> RGBAColor {
    COLOURS[k % COLOURS.len()].to_rgba()
}

/// A named series of (x, y) points.
pub type Series<'a> = (&'a str, Vec<(f64, f64)>);

/// A plotting failure, with the plotters message.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct PlotError {
    /// The figure's file.
    pub path: String,
    /// The backend's message.
    pub message: String,
}

fn bounds(points: impl Iterator<Item = (f64, f64)>) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if !x0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad_y = 0.05 * (y1 - y0).max(1e-12);
    (
        x0.min(0.0),
        x1.max(x0 + 1e-12),
        (y0 - pad_y).min(0.0),
        y1 + pad_y,
    )
}

/// Writes the data of a figure beside it (same name, `.csv`): one row per point, the series
/// name first, the axis labels (with their units) as the column names.
fn write_csv(
    path: &Path,
    header: &str,
    rows: impl Iterator<Item = String>,
) -> Result<(), PlotError> {
    let mut text = String::from(header);
    text.push('\n');
    for row in rows {
        text.push_str(&row);
        text.push('\n');
    }
    std::fs::write(path.with_extension("csv"), text).map_err(|e| err(path, e))
}

/// CSV field: quoted when it holds a comma or a quote.
fn field(s: &str) -> String {
    if s.contains(',') || s.contains('"') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn series_rows<'a>(series: &'a [Series]) -> impl Iterator<Item = String> + 'a {
    series.iter().flat_map(|(name, points)| {
        points
            .iter()
            .map(move |(x, y)| format!("{},{x:e},{y:e}", field(name)))
    })
}

fn err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// A chart with f64 axes on the SVG backend.
type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Axes (optional caption, labelled mesh) over `x` and `y` in `area`.
fn axes<'a, 'b>(
    path: &Path,
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: Option<&str>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    x_label: &str,
    y_label: &str,
) -> Result<Chart<'a, 'b>, PlotError> {
    let mut builder = ChartBuilder::on(area);
    if let Some(caption) = caption {
        builder.caption(caption, ("sans-serif", 22));
    }
    let mut chart = builder
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x, y)
        .map_err(|e| err(path, e))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(|e| err(path, e))?;
    Ok(chart)
}

/// The legend of the series drawn so far, upper left.
/// Draws one solid 2 px line with its legend entry.
fn solid_line<'a, 'b: 'a>(
    path: &Path,
    chart: &mut Chart<'a, 'b>,
    label: &str,
    color: RGBAColor,
    points: &[(f64, f64)],
) -> Result<(), PlotError> {
    chart
        .draw_series(LineSeries::new(
            points.iter().copied(),
            color.stroke_width(2),
        ))
        .map_err(|e| err(path, e))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2)));
    Ok(())
}

fn legend<'a, 'b: 'a>(path: &Path, chart: &mut Chart<'a, 'b>) -> Result<(), PlotError> {
    legend_at(path, chart, SeriesLabelPosition::UpperLeft)
}

fn legend_at<'a, 'b: 'a>(
    path: &Path,
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(path, e))
}

/// Draws one panel of line series with axes and a legend into `area`.
fn line_panel(
    path: &Path,
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    caption: Option<&str>,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), PlotError> {
    let (x0, x1, y0, y1) = bounds(series.iter().flat_map(|(_, p)| p.iter().copied()));
    let mut chart = axes(path, area, caption, x0..x1, y0..y1, x_label, y_label)?;
    for (k, (name, points)) in series.iter().enumerate() {
        solid_line(path, &mut chart, name, colour(k), points)?;
    }
    let corner = emptiest_corner(
        series.iter().flat_map(|(_, p)| p.iter().copied()),
        (x0, x1, y0, y1),
    );
    legend_at(path, &mut chart, corner)
}

/// The corner of the axes (upper left preferred, then upper right, lower left, lower right)
/// whose box of a quarter of the width and a third of the height holds the fewest points:
/// where the legend hides the least of the curves.
fn emptiest_corner(
    points: impl Iterator<Item = (f64, f64)>,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> SeriesLabelPosition {
    let (wx, wy) = ((x1 - x0) / 4.0, (y1 - y0) / 3.0);
    let mut counts = [0usize; 4];
    for (x, y) in points {
        let (left, right) = (x <= x0 + wx, x >= x1 - wx);
        let (top, bottom) = (y >= y1 - wy, y <= y0 + wy);
        for (k, inside) in [left && top, right && top, left && bottom, right && bottom]
            .into_iter()
            .enumerate()
        {
            counts[k] += inside as usize;
        }
    }
    match (0..4).min_by_key(|&k| counts[k]) {
        Some(1) => SeriesLabelPosition::UpperRight,
        Some(2) => SeriesLabelPosition::LowerLeft,
        Some(3) => SeriesLabelPosition::LowerRight,
        _ => SeriesLabelPosition::UpperLeft,
    }
}

/// A line chart of several series with a legend.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), PlotError> {
    write_csv(
        path,
        &format!("series,{},{}", field(x_label), field(y_label)),
        series_rows(series),
    )?;
    let root = SVGBackend::new(path, (860, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    line_panel(path, &root, Some(title), x_label, y_label, series)?;
    root.present().map_err(|e| err(path, e))
}

/// One line of a [`styled_chart`]: name, colour index (into the Tableau 10 palette), dashed
/// or solid, points.
pub type StyledSeries<'a> = (&'a str, usize, bool, Vec<(f64, f64)>);

/// A line chart whose series choose their colour and dash: e.g. one colour per case, solid
/// and dashed for two variants of it.
pub fn styled_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[StyledSeries],
) -> Result<(), PlotError> {
    write_csv(
        path,
        &format!("series,{},{}", field(x_label), field(y_label)),
        series.iter().flat_map(|(name, _, _, points)| {
            points
                .iter()
                .map(move |(x, y)| format!("{},{x:e},{y:e}", field(name)))
        }),
    )?;
    let root = SVGBackend::new(path, (860, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let (x0, x1, y0, y1) = bounds(series.iter().flat_map(|(_, _, _, p)| p.iter().copied()));
    let mut chart = axes(path, &root, Some(title), x0..x1, y0..y1, x_label, y_label)?;
    for (name, k, dashed, points) in series {
        let color = colour(*k);
        let style = color.stroke_width(2);
        let drawn = if *dashed {
            chart.draw_series(DashedLineSeries::new(points.iter().copied(), 8, 5, style))
        } else {
            chart.draw_series(LineSeries::new(points.iter().copied(), style))
        };
        let dashed = *dashed;
        drawn
            .map_err(|e| err(path, e))?
            .label(*name)
            .legend(move |(x, y)| {
                if dashed {
                    PathElement::new(vec![(x, y), (x + 9, y)], style)
                } else {
                    PathElement::new(vec![(x, y), (x + 24, y)], style)
                }
            });
    }
    legend(path, &mut chart)?;
    root.present().map_err(|e| err(path, e))
}

/// Box plots (min, quartiles, max) at several x values for several groups, drawn side by
/// side with a small x offset per group.
pub fn range_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    groups: &[(&str, Vec<(f64, Range)>)],
) -> Result<(), PlotError> {
    write_range_csv(path, x_label, groups)?;
    let root = SVGBackend::new(path, (860, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    range_panel(path, &root, Some(title), x_label, y_label, groups, 0)?;
    root.present().map_err(|e| err(path, e))
}

/// Box plots as [`range_chart`], one panel per group stacked vertically, each with its own
/// y axis (groups whose values differ by orders of magnitude stay readable).
pub fn range_panels(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    groups: &[(&str, Vec<(f64, Range)>)],
) -> Result<(), PlotError> {
    write_range_csv(path, x_label, groups)?;
    let rows = groups.len().max(1);
    let root = SVGBackend::new(path, (860, 360 * rows as u32 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| err(path, e))?;
    for (k, (area, group)) in root.split_evenly((rows, 1)).iter().zip(groups).enumerate() {
        range_panel(
            path,
            area,
            None,
            x_label,
            y_label,
            std::slice::from_ref(group),
            k,
        )?;
    }
    root.present().map_err(|e| err(path, e))
}

fn write_range_csv(
    path: &Path,
    x_label: &str,
    groups: &[(&str, Vec<(f64, Range)>)],
) -> Result<(), PlotError> {
    write_csv(
        path,
        &format!("series,{},min,q1,median,q3,max", field(x_label)),
        groups.iter().flat_map(|(name, ranges)| {
            ranges.iter().map(move |(x, r)| {
                format!(
                    "{},{x:e},{:e},{:e},{:e},{:e},{:e}",
                    field(name),
                    r.min,
                    r.q1,
                    r.median,
                    r.q3,
                    r.max
                )
            })
        }),
    )
}

/// Box plots of `groups` on one axes in `area`; the first group takes colour `first_colour`.
fn range_panel(
    path: &Path,
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    caption: Option<&str>,
    x_label: &str,
    y_label: &str,
    groups: &[(&str, Vec<(f64, Range)>)],
    first_colour: usize,
) -> Result<(), PlotError> {
    let (x0, x1, _, y1) = bounds(
        groups
            .iter()
            .flat_map(|(_, r)| r.iter().map(|(x, r)| (*x, r.max))),
    );
    let width = (x1 - x0).max(1e-12);
    let (x0, x1) = (x0 - 0.08 * width, x1 + 0.08 * width);
    let mut chart = axes(path, area, caption, x0..x1, 0.0..y1, x_label, y_label)?;
    let half = 0.012 * width;
    for (k, (name, ranges)) in groups.iter().enumerate() {
        let color = colour(k + first_colour);
        let offset = (k as f64 - 0.5 * (groups.len() - 1) as f64) * 3.0 * half;
        let boxes = ranges.iter().flat_map(move |&(x, r)| {
            let c = x + offset;
            [
                PathElement::new(vec![(c, r.min), (c, r.q1)], color.stroke_width(2)),
                PathElement::new(vec![(c, r.q3), (c, r.max)], color.stroke_width(2)),
                PathElement::new(
                    vec![(c - half, r.median), (c + half, r.median)],
                    color.stroke_width(3),
                ),
                PathElement::new(
                    vec![
                        (c - half, r.q1),
                        (c + half, r.q1),
                        (c + half, r.q3),
                        (c - half, r.q3),
                        (c - half, r.q1),
                    ],
                    color.stroke_width(2),
                ),
            ]
        });
        chart
            .draw_series(boxes)
            .map_err(|e| err(path, e))?
            .label(*name)
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.stroke_width(2))
            });
    }
    legend(path, &mut chart)
}

/// Two stacked line charts sharing the x axis (e.g. force above, bond counts below).
pub fn stacked_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    top: (&str, &[Series]),
    bottom: (&str, &[Series]),
) -> Result<(), PlotError> {
    write_csv(
        path,
        &format!("panel,series,{},value", field(x_label)),
        [top, bottom].into_iter().flat_map(|(panel, series)| {
            series_rows(series).map(move |row| format!("{},{row}", field(panel)))
        }),
    )?;
    let root = SVGBackend::new(path, (860, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| err(path, e))?;
    let (upper, lower) = root.split_vertically(360);
    for (area, (y_label, series)) in [(upper, top), (lower, bottom)] {
        line_panel(path, &area, None, x_label, y_label, series)?;
    }
    root.present().map_err(|e| err(path, e))
}

/// A median line with its 10-90 % band (filled) and optional further lines, one axes.
pub fn band_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    band: (&str, &[(f64, f64, f64, f64)]),
    lines: &[Series],
) -> Result<(), PlotError> {
    let (name, rows) = band;
    let root = SVGBackend::new(path, (860, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let (x0, x1, y0, y1) = bounds(
        rows.iter()
            .flat_map(|&(x, lo, _, hi)| [(x, lo), (x, hi)])
            .chain(lines.iter().flat_map(|(_, p)| p.iter().copied())),
    );
    let mut chart = axes(path, &root, Some(title), x0..x1, y0..y1, x_label, y_label)?;
    let c = colour(0);
    let polygon: Vec<(f64, f64)> = rows
        .iter()
        .map(|&(x, lo, _, _)| (x, lo))
        .chain(rows.iter().rev().map(|&(x, _, _, hi)| (x, hi)))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(polygon, c.mix(0.25).filled())))
        .map_err(|e| err(path, e))?
        .label(format!("{name}: 10-90 % band"))
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 24, y + 5)], c.mix(0.25).filled()));
    chart
        .draw_series(LineSeries::new(
            rows.iter().map(|&(x, _, m, _)| (x, m)),
            c.stroke_width(2),
        ))
        .map_err(|e| err(path, e))?
        .label(format!("{name}: median"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
    for (k, (label, points)) in lines.iter().enumerate() {
        solid_line(path, &mut chart, label, colour(k + 1), points)?;
    }
    legend(path, &mut chart)?;
    root.present().map_err(|e| err(path, e))
}

/// One scatter panel: x-axis label, legend label, points.
pub type ScatterPanel<'a> = (&'a str, &'a str, Vec<(f64, f64)>);

/// A grid of scatter panels sharing the y quantity: one panel per (x label, points); the
/// legend label of each panel is given with it (the study's: the correlation coefficient).
pub fn scatter_grid(
    path: &Path,
    title: &str,
    y_label: &str,
    panels: &[ScatterPanel],
) -> Result<(), PlotError> {
    let cols = 2;
    let rows = panels.len().div_ceil(cols);
    let root = SVGBackend::new(path, (1000, 380 * rows as u32 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(path, e))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| err(path, e))?;
    let areas = root.split_evenly((rows, cols));
    for (area, (x_label, label, points)) in areas.iter().zip(panels) {
        let (mut x0, x1, _, y1) = bounds(points.iter().copied());
        let xmin = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let pad = 0.05 * (x1 - xmin).max(1e-12);
        x0 = x0.max(xmin - pad);
        let ymin = points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        // Room under the points for the legend.
        let y0 = (ymin - 0.2 * (y1 - ymin)).max(0.0);
        let mut chart = axes(path, area, None, x0..x1 + pad, y0..y1, x_label, y_label)?;
        let c = colour(0);
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, c.filled())))
            .map_err(|e| err(path, e))?
            .label(*label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
        // Below the points' band: above the axis, where a scatter has the fewest points.
        legend_at(path, &mut chart, SeriesLabelPosition::LowerRight)?;
    }
    root.present().map_err(|e| err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rising line from (0, 0) to (1, 1) fills the lower-left and upper-right corners; the
    /// legend goes upper left. A line along the top goes to the lower left. Hand cases.
    #[test]
    fn legend_goes_where_the_points_are_not() {
        let rising = (0..=100).map(|k| (k as f64 / 100.0, k as f64 / 100.0));
        assert!(matches!(
            emptiest_corner(rising, (0.0, 1.0, 0.0, 1.0)),
            SeriesLabelPosition::UpperLeft
        ));
        let top = (0..=100).map(|k| (k as f64 / 100.0, 1.0));
        assert!(matches!(
            emptiest_corner(top, (0.0, 1.0, 0.0, 1.0)),
            SeriesLabelPosition::LowerLeft
        ));
        // A flat line at the top plus a point in the lower left: lower right.
        let top_and_corner = (0..=100)
            .map(|k| (k as f64 / 100.0, 1.0))
            .chain([(0.1, 0.1)]);
        assert!(matches!(
            emptiest_corner(top_and_corner, (0.0, 1.0, 0.0, 1.0)),
            SeriesLabelPosition::LowerRight
        ));
    }
}
