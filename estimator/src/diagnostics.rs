//! Diagnostics of a solve (docs/spec.md §4 "Joint solve", §5): condition numbers of the raw and the
//! Jacobi-scaled normal matrix, formal covariance and standard deviations, the parameter
//! correlation matrix, the most correlated pairs by name and, for a (near-)singular matrix,
//! the parameter combination that the data cannot see.
//!
//! Everything comes from one symmetric eigen-decomposition (faer) of the scaled matrix
//! `S N S`, `S = diag(1/sqrt(N_ii))`, so it is defined (and explains the trouble) even when
//! `N` is singular: the covariance then uses a pseudo-inverse regularised at `1e-12` of the
//! largest eigenvalue, and the correlations of the unseen combination come out near ±1.
//!
//! This module holds what a diagnosis is (errors and summaries carry it); computing one from
//! normal equations is `normal::diagnose`.

use serde::{Deserialize, Serialize};

/// One entry of the correlation ranking.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Correlation {
    pub a: String,
    pub b: String,
    pub correlation: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Names of the parameters the matrices below refer to (the free ones).
    pub parameters: Vec<String>,
    /// λmax/λmin of the raw normal matrix (depends on units).
    pub condition_number: f64,
    /// λmax/λmin of the Jacobi-scaled normal matrix: the unit-free measure of how nearly
    /// dependent the parameters are (1 for orthogonal, ∞ for dependent).
    pub scaled_condition_number: f64,
    /// Eigenvalues of the scaled matrix, ascending.
    pub scaled_eigenvalues: Vec<f64>,
    /// A posteriori variance factor σ0² = rᵀr / (rows − free); 1 when not estimable.
    pub variance_factor: f64,
    /// Formal covariance `σ0² N⁻¹` (row-major, parameters × parameters), internal units.
    pub covariance: Vec<f64>,
    /// Formal standard deviations, internal units.
    pub std_dev: Vec<f64>,
    /// Correlation matrix (row-major).
    pub correlation: Vec<f64>,
    /// Off-diagonal correlations sorted by |ρ|, largest first (at most 10).
    pub top_correlations: Vec<Correlation>,
    /// For a near-singular matrix: the dominant components of the weakest eigenvector.
    pub null_space: Option<String>,
    /// For a near-singular matrix: parameters that, held at their start values together,
    /// leave none of the weak combinations free (one per scaled eigenvalue below 1e-8 of the
    /// largest; the `--fix` advice names them all at once).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub null_fix: Vec<String>,
}

impl Diagnostics {
    /// The diagnostics of no free parameters.
    pub(crate) fn empty(names: Vec<String>) -> Self {
        Self {
            parameters: names,
            condition_number: 1.0,
            scaled_condition_number: 1.0,
            scaled_eigenvalues: vec![],
            variance_factor: 1.0,
            covariance: vec![],
            std_dev: vec![],
            correlation: vec![],
            top_correlations: vec![],
            null_space: None,
            null_fix: vec![],
        }
    }

    /// Correlation between two named parameters, if both are present.
    pub fn correlation_of(&self, a: &str, b: &str) -> Option<f64> {
        let n = self.parameters.len();
        let ia = self.parameters.iter().position(|p| p == a)?;
        let ib = self.parameters.iter().position(|p| p == b)?;
        Some(self.correlation[ia * n + ib])
    }

    /// Standard deviation of a named parameter.
    pub fn std_dev_of(&self, a: &str) -> Option<f64> {
        let ia = self.parameters.iter().position(|p| p == a)?;
        Some(self.std_dev[ia])
    }
}
