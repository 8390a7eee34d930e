//! The calibration with its passes folded elsewhere (`navcal.spark`, docs/distributed.md): the
//! driver runs the pipeline's own scheme, solver and stopping rule
//! (`navcal_pipeline::solve_scheme` over a [`Linearization`]); each pass that linearization
//! is asked for becomes a [`Task`] that a Python callable runs on every part of the data (a
//! Spark job: `mapInArrow` folds each partition with [`Job::fold`], `treeReduce` merges with
//! [`merge_parts`]). What crosses the network are the task (the parameter point, the free
//! set, the robust scale) and one [`Part`] per partition (normal equations, robust-scale
//! histogram, screening counts): never observations. Robust reweighting and the residual
//! screening merge histograms (`RobustState::merge`, `Screening::merge`); the per-image
//! attitude term needs each image's rows in one part, which the Python driver checks before
//! the first pass (`Job::scan`). `navcal.Accumulator` (accumulator.rs) is a view of the same
//! job for a pass the user map-reduces: it folds with [`Job::fold_part`], merges with
//! [`merge_into`] and keeps the driver's robust state as [`Remote`] does ([`absorb_scale`],
//! [`note_excluded`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use serde::{Deserialize, Serialize};

use navcal_estimator::{
    screen_count, screen_scale, screen_scale_part, screen_scale_state, EstimationError,
    Linearization, NormalEquations, Parameter, RobustLoss, RobustState, Screening, SliceSource,
};
use navcal_io::attitude_file::AttitudeWriter;
use navcal_io::calib_file::{Calibration, InputInfo, SKIPPED_ROWS_IN_JSON};
use navcal_io::camera_file::CameraFile;
use navcal_io::observations::skipped::BadRows;
use navcal_io::observations::skipped::{SkippedRows, LISTED_SKIPPED_ROWS};
use navcal_models::frames::Attitude;
use navcal_models::problems::AttitudeCorrection;
use navcal_models::problems::{CalibrationLinearization, CalibrationProblem};
use navcal_models::Observation;
use navcal_pipeline::request::{CalibrationRequest, Prepared};
use navcal_pipeline::{SCREEN_K, SCREEN_WORST};

use crate::errors::{file_error, pipeline_error, raise};
use crate::BorrowedColumns;

/// What a calibration is, as every part needs it: the flags, the camera file's text, the
/// earlier calibration to start from. Sent to the executors once (a broadcast).
#[derive(Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct JobSpec {
    /// The calibration options (the request's one schema); its `threads` is not used: each
    /// part is folded by one task.
    pub(crate) request: CalibrationRequest,
    /// `--skip-bad-rows`: a bad row is skipped (and counted by the driver's scan).
    #[serde(default)]
    pub(crate) skip_bad_rows: bool,
    pub(crate) camera_toml: String,
    pub(crate) camera_origin: String,
    pub(crate) from_json: Option<String>,
}

impl JobSpec {
    fn request(&self) -> CalibrationRequest {
        CalibrationRequest {
            threads: 1,
            ..self.request.clone()
        }
    }

    fn prepare(&self) -> PyResult<(CameraFile, Prepared)> {
        let camera = CameraFile::parse(&self.camera_toml, &self.camera_origin)
            .map_err(|e| file_error(&e))?;
        let from = match &self.from_json {
            Some(text) => {
                Some(Calibration::parse(text, "<calibration>").map_err(|e| file_error(&e))?)
            }
            None => None,
        };
        let prepared = self
            .request()
            .prepare(
                &camera,
                from.as_ref().map(|c| (Path::new("<calibration>"), c)),
            )
            .map_err(|e| pipeline_error(&e, None))?;
        Ok((camera, prepared))
    }
}

/// One pass over every part.
#[derive(Clone, Serialize, Deserialize)]
pub(crate) enum Op {
    /// Normal equations over `free` at `x`.
    Normals { x: Vec<f64>, free: Vec<usize> },
    /// Σ w r² at `x`.
    Cost { x: Vec<f64> },
    /// The robust loss's estimating pass at an accepted `x`: the histogram of the next scale.
    Accept { x: Vec<f64> },
    /// The screening's first pass (its robust scale) at the solution.
    ScreenScale { x: Vec<f64> },
    /// The screening's second pass against the scale `sigma`.
    ScreenCount { x: Vec<f64>, sigma: f64 },
    /// Each image's attitude correction at the solution `x` (`--attitude-out`,
    /// docs/spec.md §8.7), its σ scaled by the last stage's `variance_factor`.
    Attitudes { x: Vec<f64>, variance_factor: f64 },
}

