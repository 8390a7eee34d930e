//! Solvers and the one driver that runs them. A solver is a configuration (registered with
//! typetag, so configs name it: `kind = "gauss_newton"`) that builds a [`StepMachine`]: the
//! algorithm as `start` + `next_iter`, deciding one step at a time over a [`Linearization`].
//! [`drive`] owns everything around the steps: input checks, the iteration cap, the
//! history, checkpoint save and resume ([`SolverState`]) and the final [`SolveSummary`].
//! The argmin adapters (`argmin_glue`) run the same machines inside argmin's `Executor`.
//!
//! [`GaussNewton`] is the paper's iteration (eqs. 16-21): one pass per iteration, step
//! `Δ = −N⁻¹b`, stop when the step is below ε (here ε is on the step in units of each
//! parameter's `scale`, so one tolerance fits every unit) or at the iteration cap.

use serde::{Deserialize, Serialize};

use crate::damping::Damping;
use crate::diagnostics::Diagnostics;
use crate::error::EstimationError;
use crate::linearization::Linearization;
use crate::normal::NormalEquations;
use crate::params::{Mask, Parameter};
use crate::summary::{IterationRecord, SolveSummary, Termination};

/// A step-deciding algorithm, as configured.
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
    ) -> Result<SolveSummary, EstimationError> {
        self.solve_resumable(lin, x0, mask, None, &mut |_| Ok(()))
    }

    /// [`Solver::solve`], resuming from a saved state and handing `save` the state after
    /// every iteration it can be resumed from (for checkpoints).
    fn solve_resumable(
        &self,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
        resume: Option<SolverState>,
        save: &mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
    ) -> Result<SolveSummary, EstimationError>;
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
    /// Levenberg–Marquardt's damping in force (absent for Gauss-Newton).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<Damping>,
}

/// What a step machine works on, owned by the driver: the iterate and the counters of the
/// run.
#[derive(Clone, Debug)]
pub struct Progress {
    /// Full parameter vector (the machine moves only the free entries).
    pub x: Vec<f64>,
    /// Indices of the free parameters.
    pub free: Vec<usize>,
    /// The free parameters, in the order of `free`.
    pub free_params: Vec<Parameter>,
    /// Iterations completed (what the iteration cap counts).
    pub iteration: usize,
    /// Passes over the observations.
    pub passes: usize,
    /// Σ w r² at the start vector (NaN until the first pass).
    pub initial_cost: f64,
    pub history: Vec<IterationRecord>,
}

impl Progress {
    /// Scaled step norm `max_i |Δ_i| / scale_i` of a step in the free parameters.
    pub fn scaled_step(&self, step: &[f64]) -> f64 {
        step.iter()
            .zip(&self.free_params)
            .map(|(d, p)| (d / p.scale.max(f64::MIN_POSITIVE)).abs())
            .fold(0.0, f64::max)
    }

    /// `x` moved by a step in the free parameters.
    pub fn moved(&self, step: &[f64]) -> Vec<f64> {
        let mut x = self.x.clone();
        for (k, &i) in self.free.iter().enumerate() {
            x[i] += step[k];
        }
        x
    }

    /// Record the iteration about to complete (number `iteration`).
    pub fn record(&mut self, iteration: usize, cost: f64, step: f64, damping: f64) {
        self.history.push(IterationRecord {
            iteration,
            cost,
            step,
            damping,
        });
    }

    /// The free entries of `x`.
    pub fn free_values(&self) -> Vec<f64> {
        self.free.iter().map(|&i| self.x[i]).collect()
    }

    /// A first pass with fewer residual rows than free parameters is invalid input.
    pub fn check_rows(&self, n: &NormalEquations) -> Result<(), EstimationError> {
        if (n.rows() as usize) < self.free.len() {
            return Err(EstimationError::TooFewObservations {
                rows: n.rows(),
                params: self.free.len(),
            });
        }
        Ok(())
    }
}

