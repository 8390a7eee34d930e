//! The solvers run by argmin's `Executor`: `kind = "argmin_gauss_newton"` and
//! `kind = "argmin_lm"`. Each is a thin adapter, an argmin `Solver` whose `next_iter` calls
//! the same [`StepMachine`] the native solver runs, so the iterates are the native ones;
//! argmin contributes its executor, its iteration cap and its observers (the history of
//! these solvers is what a [`HistoryObserver`] saw).
//!
//! Every use of argmin in the library is in this one module, on purpose: argmin 0.11's
//! math traits come from argmin-math 0.5.1, which implements them only for nalgebra ≤ 0.34
//! (feature `nalgebra_v0_34`) and faer ≤ 0.23, which is why the workspace pins nalgebra
//! and faer (the parameters here are plain `Vec<f64>`, but the test oracle in
//! `tests/common/argmin_native.rs` runs argmin's own GaussNewton on nalgebra types). When
//! argmin moves, this file and that oracle are the only ones that have to.

use std::cell::RefCell;
use std::sync::{Arc, Mutex};

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{
    Error as ArgminError, Executor, IterState, Problem as ArgminProblem, Solver as ArgminSolver,
    State, TerminationReason, KV,
};
use serde::{Deserialize, Serialize};

use crate::error::EstimationError;
use crate::linearization::Linearization;
use crate::lm::LevenbergMarquardt;
use crate::params::Mask;
use crate::solver::{GaussNewton, Run, Solver, SolverState, StepMachine};
use crate::summary::{IterationRecord, SolveSummary, Termination};

/// argmin's iteration state here: the free parameters and the cost `Σ w r²` before the
/// step.
pub type StreamState = IterState<Vec<f64>, (), (), (), (), f64>;

/// argmin's errors are `anyhow::Error`; ours travel inside them and come back out intact.
fn from_argmin(e: ArgminError) -> EstimationError {
    match e.downcast::<EstimationError>() {
        Ok(ours) => ours,
        Err(other) => EstimationError::InvalidInput(format!("argmin: {other:#}")),
    }
}

/// An argmin observer that turns each iteration's key-value log into an
/// [`IterationRecord`] (keys `iteration`, `cost`, `step`, `damping`). An iteration that
/// stopped before deciding a step logs nothing and is not recorded.
#[derive(Clone, Default)]
pub struct HistoryObserver {
    records: Arc<Mutex<Vec<IterationRecord>>>,
}

impl HistoryObserver {
    pub fn new() -> Self {
        Self::default()
    }

    /// An observer whose record starts with `records` (a resumed run's history).
    fn with_records(records: Vec<IterationRecord>) -> Self {
        Self {
            records: Arc::new(Mutex::new(records)),
        }
    }

    /// The records so far (the observer is shared with the executor).
    pub fn records(&self) -> Vec<IterationRecord> {
        self.records.lock().map(|r| r.clone()).unwrap_or_default()
    }
}

impl<I: State> Observe<I> for HistoryObserver {
    fn observe_iter(&mut self, _state: &I, kv: &KV) -> Result<(), ArgminError> {
        let Some(iteration) = kv.get("iteration").and_then(|v| v.get_uint()) else {
            return Ok(());
        };
        let get = |k: &str| kv.get(k).and_then(|v| v.get_float()).unwrap_or(f64::NAN);
        if let Ok(mut r) = self.records.lock() {
            r.push(IterationRecord {
                iteration: iteration as usize,
                cost: get("cost"),
                step: get("step"),
                damping: get("damping"),
            });
        }
        Ok(())
    }
}

/// argmin's `Problem<O>` owns its operator, so the operator holds the exclusive borrow of
/// the [`Linearization`]; it is in a `RefCell` because argmin hands the operator out by
/// shared reference while a pass mutates the linearization (its source, its robust state).
pub struct LinearizationOperator<'a> {
    lin: RefCell<&'a mut dyn Linearization>,
}

/// A [`StepMachine`] as an argmin `Solver`: `next_iter` is one iteration of the driver's
/// run (so history, checkpoints and passes are the native ones).
pub struct ArgminSteps<'s, M> {
    run: Run<'s, M>,
    stop: Option<Termination>,
}

impl<M: StepMachine> ArgminSteps<'_, M> {
    fn param(&self) -> Vec<f64> {
        self.run.progress.free_values()
    }
}