/// One image's attitude correction (`navcal_models::problems::AttitudeCorrection`, which is
/// not serialisable) as a part sends it.
#[derive(Clone, Serialize, Deserialize)]
pub(crate) struct AttitudeRow {
    image: u64,
    q: [f64; 4],
    correction_arcsec: [f64; 3],
    sigma_arcsec: [f64; 3],
    rows: u64,
}

impl AttitudeRow {
    fn of(c: &AttitudeCorrection) -> Self {
        Self {
            image: c.image,
            q: c.corrected.q,
            correction_arcsec: c.correction_arcsec,
            sigma_arcsec: c.sigma_arcsec,
            rows: c.rows,
        }
    }

    fn correction(&self) -> AttitudeCorrection {
        AttitudeCorrection {
            image: self.image,
            corrected: Attitude { q: self.q },
            correction_arcsec: self.correction_arcsec,
            sigma_arcsec: self.sigma_arcsec,
            rows: self.rows,
        }
    }
}

#[derive(Clone, Serialize, Deserialize)]
pub(crate) struct Task {
    pub(crate) op: Op,
    /// The robust loss's state on the driver (the scale in force).
    pub(crate) robust: RobustState,
}

impl Task {
    /// The pass `op` under the driver's robust state `robust` (its scale, nothing seen).
    pub(crate) fn new(op: Op, robust: &RobustState) -> Self {
        let mut robust = robust.for_part();
        robust.set_estimating(false);
        Self { op, robust }
    }
}

/// What one part (or a merge of parts) gives back for a task.
#[derive(Clone, Serialize, Deserialize, Default)]
pub(crate) struct Part {
    pub(crate) normals: Option<NormalEquations>,
    pub(crate) cost: f64,
    pub(crate) robust: Option<RobustState>,
    pub(crate) screening: Option<Screening>,
    /// The image of each row the robust loss flagged or excluded (to order them as the CLI's
    /// image-grouped pass does).
    pub(crate) images: Vec<(u64, u64)>,
    /// The attitude corrections of the part's images (`Op::Attitudes`).
    #[serde(default)]
    pub(crate) attitudes: Vec<AttitudeRow>,
}

/// The driver's robust state after the estimating pass whose merged part is `part` (the
/// solver's `accept`): the scale of the whole pass, from the merged histogram.
pub(crate) fn absorb_scale(robust: &mut RobustState, part: &Part) {
    robust.set_estimating(true);
    robust.begin_pass();
    if let Some(p) = &part.robust {
        robust.merge(p);
    }
    robust.end_pass();
    robust.set_estimating(false);
}

/// The rows a non-estimating pass (`part`, merged) could not evaluate join the driver's
/// excluded list, as they do in the single-process fold.
pub(crate) fn note_excluded(robust: &mut RobustState, part: &Part) {
    if let Some(r) = &part.robust {
        for e in r.excluded() {
            robust.exclude(e);
        }
    }
}

pub(crate) fn estimation(e: EstimationError) -> PyErr {
    raise("SolveError", e.to_string())
}

pub(crate) fn decode<T: for<'de> Deserialize<'de>>(data: &[u8], what: &str) -> PyResult<T> {
    serde_json::from_slice(data).map_err(|e| {
        raise(
            "InputError",
            format!("<{what} bytes>: not a navcal {what}: {e}"),
        )
    })
}

pub(crate) fn encode<'py, T: Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyBytes>> {
    let b = serde_json::to_vec(v).map_err(|e| raise("NavcalError", e.to_string()))?;
    Ok(PyBytes::new(py, &b))
}

/// Merges `b` into `a` (both parts of the same task; the order of merging changes only the
/// rounding of the sums).
pub(crate) fn merge_into(a: &mut Part, b: Part) -> PyResult<()> {
    a.normals = match (a.normals.take(), b.normals) {
        (Some(mut x), Some(y)) => {
            x.merge(&y).map_err(estimation)?;
            Some(x)
        }
        (x, y) => x.or(y),
    };
    a.cost += b.cost;
    a.robust = match (a.robust.take(), b.robust) {
        (Some(mut x), Some(y)) => {
            x.merge(&y);
            Some(x)
        }
        (x, y) => x.or(y),
    };
    a.screening = match (a.screening.take(), b.screening) {
        (Some(mut x), Some(y)) => {
            x.merge(&y, SCREEN_WORST);
            Some(x)
        }
        (x, y) => x.or(y),
    };
    a.images.extend(b.images);
    a.attitudes.extend(b.attitudes);
    Ok(())
}