/// Outcome of one iteration.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    Continue,
    Stop(Termination),
}

/// One iterative algorithm as a state machine (argmin's `init`/`next_iter` split): the
/// driver calls [`StepMachine::start`] once, [`StepMachine::next_iter`] until it stops or
/// the cap is reached, then [`StepMachine::finish`].
pub trait StepMachine {
    /// Name for the summary.
    fn name(&self) -> String;

    fn max_iterations(&self) -> usize;

    /// Set up at `p.x`, a start vector or a resumed iterate (then `resumed` is its state).
    /// A configuration that cannot run is `InvalidInput`.
    fn start(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
        resumed: Option<&SolverState>,
    ) -> Result<(), EstimationError>;

    /// One iteration: decide a step, move `p.x`, count passes, record history.
    fn next_iter(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
    ) -> Result<Step, EstimationError>;

    /// Final checks after the loop ended with `termination`.
    fn finish(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
        termination: Termination,
    ) -> Result<Termination, EstimationError> {
        let _ = (lin, p);
        Ok(termination)
    }

    /// Normal equations the diagnostics come from.
    fn normals(&self) -> Option<&NormalEquations>;

    /// Cost at the final iterate when it differs from [`StepMachine::normals`]' Σ w r².
    fn final_cost(&self) -> Option<f64> {
        None
    }

    /// Whether the state after the iteration just done can be saved and resumed from
    /// without changing the run (a resume must redo exactly what the run would do next).
    fn resumable(&self) -> bool {
        true
    }

    /// Damping to save in a checkpoint.
    fn damping(&self) -> Option<Damping> {
        None
    }
}

/// A run of one step machine, between [`Run::begin`] and [`Run::finish`]. [`drive`] loops
/// over [`Run::iterate`]; the argmin adapters call the same three from argmin's executor.
pub(crate) struct Run<'s, M> {
    pub(crate) machine: M,
    pub(crate) progress: Progress,
    save: &'s mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
}

impl<'s, M: StepMachine> Run<'s, M> {
    pub(crate) fn begin(
        mut machine: M,
        lin: &mut dyn Linearization,
        x0: &[f64],
        mask: &Mask,
        resume: Option<SolverState>,
        save: &'s mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
    ) -> Result<Self, EstimationError> {
        check_input(lin, x0, mask)?;
        let free = mask.free_indices();
        let free_params = free.iter().map(|&i| lin.parameters()[i].clone()).collect();
        let mut progress = Progress {
            x: x0.to_vec(),
            free,
            free_params,
            iteration: 0,
            passes: 0,
            initial_cost: f64::NAN,
            history: Vec::new(),
        };
        if let Some(st) = &resume {
            if st.x.len() != x0.len() {
                return Err(EstimationError::InvalidInput(
                    "checkpointed iterate has the wrong number of parameters".into(),
                ));
            }
            progress.x = st.x.clone();
            progress.iteration = st.iteration;
            progress.passes = st.passes;
            progress.initial_cost = st.initial_cost;
            progress.history = st.history.clone();
        }
        machine.start(lin, &mut progress, resume.as_ref())?;
        Ok(Self {
            machine,
            progress,
            save,
        })
    }

    /// One iteration; `Some` when the machine stopped.
    pub(crate) fn iterate(
        &mut self,
        lin: &mut dyn Linearization,
    ) -> Result<Option<Termination>, EstimationError> {
        match self.machine.next_iter(lin, &mut self.progress)? {
            Step::Stop(t) => Ok(Some(t)),
            Step::Continue => {
                if self.machine.resumable() {
                    let p = &self.progress;
                    (self.save)(&SolverState {
                        iteration: p.iteration,
                        passes: p.passes,
                        x: p.x.clone(),
                        initial_cost: p.initial_cost,
                        history: p.history.clone(),
                        damping: self.machine.damping(),
                    })?;
                }
                Ok(None)
            }
        }
    }

    pub(crate) fn cap(&self) -> Termination {
        Termination::IterationCap {
            iterations: self.machine.max_iterations(),
        }
    }

