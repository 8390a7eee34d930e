//! `navcal.Accumulator`: one pass of one stage's Gauss-Newton solve, folded batch by batch
//! and merged, so any engine (Dask, Ray, Spark) can map-reduce a calibration's passes
//! itself. It is a view of the distributed job (distributed.rs): the same request
//! (`JobSpec`), the same fold of a part (`Job::fold_part`: the models' linearization with
//! the robust loss, the per-image attitude term and the dependences of docs/spec.md §15),
//! the same merge (`merge_into`: `NormalEquations::merge`, `RobustState::merge`) and the
//! same driver-side robust state (`absorb_scale`, `note_excluded`). The step is the
//! estimator's own Gauss-Newton step machine (`GaussNewtonSteps`, its stopping rule
//! included) fed the merged normal equations, so the iterates are `navcal calibrate`'s.
//!
//! Under a robust loss each iteration is two passes, as in the solver: a *scale* pass (the
//! solver's `accept`: the histogram of the residuals at the new point, whose merged median
//! is the next scale) and a *normals* pass weighted by that scale. The accumulator returned
//! by `step()` is the next pass and carries what the passes hand on: the scale in force,
//! the rows excluded so far, the iteration count and the cost history of the stopping rule.
//!
//! The per-image attitude term eliminates each image's parameters from its rows together,
//! so every row of an image must be in one batch: an accumulator keeps the images it has
//! folded (as runs of consecutive ids), and a fold or a merge that would see an image twice
//! is refused, naming it, rather than answered wrongly.

use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use serde::{Deserialize, Serialize};

use navcal_estimator::{
    EstimationError, GaussNewton, IterationRecord, Linearization, Mask, NormalEquations, Parameter,
    Problem, Progress, RobustState, Step, StepMachine, Termination,
};
use navcal_models::problems::CalibrationProblem;
use navcal_pipeline::request::CalibrationRequest;
use navcal_pipeline::PipelineError;

use crate::distributed::{
    absorb_scale, decode, encode, estimation, merge_into, note_excluded, Job, JobSpec, Op, Part,
    Task,
};
use crate::errors::{pipeline_error, raise};

/// Which of the solver's passes an accumulator folds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Pass {
    /// The robust loss's estimating pass at an accepted point (the next scale).
    Scale,
    /// The normal equations over the stage's free parameters.
    Normals,
}

