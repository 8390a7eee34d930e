//! `navcal.Accumulator`: one pass of one stage's Gauss-Newton solve, folded batch by batch
//! and merged, so any engine (Dask, Ray, Spark) can map-reduce a calibration's passes
//! itself: the Python face of the pipeline's `PassAccumulator`
//! (`navcal_pipeline::job::accumulator`, where the pass logic, the robust scale passes and
//! the attitude term's partition rule are), reading a batch's columns as the distributed
//! job does.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};

use navcal_pipeline::job::accumulator::{AccumulatorState, PassKind};
use navcal_pipeline::job::{JobSpec, PassAccumulator};
use navcal_pipeline::request::CalibrationRequest;
use navcal_pipeline::PipelineError;

use crate::distributed::{decode, encode, Job};
use crate::errors::pipeline_error;

#[pyclass(module = "navcal._navcal", name = "AccumulatorCore")]
pub(crate) struct Accumulator {
    inner: PassAccumulator,
}

fn err(e: PipelineError) -> PyErr {
    pipeline_error(&e, None)
}

impl Accumulator {
    fn wrap(inner: PassAccumulator) -> Self {
        Self { inner }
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
        let request = CalibrationRequest::from_json(options).map_err(err)?;
        let spec = JobSpec {
            request,
            // A user's batch is folded whole: a bad row is an error naming it.
            skip_bad_rows: false,
            camera_toml,
            camera_origin,
            from_json,
        };
        Ok(Self::wrap(
            PassAccumulator::new(spec, stage, x).map_err(err)?,
        ))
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
        let (obs, _) = Job::read_with(self.inner.folder(), columns, origin, first_row)?;
        let inner = &mut self.inner;
        py.detach(|| inner.fold(obs, origin))
            .map_err(|e| pipeline_error(&e, Some(origin)))
    }

    /// Adds an accumulator of the same pass (same calibration, stage, point and robust
    /// scale) folded over other rows.
    fn merge(&mut self, other: &Accumulator) -> PyResult<()> {
        self.inner.merge(&other.inner).map_err(err)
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
        let (info, next) = self.inner.solve().map_err(err)?;
        Ok((
            info.step.into_pyarray(py),
            next.x().to_vec().into_pyarray(py),
            info.scaled_step,
            info.cost,
            info.rows,
            next.stopping(),
        ))
    }

    /// The next pass, empty: after a scale pass the normals at the same point under the new
    /// scale; after a normals pass the next point's first pass (its scale pass under a
    /// robust loss). It carries the robust state and the solver's progress.
    fn step(&self) -> PyResult<Self> {
        Ok(Self::wrap(self.inner.step().map_err(err)?))
    }

    /// This pass with nothing folded (to fold another batch into, then merge).
    fn empty(&self) -> Self {
        Self::wrap(self.inner.empty())
    }

    /// The first pass of this stage started again at `x` (the robust state carried).
    fn at(&self, x: PyReadonlyArray1<'_, f64>) -> PyResult<Self> {
        let x = x.as_slice()?.to_vec();
        Ok(Self::wrap(self.inner.at(x).map_err(err)?))
    }

    /// The first pass of stage `stage` of the same scheme at this point (the robust state
    /// carried, as the scheme hands it from stage to stage).
    fn next_stage(&self, stage: String) -> PyResult<Self> {
        Ok(Self::wrap(self.inner.next_stage(stage).map_err(err)?))
    }

    #[getter]
    fn stage(&self) -> String {
        self.inner.stage().to_string()
    }

    /// The names of the scheme's stages, in order.
    #[getter]
    fn stages(&self) -> Vec<String> {
        self.inner.stages()
    }

    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.x().to_vec().into_pyarray(py)
    }

    /// `"scale"` (the robust loss's estimating pass) or `"normals"`.
    #[getter]
    fn pass_kind(&self) -> &'static str {
        match self.inner.pass_kind() {
            PassKind::Scale => "scale",
            PassKind::Normals => "normals",
        }
    }

    /// The stage's Gauss-Newton iterations done.
    #[getter]
    fn iteration(&self) -> usize {
        self.inner.iteration()
    }

    /// The solver's iteration cap for a stage.
    #[getter]
    fn max_iterations(&self) -> PyResult<usize> {
        Ok(self.inner.gauss_newton().map_err(err)?.max_iterations)
    }

    /// Why the stage's solver stopped at `x` (None while it goes on).
    #[getter]
    fn converged(&self) -> Option<String> {
        self.inner.converged().map(str::to_string)
    }

    /// The robust loss's scale in force (per row, whitened units), None before the first
    /// scale pass or without a robust loss.
    #[getter]
    fn robust_sigma(&self) -> Option<f64> {
        self.inner.robust_sigma()
    }

    /// Names of all parameters (of `x`) and of the free ones.
    #[getter]
    fn parameters(&self) -> PyResult<Vec<String>> {
        let params = self.inner.parameters().map_err(err)?;
        Ok(params.into_iter().map(|p| p.name).collect())
    }

    #[getter]
    fn free_parameters(&self) -> PyResult<Vec<String>> {
        let all = self.inner.parameters().map_err(err)?;
        Ok(self
            .inner
            .free()
            .iter()
            .map(|&i| all[i].name.clone())
            .collect())
    }

    /// Residual rows folded into this pass.
    #[getter]
    fn rows(&self) -> u64 {
        self.inner.rows()
    }

    /// The normal matrix (free × free) and right-hand side folded so far.
    fn normal_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        let n = self.inner.free().len();
        let v: Vec<f64> = match self.inner.normals() {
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
        match self.inner.normals() {
            Some(ne) => ne.rhs().to_vec(),
            None => vec![0.0; self.inner.free().len()],
        }
        .into_pyarray(py)
    }

    /// The accumulator as bytes (exact: JSON with round-trip floats).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        encode(py, self.inner.state())
    }

    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        let state: AccumulatorState = decode(data, "accumulator")?;
        Ok(Self::wrap(PassAccumulator::from_state(state).map_err(err)?))
    }

    /// Pickling: `(AccumulatorCore.from_bytes, (bytes,))`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let from = py.get_type::<Accumulator>().getattr("from_bytes")?;
        let bytes = slf.borrow().to_bytes(py)?;
        PyTuple::new(py, [from.into_any(), PyTuple::new(py, [bytes])?.into_any()])
    }
}