    /// The summary; `history` replaces the driver's own record when given (the argmin
    /// route takes it from argmin's observer).
    pub(crate) fn finish(
        mut self,
        lin: &mut dyn Linearization,
        termination: Termination,
        history: Option<Vec<IterationRecord>>,
    ) -> Result<SolveSummary, EstimationError> {
        let termination = self.machine.finish(lin, &mut self.progress, termination)?;
        let p = self.progress;
        let mut summary = summarise(
            self.machine.name(),
            lin,
            termination,
            p.iteration,
            p.passes,
            p.x,
            &p.free_params,
            p.initial_cost,
            self.machine.normals(),
            history.unwrap_or(p.history),
        );
        if let Some(c) = self.machine.final_cost() {
            summary.final_cost = c;
            if summary.rows > 0 {
                summary.rms = (c / summary.rows as f64).sqrt();
            }
        }
        Ok(summary)
    }
}

/// Run `machine` from `x0` (or from `resume`) over the parameters `mask` frees: the one
/// loop every native solver shares.
pub fn drive<M: StepMachine>(
    machine: M,
    lin: &mut dyn Linearization,
    x0: &[f64],
    mask: &Mask,
    resume: Option<SolverState>,
    save: &mut dyn FnMut(&SolverState) -> Result<(), EstimationError>,
) -> Result<SolveSummary, EstimationError> {
    let mut run = Run::begin(machine, lin, x0, mask, resume, save)?;
    let mut termination = run.cap();
    while run.progress.iteration < run.machine.max_iterations() {
        if let Some(t) = run.iterate(lin)? {
            termination = t;
            break;
        }
    }
    run.finish(lin, termination, None)
}

