//! Focal-plane figures (docs/spec.md §6; the paper's figures 4 and 5): the error heat map and the
//! error-vector field over the detector.

use std::path::Path;

use navcal_sim::evaluate::FocalPlaneMap;
use plotters::prelude::*;

use super::{
    cell_edges, check_map, colour_bar, colour_range, render, tick_label, ticked, titled, viridis,
    Axis, PlotError, FONT, MAX_ARROWS_PER_AXIS, MISSING_COLOUR,
};

/// Heat map of the focal-plane error (docs/spec.md §6; the paper's figures 4(a,b,d,e), 5(a)):
/// sample on x, line on y with line 0 at the top as in an image, one cell per grid node,
/// viridis colours from 0 to the largest error with a colour bar in arcsec, and the map's
/// max/RMS/mean under the title. Non-finite errors are drawn grey.
pub fn plot_focal_plane_map(
    map: &FocalPlaneMap,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let (ns, nl) = check_map(map, path, false)?;
    let xe = cell_edges(&map.samples);
    let ye = cell_edges(&map.lines);
    let (lo, hi) = colour_range(&map.error_arcsec);
    let st = &map.stats;
    let subtitle = format!(
        "max {} arcsec ({} px), RMS {} arcsec, mean {} arcsec",
        tick_label(st.max_arcsec),
        tick_label(st.max_px),
        tick_label(st.rms_arcsec),
        tick_label(st.mean_arcsec)
    );
    render(path, (820, 740), |root| {
        let body = titled(root, title, &subtitle)?;
        let (main, bar) = body.split_horizontally(body.dim_in_pixel().0 as i32 - 120);
        let x = Axis {
            log: false,
            lo: xe[0],
            hi: xe[ns],
        };
        let y = Axis {
            log: false,
            lo: ye[0],
            hi: ye[nl],
        };
        let mut chart = ChartBuilder::on(&main)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            // Reversed y range: line 0 at the top.
            .build_cartesian_2d(ticked(x.lo, x.hi, x.ticks()), ticked(y.hi, y.lo, y.ticks()))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("sample (px)")
            .y_desc("line (px)")
            .x_label_formatter(&|v| x.label(*v))
            .y_label_formatter(&|v| y.label(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()?;
        chart.draw_series(
            (0..nl)
                .flat_map(|j| (0..ns).map(move |i| (i, j)))
                .map(|(i, j)| {
                    let v = map.error_arcsec[j * ns + i];
                    let colour = if v.is_finite() {
                        viridis((v - lo) / (hi - lo))
                    } else {
                        MISSING_COLOUR
                    };
                    Rectangle::new([(xe[i], ye[j]), (xe[i + 1], ye[j + 1])], colour.filled())
                }),
        )?;
        colour_bar(&bar, lo, hi, viridis, "error (arcsec)", 40)
    })
}

/// Indices of about `MAX_ARROWS_PER_AXIS` evenly strided nodes, always with both ends.
fn subgrid(n: usize) -> Vec<usize> {
    let stride = n.div_ceil(MAX_ARROWS_PER_AXIS).max(1);
    let mut idx: Vec<usize> = (0..n).step_by(stride).collect();
    if idx.last() != Some(&(n - 1)) {
        idx.push(n - 1);
    }
    idx
}

/// Error vectors of the focal-plane map as arrows on a coarser subgrid (at most
/// [`MAX_ARROWS_PER_AXIS`] per axis, both edges included). Each arrow starts at its grid
/// node and has components `(dx_arcsec, dy_arcsec)` along (sample, line): the camera's x/y
/// axes are parallel to sample/line (docs/spec.md §2), and a direction error (dx, dy) moves the
/// calibrated projection of a star by about `F·(dx, dy)` pixels, so each arrow points from
/// a star's true image position to where the calibrated camera predicts it. The longest
/// arrow spans 0.9 of the subgrid spacing; the subtitle gives the scale. Nodes with a
/// non-finite or zero vector get no arrow (one `<polyline>` per arrow drawn).
pub fn plot_focal_plane_vectors(
    map: &FocalPlaneMap,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let (ns, nl) = check_map(map, path, true)?;
    let (is, js) = (subgrid(ns), subgrid(nl));
    let vectors: Vec<(f64, f64, f64, f64)> = js
        .iter()
        .flat_map(|&j| is.iter().map(move |&i| (i, j)))
        .map(|(i, j)| {
            let k = j * ns + i;
            (
                map.samples[i],
                map.lines[j],
                map.dx_arcsec[k],
                map.dy_arcsec[k],
            )
        })
        .filter(|&(_, _, dx, dy)| dx.is_finite() && dy.is_finite() && (dx != 0.0 || dy != 0.0))
        .collect();
    let longest = vectors.iter().map(|v| v.2.hypot(v.3)).fold(0.0, f64::max);
    let spacing = |nodes: &[f64], idx: &[usize]| {
        if idx.len() < 2 {
            1.0
        } else {
            (nodes[idx[idx.len() - 1]] - nodes[idx[0]]) / (idx.len() - 1) as f64
        }
    };
    let arrow_px = 0.9 * spacing(&map.samples, &is).min(spacing(&map.lines, &js));
    let px_per_arcsec = if longest > 0.0 {
        arrow_px / longest
    } else {
        0.0
    };
    let subtitle = format!(
        "largest error vector {} arcsec, drawn {} px long (map max {} arcsec)",
        tick_label(longest),
        tick_label(arrow_px),
        tick_label(map.stats.max_arcsec)
    );
    // Room for arrows leaving the edge nodes.
    let room = |nodes: &[f64]| {
        let half_cell = 0.5
            * cell_edges(nodes)
                .windows(2)
                .map(|w| w[1] - w[0])
                .fold(0.0, f64::max);
        let pad = arrow_px.max(half_cell);
        (nodes[0] - pad, nodes[nodes.len() - 1] + pad)
    };
    let (xs, ys) = (room(&map.samples), room(&map.lines));
    render(path, (760, 760), |root| {
        let body = titled(root, title, &subtitle)?;
        let x = Axis {
            log: false,
            lo: xs.0,
            hi: xs.1,
        };
        let y = Axis {
            log: false,
            lo: ys.0,
            hi: ys.1,
        };
        let mut chart = ChartBuilder::on(&body)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(ticked(x.lo, x.hi, x.ticks()), ticked(y.hi, y.lo, y.ticks()))?;
        chart
            .configure_mesh()
            .bold_line_style(RGBColor(225, 225, 225))
            .x_desc("sample (px)")
            .y_desc("line (px)")
            .x_label_formatter(&|v| x.label(*v))
            .y_label_formatter(&|v| y.label(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()?;
        chart.draw_series(vectors.iter().map(|&(s, l, dx, dy)| {
            let (ax, ay) = (dx * px_per_arcsec, dy * px_per_arcsec);
            let tip = (s + ax, l + ay);
            // Barbs: 30 % of the arrow, ±25° off its reversed direction.
            let (c, sn) = (25f64.to_radians().cos(), 25f64.to_radians().sin());
            let (bx, by) = (-0.3 * ax, -0.3 * ay);
            let barb1 = (tip.0 + c * bx - sn * by, tip.1 + sn * bx + c * by);
            let barb2 = (tip.0 + c * bx + sn * by, tip.1 - sn * bx + c * by);
            PathElement::new(vec![(s, l), tip, barb1, tip, barb2], BLACK.stroke_width(1))
        }))?;
        Ok(())
    })
}
