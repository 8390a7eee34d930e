//! Levenberg–Marquardt (SPEC §4 "Joint solve": the nonlinear problems may be started far
//! from the optimum, where plain Gauss-Newton can overshoot).
//!
//! Marquardt's scaled damping: the step solves `(N + λ diag N) Δ = −b`, which is what
//! [`NormalEquations::step`] does with `damping = λ` on the Jacobi-scaled matrix. A trial
//! step is judged by the gain ratio `ρ = (F(x) − F(x+Δ)) / (F(x) − L(Δ))`, `F` the cost
//! `Σ w r²` from [`Linearization::cost`] and `L` its Gauss-Newton model; `λ` follows
//! Nielsen's rule (shrink by `max(1/3, 1 − (2ρ − 1)³)` on success, grow by a doubling factor
//! on failure). The stopping rule is the Gauss-Newton one (scaled step `≤ ε`), so the two
//! solvers stop at the same point on a well-behaved problem.
//!
//! Passes: a rejected trial costs one pass (its cost), an accepted one two (cost, then the
//! normals at the new iterate, after [`Linearization::accept`] so a robust loss reweights
//! before the next linearisation).

use serde::{Deserialize, Serialize};

use crate::error::EstimationError;
use crate::linearization::Linearization;
use crate::normal::NormalEquations;
use crate::params::{Mask, Parameter};
use crate::solver::{check_input, free_parameters, scaled_step, summarise, Solver};
use crate::summary::{IterationRecord, SolveSummary, Termination};

/// Levenberg–Marquardt with Marquardt scaling and Nielsen's damping update.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LevenbergMarquardt {
    /// Cap on trial steps (accepted and rejected both count, as in Ceres).
    pub max_iterations: usize,
    /// ε on the scaled step, as for Gauss-Newton.
    pub step_tolerance: f64,
    /// λ at the start (relative to the scaled diagonal, which is 1).
    pub initial_damping: f64,
    /// λ above which the solve gives up (the cost cannot be decreased along any step the
    /// model proposes: a bug in the Jacobian or a cost that is not smooth).
    pub max_damping: f64,
}

impl Default for LevenbergMarquardt {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            step_tolerance: 1e-9,
            initial_damping: 1e-3,
            max_damping: 1e16,
        }
    }
}

/// Reduction of the cost `Σ w r²` that the linear model `r + JΔ` predicts for `Δ`:
/// `−(2 bᵀΔ + ΔᵀNΔ)`.
pub fn predicted_reduction(n: &NormalEquations, step: &[f64]) -> f64 {
    let dim = n.dim();
    let b = n.rhs();
    let mut quad = 0.0;
    let mut lin = 0.0;
    for a in 0..dim {
        lin += b[a] * step[a];
        let row: f64 = step.iter().enumerate().map(|(c, s)| n.get(a, c) * s).sum();
        quad += step[a] * row;
    }
    -(2.0 * lin + quad)
}

/// Gain ratio of a trial step; a non-positive prediction (rounding at the optimum) counts
/// as a success only if the cost actually fell.
pub fn gain_ratio(actual: f64, predicted: f64) -> f64 {
    if predicted > 0.0 {
        actual / predicted
    } else if actual > 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Nielsen's damping state: `(λ, ν)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Damping {
    pub lambda: f64,
    nu: f64,
}

impl Damping {
    pub fn new(lambda: f64) -> Self {
        Self { lambda, nu: 2.0 }
    }

    pub fn accepted(&mut self, rho: f64) {
        let f = 1.0 - (2.0 * rho - 1.0).powi(3);
        self.lambda *= f.max(1.0 / 3.0);
        self.nu = 2.0;
    }

    pub fn rejected(&mut self) {
        self.lambda *= self.nu;
        self.nu *= 2.0;
    }
}

/// A matrix that Cholesky cannot factor without damping means the data do not determine
/// the free parameters; LM would still return a number (the damping regularises it), so
/// every solver checks the undamped matrix at its final iterate and fails with the
/// diagnostics instead.
pub fn singular_reason(
    n: &NormalEquations,
    params: &[Parameter],
) -> Result<Option<String>, EstimationError> {
    match n.step(0.0, params) {
        Ok(_) => Ok(None),
        Err(EstimationError::Singular(s)) => Ok(Some(s.to_string())),
        Err(e) => Err(e),
    }
}

