//! What `calibrate` tells a person on stderr once the solve is done: per stage the verdict in
//! words, iterations, residual RMS per axis in pixels and arcseconds (and the whitened value,
//! labelled, when σ's weight the run) and the scaled condition number; then every parameter
//! with its formal 1-σ and unit — external angles in degrees with σ in arcseconds, internal
//! parameters in the unit the calibration file holds them in (the model says which:
//! `CameraModel::display_units`). The numbers come from the run; this module only words them.

use navcal_models::problems::N_EXTERNAL;
use navcal_pipeline::residuals::ResidualRms;
use navcal_pipeline::{self as pipeline, CalibrateConfig, CalibrationRun};

/// The stage verdicts, then the parameters, on stderr.
pub fn print_outcome(run: &CalibrationRun, cfg: &CalibrateConfig, focal_px: f64) {
    for line in stage_lines(run, cfg, focal_px)
        .into_iter()
        .chain(parameter_lines(run))
    {
        eprintln!("navcal: {line}");
    }
}

/// One line per stage of the scheme.
pub fn stage_lines(run: &CalibrationRun, cfg: &CalibrateConfig, focal_px: f64) -> Vec<String> {
    run.summary
        .stages
        .iter()
        .map(|(name, s)| {
            let rms = ResidualRms::of(s, cfg, focal_px);
            // With the attitude nuisance the residuals are those left after each image's
            // estimated attitude correction, not the raw ones.
            let after = if cfg.attitude_sigma_arcsec.is_some() {
                " after the per-image attitude corrections"
            } else {
                ""
            };
            let whitened = match rms.whitened {
                Some(w) => format!(", whitened {w:.4} (1 when the σ's are right{})", assumed_sigma(cfg)),
                None => String::new(),
            };
            let cond = match &s.diagnostics {
                Some(d) => format!("{:.3e}", d.scaled_condition_number),
                None => "not available".into(),
            };
            let iterations = if s.iterations == 1 {
                "1 iteration".to_string()
            } else {
                format!("{} iterations", s.iterations)
            };
            // Rows of their own σ: only the whitened RMS means one number.
            let physical = if rms.px.is_finite() {
                format!(" {:.4} px = {:.4} arcsec", rms.px, rms.arcsec)
            } else {
                " (each row whitened by its own σ)".into()
            };
            format!(
                "stage {name}: {} after {iterations}; residual rms per axis{after}{physical}{whitened}; scaled condition number {cond}",
                s.termination
            )
        })
        .collect()
}

/// The centroid σ the whitening assumed when none was given (an attitude σ alone), named.
fn assumed_sigma(cfg: &CalibrateConfig) -> String {
    if cfg.centroid_sigma_px.is_none() && !cfg.centroid_sigma_from_file {
        format!(
            "; centroid σ {} px assumed: give --centroid-sigma-px",
            pipeline::residuals::DEFAULT_CENTROID_SIGMA_PX
        )
    } else {
        String::new()
    }
}

/// A header and one line per parameter, `name (file field) = value ± σ`: value and formal
/// 1-σ in the unit of the calibration file's field (the model's
/// `CalibrationProblem::display_units`: degrees for the strict model's φ, ω, κ), external
/// σ's in arcseconds.
pub fn parameter_lines(run: &CalibrationRun) -> Vec<String> {
    // The run's own problem: mounting, camera and the dependence coefficients.
    let problem = run.problem();
    let params = problem.parameters_owned();
    let units = problem.display_units();
    let formal = pipeline::formal_std_devs(run);
    let labels: Vec<String> = params
        .iter()
        .zip(&units)
        .map(|(p, u)| format!("{} ({})", p.name, u.field))
        .collect();
    let width = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let mut lines = vec!["parameters (value ± formal 1-σ):".to_string()];
    // A whole camera model held at its start (external-only) is one line, not one per
    // coefficient.
    let camera = problem.n_base() - N_EXTERNAL;
    let camera_held = (N_EXTERNAL..problem.n_base()).all(|i| formal[i].is_none());
    if run.internal.kind() == "polynomial" && !camera_held {
        lines.push(
            "  (polynomial coefficients in the scaled convention of the calibration file, \
docs/spec.md §3.3: tangent per monomial of u = x/hx, v = y/hy; the paper's raw-pixel \
coefficient of x^i y^j is the value / (hx^i hy^j))"
                .into(),
        );
    }
    for (i, ((((p, u), label), &x), sd)) in params
        .iter()
        .zip(&units)
        .zip(&labels)
        .zip(&run.summary.x)
        .zip(formal)
        .enumerate()
    {
        if camera_held && (N_EXTERNAL..problem.n_base()).contains(&i) {
            if i == N_EXTERNAL {
                lines.push(format!(
                    "  {} model: its {camera} parameters held fixed at their start values (in the calibration file)",
                    run.internal.kind()
                ));
            }
            continue;
        }
        let (value, sd_text) = if p.group == "external" {
            let v = format!("{:.9} {}", u.show(x), u.unit);
            (v, sd.map(|s| format!("{:.3} arcsec", u.show(s) * 3600.0)))
        } else {
            let v = format!("{:.9e} {}", u.show(x), u.unit);
            (v, sd.map(|s| format!("{:.3e} {}", u.show(s), u.unit)))
        };
        let uncertainty = match sd_text {
            Some(s) => format!("± {s}"),
            None => "(held fixed)".into(),
        };
        lines.push(format!("  {label:width$} = {value} {uncertainty}"));
    }
    lines
}
