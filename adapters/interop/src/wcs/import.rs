//! A FITS WCS read back as a navcal calibration: for a known attitude and mounting, each
//! pixel's WCS line of sight in the camera frame gives its tangents, and a navcal polynomial
//! (docs/spec.md §3.3) is fitted to them over the detector; the lowest degree that meets the
//! tolerance is kept, its residual against the WCS reported (or the error, when none does).

use navcal_io::calib_file::Calibration;
use navcal_models::camera::fit::fit_polynomial_to;
use navcal_models::frames::{Attitude, Detector, Mounting};

use super::TanSip;
use crate::error::InteropError;
use crate::imported;
use crate::lsq;
use crate::sample::{angle, check_grid};

/// The residual of an imported calibration against the WCS it came from, px.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct WcsImportReport {
    pub degree: u32,
    pub max_px: f64,
    pub rms_px: f64,
    pub check_points: usize,
}

/// The calibration of `wcs` on `detector` for an image at `attitude` through `mounting`;
/// `degree` fixed, or the lowest of 1..=5 within `max_error_px`.
pub fn calibration(
    wcs: &TanSip,
    detector: Detector,
    attitude: &Attitude,
    mounting: &Mounting,
    degree: Option<u32>,
    max_error_px: f64,
    source: &str,
) -> Result<(Calibration, WcsImportReport), InteropError> {
    let to_camera = mounting.matrix() * attitude.matrix();
    let tangents = |s: f64, l: f64| {
        let u = to_camera * wcs.pixel_to_world(s, l);
        nalgebra::Vector2::new(-u.x / u.z, -u.y / u.z)
    };
    let step = (detector.width.max(detector.height) / 64).max(1);
    let degrees: Vec<u32> = degree.map_or((1..=5).collect(), |d| vec![d]);
    let check = check_grid(&detector);
    let mut best: Option<(f64, f64, u32)> = None;
    for d in degrees {
        let poly = fit_polynomial_to(detector, d, step, "FITS WCS", tangents)?;
        let calib = imported::calibration(mounting, Box::new(poly), source);
        let focal = calib.internal.focal_px();
        let (rms, max) = lsq::rms_max(check.iter().map(|&(s, l)| {
            angle(
                &calib.line_of_sight_inertial(s, l, attitude),
                &wcs.pixel_to_world(s, l),
            ) * focal
        }));
        if max <= max_error_px {
            let report = WcsImportReport {
                degree: d,
                max_px: max,
                rms_px: rms,
                check_points: check.len(),
            };
            return Ok((calib, report));
        }
        if best.is_none_or(|(m, _, _)| max < m) {
            best = Some((max, rms, d));
        }
    }
    let (max_px, rms_px, d) = best.unwrap_or((f64::INFINITY, f64::INFINITY, 0));
    Err(InteropError::NotRepresentable {
        format: "a navcal polynomial of degree 1-5",
        max_px,
        rms_px,
        tolerance_px: max_error_px,
        hint: format!("best at degree {d}; allow a larger error with --max-error-px"),
    })
}