#[typetag::serde(name = "levenberg_marquardt")]
impl Solver for LevenbergMarquardt {
    fn name(&self) -> String {
        "levenberg-marquardt".into()
    }

    fn solve(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
    ) -> Result<SolveSummary, EstimationError> {
        check_input(lin, x0, mask)?;
        if !(self.initial_damping > 0.0 && self.initial_damping.is_finite()) {
            return Err(EstimationError::InvalidInput(format!(
                "levenberg_marquardt: initial_damping must be positive and finite, got {}",
                self.initial_damping
            )));
        }
        let free = mask.free_indices();
        let params = lin.parameters().to_vec();
        let fp = free_parameters(&params, &free);
        let mut x = x0.to_vec();
        let mut history = Vec::new();
        lin.accept(&x)?;
        let mut n = lin.normals(&x, &free)?;
        let mut passes = 1;
        let initial_cost = n.rtr();
        if (n.rows() as usize) < free.len() {
            return Err(EstimationError::TooFewObservations {
                rows: n.rows(),
                params: free.len(),
            });
        }
        let mut final_cost = None;
        let mut iterations = 0;
        let mut damping = Damping::new(self.initial_damping);
        let mut termination = Termination::IterationCap {
            iterations: self.max_iterations,
        };
        let not_finite = || Termination::Failed {
            reason: "cost is not finite".into(),
        };
        if !n.rtr().is_finite() {
            termination = not_finite();
        } else {
            for it in 0..self.max_iterations {
                iterations = it + 1;
                let step = match n.step(damping.lambda, &fp) {
                    Ok(s) => s,
                    Err(EstimationError::Singular(s)) => {
                        termination = Termination::Failed {
                            reason: s.to_string(),
                        };
                        break;
                    }
                    Err(e) => return Err(e),
                };
                let size = scaled_step(&params, &free, &step);
                history.push(IterationRecord {
                    iteration: it,
                    cost: n.rtr(),
                    step: size,
                    damping: damping.lambda,
                });
                let mut trial = x.clone();
                for (k, &i) in free.iter().enumerate() {
                    trial[i] += step[k];
                }
                let trial_cost = lin.cost(&trial)?;
                passes += 1;
                let actual = n.rtr() - trial_cost;
                let rho = if trial_cost.is_finite() {
                    gain_ratio(actual, predicted_reduction(&n, &step))
                } else {
                    -1.0
                };
                if rho > 0.0 {
                    x = trial;
                    lin.accept(&x)?;
                    if size <= self.step_tolerance {
                        // As Gauss-Newton: the diagnostics come from the normals before this
                        // last (negligible) step, which saves a pass over the data.
                        final_cost = Some(trial_cost);
                        termination = Termination::Converged {
                            reason: format!(
                                "scaled step {size:.3e} <= {:.1e}",
                                self.step_tolerance
                            ),
                        };
                        break;
                    }
                    n = lin.normals(&x, &free)?;
                    passes += 1;
                    if !n.rtr().is_finite() {
                        termination = not_finite();
                        break;
                    }
                    damping.accepted(rho);
                } else {
                    if size <= self.step_tolerance {
                        termination = Termination::Converged {
                            reason: format!(
                                "scaled step {size:.3e} <= {:.1e} (no further decrease)",
                                self.step_tolerance
                            ),
                        };
                        break;
                    }
                    damping.rejected();
                    if damping.lambda > self.max_damping {
                        termination = Termination::Failed {
                            reason: format!(
                                "damping {:.3e} exceeds {:.1e}: no step decreases the cost",
                                damping.lambda, self.max_damping
                            ),
                        };
                        break;
                    }
                }
            }
        }
        // The damping lets LM move through points where the data leave a direction
        // undetermined (and recover from them); only at the end does such a matrix mean that
        // the answer is not determined.
        if !termination.is_failed() {
            if let Some(reason) = singular_reason(&n, &fp)? {
                termination = Termination::Failed { reason };
            }
        }
        let mut summary = summarise(
            self.name(),
            lin,
            termination,
            iterations,
            passes,
            x,
            &free,
            initial_cost,
            Some(&n),
            history,
        );
        if let Some(c) = final_cost {
            summary.final_cost = c;
            if summary.rows > 0 {
                summary.rms = (c / summary.rows as f64).sqrt();
            }
        }
        Ok(summary)
    }
}
