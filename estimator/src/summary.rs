//! The outcome of a solve as a value, as Ceres's `Solver::Summary`: how it terminated and
//! why, the iterate history and the diagnostics at the solution.

use serde::{Deserialize, Serialize};

use crate::diagnostics::Diagnostics;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Termination {
    /// The stopping rule held.
    Converged { reason: String },
    /// The iteration cap was reached before the stopping rule held.
    IterationCap { iterations: usize },
    /// The solve could not continue (singular normals, cost not finite, ...).
    Failed { reason: String },
}

impl Termination {
    pub fn is_converged(&self) -> bool {
        matches!(self, Termination::Converged { .. })
    }

    pub fn is_failed(&self) -> bool {
        matches!(self, Termination::Failed { .. })
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Termination::Converged { reason } => write!(f, "converged ({reason})"),
            Termination::IterationCap { iterations } => {
                write!(f, "stopped at the iteration cap ({iterations})")
            }
            Termination::Failed { reason } => write!(f, "failed: {reason}"),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    pub iteration: usize,
    /// Σ w r² at the iterate before the step.
    pub cost: f64,
    /// Scaled step norm max_i |Δ_i| / scale_i.
    pub step: f64,
    /// LM damping in force (0 for Gauss-Newton).
    pub damping: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveSummary {
    pub solver: String,
    pub termination: Termination,
    pub iterations: usize,
    /// Passes over the observations.
    pub passes: usize,
    /// Full parameter vector at the end.
    pub x: Vec<f64>,
    /// Names of the parameters that were free.
    pub free: Vec<String>,
    pub initial_cost: f64,
    pub final_cost: f64,
    /// sqrt(final_cost / rows).
    pub rms: f64,
    pub observations: u64,
    pub rows: u64,
    pub history: Vec<IterationRecord>,
    /// Diagnostics of the normal matrix at the end (absent when no pass succeeded).
    pub diagnostics: Option<Diagnostics>,
    /// Observations a robust loss flagged at the end, as (label, weight).
    #[serde(default)]
    pub flagged: Vec<(u64, f64)>,
    /// Observations a robust loss excluded because they could not be evaluated, by label.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub excluded: Vec<u64>,
}
