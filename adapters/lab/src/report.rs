//! The report folder of `experiment paper` and `run`: `report.md`, `results.json`, the
//! focal-plane maps (the paper's figures 4 and 5) and accuracy-versus-images curves as SVG,
//! and the table printed on the terminal (also kept in `docs/results.md`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::experiment::{paper_claims, Evaluated, PaperReport};
use crate::plots::{plot_accuracy_curves, plot_focal_plane_map, AccuracyMetric};
use crate::prediction::point_from_bound;
use navcal_sim::evaluate::{AccuracyPoint, FocalPlaneMap};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("writing {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] crate::plots::PlotError),
}

fn write(path: &Path, text: &str) -> Result<(), ReportError> {
    navcal_io::atomic::write_atomic(path, text).map_err(|source| ReportError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn find<'a>(r: &'a PaperReport, id: &str) -> Option<&'a Evaluated> {
    r.experiments.iter().find(|e| e.id == id)
}

/// Curve point for a given image count, formatted.
fn curve_at(e: &Evaluated, n: usize) -> String {
    e.curve
        .iter()
        .find(|p| p.images == n)
        .map(|p| format!("{:.3}", p.map_max_arcsec))
        .unwrap_or_else(|| "–".into())
}

/// The side-by-side table (markdown), navcal's numbers beside the paper's.
pub fn paper_table(r: &PaperReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Simulation: {} calibration images, {} stars ({:.2} per image), {} check stars; {:.1} s in all.\n",
        r.calibration_images, r.calibration_rows, r.stars_per_image, r.check_stars, r.seconds
    );
    let _ = writeln!(s, "| run | what | pitch ° | roll ° | yaw ° | map max \" | map RMS \" | map mean \" | map max px | check mean \" (eq. 26) | check RMS \" | check max \" | paper's claim |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for e in &r.experiments {
        let claim = match e.id.as_str() {
            "E1" => format!("max < {}\"", paper_claims::E1_MAX_ARCSEC),
            "E2" => {
                let [p, q, y] = paper_claims::E2_EXTERNAL_DEG;
                format!(
                    "max {}\"; angles ({p}, {q}, {y})",
                    paper_claims::E2_MAX_ARCSEC
                )
            }
            "E3" => {
                let [p, q, y] = paper_claims::E3_EXTERNAL_DEG;
                format!("map like E2's; angles ({p}, {q}, {y})")
            }
            _ => "(not in the paper)".into(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {:.6} | {:.6} | {:.6} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} |",
            e.id,
            e.title,
            e.mounting_deg[0],
            e.mounting_deg[1],
            e.mounting_deg[2],
            e.map.max_arcsec,
            e.map.rms_arcsec,
            e.map.mean_arcsec,
            e.map.max_px,
            e.check.mean_arcsec,
            e.check.rms_arcsec,
            e.check.max_arcsec,
            claim
        );
    }
    let _ = writeln!(s, "\nAccuracy versus number of images (focal-plane max error, arcsec; – = too few stars for the free parameters):\n");
    let counts: Vec<usize> = r
        .experiments
        .iter()
        .flat_map(|e| {
            e.curve
                .iter()
                .map(|p| p.images)
                .chain(e.curve_skipped.iter().map(|k| k.0))
        })
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let _ = write!(s, "| run |");
    for n in &counts {
        let _ = write!(s, " {n} |");
    }
    let _ = writeln!(s);
    let _ = write!(s, "|---|");
    for _ in &counts {
        let _ = write!(s, "---|");
    }
    let _ = writeln!(s);
    for e in &r.experiments {
        let _ = write!(s, "| {} |", e.id);
        for &n in &counts {
            let _ = write!(s, " {} |", curve_at(e, n));
        }
        let _ = writeln!(s);
    }
    s
}

