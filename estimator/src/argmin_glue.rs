//! navcal problems through argmin's `Executor` (issue 3: "the same problems run through
//! argmin's executor ... so argmin's observers and termination work").
//!
//! Every use of argmin is in this one module, on purpose: argmin 0.11's math traits come
//! from argmin-math 0.5.1, which implements them only for nalgebra ≤ 0.34 (feature
//! `nalgebra_v0_34`) and faer ≤ 0.23, which is why the workspace pins nalgebra and faer.
//! When argmin moves, this file is the only one that has to.
//!
//! Two routes:
//!
//! * [`ArgminNativeGaussNewton`]: argmin's own `GaussNewton` solver on
//!   `nalgebra::DVector`/`DMatrix`. It needs the whole residual vector and the whole
//!   Jacobian at every iteration, so it runs on an **in-memory slice** of observations and
//!   is **not streaming** (memory grows with the data). It exists to check navcal's solvers
//!   against an independent implementation; it cannot be a typetag [`Solver`] because a
//!   [`Linearization`] never materialises residual vectors.
//! * [`StreamingGaussNewton`] and [`StreamingLevenbergMarquardt`]: streaming solvers written
//!   as argmin `Solver`s over [`LinearizationOperator`] (one pass per linearisation, memory
//!   independent of the data). [`ArgminGaussNewton`] (`kind = "argmin_gauss_newton"`) and
//!   [`ArgminLevenbergMarquardt`] (`kind = "argmin_lm"`) are the navcal [`Solver`]s that run
//!   them in an `Executor`, record the history with an argmin observer, and translate
//!   argmin's `TerminationReason` into [`Termination`]. [`run_streaming`] lets a caller add
//!   its own observers.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{
    CostFunction, Error as ArgminError, Executor, IterState, Jacobian as ArgminJacobian, Operator,
    Problem as ArgminProblem, Solver as ArgminSolver, State, TerminationReason, TerminationStatus,
    KV,
};
use argmin::solver::gaussnewton::GaussNewton as ArgminGN;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::EstimationError;
use crate::linearization::{Linearization, StreamingLinearization};
use crate::lm::{gain_ratio, predicted_reduction, singular_reason, Damping, LevenbergMarquardt};
use crate::normal::NormalEquations;
use crate::params::{Mask, Parameter};
use crate::problem::Jacobian;
use crate::solver::{check_input, free_parameters, scaled_step, summarise, Solver};
use crate::source::SliceSource;
use crate::summary::{IterationRecord, SolveSummary, Termination};

/// The iteration state of the streaming solvers: the free parameters as `Vec<f64>` and the
/// cost `Σ w r²`.
pub type StreamState = IterState<Vec<f64>, (), (), (), (), f64>;

/// argmin's errors are `anyhow::Error`; ours travel inside them and come back out intact.
fn from_argmin(e: ArgminError) -> EstimationError {
    match e.downcast::<EstimationError>() {
        Ok(ours) => ours,
        Err(other) => EstimationError::InvalidInput(format!("argmin: {other:#}")),
    }
}

/// Full parameter vector from the free ones.
fn expand(template: &[f64], free: &[usize], p: &[f64]) -> Vec<f64> {
    let mut x = template.to_vec();
    for (k, &i) in free.iter().enumerate() {
        x[i] = p[k];
    }
    x
}

fn translate(reason: Option<&TerminationReason>, iterations: u64, converged: &str) -> Termination {
    match reason {
        Some(TerminationReason::SolverConverged) => Termination::Converged {
            reason: converged.to_string(),
        },
        Some(TerminationReason::TargetCostReached) => Termination::Converged {
            reason: "argmin: target cost reached".into(),
        },
        Some(TerminationReason::MaxItersReached) => Termination::IterationCap {
            iterations: iterations as usize,
        },
        Some(TerminationReason::SolverExit(r)) => Termination::Failed { reason: r.clone() },
        Some(other) => Termination::Failed {
            reason: format!("argmin: {}", other.text()),
        },
        None => Termination::Failed {
            reason: "argmin: executor stopped without a termination reason".into(),
        },
    }
}

/// An argmin observer that turns each iteration's key-value log into an
/// [`IterationRecord`] (keys `cost`, `step`, `damping`).
#[derive(Clone, Default)]
pub struct HistoryObserver {
    records: Arc<Mutex<Vec<IterationRecord>>>,
}

