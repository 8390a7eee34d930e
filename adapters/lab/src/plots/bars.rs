//! Bar charts of one value per label (condition numbers, map errors per combination).

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{
    draw_rotated_x_labels, input_error, render, rotated_label_room, tick_label, ticked, titled,
    Axis, PlotError, BAR_COLOUR, FONT, MISSING_COLOUR,
};

/// Bar chart, one bar per label (condition numbers, map errors per parameter combination),
/// linear (bars from zero) or log y (bars from the axis floor), each bar annotated with
/// its value. Values that cannot be placed get an "n/a" mark instead of a bar.
pub fn plot_bars(
    labels: &[String],
    values: &[f64],
    log_y: bool,
    y_label: &str,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    if labels.len() != values.len() {
        return Err(input_error(
            path,
            format!("{} labels but {} values", labels.len(), values.len()),
        ));
    }
    let n = labels.len();
    let y = Axis::fit(log_y, values.iter().copied(), 0.1, true);
    let base = if log_y {
        y.lo
    } else {
        0.0f64.clamp(y.lo, y.hi)
    };
    let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let rotate = n > 6 || longest > 10;
    let label_area = if rotate {
        rotated_label_room(labels)
    } else {
        45
    };
    let width = (200 + 60 * n as u32).clamp(600, 1600);
    render(path, (width, 560 + label_area), |root| {
        let body = titled(root, title, "")?;
        let mut chart = ChartBuilder::on(&body)
            .margin(15)
            .x_label_area_size(label_area)
            .y_label_area_size(75)
            .build_cartesian_2d(
                ticked(
                    -0.5,
                    n.max(1) as f64 - 0.5,
                    (0..n).map(|i| i as f64).collect(),
                ),
                ticked(y.lo, y.hi, y.ticks()),
            )?;
        let label_of = |v: &f64| {
            let i = v.round();
            if i >= 0.0 && (i as usize) < n {
                labels[i as usize].clone()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .bold_line_style(RGBColor(225, 225, 225))
            .y_desc(y_label)
            .x_labels(if rotate { 0 } else { n })
            .x_label_formatter(&label_of)
            .y_label_formatter(&|v| y.label(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()?;
        if rotate {
            draw_rotated_x_labels(root, &chart, labels, y.lo)?;
        }
        let placed: Vec<Option<f64>> = values.iter().map(|v| y.place(*v)).collect();
        chart.draw_series(placed.iter().enumerate().filter_map(|(i, p)| {
            let v = (*p)?;
            let x = i as f64;
            Some(Rectangle::new(
                [(x - 0.4, base), (x + 0.4, v)],
                BAR_COLOUR.filled(),
            ))
        }))?;
        chart.draw_series(
            placed
                .iter()
                .zip(values)
                .enumerate()
                .map(|(i, (p, value))| {
                    let x = i as f64;
                    match p {
                        Some(v) => {
                            let vpos = if *v >= base { VPos::Bottom } else { VPos::Top };
                            let font = (FONT, 12)
                                .into_font()
                                .color(&BLACK)
                                .pos(Pos::new(HPos::Center, vpos));
                            Text::new(tick_label(*value), (x, *v), font)
                        }
                        None => {
                            let font = (FONT, 12)
                                .into_font()
                                .color(&MISSING_COLOUR)
                                .pos(Pos::new(HPos::Center, VPos::Bottom));
                            Text::new("n/a".to_string(), (x, base), font)
                        }
                    }
                }),
        )?;
        Ok(())
    })
}
