//! Levenberg–Marquardt (docs/spec.md §4 "Joint solve": the nonlinear problems may be started far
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
//! before the next linearisation). The step machine rebuilds those normals at the start of
//! the next iteration, so that a checkpoint after an accepted step resumes with exactly the
//! passes an uninterrupted run makes.

use serde::{Deserialize, Serialize};

use crate::damping::Damping;
use crate::error::EstimationError;
use crate::linearization::Linearization;
use crate::normal::NormalEquations;
use crate::params::{Mask, Parameter};
use crate::solver::{drive, Progress, Solver, SolverState, Step, StepMachine};
use crate::summary::{SolveSummary, Termination};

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

/// Gain ratio of a trial step; a non-positive prediction (rounding at the optimum) counts
/// as a success only if the cost actually fell.
fn gain_ratio(actual: f64, predicted: f64) -> f64 {
    if predicted > 0.0 {
        actual / predicted
    } else if actual > 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// A matrix that Cholesky cannot factor without damping means the data do not determine
/// the free parameters; LM would still return a number (the damping regularises it), so
/// it checks the undamped matrix at its final iterate and fails with the diagnostics
/// instead.
fn singular_reason(
    n: &NormalEquations,
    params: &[Parameter],
) -> Result<Option<String>, EstimationError> {
    match n.step(0.0, params) {
        Ok(_) => Ok(None),
        Err(EstimationError::Singular(s)) => Ok(Some(s.to_string())),
        Err(e) => Err(e),
    }
}

impl LevenbergMarquardt {
    /// The step machine of this configuration, reporting as `name`.
    pub fn machine(&self, name: String) -> LevenbergMarquardtSteps {
        LevenbergMarquardtSteps {
            damping: Damping::new(self.initial_damping),
            config: self.clone(),
            name,
            normals: None,
            stale: true,
            final_cost: None,
        }
    }
}

/// Levenberg–Marquardt's step machine: one trial step per iteration.
#[derive(Clone, Debug)]
pub struct LevenbergMarquardtSteps {
    config: LevenbergMarquardt,
    name: String,
    /// Normals at `x` (or, when `stale`, at the iterate before the last accepted step).
    normals: Option<NormalEquations>,
    stale: bool,
    damping: Damping,
    final_cost: Option<f64>,
}

impl LevenbergMarquardtSteps {
    /// Rebuild the normals at `x` after an accepted step (or at the start): one pass.
    fn refresh(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
    ) -> Result<Option<Termination>, EstimationError> {
        let n = lin.normals(&p.x, &p.free)?;
        p.passes += 1;
        if p.iteration == 0 {
            p.initial_cost = n.rtr();
            p.check_rows(&n)?;
        }
        let finite = n.rtr().is_finite();
        self.normals = Some(n);
        self.stale = false;
        Ok((!finite).then(|| Termination::Failed {
            reason: "cost is not finite".into(),
        }))
    }
}

impl StepMachine for LevenbergMarquardtSteps {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn max_iterations(&self) -> usize {
        self.config.max_iterations
    }

    fn start(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
        resumed: Option<&SolverState>,
    ) -> Result<(), EstimationError> {
        if !(self.config.initial_damping > 0.0 && self.config.initial_damping.is_finite()) {
            return Err(EstimationError::InvalidInput(format!(
                "levenberg_marquardt: initial_damping must be positive and finite, got {}",
                self.config.initial_damping
            )));
        }
        self.damping = resumed
            .and_then(|s| s.damping)
            .unwrap_or(Damping::new(self.config.initial_damping));
        self.stale = true;
        lin.accept(&p.x)
    }

    fn next_iter(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
    ) -> Result<Step, EstimationError> {
        if self.stale {
            if let Some(t) = self.refresh(lin, p)? {
                return Ok(Step::Stop(t));
            }
        }
        let Some(n) = self.normals.as_ref() else {
            return Err(EstimationError::InvalidInput(
                "levenberg_marquardt: no normal equations".into(),
            ));
        };
        let it = p.iteration;
        p.iteration += 1;
        let lambda = self.damping.lambda;
        let step = match n.step(lambda, &p.free_params) {
            Ok(s) => s,
            Err(EstimationError::Singular(s)) => {
                return Ok(Step::Stop(Termination::Failed {
                    reason: s.to_string(),
                }))
            }
            Err(e) => return Err(e),
        };
        let size = p.scaled_step(&step);
        let cost = n.rtr();
        p.record(it, cost, size, lambda);
        let trial = p.moved(&step);
        let trial_cost = lin.cost(&trial)?;
        p.passes += 1;
        let rho = if trial_cost.is_finite() {
            gain_ratio(cost - trial_cost, n.predicted_reduction(&step))
        } else {
            -1.0
        };
        let tol = self.config.step_tolerance;
        if rho > 0.0 {
            p.x = trial;
            lin.accept(&p.x)?;
            if size <= tol {
                // As Gauss-Newton: the diagnostics come from the normals before this last
                // (negligible) step, which saves a pass over the data.
                self.final_cost = Some(trial_cost);
                return Ok(Step::Stop(Termination::Converged {
                    reason: format!("scaled step {size:.3e} <= {tol:.1e}"),
                }));
            }
            self.damping.accepted(rho);
            self.stale = true;
        } else {
            if size <= tol {
                return Ok(Step::Stop(Termination::Converged {
                    reason: format!("scaled step {size:.3e} <= {tol:.1e} (no further decrease)"),
                }));
            }
            self.damping.rejected();
            if self.damping.lambda > self.config.max_damping {
                return Ok(Step::Stop(Termination::Failed {
                    reason: format!(
                        "damping {:.3e} exceeds {:.1e}: no step decreases the cost",
                        self.damping.lambda, self.config.max_damping
                    ),
                }));
            }
        }
        Ok(Step::Continue)
    }

    fn finish(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
        mut termination: Termination,
    ) -> Result<Termination, EstimationError> {
        // Stopped at the cap right after an accepted step: the diagnostics need the normals
        // at the final iterate.
        if self.stale && !termination.is_failed() && self.final_cost.is_none() {
            if let Some(t) = self.refresh(lin, p)? {
                return Ok(t);
            }
        }
        // The damping lets LM move through points where the data leave a direction
        // undetermined (and recover from them); only at the end does such a matrix mean
        // that the answer is not determined.
        if !termination.is_failed() {
            if let Some(n) = &self.normals {
                if let Some(reason) = singular_reason(n, &p.free_params)? {
                    termination = Termination::Failed { reason };
                }
            }
        }
        Ok(termination)
    }

    fn normals(&self) -> Option<&NormalEquations> {
        self.normals.as_ref()
    }

    fn final_cost(&self) -> Option<f64> {
        self.final_cost
    }

    /// After a rejected trial the normals at `x` are current and a resume would rebuild
    /// them with one more pass than the run makes, so only accepted steps are saved.
    fn resumable(&self) -> bool {
        self.stale
    }

    fn damping(&self) -> Option<Damping> {
        Some(self.damping)
    }
}

#[typetag::serde(name = "levenberg_marquardt")]
impl Solver for LevenbergMarquardt {
    fn name(&self) -> String {
        "levenberg-marquardt".into()
    }

    fn solve_resumable(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
        resume: Option<SolverState>,
        save: &mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
    ) -> Result<SolveSummary, EstimationError> {
        drive(self.machine(self.name()), lin, x0, mask, resume, save)
    }
}
