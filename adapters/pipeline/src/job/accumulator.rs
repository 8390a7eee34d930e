//! One pass of one stage's Gauss-Newton solve as a value ([`PassAccumulator`]), folded
//! batch by batch and merged, for engines that keep the loop themselves (Dask, Ray, a user's
//! own map-reduce; `navcal.Accumulator` is its Python face). It folds with the job's
//! [`PartFolder::fold`], merges with [`Part::merge`] and keeps the job's robust state as the
//! pull-based job does ([`absorb_scale`], [`note_excluded`]). Its step is the estimator's own
//! Gauss-Newton step machine (its stopping rule included) fed the merged normal equations,
//! so the iterates are `navcal calibrate`'s.
//!
//! Under a robust loss each iteration is two passes, as in the solver: a *scale* pass (the
//! solver's `accept`: the histogram of the residuals at the new point, whose merged median
//! is the next scale) and a *normals* pass weighted by that scale. [`PassAccumulator::step`]
//! gives the next pass, carrying what the passes hand on: the scale in force, the rows
//! excluded so far, the iteration count and the cost history of the stopping rule.
//!
//! The per-image attitude term eliminates each image's parameters from its rows together,
//! so every row of an image must be in one batch: an accumulator keeps the images it has
//! folded (as runs of consecutive ids), and a fold or a merge that would see an image twice
//! is refused, naming it, rather than answered wrongly.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use navcal_estimator::{
    EstimationError, GaussNewton, IterationRecord, Linearization, Mask, NormalEquations, Parameter,
    Problem, Progress, RobustState, Step, StepMachine, Termination,
};
use navcal_models::problems::CalibrationProblem;
use navcal_models::Observation;

use super::fold::{JobSpec, PartFolder};
use super::pass::{absorb_scale, note_excluded, Op, Part, Task};
use crate::{problem_for, PipelineError};

/// Which of the solver's passes an accumulator folds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PassKind {
    /// The robust loss's estimating pass at an accepted point (the next scale).
    Scale,
    /// The normal equations over the stage's free parameters.
    Normals,
}

/// Everything an accumulator is (serialised, it is the accumulator: JSON floats round-trip
/// exactly).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AccumulatorState {
    spec: JobSpec,
    stage: String,
    /// The stage's free parameters (indices into `x`).
    free: Vec<usize>,
    /// The parameter point: mounting angles (rad), the internal parameters, the
    /// dependences' coefficients (docs/spec.md §15).
    x: Vec<f64>,
    pass: PassKind,
    /// The job's robust state: the scale in force, the rows excluded so far.
    robust: RobustState,
    /// The stage's solver progress, as `Progress` holds it between iterations.
    iteration: usize,
    passes: usize,
    initial_cost: Option<f64>,
    history: Vec<IterationRecord>,
    /// Why the stage's solver stopped (it converged at `x`).
    stopped: Option<String>,
    /// A stop decided by the last step, due once the scale pass at the new point is done
    /// (the solver's `accept` comes before its stop).
    pending: Option<String>,
    /// What the batches folded so far gave.
    part: Part,
    rows: u64,
    /// Under the attitude term: the images folded, sorted disjoint runs `[first, last]`.
    images: Option<Vec<(u64, u64)>>,
}

impl AccumulatorState {
    /// This pass with nothing folded.
    fn emptied(&self) -> Self {
        Self {
            part: Part::default(),
            rows: 0,
            images: self.images.as_ref().map(|_| Vec::new()),
            ..self.clone()
        }
    }

    /// The first pass of stage `stage` (free set `free`) at `x`, the robust state carried.
    fn stage_start(&self, stage: String, free: Vec<usize>, x: Vec<f64>) -> Self {
        Self {
            stage,
            free,
            x,
            pass: first_pass(&self.robust),
            iteration: 0,
            passes: 0,
            initial_cost: None,
            history: Vec::new(),
            stopped: None,
            pending: None,
            ..self.emptied()
        }
    }

    /// Whether `other` is an accumulator of the same pass (bit for bit the same point).
    fn same_pass(&self, b: &Self) -> bool {
        let bits = |v: &[f64]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        self.spec == b.spec
            && self.stage == b.stage
            && self.free == b.free
            && self.pass == b.pass
            && self.iteration == b.iteration
            && bits(&self.x) == bits(&b.x)
            && self.robust.sigma().map(f64::to_bits) == b.robust.sigma().map(f64::to_bits)
    }
}