impl<'a, M: StepMachine> ArgminSolver<LinearizationOperator<'a>, StreamState>
    for ArgminSteps<'_, M>
{
    fn name(&self) -> &str {
        "navcal step machine"
    }

    fn init(
        &mut self,
        _problem: &mut ArgminProblem<LinearizationOperator<'a>>,
        state: StreamState,
    ) -> Result<(StreamState, Option<KV>), ArgminError> {
        let cost = self.run.progress.initial_cost;
        Ok((state.param(self.param()).cost(cost), None))
    }

    fn next_iter(
        &mut self,
        problem: &mut ArgminProblem<LinearizationOperator<'a>>,
        state: StreamState,
    ) -> Result<(StreamState, Option<KV>), ArgminError> {
        let operator = problem.problem.as_ref().ok_or_else(|| {
            ArgminError::from(EstimationError::InvalidInput(
                "argmin problem has no operator".into(),
            ))
        })?;
        let recorded = self.run.progress.history.len();
        let stop = {
            let mut lin = operator.lin.borrow_mut();
            self.run.iterate(&mut **lin)?
        };
        let kv = self.run.progress.history.get(recorded).map(|r| {
            argmin::kv!(
                "iteration" => r.iteration as u64;
                "cost" => r.cost;
                "step" => r.step;
                "damping" => r.damping;
            )
        });
        let cost = kv
            .as_ref()
            .and_then(|k| k.get("cost"))
            .and_then(|v| v.get_float())
            .unwrap_or(state.get_cost());
        let mut state = state.param(self.param()).cost(cost);
        if let Some(t) = stop {
            state = state.terminate_with(match &t {
                Termination::Failed { reason } => TerminationReason::SolverExit(reason.clone()),
                _ => TerminationReason::SolverConverged,
            });
            self.stop = Some(t);
        }
        Ok((state, kv))
    }
}

/// Run `machine` in argmin's `Executor` on `lin` from `x0` (or `resume`) over the
/// parameters `mask` frees. `configure` may add observers (or a timeout) to the executor;
/// pass `|e| e` for none.
pub fn run_argmin<'a, 's, M, C>(
    machine: M,
    lin: &'a mut dyn Linearization,
    x0: &[f64],
    mask: &Mask,
    resume: Option<SolverState>,
    save: &'s mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
    configure: C,
) -> Result<SolveSummary, EstimationError>
where
    M: StepMachine,
    C: FnOnce(
        Executor<LinearizationOperator<'a>, ArgminSteps<'s, M>, StreamState>,
    ) -> Executor<LinearizationOperator<'a>, ArgminSteps<'s, M>, StreamState>,
{
    let run = Run::begin(machine, &mut *lin, x0, mask, resume, save)?;
    let remaining = run
        .machine
        .max_iterations()
        .saturating_sub(run.progress.iteration) as u64;
    let history = HistoryObserver::with_records(run.progress.history.clone());
    let solver = ArgminSteps { run, stop: None };
    let p0 = solver.param();
    let operator = LinearizationOperator {
        lin: RefCell::new(lin),
    };
    let executor = Executor::new(operator, solver)
        .configure(|s| s.param(p0).max_iters(remaining))
        .add_observer(history.clone(), ObserverMode::Always);
    let result = configure(executor).run().map_err(from_argmin)?;
    let reason = result.state.get_termination_reason().cloned();
    let ArgminSteps { run, stop } = result.solver;
    let termination = match (stop, reason) {
        (Some(t), _) => t,
        (None, Some(TerminationReason::MaxItersReached)) => run.cap(),
        (None, other) => Termination::Failed {
            reason: match other {
                Some(r) => format!("argmin: {}", r.text()),
                None => "argmin: executor stopped without a termination reason".into(),
            },
        },
    };
    let Some(operator) = result.problem.problem else {
        return Err(EstimationError::InvalidInput(
            "argmin returned no operator".into(),
        ));
    };
    let lin = operator.lin.into_inner();
    run.finish(lin, termination, Some(history.records()))
}

/// [`GaussNewton`] run by argmin's executor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ArgminGaussNewton(pub GaussNewton);

#[typetag::serde(name = "argmin_gauss_newton")]
impl Solver for ArgminGaussNewton {
    fn name(&self) -> String {
        "argmin-gauss-newton".into()
    }

    fn solve_resumable(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
        resume: Option<SolverState>,
        save: &mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
    ) -> Result<SolveSummary, EstimationError> {
        let machine = self.0.machine(self.name());
        run_argmin(machine, lin, x0, mask, resume, save, |e| e)
    }
}

/// [`LevenbergMarquardt`] run by argmin's executor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ArgminLevenbergMarquardt(pub LevenbergMarquardt);

#[typetag::serde(name = "argmin_lm")]
impl Solver for ArgminLevenbergMarquardt {
    fn name(&self) -> String {
        "argmin-levenberg-marquardt".into()
    }

    fn solve_resumable(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
        resume: Option<SolverState>,
        save: &mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
    ) -> Result<SolveSummary, EstimationError> {
        let machine = self.0.machine(self.name());
        run_argmin(machine, lin, x0, mask, resume, save, |e| e)
    }
}
