//! Correlation-matrix heat maps with a diverging colour scale.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{
    colour_bar, diverging, draw_rotated_x_labels, input_error, render, rotated_label_room, ticked,
    titled, PlotError, FONT, MISSING_COLOUR,
};

/// Heat map of a correlation matrix (row-major `n × n`, values in [-1, 1], clamped for
/// colour), parameter names on both axes (row 0 at the top), a diverging colour scale with
/// a colour bar, and each cell's value written in it when `n ≤ 20`. Non-finite entries are
/// drawn grey.
pub fn plot_matrix_heatmap(
    names: &[String],
    matrix: &[f64],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let n = names.len();
    if n == 0 {
        return Err(input_error(path, "no parameter names".into()));
    }
    if matrix.len() != n * n {
        return Err(input_error(
            path,
            format!(
                "matrix has {} entries, expected {n} x {n} = {}",
                matrix.len(),
                n * n
            ),
        ));
    }
    let label_area = rotated_label_room(names).max(45);
    let side = (40 * n as u32).clamp(360, 1100);
    let colour_of = |v: f64| {
        if v.is_finite() {
            diverging((v.clamp(-1.0, 1.0) + 1.0) / 2.0)
        } else {
            MISSING_COLOUR
        }
    };
    render(
        path,
        (side + label_area + 160, side + label_area + 60),
        |root| {
            let body = titled(root, title, "")?;
            let (main, bar) = body.split_horizontally(body.dim_in_pixel().0 as i32 - 120);
            let ticks: Vec<f64> = (0..n).map(|i| i as f64).collect();
            let mut chart = ChartBuilder::on(&main)
                .margin(10)
                .x_label_area_size(label_area)
                .y_label_area_size(label_area)
                .build_cartesian_2d(
                    ticked(-0.5, n as f64 - 0.5, ticks.clone()),
                    ticked(n as f64 - 0.5, -0.5, ticks),
                )?;
            let name_of = |v: &f64| {
                let i = v.round();
                if i >= 0.0 && (i as usize) < n {
                    names[i as usize].clone()
                } else {
                    String::new()
                }
            };
            chart
                .configure_mesh()
                .disable_mesh()
                .x_labels(0)
                .y_label_formatter(&name_of)
                .label_style((FONT, 13))
                .draw()?;
            draw_rotated_x_labels(root, &chart, names, n as f64 - 0.5)?;
            chart.draw_series(
                (0..n)
                    .flat_map(|r| (0..n).map(move |c| (r, c)))
                    .map(|(r, c)| {
                        let (x, y) = (c as f64, r as f64);
                        Rectangle::new(
                            [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                            colour_of(matrix[r * n + c]).filled(),
                        )
                    }),
            )?;
            if n <= 20 {
                let size = if n <= 10 { 13 } else { 10 };
                chart.draw_series((0..n).flat_map(|r| (0..n).map(move |c| (r, c))).map(
                    |(r, c)| {
                        let v = matrix[r * n + c];
                        let ink = if v.is_finite() && v.abs() > 0.6 {
                            WHITE
                        } else {
                            BLACK
                        };
                        let font = (FONT, size)
                            .into_font()
                            .color(&ink)
                            .pos(Pos::new(HPos::Center, VPos::Center));
                        let text = if v.is_finite() {
                            format!("{v:.2}")
                        } else {
                            "NaN".into()
                        };
                        Text::new(text, (c as f64, r as f64), font)
                    },
                ))?;
            }
            colour_bar(&bar, -1.0, 1.0, diverging, "correlation", label_area)
        },
    )
}