/// The merge of two parts' bytes (the `treeReduce` function).
#[pyfunction]
pub(crate) fn merge_parts<'py>(
    py: Python<'py>,
    a: &[u8],
    b: &[u8],
) -> PyResult<Bound<'py, PyBytes>> {
    let mut x: Part = decode(a, "pass part")?;
    merge_into(&mut x, decode(b, "pass part")?)?;
    encode(py, &x)
}

/// A calibration to fold in parts: built on the driver from the arguments of
/// `navcal.spark.calibrate`, sent to the executors as bytes.
#[pyclass(module = "navcal._navcal", name = "DistributedJob", frozen)]
pub(crate) struct Job {
    spec: JobSpec,
    camera: CameraFile,
    prepared: Prepared,
}

impl Job {
    pub(crate) fn spec(&self) -> &JobSpec {
        &self.spec
    }

    pub(crate) fn prepared(&self) -> &Prepared {
        &self.prepared
    }

    /// The validated rows of a part's columns (rows numbered from `first_row`: row `i` is
    /// line `first_row + i + 2`), grouped by image under the attitude term.
    pub(crate) fn observations(
        &self,
        columns: &Bound<'_, PyDict>,
        origin: &str,
        first_row: u64,
    ) -> PyResult<Vec<Observation>> {
        let (mut obs, _) = self.read(columns, origin, first_row)?;
        if self.spec.request.centroid_sigma_from_file {
            navcal_pipeline::check_row_sigmas(
                &mut SliceSource::new(&obs),
                self.spec.request.centroid_sigma_px.is_some(),
            )
            .map_err(|e| pipeline_error(&e, Some(origin)))?;
        }
        if self.spec.request.attitude_sigma_arcsec.is_some() {
            // The attitude term eliminates each image's rows together; a stable sort keeps
            // them in their given order, as the CLI's grouping does.
            obs.sort_by_key(|o| o.image);
        }
        Ok(obs)
    }

    /// Runs `task` on a part's rows (`origin` names them in errors): the part of the pass.
    /// With a dependence, every row must have the conditions it needs (the check the
    /// single-process run makes before solving, here made on each part).
    pub(crate) fn fold_part(
        &self,
        py: Python<'_>,
        task: Task,
        obs: &[Observation],
        origin: &str,
    ) -> PyResult<Part> {
        let start = self.prepared.start.as_ref();
        let (problem, _) = navcal_pipeline::problem_for(start, &self.prepared.cfg)
            .map_err(|e| pipeline_error(&e, Some(origin)))?;
        if problem.has_dependence() {
            navcal_pipeline::check_conditions(&mut SliceSource::new(obs), &problem)
                .map_err(|e| pipeline_error(&e, Some(origin)))?;
        }
        py.detach(|| self.run(task, obs)).map_err(|e| match e {
            EstimationError::Evaluation { index, reason } => pipeline_error(
                &navcal_pipeline::PipelineError::Unevaluable {
                    line: index,
                    reason,
                },
                Some(origin),
            ),
            other => estimation(other),
        })
    }

    /// The part's rows validated, bad ones skipped or the error, by `skip_bad_rows`.
    fn read(
        &self,
        columns: &Bound<'_, PyDict>,
        origin: &str,
        first_row: u64,
    ) -> PyResult<(
        Vec<Observation>,
        navcal_io::observations::columns::ColumnStats,
    )> {
        let policy = if self.spec.skip_bad_rows {
            BadRows::Skip
        } else {
            BadRows::Fail
        };
        BorrowedColumns::new(columns, origin)?.read(origin, self.camera.detector, policy, first_row)
    }