impl HistoryObserver {
    pub fn new() -> Self {
        Self::default()
    }

    /// The records so far (the observer is shared with the executor).
    pub fn records(&self) -> Vec<IterationRecord> {
        self.records.lock().map(|r| r.clone()).unwrap_or_default()
    }
}

impl<I: State> Observe<I> for HistoryObserver {
    fn observe_iter(&mut self, state: &I, kv: &KV) -> Result<(), ArgminError> {
        let get = |k: &str| kv.get(k).and_then(|v| v.get_float()).unwrap_or(f64::NAN);
        if let Ok(mut r) = self.records.lock() {
            r.push(IterationRecord {
                iteration: state.get_iter() as usize,
                cost: get("cost"),
                step: get("step"),
                damping: get("damping"),
            });
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------
// (a) argmin's own Gauss-Newton on an in-memory slice (not streaming).
// ---------------------------------------------------------------------------------------

/// Stacked residuals and Jacobian of a navcal [`Jacobian`] problem over a slice, as
/// argmin's `Operator` + `Jacobian` on the free parameters.
pub struct SliceResiduals<'a, P: Jacobian> {
    problem: &'a P,
    data: &'a [P::Obs],
    template: Vec<f64>,
    free: Vec<usize>,
}

impl<'a, P: Jacobian> SliceResiduals<'a, P> {
    pub fn new(problem: &'a P, data: &'a [P::Obs], x0: &[f64], mask: &Mask) -> Self {
        Self {
            problem,
            data,
            template: x0.to_vec(),
            free: mask.free_indices(),
        }
    }

    fn fail(&self, index: usize, obs: &P::Obs, e: crate::problem::EvalError) -> ArgminError {
        EstimationError::Evaluation {
            index: self.problem.label(obs).unwrap_or(index as u64),
            reason: e.0,
        }
        .into()
    }
}

impl<P: Jacobian> Operator for SliceResiduals<'_, P> {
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

impl<P: Jacobian> ArgminJacobian for SliceResiduals<'_, P> {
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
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
    pub fn solve_slice<P: Jacobian>(
        &self,
        problem: &P,
        data: &[P::Obs],
        x0: &[f64],
        mask: &Mask,
    ) -> Result<SolveSummary, EstimationError> {
        let mut lin = StreamingLinearization::new(problem, SliceSource::new(data));
        check_input(&lin, x0, mask)?;
        let free = mask.free_indices();
        let params = problem.parameters().to_vec();
        let fp = free_parameters(&params, &free);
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
                let t = translate(
                    state.get_termination_reason(),
                    state.get_iter(),
                    &format!(
                        "argmin: |Δ‖r‖| < {:.1e} (cost {:.6e})",
                        self.cost_tolerance,
                        state.get_cost().powi(2)
                    ),
                );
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
        let n = lin.normals(&x, &free)?;
        if let Some(reason) = singular_reason(&n, &fp)? {
            termination = Termination::Failed { reason };
        }
        let passes = counts.values().sum::<u64>() as usize + 2;
        Ok(summarise(
            self.name(),
            &lin,
            termination,
            iterations as usize,
            passes,
            x,
            &free,
            initial_cost,
            Some(&n),
            history,
        ))
    }
}

// ---------------------------------------------------------------------------------------
// (b) streaming solvers as argmin `Solver`s over a Linearization.
// ---------------------------------------------------------------------------------------

/// argmin's `Problem<O>` owns its operator, so the operator holds the exclusive borrow of
/// the [`Linearization`]; it is in a `RefCell` because argmin hands the operator out by
/// shared reference while a pass mutates the linearization (its source, its robust state).
/// The argmin parameter is the vector of free parameters.
pub struct LinearizationOperator<'a> {
    lin: RefCell<&'a mut dyn Linearization>,
    template: Vec<f64>,
    free: Vec<usize>,
    free_params: Vec<Parameter>,
}

impl<'a> LinearizationOperator<'a> {
    pub fn new(
        lin: &'a mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
    ) -> Result<Self, EstimationError> {
        check_input(lin, x0, mask)?;
        let free = mask.free_indices();
        let free_params = free_parameters(lin.parameters(), &free);
        Ok(Self {
            lin: RefCell::new(lin),
            template: x0.to_vec(),
            free,
            free_params,
        })
    }

    /// The free parameters of the start vector.
    pub fn start(&self) -> Vec<f64> {
        self.free.iter().map(|&i| self.template[i]).collect()
    }

