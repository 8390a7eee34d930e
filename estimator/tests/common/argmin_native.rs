//! Test-only oracle: argmin's own `GaussNewton` on `nalgebra::DVector`/`DMatrix`, with the
//! whole residual vector and Jacobian of an in-memory slice at every iteration (not
//! streaming). It checks navcal's solvers against an independent implementation.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{
    Error as ArgminError, Executor, IterState, Jacobian as ArgminJacobian, Operator, State,
    TerminationReason, KV,
};
use argmin::solver::gaussnewton::GaussNewton as ArgminGN;
use nalgebra::{DMatrix, DVector};
use navcal_estimator::{
    EstimationError, IterationRecord, LevenbergMarquardt, Linearization, Mask, Parameter, Problem,
    SliceSource, SolveSummary, Solver, StreamingLinearization, Termination,
};

fn expand(template: &[f64], free: &[usize], p: &[f64]) -> Vec<f64> {
    let mut x = template.to_vec();
    for (k, &i) in free.iter().enumerate() {
        x[i] = p[k];
    }
    x
}

fn scaled_step(params: &[Parameter], free: &[usize], step: &[f64]) -> f64 {
    free.iter()
        .zip(step)
        .map(|(&i, d)| (d / params[i].scale.max(f64::MIN_POSITIVE)).abs())
        .fold(0.0, f64::max)
}

fn from_argmin(e: ArgminError) -> EstimationError {
    match e.downcast::<EstimationError>() {
        Ok(ours) => ours,
        Err(other) => EstimationError::InvalidInput(format!("argmin: {other:#}")),
    }
}

/// Stacked residuals and Jacobian of a navcal [`Jacobian`] problem over a slice, as
/// argmin's `Operator` + `Jacobian` on the free parameters.
pub struct SliceResiduals<'a, P: Problem> {
    problem: &'a P,
    data: &'a [P::Obs],
    template: Vec<f64>,
    free: Vec<usize>,
}

impl<'a, P: Problem> SliceResiduals<'a, P> {
    pub fn new(problem: &'a P, data: &'a [P::Obs], x0: &[f64], mask: &Mask) -> Self {
        Self {
            problem,
            data,
            template: x0.to_vec(),
            free: mask.free_indices(),
        }
    }

    fn fail(&self, index: usize, obs: &P::Obs, e: navcal_estimator::EvalError) -> ArgminError {
        EstimationError::Evaluation {
            index: self.problem.label(obs).unwrap_or(index as u64),
            reason: e.0,
        }
        .into()
    }
}

impl<P: Problem> Operator for SliceResiduals<'_, P> {
    type Param = DVector<f64>;
    type Output = DVector<f64>;

    fn apply(&self, p: &DVector<f64>) -> Result<DVector<f64>, ArgminError> {
        let x = expand(&self.template, &self.free, p.as_slice());
        let nr = self.problem.n_rows();
        let mut out = DVector::zeros(nr * self.data.len());
        for (i, obs) in self.data.iter().enumerate() {
            self.problem
                .residuals(&x, obs, &mut out.as_mut_slice()[i * nr..(i + 1) * nr])
                .map_err(|e| self.fail(i, obs, e))?;
        }
        Ok(out)
    }
}

impl<P: Problem> ArgminJacobian for SliceResiduals<'_, P> {
    type Param = DVector<f64>;
    type Jacobian = DMatrix<f64>;

    fn jacobian(&self, p: &DVector<f64>) -> Result<DMatrix<f64>, ArgminError> {
        let x = expand(&self.template, &self.free, p.as_slice());
        let nr = self.problem.n_rows();
        let np = x.len();
        let mut r = vec![0.0; nr];
        let mut jac = vec![0.0; nr * np];
        let mut out = DMatrix::zeros(nr * self.data.len(), self.free.len());
        for (i, obs) in self.data.iter().enumerate() {
            self.problem
                .jacobian(&x, obs, &mut r, &mut jac)
                .map_err(|e| self.fail(i, obs, e))?;
            for row in 0..nr {
                for (k, &c) in self.free.iter().enumerate() {
                    out[(i * nr + row, k)] = jac[row * np + c];
                }
            }
        }
        Ok(out)
    }
}

/// Records the free parameters of every argmin iterate (to report the last iterate even
/// when argmin stops with an error) and the step history.
#[derive(Clone)]
struct NativeObserver {
    params: Vec<Parameter>,
    free: Vec<usize>,
    last: Arc<Mutex<Option<Vec<f64>>>>,
    history: Arc<Mutex<Vec<IterationRecord>>>,
}

impl Observe<IterState<DVector<f64>, (), DMatrix<f64>, (), DVector<f64>, f64>> for NativeObserver {
    fn observe_iter(
        &mut self,
        state: &IterState<DVector<f64>, (), DMatrix<f64>, (), DVector<f64>, f64>,
        _kv: &KV,
    ) -> Result<(), ArgminError> {
        if let Some(p) = state.get_param() {
            let step = match state.get_prev_param() {
                Some(q) => {
                    let d: Vec<f64> = p.iter().zip(q.iter()).map(|(a, b)| a - b).collect();
                    scaled_step(&self.params, &self.free, &d)
                }
                None => f64::NAN,
            };
            if let Ok(mut l) = self.last.lock() {
                *l = Some(p.as_slice().to_vec());
            }
            if let Ok(mut h) = self.history.lock() {
                // argmin's cost is ‖r‖; ours is Σ r² at the iterate before the step.
                h.push(IterationRecord {
                    iteration: state.get_iter() as usize,
                    cost: state.get_prev_cost().powi(2),
                    step,
                    damping: 0.0,
                });
            }
        }
        Ok(())
    }
}