/// Everything an accumulator is, serialised by `to_bytes` (JSON: floats round-trip exactly).
#[derive(Clone, Serialize, Deserialize)]
struct State {
    spec: JobSpec,
    stage: String,
    /// The stage's free parameters (indices into `x`).
    free: Vec<usize>,
    /// The parameter point: mounting angles (rad), the internal parameters, the
    /// dependences' coefficients (docs/spec.md §15).
    x: Vec<f64>,
    pass: Pass,
    /// The driver's robust state: the scale in force, the rows excluded so far.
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

impl State {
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
}

fn first_pass(robust: &RobustState) -> Pass {
    if robust.is_active() {
        Pass::Scale
    } else {
        Pass::Normals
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

const PARTITION_RULE: &str = "the per-image attitude term (attitude_sigma_arcsec) needs every \
row of an image in one batch: fold each image's rows together (partition the data by image, \
e.g. df.repartition(\"image\"))";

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
struct StepInfo {
    step: Vec<f64>,
    scaled_step: f64,
    cost: f64,
    rows: u64,
}

#[pyclass(module = "navcal._navcal", name = "AccumulatorCore")]
pub(crate) struct Accumulator {
    state: State,
    job: Arc<Job>,
}

fn config_error(m: String) -> PyErr {
    raise("ConfigError", m)
}

impl Accumulator {
    fn problem(&self) -> PyResult<CalibrationProblem> {
        let prepared = self.job.prepared();
        navcal_pipeline::problem_for(prepared.start.as_ref(), &prepared.cfg)
            .map(|(p, _)| p)
            .map_err(|e| pipeline_error(&e, None))
    }

    fn params(&self) -> PyResult<Vec<Parameter>> {
        Ok(self.problem()?.parameters_owned())
    }

    /// The free set of stage `stage` of the job's scheme.
    fn stage_free(job: &Job, stage: &str) -> PyResult<Vec<usize>> {
        let prepared = job.prepared();
        let scheme = &prepared.cfg.scheme;
        let st = scheme
            .stages
            .iter()
            .find(|s| s.name == stage)
            .ok_or_else(|| {
                config_error(format!(
                    "scheme `{}` has no stage `{stage}` (its stages: {})",
                    scheme.name,
                    scheme
                        .stages
                        .iter()
                        .map(|s| s.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
        if st.solver.is_some() {
            return Err(config_error(format!(
                "stage `{stage}` of scheme `{}` has its own solver; the accumulator steps Gauss-Newton only",
                scheme.name
            )));
        }
        Ok(Mask::from_selectors(&prepared.params, &st.free)
            .map_err(|e| config_error(e.to_string()))?
            .free_indices())
    }

    /// The run's Gauss-Newton configuration (its tolerances and cap: `--max-iterations`).
    fn gauss_newton(&self) -> PyResult<GaussNewton> {
        // Solvers are typetag objects (`kind = "gauss_newton"`): the config is read back
        // from its serialised form.
        let mut v = serde_json::to_value(&self.job.prepared().cfg.solver)
            .map_err(|e| config_error(format!("solver config: {e}")))?;
        let kind = v.as_object_mut().and_then(|m| m.remove("kind"));
        let gn = match kind {
            Some(k) if k == "gauss_newton" => serde_json::from_value(v).ok(),
            _ => None,
        };
        gn.ok_or_else(|| config_error("the accumulator steps Gauss-Newton only".into()))
    }

    fn with_state(&self, state: State) -> Self {
        Self {
            state,
            job: Arc::clone(&self.job),
        }
    }

    /// The next pass (and, after a normals pass, its step).
    fn advance(&self) -> PyResult<(State, Option<StepInfo>)> {
        let s = &self.state;
        let mut next = s.emptied();
        if s.pass == Pass::Scale {
            absorb_scale(&mut next.robust, &s.part);
            next.pass = Pass::Normals;
            next.stopped = s.pending.clone();
            next.pending = None;
            return Ok((next, None));
        }
        note_excluded(&mut next.robust, &s.part);
        let normals = s.part.normals.clone().ok_or_else(|| {
            raise(
                "SolveError",
                "the pass folded no rows: fold batches before solving".into(),
            )
        })?;
        let params = self.params()?;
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
        let mut machine = self.gauss_newton()?.machine("gauss-newton".into());
        // `start` restores the stopping rule's last cost from the history; the point it
        // accepts is the one this pass was folded at, already scaled.
        machine
            .start(&mut lin, &mut progress, None)
            .map_err(estimation)?;
        lin.accepted = None;
        let stop = match machine
            .next_iter(&mut lin, &mut progress)
            .map_err(estimation)?
        {
            Step::Continue => None,
            Step::Stop(Termination::Converged { reason }) => Some(reason),
            Step::Stop(Termination::Failed { reason }) => return Err(self.failed(reason)),
            Step::Stop(other) => Some(format!("{other:?}")),
        };
        let record = progress.history.last().cloned();
        next.x = progress.x;
        next.iteration = progress.iteration;
        next.passes = progress.passes;
        next.initial_cost = Some(progress.initial_cost);
        next.history = progress.history;
        if next.robust.is_active() && lin.accepted.is_some() {
            next.pass = Pass::Scale;
            next.pending = stop;
        } else {
            next.pass = Pass::Normals;
            next.stopped = stop;
        }
        let (scaled_step, cost) = record.map_or((f64::NAN, f64::NAN), |r| (r.step, r.cost));
        Ok((
            next,
            Some(StepInfo {
                step,
                scaled_step,
                cost,
                rows,
            }),
        ))
    }

    fn failed(&self, reason: String) -> PyErr {
        pipeline_error(
            &PipelineError::SolveFailed {
                stage: self.state.stage.clone(),
                reason,
                advice: String::new(),
            },
            None,
        )
    }
}

#[pymethods]
impl Accumulator {
    /// The first pass of stage `stage` of `scheme` for the calibration asked for (the
    /// arguments of `navcal.calibrate`), at the start point (camera file, or `from_json`
    /// calibration) or at `x`.
    #[new]
    #[pyo3(signature = (*, camera_toml, camera_origin, from_json=None, x=None, stage, options))]
    fn new(
        camera_toml: String,
        camera_origin: String,
        from_json: Option<String>,
        x: Option<Vec<f64>>,
        stage: String,
        options: &str,
    ) -> PyResult<Self> {
        let request =
            CalibrationRequest::from_json(options).map_err(|e| pipeline_error(&e, None))?;
        // The accumulator's steps are the Gauss-Newton machine's, folded by the caller.
        if request.solver != "gauss-newton" {
            return Err(config_error(format!(
                "solver={:?}: an Accumulator steps Gauss-Newton (navcal.calibrate and \
                 navcal.spark.calibrate take the other solvers)",
                request.solver
            )));
        }
        let job = Arc::new(Job::from_spec(JobSpec {
            request,
            // A user's batch is folded whole: a bad row is an error naming it.
            skip_bad_rows: false,
            camera_toml,
            camera_origin,
            from_json,
        })?);
        let free = Self::stage_free(&job, &stage)?;
        let prepared = job.prepared();
        let start = prepared.start.as_ref();
        let (problem, _) = navcal_pipeline::problem_for(start, &prepared.cfg)
            .map_err(|e| pipeline_error(&e, None))?;
        let x0 = problem.full_start(CalibrationProblem::start(&prepared.mounting0, start), None);
        let x = match x {
            Some(x) if x.len() != x0.len() => {
                return Err(config_error(format!(
                    "x has {} values, the model {} ({})",
                    x.len(),
                    x0.len(),
                    problem
                        .parameters_owned()
                        .iter()
                        .map(|p| p.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )))
            }
            Some(x) => x,
            None => x0,
        };
        let robust = RobustState::new(prepared.cfg.robust);
        let state = State {
            spec: job.spec().clone(),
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
        Ok(Self { state, job })
    }

    /// Folds a batch of observation columns (a dict of numpy arrays; `origin` names it in
    /// errors, its rows numbered from `first_row`: row `i` is line `first_row + i + 2`).
    #[pyo3(signature = (columns, origin="<batch>", first_row=0))]
    fn fold(
        &mut self,
        py: Python<'_>,
        columns: &Bound<'_, PyDict>,
        origin: &str,
        first_row: u64,
    ) -> PyResult<()> {
        let obs = self.job.observations(columns, origin, first_row)?;
        let images = match &self.state.images {
            // Grouped by image (`Job::observations`), so the ids come sorted.
            Some(seen) => Some(
                union_runs(seen, &runs_of(obs.iter().map(|o| o.image))).map_err(|k| {
                    raise(
                        "InputError",
                        format!(
                            "{origin}: image {k} has rows in this batch and in a batch folded \
                             before into this accumulator; {PARTITION_RULE}"
                        ),
                    )
                })?,
            ),
            None => None,
        };
        let s = &self.state;
        let op = match s.pass {
            Pass::Scale => Op::Accept { x: s.x.clone() },
            Pass::Normals => Op::Normals {
                x: s.x.clone(),
                free: s.free.clone(),
            },
        };
        let part = self
            .job
            .fold_part(py, Task::new(op, &s.robust), &obs, origin)?;
        let n_rows = self.problem()?.n_rows() as u64;
        let s = &mut self.state;
        merge_into(&mut s.part, part)?;
        s.rows += n_rows * obs.len() as u64;
        s.images = images;
        Ok(())
    }

    /// Adds an accumulator of the same pass (same calibration, stage, point and robust
    /// scale) folded over other rows.
    fn merge(&mut self, other: &Accumulator) -> PyResult<()> {
        let (a, b) = (&self.state, &other.state);
        let same = a.spec == b.spec
            && a.stage == b.stage
            && a.free == b.free
            && a.pass == b.pass
            && a.iteration == b.iteration
            && a.x
                .iter()
                .map(|v| v.to_bits())
                .eq(b.x.iter().map(|v| v.to_bits()))
            && a.robust.sigma().map(f64::to_bits) == b.robust.sigma().map(f64::to_bits);
        if !same {
            return Err(config_error(
                "merge: the accumulators are not of the same pass (calibration, stage, \
                 parameter point, robust scale and iteration must agree)"
                    .into(),
            ));
        }
        let images = match (&a.images, &b.images) {
            (Some(x), Some(y)) => Some(union_runs(x, y).map_err(|k| {
                raise(
                    "InputError",
                    format!("merge: image {k} was folded into both accumulators; {PARTITION_RULE}"),
                )
            })?),
            _ => None,
        };
        let s = &mut self.state;
        merge_into(&mut s.part, other.state.part.clone())?;
        s.rows += other.state.rows;
        s.images = images;
        Ok(())
    }

    /// The Gauss-Newton step of a folded normals pass: `(step over the free parameters,
    /// new x, scaled step size, cost Σ w r², rows, converged)`.
    #[allow(clippy::type_complexity)]
    fn solve<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
        f64,
        f64,
        u64,
        bool,
    )> {
        if self.state.pass == Pass::Scale {
            return Err(config_error(
                "solve: this is the robust loss's scale pass, which has no step; step() \
                 gives the next pass (the normals at the same point, weighted by the new scale)"
                    .into(),
            ));
        }
        let (next, info) = self.advance()?;
        let info = info.expect("a normals pass steps");
        let converged = next.stopped.is_some() || next.pending.is_some();
        Ok((
            info.step.into_pyarray(py),
            next.x.into_pyarray(py),
            info.scaled_step,
            info.cost,
            info.rows,
            converged,
        ))
    }

    /// The next pass, empty: after a scale pass the normals at the same point under the new
    /// scale; after a normals pass the next point's first pass (its scale pass under a
    /// robust loss). It carries the robust state and the solver's progress.
    fn step(&self) -> PyResult<Self> {
        let (next, _) = self.advance()?;
        Ok(self.with_state(next))
    }

    /// This pass with nothing folded (to fold another batch into, then merge).
    fn empty(&self) -> Self {
        self.with_state(self.state.emptied())
    }

    /// The first pass of this stage started again at `x` (the robust state carried).
    fn at(&self, x: PyReadonlyArray1<'_, f64>) -> PyResult<Self> {
        let x = x.as_slice()?.to_vec();
        if x.len() != self.state.x.len() {
            return Err(config_error(format!(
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
    fn next_stage(&self, stage: String) -> PyResult<Self> {
        let free = Self::stage_free(&self.job, &stage)?;
        let s = &self.state;
        Ok(self.with_state(s.stage_start(stage, free, s.x.clone())))
    }

    #[getter]
    fn stage(&self) -> String {
        self.state.stage.clone()
    }

    /// The names of the scheme's stages, in order.
    #[getter]
    fn stages(&self) -> Vec<String> {
        let scheme = &self.job.prepared().cfg.scheme;
        (0..scheme.rounds)
            .flat_map(|_| scheme.stages.iter().map(|s| s.name.clone()))
            .collect()
    }

    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.state.x.clone().into_pyarray(py)
    }

    /// `"scale"` (the robust loss's estimating pass) or `"normals"`.
    #[getter]
    fn pass_kind(&self) -> &'static str {
        match self.state.pass {
            Pass::Scale => "scale",
            Pass::Normals => "normals",
        }
    }

    /// The stage's Gauss-Newton iterations done.
    #[getter]
    fn iteration(&self) -> usize {
        self.state.iteration
    }

    /// The solver's iteration cap for a stage.
    #[getter]
    fn max_iterations(&self) -> PyResult<usize> {
        Ok(self.gauss_newton()?.max_iterations)
    }

    /// Why the stage's solver stopped at `x` (None while it goes on).
    #[getter]
    fn converged(&self) -> Option<String> {
        self.state.stopped.clone()
    }

    /// The robust loss's scale in force (per row, whitened units), None before the first
    /// scale pass or without a robust loss.
    #[getter]
    fn robust_sigma(&self) -> Option<f64> {
        self.state.robust.sigma()
    }

    /// Names of all parameters (of `x`) and of the free ones.
    #[getter]
    fn parameters(&self) -> PyResult<Vec<String>> {
        Ok(self.params()?.into_iter().map(|p| p.name).collect())
    }

    #[getter]
    fn free_parameters(&self) -> PyResult<Vec<String>> {
        let all = self.params()?;
        Ok(self
            .state
            .free
            .iter()
            .map(|&i| all[i].name.clone())
            .collect())
    }

    /// Residual rows folded into this pass.
    #[getter]
    fn rows(&self) -> u64 {
        self.state.rows
    }

    /// The normal matrix (free × free) and right-hand side folded so far.
    fn normal_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        let n = self.state.free.len();
        let v: Vec<f64> = match &self.state.part.normals {
            Some(ne) => {
                let m = ne.matrix();
                (0..n * n).map(|k| m[(k / n, k % n)]).collect()
            }
            None => vec![0.0; n * n],
        };
        numpy::ndarray::Array2::from_shape_vec((n, n), v)
            .expect("n × n")
            .into_pyarray(py)
    }

    fn rhs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        match &self.state.part.normals {
            Some(ne) => ne.rhs().to_vec(),
            None => vec![0.0; self.state.free.len()],
        }
        .into_pyarray(py)
    }

    /// The accumulator as bytes (exact: JSON with round-trip floats).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        encode(py, &self.state)
    }

    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        let state: State = decode(data, "accumulator")?;
        let job = Arc::new(Job::from_spec(state.spec.clone())?);
        let dims_ok = state
            .part
            .normals
            .as_ref()
            .is_none_or(|n| n.dim() == state.free.len());
        if !dims_ok {
            return Err(raise(
                "InputError",
                "<accumulator bytes>: its normal equations do not match its free set".into(),
            ));
        }
        Ok(Self { state, job })
    }

    /// Pickling: `(AccumulatorCore.from_bytes, (bytes,))`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let from = py.get_type::<Accumulator>().getattr("from_bytes")?;
        let bytes = slf.borrow().to_bytes(py)?;
        PyTuple::new(py, [from.into_any(), PyTuple::new(py, [bytes])?.into_any()])
    }
}
