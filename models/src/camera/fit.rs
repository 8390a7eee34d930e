//! Fitting a pointing polynomial (docs/spec.md §3.3) to any other camera model by least squares
//! over a detector grid (docs/spec.md §7's focal-plane grid). This is how a pinhole or strict
//! ground calibration becomes the polynomial's starting point for the internal step.
//!
//! The design matrix is built on the polynomial's scaled monomials (all in [−1, 1]) and
//! solved by Householder QR, so the solve never squares the condition number as normal
//! equations would.

use nalgebra::{DMatrix, DVector, Vector2};

use super::polynomial::{monomials_scaled, n_terms};
use super::{CameraModel, ModelError, PointingPolynomial};
use crate::frames::Detector;

/// Most grid points along one detector axis of the fit: the fit's cost and memory do not
/// grow with the detector (a 65536 × 65536 detector on an 8 px grid would be 67 million rows
/// of the design matrix). Detectors up to 2048 px keep the asked step.
pub const MAX_FIT_POINTS_PER_AXIS: u32 = 257;

/// The grid step: `asked`, widened so neither axis has more than
/// [`MAX_FIT_POINTS_PER_AXIS`] points.
fn fit_step(detector: &crate::frames::Detector, asked: u32) -> u32 {
    let side = detector.width.max(detector.height).saturating_sub(1);
    asked.max(side.div_ceil(MAX_FIT_POINTS_PER_AXIS - 1))
}

/// Least-squares polynomial of total degree `degree` reproducing `model`'s tangents on the
/// grid `model.detector().grid(step)`, the step `grid_step_px` or wider on a large detector
/// ([`MAX_FIT_POINTS_PER_AXIS`]).
pub fn fit_polynomial(
    model: &dyn CameraModel,
    degree: u32,
    grid_step_px: u32,
) -> Result<PointingPolynomial, ModelError> {
    fit_polynomial_to(
        *model.detector(),
        degree,
        grid_step_px,
        model.kind(),
        |s, l| model.tangents(s, l),
    )
}

/// Least-squares polynomial of total degree `degree` on `detector` reproducing the tangents
/// `tangents(s, l)` on the grid `detector.grid(grid_step_px)`; `source` names what gave them
/// in errors. This is how a foreign description of a camera (a FITS WCS) becomes a navcal
/// polynomial.
pub fn fit_polynomial_to(
    detector: Detector,
    degree: u32,
    grid_step_px: u32,
    source: &str,
    tangents: impl Fn(f64, f64) -> Vector2<f64>,
) -> Result<PointingPolynomial, ModelError> {
    // Validates degree and detector before any work.
    let template = PointingPolynomial::new(detector, degree)?;
    if grid_step_px == 0 {
        return Err(ModelError::Invalid(
            "fit: grid step must be at least 1 px".into(),
        ));
    }
    let grid = detector.grid(fit_step(&detector, grid_step_px));
    let n = n_terms(degree);
    if grid.len() < n {
        return Err(ModelError::Invalid(format!(
            "fit: {} grid points cannot determine {n} terms per axis",
            grid.len()
        )));
    }
    let mut a = DMatrix::<f64>::zeros(grid.len(), n);
    let mut b = DMatrix::<f64>::zeros(grid.len(), 2);
    let mut m = vec![0.0; n];
    for (r, &(s, l)) in grid.iter().enumerate() {
        let (u, v) = template.scaled(s, l);
        monomials_scaled(degree, u, v, &mut m);
        for (k, mk) in m[..n].iter().enumerate() {
            a[(r, k)] = *mk;
        }
        let t = tangents(s, l);
        if !(t.x.is_finite() && t.y.is_finite()) {
            return Err(ModelError::Invalid(format!(
                "fit: model `{source}` gives non-finite tangents at pixel ({s}, {l})"
            )));
        }
        b[(r, 0)] = t.x;
        b[(r, 1)] = t.y;
    }
    let qr = a.qr();
    let r = qr.r();
    // A rank-deficient grid (e.g. a single row) shows as a vanishing diagonal of R; the
    // monomials are O(1), so an absolute threshold relative to the largest is meaningful.
    let rmax = (0..n).map(|k| r[(k, k)].abs()).fold(0.0, f64::max);
    if (0..n).any(|k| r[(k, k)].abs() <= 1e-10 * rmax) {
        return Err(ModelError::Invalid(format!(
            "fit: the {}-point grid does not determine a degree-{degree} polynomial (rank deficient)",
            grid.len()
        )));
    }
    let mut qtb = b;
    qr.q_tr_mul(&mut qtb);
    let qtb = qtb.rows(0, n).into_owned();
    let x = r
        .solve_upper_triangular(&qtb)
        .ok_or_else(|| ModelError::Invalid("fit: singular triangular factor".into()))?;
    let col = |c: usize| -> Vec<f64> {
        let v: DVector<f64> = x.column(c).into_owned();
        v.iter().copied().collect()
    };
    PointingPolynomial::from_scaled(detector, degree, col(0), col(1))
}
