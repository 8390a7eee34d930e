//! SVG figures (navcal_lab::plots): each writes a well-formed SVG holding its title, the
//! expected number of data elements at the expected places, survives NaN input, and
//! reports an unwritable path by name.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use navcal_lab::plots::*;
use navcal_sim::evaluate::{AccuracyPoint, FocalPlaneMap, MapStats};

/// Attributes of every `<tag …>` element, in document order.
fn elements(svg: &str, tag: &str) -> Vec<HashMap<String, String>> {
    let open = format!("<{tag} ");
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(start) = rest.find(&open) {
        let body = &rest[start + open.len()..];
        let end = body.find('>').expect("unterminated tag");
        let mut attrs = HashMap::new();
        let mut a = &body[..end];
        while let Some(eq) = a.find("=\"") {
            let key = a[..eq].trim().to_string();
            let after = &a[eq + 2..];
            let close = after.find('"').expect("unterminated attribute");
            attrs.insert(key, after[..close].to_string());
            a = &after[close + 1..];
        }
        out.push(attrs);
        rest = &body[end..];
    }
    out
}

fn num(e: &HashMap<String, String>, key: &str) -> f64 {
    e[key]
        .parse()
        .unwrap_or_else(|_| panic!("attribute {key}={:?}", e[key]))
}

/// Reads the file and checks the SVG frame: one root element, balanced text elements.
fn read_svg(path: &Path) -> String {
    let svg = std::fs::read_to_string(path).expect("plot written");
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<svg").count(), 1);
    assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
    svg
}

fn fill_count(rects: &[HashMap<String, String>], colour: String) -> usize {
    rects
        .iter()
        .filter(|r| r.get("fill") == Some(&colour))
        .count()
}

