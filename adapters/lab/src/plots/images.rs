//! Figures of the front half (docs/images.md): a crop of a star image with its detections
//! circled and their catalog ids written beside them, and centroid error against SNR for
//! both centroiders with the Cramér–Rao bound.
//!
//! plotters' SVG backend embeds a bitmap only with its `bitmap_encoder` feature, which pulls
//! in the `image` crate to encode PNG; for one small crop the pixels are drawn as
//! rectangles instead (a grey level each), which keeps the workspace's dependencies as they
//! are and the file a few hundred kB.

use std::path::Path;

use navcal_images::extract::accuracy::Accuracy;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{input_error, render, ticked, titled, Axis, PlotError, FONT, SERIES_COLOURS};

/// A grey crop of an image, binned: `pixels` row by row (`width` cells per row), each cell
/// the mean of `bin` × `bin` image pixels, its top-left pixel at (`s0`, `l0`) in image
/// coordinates.
pub struct Crop<'a> {
    pub pixels: &'a [f32],
    pub width: usize,
    pub s0: usize,
    pub l0: usize,
    pub bin: usize,
}

/// A detection to mark: its centroid and its label (catalog id, or empty when unidentified).
pub struct Mark {
    pub s: f64,
    pub l: f64,
    pub label: String,
}

/// The crop in grey (square-root stretch between the median and the brightest pixel, so
/// faint stars show), each detection circled (green identified, red not) with its label.
pub fn plot_detections(
    crop: &Crop<'_>,
    marks: &[Mark],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let (w, h) = (crop.width, crop.pixels.len() / crop.width.max(1));
    if w == 0 || h == 0 || w * h != crop.pixels.len() {
        return Err(input_error(
            path,
            format!("crop of {} pixels is not {w} wide", crop.pixels.len()),
        ));
    }
    let mut sorted: Vec<f32> = crop
        .pixels
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    sorted.sort_by(f32::total_cmp);
    let lo = sorted[sorted.len() / 2] as f64;
    let hi = (*sorted.last().expect("non-empty") as f64).max(lo + 1.0);
    let b = crop.bin.max(1) as f64;
    let px = 640.0 / w.max(h) as f64;
    let size = ((w as f64 * px) as u32 + 90, (h as f64 * px) as u32 + 110);
    let (s0, l0) = (crop.s0 as f64 - 0.5, crop.l0 as f64 - 0.5);
    render(path, size, |root| {
        let body = titled(root, title, "")?;
        let mut chart = ChartBuilder::on(&body)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(s0..s0 + b * w as f64, l0 + b * h as f64..l0)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("sample s (px)")
            .y_desc("line l (px)")
            .label_style((FONT, 12))
            .draw()?;
        chart.draw_series(
            (0..h)
                .flat_map(|r| (0..w).map(move |c| (r, c)))
                .map(|(r, c)| {
                    let v = crop.pixels[r * w + c] as f64;
                    let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0).sqrt();
                    let g = (t * 255.0).round() as u8;
                    let (x, y) = (s0 + b * c as f64, l0 + b * r as f64);
                    Rectangle::new([(x, y), (x + b, y + b)], RGBColor(g, g, g).filled())
                }),
        )?;
        for m in marks {
            let colour = if m.label.is_empty() {
                RGBColor(230, 40, 40)
            } else {
                RGBColor(40, 220, 80)
            };
            chart.draw_series(std::iter::once(Circle::new(
                (m.s, m.l),
                (4.0 * px).max(9.0) as i32,
                colour.stroke_width(2),
            )))?;
            if !m.label.is_empty() {
                let font = (FONT, 14)
                    .into_font()
                    .color(&colour)
                    .pos(Pos::new(HPos::Left, VPos::Bottom));
                chart.draw_series(std::iter::once(Text::new(
                    m.label.clone(),
                    (m.s + 3.0 * b, m.l - 3.0 * b),
                    font,
                )))?;
            }
        }
        Ok(())
    })
}

/// Centroid error RMS per axis against SNR (log–log) for the PSF fit and the weighted
/// centroid, with the Cramér–Rao bound (position, flux, background) as a dashed line.
pub fn plot_centroid_accuracy(
    psf: &[Accuracy],
    weighted: &[Accuracy],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    if psf.is_empty() {
        return Err(input_error(path, "no SNR measured".into()));
    }
    let all = || psf.iter().chain(weighted);
    let x = Axis::fit(true, all().map(|a| a.snr), 0.05, false);
    let y = Axis::fit(true, all().flat_map(|a| [a.rms, a.bound_4]), 0.08, false);
    let pts = |v: &[Accuracy], f: fn(&Accuracy) -> f64| -> Vec<(f64, f64)> {
        v.iter()
            .filter_map(|a| Some((x.place(a.snr)?, y.place(f(a))?)))
            .collect()
    };
    render(path, (860, 600), |root| {
        let body = titled(root, title, "")?;
        let mut chart = ChartBuilder::on(&body)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(ticked(x.lo, x.hi, x.ticks()), ticked(y.lo, y.hi, y.ticks()))?;
        chart
            .configure_mesh()
            .bold_line_style(RGBColor(225, 225, 225))
            .x_desc("SNR")
            .y_desc("centroid error RMS per axis (px)")
            .x_label_formatter(&|v| x.label(*v))
            .y_label_formatter(&|v| y.label(*v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()?;
        let bound = pts(psf, |a| a.bound_4);
        chart
            .draw_series(DashedLineSeries::new(bound, 8, 5, BLACK.stroke_width(1)))?
            .label("Cramér–Rao bound (s, l, F, b)")
            .legend(|(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 20, ly)], BLACK));
        for (k, (name, v)) in [("PSF fit", psf), ("weighted centroid", weighted)]
            .into_iter()
            .enumerate()
        {
            let colour = SERIES_COLOURS[k];
            let p = pts(v, |a| a.rms);
            chart.draw_series(LineSeries::new(p.clone(), colour.stroke_width(2)))?;
            chart
                .draw_series(p.into_iter().map(|q| Circle::new(q, 4, colour.filled())))?
                .label(name)
                .legend(move |(lx, ly)| {
                    PathElement::new(vec![(lx, ly), (lx + 20, ly)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()?;
        Ok(())
    })
}
