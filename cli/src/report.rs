//! What `calibrate` tells a person on stderr once the solve is done: per stage the verdict in
//! words, iterations, residual RMS per axis in pixels and arcseconds (and the whitened value,
//! labelled, when σ's weight the run) and the scaled condition number; then every parameter
//! with its formal 1-σ and unit — external angles in degrees with σ in arcseconds, internal
//! parameters in the model's own units, as the calibration file's `formal` section gives
//! them. The numbers come from the run and its calibration file; this module only words them.

use navcal_io::calib_file::Calibration;
use navcal_models::problems::CalibrationProblem;
use navcal_pipeline::residuals::ResidualRms;
use navcal_pipeline::{CalibrateConfig, CalibrationRun};

/// The stage verdicts, then the parameters, on stderr.
pub fn print_outcome(
    run: &CalibrationRun,
    cfg: &CalibrateConfig,
    focal_px: f64,
    calib: &Calibration,
) {
    for line in stage_lines(run, cfg, focal_px)
        .into_iter()
        .chain(parameter_lines(run, calib))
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
            format!(
                "stage {name}: {} after {iterations}; residual rms per axis{after} {:.4} px = {:.4} arcsec{whitened}; scaled condition number {cond}",
                s.termination, rms.px, rms.arcsec
            )
        })
        .collect()
}

/// A header and one line per parameter: value, formal 1-σ and unit.
pub fn parameter_lines(run: &CalibrationRun, calib: &Calibration) -> Vec<String> {
    let params = CalibrationProblem::new(run.internal.as_ref(), 1.0).parameters_owned();
    let formal = calib
        .formal
        .as_ref()
        .map(|f| f.parameters.as_slice())
        .unwrap_or(&[]);
    let width = params.iter().map(|p| p.name.len()).max().unwrap_or(0);
    let mut lines = vec!["parameters (value ± formal 1-σ):".to_string()];
    for (p, &x) in params.iter().zip(&run.summary.x) {
        let sd = formal.iter().find(|f| f.name == p.name).map(|f| f.std_dev);
        let (value, sd_text) = if p.group == "external" {
            // The calibration file's external σ is in degrees.
            let v = format!("{:.9} deg", x.to_degrees());
            (v, sd.map(|s| format!("{:.3} arcsec", s * 3600.0)))
        } else {
            let v = format!("{x:.9e} {}", p.unit);
            (v, sd.map(|s| format!("{s:.3e} {}", p.unit)))
        };
        let uncertainty = match sd_text {
            Some(s) => format!("± {s}"),
            None => "(held fixed)".into(),
        };
        lines.push(format!("  {:width$} = {value} {uncertainty}", p.name));
    }
    lines
}
