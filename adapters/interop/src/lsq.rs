//! Linear least squares for the fits of this crate (SIP polynomials, the OpenCV model's
//! Gauss-Newton steps): the SVD of the design matrix, so a rank-deficient design is reported
//! instead of solved into huge coefficients.

use nalgebra::{DMatrix, DVector};

/// Least-squares solution of `a x ≈ b`, columns scaled to unit norm first (the design
/// matrices here mix terms of very different size). `None` when the scaled design is rank
/// deficient (singular values below 1e-12 of the largest).
pub fn solve(a: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    let n = a.ncols();
    let norms: Vec<f64> = (0..n).map(|j| a.column(j).norm()).collect();
    if norms.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return None;
    }
    let mut scaled = a.clone();
    for (j, nj) in norms.iter().enumerate() {
        scaled.column_mut(j).scale_mut(1.0 / nj);
    }
    let svd = scaled.svd(true, true);
    let smax = svd.singular_values.max();
    if svd.singular_values.min() <= 1e-12 * smax {
        return None;
    }
    let y = svd.solve(b, 0.0).ok()?;
    Some(DVector::from_iterator(
        n,
        y.iter().zip(&norms).map(|(v, nj)| v / nj),
    ))
}

/// Root mean square and maximum of `values`.
pub fn rms_max(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (mut n, mut sum, mut max) = (0usize, 0.0, 0.0f64);
    for v in values {
        n += 1;
        sum += v * v;
        max = max.max(v.abs());
    }
    if n == 0 {
        return (0.0, 0.0);
    }
    ((sum / n as f64).sqrt(), max)
}