/// E1/E2 (paper's unit weights and navcal's attitude-aware weighting) per number of images
/// beside the Cramér-Rao bound and the unit-weight prediction of the same data.
pub fn bound_table(r: &PaperReport) -> String {
    let mut s = String::new();
    if r.bound_curve.is_empty() {
        return s;
    }
    let at = |id: &str, n: usize| -> (String, String) {
        find(r, id)
            .and_then(|e| e.curve.iter().find(|p| p.images == n))
            .map(|p| {
                (
                    format!("{:.3}", p.map_rms_arcsec),
                    format!("{:.3}", p.map_max_arcsec),
                )
            })
            .unwrap_or_else(|| ("–".into(), "–".into()))
    };
    let stat = |b: Option<navcal_sim::crb::BoundStats>| -> (String, String) {
        b.map(|b| {
            (
                format!("{:.3}", b.expected_rms_arcsec),
                format!("{:.3}", b.expected_max_arcsec),
            )
        })
        .unwrap_or_else(|| ("–".into(), "–".into()))
    };
    let _ = writeln!(
        s,
        "Focal-plane map RMS and max error (arcsec) of this run's E2 (the paper's unit weights) and \
         E2-navcal (per-image attitude error eliminated) beside the linearised Cramér-Rao bound \
         of the same data and the unit-weight estimator's predicted accuracy (sandwich \
         covariance), as expected values E[RMS], E[max] (`crb.rs`, docs/accuracy.md). One \
         noise seed: a single run's map RMS scatters by about ±45 % around its expectation, \
         so the ratio to the bound is established by `navcal study mc --seeds 50` \
         (docs/accuracy.md §2), not by this table.\n"
    );
    let _ = writeln!(s, "| images | E2 RMS | E2 max | E2-navcal RMS | E2-navcal max | bound E[RMS] | bound E[max] | unit-weight E[RMS] | unit-weight E[max] |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for p in &r.bound_curve {
        let (a, b) = at("E2", p.images);
        let (c, d) = at("E2-navcal", p.images);
        let (e, f) = stat(p.bound);
        let (g, h) = stat(p.unit_weight);
        let _ = writeln!(
            s,
            "| {} | {a} | {b} | {c} | {d} | {e} | {f} | {g} | {h} |",
            p.images
        );
    }
    s
}

/// Table 3 beside navcal's E2 coefficients (a6↔a7 and b6↔b7 swapped back, docs/spec.md §7).
pub fn table3(r: &PaperReport) -> String {
    let mut s = String::new();
    let Some(e2) = find(r, "E2") else {
        return s;
    };
    if e2.internal_raw.len() != 20 {
        return s;
    }
    let _ = writeln!(
        s,
        "In the paper's raw convention (monomials of centred pixels, x³ up to ~1.7e7), not the \
scaled one `navcal calibrate` prints and files (monomials of x/hx, y/hy in [−1, 1]; \
docs/spec.md §3.3): raw = scaled / (hx^i hy^j).\n"
    );
    let _ = writeln!(
        s,
        "| coefficient | navcal E2 | paper table 3 (a6↔a7, b6↔b7 swapped to eq. 11's order) |"
    );
    let _ = writeln!(s, "|---|---|---|");
    let swap = |i: usize| match i {
        6 => 7,
        7 => 6,
        i => i,
    };
    for i in 0..10 {
        let _ = writeln!(
            s,
            "| a{i} | {:+.7e} | {:+.7e} |",
            e2.internal_raw[i].1,
            paper_claims::TABLE3_A[swap(i)]
        );
    }
    for i in 0..10 {
        let _ = writeln!(
            s,
            "| b{i} | {:+.7e} | {:+.7e} |",
            e2.internal_raw[10 + i].1,
            paper_claims::TABLE3_B[swap(i)]
        );
    }
    s
}

const EXPLANATION: &str = r#"## Why navcal's numbers differ from the paper's

* **The paper's 0.2" (E1) and 0.3" (E2) worst-pixel errors are not reachable by its own
  method under its own noise model.** The attitude error (3" per axis) is drawn once per
  image and is common to all ~5 stars of that image. Its average over N images, 3"/√N per
  axis, is a floor that no estimator removes, and unit-weight least squares (the paper's
  estimator) also lets it leak into the polynomial's low-order terms. A linearised
  Cramér-Rao analysis of this geometry (docs/spec.md §7) puts the best achievable focal-plane RMS
  near 0.14" (worst pixel ≈ 0.24") and the unit-weight estimator near 0.24" RMS (worst
  pixel ≈ 0.75"). The E1/E2 rows above are the paper's method implemented faithfully, on one
  noise seed: their worst-pixel error is of that expected size (it scatters from seed to
  seed: the worst of ~4000 grid pixels is a noisy statistic), not 0.2"–0.3". Nothing was
  tuned to approach the paper's figures.
