//! The final assignment (docs/spec.md §14.4): with an image's corrected inertial → camera
//! matrix, each catalog star of its cone is projected onto the detector by the simulation's
//! projection path (`navcal_models::projection::project_star`, the camera model's inverse), and
//! detections and predictions are paired as mutual nearest neighbours within a tolerance in
//! pixels, so no detection and no star is used twice. Then magnitude consistency: a robust
//! per-batch zero point of `mag − (−2.5 log₁₀ flux)` (the median), and matches beyond a
//! stated magnitude difference from it are dropped.

use nalgebra::{Matrix3, Vector3};
use navcal_catalogs::{angular_separation, CatalogStar};
use navcal_models::projection::project_star;
use navcal_models::{CameraModel, ModelError};

use super::Detection;

/// One detection paired with one catalog star.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pairing {
    /// Index of the detection within its image.
    pub detection: usize,
    pub star: CatalogStar,
    /// Detection − prediction, px.
    pub residual_px: [f64; 2],
}

/// Pairs of one image, and how many catalog stars were predicted on its detector.
pub(crate) struct Assignment {
    pub pairings: Vec<Pairing>,
    pub predicted_on_detector: usize,
}

/// Mutual nearest neighbours within `tol_px` between `detections` and the stars of `stars`
/// projected with the inertial → camera matrix `c`. Stars farther than `field` (rad) from
/// the boresight are not projected (they cannot land on the detector).
pub(crate) fn assign(
    model: &dyn CameraModel,
    c: &Matrix3<f64>,
    stars: &[CatalogStar],
    detections: &[Detection],
    field: f64,
    tol_px: f64,
) -> Result<Assignment, (u64, ModelError)> {
    let boresight = c.transpose() * Vector3::z();
    let mut predicted: Vec<(usize, f64, f64)> = Vec::new();
    for (k, star) in stars.iter().enumerate() {
        if angular_separation(&boresight, &star.direction) > field {
            continue;
        }
        match project_star(model, c, &star.direction) {
            Ok(Some(p)) => predicted.push((k, p.x, p.y)),
            Ok(None) => {}
            Err(e) => return Err((star.id, e)),
        }
    }
    let d2 = |d: &Detection, p: &(usize, f64, f64)| (d.s - p.1).powi(2) + (d.l - p.2).powi(2);
    let nearest_pred = |d: &Detection| {
        predicted
            .iter()
            .enumerate()
            .map(|(j, p)| (j, d2(d, p)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let nearest_det = |p: &(usize, f64, f64)| {
        detections
            .iter()
            .enumerate()
            .map(|(i, d)| (i, d2(d, p)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let tol2 = tol_px * tol_px;
    let mut pairings = Vec::new();
    for (i, d) in detections.iter().enumerate() {
        let Some((j, e2)) = nearest_pred(d) else {
            continue;
        };
        if e2 > tol2 || nearest_det(&predicted[j]).map(|x| x.0) != Some(i) {
            continue;
        }
        let p = predicted[j];
        pairings.push(Pairing {
            detection: i,
            star: stars[p.0],
            residual_px: [d.s - p.1, d.l - p.2],
        });
    }
    Ok(Assignment {
        pairings,
        predicted_on_detector: predicted.len(),
    })
}

/// Instrumental magnitude `−2.5 log₁₀ flux`, for a positive flux.
pub(crate) fn instrumental_mag(flux: f64) -> Option<f64> {
    (flux > 0.0 && flux.is_finite()).then(|| -2.5 * flux.log10())
}

/// The median of `mag − instrumental` over the pairs that have both.
pub(crate) fn zero_point(offsets: &mut [f64]) -> Option<f64> {
    if offsets.is_empty() {
        return None;
    }
    offsets.sort_by(f64::total_cmp);
    let n = offsets.len();
    Some(if n % 2 == 1 {
        offsets[n / 2]
    } else {
        0.5 * (offsets[n / 2 - 1] + offsets[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_point_is_the_median() {
        assert_eq!(zero_point(&mut [3.0, 1.0, 2.0, 100.0]), Some(2.5));
        assert_eq!(zero_point(&mut [5.0]), Some(5.0));
        assert_eq!(zero_point(&mut []), None);
        assert!((instrumental_mag(100.0).unwrap() + 5.0).abs() < 1e-12);
        assert_eq!(instrumental_mag(0.0), None);
    }
}