    /// Full parameter vector from the free ones.
    pub fn full(&self, p: &[f64]) -> Vec<f64> {
        expand(&self.template, &self.free, p)
    }

    pub fn free_parameters(&self) -> &[Parameter] {
        &self.free_params
    }

    /// One pass: normal equations over the free parameters.
    pub fn normals(&self, p: &[f64]) -> Result<NormalEquations, EstimationError> {
        let x = self.full(p);
        self.lin.borrow_mut().normals(&x, &self.free)
    }

    pub fn accept(&self, p: &[f64]) -> Result<(), EstimationError> {
        let x = self.full(p);
        self.lin.borrow_mut().accept(&x)
    }

    /// Scaled step norm of a step in the free parameters.
    pub fn scaled_step(&self, step: &[f64]) -> f64 {
        step.iter()
            .zip(&self.free_params)
            .map(|(d, p)| (d / p.scale.max(f64::MIN_POSITIVE)).abs())
            .fold(0.0, f64::max)
    }
}

impl CostFunction for LinearizationOperator<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    /// One pass: Σ w r² (so argmin's own cost-only solvers can run on navcal problems too).
    fn cost(&self, p: &Vec<f64>) -> Result<f64, ArgminError> {
        let x = self.full(p);
        Ok(self.lin.borrow_mut().cost(&x)?)
    }
}

fn op<'p, 'a>(
    problem: &'p ArgminProblem<LinearizationOperator<'a>>,
) -> Result<&'p LinearizationOperator<'a>, ArgminError> {
    problem.problem.as_ref().ok_or_else(|| {
        EstimationError::InvalidInput("argmin problem has no operator".into()).into()
    })
}

fn counted<'a, T>(
    problem: &mut ArgminProblem<LinearizationOperator<'a>>,
    what: &'static str,
    f: impl FnOnce(&LinearizationOperator<'a>) -> Result<T, EstimationError>,
) -> Result<T, ArgminError> {
    *problem.counts.entry(what).or_insert(0) += 1;
    Ok(f(op(problem)?)?)
}

fn param_of(state: &StreamState) -> Result<Vec<f64>, ArgminError> {
    state.get_param().cloned().ok_or_else(|| {
        EstimationError::InvalidInput("argmin state has no parameter vector".into()).into()
    })
}

/// What [`run_streaming`] needs from a streaming argmin solver after the run.
pub trait StreamingSolver {
    fn label(&self) -> String;
    /// Normal equations the diagnostics come from.
    fn last_normals(&self) -> Option<&NormalEquations>;
    /// Cost at the start vector.
    fn initial_cost(&self) -> f64;
    /// Cost at the final iterate when it differs from the last normals' Σ w r².
    fn final_cost(&self) -> Option<f64>;
    /// Reason given for `SolverConverged`.
    fn converged_reason(&self) -> String;
}

/// Shared init: accept the start, one pass, input checks.
fn init_common(
    problem: &mut ArgminProblem<LinearizationOperator<'_>>,
    state: StreamState,
) -> Result<(StreamState, NormalEquations, Option<String>), ArgminError> {
    let p = param_of(&state)?;
    counted(problem, "accept_count", |o| o.accept(&p))?;
    let n = counted(problem, "normals_count", |o| o.normals(&p))?;
    let nfree = op(problem)?.free.len();
    if (n.rows() as usize) < nfree {
        return Err(EstimationError::TooFewObservations {
            rows: n.rows(),
            params: nfree,
        }
        .into());
    }
    let failure = (!n.rtr().is_finite()).then(|| "cost is not finite".to_string());
    let cost = n.rtr();
    let state = state.cost(cost);
    Ok((state, n, failure))
}

/// Streaming Gauss-Newton as an argmin `Solver`: the paper's iteration (one pass per
/// iteration, stop when the scaled step is `≤ ε`) with argmin's executor, observers and
/// iteration cap around it. Each iteration linearises at the new iterate, so the final
/// diagnostics are at the final point.
#[derive(Clone, Debug)]
pub struct StreamingGaussNewton {
    pub step_tolerance: f64,
    normals: Option<NormalEquations>,
    last_step: f64,
    initial_cost: f64,
}

impl StreamingGaussNewton {
    pub fn new(step_tolerance: f64) -> Self {
        Self {
            step_tolerance,
            normals: None,
            last_step: f64::INFINITY,
            initial_cost: f64::NAN,
        }
    }
}

