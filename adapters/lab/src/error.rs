//! The error of every experiment (`run`, `experiment paper`, the images and thermal
//! experiments, studies). Its own module because the experiments and the images driver they
//! share both return it: defined beside either, the two would import each other.

use navcal_pipeline::PipelineError;

use crate::judge::EvaluationError;

/// Errors of an experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("simulation failed")]
    Simulation(#[from] navcal_sim::simulate::SimError),
    #[error("calibration `{id}` failed")]
    Calibration {
        id: String,
        #[source]
        source: PipelineError,
    },
    #[error("evaluation failed: {0}")]
    Evaluation(String),
    #[error("config {path}: {message}")]
    Config { path: String, message: String },
    #[error("accuracy bound failed")]
    Bound(#[from] navcal_sim::crb::CrbError),
    #[error("images: {0}")]
    Images(String),
}

impl From<EvaluationError> for ExperimentError {
    fn from(e: EvaluationError) -> Self {
        Self::Evaluation(e.0)
    }
}