fn first_pass(robust: &RobustState) -> PassKind {
    if robust.is_active() {
        PassKind::Scale
    } else {
        PassKind::Normals
    }
}

/// The union of two sorted lists of disjoint image-id runs, or the first image in both.
fn union_runs(a: &[(u64, u64)], b: &[(u64, u64)]) -> Result<Vec<(u64, u64)>, u64> {
    let mut all: Vec<(u64, u64)> = a.iter().chain(b).copied().collect();
    all.sort_unstable();
    let mut out: Vec<(u64, u64)> = Vec::with_capacity(all.len());
    for (first, last) in all {
        match out.last_mut() {
            // Runs of one list are disjoint, so an overlap is an image of both lists.
            Some(prev) if first <= prev.1 => return Err(first),
            Some(prev) if first == prev.1 + 1 => prev.1 = last,
            _ => out.push((first, last)),
        }
    }
    Ok(out)
}

/// The runs of a sorted list of image ids (repeats allowed).
fn runs_of(sorted: impl Iterator<Item = u64>) -> Vec<(u64, u64)> {
    let mut out: Vec<(u64, u64)> = Vec::new();
    for id in sorted {
        match out.last_mut() {
            Some(prev) if id <= prev.1 => {}
            Some(prev) if id == prev.1 + 1 => prev.1 = id,
            _ => out.push((id, id)),
        }
    }
    out
}

/// How the attitude term's data must be split, for the refusals that name an image.
pub const PARTITION_RULE: &str = "the per-image attitude term (attitude_sigma_arcsec) needs \
every row of an image in one batch: fold each image's rows together (partition the data by \
image, e.g. df.repartition(\"image\"))";

/// The solver's view of a pass folded elsewhere: its merged normal equations, handed to the
/// Gauss-Newton step machine once; the point it accepts is noted (the next scale pass).
struct Folded {
    params: Vec<Parameter>,
    normals: Option<NormalEquations>,
    accepted: Option<Vec<f64>>,
}

impl Linearization for Folded {
    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn normals(&mut self, _x: &[f64], _free: &[usize]) -> Result<NormalEquations, EstimationError> {
        self.normals.take().ok_or_else(|| {
            EstimationError::InvalidInput("a step asked for a second pass over the data".into())
        })
    }

    fn cost(&mut self, _x: &[f64]) -> Result<f64, EstimationError> {
        Err(EstimationError::InvalidInput(
            "the accumulator steps Gauss-Newton only (its iterations need no cost pass)".into(),
        ))
    }

    fn accept(&mut self, x: &[f64]) -> Result<(), EstimationError> {
        self.accepted = Some(x.to_vec());
        Ok(())
    }
}

/// What a normals pass's step gave.
#[derive(Clone, Debug)]
pub struct StepInfo {
    /// The step over the free parameters.
    pub step: Vec<f64>,
    /// The stopping rule's scaled step size.
    pub scaled_step: f64,
    /// Σ w r² at the pass's point.
    pub cost: f64,
    /// Residual rows folded.
    pub rows: u64,
}

/// One pass of one stage (see the module documentation).
#[derive(Clone, Debug)]
pub struct PassAccumulator {
    state: AccumulatorState,
    folder: Arc<PartFolder>,
}

fn config(m: String) -> PipelineError {
    PipelineError::Config(m)
}

