//! Problem traits: how a problem, prepared once per pass at `x`, computes the residual rows
//! of one observation and their Jacobian (docs/spec.md §4). In the spirit of argmin's `CostFunction`/`Jacobian` split and Ceres's
//! cost functions: a problem knows nothing of accumulation, steps or schemes.
//!
//! Residuals are `model − measurement`, already whitened by the problem's own noise model
//! (a problem with unit weights returns raw residuals).

use crate::params::Parameter;

/// A failed evaluation of one observation (e.g. a star behind the camera).
#[derive(Debug, Clone, PartialEq)]
pub struct EvalError(pub String);

impl std::fmt::Display for EvalError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for EvalError {}

/// Residual rows of one observation, evaluated through an [`Evaluator`] prepared once per
/// pass at the parameter vector.
///
/// The split is Ceres's "evaluate at a point" step made explicit: whatever depends on `x`
/// only (a rotation matrix from angles, a camera model rebuilt from its parameters) is built
/// in [`Problem::prepare`], and the per-observation work reads it. A pass prepares one
/// evaluator per thread part, so nothing is shared between threads while folding.
pub trait Problem: Sync {
    type Obs: Sync;

    /// What [`Problem::prepare`] builds: the problem at one `x`, evaluating observations.
    type Evaluator<'a>: Evaluator<Self::Obs>
    where
        Self: 'a;

    /// The full parameter vector this problem is evaluated at.
    fn parameters(&self) -> &[Parameter];

    /// Residual rows each observation gives.
    fn n_rows(&self) -> usize;

    /// The evaluator at `x` (`x` has `parameters().len()` entries; the caller checks). An
    /// `Err` is reported against the first observation of the pass.
    fn prepare(&self, x: &[f64]) -> Result<Self::Evaluator<'_>, EvalError>;

    /// A label for reports (e.g. the file line number); `None` to use the pass order.
    fn label(&self, _obs: &Self::Obs) -> Option<u64> {
        None
    }

    /// One-off residuals at `x` (prepares an evaluator for this call alone: for tests and
    /// callers outside a pass).
    fn residuals(&self, x: &[f64], obs: &Self::Obs, r: &mut [f64]) -> Result<(), EvalError> {
        self.prepare(x)?.residuals(obs, r)
    }

    /// One-off residuals and Jacobian at `x`, as [`Problem::residuals`].
    fn jacobian(
        &self,
        x: &[f64],
        obs: &Self::Obs,
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        self.prepare(x)?.jacobian(obs, r, jac)
    }
}

/// A problem prepared at one parameter vector: the residual rows of one observation and
/// their Jacobian with respect to the full parameter vector. `&mut self` so an evaluator
/// can keep scratch buffers sized at preparation (no allocation per observation).
pub trait Evaluator<O> {
    /// Write the `n_rows()` residuals of `obs` into `r`.
    fn residuals(&mut self, obs: &O, r: &mut [f64]) -> Result<(), EvalError>;

    /// Write residuals into `r` and the Jacobian (row-major, `n_rows × n_params`) into `jac`.
    fn jacobian(&mut self, obs: &O, r: &mut [f64], jac: &mut [f64]) -> Result<(), EvalError>;
}

/// Nuisance parameters local to a group of consecutive observations (for navcal: the
/// attitude error of one image), eliminated group by group with a Schur complement so that
/// memory stays constant however many groups pass (docs/spec.md §4 "Weights").
pub trait LocalParameters<O>: Sync {
    /// Local parameters per group.
    fn n_local(&self) -> usize;

    /// Group key; observations of a group are contiguous in the stream.
    fn group(&self, obs: &O) -> u64;

    /// Jacobian of the residual rows with respect to the local parameters at zero
    /// (row-major, `n_rows × n_local`).
    fn local_jacobian(&self, x: &[f64], obs: &O, jl: &mut [f64]) -> Result<(), EvalError>;

    /// Diagonal prior information of the local parameters (in the whitened units of the
    /// residuals). It is what makes the local parameters separable from global ones that
    /// act the same way on every group (a per-image rotation and the mounting).
    fn prior_information(&self) -> Vec<f64>;
}
