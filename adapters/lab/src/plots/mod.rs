//! SVG figures for reports (docs/spec.md §6-§7; the paper's figures 4 and 5): focal-plane error
//! maps (heat map and error vectors), accuracy-versus-number-of-images curves, bar charts
//! (condition numbers, map errors per parameter combination) and correlation-matrix heat
//! maps.
//!
//! Every figure is rendered by plotters' SVG backend into memory and written in one go, so
//! a failed write leaves no half file and its error names the path. The SVG backend emits
//! `<text>` elements and sizes them with plotters' built-in estimate (the `ttf` feature is
//! off), so no system font library (fontconfig/freetype) is needed.
//!
//! All axes are plotters' linear `f64` ranges with tick positions chosen here; a
//! logarithmic axis plots `log10` of the values and labels its ticks with the values, which
//! keeps a single code path for linear and log plots. Values that cannot be placed —
//! non-finite, or non-positive on a log axis — are never drawn as numbers: heat-map cells
//! become grey ([`MISSING_COLOUR`]), curve points and bars are left out (a bar gets an
//! "n/a" mark).

use std::path::{Path, PathBuf};

use std::ops::Range;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use navcal_sim::evaluate::FocalPlaneMap;

mod accuracy;
mod bars;
mod focal_plane;
mod heatmap;
mod images;
mod thermal;
mod track;

pub use accuracy::{plot_accuracy_curves, AccuracyMetric};
pub use bars::plot_bars;
pub use focal_plane::{plot_focal_plane_map, plot_focal_plane_vectors};
pub use heatmap::plot_matrix_heatmap;
pub use images::{plot_centroid_accuracy, plot_detections, Crop, Mark};
pub use thermal::{plot_lines, Line};
pub use track::{plot_track, TrackedSeries};

/// Number of colour steps drawn in a colour bar (one `<rect>` each).
pub const COLOUR_BAR_STEPS: usize = 64;

/// Colour of heat-map cells whose value is not finite.
pub const MISSING_COLOUR: RGBColor = RGBColor(160, 160, 160);

/// Most error vectors drawn along one detector axis by [`plot_focal_plane_vectors`].
pub const MAX_ARROWS_PER_AXIS: usize = 16;

/// Errors of plotting; each names the output file.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plot `{path}`: bad input: {message}")]
    Input { path: PathBuf, message: String },
    #[error("plot `{path}`: drawing failed: {message}")]
    Draw { path: PathBuf, message: String },
    #[error("cannot write plot `{path}`: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type DrawResult = Result<(), DrawingAreaErrorKind<std::io::Error>>;

const FONT: &str = "sans-serif";

/// Line colours of curve series (matplotlib's "tab10"), reused cyclically.
const SERIES_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

const BAR_COLOUR: RGBColor = RGBColor(70, 130, 180);

/// Viridis sampled at t = 0, 1/8, …, 1 (matplotlib's table); perceptually uniform and
/// readable in grey, so the map's structure survives printing.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (72, 40, 120),
    (62, 73, 137),
    (49, 104, 142),
    (38, 130, 142),
    (31, 158, 137),
    (53, 183, 121),
    (110, 206, 88),
    (253, 231, 37),
];

/// Blue–white–red (ColorBrewer RdBu reversed) at t = 0, 1/4, …, 1: white is zero
/// correlation, so sign and size read at a glance.
const DIVERGING: [(u8, u8, u8); 5] = [
    (33, 102, 172),
    (103, 169, 207),
    (247, 247, 247),
    (239, 138, 98),
    (178, 24, 43),
];

fn interpolate(anchors: &[(u8, u8, u8)], t: f64) -> RGBColor {
    if !t.is_finite() {
        return MISSING_COLOUR;
    }
    let t = t.clamp(0.0, 1.0) * (anchors.len() - 1) as f64;
    let k = (t.floor() as usize).min(anchors.len() - 2);
    let f = t - k as f64;
    let (a, b) = (anchors[k], anchors[k + 1]);
    let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Viridis colour of `t` in [0, 1] (clamped); grey for a non-finite `t`.
pub fn viridis(t: f64) -> RGBColor {
    interpolate(&VIRIDIS, t)
}

/// Diverging blue–white–red colour of `t` in [0, 1] (clamped; 0.5 is white); grey for a
/// non-finite `t`.
pub fn diverging(t: f64) -> RGBColor {
    interpolate(&DIVERGING, t)
}

/// Renders into memory, then writes the file.
fn render<F>(path: &Path, size: (u32, u32), draw: F) -> Result<(), PlotError>
where
    F: for<'a, 'b> FnOnce(&'a Area<'b>) -> DrawResult,
{
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|_| draw(&root))
            .and_then(|_| root.present())
            .map_err(|e| PlotError::Draw {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
    }
    navcal_io::atomic::write_atomic(path, svg).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    })
}

fn input_error(path: &Path, message: String) -> PlotError {
    PlotError::Input {
        path: path.to_path_buf(),
        message,
    }
}