    fn run(&self, task: Task, obs: &[Observation]) -> Result<Part, EstimationError> {
        let cfg = &self.prepared.cfg;
        let start = self.prepared.start.as_ref();
        let (problem, local) = navcal_pipeline::problem_for(start, cfg)
            .map_err(|e| EstimationError::InvalidInput(e.to_string()))?;
        let mut part = Part::default();
        let mut lin =
            CalibrationLinearization::new(&problem, SliceSource::new(obs)).with_robust(cfg.robust);
        if let Some(l) = &local {
            lin = lin.with_local(l);
        }
        lin.set_robust_state(task.robust);
        match task.op {
            Op::Normals { x, free } => part.normals = Some(lin.normals(&x, &free)?),
            Op::Cost { x } => part.cost = lin.cost(&x)?,
            Op::Accept { x } => lin.accept(&x)?,
            Op::ScreenScale { x } => {
                part.robust = Some(screen_scale_part(
                    &problem,
                    &mut SliceSource::new(obs),
                    &x,
                    SCREEN_K,
                )?)
            }
            Op::Attitudes { x, variance_factor } => {
                let Some(l) = &local else {
                    return Err(EstimationError::InvalidInput(
                        "attitude corrections need the per-image attitude term".into(),
                    ));
                };
                let rows = &mut part.attitudes;
                lin.recover_locals(&x, &[], &[], variance_factor, &mut |e| {
                    rows.push(AttitudeRow::of(&l.correction(&e)));
                    Ok(())
                })?;
            }
            Op::ScreenCount { x, sigma } => {
                part.screening = Some(screen_count(
                    &problem,
                    &mut SliceSource::new(obs),
                    &x,
                    sigma,
                    SCREEN_K,
                    SCREEN_WORST,
                )?)
            }
        }
        if part.robust.is_none() && cfg.robust != RobustLoss::None {
            let state = lin.robust_state().clone();
            let named: std::collections::HashSet<u64> = state
                .flagged()
                .iter()
                .map(|f| f.0)
                .chain(state.excluded())
                .collect();
            part.images = obs
                .iter()
                .filter(|o| named.contains(&o.line))
                .map(|o| (o.line, o.image))
                .collect();
            part.robust = Some(state);
        }
        Ok(part)
    }
}

#[pymethods]
impl Job {
    /// A job of the calibration options `options` (JSON, as `calibration_options()` lists
    /// them) on the camera file's text and an earlier calibration's JSON.
    #[new]
    #[pyo3(signature = (*, camera_toml, camera_origin, from_json=None, options,
        skip_bad_rows=false))]
    fn new(
        camera_toml: String,
        camera_origin: String,
        from_json: Option<String>,
        options: &str,
        skip_bad_rows: bool,
    ) -> PyResult<Self> {
        let request =
            CalibrationRequest::from_json(options).map_err(|e| pipeline_error(&e, None))?;
        Self::from_spec(JobSpec {
            request,
            skip_bad_rows,
            camera_toml,
            camera_origin,
            from_json,
        })
    }

    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        encode(py, &self.spec)
    }

    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        Self::from_spec(decode(data, "distributed job")?)
    }

    /// The driver's scan of a part under `skip_bad_rows` (before the first pass): its valid
    /// rows, their distinct images (u64 bytes) and the skipped rows (JSON bytes of
    /// `SkippedRows`, lines numbered from `first_row`).
    fn scan<'py>(
        &self,
        py: Python<'py>,
        columns: &Bound<'py, PyDict>,
        origin: &str,
        first_row: u64,
    ) -> PyResult<(u64, Bound<'py, PyBytes>, Bound<'py, PyBytes>)> {
        let (obs, stats) = self.read(columns, origin, first_row)?;
        let mut images: Vec<u64> = obs.iter().map(|o| o.image).collect();
        images.sort_unstable();
        images.dedup();
        let bytes: Vec<u8> = images.iter().flat_map(|i| i.to_le_bytes()).collect();
        Ok((
            stats.rows,
            PyBytes::new(py, &bytes),
            encode(py, &stats.skipped)?,
        ))
    }

    /// Runs the pass `task` (bytes from the driver) on a part's columns: the part's bytes.
    fn fold<'py>(
        &self,
        py: Python<'py>,
        task: &[u8],
        columns: &Bound<'py, PyDict>,
        origin: &str,
        first_row: u64,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let task: Task = decode(task, "pass task")?;
        let obs = self.observations(columns, origin, first_row)?;
        let part = self.fold_part(py, task, &obs, origin)?;
        encode(py, &part)
    }
}

impl Job {
    pub(crate) fn from_spec(spec: JobSpec) -> PyResult<Self> {
        let (camera, prepared) = spec.prepare()?;
        Ok(Self {
            spec,
            camera,
            prepared,
        })
    }
}

