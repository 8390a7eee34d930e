//! Solvers decide steps; they see a problem only through [`Linearization`]. Each concrete
//! solver is registered with typetag so configs name it (`kind = "gauss_newton"`).
//!
//! [`GaussNewton`] is the paper's iteration (eqs. 16-21): one pass per iteration, step
//! `Δ = −N⁻¹b`, stop when the step is below ε (here ε is on the step in units of each
//! parameter's `scale`, so one tolerance fits every unit) or at the iteration cap.

use serde::{Deserialize, Serialize};

use crate::diagnostics::Diagnostics;
use crate::error::EstimationError;
use crate::linearization::Linearization;
use crate::normal::NormalEquations;
use crate::params::{Mask, Parameter};
use crate::summary::{IterationRecord, SolveSummary, Termination};

/// A step-deciding algorithm.
#[typetag::serde(tag = "kind")]
pub trait Solver: std::fmt::Debug + Send + Sync {
    /// Short name for reports.
    fn name(&self) -> String;

    /// Minimise from `x0` over the parameters `mask` frees. Numerical failure is a
    /// [`Termination::Failed`] value; only invalid input is an `Err`.
    fn solve(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
    ) -> Result<SolveSummary, EstimationError>;

    /// [`Solver::solve`], resuming from a saved iterate and reporting each accepted one to
    /// `save` (for checkpoints). Solvers without mid-solve resume restart the solve from
    /// `x0`, which is just as deterministic, only slower.
    fn solve_resumable(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
        resume: Option<SolverState>,
        save: &mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
    ) -> Result<SolveSummary, EstimationError> {
        let _ = (resume, save);
        self.solve(lin, x0, mask)
    }
}

/// A solver's state between two iterations: enough to continue exactly where it stopped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverState {
    /// Iterations completed.
    pub iteration: usize,
    pub passes: usize,
    /// Iterate after `iteration` steps.
    pub x: Vec<f64>,
    pub initial_cost: f64,
    pub history: Vec<IterationRecord>,
}

/// Free parameters of `params` under `mask`.
pub fn free_parameters(params: &[Parameter], free: &[usize]) -> Vec<Parameter> {
    free.iter().map(|&i| params[i].clone()).collect()
}

/// Check the input common to every solver.
pub fn check_input(
    lin: &dyn Linearization,
    x0: &[f64],
    mask: &Mask,
) -> Result<(), EstimationError> {
    let n = lin.parameters().len();
    if x0.len() != n || mask.len() != n {
        return Err(EstimationError::InvalidInput(format!(
            "problem has {n} parameters; start vector has {} and mask {}",
            x0.len(),
            mask.len()
        )));
    }
    if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
        return Err(EstimationError::InvalidInput(format!(
            "start value of `{}` is not finite",
            lin.parameters()[i].name
        )));
    }
    Ok(())
}

/// Scaled step norm: max_i |Δ_i| / scale_i.
pub fn scaled_step(params: &[Parameter], free: &[usize], step: &[f64]) -> f64 {
    free.iter()
        .zip(step)
        .map(|(&i, d)| (d / params[i].scale.max(f64::MIN_POSITIVE)).abs())
        .fold(0.0, f64::max)
}

/// Finish a summary: diagnostics from the last normals, and the checks that turn too few
/// rows into an error.
#[allow(clippy::too_many_arguments)]
pub fn summarise(
    solver: String,
    lin: &dyn Linearization,
    termination: Termination,
    iterations: usize,
    passes: usize,
    x: Vec<f64>,
    free: &[usize],
    initial_cost: f64,
    last: Option<&NormalEquations>,
    history: Vec<IterationRecord>,
) -> SolveSummary {
    let params = lin.parameters();
    let fp = free_parameters(params, free);
    let (final_cost, rows, observations, diagnostics) = match last {
        Some(n) => (
            n.rtr(),
            n.rows(),
            n.observations(),
            Some(Diagnostics::from_normals(n, &fp, None)),
        ),
        None => (f64::NAN, 0, 0, None),
    };
    SolveSummary {
        solver,
        termination,
        iterations,
        passes,
        x,
        free: fp.iter().map(|p| p.name.clone()).collect(),
        initial_cost,
        final_cost,
        rms: if rows > 0 {
            (final_cost / rows as f64).sqrt()
        } else {
            f64::NAN
        },
        observations,
        rows,
        history,
        diagnostics,
        flagged: lin.flagged(),
    }
}