/// Short tick label: about three significant digits, no trailing zeros.
fn tick_label(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v.is_nan() { "NaN".into() } else { "0".into() };
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        let s = format!("{v:.1e}");
        return s.replace(".0e", "e");
    }
    let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// "Nice" ticks (1, 2, 5 × 10^k steps) inside `[lo, hi]`, about `target` of them.
fn linear_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * mag);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    // Integer multiples, so ticks read 0.3 rather than 0.30000000000000004.
    (first..=last).map(|k| k as f64 * step).collect()
}

/// Ticks of a log axis given in log10 units `[lo, hi]`, returned in log10 units.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let within = |p: f64| p >= lo - 1e-9 && p <= hi + 1e-9;
    let candidates: [(&[f64], usize); 3] = [
        (&[1.0], 3),
        (&[1.0, 2.0, 5.0], 2),
        (&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0], 2),
    ];
    for (mantissas, enough) in candidates {
        let ticks: Vec<f64> = (lo.floor() as i64..=hi.ceil() as i64)
            .flat_map(|d| {
                mantissas
                    .iter()
                    .map(move |m| (m * 10f64.powi(d as i32)).log10())
            })
            .filter(|p| within(*p))
            .collect();
        if ticks.len() >= enough {
            return ticks;
        }
    }
    // Less than a factor of two between the ends: plain value ticks.
    linear_ticks(10f64.powf(lo), 10f64.powf(hi), 4)
        .into_iter()
        .filter(|v| *v > 0.0)
        .map(f64::log10)
        .collect()
}

/// A linear `f64` axis with ticks chosen here (plotters' own key points cannot be told to
/// sit on decades of a log10 axis or on bar indices). `from > to` reverses the axis.
#[derive(Clone)]
struct Ticked {
    from: f64,
    to: f64,
    ticks: Vec<f64>,
}

fn ticked(from: f64, to: f64, ticks: Vec<f64>) -> Ticked {
    Ticked { from, to, ticks }
}

impl Ranged for Ticked {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        RangedCoordf64::from(self.from..self.to).map(v, limit)
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        // No light (minor) mesh lines; `x_labels(0)` hides an axis whose labels are drawn
        // by hand (rotated names).
        if hint.weight().allow_light_points() || hint.max_num_points() == 0 {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.from..self.to
    }
}

/// One axis: linear, or log10 of the values.
#[derive(Clone, Debug)]
struct Axis {
    log: bool,
    /// Range in plot units (log10 of the value on a log axis).
    lo: f64,
    hi: f64,
}

impl Axis {
    /// Plot coordinate of a value, if it can be placed on this axis.
    fn place(&self, v: f64) -> Option<f64> {
        place(self.log, v)
    }

    /// Axis covering `values` with `pad` (fraction of the span) on each side; a linear
    /// axis over non-negative data starts at zero when `from_zero`.
    fn fit(log: bool, values: impl Iterator<Item = f64>, pad: f64, from_zero: bool) -> Axis {
        let (mut lo, mut hi) = values
            .filter_map(|v| place(log, v))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        if lo > hi {
            (lo, hi) = (0.0, 1.0);
        } else if hi - lo <= 1e-12 * lo.abs().max(1.0) {
            let d = if log || lo == 0.0 {
                0.5
            } else {
                0.1 * lo.abs()
            };
            (lo, hi) = (lo - d, hi + d);
        }
        let span = hi - lo;
        let zero_floor = !log && from_zero && lo >= 0.0;
        lo = if zero_floor { 0.0 } else { lo - pad * span };
        hi += pad * span;
        Axis { log, lo, hi }
    }

    fn ticks(&self) -> Vec<f64> {
        if self.log {
            log_ticks(self.lo, self.hi)
        } else {
            linear_ticks(self.lo, self.hi, 6)
        }
    }

    fn label(&self, p: f64) -> String {
        tick_label(if self.log { 10f64.powf(p) } else { p })
    }
}

fn place(log: bool, v: f64) -> Option<f64> {
    if !v.is_finite() {
        None
    } else if log {
        (v > 0.0).then(|| v.log10())
    } else {
        Some(v)
    }
}

/// Cell edges around grid nodes: midpoints between neighbours, half a spacing beyond the
/// ends, so every node sits at the centre of its cell.
fn cell_edges(nodes: &[f64]) -> Vec<f64> {
    let n = nodes.len();
    if n == 1 {
        return vec![nodes[0] - 0.5, nodes[0] + 0.5];
    }
    let mut e = Vec::with_capacity(n + 1);
    e.push(nodes[0] - 0.5 * (nodes[1] - nodes[0]));
    e.extend(nodes.windows(2).map(|w| 0.5 * (w[0] + w[1])));
    e.push(nodes[n - 1] + 0.5 * (nodes[n - 1] - nodes[n - 2]));
    e
}

