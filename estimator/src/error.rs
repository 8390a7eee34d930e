//! Errors of the estimation framework. Invalid input is an `Err`; numerical trouble inside
//! a solve is reported as a [`crate::summary::Termination`] value carrying diagnostics, and
//! only becomes an error where a caller asks for a hard solution (`NormalEquations::solve`).

use thiserror::Error;

use crate::diagnostics::Diagnostics;

/// Boxed error from an observation source (file I/O, parse errors, ...), kept as a chain.
pub type SourceError = Box<dyn std::error::Error + Send + Sync + 'static>;

#[derive(Debug, Error)]
pub enum EstimationError {
    #[error("invalid input: {0}")]
    InvalidInput(String),

    #[error("observation source failed")]
    Source(#[source] SourceError),

    #[error("evaluation of observation {index} failed: {reason}")]
    Evaluation { index: u64, reason: String },

    #[error("too few observations: {rows} residual rows for {params} free parameters")]
    TooFewObservations { rows: u64, params: usize },

    #[error("{0}")]
    Singular(Box<SingularNormals>),
}

/// The normal matrix is not (numerically) positive definite. Carries the diagnostics that
/// explain why: condition number and the parameters that are correlated.
#[derive(Debug, Clone)]
pub struct SingularNormals {
    pub diagnostics: Diagnostics,
}

impl std::fmt::Display for SingularNormals {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "normal matrix is singular or not positive definite (scaled condition number {:.3e})",
            self.diagnostics.scaled_condition_number
        )?;
        if let Some(null) = &self.diagnostics.null_space {
            write!(f, "; near-null direction involves {}", null)?;
        }
        let pairs: Vec<String> = self
            .diagnostics
            .top_correlations
            .iter()
            .take(3)
            .map(|c| format!("{}~{} ({:+.6})", c.a, c.b, c.correlation))
            .collect();
        if !pairs.is_empty() {
            write!(f, "; most correlated: {}", pairs.join(", "))?;
        }
        Ok(())
    }
}