impl PassAccumulator {
    /// The first pass of stage `stage` of the spec's scheme, at the start point (camera
    /// file, or the earlier calibration) or at `x`.
    pub fn new(spec: JobSpec, stage: String, x: Option<Vec<f64>>) -> Result<Self, PipelineError> {
        // The accumulator's steps are the Gauss-Newton machine's, folded by the caller.
        if spec.request.solver != "gauss-newton" {
            return Err(config(format!(
                "solver={:?}: an Accumulator steps Gauss-Newton (navcal.calibrate and \
                 navcal.spark.calibrate take the other solvers)",
                spec.request.solver
            )));
        }
        let folder = Arc::new(PartFolder::new(spec)?);
        let free = stage_free(&folder, &stage)?;
        let prepared = folder.prepared();
        let start = prepared.start.as_ref();
        let (problem, _) = problem_for(start, &prepared.cfg)?;
        let x0 = problem.full_start(CalibrationProblem::start(&prepared.mounting0, start), None);
        let x = match x {
            Some(x) if x.len() != x0.len() => {
                return Err(config(format!(
                    "x has {} values, the model {} ({})",
                    x.len(),
                    x0.len(),
                    names(&problem.parameters_owned()).join(", ")
                )))
            }
            Some(x) => x,
            None => x0,
        };
        let robust = RobustState::new(prepared.cfg.robust);
        let state = AccumulatorState {
            spec: folder.spec().clone(),
            stage,
            free,
            x,
            pass: first_pass(&robust),
            robust,
            iteration: 0,
            passes: 0,
            initial_cost: None,
            history: Vec::new(),
            stopped: None,
            pending: None,
            part: Part::default(),
            rows: 0,
            images: prepared.cfg.attitude_sigma_arcsec.map(|_| Vec::new()),
        };
        Ok(Self { state, folder })
    }

    /// An accumulator saved as its state; its normals must fit its free set.
    pub fn from_state(state: AccumulatorState) -> Result<Self, PipelineError> {
        let folder = Arc::new(PartFolder::new(state.spec.clone())?);
        let dims_ok = state
            .part
            .normals
            .as_ref()
            .is_none_or(|n| n.dim() == state.free.len());
        if !dims_ok {
            return Err(PipelineError::Input(
                "<accumulator bytes>: its normal equations do not match its free set".into(),
            ));
        }
        Ok(Self { state, folder })
    }

    pub fn state(&self) -> &AccumulatorState {
        &self.state
    }

    /// The job's folder (its spec, camera, prepared request).
    pub fn folder(&self) -> &PartFolder {
        &self.folder
    }

    /// Folds a batch of validated rows (`origin` names them in errors).
    pub fn fold(&mut self, mut obs: Vec<Observation>, origin: &str) -> Result<(), PipelineError> {
        self.folder.ready(&mut obs)?;
        let images = match &self.state.images {
            // Grouped by image (`ready`), so the ids come sorted.
            Some(seen) => Some(
                union_runs(seen, &runs_of(obs.iter().map(|o| o.image))).map_err(|k| {
                    PipelineError::Input(format!(
                        "{origin}: image {k} has rows in this batch and in a batch folded \
                         before into this accumulator; {PARTITION_RULE}"
                    ))
                })?,
            ),
            None => None,
        };
        let s = &self.state;
        let op = match s.pass {
            PassKind::Scale => Op::Accept { x: s.x.clone() },
            PassKind::Normals => Op::Normals {
                x: s.x.clone(),
                free: s.free.clone(),
            },
        };
        let part = self.folder.fold(Task::new(op, &s.robust), &obs)?;
        let n_rows = self.problem()?.n_rows() as u64;
        let s = &mut self.state;
        s.part.merge(part)?;
        s.rows += n_rows * obs.len() as u64;
        s.images = images;
        Ok(())
    }

    /// Adds an accumulator of the same pass (same calibration, stage, point and robust
    /// scale) folded over other rows.
    pub fn merge(&mut self, other: &PassAccumulator) -> Result<(), PipelineError> {
        let (a, b) = (&self.state, &other.state);
        if !a.same_pass(b) {
            return Err(config(
                "merge: the accumulators are not of the same pass (calibration, stage, \
                 parameter point, robust scale and iteration must agree)"
                    .into(),
            ));
        }
        let images = match (&a.images, &b.images) {
            (Some(x), Some(y)) => Some(union_runs(x, y).map_err(|k| {
                PipelineError::Input(format!(
                    "merge: image {k} was folded into both accumulators; {PARTITION_RULE}"
                ))
            })?),
            _ => None,
        };
        let s = &mut self.state;
        s.part.merge(other.state.part.clone())?;
        s.rows += other.state.rows;
        s.images = images;
        Ok(())
    }

    /// The Gauss-Newton step of a folded normals pass and the next pass it leads to.
    pub fn solve(&self) -> Result<(StepInfo, PassAccumulator), PipelineError> {
        if self.state.pass == PassKind::Scale {
            return Err(config(
                "solve: this is the robust loss's scale pass, which has no step; step() \
                 gives the next pass (the normals at the same point, weighted by the new scale)"
                    .into(),
            ));
        }
        let (next, info) = self.advance()?;
        let info = info.ok_or_else(|| config("solve: the pass gave no step".into()))?;
        Ok((info, self.with_state(next)))
    }

