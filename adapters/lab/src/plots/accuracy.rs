//! Accuracy-versus-images curves (docs/spec.md §6; the paper's figures 4(c,f), 5(b)): one line per
//! series of a chosen metric, log or linear axes.

use std::path::Path;

use navcal_sim::evaluate::AccuracyPoint;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{render, tick_label, ticked, titled, Axis, PlotError, FONT, SERIES_COLOURS};

/// The quantity an accuracy curve shows (docs/spec.md §6).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AccuracyMetric {
    MapMax,
    MapRms,
    MapMean,
    CheckMean,
    CheckRms,
    CheckMax,
}

impl AccuracyMetric {
    /// This metric of one curve point, arcsec.
    pub fn value(self, p: &AccuracyPoint) -> f64 {
        match self {
            Self::MapMax => p.map_max_arcsec,
            Self::MapRms => p.map_rms_arcsec,
            Self::MapMean => p.map_mean_arcsec,
            Self::CheckMean => p.check_mean_arcsec,
            Self::CheckRms => p.check_rms_arcsec,
            Self::CheckMax => p.check_max_arcsec,
        }
    }

    /// Y-axis label.
    pub fn axis_label(self) -> &'static str {
        match self {
            Self::MapMax => "focal-plane max error (arcsec)",
            Self::MapRms => "focal-plane RMS error (arcsec)",
            Self::MapMean => "focal-plane mean error (arcsec)",
            Self::CheckMean => "check-star mean error (arcsec)",
            Self::CheckRms => "check-star RMS error (arcsec)",
            Self::CheckMax => "check-star max error (arcsec)",
        }
    }
}

/// Accuracy versus number of images (docs/spec.md §6; the paper's figures 4(c,f), 5(b)): log x
/// (images), `metric` in arcsec on a log or linear y, one line with markers per series (one
/// `<circle>` per plotted point; points that cannot be placed break the line), a legend,
/// and dashed horizontal reference lines labelled with their name and value (e.g. the
/// paper's 0.2" claim, a Cramér-Rao bound).
pub fn plot_accuracy_curves(
    series: &[(String, Vec<AccuracyPoint>)],
    metric: AccuracyMetric,
    references: &[(String, f64)],
    log_y: bool,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let all_points = || series.iter().flat_map(|(_, pts)| pts.iter());
    let x = Axis::fit(true, all_points().map(|p| p.images as f64), 0.05, false);
    let y = Axis::fit(
        log_y,
        all_points()
            .map(|p| metric.value(p))
            .chain(references.iter().map(|r| r.1)),
        0.08,
        true,
    );
    // Plot coordinates of each series, None where a point cannot be placed.
    let placed: Vec<Vec<Option<(f64, f64)>>> = series
        .iter()
        .map(|(_, pts)| {
            pts.iter()
                .map(|p| Some((x.place(p.images as f64)?, y.place(metric.value(p))?)))
                .collect()
        })
        .collect();
    render(path, (900, 620), |root| {
        let body = titled(root, title, "")?;
        let mut chart = ChartBuilder::on(&body)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(ticked(x.lo, x.hi, x.ticks()), ticked(y.lo, y.hi, y.ticks()))?;
        chart
            .configure_mesh()
            .bold_line_style(RGBColor(225, 225, 225))
            .x_desc("number of images")
            .y_desc(metric.axis_label())
            .x_label_formatter(&|v| x.label(*v))
            .y_label_formatter(&|v| y.label(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()?;
        for (k, ((name, _), pts)) in series.iter().zip(&placed).enumerate() {
            let colour = SERIES_COLOURS[k % SERIES_COLOURS.len()];
            // A series drawn on top of an earlier one with the same points (the paper's E1
            // and E2) would vanish under it: its markers become rings around the earlier
            // series' dots, and the legend says whose points they share.
            // Within 0.2 % of the axes: about a pixel of the 900 × 620 picture.
            let tol = (0.002 * (x.hi - x.lo), 0.002 * (y.hi - y.lo));
            let under = (0..k).find(|&j| coincide(&placed[j], pts, tol));
            for run in pts.split(Option::is_none).filter(|r| r.len() >= 2) {
                chart.draw_series(LineSeries::new(
                    run.iter().flatten().copied(),
                    colour.stroke_width(2),
                ))?;
            }
            let label = match under {
                Some(j) => format!("{name} (= {} on every point)", series[j].0),
                None => name.clone(),
            };
            let style = if under.is_some() {
                colour.stroke_width(2)
            } else {
                colour.filled()
            };
            let radius = if under.is_some() { 8 } else { 4 };
            chart
                .draw_series(pts.iter().flatten().map(|&p| Circle::new(p, radius, style)))?
                .label(label)
                .legend(move |(lx, ly)| {
                    PathElement::new(vec![(lx, ly), (lx + 20, ly)], colour.stroke_width(2))
                });
        }
        for (name, value) in references {
            let Some(v) = y.place(*value) else { continue };
            let style = RGBColor(90, 90, 90);
            chart.draw_series(DashedLineSeries::new(
                vec![(x.lo, v), (x.hi, v)],
                8,
                5,
                style.stroke_width(1),
            ))?;
            let label = format!("{name} ({} arcsec)", tick_label(*value));
            let font = (FONT, 13)
                .into_font()
                .color(&style)
                .pos(Pos::new(HPos::Right, VPos::Bottom));
            chart.draw_series(std::iter::once(Text::new(
                label,
                (x.hi - 0.01 * (x.hi - x.lo), v),
                font,
            )))?;
        }
        if !series.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 14))
                .draw()?;
        }
        Ok(())
    })
}

/// Whether two series put every point within `tol` (x, y) of each other (same length,
/// same placeable points): drawn plainly, the later one would hide the earlier.
fn coincide(a: &[Option<(f64, f64)>], b: &[Option<(f64, f64)>], tol: (f64, f64)) -> bool {
    a.len() == b.len()
        && a.iter().any(Option::is_some)
        && a.iter().zip(b).all(|(p, q)| match (p, q) {
            (Some(p), Some(q)) => (p.0 - q.0).abs() <= tol.0 && (p.1 - q.1).abs() <= tol.1,
            (None, None) => true,
            _ => false,
        })
}