/// The solver's view of the data: each pass is `run_pass(task bytes) -> merged part bytes`.
struct Remote<'py> {
    run_pass: Bound<'py, PyAny>,
    params: Vec<Parameter>,
    robust: RobustState,
    /// Images of the flagged/excluded rows (ordering them as the grouped CLI pass does).
    images: HashMap<u64, u64>,
    grouped: bool,
    /// The Python error that stopped a pass (the solver sees an `EstimationError`).
    failed: Option<PyErr>,
    passes: usize,
}

impl Remote<'_> {
    fn pass(&mut self, op: Op) -> Result<Part, EstimationError> {
        let task = Task::new(op, &self.robust);
        let stop = |me: &mut Self, e: PyErr| {
            let msg = e.to_string();
            me.failed = Some(e);
            EstimationError::InvalidInput(format!("a distributed pass failed: {msg}"))
        };
        let bytes = serde_json::to_vec(&task).expect("a task serialises");
        let py = self.run_pass.py();
        let out = match self
            .run_pass
            .call1((PyBytes::new(py, &bytes),))
            .and_then(|b| b.extract::<Vec<u8>>())
        {
            Ok(b) => b,
            Err(e) => return Err(stop(self, e)),
        };
        self.passes += 1;
        let part: Part = match decode(&out, "pass part") {
            Ok(p) => p,
            Err(e) => return Err(stop(self, e)),
        };
        self.images.extend(part.images.iter().copied());
        Ok(part)
    }

    fn order(&self, labels: &mut [(u64, f64)]) {
        if self.grouped {
            labels.sort_by_key(|&(l, _)| (self.images.get(&l).copied().unwrap_or(0), l));
        } else {
            labels.sort_by_key(|&(l, _)| l);
        }
    }
}

impl Linearization for Remote<'_> {
    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn normals(&mut self, x: &[f64], free: &[usize]) -> Result<NormalEquations, EstimationError> {
        let part = self.pass(Op::Normals {
            x: x.to_vec(),
            free: free.to_vec(),
        })?;
        note_excluded(&mut self.robust, &part);
        part.normals
            .ok_or_else(|| EstimationError::InvalidInput("a pass over no rows".into()))
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EstimationError> {
        let part = self.pass(Op::Cost { x: x.to_vec() })?;
        note_excluded(&mut self.robust, &part);
        Ok(part.cost)
    }

    fn accept(&mut self, x: &[f64]) -> Result<(), EstimationError> {
        if !self.robust.is_active() {
            return Ok(());
        }
        let part = self.pass(Op::Accept { x: x.to_vec() })?;
        absorb_scale(&mut self.robust, &part);
        Ok(())
    }

    fn flagged(&self) -> Vec<(u64, f64)> {
        let mut f = self.robust.flagged();
        self.order(&mut f);
        f
    }

    fn excluded(&self) -> Vec<u64> {
        let mut e: Vec<(u64, f64)> = self
            .robust
            .excluded()
            .into_iter()
            .map(|l| (l, 0.0))
            .collect();
        self.order(&mut e);
        e.into_iter().map(|(l, _)| l).collect()
    }
}

