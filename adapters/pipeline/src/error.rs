//! The errors of a calibration run (docs/spec.md §10 maps them to exit statuses): invalid
//! options, a failed stage with its advice, a row the models cannot evaluate, bad rows and
//! bad files given as text.

use navcal_estimator::EstimationError;

/// Errors of a calibration run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{0}")]
    Config(String),
    #[error(transparent)]
    Estimation(#[from] EstimationError),
    #[error("{stage} solve failed: {reason}{advice}")]
    SolveFailed {
        stage: String,
        reason: String,
        /// What to try, from the stage's diagnostics (starts with "; " when not empty).
        advice: String,
    },
    #[error("line {line}: {reason}: the row cannot be evaluated at the current angles (a misidentified star far from its true position?); rerun with `--robust cauchy` to exclude such rows, or remove the line")]
    Unevaluable { line: u64, reason: String },
    #[error(transparent)]
    Model(#[from] navcal_models::ModelError),
    /// Data given as values is not what it must be (an image's rows folded into two parts
    /// under the attitude term, a saved accumulator whose normals do not fit its free set).
    #[error("{0}")]
    Input(String),
    /// A file the job was given as text (its camera file, an earlier calibration) is bad.
    /// (Boxed: a file error is large, and every pipeline result carries the variant.)
    #[error(transparent)]
    File(Box<navcal_io::error::FileError>),
    #[error("line {line}: {reason}")]
    RowSigma { line: u64, reason: String },
    /// A row lacks the `t` or `temp_c` a parameter's dependence needs (docs/spec.md §15).
    #[error("line {line}: {reason}")]
    RowConditions { line: u64, reason: String },
}

impl From<navcal_io::error::FileError> for PipelineError {
    fn from(e: navcal_io::error::FileError) -> Self {
        Self::File(Box::new(e))
    }
}