* **The E2 external angles** do not match table 3's (30.028841, 19.997071, 14.987725): no
  reading of table 2 with eq. 10 reproduces them (docs/spec.md §7). The external step absorbs part
  of the internal error, and how it splits a small rotation between the mounting and the
  polynomial's constant and linear terms does not matter for the line of sight. Judge E2
  by the focal-plane map.
* **E3** keeps E2's internal model and re-estimates the mounting; its map looks like E2's
  because the remaining error is E2's internal residual, as the paper says.
* **The navcal rows** model the attitude error as one small rotation per image with a 3"
  prior, eliminated image by image (Schur complement; memory stays constant). That is the
  estimator the Cramér-Rao bound describes, and it is why those rows are better than the
  paper's method on the same data.
* **Units**: one pixel of this camera subtends 2.063" (21 µm / 2100 mm), not the "about
  4 arcsec" the paper states; "px" columns divide arcseconds by that nominal IFOV.
"#;

/// Why E1 and E2 give the same map, with this run's numbers: how many significant digits
/// their focal-plane RMS and max share, and how the pictures tell them apart. Empty when
/// either is missing.
pub fn e1_e2_note(r: &PaperReport) -> String {
    let (Some(e1), Some(e2)) = (find(r, "E1"), find(r, "E2")) else {
        return String::new();
    };
    let digits = |a: f64, b: f64| {
        if a == b {
            16.0
        } else {
            (-((a - b).abs() / a.abs().max(b.abs())).log10()).floor()
        }
    };
    let same = digits(e1.map.rms_arcsec, e2.map.rms_arcsec)
        .min(digits(e1.map.max_arcsec, e2.map.max_arcsec));
    let mut s = String::new();
    let _ = write!(
        s,
        "* **E1 and E2** give focal-plane maps of RMS {:.6}\" and {:.6}\", max {:.6}\" and \
{:.6}\"",
        e1.map.rms_arcsec, e2.map.rms_arcsec, e1.map.max_arcsec, e2.map.max_arcsec
    );
    if same >= 5.0 {
        let _ = write!(
            s,
            ": the same to {same:.0} significant digits. That is expected, not a slip: the \
cubic's constant and linear terms are, to first order, a small rotation of the camera, so \
E2's internal stage absorbs whatever mounting error its external stage left, and the line \
of sight of every pixel comes out as in E1, where the mounting was known. (The mounting \
angles differ; the map, which is what a user gets, does not.) The same holds for \
E1-navcal and E2-navcal. In the accuracy pictures E2 is drawn as rings around E1's dots \
(E2-navcal around E1-navcal's), the legend saying so."
        );
    } else {
        let _ = write!(
            s,
            ": they differ from the {:.0}th significant digit.",
            same + 1.0
        );
    }
    s.push('\n');
    s
}

/// Write `report.md`, `results.json` and the SVG pictures into `dir`; returns the files.
pub fn write_paper_report(r: &PaperReport, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut out = ReportFiles::default();
    let json = navcal_io::nonfinite::to_string_pretty(r)
        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    let p = dir.join("results.json");
    write(&p, &json)?;
    out.files.push(p);
    focal_plane_maps(r, dir, &mut out)?;
    accuracy_curves(r, dir, &mut out)?;
    let p = dir.join("report.md");
    write(&p, &report_markdown(r, &out.pictures))?;
    out.files.push(p);
    Ok(out.files)
}

/// The files written so far and the pictures `report.md` shows (title, file), in order.
#[derive(Default)]
struct ReportFiles {
    files: Vec<PathBuf>,
    pictures: Vec<(String, String)>,
}

/// Each experiment's focal-plane error map as SVG and as CSV.
fn focal_plane_maps(r: &PaperReport, dir: &Path, out: &mut ReportFiles) -> Result<(), ReportError> {
    for e in &r.experiments {
        if let Some(map) = &e.focal_plane {
            let name = format!("map-{}.svg", e.id.to_lowercase());
            let p = dir.join(&name);
            plot_focal_plane_map(map, &format!("{}: {}", e.id, e.title), &p)?;
            out.pictures
                .push((format!("Focal-plane error map, {}", e.id), name));
            out.files.push(p);
            let csv = dir.join(format!("map-{}.csv", e.id.to_lowercase()));
            write(&csv, &map_csv(map))?;
            out.files.push(csv);
        }
    }
    Ok(())
}