/// The calibration of `job` over data of `rows` rows and `images` images (`origin` names it
/// in the JSON), each pass run by `run_pass`: the pipeline's scheme, solver, screening and
/// verdict, as `navcal calibrate` on the same rows. Returns `(calibration, passes)`.
#[pyfunction]
#[pyo3(signature = (job, run_pass, *, rows, images, origin, allow_unconverged=false,
    skipped=Vec::new(), attitude_out=None, attitudes=false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn calibrate_distributed<'py>(
    py: Python<'py>,
    job: &Job,
    run_pass: Bound<'py, PyAny>,
    rows: u64,
    images: u64,
    origin: String,
    allow_unconverged: bool,
    skipped: Vec<Vec<u8>>,
    attitude_out: Option<PathBuf>,
    attitudes: bool,
) -> PyResult<(crate::CalibrationCore, usize, Bound<'py, PyDict>)> {
    let attitudes = attitudes || attitude_out.is_some();
    if attitudes && job.spec.request.attitude_sigma_arcsec.is_none() {
        return Err(raise(
            "ConfigError",
            "attitude corrections are estimated only with the per-image attitude term: give \
             attitude_sigma_arcsec"
                .into(),
        ));
    }
    // The skipped rows of every part, in part order: counted, the first ones listed.
    let mut all = SkippedRows::default();
    for b in &skipped {
        let part: SkippedRows = decode(b, "skipped rows")?;
        all.count += part.count;
        let room = LISTED_SKIPPED_ROWS.saturating_sub(all.listed.len());
        all.listed.extend(part.listed.into_iter().take(room));
    }
    let prepared = &job.prepared;
    prepared
        .check_rows(&origin, rows)
        .map_err(|e| pipeline_error(&e, None))?;
    let start = prepared.start.as_ref();
    let (problem, _) =
        navcal_pipeline::problem_for(start, &prepared.cfg).map_err(|e| pipeline_error(&e, None))?;
    let x0 = problem.full_start(CalibrationProblem::start(&prepared.mounting0, start), None);
    let mut remote = Remote {
        run_pass,
        params: problem.parameters_owned(),
        robust: RobustState::new(prepared.cfg.robust),
        images: HashMap::new(),
        grouped: job.spec.request.attitude_sigma_arcsec.is_some(),
        failed: None,
        passes: 0,
    };
    let solved =
        navcal_pipeline::solve_scheme(&mut remote, &x0, &prepared.cfg, None, &mut |_| Ok(()));
    if let Some(e) = remote.failed.take() {
        return Err(e);
    }
    let summary = solved.map_err(|e| pipeline_error(&e, Some(&origin)))?;
    let corrections = if attitudes {
        // Scaled as the last stage's covariance is (the pipeline's --attitude-out).
        let variance_factor = summary
            .stages
            .last()
            .and_then(|(_, s)| s.diagnostics.as_ref())
            .map_or(1.0, |d| d.variance_factor);
        let part = remote.pass(Op::Attitudes {
            x: summary.x.clone(),
            variance_factor,
        });
        let mut rows = match (part, remote.failed.take()) {
            (_, Some(e)) => return Err(e),
            (p, None) => p.map_err(estimation)?.attitudes,
        };
        // Parts come back in any order; the file lists images by id.
        rows.sort_by_key(|r| r.image);
        Some(rows)
    } else {
        None
    };
    let screening = if prepared.cfg.screen {
        let x = summary.x.clone();
        let part = remote.pass(Op::ScreenScale { x: x.clone() });
        let part = match (part, remote.failed.take()) {
            (_, Some(e)) => return Err(e),
            (p, None) => p.map_err(estimation)?,
        };
        let mut state = screen_scale_state(SCREEN_K);
        if let Some(p) = &part.robust {
            state.merge(p);
        }
        let sigma = screen_scale(state);
        let part = remote.pass(Op::ScreenCount { x, sigma });
        let part = match (part, remote.failed.take()) {
            (_, Some(e)) => return Err(e),
            (p, None) => p.map_err(estimation)?,
        };
        part.screening
    } else {
        None
    };
    let run = navcal_pipeline::finish_run(start, &problem, &prepared.cfg, summary, screening)
        .map_err(|e| pipeline_error(&e, Some(&origin)))?;
    let input = InputInfo {
        obs_file: origin.clone(),
        rows,
        images,
        skipped_rows: all.count,
        skipped: all
            .listed
            .iter()
            .take(SKIPPED_ROWS_IN_JSON)
            .cloned()
            .collect(),
    };
    let calib = prepared.finish(&run, input);
    let core = crate::finish_core(py, calib, &run, allow_unconverged)?;
    let extras = PyDict::new(py);
    extras.set_item("skipped_report", all.report_lines(Path::new(&origin)))?;
    extras.set_item("skipped_rows", all.count)?;
    if let Some(rows) = &corrections {
        // Written only when the calibration is (as the CLI does), through its writer.
        if let Some(path) = &attitude_out {
            let mut w = AttitudeWriter::create(path).map_err(|e| file_error(&e))?;
            for r in rows {
                w.write(&r.correction()).map_err(|e| file_error(&e))?;
            }
            w.commit().map_err(|e| file_error(&e))?;
        }
        let table = PyDict::new(py);
        let col = |f: &dyn Fn(&AttitudeRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
        table.set_item("image", rows.iter().map(|r| r.image).collect::<Vec<u64>>())?;
        for k in 0..4 {
            table.set_item(format!("q{k}"), col(&|r| r.q[k]))?;
        }
        for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
            table.set_item(format!("d{axis}_arcsec"), col(&|r| r.correction_arcsec[k]))?;
        }
        for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
            table.set_item(format!("sigma_{axis}_arcsec"), col(&|r| r.sigma_arcsec[k]))?;
        }
        table.set_item("rows", rows.iter().map(|r| r.rows).collect::<Vec<u64>>())?;
        extras.set_item("attitudes", table)?;
    }
    Ok((core, remote.passes, extras))
}
