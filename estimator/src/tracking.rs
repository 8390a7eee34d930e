//! Sequential estimation in fixed memory (docs/spec.md §15 "Tracking"): recursive
//! Gauss-Newton with exponential forgetting of the normal equations. After each batch `k`
//! of observations, linearised at the current estimate `x_{k−1}` (Jacobian `J_k`, residuals
//! `r_k`, over the free parameters),
//!
//! `H_k = λ H_{k−1} + J_kᵀJ_k`,  `x_k = x_{k−1} − H_k⁻¹ J_kᵀ r_k`,
//!
//! the minimiser of `λ (x − x_{k−1})ᵀH_{k−1}(x − x_{k−1}) + ‖r_k + J_k (x − x_{k−1})‖²`. The
//! past enters only through `H` (n × n): memory does not grow with the data, as on board.
//! `λ` in (0, 1] sets the memory, about `1/(1 − λ)` batches; λ = 1 is the growing-memory
//! least squares. It is the information form of a Kalman filter whose process noise is
//! proportional to the current covariance, `Q = (1/λ − 1) P`: one number instead of a
//! per-parameter random-walk density, which a calibration does not know in advance.
//! `H_k⁻¹` is the formal covariance of the whitened problem.

use crate::error::EstimationError;
use crate::normal::NormalEquations;
use crate::params::Parameter;

/// The tracker's state: the estimate, the forgotten information, the forgetting factor.
#[derive(Clone, Debug)]
pub struct ForgettingTracker {
    lambda: f64,
    /// Full parameter vector; only `free` entries move.
    x: Vec<f64>,
    free: Vec<usize>,
    /// Information over `free` (its right-hand side is unused).
    info: NormalEquations,
    batches: u64,
}

impl ForgettingTracker {
    /// Starts at `x0` with the prior information `prior_info[k]` (1/σ², whitened units) on
    /// free parameter `free[k]`; `lambda` in (0, 1].
    pub fn new(
        x0: Vec<f64>,
        free: Vec<usize>,
        prior_info: &[f64],
        lambda: f64,
    ) -> Result<Self, EstimationError> {
        if !(lambda > 0.0 && lambda <= 1.0) {
            return Err(EstimationError::InvalidInput(format!(
                "the forgetting factor must be in (0, 1], got {lambda}"
            )));
        }
        if prior_info.len() != free.len() || free.iter().any(|&i| i >= x0.len()) {
            return Err(EstimationError::InvalidInput(format!(
                "{} free parameters, {} prior weights, vector of {}",
                free.len(),
                prior_info.len(),
                x0.len()
            )));
        }
        let mut info = NormalEquations::new(free.len());
        for (k, &w) in prior_info.iter().enumerate() {
            if !(w.is_finite() && w >= 0.0) {
                return Err(EstimationError::InvalidInput(format!(
                    "prior information of parameter {} must be finite and >= 0, got {w}",
                    free[k]
                )));
            }
            info.add_prior(k, w, 0.0);
        }
        Ok(Self {
            lambda,
            x: x0,
            free,
            info,
            batches: 0,
        })
    }

    /// The free parameters' indices.
    pub fn free(&self) -> &[usize] {
        &self.free
    }

    /// The current estimate (full vector).
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    pub fn batches(&self) -> u64 {
        self.batches
    }

    /// Folds one batch's normal equations (over `free`, linearised at [`Self::x`]) and
    /// takes the one Gauss-Newton step; `params` are the free parameters' (for the error
    /// of a singular matrix).
    pub fn update(
        &mut self,
        batch: &NormalEquations,
        params: &[Parameter],
    ) -> Result<(), EstimationError> {
        if batch.dim() != self.free.len() {
            return Err(EstimationError::InvalidInput(format!(
                "batch normals of {} parameters for a tracker of {}",
                batch.dim(),
                self.free.len()
            )));
        }
        let mut info = self.info.clone();
        info.forget(self.lambda);
        info.merge(batch)?;
        let rhs: Vec<f64> = batch.rhs().iter().map(|v| -v).collect();
        let step = info.solve_rhs(&rhs, 0.0, params)?;
        for (k, &i) in self.free.iter().enumerate() {
            self.x[i] += step[k];
        }
        self.info = info;
        self.batches += 1;
        Ok(())
    }

    /// Formal σ of each free parameter, `sqrt(diag H⁻¹)` (whitened problem).
    pub fn sigma(&self, params: &[Parameter]) -> Result<Vec<f64>, EstimationError> {
        let inv = self.info.inverse(params)?;
        Ok((0..self.free.len())
            .map(|k| inv[(k, k)].max(0.0).sqrt())
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scalar random constant observed once per batch with unit noise: with λ = 1 the
    /// tracker is the running mean (σ² = 1/(prior + k)); with λ < 1 its steady-state
    /// information is 1/(1 − λ).
    #[test]
    fn forgetting_is_the_weighted_running_mean() {
        let p = [Parameter::new("a", "1", 1.0, "g")];
        let data = [1.0, 3.0, 2.0, 6.0];
        let mut t = ForgettingTracker::new(vec![0.0], vec![0], &[0.0], 1.0).unwrap();
        for (k, y) in data.iter().enumerate() {
            let mut n = NormalEquations::new(1);
            // r = x − y, J = 1 at the current x.
            n.add_row(&[1.0], t.x()[0] - y, 1.0);
            t.update(&n, &p).unwrap();
            let mean = data[..=k].iter().sum::<f64>() / (k + 1) as f64;
            assert!((t.x()[0] - mean).abs() < 1e-14, "{k}");
            let sd = t.sigma(&p).unwrap()[0];
            assert!((sd - 1.0 / ((k + 1) as f64).sqrt()).abs() < 1e-14);
        }
        let lambda = 0.9;
        let mut t = ForgettingTracker::new(vec![0.0], vec![0], &[1.0], lambda).unwrap();
        for _ in 0..400 {
            let mut n = NormalEquations::new(1);
            n.add_row(&[1.0], t.x()[0] - 5.0, 1.0);
            t.update(&n, &p).unwrap();
        }
        let sd = t.sigma(&p).unwrap()[0];
        assert!((sd * sd - (1.0 - lambda)).abs() < 1e-12, "{sd}");
        assert!((t.x()[0] - 5.0).abs() < 1e-12);
        assert!(ForgettingTracker::new(vec![0.0], vec![0], &[1.0], 1.5).is_err());
    }
}
