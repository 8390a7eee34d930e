//! `navcal.Accumulator`: one Gauss-Newton pass of one stage at one parameter point, folded
//! batch by batch and merged, so any engine (Dask, Ray, Spark) can map-reduce a pass. The
//! fold is the models' `CalibrationLinearization` over the batch, the sum is the estimator's
//! `NormalEquations` (`merge`, serde), the step is its Jacobi-scaled Cholesky (`step`) — the
//! same three the single-process solver uses (estimator/src/solver.rs). The start point, the
//! stage's free set and the weights come from the pipeline's request, as in `calibrate`.
//!
//! Weighted least squares only: a robust loss needs the previous pass's residual scale, and
//! the per-image attitude term needs every row of an image in one batch; both are refused
//! rather than answered wrongly.

use std::path::Path;

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use serde::{Deserialize, Serialize};

use navcal_estimator::{Linearization, Mask, NormalEquations, Parameter, SliceSource};
use navcal_io::calib_file::Calibration;
use navcal_io::observations::skipped::BadRows;
use navcal_models::camera::CameraModel;
use navcal_models::problems::{CalibrationLinearization, CalibrationProblem};
use navcal_pipeline::request::CalibrationRequest;

use crate::errors::{file_error, pipeline_error, raise};
use crate::{read_camera, BorrowedColumns};

/// Everything an accumulator is, serialised by `to_bytes` (JSON: floats round-trip exactly).
#[derive(Clone, Serialize, Deserialize)]
struct State {
    /// The model at the start point (its values are replaced by `x[3..]` when folding).
    camera: Box<dyn CameraModel>,
    /// The parameter point: mounting angles (rad), then the internal parameters.
    x: Vec<f64>,
    /// The stage's name and its free parameters (indices into `x`).
    stage: String,
    free: Vec<usize>,
    /// σ_t of the residuals (pipeline::residuals::tangent_sigma).
    sigma_t: f64,
    normals: NormalEquations,
}

impl State {
    fn params(&self) -> Vec<Parameter> {
        CalibrationProblem::new(self.camera.as_ref(), 1.0).parameters_owned()
    }

    fn free_params(&self) -> Vec<Parameter> {
        let all = self.params();
        self.free.iter().map(|&i| all[i].clone()).collect()
    }

    /// An empty accumulator of the same stage at `x`.
    fn at(&self, x: Vec<f64>) -> Self {
        Self {
            x,
            normals: NormalEquations::new(self.free.len()),
            ..self.clone()
        }
    }
}

#[pyclass(module = "navcal._navcal", name = "AccumulatorCore")]
pub(crate) struct Accumulator {
    state: State,
}

fn solve_error(e: impl std::fmt::Display) -> PyErr {
    raise("SolveError", e.to_string())
}