/// argmin's own `GaussNewton` (`x ← x − γ (JᵀJ)⁻¹ Jᵀ r`, stop when `‖r‖` changes by less
/// than `cost_tolerance`) on observations in memory. Not streaming: see the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct ArgminNativeGaussNewton {
    pub max_iterations: u64,
    /// argmin's stopping rule: |‖r_k‖ − ‖r_{k+1}‖| below this (absolute, in residual units).
    pub cost_tolerance: f64,
    /// Step length factor γ ∈ (0, 1].
    pub gamma: f64,
}

impl Default for ArgminNativeGaussNewton {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            cost_tolerance: f64::EPSILON.sqrt(),
            gamma: 1.0,
        }
    }
}

impl ArgminNativeGaussNewton {
    pub fn name(&self) -> String {
        "argmin-native-gauss-newton".into()
    }

    /// Minimise over the parameters `mask` frees, from `x0`, with every observation of
    /// `data` in memory. The diagnostics come from [`NormalEquations`] folded at the final
    /// iterate (one more pass), which also turns a rank-deficient problem into
    /// [`Termination::Failed`] naming the parameters.
    pub fn solve_slice<P: Problem>(
        &self,
        problem: &P,
        data: &[P::Obs],
        x0: &[f64],
        mask: &Mask,
    ) -> Result<SolveSummary, EstimationError> {
        let mut lin = StreamingLinearization::new(problem, SliceSource::new(data));
        let free = mask.free_indices();
        let params = problem.parameters().to_vec();
        if x0.len() != params.len() || x0.iter().any(|v| !v.is_finite()) {
            return Err(EstimationError::InvalidInput("bad start vector".into()));
        }
        let rows = (problem.n_rows() * data.len()) as u64;
        if (rows as usize) < free.len() {
            return Err(EstimationError::TooFewObservations {
                rows,
                params: free.len(),
            });
        }
        let initial_cost = lin.cost(x0)?;
        let op = SliceResiduals::new(problem, data, x0, mask);
        let p0 = DVector::from_iterator(free.len(), free.iter().map(|&i| x0[i]));
        let solver = ArgminGN::new()
            .with_tolerance(self.cost_tolerance)
            .and_then(|s| s.with_gamma(self.gamma))
            .map_err(|e| {
                EstimationError::InvalidInput(format!("argmin_native_gauss_newton: {e}"))
            })?;
        let observer = NativeObserver {
            params: params.clone(),
            free: free.clone(),
            last: Arc::new(Mutex::new(None)),
            history: Arc::new(Mutex::new(Vec::new())),
        };
        let max = self.max_iterations;
        let result = Executor::new(op, solver)
            .configure(|s| s.param(p0).max_iters(max))
            .add_observer(observer.clone(), ObserverMode::Always)
            .run();
        let history = observer
            .history
            .lock()
            .map(|h| h.clone())
            .unwrap_or_default();
        let (mut termination, p_final, iterations, counts) = match result {
            Ok(res) => {
                let state = res.state();
                let p = state
                    .get_param()
                    .map(|p| p.as_slice().to_vec())
                    .unwrap_or_else(|| free.iter().map(|&i| x0[i]).collect());
                let t = match state.get_termination_reason() {
                    Some(TerminationReason::SolverConverged) => Termination::Converged {
                        reason: format!(
                            "argmin: |Δ‖r‖| < {:.1e} (cost {:.6e})",
                            self.cost_tolerance,
                            state.get_cost().powi(2)
                        ),
                    },
                    Some(TerminationReason::MaxItersReached) => Termination::IterationCap {
                        iterations: state.get_iter() as usize,
                    },
                    other => Termination::Failed {
                        reason: format!("argmin: {other:?}"),
                    },
                };
                let counts: HashMap<&'static str, u64> = res.problem().counts.clone();
                (t, p, state.get_iter(), counts)
            }
            Err(e) => {
                let e = from_argmin(e);
                if matches!(e, EstimationError::Evaluation { .. }) {
                    return Err(e);
                }
                // A numerical failure inside argmin (its GaussNewton inverts JᵀJ by LU):
                // report it as a value with the diagnostics at the last iterate.
                let p = observer
                    .last
                    .lock()
                    .ok()
                    .and_then(|l| l.clone())
                    .unwrap_or_else(|| free.iter().map(|&i| x0[i]).collect());
                let n = history.len() as u64;
                (
                    Termination::Failed {
                        reason: e.to_string(),
                    },
                    p,
                    n,
                    HashMap::new(),
                )
            }
        };
        let x = expand(x0, &free, &p_final);
        // The diagnostics (and the rank check) at the final iterate: an LM run that stops at
        // its cap before its first step is one pass that folds the normals there.
        let end = LevenbergMarquardt {
            max_iterations: 0,
            ..Default::default()
        }
        .solve(&mut lin, &x, mask)?;
        if end.termination.is_failed() {
            termination = end.termination.clone();
        }
        let passes = counts.values().sum::<u64>() as usize + 2;
        Ok(SolveSummary {
            solver: self.name(),
            termination,
            iterations: iterations as usize,
            passes,
            initial_cost,
            history,
            ..end
        })
    }
}