impl<'a> ArgminSolver<LinearizationOperator<'a>, StreamState> for StreamingGaussNewton {
    fn name(&self) -> &str {
        "navcal streaming Gauss-Newton"
    }

    fn init(
        &mut self,
        problem: &mut ArgminProblem<LinearizationOperator<'a>>,
        state: StreamState,
    ) -> Result<(StreamState, Option<KV>), ArgminError> {
        let (mut state, n, failure) = init_common(problem, state)?;
        self.initial_cost = n.rtr();
        self.normals = Some(n);
        if let Some(reason) = failure {
            state = state.terminate_with(TerminationReason::SolverExit(reason));
        }
        Ok((state, None))
    }

    fn next_iter(
        &mut self,
        problem: &mut ArgminProblem<LinearizationOperator<'a>>,
        state: StreamState,
    ) -> Result<(StreamState, Option<KV>), ArgminError> {
        let p = param_of(&state)?;
        let Some(n) = self.normals.as_ref() else {
            return Err(EstimationError::InvalidInput(
                "streaming Gauss-Newton was not initialised".into(),
            )
            .into());
        };
        let cost = n.rtr();
        let step = match n.step(0.0, op(problem)?.free_parameters()) {
            Ok(s) => s,
            Err(EstimationError::Singular(s)) => {
                return Ok((
                    state.terminate_with(TerminationReason::SolverExit(s.to_string())),
                    None,
                ));
            }
            Err(e) => return Err(e.into()),
        };
        let size = op(problem)?.scaled_step(&step);
        let p_new: Vec<f64> = p.iter().zip(&step).map(|(a, d)| a + d).collect();
        counted(problem, "accept_count", |o| o.accept(&p_new))?;
        let n_new = counted(problem, "normals_count", |o| o.normals(&p_new))?;
        self.last_step = size;
        let new_cost = n_new.rtr();
        self.normals = Some(n_new);
        let kv = argmin::kv!("cost" => cost; "step" => size; "damping" => 0.0;);
        let mut state = state.param(p_new).cost(new_cost);
        if !new_cost.is_finite() {
            state =
                state.terminate_with(TerminationReason::SolverExit("cost is not finite".into()));
        }
        Ok((state, Some(kv)))
    }