/// A focal-plane map as CSV, one row per grid node.
fn map_csv(map: &FocalPlaneMap) -> String {
    let mut text = String::from("s,l,error_arcsec,dx_arcsec,dy_arcsec\n");
    let ns = map.samples.len();
    for (k, v) in map.error_arcsec.iter().enumerate() {
        let _ = writeln!(
            text,
            "{},{},{:.6e},{:.6e},{:.6e}",
            map.samples[k % ns],
            map.lines[k / ns],
            v,
            map.dx_arcsec[k],
            map.dy_arcsec[k]
        );
    }
    text
}

type Series = Vec<(String, Vec<AccuracyPoint>)>;

/// The bound's and the unit-weight estimator's predicted accuracy per number of images.
fn prediction_series(r: &PaperReport) -> Series {
    vec![
        (
            "Cramér-Rao bound, E[·]".into(),
            r.bound_curve
                .iter()
                .filter_map(|p| p.bound.map(|b| point_from_bound(p.images, &b)))
                .collect(),
        ),
        (
            "unit-weight prediction, E[·]".into(),
            r.bound_curve
                .iter()
                .filter_map(|p| p.unit_weight.map(|b| point_from_bound(p.images, &b)))
                .collect(),
        ),
    ]
}

/// The accuracy-versus-images curves: map max (with the paper's claims), map RMS (both with
/// the predictions) and check-star mean.
fn accuracy_curves(r: &PaperReport, dir: &Path, out: &mut ReportFiles) -> Result<(), ReportError> {
    let series: Series = r
        .experiments
        .iter()
        .filter(|e| !e.curve.is_empty())
        .map(|e| (e.id.clone(), e.curve.clone()))
        .collect();
    let predictions = prediction_series(r);
    for (metric, name, title) in [
        (
            AccuracyMetric::MapMax,
            "accuracy-map-max.svg",
            "Focal-plane max error vs number of images",
        ),
        (
            AccuracyMetric::MapRms,
            "accuracy-map-rms.svg",
            "Focal-plane RMS error vs number of images",
        ),
        (
            AccuracyMetric::CheckMean,
            "accuracy-check-mean.svg",
            "Check-star mean error (eq. 26) vs number of images",
        ),
    ] {
        let p = dir.join(name);
        let refs = if metric == AccuracyMetric::MapMax {
            vec![
                (
                    "paper E1 claim 0.2\"".to_string(),
                    paper_claims::E1_MAX_ARCSEC,
                ),
                (
                    "paper E2 claim 0.3\"".to_string(),
                    paper_claims::E2_MAX_ARCSEC,
                ),
            ]
        } else {
            vec![]
        };
        let mut all = series.clone();
        if metric != AccuracyMetric::CheckMean {
            all.extend(predictions.iter().filter(|p| !p.1.is_empty()).cloned());
        }
        plot_accuracy_curves(&all, metric, &refs, true, title, &p)?;
        out.pictures.push((title.to_string(), name.to_string()));
        out.files.push(p);
    }
    Ok(())
}

/// `report.md`: the tables, the explanation and the pictures.
fn report_markdown(r: &PaperReport, pictures: &[(String, String)]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# navcal — the paper's experiments (docs/spec.md §7)\n");
    let _ = writeln!(
        md,
        "Generated by `navcal experiment paper`. Scenario seed {}, {} calibration images.\n",
        r.scenario.seed, r.scenario.images
    );
    md.push_str(&paper_table(r));
    md.push('\n');
    let bt = bound_table(r);
    if !bt.is_empty() {
        let _ = writeln!(md, "## Against the Cramér-Rao bound\n");
        md.push_str(&bt);
        md.push('\n');
    }
    md.push_str(EXPLANATION);
    md.push_str(&e1_e2_note(r));
    let t3 = table3(r);
    if !t3.is_empty() {
        let _ = writeln!(md, "\n## E2 coefficients beside table 3\n");
        md.push_str(&t3);
    }
    let _ = writeln!(md, "\n## Pictures\n");
    for (title, file) in pictures {
        let _ = writeln!(md, "### {title}\n\n![{title}]({file})\n");
    }
    md
}
