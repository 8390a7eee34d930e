//! Errors as Python exceptions: the classes are defined in Python (`navcal/_errors.py`, so
//! they carry attributes and docstrings), raised here with the messages the CLI prints
//! (file, line, column).

use pyo3::prelude::*;

use navcal_estimator::EstimationError;
use navcal_io::error::FileError;
use navcal_pipeline::PipelineError;

/// An exception of class `navcal._errors.<kind>` with `message`.
pub(crate) fn raise(kind: &str, message: String) -> PyErr {
    Python::attach(|py| {
        let made = py
            .import("navcal._errors")
            .and_then(|m| m.getattr(kind))
            .and_then(|cls| cls.call1((message.clone(),)));
        match made {
            Ok(e) => PyErr::from_value(e),
            Err(e) => e,
        }
    })
}

/// A bad input file (or bad columns): `InputError`, the message naming file, line, column.
pub(crate) fn file_error(e: &FileError) -> PyErr {
    raise("InputError", e.to_string())
}

/// A pipeline error by its kind; `origin` (the observations) prefixes what happened while
/// calibrating, as `navcal calibrate` does.
pub(crate) fn pipeline_error(e: &PipelineError, origin: Option<&str>) -> PyErr {
    let context = |m: String| match origin {
        Some(o) => format!("calibrating from {o}: {m}"),
        None => m,
    };
    match e {
        PipelineError::Config(_) | PipelineError::Model(_) => raise("ConfigError", e.to_string()),
        PipelineError::File(_) | PipelineError::Input(_) => raise("InputError", e.to_string()),
        // A row without the `t`/`temp_c` its dependence needs, or without a usable σ, is
        // bad data, not a failed solve.
        PipelineError::RowConditions { .. } | PipelineError::RowSigma { .. } => {
            raise("InputError", context(e.to_string()))
        }
        PipelineError::Estimation(EstimationError::Source(inner)) => {
            let kind = if inner.downcast_ref::<FileError>().is_some() {
                "InputError"
            } else {
                "NavcalError"
            };
            raise(kind, context(e.to_string()))
        }
        _ => raise("SolveError", context(e.to_string())),
    }
}

/// `NotConverged(message, calibration)`: the verdict's message and the unconverged result.
pub(crate) fn not_converged<T: pyo3::PyClass + Into<pyo3::PyClassInitializer<T>>>(
    py: Python<'_>,
    message: String,
    core: T,
) -> PyResult<PyErr> {
    let cls = py.import("navcal._errors")?.getattr("NotConverged")?;
    let core = Py::new(py, core)?;
    Ok(PyErr::from_value(cls.call1((message, core))?))
}
