//! Figures of `navcal experiment thermal` (docs/time-varying.md): lines over a common x
//! axis — the focal-plane error against time, a tracked parameter against its truth, σ of
//! the orbit terms against the number of orbits — each line solid or dashed, with or without
//! markers, on linear or log axes.

use std::path::Path;

use plotters::prelude::*;

use super::{input_error, render, ticked, titled, Axis, PlotError, FONT, SERIES_COLOURS};

/// One line of a [`plot_lines`] figure.
#[derive(Clone, Debug)]
pub struct Line {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// Dashed (a reference: a truth, a bound, a threshold) rather than solid.
    pub dashed: bool,
    /// A marker at each point (for a few measured points rather than a dense series).
    pub markers: bool,
    /// Index into the series colours (lines that belong together share one).
    pub colour: usize,
}

/// Lines against a common x axis; `log_x`/`log_y` plot log10 of the values (points that
/// cannot be placed, non-finite or non-positive on a log axis, are left out); the legend
/// where the lines leave room.
pub fn plot_lines(
    lines: &[Line],
    (x_desc, log_x): (&str, bool),
    (y_desc, log_y): (&str, bool),
    legend: SeriesLabelPosition,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    if lines.iter().all(|l| l.points.is_empty()) {
        return Err(input_error(path, "no points to plot".into()));
    }
    let all = || lines.iter().flat_map(|l| l.points.iter());
    let x = Axis::fit(log_x, all().map(|p| p.0), 0.02, false);
    let y = Axis::fit(log_y, all().map(|p| p.1), 0.08, false);
    let placed = |l: &Line| -> Vec<(f64, f64)> {
        l.points
            .iter()
            .filter_map(|&(a, b)| Some((x.place(a)?, y.place(b)?)))
            .collect()
    };
    render(path, (900, 560), |root| {
        let body = titled(root, title, "")?;
        let mut chart = ChartBuilder::on(&body)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(ticked(x.lo, x.hi, x.ticks()), ticked(y.lo, y.hi, y.ticks()))?;
        chart
            .configure_mesh()
            .bold_line_style(RGBColor(225, 225, 225))
            .x_desc(x_desc)
            .y_desc(y_desc)
            .x_label_formatter(&|v| x.label(*v))
            .y_label_formatter(&|v| y.label(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()?;
        for l in lines {
            let colour = SERIES_COLOURS[l.colour % SERIES_COLOURS.len()];
            let p = placed(l);
            let style = colour.stroke_width(if l.dashed { 1 } else { 2 });
            let series = if l.dashed {
                chart.draw_series(DashedLineSeries::new(p.clone(), 7, 5, style))?
            } else {
                chart.draw_series(LineSeries::new(p.clone(), style))?
            };
            let dashed = l.dashed;
            series.label(l.name.as_str()).legend(move |(lx, ly)| {
                if dashed {
                    PathElement::new(vec![(lx, ly), (lx + 8, ly)], colour.stroke_width(1))
                } else {
                    PathElement::new(vec![(lx, ly), (lx + 20, ly)], colour.stroke_width(2))
                }
            });
            if l.markers {
                chart.draw_series(p.into_iter().map(|q| Circle::new(q, 4, colour.filled())))?;
            }
        }
        chart
            .configure_series_labels()
            .position(legend)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 13))
            .draw()?;
        Ok(())
    })
}