/// Gauss-Newton with the paper's stopping rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaussNewton {
    pub max_iterations: usize,
    /// ε on the scaled step.
    pub step_tolerance: f64,
    /// Also converged when the cost changes by less than this fraction between passes:
    /// on an ill-conditioned problem rounding keeps the step from ever reaching ε while
    /// the cost has long stopped moving.
    pub cost_tolerance: f64,
}

impl Default for GaussNewton {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            step_tolerance: 1e-9,
            cost_tolerance: 1e-12,
        }
    }
}

#[typetag::serde(name = "gauss_newton")]
impl Solver for GaussNewton {
    fn name(&self) -> String {
        "gauss-newton".into()
    }

    fn solve(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
    ) -> Result<SolveSummary, EstimationError> {
        self.solve_resumable(lin, x0, mask, None, &mut |_| Ok(()))
    }

    fn solve_resumable(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
        resume: Option<SolverState>,
        save: &mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
    ) -> Result<SolveSummary, EstimationError> {
        check_input(lin, x0, mask)?;
        let free = mask.free_indices();
        let params = lin.parameters().to_vec();
        let fp = free_parameters(&params, &free);
        let (start_it, mut x, mut history, mut passes, mut initial_cost) = match resume {
            Some(st) if st.x.len() == x0.len() => {
                (st.iteration, st.x, st.history, st.passes, st.initial_cost)
            }
            Some(_) => {
                return Err(EstimationError::InvalidInput(
                    "checkpointed iterate has the wrong number of parameters".into(),
                ))
            }
            None => (0, x0.to_vec(), Vec::new(), 0, f64::NAN),
        };
        let mut last: Option<NormalEquations> = None;
        lin.accept(&x)?;
        let mut termination = Termination::IterationCap {
            iterations: self.max_iterations,
        };
        let mut iterations = start_it;
        let mut prev_cost = history.last().map(|h: &IterationRecord| h.cost);
        for it in start_it..self.max_iterations {
            let n = lin.normals(&x, &free)?;
            passes += 1;
            if it == 0 {
                initial_cost = n.rtr();
                if (n.rows() as usize) < free.len() {
                    return Err(EstimationError::TooFewObservations {
                        rows: n.rows(),
                        params: free.len(),
                    });
                }
            }
            if !n.rtr().is_finite() {
                termination = Termination::Failed {
                    reason: "cost is not finite".into(),
                };
                last = Some(n);
                break;
            }
            let stalled = prev_cost
                .map(|c| (c - n.rtr()).abs() <= self.cost_tolerance * c.abs())
                .unwrap_or(false);
            prev_cost = Some(n.rtr());
            let step = match n.step(0.0, &fp) {
                Ok(s) => s,
                Err(EstimationError::Singular(s)) => {
                    termination = Termination::Failed {
                        reason: s.to_string(),
                    };
                    last = Some(n);
                    break;
                }
                Err(e) => return Err(e),
            };
            let size = scaled_step(&params, &free, &step);
            history.push(IterationRecord {
                iteration: it,
                cost: n.rtr(),
                step: size,
                damping: 0.0,
            });
            for (k, &i) in free.iter().enumerate() {
                x[i] += step[k];
            }
            iterations = it + 1;
            last = Some(n);
            lin.accept(&x)?;
            if size <= self.step_tolerance {
                termination = Termination::Converged {
                    reason: format!("scaled step {size:.3e} <= {:.1e}", self.step_tolerance),
                };
                break;
            }
            if stalled {
                termination = Termination::Converged {
                    reason: format!(
                        "cost changed by less than {:.1e} of itself (scaled step {size:.3e})",
                        self.cost_tolerance
                    ),
                };
                break;
            }
            save(&SolverState {
                iteration: iterations,
                passes,
                x: x.clone(),
                initial_cost,
                history: history.clone(),
            })?;
        }
        Ok(summarise(
            self.name(),
            lin,
            termination,
            iterations,
            passes,
            x,
            &free,
            initial_cost,
            last.as_ref(),
            history,
        ))
    }
}
