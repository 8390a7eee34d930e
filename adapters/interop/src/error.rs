//! The crate's one error type: a bad or unsupported foreign file names the file and the
//! keyword or field it lacks; a model a format cannot hold states the fit residual.

use std::io;
use std::path::PathBuf;

use navcal_io::FileError;
use navcal_models::camera::ModelError;

/// What went wrong reading, fitting or writing a foreign format.
#[derive(Debug, thiserror::Error)]
pub enum InteropError {
    /// A navcal file (calibration JSON, camera TOML, observations) could not be read or written.
    #[error(transparent)]
    File(#[from] FileError),
    /// A camera model refused its parameters or did not invert.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A foreign file that does not say what navcal needs, or says it wrongly.
    #[error("{}: {message}", path.display())]
    Input { path: PathBuf, message: String },
    /// A foreign file without a keyword navcal needs.
    #[error("{}: missing keyword `{keyword}` ({needed_for})", path.display())]
    MissingKeyword {
        path: PathBuf,
        keyword: String,
        needed_for: String,
    },
    /// The format cannot represent the calibration to the tolerance asked for.
    #[error("{format} cannot represent this calibration to {tolerance_px} px: the best fit is off by {max_px:.4} px at worst ({rms_px:.4} px RMS) over the detector; {hint}")]
    NotRepresentable {
        format: &'static str,
        max_px: f64,
        rms_px: f64,
        tolerance_px: f64,
        hint: String,
    },
    /// An output could not be written (nothing partial is left behind).
    #[error("{}", write_message(path, source))]
    Write { path: PathBuf, source: io::Error },
    /// A request that does not make sense (an option out of range).
    #[error("{0}")]
    Usage(String),
}

impl InteropError {
    pub fn input(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Input {
            path: path.into(),
            message: message.into(),
        }
    }

    pub fn missing(
        path: impl Into<PathBuf>,
        keyword: impl Into<String>,
        needed_for: impl Into<String>,
    ) -> Self {
        Self::MissingKeyword {
            path: path.into(),
            keyword: keyword.into(),
            needed_for: needed_for.into(),
        }
    }
}

/// `cannot write PATH: why`, said once: navcal-io's atomic writer already names the path.
fn write_message(path: &std::path::Path, source: &io::Error) -> String {
    let text = source.to_string();
    if text.starts_with("cannot write ") {
        text
    } else {
        format!("cannot write {}: {text}", path.display())
    }
}
