//! The tracker's time series (docs/spec.md §15 "Tracking", `navcal track --plot`): one panel
//! per tracked parameter, its estimate with the ±σ band against time and, when known, its
//! true value.
//!
//! A tracked value moves by arcseconds on a mounting of tens of degrees, so each panel shows
//! the deviation from a reference (the mean truth, else the mean estimate) named in its
//! axis label, angles in arcsec: plain values would all read "30" on the ticks.

use std::path::Path;

use plotters::prelude::*;

use super::{
    input_error, render, tick_label, ticked, Area, Axis, DrawResult, PlotError, FONT,
    SERIES_COLOURS,
};

/// Colour of the truth curve.
const TRUTH_COLOUR: RGBColor = RGBColor(20, 20, 20);

/// One tracked parameter over the batches, in its display unit (`deg`, `mm`, `px`, …).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedSeries {
    /// The file field (`pitch_deg`, `focal_mm`): the panel's title.
    pub field: String,
    pub unit: String,
    pub values: Vec<f64>,
    pub sigmas: Vec<f64>,
    /// The true value at each batch's time, when known.
    pub truth: Option<Vec<f64>>,
}

/// How a panel's values are shown: `(v − reference)·scale` in `unit`.
struct Shown {
    reference: f64,
    scale: f64,
    unit: &'static str,
}

impl Shown {
    fn of(s: &TrackedSeries) -> Self {
        let mean = |v: &[f64]| {
            let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            if f.is_empty() {
                0.0
            } else {
                f.iter().sum::<f64>() / f.len() as f64
            }
        };
        let reference = mean(s.truth.as_deref().unwrap_or(&s.values));
        if s.unit == "deg" {
            Self {
                reference,
                scale: 3600.0,
                unit: "arcsec",
            }
        } else {
            Self {
                reference,
                scale: 1.0,
                unit: "",
            }
        }
    }

    fn y(&self, v: f64) -> f64 {
        (v - self.reference) * self.scale
    }

    fn label(&self, s: &TrackedSeries) -> String {
        let unit = if self.unit.is_empty() {
            s.unit.as_str()
        } else {
            self.unit
        };
        // Six decimals: 0.004″ of a reference in degrees.
        format!("{} − {:.6} {} ({unit})", s.field, self.reference, s.unit)
    }
}

/// One panel per series, stacked, time `t` (one per batch, in `time_label`'s unit) on x:
/// the estimate as a line, the ±σ band shaded, the truth as a dark line labelled "truth".
/// Each panel is titled by its field, so the file has one `<text>` with each field name.
/// The σ band and lines are clipped to the panel, whose y range leaves out values beyond
/// 10⁶ (the start-up prior's σ).
pub fn plot_track(
    t: &[f64],
    series: &[TrackedSeries],
    time_label: &str,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    check_lengths(t, series, path)?;
    let x = Axis::fit(false, t.iter().copied(), 0.02, false);
    let panel_height = 280;
    let size = (1000, 60 + panel_height * series.len() as u32);
    let panels = Panels {
        t,
        x: &x,
        time_label,
    };
    render(path, size, |root| {
        let body = root.titled(title, (FONT, 22))?;
        let areas = body.split_evenly((series.len(), 1));
        for (k, (s, area)) in series.iter().zip(&areas).enumerate() {
            panels.draw(area, s, SERIES_COLOURS[k % SERIES_COLOURS.len()])?;
        }
        Ok(())
    })
}

/// Something to plot, and every series one value, σ and truth per batch time.
fn check_lengths(t: &[f64], series: &[TrackedSeries], path: &Path) -> Result<(), PlotError> {
    if series.is_empty() {
        return Err(input_error(path, "no tracked parameter to plot".into()));
    }
    if t.is_empty() {
        return Err(input_error(path, "no batch to plot".into()));
    }
    for s in series {
        let truth_len = s.truth.as_ref().map_or(t.len(), Vec::len);
        if s.values.len() != t.len() || s.sigmas.len() != t.len() || truth_len != t.len() {
            return Err(input_error(
                path,
                format!(
                    "{}: {} values, {} σ, {truth_len} truths for {} times",
                    s.field,
                    s.values.len(),
                    s.sigmas.len(),
                    t.len()
                ),
            ));
        }
    }
    Ok(())
}

/// A panel's curves in shown units: the ±σ band's edges and the truth (empty when unknown).
struct PanelCurves {
    upper: Vec<(f64, f64)>,
    lower: Vec<(f64, f64)>,
    truth: Vec<(f64, f64)>,
}

/// What every panel shares: the batch times, their axis and its label.
struct Panels<'a> {
    t: &'a [f64],
    x: &'a Axis,
    time_label: &'a str,
}