/// SVG spelling of a colour, as plotters writes it.
fn hex(c: plotters::style::RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// docs/spec.md §7's grid for a 512 px detector: 0, 8, …, 504, 511.
fn spec_grid() -> Vec<f64> {
    (0..64).map(|k| (8 * k) as f64).chain([511.0]).collect()
}

/// Map whose error grows with the line index only: 0 on line 0 up to `top` on the last.
fn line_ramp_map(top: f64) -> FocalPlaneMap {
    let samples = spec_grid();
    let lines = spec_grid();
    let (ns, nl) = (samples.len(), lines.len());
    let mut error = Vec::new();
    for j in 0..nl {
        for _ in 0..ns {
            error.push(top * j as f64 / (nl - 1) as f64);
        }
    }
    let n = error.len();
    FocalPlaneMap {
        samples,
        lines,
        dx_arcsec: vec![0.1; n],
        dy_arcsec: vec![0.0; n],
        error_arcsec: error,
        stats: MapStats {
            points: n,
            max_arcsec: top,
            rms_arcsec: 0.5,
            mean_arcsec: 0.4,
            max_px: top / 2.063,
            rms_px: 0.5 / 2.063,
            mean_px: 0.4 / 2.063,
            ifov_arcsec: 2.063,
        },
    }
}

fn dir() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

#[test]
fn colour_scales_hit_their_anchors() {
    let v0 = viridis(0.0);
    let v1 = viridis(1.0);
    assert_eq!((v0.0, v0.1, v0.2), (68, 1, 84));
    assert_eq!((v1.0, v1.1, v1.2), (253, 231, 37));
    // Viridis gets lighter monotonically (its point).
    let luma = |t: f64| {
        let c = viridis(t);
        0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64
    };
    for k in 0..100 {
        assert!(
            luma((k + 1) as f64 / 100.0) >= luma(k as f64 / 100.0) - 0.5,
            "t = {k}%"
        );
    }
    let w = diverging(0.5);
    assert_eq!((w.0, w.1, w.2), (247, 247, 247));
    assert!(diverging(0.0).2 > diverging(0.0).0, "negative end is blue");
    assert!(diverging(1.0).0 > diverging(1.0).2, "positive end is red");
    let g = viridis(f64::NAN);
    assert_eq!(
        (g.0, g.1, g.2),
        (MISSING_COLOUR.0, MISSING_COLOUR.1, MISSING_COLOUR.2)
    );
}

#[test]
fn focal_plane_map_has_one_cell_per_node_with_line_zero_on_top() {
    let d = dir();
    let path = d.path().join("map.svg");
    let map = line_ramp_map(0.8);
    plot_focal_plane_map(&map, "E1 internal only", &path).unwrap();
    let svg = read_svg(&path);
    assert!(svg.contains("E1 internal only"));
    assert!(svg.contains("max 0.8 arcsec"), "stats line");
    assert!(svg.contains("error (arcsec)"), "colour-bar label");
    let rects = elements(&svg, "rect");
    let cells = 65 * 65;
    // Background, colour-bar frame: a few non-data rects at most.
    assert!(
        rects.len() >= cells + COLOUR_BAR_STEPS && rects.len() <= cells + COLOUR_BAR_STEPS + 4,
        "{} rects",
        rects.len()
    );
    // Line 0 (error 0, the darkest colour) is one full row at the top, the last line
    // (the largest error, the lightest) one full row at the bottom.
    let dark = hex(viridis(0.0));
    let light = hex(viridis(1.0));
    let ys = |c: &str| -> Vec<f64> {
        rects
            .iter()
            .filter(|r| r["fill"] == c)
            .map(|r| num(r, "y"))
            .collect()
    };
    let (top, bottom) = (ys(&dark), ys(&light));
    assert_eq!(top.len(), 65);
    assert_eq!(bottom.len(), 65);
    let top_max = top.iter().copied().fold(f64::MIN, f64::max);
    let bottom_min = bottom.iter().copied().fold(f64::MAX, f64::min);
    assert!(
        top_max < bottom_min,
        "line 0 at the top: {top_max} vs {bottom_min}"
    );
    // Cells tile the plot: the row's widths add up to the plot width without gaps.
    let row: Vec<&HashMap<String, String>> = rects.iter().filter(|r| r["fill"] == dark).collect();
    let mut xs: Vec<(f64, f64)> = row.iter().map(|r| (num(r, "x"), num(r, "width"))).collect();
    xs.sort_by(|a, b| a.0.total_cmp(&b.0));
    for w in xs.windows(2) {
        assert_eq!(w[0].0 + w[0].1, w[1].0, "adjacent cells share an edge");
    }
    assert_eq!(fill_count(&rects, hex(MISSING_COLOUR)), 0);
}

#[test]
fn focal_plane_map_draws_nan_cells_grey() {
    let d = dir();
    let path = d.path().join("map_nan.svg");
    let mut map = line_ramp_map(0.8);
    map.error_arcsec[3] = f64::NAN;
    map.error_arcsec[100] = f64::INFINITY;
    map.stats.max_arcsec = f64::NAN;
    plot_focal_plane_map(&map, "with holes", &path).unwrap();
    let svg = read_svg(&path);
    let rects = elements(&svg, "rect");
    assert_eq!(fill_count(&rects, hex(MISSING_COLOUR)), 2);
    assert!(rects.len() >= 65 * 65 + COLOUR_BAR_STEPS);
    // All-NaN map still draws (all grey) instead of failing on an empty range.
    map.error_arcsec.iter_mut().for_each(|v| *v = f64::NAN);
    plot_focal_plane_map(&map, "all missing", &path).unwrap();
    let rects = elements(&read_svg(&path), "rect");
    assert_eq!(fill_count(&rects, hex(MISSING_COLOUR)), 65 * 65);
}

#[test]
fn focal_plane_map_rejects_a_bad_layout_naming_the_file() {
    let d = dir();
    let path = d.path().join("bad.svg");
    let mut map = line_ramp_map(0.8);
    map.error_arcsec.pop();
    let err = plot_focal_plane_map(&map, "bad", &path).unwrap_err();
    assert!(matches!(err, PlotError::Input { .. }), "{err}");
    assert!(err.to_string().contains("bad.svg"), "{err}");
    assert!(!path.exists(), "nothing written on bad input");
}

/// Tail and tip of each arrow, in SVG pixels: arrows are the only five-point polylines
/// (shaft out, barb, back, barb); axes and grid lines have two points.
fn arrows(svg: &str) -> Vec<((f64, f64), (f64, f64))> {
    elements(svg, "polyline")
        .iter()
        .filter_map(|e| {
            let pts: Vec<(f64, f64)> = e["points"]
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            (pts.len() == 5).then(|| (pts[0], pts[1]))
        })
        .collect()
}

/// Polylines stroked in the colour of series `k`.
fn series_lines(svg: &str, k: usize) -> usize {
    let colours = ["#1F77B4", "#FF7F0E", "#2CA02C"];
    elements(svg, "polyline")
        .iter()
        .filter(|e| e.get("stroke").map(String::as_str) == Some(colours[k]))
        .count()
}

#[test]
fn error_vectors_point_along_sample_and_line() {
    let d = dir();
    let path = d.path().join("vec.svg");
    let mut map = line_ramp_map(0.8);
    // Uniform +dx: every arrow points right, none up or down.
    plot_focal_plane_vectors(&map, "vectors +dx", &path).unwrap();
    let svg = read_svg(&path);
    assert!(svg.contains("vectors +dx"));
    let a = arrows(&svg);
    // 65 nodes → stride 5: 0, 5, …, 60 and the last node, 14 per axis.
    assert_eq!(a.len(), 14 * 14);
    let lens: Vec<f64> = a.iter().map(|(t, h)| h.0 - t.0).collect();
    for ((t, h), len) in a.iter().zip(&lens) {
        assert!(h.0 > t.0 && (h.1 - t.1).abs() <= 1.0, "{t:?} -> {h:?}");
        assert!((len - lens[0]).abs() <= 1.0, "equal vectors, equal arrows");
    }
    // Uniform +dy points down the image (line grows downwards); NaN and zero vectors are
    // left out.
    map.dx_arcsec.iter_mut().for_each(|v| *v = 0.0);
    map.dy_arcsec.iter_mut().for_each(|v| *v = 0.2);
    map.dy_arcsec[0] = f64::NAN; // node (0, 0), on the subgrid
    map.dy_arcsec[5] = 0.0; // node (5, 0), on the subgrid
    map.dy_arcsec[1] = f64::NAN; // node (1, 0), not on the subgrid
    plot_focal_plane_vectors(&map, "vectors +dy", &path).unwrap();
    let a = arrows(&read_svg(&path));
    assert_eq!(a.len(), 14 * 14 - 2);
    for (t, h) in &a {
        assert!(h.1 > t.1 && (h.0 - t.0).abs() <= 1.0, "{t:?} -> {h:?}");
    }
}

fn point(images: usize, map_max: f64) -> AccuracyPoint {
    AccuracyPoint {
        images,
        map_max_arcsec: map_max,
        map_rms_arcsec: map_max / 3.0,
        map_mean_arcsec: map_max / 4.0,
        check_mean_arcsec: map_max / 5.0,
        check_rms_arcsec: map_max / 4.5,
        check_max_arcsec: map_max * 1.1,
    }
}

fn circles(svg: &str) -> Vec<(f64, f64)> {
    elements(svg, "circle")
        .iter()
        .map(|c| (num(c, "cx"), num(c, "cy")))
        .collect()
}

#[test]
fn accuracy_curves_place_points_on_log_axes() {
    let d = dir();
    let path = d.path().join("acc.svg");
    let counts = [1usize, 10, 100, 1000];
    let unit: Vec<AccuracyPoint> = counts
        .iter()
        .map(|&n| point(n, 8.0 / (n as f64).sqrt()))
        .collect();
    let weighted: Vec<AccuracyPoint> = counts
        .iter()
        .map(|&n| point(n, 4.0 / (n as f64).sqrt()))
        .collect();
    let series = vec![
        ("unit weight".to_string(), unit),
        ("attitude-aware".to_string(), weighted),
    ];
    let refs = vec![
        ("paper claim".to_string(), 0.2),
        ("Cramer-Rao bound".to_string(), 0.14),
    ];
    plot_accuracy_curves(
        &series,
        AccuracyMetric::MapMax,
        &refs,
        true,
        "E2 accuracy",
        &path,
    )
    .unwrap();
    let svg = read_svg(&path);
    for text in [
        "E2 accuracy",
        "unit weight",
        "attitude-aware",
        "paper claim (0.2 arcsec)",
        "Cramer-Rao bound (0.14 arcsec)",
        "number of images",
        AccuracyMetric::MapMax.axis_label(),
    ] {
        assert!(svg.contains(text), "missing {text:?}");
    }
    let c = circles(&svg);
    assert_eq!(c.len(), 8, "one marker per point");
    // Decades of images are equally spaced; the metric falls by √10 per decade, also
    // equally spaced on the log y axis; the second series sits log10(2) decades lower.
    let (a, b) = c.split_at(4);
    let dx = a[1].0 - a[0].0;
    let dy = a[1].1 - a[0].1;
    assert!(dx > 50.0 && dy > 20.0, "{a:?}");
    for k in 1..4 {
        assert!((a[k].0 - a[k - 1].0 - dx).abs() <= 1.5, "{a:?}");
        assert!((a[k].1 - a[k - 1].1 - dy).abs() <= 1.5, "{a:?}");
        assert!((b[k].0 - a[k].0).abs() <= 1.0);
    }
    // dy pixels per half decade → log10(2) decades is 2·log10(2)·dy pixels.
    let shift = 2.0 * 2f64.log10() * dy;
    assert!(
        (b[0].1 - a[0].1 - shift).abs() <= 1.5,
        "{} vs {shift}",
        b[0].1 - a[0].1
    );
    // Per series one line plus one legend sample.
    assert_eq!((series_lines(&svg, 0), series_lines(&svg, 1)), (2, 2));
}

#[test]
fn a_series_identical_to_an_earlier_one_is_drawn_as_rings_and_says_so() {
    // The paper's E1 and E2 agree to 7 digits: drawn plainly, E1 vanished under E2.
    let d = dir();
    let path = d.path().join("same.svg");
    let counts = [10usize, 100, 1000];
    let e2: Vec<AccuracyPoint> = counts.iter().map(|&n| point(n, 3.0 / n as f64)).collect();
    let mut e1 = e2.clone();
    for p in &mut e1 {
        p.map_max_arcsec *= 1.0 + 1e-7;
    }
    let other: Vec<AccuracyPoint> = counts.iter().map(|&n| point(n, 9.0 / n as f64)).collect();
    let series = vec![
        ("E2".to_string(), e2),
        ("E1".to_string(), e1),
        ("other".to_string(), other),
    ];
    plot_accuracy_curves(&series, AccuracyMetric::MapMax, &[], true, "t", &path).unwrap();
    let svg = read_svg(&path);
    let all = elements(&svg, "circle");
    assert_eq!(all.len(), 9, "one marker per point");
    let radius = |c: &HashMap<String, String>| num(c, "r");
    // E2's and the distinct series' dots are filled, r = 4; E1's are rings, r = 8, on E2's.
    let (rings, dots): (Vec<_>, Vec<_>) = all.iter().partition(|c| radius(c) > 6.0);
    assert_eq!((rings.len(), dots.len()), (3, 6), "{all:?}");
    for r in &rings {
        assert_eq!(r.get("fill").map(String::as_str), Some("none"), "{r:?}");
        assert!(
            dots.iter()
                .any(|d| (num(d, "cx") - num(r, "cx")).abs() < 1.0
                    && (num(d, "cy") - num(r, "cy")).abs() < 1.0),
            "a ring around a dot: {r:?}"
        );
    }
    assert!(
        svg.contains("E1 (= E2 on every point)"),
        "the legend says so"
    );
    assert!(!svg.contains("other (="), "a distinct series is not marked");
}

#[test]
fn accuracy_curves_skip_unplaceable_points() {
    let d = dir();
    let path = d.path().join("acc_nan.svg");
    let counts = [1usize, 2, 5, 10, 20];
    let mut pts: Vec<AccuracyPoint> = counts.iter().map(|&n| point(n, 3.0 / n as f64)).collect();
    pts[2].map_rms_arcsec = f64::NAN;
    let zero = vec![point(1, 0.0), point(2, 0.5)];
    let series = vec![
        ("holes".to_string(), pts),
        ("zero".to_string(), zero),
        ("empty".to_string(), vec![]),
    ];
    let refs = vec![("bad".to_string(), f64::NAN)];
    // Linear y: the zero is plotted, the NaN is not and breaks the line in two.
    plot_accuracy_curves(
        &series,
        AccuracyMetric::MapRms,
        &refs,
        false,
        "linear",
        &path,
    )
    .unwrap();
    let svg = read_svg(&path);
    assert_eq!(circles(&svg).len(), 4 + 2);
    // Lines: "holes" runs of 2 and 2, "zero" one run, "empty" none; plus a legend
    // sample each.
    let lines: Vec<usize> = (0..3).map(|k| series_lines(&svg, k)).collect();
    assert_eq!(lines, vec![2 + 1, 1 + 1, 1]);
    assert!(!svg.contains("bad ("), "a NaN reference is not drawn");
    // Log y: the zero cannot be placed either.
    plot_accuracy_curves(&series, AccuracyMetric::MapRms, &refs, true, "log", &path).unwrap();
    let svg = read_svg(&path);
    assert_eq!(circles(&svg).len(), 4 + 1);
    // No series at all still gives a (blank) chart.
    plot_accuracy_curves(
        &[],
        AccuracyMetric::CheckMean,
        &[],
        true,
        "nothing yet",
        &path,
    )
    .unwrap();
    assert!(read_svg(&path).contains("nothing yet"));
}

fn bar_rects(svg: &str) -> Vec<HashMap<String, String>> {
    let blue = hex(plotters::style::RGBColor(70, 130, 180));
    elements(svg, "rect")
        .into_iter()
        .filter(|r| r["fill"] == blue)
        .collect()
}

#[test]
fn bars_are_proportional_and_skip_missing_values() {
    let d = dir();
    let path = d.path().join("bars.svg");
    let labels: Vec<String> = ["pinhole", "strict", "cubic", "quartic"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    plot_bars(
        &labels,
        &[1.0, 2.0, 3.0, f64::NAN],
        false,
        "max error (arcsec)",
        "Map error per model",
        &path,
    )
    .unwrap();
    let svg = read_svg(&path);
    for text in [
        "Map error per model",
        "max error (arcsec)",
        "pinhole",
        "quartic",
        "n/a",
    ] {
        assert!(svg.contains(text), "missing {text:?}");
    }
    let bars = bar_rects(&svg);
    assert_eq!(bars.len(), 3);
    let h: Vec<f64> = bars.iter().map(|r| num(r, "height")).collect();
    // Bars stand on the same baseline, heights in ratio 1:2:3 (to a pixel).
    let base: Vec<f64> = bars
        .iter()
        .map(|r| num(r, "y") + num(r, "height"))
        .collect();
    assert!(base.iter().all(|b| (b - base[0]).abs() <= 0.5), "{base:?}");
    // Pixel rounding of each edge: within 1 px per unit of the multiple.
    assert!(
        (h[1] - 2.0 * h[0]).abs() <= 2.0 && (h[2] - 3.0 * h[0]).abs() <= 3.0,
        "{h:?}"
    );

    // Log y: condition numbers over decades; zero and NaN get no bar; heights are
    // linear in log10 above the common floor.
    let labels: Vec<String> = (0..8).map(|k| format!("combination {k}")).collect();
    let values = [1e2, 1e4, 1e6, 0.0, f64::NAN, 1e8, 1e3, 1e5];
    plot_bars(
        &labels,
        &values,
        true,
        "condition number",
        "Conditioning",
        &path,
    )
    .unwrap();
    let svg = read_svg(&path);
    assert!(svg.contains("combination 7"));
    let bars = bar_rects(&svg);
    assert_eq!(bars.len(), 6);
    let top: Vec<f64> = bars.iter().map(|r| num(r, "y")).collect();
    // Tops of 1e2, 1e4, 1e6 are equally spaced.
    assert!(
        ((top[0] - top[1]) - (top[1] - top[2])).abs() <= 1.5,
        "{top:?}"
    );
    assert!(top[0] - top[1] > 20.0);
    assert_eq!(svg.matches("n/a").count(), 2);

    let err = plot_bars(&labels, &values[..3], false, "y", "t", &path).unwrap_err();
    assert!(
        matches!(err, PlotError::Input { .. }) && err.to_string().contains("bars.svg"),
        "{err}"
    );
}

#[test]
fn correlation_heatmap_has_cells_names_and_values() {
    let d = dir();
    let path = d.path().join("corr.svg");
    let names: Vec<String> = ["pitch", "roll", "yaw"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let m = [1.0, -0.5, 0.2, -0.5, 1.0, f64::NAN, 0.2, f64::NAN, 1.0];
    plot_matrix_heatmap(&names, &m, "Parameter correlations", &path).unwrap();
    let svg = read_svg(&path);
    for text in [
        "Parameter correlations",
        "pitch",
        "roll",
        "yaw",
        "-0.50",
        "0.20",
        "1.00",
        "correlation",
    ] {
        assert!(svg.contains(text), "missing {text:?}");
    }
    let rects = elements(&svg, "rect");
    assert!(
        rects.len() >= 9 + COLOUR_BAR_STEPS && rects.len() <= 9 + COLOUR_BAR_STEPS + 4,
        "{}",
        rects.len()
    );
    assert_eq!(fill_count(&rects, hex(diverging(1.0))), 3, "diagonal");
    assert_eq!(fill_count(&rects, hex(MISSING_COLOUR)), 2, "NaN pair");
    // Row 0 on top: the diagonal's cells go down and to the right.
    let red = hex(diverging(1.0));
    let diag: Vec<(f64, f64)> = rects
        .iter()
        .filter(|r| r["fill"] == red)
        .map(|r| (num(r, "x"), num(r, "y")))
        .collect();
    assert!(
        diag[0].0 < diag[1].0
            && diag[1].0 < diag[2].0
            && diag[0].1 < diag[1].1
            && diag[1].1 < diag[2].1,
        "{diag:?}"
    );

    let err = plot_matrix_heatmap(&names, &m[..8], "t", &path).unwrap_err();
    assert!(matches!(err, PlotError::Input { .. }), "{err}");
}

#[test]
fn unwritable_paths_are_named_in_the_error() {
    let d = dir();
    let bad: PathBuf = d.path().join("no_such_dir").join("figure.svg");
    let map = line_ramp_map(0.5);
    let labels = vec!["a".to_string()];
    let results = [
        plot_focal_plane_map(&map, "t", &bad),
        plot_focal_plane_vectors(&map, "t", &bad),
        plot_accuracy_curves(
            &[("s".into(), vec![point(1, 1.0)])],
            AccuracyMetric::CheckRms,
            &[],
            true,
            "t",
            &bad,
        ),
        plot_bars(&labels, &[1.0], false, "y", "t", &bad),
        plot_matrix_heatmap(&labels, &[1.0], "t", &bad),
    ];
    for r in results {
        let err = r.unwrap_err();
        assert!(matches!(err, PlotError::Write { .. }), "{err}");
        let msg = err.to_string();
        assert!(
            msg.contains("no_such_dir") && msg.contains("figure.svg"),
            "{msg}"
        );
    }
}
