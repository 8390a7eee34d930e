//! The native half of the Python package `navcal`: `navcal._navcal`, wrapped by the
//! pure-Python `python/navcal/__init__.py`. It owns no algorithm: a calibration is the
//! pipeline's request (`navcal_pipeline::request`, the flags of docs/spec.md §9), observations
//! are read by navcal-io (files, or borrowed numpy columns: `observations::columns`), lines
//! of sight are the calibration file's back-projection (eq. 13, docs/spec.md §8.4) at the
//! conditions of a dependence (docs/spec.md §15), the accumulator (`accumulator`) is a view
//! of the distributed job (`distributed`: the pass folded in parts, merged, stepped by the
//! pipeline's own solver), and the images front end (`images`: extract, identify, lost in
//! space) is navcal-images' drivers. No library crate depends on this one.

mod accumulator;
mod distributed;
mod errors;
mod images;
mod interop;

use std::path::{Path, PathBuf};

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use navcal_estimator::SliceSource;
use navcal_io::calib_file::{Calibration, InputInfo, SKIPPED_ROWS_IN_JSON};
use navcal_io::camera_file::CameraFile;
use navcal_io::observations::arrow::ObservationInput;
use navcal_io::observations::columns::{Column, ColumnStats, ImageIds, ObservationColumns};
use navcal_io::observations::skipped::BadRows;
use navcal_models::dependence::Conditions;
use navcal_models::frames::{Attitude, Mounting};
use navcal_models::problems::CalibrationProblem;
use navcal_models::Observation;
use navcal_pipeline::request::CalibrationRequest;
use navcal_pipeline::CalibrationRun;

use errors::{file_error, pipeline_error, raise};

/// The required observation columns after `image` (docs/spec.md §8.1), in the pipeline's order.
const REQUIRED: [&str; 8] = ["q0", "q1", "q2", "q3", "s", "l", "ra_deg", "dec_deg"];
const VELOCITY: [&str; 3] = ["vx_kms", "vy_kms", "vz_kms"];

/// A camera given as a path to its TOML file or as a dict of the file's structure (handed
/// over as JSON text by the Python side and checked by the same parser, docs/spec.md §9).
pub(crate) fn read_camera(path: Option<PathBuf>, json: Option<&str>) -> PyResult<CameraFile> {
    match (path, json) {
        (Some(p), _) => CameraFile::read(&p).map_err(|e| file_error(&e)),
        (None, Some(text)) => {
            let toml_text = camera_dict_to_toml(text)?;
            CameraFile::parse(&toml_text, "<camera dict>").map_err(|e| file_error(&e))
        }
        (None, None) => Err(raise("InputError", "no camera given".to_string())),
    }
}

/// A camera dict (as JSON text) as the TOML text of a camera file.
#[pyfunction]
pub(crate) fn camera_dict_to_toml(json: &str) -> PyResult<String> {
    let bad = |e: &dyn std::fmt::Display| {
        raise(
            "InputError",
            format!("<camera dict>: not a camera file's structure: {e}"),
        )
    };
    let mut value: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| raise("InputError", format!("<camera dict>: {e}")))?;
    // The camera file reads each dependence as an inline table, the form docs/spec.md §15
    // gives (`f = { temperature = { … } }`), not as `[dependence.f.temperature]` headers.
    let dependence = value.as_object_mut().and_then(|m| m.remove("dependence"));
    let mut text = toml::to_string(&value).map_err(|e| bad(&e))?;
    if let Some(dep) = dependence {
        let serde_json::Value::Object(terms) = dep else {
            return Err(bad(&"`dependence` is not a table"));
        };
        text.push_str("\n[dependence]\n");
        for (key, basis) in terms {
            let inline = toml::Value::try_from(&basis).map_err(|e| bad(&e))?;
            let bare = !key.is_empty()
                && key
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            let key = if bare {
                key
            } else {
                serde_json::to_string(&key).map_err(|e| bad(&e))?
            };
            text.push_str(&format!("{key} = {inline}\n"));
        }
    }
    Ok(text)
}

