//! What `calibrate` tells a person on stderr once the solve is done: per stage the verdict in
//! words, iterations, residual RMS per axis in pixels and arcseconds (and the whitened value,
//! labelled, when σ's weight the run) and the scaled condition number; then every parameter
//! with its formal 1-σ and unit — external angles in degrees with σ in arcseconds, internal
//! parameters in the unit the calibration file holds them in (the model says which:
//! `CameraModel::display_units`). The numbers come from the run; this module only words them.

use navcal_models::problems::CalibrationProblem;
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
                Some(w) => format!(", whitened {w:.4} (1 when the σ's are right)"),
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

/// A header and one line per parameter, `name (file field) = value ± σ`: value and formal
/// 1-σ in the unit of the calibration file's field (the model's
/// [`CalibrationProblem::display_units`]: degrees for the strict model's φ, ω, κ), external
/// σ's in arcseconds.
pub fn parameter_lines(run: &CalibrationRun) -> Vec<String> {
    let problem = CalibrationProblem::new(run.internal.as_ref(), 1.0);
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
    for ((((p, u), label), &x), sd) in params
        .iter()
        .zip(&units)
        .zip(&labels)
        .zip(&run.summary.x)
        .zip(formal)
    {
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