fn check_grid(path: &Path, name: &str, nodes: &[f64]) -> Result<(), PlotError> {
    if nodes.is_empty() {
        return Err(input_error(path, format!("the map has no {name}")));
    }
    if nodes.iter().any(|v| !v.is_finite()) || nodes.windows(2).any(|w| w[1] <= w[0]) {
        return Err(input_error(
            path,
            format!("map {name} must be finite and strictly increasing"),
        ));
    }
    Ok(())
}

/// Validates a map's layout; returns (samples, lines).
fn check_map(map: &FocalPlaneMap, path: &Path, vectors: bool) -> Result<(usize, usize), PlotError> {
    check_grid(path, "samples", &map.samples)?;
    check_grid(path, "lines", &map.lines)?;
    let n = map.samples.len() * map.lines.len();
    let mut fields = vec![("error_arcsec", map.error_arcsec.len())];
    if vectors {
        fields.push(("dx_arcsec", map.dx_arcsec.len()));
        fields.push(("dy_arcsec", map.dy_arcsec.len()));
    }
    for (name, len) in fields {
        if len != n {
            return Err(input_error(
                path,
                format!(
                    "{name} has {len} values, expected {} samples x {} lines = {n}",
                    map.samples.len(),
                    map.lines.len()
                ),
            ));
        }
    }
    Ok((map.samples.len(), map.lines.len()))
}

/// Colour range over the finite values, from zero when all are non-negative.
fn colour_range(values: &[f64]) -> (f64, f64) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((0.0f64, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if hi > lo {
        (lo, hi)
    } else {
        (lo, lo + 1.0)
    }
}

/// Vertical colour bar for values `lo..hi`, its plot area aligned with a main chart that
/// has a 10 px margin and a `bottom` px bottom label area.
fn colour_bar(
    area: &Area,
    lo: f64,
    hi: f64,
    cmap: fn(f64) -> RGBColor,
    label: &str,
    bottom: u32,
) -> DrawResult {
    let ticks = linear_ticks(lo, hi, 6);
    let mut chart = ChartBuilder::on(area)
        .margin_top(10)
        .margin_bottom(10)
        .margin_left(8)
        .x_label_area_size(bottom)
        .set_label_area_size(LabelAreaPosition::Right, 70)
        .build_cartesian_2d(0.0..1.0, ticked(lo, hi, ticks))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .y_label_formatter(&|v| tick_label(*v))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()?;
    let n = COLOUR_BAR_STEPS;
    chart.draw_series((0..n).map(|k| {
        let v0 = lo + (hi - lo) * k as f64 / n as f64;
        let v1 = lo + (hi - lo) * (k + 1) as f64 / n as f64;
        let colour = cmap((k as f64 + 0.5) / n as f64);
        Rectangle::new([(0.0, v0), (1.0, v1)], colour.filled())
    }))?;
    chart.plotting_area().draw(&Rectangle::new(
        [(0.0, lo), (1.0, hi)],
        BLACK.stroke_width(1),
    ))?;
    Ok(())
}

/// Title, then a smaller subtitle line; returns the area below both.
fn titled<'b>(
    area: &Area<'b>,
    title: &str,
    subtitle: &str,
) -> Result<Area<'b>, DrawingAreaErrorKind<std::io::Error>> {
    let below = area.titled(title, (FONT, 22))?;
    if subtitle.is_empty() {
        Ok(below)
    } else {
        below.titled(subtitle, (FONT, 15))
    }
}

/// Bottom label room, px, for names written downwards.
fn rotated_label_room(labels: &[String]) -> u32 {
    let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as u32;
    (longest * 7 + 20).min(260)
}

/// Names of the integer x positions 0, 1, … written downwards from just below the x
/// axis at `y_axis`. By hand, because plotters centres rotated tick labels on the tick,
/// which pushes half of each name up into the plot.
fn draw_rotated_x_labels<Y: Ranged<ValueType = f64>>(
    root: &Area,
    chart: &ChartContext<SVGBackend, Cartesian2d<Ticked, Y>>,
    labels: &[String],
    y_axis: f64,
) -> DrawResult {
    let style = (FONT, 13)
        .into_font()
        .transform(FontTransform::Rotate90)
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (i, label) in labels.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(i as f64, y_axis));
        root.draw(&Text::new(label.as_str(), (px, py + 6), style.clone()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(1234.0), "1234");
        assert_eq!(tick_label(12.5), "12.5");
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(1e7), "1e7");
    }

    #[test]
    fn ticks_cover_ranges() {
        let t = linear_ticks(0.0, 1.0, 5);
        assert_eq!(t.len(), 6, "{t:?}");
        assert!(
            (t[1] - 0.2).abs() < 1e-12 && (t[5] - 1.0).abs() < 1e-12,
            "{t:?}"
        );
        let l = log_ticks(0.0, 3.0);
        assert_eq!(l.len(), 4);
        let l = log_ticks(0.1, 0.9);
        assert!(l.len() >= 2, "{l:?}");
        let l = log_ticks(0.0, 0.1);
        assert!(l.len() >= 2, "{l:?}");
    }
}