/// The numpy columns of a dict (already float64/integer, contiguous: the Python side makes
/// them so, copying only what is not), borrowed for the read.
pub(crate) struct BorrowedColumns<'py> {
    image_u: Option<PyReadonlyArray1<'py, u64>>,
    image_i: Option<PyReadonlyArray1<'py, i64>>,
    required: Vec<PyReadonlyArray1<'py, f64>>,
    velocity: Option<Vec<PyReadonlyArray1<'py, f64>>>,
    /// `t`, `temp_c` when given (docs/spec.md §15), with their 1-based positions.
    time: [Option<(usize, PyReadonlyArray1<'py, f64>)>; 2],
    /// `sigma_s`, `sigma_l` when both are given (each row's centroid σ), with positions.
    sigma: Option<[(usize, PyReadonlyArray1<'py, f64>); 2]>,
    positions: Vec<usize>,
}

impl<'py> BorrowedColumns<'py> {
    pub(crate) fn new(cols: &Bound<'py, PyDict>, origin: &str) -> PyResult<Self> {
        let names: Vec<String> = cols
            .keys()
            .iter()
            .map(|k| k.extract::<String>())
            .collect::<PyResult<_>>()?;
        let position = |n: &str| names.iter().position(|c| c == n).map(|p| p + 1);
        let missing: Vec<&str> = std::iter::once("image")
            .chain(REQUIRED)
            .filter(|n| position(n).is_none())
            .collect();
        if !missing.is_empty() {
            return Err(raise(
                "InputError",
                format!(
                    "{origin}: missing required column{} {} (docs/spec.md §8.1)",
                    if missing.len() == 1 { "" } else { "s" },
                    missing
                        .iter()
                        .map(|c| format!("`{c}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        let get = |n: &str| -> PyResult<PyReadonlyArray1<'py, f64>> {
            let v = cols.get_item(n)?.expect("checked above");
            v.extract().map_err(|_| {
                raise(
                    "InputError",
                    format!("{origin}: column `{n}` is not a one-dimensional float64 array"),
                )
            })
        };
        let image = cols.get_item("image")?.expect("checked above");
        let (image_u, image_i) = match image.extract::<PyReadonlyArray1<'py, u64>>() {
            Ok(a) => (Some(a), None),
            Err(_) => (
                None,
                Some(image.extract::<PyReadonlyArray1<'py, i64>>().map_err(|_| {
                    raise(
                        "InputError",
                        format!("{origin}: column `image` is not a one-dimensional integer array"),
                    )
                })?),
            ),
        };
        let required = REQUIRED.iter().map(|n| get(n)).collect::<PyResult<_>>()?;
        let given = VELOCITY.iter().filter(|n| position(n).is_some()).count();
        let velocity = match given {
            0 => None,
            3 => Some(VELOCITY.iter().map(|n| get(n)).collect::<PyResult<_>>()?),
            _ => {
                return Err(raise(
                    "InputError",
                    format!("{origin}: the velocity columns come together: give all of vx_kms, vy_kms, vz_kms or none"),
                ))
            }
        };
        let mut time = [None, None];
        for (slot, n) in time.iter_mut().zip(["t", "temp_c"]) {
            if let Some(p) = position(n) {
                *slot = Some((p, get(n)?));
            }
        }
        let sigma = match (position("sigma_s"), position("sigma_l")) {
            (Some(a), Some(b)) => Some([(a, get("sigma_s")?), (b, get("sigma_l")?)]),
            _ => None,
        };
        let positions = std::iter::once("image")
            .chain(REQUIRED)
            .chain(VELOCITY)
            .map(|n| position(n).unwrap_or(0))
            .collect();
        Ok(Self {
            image_u,
            image_i,
            required,
            velocity,
            time,
            sigma,
            positions,
        })
    }

    /// Validated observations of the rows (the one copy: the solver's row type).
    pub(crate) fn read<'c>(
        &'c self,
        origin: &str,
        detector: navcal_models::frames::Detector,
        policy: BadRows,
        first_row: u64,
    ) -> PyResult<(Vec<Observation>, ColumnStats)> {
        let mut req: Vec<&'c [f64]> = Vec::with_capacity(8);
        for a in &self.required {
            req.push(a.as_slice()?);
        }
        let col = |k: usize, name: &'static str, values: &'c [f64]| Column {
            position: self.positions[k],
            name,
            values,
        };
        let image = match (&self.image_u, &self.image_i) {
            (Some(a), _) => ImageIds::U64(Column {
                position: self.positions[0],
                name: "image",
                values: a.as_slice()?,
            }),
            (None, Some(a)) => ImageIds::I64(Column {
                position: self.positions[0],
                name: "image",
                values: a.as_slice()?,
            }),
            (None, None) => unreachable!("one of the two is set in new"),
        };
        let velocity = match &self.velocity {
            Some(v) => Some([
                col(9, VELOCITY[0], v[0].as_slice()?),
                col(10, VELOCITY[1], v[1].as_slice()?),
                col(11, VELOCITY[2], v[2].as_slice()?),
            ]),
            None => None,
        };
        let mut time = [None, None];
        for ((slot, given), name) in time.iter_mut().zip(&self.time).zip(["t", "temp_c"]) {
            if let Some((position, a)) = given {
                *slot = Some(Column {
                    position: *position,
                    name,
                    values: a.as_slice()?,
                });
            }
        }
        let sigma = match &self.sigma {
            Some([(pa, a), (pb, b)]) => Some([
                Column {
                    position: *pa,
                    name: "sigma_s",
                    values: a.as_slice()?,
                },
                Column {
                    position: *pb,
                    name: "sigma_l",
                    values: b.as_slice()?,
                },
            ]),
            None => None,
        };
        let columns = ObservationColumns {
            image,
            required: std::array::from_fn(|k| col(k + 1, REQUIRED[k], req[k])),
            velocity,
            t: time[0],
            temp_c: time[1],
            sigma,
        };
        columns
            .read_numbered(Path::new(origin), detector, policy, first_row)
            .map_err(|e| file_error(&e))
    }
}

/// Observations read from what `calibrate` was given, with the counts the JSON records.
pub(crate) enum Rows {
    File(Box<ObservationInput>),
    Memory(Vec<Observation>),
}

/// Opens a path (CSV or Arrow, as `navcal calibrate --obs`) or reads a dict of numpy columns.
pub(crate) fn read_observations(
    obs_path: Option<PathBuf>,
    obs_columns: Option<&Bound<'_, PyDict>>,
    origin: &str,
    camera: &CameraFile,
    grouped: bool,
    skip_bad_rows: bool,
    spill: bool,
) -> PyResult<(Rows, InputInfo)> {
    let policy = if skip_bad_rows {
        BadRows::Skip
    } else {
        BadRows::Fail
    };
    let info = |rows, images, skipped: &navcal_io::observations::skipped::SkippedRows| InputInfo {
        obs_file: origin.to_string(),
        rows,
        images,
        skipped_rows: skipped.count,
        skipped: skipped
            .listed
            .iter()
            .take(SKIPPED_ROWS_IN_JSON)
            .cloned()
            .collect(),
    };
    match (obs_path, obs_columns) {
        (Some(p), _) => {
            let mut file = ObservationInput::open(&p, camera.detector)
                .map_err(|e| file_error(&e))?
                .with_bad_rows(policy);
            let stats = file.scan(spill, None).map_err(|e| file_error(&e))?;
            if grouped {
                file.group_by_image().map_err(|e| file_error(&e))?;
            }
            let input = info(stats.rows, stats.images, &stats.skipped);
            Ok((Rows::File(Box::new(file)), input))
        }
        (None, Some(cols)) => {
            let borrowed = BorrowedColumns::new(cols, origin)?;
            let (mut obs, stats) = borrowed.read(origin, camera.detector, policy, 0)?;
            if grouped && stats.first_reappearance.is_some() {
                // The per-image attitude term needs each image's rows together (docs/spec.md
                // §8.1); a stable sort keeps the rows of an image in their given order.
                obs.sort_by_key(|o| o.image);
            }
            let input = info(stats.rows, stats.images, &stats.skipped);
            Ok((Rows::Memory(obs), input))
        }
        (None, None) => Err(raise("InputError", "no observations given".to_string())),
    }
}

/// A calibration: the file of docs/spec.md §8.4 and, when this process solved it, the
/// stages' covariances.
#[pyclass(module = "navcal._navcal", name = "CalibrationCore", frozen)]
pub(crate) struct CalibrationCore {
    calib: Calibration,
    /// Per stage: its name, the free parameters' names and their covariance (row-major).
    covariances: Vec<(String, Vec<String>, Vec<f64>)>,
}

fn covariances(run: &CalibrationRun) -> Vec<(String, Vec<String>, Vec<f64>)> {
    run.summary
        .stages
        .iter()
        .filter_map(|(name, s)| {
            let d = s.diagnostics.as_ref()?;
            Some((name.clone(), d.parameters.clone(), d.covariance.clone()))
        })
        .collect()
}

#[pymethods]
impl CalibrationCore {
    /// The calibration JSON text (docs/spec.md §8.4), as `navcal calibrate` writes it.
    fn to_json(&self) -> PyResult<String> {
        let mut text = self.calib.to_json_string().map_err(|e| file_error(&e))?;
        text.push('\n');
        Ok(text)
    }

    /// Parses calibration JSON; `origin` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin="<json>"))]
    fn from_json(text: &str, origin: &str) -> PyResult<Self> {
        let calib = Calibration::parse(text, origin).map_err(|e| file_error(&e))?;
        Ok(Self {
            calib,
            covariances: Vec::new(),
        })
    }

    /// Reads a calibration file.
    #[staticmethod]
    fn read(path: PathBuf) -> PyResult<Self> {
        let calib = Calibration::read(&path).map_err(|e| file_error(&e))?;
        Ok(Self {
            calib,
            covariances: Vec::new(),
        })
    }

    /// Unit lines of sight (n × 3) of pixels `(s, l)`: in the ADCS frame, or in the
    /// inertial frame for the attitudes `q` (n × 4, scalar first), eq. 13. A calibration
    /// with a dependence (docs/spec.md §15) is evaluated at each row's `t` (s) and
    /// `temp_c` (°C), n values each, as `navcal los --t/--temp-c` does; one without ignores
    /// them.
    #[pyo3(signature = (s, l, frame="adcs", q=None, t=None, temp_c=None))]
    #[allow(clippy::too_many_arguments)]
    fn los<'py>(
        &self,
        py: Python<'py>,
        s: PyReadonlyArray1<'py, f64>,
        l: PyReadonlyArray1<'py, f64>,
        frame: &str,
        q: Option<numpy::PyReadonlyArray2<'py, f64>>,
        t: Option<PyReadonlyArray1<'py, f64>>,
        temp_c: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let frame: navcal_io::pixels::Frame =
            frame.parse().map_err(|e: String| raise("ConfigError", e))?;
        let (s, l) = (s.as_slice()?, l.as_slice()?);
        if s.len() != l.len() {
            return Err(raise(
                "InputError",
                format!("s has {} values, l {}", s.len(), l.len()),
            ));
        }
        let q = match (frame, q) {
            (navcal_io::pixels::Frame::Inertial, None) => {
                return Err(raise(
                    "InputError",
                    "frame=\"inertial\" needs the attitudes q (n × 4, scalar first)".into(),
                ))
            }
            (navcal_io::pixels::Frame::Inertial, Some(q)) => {
                let a = q.as_array();
                if a.shape() != [s.len(), 4] {
                    return Err(raise(
                        "InputError",
                        format!("q has shape {:?}, expected ({}, 4)", a.shape(), s.len()),
                    ));
                }
                Some(a.to_owned())
            }
            (navcal_io::pixels::Frame::Adcs, _) => None,
        };
        let mut conditions: [Option<&[f64]>; 2] = [None, None];
        for (slot, (name, given)) in conditions.iter_mut().zip([("t", &t), ("temp_c", &temp_c)]) {
            if let Some(a) = given {
                let a = a.as_slice()?;
                if a.len() != s.len() {
                    return Err(raise(
                        "InputError",
                        format!("{name} has {} values, s {}", a.len(), s.len()),
                    ));
                }
                if let Some(i) = a.iter().position(|v| !v.is_finite()) {
                    return Err(raise(
                        "InputError",
                        format!("{name}[{i}] = {} is not a finite number", a[i]),
                    ));
                }
                *slot = Some(a);
            }
        }
        let calib = &self.calib;
        let mut out = Vec::with_capacity(3 * s.len());
        // The model at a row's conditions, kept while the next rows share them (a scalar
        // `t`/`temp_c` builds it once).
        let mut at: Option<(
            Conditions,
            Mounting,
            Box<dyn navcal_models::camera::CameraModel>,
        )> = None;
        for i in 0..s.len() {
            let adcs = if calib.dependence.is_some() {
                let here = Conditions {
                    t: conditions[0].map(|a| a[i]),
                    temp_c: conditions[1].map(|a| a[i]),
                };
                if at.as_ref().is_none_or(|(c, _, _)| *c != here) {
                    let (m, camera) = calib.at(here).map_err(|e| {
                        raise(
                            "InputError",
                            format!(
                                "row {i}: {e}: give los the t= (seconds) / temp_c= (°C) it needs"
                            ),
                        )
                    })?;
                    at = Some((here, m, camera));
                }
                let (_, m, camera) = at.as_ref().expect("set above");
                m.matrix().transpose() * camera.line_of_sight(s[i], l[i])
            } else {
                calib.line_of_sight_adcs(s[i], l[i])
            };
            let v = match &q {
                Some(q) => {
                    Attitude::new([q[[i, 0]], q[[i, 1]], q[[i, 2]], q[[i, 3]]])
                        .matrix()
                        .transpose()
                        * adcs
                }
                None => adcs,
            };
            out.extend_from_slice(&[v.x, v.y, v.z]);
        }
        let a = Array2::from_shape_vec((s.len(), 3), out).expect("n × 3 values");
        Ok(a.into_pyarray(py))
    }

    /// `(names, x)`: the calibration as the parameter vector of its problem (mounting
    /// angles in radians, the internal parameters, the dependences' coefficients), the
    /// vector and names `navcal.Accumulator` works with.
    fn parameter_vector(&self) -> PyResult<(Vec<String>, Vec<f64>)> {
        let calib = &self.calib;
        let mut problem = CalibrationProblem::new(calib.internal.as_ref(), 1.0);
        let mut coefficients = None;
        if let Some(dep) = &calib.dependence {
            problem = problem
                .with_dependence(&dep.terms)
                .map_err(|e| raise("InputError", format!("dependence: {e}")))?;
            let n = problem.parameters_owned().len() - problem.n_base();
            if dep.coefficients.len() != n {
                return Err(raise(
                    "InputError",
                    format!(
                        "dependence: {} coefficients for terms of {n}",
                        dep.coefficients.len()
                    ),
                ));
            }
            coefficients = Some(dep.coefficients.iter().map(|c| c.value).collect::<Vec<_>>());
        }
        let x = problem.full_start(
            CalibrationProblem::start(&calib.mounting(), calib.internal.as_ref()),
            coefficients.as_deref(),
        );
        let names = problem
            .parameters_owned()
            .into_iter()
            .map(|p| p.name)
            .collect();
        Ok((names, x))
    }

    /// `(stage, parameter names, covariance n × n)` of each solved stage (empty for a
    /// calibration read from JSON: the file keeps the formal σ only).
    fn covariances<'py>(
        &self,
        py: Python<'py>,
    ) -> Vec<(String, Vec<String>, Bound<'py, PyArray2<f64>>)> {
        self.covariances
            .iter()
            .map(|(stage, names, cov)| {
                let n = names.len();
                let a = Array2::from_shape_vec((n, n), cov.clone()).expect("n × n");
                (stage.clone(), names.clone(), a.into_pyarray(py))
            })
            .collect()
    }
}

/// The calibration options as JSON, `[{name, flag, default, help}, …]` in the order of
/// `navcal calibrate --help`: what the Python signatures are built from and checked against.
#[pyfunction]
fn calibration_options() -> String {
    serde_json::to_string(&CalibrationRequest::options()).expect("options serialise")
}

/// The extraction options as JSON, `[{name, flag, default, help}, …]` in the order of
/// `navcal extract --help`: what `navcal.extract`'s signature is built from.
#[pyfunction]
fn extract_options() -> String {
    let docs = navcal_images::extract::ExtractRequest::docs();
    serde_json::to_string(&docs).expect("options serialise")
}

/// The identification options as JSON, `[{name, flag, default, help}, …]` in the order of
/// `navcal identify --help`: what `navcal.identify`'s signature is built from.
#[pyfunction]
fn identify_options() -> String {
    let docs = navcal_images::identify::IdentifyRequest::docs();
    serde_json::to_string(&docs).expect("options serialise")
}

/// Runs one calibration (the flags of `navcal calibrate`, docs/spec.md §9) and returns it,
/// or raises `NotConverged` carrying it when a stage stopped at its iteration cap. `options`
/// is the JSON object of the calibration options, keyed as `calibration_options()` lists
/// them (the request's one schema; an omitted key takes the flag's default).
#[pyfunction]
#[pyo3(signature = (*, obs_path=None, obs_columns=None, origin, camera_path=None,
    camera_json=None, from_path=None, options, skip_bad_rows=false, spill=true,
    allow_unconverged=false))]