impl Panels<'_> {
    fn curves(&self, s: &TrackedSeries, shown: &Shown) -> PanelCurves {
        let t = self.t;
        let at = |i: usize, v: f64| (t[i], shown.y(v));
        PanelCurves {
            upper: (0..t.len())
                .map(|i| at(i, s.values[i] + s.sigmas[i]))
                .collect(),
            lower: (0..t.len())
                .map(|i| at(i, s.values[i] - s.sigmas[i]))
                .collect(),
            truth: s
                .truth
                .iter()
                .flat_map(|v| v.iter().enumerate().map(|(i, &v)| at(i, v)))
                .collect(),
        }
    }

    /// One series' panel: the ±σ band, the estimate, the truth when known, the legend.
    fn draw(&self, area: &Area<'_>, s: &TrackedSeries, colour: RGBColor) -> DrawResult {
        let (t, x) = (self.t, self.x);
        let shown = Shown::of(s);
        let at = |i: usize, v: f64| (t[i], shown.y(v));
        let PanelCurves {
            upper,
            lower,
            truth,
        } = self.curves(s, &shown);
        let y = Axis::fit(
            false,
            upper
                .iter()
                .chain(&lower)
                .chain(&truth)
                .map(|p| p.1)
                // Start-up σ (the prior) would flatten every later wiggle.
                .filter(|v| v.abs() < 1e6),
            0.05,
            false,
        );
        let mut chart = ChartBuilder::on(area)
            .caption(&s.field, (FONT, 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(75)
            .build_cartesian_2d(ticked(x.lo, x.hi, x.ticks()), ticked(y.lo, y.hi, y.ticks()))?;
        chart
            .configure_mesh()
            .bold_line_style(RGBColor(225, 225, 225))
            .x_desc(self.time_label)
            .y_desc(shown.label(s))
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_label(*v))
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 13))
            .draw()?;
        let clip = |p: &(f64, f64)| (p.0, p.1.clamp(y.lo, y.hi));
        let band: Vec<(f64, f64)> = upper
            .iter()
            .chain(lower.iter().rev())
            .map(clip)
            .filter(|p| p.1.is_finite())
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                band,
                colour.mix(0.25).filled(),
            )))?
            .label("±σ")
            .legend(move |(lx, ly)| {
                Rectangle::new([(lx, ly - 5), (lx + 20, ly + 5)], colour.mix(0.25).filled())
            });
        chart
            .draw_series(LineSeries::new(
                (0..t.len())
                    .map(|i| at(i, s.values[i]))
                    .filter(|p| p.1.is_finite()),
                colour.stroke_width(2),
            ))?
            .label("tracked")
            .legend(move |(lx, ly)| {
                PathElement::new(vec![(lx, ly), (lx + 20, ly)], colour.stroke_width(2))
            });
        if !truth.is_empty() {
            chart
                .draw_series(LineSeries::new(
                    truth.iter().copied().filter(|p| p.1.is_finite()),
                    TRUTH_COLOUR.stroke_width(1),
                ))?
                .label("truth")
                .legend(|(lx, ly)| {
                    PathElement::new(vec![(lx, ly), (lx + 20, ly)], TRUTH_COLOUR.stroke_width(1))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 12))
            .draw()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(field: &str, truth: bool) -> TrackedSeries {
        let values: Vec<f64> = (0..50)
            .map(|i| 30.0 + 0.005 * (i as f64 * 0.2).cos())
            .collect();
        TrackedSeries {
            field: field.into(),
            unit: "deg".into(),
            truth: truth.then(|| values.iter().map(|v| v + 1e-4).collect()),
            sigmas: vec![1e-3; values.len()],
            values,
        }
    }

    /// One panel per parameter (its field as a panel title), the truth curve with its
    /// legend in each, the arcsec deviation on y; a path that cannot be written is the
    /// error naming it.
    #[test]
    fn one_panel_per_parameter_with_the_truth() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("track.svg");
        let t: Vec<f64> = (0..50).map(|i| 60.0 * i as f64).collect();
        let s = [
            series("pitch_deg", true),
            series("roll_deg", true),
            series("yaw_deg", true),
        ];
        plot_track(&t, &s, "t (s)", "three angles", &path).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        for f in ["pitch_deg", "roll_deg", "yaw_deg"] {
            // plotters writes a text's content on its own line.
            assert_eq!(svg.matches(&format!(">\n{f}\n</text>")).count(), 1, "{f}");
        }
        assert_eq!(svg.matches(">\ntruth\n</text>").count(), 3);
        assert_eq!(svg.matches(">\ntracked\n</text>").count(), 3);
        assert_eq!(svg.matches("(arcsec)").count(), 3);
        // The truth curves: one dark polyline per panel.
        assert_eq!(
            svg.matches("stroke=\"#141414\"").count(),
            3 + 3,
            "lines and legends"
        );

        let no_truth = dir.path().join("plain.svg");
        plot_track(&t, &[series("pitch_deg", false)], "t (s)", "", &no_truth).unwrap();
        let svg = std::fs::read_to_string(&no_truth).unwrap();
        assert_eq!(svg.matches(">\ntruth\n</text>").count(), 0);

        let bad = dir.path().join("missing").join("track.svg");
        let e = plot_track(&t, &s, "t (s)", "", &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing/track.svg"), "{e}");
        let e = plot_track(&t[..3], &s, "t (s)", "", &path)
            .unwrap_err()
            .to_string();
        assert!(e.contains("pitch_deg: 50 values"), "{e}");
    }
}