/// Check the input common to every solver.
pub(crate) fn check_input(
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

/// Finish a summary: diagnostics from the last normals.
#[allow(clippy::too_many_arguments)]
fn summarise(
    solver: String,
    lin: &dyn Linearization,
    termination: Termination,
    iterations: usize,
    passes: usize,
    x: Vec<f64>,
    free_params: &[Parameter],
    initial_cost: f64,
    last: Option<&NormalEquations>,
    history: Vec<IterationRecord>,
) -> SolveSummary {
    let (final_cost, rows, observations, diagnostics) = match last {
        Some(n) => (
            n.rtr(),
            n.rows(),
            n.observations(),
            Some(Diagnostics::from_normals(n, free_params, None)),
        ),
        None => (f64::NAN, 0, 0, None),
    };
    SolveSummary {
        solver,
        termination,
        iterations,
        passes,
        x,
        free: free_params.iter().map(|p| p.name.clone()).collect(),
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
        excluded: lin.excluded(),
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

impl GaussNewton {
    /// The step machine of this configuration, reporting as `name`.
    pub fn machine(&self, name: String) -> GaussNewtonSteps {
        GaussNewtonSteps {
            config: self.clone(),
            name,
            last: None,
            prev_cost: None,
        }
    }
}

/// Gauss-Newton's step machine: each iteration is one pass (the normals at `x`) and the
/// step from them; the diagnostics come from the normals before the last (negligible)
/// step, which saves a pass.
#[derive(Clone, Debug)]
pub struct GaussNewtonSteps {
    config: GaussNewton,
    name: String,
    last: Option<NormalEquations>,
    prev_cost: Option<f64>,
}

/// The relative change of the cost between two passes below which a negligible predicted
/// decrease ends a Gauss-Newton solve (see [`GaussNewtonSteps`]' stopping rules): far above
/// the rounding of a pass (~1e-11 on a nearly free direction), far below a reweighting's.
const SETTLED_COST: f64 = 1e-9;

impl StepMachine for GaussNewtonSteps {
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
        _resumed: Option<&SolverState>,
    ) -> Result<(), EstimationError> {
        self.prev_cost = p.history.last().map(|h| h.cost);
        lin.accept(&p.x)
    }

    fn next_iter(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
    ) -> Result<Step, EstimationError> {
        let it = p.iteration;
        let n = lin.normals(&p.x, &p.free)?;
        p.passes += 1;
        if it == 0 {
            p.initial_cost = n.rtr();
            p.check_rows(&n)?;
        }
        let cost = n.rtr();
        if !cost.is_finite() {
            self.last = Some(n);
            return Ok(Step::Stop(Termination::Failed {
                reason: "cost is not finite".into(),
            }));
        }
        let tol = &self.config;
        let moved_cost = self.prev_cost.map(|c| (c - cost).abs());
        let stalled = self
            .prev_cost
            .map(|c| (c - cost).abs() <= tol.cost_tolerance * c.abs())
            .unwrap_or(false);
        self.prev_cost = Some(cost);
        let step = match n.step(0.0, &p.free_params) {
            Ok(s) => s,
            Err(EstimationError::Singular(s)) => {
                self.last = Some(n);
                return Ok(Step::Stop(Termination::Failed {
                    reason: s.to_string(),
                }));
            }
            Err(e) => return Err(e),
        };
        let size = p.scaled_step(&step);
        let predicted = n.predicted_reduction(&step);
        p.record(it, cost, size, 0.0);
        p.x = p.moved(&step);
        p.iteration = it + 1;
        self.last = Some(n);
        lin.accept(&p.x)?;
        if size <= tol.step_tolerance {
            return Ok(Step::Stop(Termination::Converged {
                reason: format!("scaled step {size:.3e} <= {:.1e}", tol.step_tolerance),
            }));
        }
        // The step's own prediction: when what it could still gain is below the cost
        // tolerance, the solve is done even if the evaluated cost wobbles above it (a
        // nearly free direction, such as a mounting under a loose attitude prior, makes
        // the pass's rounding noise ~1e-11 of the cost, which the stall rule never beats).
        // Only once the cost has (nearly) stopped moving between passes: a reweighting
        // linearization (a robust loss) folds each pass with the weights of the one before,
        // so a small prediction alone means optimal for the old weights; a pass that barely
        // changed the cost means the weights have settled too. (Both read from the history,
        // so a resumed run stops where the uninterrupted one does.)
        let negligible = predicted.abs() <= tol.cost_tolerance * cost.abs();
        let settled = negligible && moved_cost.is_some_and(|d| d <= SETTLED_COST * cost.abs());
        if settled {
            return Ok(Step::Stop(Termination::Converged {
                reason: format!(
                    "the step predicts a decrease of {:.1e} of the cost, below {:.1e} (scaled step {size:.3e})",
                    predicted.abs() / cost.abs().max(f64::MIN_POSITIVE),
                    tol.cost_tolerance
                ),
            }));
        }
        if stalled {
            return Ok(Step::Stop(Termination::Converged {
                reason: format!(
                    "cost changed by less than {:.1e} of itself (scaled step {size:.3e})",
                    tol.cost_tolerance
                ),
            }));
        }
        Ok(Step::Continue)
    }

    /// Stopped at the cap, the last step was not negligible: the normals (and so the
    /// summary's cost, RMS and σ) are rebuilt at the returned iterate with one more pass,
    /// as Levenberg–Marquardt does, so an unconverged result is described as it is, not as
    /// the point before its last step.
    fn finish(
        &mut self,
        lin: &mut dyn Linearization,
        p: &mut Progress,
        termination: Termination,
    ) -> Result<Termination, EstimationError> {
        if matches!(termination, Termination::IterationCap { .. }) {
            let n = lin.normals(&p.x, &p.free)?;
            p.passes += 1;
            self.last = Some(n);
        }
        Ok(termination)
    }

    fn normals(&self) -> Option<&NormalEquations> {
        self.last.as_ref()
    }
}

#[typetag::serde(name = "gauss_newton")]
impl Solver for GaussNewton {
    fn name(&self) -> String {
        "gauss-newton".into()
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