    fn terminate(&mut self, _state: &StreamState) -> TerminationStatus {
        if self.last_step <= self.step_tolerance {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

impl StreamingSolver for StreamingGaussNewton {
    fn label(&self) -> String {
        "argmin-gauss-newton".into()
    }
    fn last_normals(&self) -> Option<&NormalEquations> {
        self.normals.as_ref()
    }
    fn initial_cost(&self) -> f64 {
        self.initial_cost
    }
    fn final_cost(&self) -> Option<f64> {
        None
    }
    fn converged_reason(&self) -> String {
        format!(
            "scaled step {:.3e} <= {:.1e}",
            self.last_step, self.step_tolerance
        )
    }
}

/// Streaming Levenberg–Marquardt as an argmin `Solver`: the algorithm of
/// [`LevenbergMarquardt`] (Marquardt scaling, gain ratio from [`Linearization::cost`],
/// Nielsen's damping), one trial step per argmin iteration.
#[derive(Clone, Debug)]
pub struct StreamingLevenbergMarquardt {
    pub config: LevenbergMarquardt,
    normals: Option<NormalEquations>,
    damping: Damping,
    converged: Option<String>,
    initial_cost: f64,
    final_cost: Option<f64>,
}

impl StreamingLevenbergMarquardt {
    pub fn new(config: LevenbergMarquardt) -> Self {
        Self {
            damping: Damping::new(config.initial_damping),
            config,
            normals: None,
            converged: None,
            initial_cost: f64::NAN,
            final_cost: None,
        }
    }
}

impl<'a> ArgminSolver<LinearizationOperator<'a>, StreamState> for StreamingLevenbergMarquardt {
    fn name(&self) -> &str {
        "navcal streaming Levenberg-Marquardt"
    }

    fn init(
        &mut self,
        problem: &mut ArgminProblem<LinearizationOperator<'a>>,
        state: StreamState,
    ) -> Result<(StreamState, Option<KV>), ArgminError> {
        if !(self.config.initial_damping > 0.0 && self.config.initial_damping.is_finite()) {
            return Err(EstimationError::InvalidInput(format!(
                "argmin_lm: initial_damping must be positive and finite, got {}",
                self.config.initial_damping
            ))
            .into());
        }
        let (mut state, n, failure) = init_common(problem, state)?;
        self.initial_cost = n.rtr();
        self.normals = Some(n);
        self.damping = Damping::new(self.config.initial_damping);
        if let Some(reason) = failure {
            state = state.terminate_with(TerminationReason::SolverExit(reason));
        }
        Ok((state, None))
    }

    fn next_iter(
        &mut self,
        problem: &mut ArgminProblem<LinearizationOperator<'a>>,
        state: StreamState,
    ) -> Result<(StreamState, Option<KV>), ArgminError> {
        let p = param_of(&state)?;
        let Some(n) = self.normals.as_ref() else {
            return Err(
                EstimationError::InvalidInput("streaming LM was not initialised".into()).into(),
            );
        };
        let lambda = self.damping.lambda;
        let cost = n.rtr();
        let step = match n.step(lambda, op(problem)?.free_parameters()) {
            Ok(s) => s,
            Err(EstimationError::Singular(s)) => {
                return Ok((
                    state.terminate_with(TerminationReason::SolverExit(s.to_string())),
                    None,
                ));
            }
            Err(e) => return Err(e.into()),
        };
        let size = op(problem)?.scaled_step(&step);
        let predicted = predicted_reduction(n, &step);
        let kv = argmin::kv!("cost" => cost; "step" => size; "damping" => lambda;);
        let trial: Vec<f64> = p.iter().zip(&step).map(|(a, d)| a + d).collect();
        let trial_cost = problem.cost(&trial)?;
        let rho = if trial_cost.is_finite() {
            gain_ratio(cost - trial_cost, predicted)
        } else {
            -1.0
        };
        let tol = self.config.step_tolerance;
        if rho > 0.0 {
            counted(problem, "accept_count", |o| o.accept(&trial))?;
            if size <= tol {
                self.converged = Some(format!("scaled step {size:.3e} <= {tol:.1e}"));
                self.final_cost = Some(trial_cost);
                return Ok((state.param(trial).cost(trial_cost), Some(kv)));
            }
            let n_new = counted(problem, "normals_count", |o| o.normals(&trial))?;
            let new_cost = n_new.rtr();
            self.normals = Some(n_new);
            self.damping.accepted(rho);
            let mut state = state.param(trial).cost(new_cost);
            if !new_cost.is_finite() {
                state = state
                    .terminate_with(TerminationReason::SolverExit("cost is not finite".into()));
            }
            Ok((state, Some(kv)))
        } else {
            if size <= tol {
                self.converged = Some(format!(
                    "scaled step {size:.3e} <= {tol:.1e} (no further decrease)"
                ));
                return Ok((state, Some(kv)));
            }
            self.damping.rejected();
            if self.damping.lambda > self.config.max_damping {
                let reason = format!(
                    "damping {:.3e} exceeds {:.1e}: no step decreases the cost",
                    self.damping.lambda, self.config.max_damping
                );
                return Ok((
                    state.terminate_with(TerminationReason::SolverExit(reason)),
                    Some(kv),
                ));
            }
            Ok((state, Some(kv)))
        }
    }

    fn terminate(&mut self, _state: &StreamState) -> TerminationStatus {
        if self.converged.is_some() {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

impl StreamingSolver for StreamingLevenbergMarquardt {
    fn label(&self) -> String {
        "argmin-levenberg-marquardt".into()
    }
    fn last_normals(&self) -> Option<&NormalEquations> {
        self.normals.as_ref()
    }
    fn initial_cost(&self) -> f64 {
        self.initial_cost
    }
    fn final_cost(&self) -> Option<f64> {
        self.final_cost
    }
    fn converged_reason(&self) -> String {
        self.converged.clone().unwrap_or_default()
    }
}

/// Run a streaming argmin solver on `lin` from `x0` over the parameters `mask` frees, at
/// most `max_iterations` argmin iterations. `configure` may add observers (or a timeout)
/// to the executor; pass `|e| e` for none. The history comes from a [`HistoryObserver`].
pub fn run_streaming<'a, S, C>(
    lin: &'a mut dyn Linearization,
    x0: &[f64],
    mask: &Mask,
    solver: S,
    max_iterations: u64,
    configure: C,
) -> Result<SolveSummary, EstimationError>
where
    S: ArgminSolver<LinearizationOperator<'a>, StreamState> + StreamingSolver,
    C: FnOnce(
        Executor<LinearizationOperator<'a>, S, StreamState>,
    ) -> Executor<LinearizationOperator<'a>, S, StreamState>,
{
    let operator = LinearizationOperator::new(lin, x0, mask)?;
    let free = operator.free.clone();
    let p0 = operator.start();
    let history = HistoryObserver::new();
    let executor = Executor::new(operator, solver)
        .configure(|s| s.param(p0).max_iters(max_iterations))
        .add_observer(history.clone(), ObserverMode::Always);
    let result = configure(executor).run().map_err(from_argmin)?;
    let state = &result.state;
    let solver = &result.solver;
    let mut termination = translate(
        state.get_termination_reason(),
        state.get_iter(),
        &solver.converged_reason(),
    );
    // As for the navcal solvers: a final matrix that is singular without damping means the
    // answer is not determined, whatever the iterations did.
    if !termination.is_failed() {
        if let (Some(n), Some(o)) = (solver.last_normals(), result.problem.problem.as_ref()) {
            if let Some(reason) = singular_reason(n, o.free_parameters())? {
                termination = Termination::Failed { reason };
            }
        }
    }
    let p = state.get_param().cloned().unwrap_or_default();
    let passes = result
        .problem
        .counts
        .get("normals_count")
        .copied()
        .unwrap_or(0)
        + result
            .problem
            .counts
            .get("cost_count")
            .copied()
            .unwrap_or(0);
    let Some(operator) = result.problem.problem.as_ref() else {
        return Err(EstimationError::InvalidInput(
            "argmin returned no operator".into(),
        ));
    };
    let x = operator.full(&p);
    let lin_ref = operator.lin.borrow();
    let mut summary = summarise(
        solver.label(),
        &**lin_ref,
        termination,
        state.get_iter() as usize,
        passes as usize,
        x,
        &free,
        solver.initial_cost(),
        solver.last_normals(),
        history.records(),
    );
    if let Some(c) = solver.final_cost() {
        summary.final_cost = c;
        if summary.rows > 0 {
            summary.rms = (c / summary.rows as f64).sqrt();
        }
    }
    Ok(summary)
}

/// [`StreamingGaussNewton`] in argmin's executor, as a navcal [`Solver`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArgminGaussNewton {
    pub max_iterations: usize,
    /// ε on the scaled step.
    pub step_tolerance: f64,
}

impl Default for ArgminGaussNewton {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            step_tolerance: 1e-9,
        }
    }
}

#[typetag::serde(name = "argmin_gauss_newton")]
impl Solver for ArgminGaussNewton {
    fn name(&self) -> String {
        "argmin-gauss-newton".into()
    }

    fn solve(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
    ) -> Result<SolveSummary, EstimationError> {
        run_streaming(
            lin,
            x0,
            mask,
            StreamingGaussNewton::new(self.step_tolerance),
            self.max_iterations as u64,
            |e| e,
        )
    }
}

/// [`StreamingLevenbergMarquardt`] in argmin's executor, as a navcal [`Solver`]. The
/// fields mean what they mean for [`LevenbergMarquardt`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArgminLevenbergMarquardt {
    pub max_iterations: usize,
    pub step_tolerance: f64,
    pub initial_damping: f64,
    pub max_damping: f64,
}

impl Default for ArgminLevenbergMarquardt {
    fn default() -> Self {
        let lm = LevenbergMarquardt::default();
        Self {
            max_iterations: lm.max_iterations,
            step_tolerance: lm.step_tolerance,
            initial_damping: lm.initial_damping,
            max_damping: lm.max_damping,
        }
    }
}

impl ArgminLevenbergMarquardt {
    pub fn config(&self) -> LevenbergMarquardt {
        LevenbergMarquardt {
            max_iterations: self.max_iterations,
            step_tolerance: self.step_tolerance,
            initial_damping: self.initial_damping,
            max_damping: self.max_damping,
        }
    }
}

#[typetag::serde(name = "argmin_lm")]
impl Solver for ArgminLevenbergMarquardt {
    fn name(&self) -> String {
        "argmin-levenberg-marquardt".into()
    }

    fn solve(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
    ) -> Result<SolveSummary, EstimationError> {
        run_streaming(
            lin,
            x0,
            mask,
            StreamingLevenbergMarquardt::new(self.config()),
            self.max_iterations as u64,
            |e| e,
        )
    }
}
