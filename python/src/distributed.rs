//! The calibration with its passes folded elsewhere (`navcal.spark`, docs/distributed.md):
//! the Python face of the pipeline's pull-based job (`navcal_pipeline::job`). The driver
//! loops over [`CalibrationJob`]: each pass it needs goes to a Python callable that runs it
//! on every part of the data (a Spark job: `mapInArrow` folds each partition with
//! [`Job::fold`], `treeReduce` merges with [`merge_parts`]), and the merged part goes back.
//! What crosses the network are the task and one part per partition: never observations.
//! The per-image attitude term needs each image's rows in one part, which the Python driver
//! checks before the first pass (`Job::scan`). `navcal.Accumulator` (accumulator.rs) is
//! the job's one-pass view.

use std::path::{Path, PathBuf};

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use serde::{Deserialize, Serialize};

use navcal_io::attitude_file::AttitudeWriter;
use navcal_io::observations::columns::ColumnStats;
use navcal_io::observations::skipped::SkippedRows;
use navcal_models::problems::AttitudeCorrection;
use navcal_models::Observation;
use navcal_pipeline::job::{
    merge_skipped, CalibrationJob, JobInput, JobSpec, Need, Part, PartFolder, Task,
};
use navcal_pipeline::request::CalibrationRequest;

use crate::errors::{file_error, pipeline_error, raise};
use crate::BorrowedColumns;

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

/// The merge of two parts' bytes (the `treeReduce` function).
#[pyfunction]
pub(crate) fn merge_parts<'py>(
    py: Python<'py>,
    a: &[u8],
    b: &[u8],
) -> PyResult<Bound<'py, PyBytes>> {
    let mut x: Part = decode(a, "pass part")?;
    x.merge(decode(b, "pass part")?)
        .map_err(|e| pipeline_error(&e.into(), None))?;
    encode(py, &x)
}

/// A calibration to fold in parts: built on the driver from the arguments of
/// `navcal.spark.calibrate`, sent to the executors as bytes.
#[pyclass(module = "navcal._navcal", name = "DistributedJob", frozen)]
pub(crate) struct Job {
    folder: PartFolder,
}

impl Job {
    pub(crate) fn from_spec(spec: JobSpec) -> PyResult<Self> {
        let folder = PartFolder::new(spec).map_err(|e| pipeline_error(&e, None))?;
        Ok(Self { folder })
    }

    /// The validated rows of a part's columns (rows numbered from `first_row`: row `i` is
    /// line `first_row + i + 2`), bad ones skipped or the error, by the spec.
    pub(crate) fn read(
        &self,
        columns: &Bound<'_, PyDict>,
        origin: &str,
        first_row: u64,
    ) -> PyResult<(Vec<Observation>, ColumnStats)> {
        Self::read_with(&self.folder, columns, origin, first_row)
    }

    /// [`Job::read`] for any folder of the job (the accumulator's too).
    pub(crate) fn read_with(
        folder: &PartFolder,
        columns: &Bound<'_, PyDict>,
        origin: &str,
        first_row: u64,
    ) -> PyResult<(Vec<Observation>, ColumnStats)> {
        let detector = folder.camera().detector;
        let policy = folder.spec().bad_rows();
        BorrowedColumns::new(columns, origin)?.read(origin, detector, policy, first_row)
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
        encode(py, self.folder.spec())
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
        let (mut obs, _) = self.read(columns, origin, first_row)?;
        let folder = &self.folder;
        let part = py
            .detach(|| {
                folder.ready(&mut obs)?;
                folder.fold(task, &obs)
            })
            .map_err(|e| pipeline_error(&e, Some(origin)))?;
        encode(py, &part)
    }
}

/// The calibration of `job` over data of `rows` rows and `images` images (`origin` names it
/// in the JSON), each pass run by `run_pass` (task bytes in, merged part bytes out): the
/// pipeline's job, so the scheme, solver, screening and verdict of `navcal calibrate` on the
/// same rows. Returns `(calibration, passes, extras)`.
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
    let parts: Vec<SkippedRows> = skipped
        .iter()
        .map(|b| decode(b, "skipped rows"))
        .collect::<PyResult<_>>()?;
    let input = JobInput {
        origin: origin.clone(),
        rows,
        images,
        skipped: merge_skipped(parts),
        attitudes: attitudes || attitude_out.is_some(),
    };
    let (_, prepared) = job
        .folder
        .spec()
        .prepare()
        .map_err(|e| pipeline_error(&e, None))?;
    let mut cj = CalibrationJob::start(prepared, input).map_err(|e| pipeline_error(&e, None))?;
    let outcome = loop {
        let need = py.detach(|| cj.need());
        match need.map_err(|e| pipeline_error(&e, Some(&origin)))? {
            Need::Pass(task) => {
                let bytes = encode(py, &task)?;
                let out: Vec<u8> = run_pass.call1((bytes,))?.extract()?;
                let part: Part = decode(&out, "pass part")?;
                cj.absorb(part).map_err(|e| pipeline_error(&e, None))?;
            }
            Need::Done(outcome) => break outcome,
        }
    };
    let core = crate::finish_core(py, outcome.calibration, &outcome.run, allow_unconverged)?;
    let extras = PyDict::new(py);
    extras.set_item(
        "skipped_report",
        outcome.skipped.report_lines(Path::new(&origin)),
    )?;
    extras.set_item("skipped_rows", outcome.skipped.count)?;
    if let Some(rows) = &outcome.attitudes {
        // Written only when the calibration is (as the CLI does), through its writer.
        if let Some(path) = &attitude_out {
            write_attitudes(path, rows)?;
        }
        extras.set_item("attitudes", attitude_table(py, rows)?)?;
    }
    Ok((core, cj.passes(), extras))
}

fn write_attitudes(path: &Path, rows: &[AttitudeCorrection]) -> PyResult<()> {
    let mut w = AttitudeWriter::create(path).map_err(|e| file_error(&e))?;
    for r in rows {
        w.write(r).map_err(|e| file_error(&e))?;
    }
    w.commit().map_err(|e| file_error(&e))
}

/// The attitude corrections as columns (the attitude file's, docs/spec.md §8.7).
fn attitude_table<'py>(
    py: Python<'py>,
    rows: &[AttitudeCorrection],
) -> PyResult<Bound<'py, PyDict>> {
    let table = PyDict::new(py);
    let col = |f: &dyn Fn(&AttitudeCorrection) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    table.set_item("image", rows.iter().map(|r| r.image).collect::<Vec<u64>>())?;
    for k in 0..4 {
        table.set_item(format!("q{k}"), col(&|r| r.corrected.q[k]))?;
    }
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        table.set_item(format!("d{axis}_arcsec"), col(&|r| r.correction_arcsec[k]))?;
    }
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        table.set_item(format!("sigma_{axis}_arcsec"), col(&|r| r.sigma_arcsec[k]))?;
    }
    table.set_item("rows", rows.iter().map(|r| r.rows).collect::<Vec<u64>>())?;
    Ok(table)
}