    /// The next pass, empty: after a scale pass the normals at the same point under the new
    /// scale; after a normals pass the next point's first pass (its scale pass under a
    /// robust loss). It carries the robust state and the solver's progress.
    pub fn step(&self) -> Result<PassAccumulator, PipelineError> {
        let (next, _) = self.advance()?;
        Ok(self.with_state(next))
    }

    /// This pass with nothing folded (to fold another batch into, then merge).
    pub fn empty(&self) -> PassAccumulator {
        self.with_state(self.state.emptied())
    }

    /// The first pass of this stage started again at `x` (the robust state carried).
    pub fn at(&self, x: Vec<f64>) -> Result<PassAccumulator, PipelineError> {
        if x.len() != self.state.x.len() {
            return Err(config(format!(
                "x has {} values, expected {}",
                x.len(),
                self.state.x.len()
            )));
        }
        let s = &self.state;
        Ok(self.with_state(s.stage_start(s.stage.clone(), s.free.clone(), x)))
    }

    /// The first pass of stage `stage` of the same scheme at this point (the robust state
    /// carried, as the scheme hands it from stage to stage).
    pub fn next_stage(&self, stage: String) -> Result<PassAccumulator, PipelineError> {
        let free = stage_free(&self.folder, &stage)?;
        let s = &self.state;
        Ok(self.with_state(s.stage_start(stage, free, s.x.clone())))
    }

    pub fn stage(&self) -> &str {
        &self.state.stage
    }

    /// The names of the scheme's stages, in order (every round's).
    pub fn stages(&self) -> Vec<String> {
        let scheme = &self.folder.prepared().cfg.scheme;
        (0..scheme.rounds)
            .flat_map(|_| scheme.stages.iter().map(|s| s.name.clone()))
            .collect()
    }

    pub fn x(&self) -> &[f64] {
        &self.state.x
    }

    pub fn pass_kind(&self) -> PassKind {
        self.state.pass
    }

    /// The stage's Gauss-Newton iterations done.
    pub fn iteration(&self) -> usize {
        self.state.iteration
    }

    /// Why the stage's solver stopped at `x` (None while it goes on).
    pub fn converged(&self) -> Option<&str> {
        self.state.stopped.as_deref()
    }

    /// Whether the solver stops at `x` once the pending scale pass is done.
    pub fn stopping(&self) -> bool {
        self.state.stopped.is_some() || self.state.pending.is_some()
    }

    /// The robust loss's scale in force (per row, whitened units), None before the first
    /// scale pass or without a robust loss.
    pub fn robust_sigma(&self) -> Option<f64> {
        self.state.robust.sigma()
    }

    /// Residual rows folded into this pass.
    pub fn rows(&self) -> u64 {
        self.state.rows
    }

    /// The normal equations folded so far.
    pub fn normals(&self) -> Option<&NormalEquations> {
        self.state.part.normals.as_ref()
    }

    /// The free parameters (indices into `x`).
    pub fn free(&self) -> &[usize] {
        &self.state.free
    }

    /// The problem's parameters (of `x`).
    pub fn parameters(&self) -> Result<Vec<Parameter>, PipelineError> {
        Ok(self.problem()?.parameters_owned())
    }

    /// The run's Gauss-Newton configuration (its tolerances and cap: `--max-iterations`).
    pub fn gauss_newton(&self) -> Result<GaussNewton, PipelineError> {
        // Solvers are typetag objects (`kind = "gauss_newton"`): the config is read back
        // from its serialised form.
        let mut v = serde_json::to_value(&self.folder.prepared().cfg.solver)
            .map_err(|e| config(format!("solver config: {e}")))?;
        let kind = v.as_object_mut().and_then(|m| m.remove("kind"));
        let gn = match kind {
            Some(k) if k == "gauss_newton" => serde_json::from_value(v).ok(),
            _ => None,
        };
        gn.ok_or_else(|| config("the accumulator steps Gauss-Newton only".into()))
    }

    fn problem(&self) -> Result<CalibrationProblem, PipelineError> {
        let prepared = self.folder.prepared();
        Ok(problem_for(prepared.start.as_ref(), &prepared.cfg)?.0)
    }