#[pymethods]
impl Accumulator {
    /// The accumulator of stage `stage` of `scheme` for the model asked for, at the start
    /// point (camera file, or `from_json` calibration) or at `x`.
    #[new]
    #[pyo3(signature = (*, camera_path=None, camera_json=None, from_json=None, x=None,
        stage, scheme, model, degree=None, centroid_sigma_px=None, fix=Vec::new(),
        free=Vec::new()))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        camera_path: Option<std::path::PathBuf>,
        camera_json: Option<String>,
        from_json: Option<String>,
        x: Option<Vec<f64>>,
        stage: String,
        scheme: String,
        model: String,
        degree: Option<u32>,
        centroid_sigma_px: Option<f64>,
        fix: Vec<String>,
        free: Vec<String>,
    ) -> PyResult<Self> {
        let camera = read_camera(camera_path, camera_json.as_deref())?;
        let from = match &from_json {
            Some(text) => {
                Some(Calibration::parse(text, "<calibration>").map_err(|e| file_error(&e))?)
            }
            None => None,
        };
        let request = CalibrationRequest {
            scheme,
            model,
            degree,
            centroid_sigma_px,
            fix,
            free,
            ..CalibrationRequest::default()
        };
        let prepared = request
            .prepare(
                &camera,
                from.as_ref().map(|c| (Path::new("<calibration>"), c)),
            )
            .map_err(|e| pipeline_error(&e, None))?;
        let st = prepared
            .cfg
            .scheme
            .stages
            .iter()
            .find(|s| s.name == stage)
            .ok_or_else(|| {
                raise(
                    "ConfigError",
                    format!(
                        "scheme `{}` has no stage `{stage}` (its stages: {})",
                        prepared.cfg.scheme.name,
                        prepared
                            .cfg
                            .scheme
                            .stages
                            .iter()
                            .map(|s| s.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?;
        let free = Mask::from_selectors(&prepared.params, &st.free)
            .map_err(|e| raise("ConfigError", e.to_string()))?
            .free_indices();
        let x0 = CalibrationProblem::start(&prepared.mounting0, prepared.start.as_ref());
        let x = match x {
            Some(x) if x.len() != x0.len() => {
                return Err(raise(
                    "ConfigError",
                    format!("x has {} values, the model {}", x.len(), x0.len()),
                ))
            }
            Some(x) => x,
            None => x0,
        };
        let sigma_t =
            navcal_pipeline::residuals::tangent_sigma(&prepared.cfg, prepared.start.focal_px());
        Ok(Self {
            state: State {
                camera: prepared.start,
                x,
                stage,
                normals: NormalEquations::new(free.len()),
                free,
                sigma_t,
            },
        })
    }

    /// Folds a batch of observation columns (a dict of numpy arrays; `origin` names it in
    /// errors, rows numbered from `first_row`).
    #[pyo3(signature = (columns, origin="<batch>"))]
    fn fold(&mut self, columns: &Bound<'_, PyDict>, origin: &str) -> PyResult<()> {
        let borrowed = BorrowedColumns::new(columns, origin)?;
        let (obs, _) = borrowed.read(origin, *self.state.camera.detector(), BadRows::Fail, 0)?;
        let s = &mut self.state;
        let problem = CalibrationProblem::new(s.camera.as_ref(), s.sigma_t);
        let mut lin = CalibrationLinearization::new(&problem, SliceSource::new(&obs));
        let n = lin.normals(&s.x, &s.free).map_err(solve_error)?;
        s.normals.merge(&n).map_err(solve_error)
    }

    /// Adds another accumulator of the same stage at the same point.
    fn merge(&mut self, other: &Accumulator) -> PyResult<()> {
        let (a, b) = (&self.state, &other.state);
        if a.stage != b.stage || a.free != b.free || a.x != b.x || a.sigma_t != b.sigma_t {
            return Err(raise(
                "ConfigError",
                "merge: the accumulators are of different stages or parameter points".into(),
            ));
        }
        self.state
            .normals
            .merge(&other.state.normals)
            .map_err(solve_error)
    }

    /// The Gauss-Newton step of the folded pass: `(step over the free parameters, new x,
    /// scaled step size, cost Σ w r², rows)`.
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
    )> {
        let s = &self.state;
        let fp = s.free_params();
        let step = s.normals.step(0.0, &fp).map_err(solve_error)?;
        let mut x = s.x.clone();
        for (k, &i) in s.free.iter().enumerate() {
            x[i] += step[k];
        }
        let size = step
            .iter()
            .zip(&fp)
            .map(|(d, p)| (d / p.scale.max(f64::MIN_POSITIVE)).abs())
            .fold(0.0, f64::max);
        Ok((
            step.into_pyarray(py),
            x.into_pyarray(py),
            size,
            s.normals.rtr(),
            s.normals.rows(),
        ))
    }

    /// An empty accumulator of the same stage at `x`.
    fn at(&self, x: PyReadonlyArray1<'_, f64>) -> PyResult<Self> {
        let x = x.as_slice()?.to_vec();
        if x.len() != self.state.x.len() {
            return Err(raise(
                "ConfigError",
                format!("x has {} values, expected {}", x.len(), self.state.x.len()),
            ));
        }
        Ok(Self {
            state: self.state.at(x),
        })
    }

    /// The same point in another stage of the scheme this accumulator was made from is a
    /// new accumulator (`Accumulator(..., x=acc.x, stage=...)`); this is the stage's name.
    #[getter]
    fn stage(&self) -> String {
        self.state.stage.clone()
    }

    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.state.x.clone().into_pyarray(py)
    }

    /// Names of all parameters (of `x`) and of the free ones.
    #[getter]
    fn parameters(&self) -> Vec<String> {
        self.state.params().into_iter().map(|p| p.name).collect()
    }

    #[getter]
    fn free_parameters(&self) -> Vec<String> {
        self.state
            .free_params()
            .into_iter()
            .map(|p| p.name)
            .collect()
    }

    /// Rows folded so far.
    #[getter]
    fn rows(&self) -> u64 {
        self.state.normals.rows()
    }

    /// The normal matrix (free × free) and right-hand side folded so far.
    fn normal_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        let m = self.state.normals.matrix();
        let n = m.nrows();
        let v: Vec<f64> = (0..n * n).map(|k| m[(k / n, k % n)]).collect();
        numpy::ndarray::Array2::from_shape_vec((n, n), v)
            .expect("n × n")
            .into_pyarray(py)
    }

    fn rhs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.state.normals.rhs().to_vec().into_pyarray(py)
    }

    /// The accumulator as bytes (exact: JSON with round-trip floats).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let v = serde_json::to_vec(&self.state).map_err(|e| raise("NavcalError", e.to_string()))?;
        Ok(PyBytes::new(py, &v))
    }

    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        let state: State = serde_json::from_slice(data).map_err(|e| {
            raise(
                "InputError",
                format!("<accumulator bytes>: not a navcal accumulator: {e}"),
            )
        })?;
        if state.normals.dim() != state.free.len() {
            return Err(raise(
                "InputError",
                "<accumulator bytes>: its normal equations do not match its free set".into(),
            ));
        }
        Ok(Self { state })
    }

    /// Pickling: `(AccumulatorCore.from_bytes, (bytes,))`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let from = py.get_type::<Accumulator>().getattr("from_bytes")?;
        let bytes = slf.borrow().to_bytes(py)?;
        PyTuple::new(py, [from.into_any(), PyTuple::new(py, [bytes])?.into_any()])
    }
}
