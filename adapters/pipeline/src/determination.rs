//! What a converged run did not determine from the stars (docs/spec.md §11.1): under the
//! per-image attitude term, a common rotation of every image is the same as a common error
//! of every attitude, so the mounting rests on the attitude prior alone (its mean over the
//! images), to about σ_att/√images. A converged solve with a loose prior therefore returns a
//! mounting its data did not measure; this module says so, with the numbers.

use crate::residuals::{ResidualRms, ARCSEC_PER_RAD};
use crate::{formal_std_devs, CalibrateConfig, CalibrationRun};

/// A mounting σ this many times the per-axis residual RMS (and above
/// [`MOUNTING_SIGMA_FLOOR_ARCSEC`]) is reported: the mounting is then known worse than
/// the position of a handful of single stars.
pub const MOUNTING_SIGMA_RATIO: f64 = 10.0;
/// Below this a mounting σ is never worth a warning, whatever the residuals.
pub const MOUNTING_SIGMA_FLOOR_ARCSEC: f64 = 1.0;
/// The prior is what limits the mounting when its own bound σ_att/√images is at least this
/// fraction of the mounting's σ; a σ far above that bound comes from the stars' geometry
/// (a narrow field measures the twist about the boresight poorly), not from the prior.
pub const PRIOR_SHARE: f64 = 0.3;

/// The warning for a free mounting that the attitude prior, not the stars, determined: its
/// formal σ per angle, how they compare with the residuals and with the prior's bound over
/// `images` images, and what would bound it. `None` without the attitude term, when no angle
/// is free, when the σ's are small, or when the prior is not what limits them.
pub fn mounting_prior_warning(
    run: &CalibrationRun,
    cfg: &CalibrateConfig,
    focal_px: f64,
    images: u64,
) -> Option<String> {
    let sigma_att = cfg.attitude_sigma_arcsec?;
    let prior_bound = sigma_att / (images.max(1) as f64).sqrt();
    let names: Vec<String> = run
        .problem()
        .parameters_owned()
        .into_iter()
        .map(|p| p.name)
        .collect();
    let sd = formal_std_devs(run);
    let angles: Vec<(&str, f64)> = ["pitch", "roll", "yaw"]
        .into_iter()
        .filter_map(|a| {
            let i = names.iter().position(|n| n == a)?;
            Some((a, sd[i]? * ARCSEC_PER_RAD))
        })
        .collect();
    let worst = angles.iter().map(|(_, s)| *s).fold(0.0, f64::max);
    let (_, last) = run.summary.stages.last()?;
    let rms = ResidualRms::of(last, cfg, focal_px).arcsec;
    let bar = if rms.is_finite() {
        (MOUNTING_SIGMA_RATIO * rms).max(MOUNTING_SIGMA_FLOOR_ARCSEC)
    } else {
        MOUNTING_SIGMA_FLOOR_ARCSEC
    };
    if angles.is_empty() || worst.is_nan() || worst <= bar || prior_bound < PRIOR_SHARE * worst {
        return None;
    }
    let listed: Vec<String> = angles
        .iter()
        .map(|(a, s)| format!("{a} ± {s:.1}″"))
        .collect();
    let compared = if rms.is_finite() {
        format!(
            ", {:.0}× the residual RMS of {rms:.3}″ per axis",
            worst / rms
        )
    } else {
        String::new()
    };
    Some(format!(
        "the mounting is not determined by the stars: {}{compared}. Under the per-image attitude term a common rotation of every image is a common attitude error, so the mounting rests on the attitude prior, about {sigma_att}″/√{images} = {prior_bound:.1}″ (--attitude-sigma-arcsec averaged over the images); give the ADCS's real attitude σ, more images, or hold the mounting (--fix pitch,roll,yaw) at a known value",
        listed.join(", ")
    ))
}

/// A whitened RMS this far above 1 means the stated σ's do not describe the residuals.
pub const WHITENED_WARN: f64 = 2.0;

/// The warning for residuals far larger than the σ's the run was weighted by: what the
/// whitened RMS says and the likeliest cause (the attitude error, when it is not modelled;
/// else σ's that are too small or a model that misses something). `None` when the run is
/// not weighted or its whitened RMS is near 1.
pub fn whitened_warning(
    run: &CalibrationRun,
    cfg: &CalibrateConfig,
    focal_px: f64,
) -> Option<String> {
    let (_, last) = run.summary.stages.last()?;
    let w = ResidualRms::of(last, cfg, focal_px).whitened?;
    if w.is_nan() {
        return None;
    }
    if w < 1.0 / WHITENED_WARN {
        return Some(format!(
            "the residuals are only {w:.3}× the σ's they were weighted by (whitened RMS {w:.4}, 1 when the σ's are right): the σ's are too large (a centroid σ in the wrong unit?), so the formal σ's are scaled down by it and an attitude prior weighs too little against the stars"
        ));
    }
    if w <= WHITENED_WARN {
        return None;
    }
    let sigmas = if cfg.centroid_sigma_from_file {
        "the rows' own sigma_s, sigma_l"
    } else {
        "the centroid σ"
    };
    let cause = if cfg.attitude_sigma_arcsec.is_none() {
        "without --attitude-sigma-arcsec each image's attitude error stays in the residuals: give the ADCS's attitude σ per axis, or the σ's are too small"
    } else {
        "the σ's are too small (the centroid σ, or an --attitude-sigma-arcsec below the ADCS's real error), or the model misses something (a higher --degree, a dependence, outliers: see the screening in the calibration file)"
    };
    Some(format!(
        "the residuals are {w:.1}× {sigmas} (whitened RMS {w:.2}, 1 when the σ's are right), so the formal σ's are scaled up by it: {cause}"
    ))
}

/// What a start from the earlier calibration `from` (at `path`) leaves out: its dependence
/// (`pitch.cos1`, `f.temp1`, …) when the camera file does not declare the same terms. The run
/// starts from `from`'s values at its reference conditions and estimates the camera file's
/// dependence (none: constants), so the earlier coefficients are dropped; a user who meant to
/// refine them should hear so.
pub fn from_warning(
    camera: &navcal_io::camera_file::CameraFile,
    path: &std::path::Path,
    from: &navcal_io::calib_file::Calibration,
) -> Option<String> {
    let d = from.dependence.as_ref().filter(|d| !d.terms.is_empty())?;
    if d.terms == camera.dependence {
        return None;
    }
    let names: Vec<&str> = d.coefficients.iter().map(|c| c.name.as_str()).collect();
    Some(format!(
        "{} has a dependence ({}) that the camera file does not declare: this run starts from its values at the reference conditions and {}, so those coefficients are dropped; copy its [dependence] into the camera file to refine them",
        path.display(),
        names.join(", "),
        if camera.dependence.is_empty() {
            "estimates constants".to_string()
        } else {
            "estimates the camera file's dependence instead".to_string()
        }
    ))
}