    fn with_state(&self, state: AccumulatorState) -> Self {
        Self {
            state,
            folder: Arc::clone(&self.folder),
        }
    }

    /// The next pass (and, after a normals pass, its step).
    fn advance(&self) -> Result<(AccumulatorState, Option<StepInfo>), PipelineError> {
        let s = &self.state;
        let mut next = s.emptied();
        if s.pass == PassKind::Scale {
            absorb_scale(&mut next.robust, &s.part);
            next.pass = PassKind::Normals;
            next.stopped = s.pending.clone();
            next.pending = None;
            return Ok((next, None));
        }
        note_excluded(&mut next.robust, &s.part);
        let normals = s.part.normals.clone().ok_or_else(|| {
            EstimationError::InvalidInput(
                "the pass folded no rows: fold batches before solving".into(),
            )
        })?;
        let params = self.parameters()?;
        let free_params: Vec<Parameter> = s.free.iter().map(|&i| params[i].clone()).collect();
        let step = normals
            .step(0.0, &free_params)
            .map_err(|e| self.failed(e.to_string()))?;
        let rows = normals.rows();
        let mut progress = Progress {
            x: s.x.clone(),
            free: s.free.clone(),
            free_params,
            iteration: s.iteration,
            passes: s.passes,
            initial_cost: s.initial_cost.unwrap_or(f64::NAN),
            history: s.history.clone(),
        };
        let mut lin = Folded {
            params,
            normals: Some(normals),
            accepted: None,
        };
        let stop = self.one_iteration(&mut lin, &mut progress)?;
        let record = progress.history.last().cloned();
        next.x = progress.x;
        next.iteration = progress.iteration;
        next.passes = progress.passes;
        next.initial_cost = Some(progress.initial_cost);
        next.history = progress.history;
        if next.robust.is_active() && lin.accepted.is_some() {
            next.pass = PassKind::Scale;
            next.pending = stop;
        } else {
            next.pass = PassKind::Normals;
            next.stopped = stop;
        }
        let (scaled_step, cost) = record.map_or((f64::NAN, f64::NAN), |r| (r.step, r.cost));
        let info = StepInfo {
            step,
            scaled_step,
            cost,
            rows,
        };
        Ok((next, Some(info)))
    }

    /// One iteration of the Gauss-Newton machine on the folded normals: why it stops, if it
    /// does.
    fn one_iteration(
        &self,
        lin: &mut Folded,
        progress: &mut Progress,
    ) -> Result<Option<String>, PipelineError> {
        let mut machine = self.gauss_newton()?.machine("gauss-newton".into());
        // `start` restores the stopping rule's last cost from the history; the point it
        // accepts is the one this pass was folded at, already scaled.
        machine.start(lin, progress, None)?;
        lin.accepted = None;
        Ok(match machine.next_iter(lin, progress)? {
            Step::Continue => None,
            Step::Stop(Termination::Converged { reason }) => Some(reason),
            Step::Stop(Termination::Failed { reason }) => return Err(self.failed(reason)),
            Step::Stop(other) => Some(format!("{other:?}")),
        })
    }

    fn failed(&self, reason: String) -> PipelineError {
        PipelineError::SolveFailed {
            stage: self.state.stage.clone(),
            reason,
            advice: String::new(),
        }
    }
}

fn names(params: &[Parameter]) -> Vec<&str> {
    params.iter().map(|p| p.name.as_str()).collect()
}

/// The free set of stage `stage` of the folder's scheme.
fn stage_free(folder: &PartFolder, stage: &str) -> Result<Vec<usize>, PipelineError> {
    let prepared = folder.prepared();
    let scheme = &prepared.cfg.scheme;
    let Some(st) = scheme.stages.iter().find(|s| s.name == stage) else {
        let all: Vec<&str> = scheme.stages.iter().map(|s| s.name.as_str()).collect();
        return Err(config(format!(
            "scheme `{}` has no stage `{stage}` (its stages: {})",
            scheme.name,
            all.join(", ")
        )));
    };
    if st.solver.is_some() {
        return Err(config(format!(
            "stage `{stage}` of scheme `{}` has its own solver; the accumulator steps \
             Gauss-Newton only",
            scheme.name
        )));
    }
    Ok(Mask::from_selectors(&prepared.params, &st.free)
        .map_err(|e| config(e.to_string()))?
        .free_indices())
}