#[allow(clippy::too_many_arguments)]
fn calibrate(
    py: Python<'_>,
    obs_path: Option<PathBuf>,
    obs_columns: Option<Bound<'_, PyDict>>,
    origin: String,
    camera_path: Option<PathBuf>,
    camera_json: Option<String>,
    from_path: Option<PathBuf>,
    options: &str,
    skip_bad_rows: bool,
    spill: bool,
    allow_unconverged: bool,
) -> PyResult<CalibrationCore> {
    let request = CalibrationRequest::from_json(options).map_err(|e| pipeline_error(&e, None))?;
    let attitude_sigma_arcsec = request.attitude_sigma_arcsec;
    request.checked().map_err(|e| pipeline_error(&e, None))?;
    let camera = read_camera(camera_path, camera_json.as_deref())?;
    let from = match &from_path {
        Some(p) => Some((
            p.as_path(),
            Calibration::read(p).map_err(|e| file_error(&e))?,
        )),
        None => None,
    };
    let (rows, input) = read_observations(
        obs_path,
        obs_columns.as_ref(),
        &origin,
        &camera,
        attitude_sigma_arcsec.is_some(),
        skip_bad_rows,
        spill,
    )?;
    let from = from.as_ref().map(|(p, c)| (*p, c));
    // The solve holds no Python object: other Python threads run meanwhile.
    let result = py.detach(|| match rows {
        Rows::File(f) => navcal_pipeline::request::run(&request, &camera, from, *f, input),
        Rows::Memory(obs) => {
            navcal_pipeline::request::run(&request, &camera, from, SliceSource::new(&obs), input)
        }
    });
    let (calib, run) = result.map_err(|e| pipeline_error(&e, Some(&origin)))?;
    finish_core(py, calib, &run, allow_unconverged)
}

/// The calibration of a run, or `NotConverged` carrying it when a stage stopped at its
/// iteration cap (unless `allow_unconverged`).
pub(crate) fn finish_core(
    py: Python<'_>,
    calib: Calibration,
    run: &CalibrationRun,
    allow_unconverged: bool,
) -> PyResult<CalibrationCore> {
    let verdict = calib
        .verdict
        .clone()
        .expect("to_calibration gives a verdict");
    let core = CalibrationCore {
        calib,
        covariances: covariances(run),
    };
    if verdict.status != "converged" && !allow_unconverged {
        let message = format!(
            "{} (allow_unconverged=True returns the calibration anyway)",
            verdict.message.unwrap_or_default()
        );
        return Err(errors::not_converged(py, message, core)?);
    }
    Ok(core)
}

#[pymodule]
fn _navcal(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<CalibrationCore>()?;
    m.add_class::<accumulator::Accumulator>()?;
    m.add_class::<distributed::Job>()?;
    m.add_function(wrap_pyfunction!(distributed::merge_parts, m)?)?;
    m.add_function(wrap_pyfunction!(camera_dict_to_toml, m)?)?;
    m.add_function(wrap_pyfunction!(distributed::calibrate_distributed, m)?)?;

    m.add_function(wrap_pyfunction!(calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(calibration_options, m)?)?;
    m.add_function(wrap_pyfunction!(extract_options, m)?)?;
    m.add_function(wrap_pyfunction!(identify_options, m)?)?;
    // The images front end (docs/spec.md §14).
    m.add_function(wrap_pyfunction!(images::list_images, m)?)?;
    m.add_function(wrap_pyfunction!(images::extract_images, m)?)?;
    m.add_function(wrap_pyfunction!(images::identify_stars, m)?)?;
    // Exchange formats (docs/interop.md).
    m.add_function(wrap_pyfunction!(interop::export_calibration, m)?)?;
    m.add_function(wrap_pyfunction!(interop::import_solution, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
