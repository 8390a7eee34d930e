//! What a comparison produced: per-run records of every stage, per-combination summaries
//! and the report, serialised to JSON with non-finite numbers kept (`navcal_io::nonfinite`).

use navcal_estimator::Correlation;
use navcal_sim::evaluate::{CheckStats, MapStats};
use navcal_sim::scenario::Scenario;
use serde::{Deserialize, Serialize};

use super::Combination;
use crate::stats::max_nan;

/// One stage of one run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageRecord {
    pub name: String,
    /// Termination as text (`converged (...)`, `stopped at the iteration cap`, `failed: ...`).
    pub termination: String,
    pub converged: bool,
    pub failed: bool,
    pub iterations: usize,
    /// λmax/λmin of the Jacobi-scaled normal matrix at the end of the stage.
    pub scaled_condition: f64,
    /// The largest correlations of the stage (at most 10).
    pub top_correlations: Vec<Correlation>,
    /// Correlations of the configured pairs that this stage freed together.
    pub pairs: Vec<Correlation>,
    /// The same three at the point the stage started from (the ground values for the
    /// first stage): what the solver's first step sees.
    pub start_scaled_condition: f64,
    pub start_top_correlations: Vec<Correlation>,
    pub start_pairs: Vec<Correlation>,
}

/// A parameter's estimate and formal σ in one run (internal units; angles rad).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrackedValue {
    pub name: String,
    /// Unit of `value` and `formal_sd` (the problem's internal unit).
    pub unit: String,
    pub value: f64,
    /// Formal σ from the last stage that freed it (`None` when never free).
    pub formal_sd: Option<f64>,
}

/// Outcome of one combination on one Monte Carlo run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRecord {
    pub run: usize,
    pub seed: u64,
    /// `None` when the run produced a calibration; else why not.
    pub failure: Option<String>,
    pub stages: Vec<StageRecord>,
    pub tracked: Vec<TrackedValue>,
    /// Estimated minus true pitch, roll, yaw, arcsec.
    pub external_error_arcsec: Option<[f64; 3]>,
    /// The mounting error as one small rotation in the camera frame, arcsec: its tilt
    /// (|component across the boresight|, which moves the field) and its twist (component
    /// about the boresight, which the narrow field barely sees).
    pub mounting_tilt_twist_arcsec: Option<[f64; 2]>,
    /// The numbers above and below come from where a failed solve stopped.
    pub from_failed_endpoint: bool,
    pub map: Option<MapStats>,
    pub check: Option<CheckStats>,
    /// Calibration (solve) wall time.
    pub seconds: f64,
}

impl RunRecord {
    pub fn converged(&self) -> bool {
        self.failure.is_none() && self.stages.iter().all(|s| s.converged)
    }

    /// Largest scaled condition number over the stages (at their ends).
    pub fn max_scaled_condition(&self) -> f64 {
        max_nan(self.stages.iter().map(|s| s.scaled_condition))
    }
}

/// Formal σ against Monte Carlo scatter of one parameter of one combination.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Scatter {
    pub name: String,
    /// Unit of the three numbers below (`arcsec` for the external angles).
    pub unit: String,
    /// Mean over the runs of the formal σ.
    pub formal_sd: f64,
    /// Sample standard deviation of the estimates over the runs.
    pub monte_carlo_sd: f64,
    /// Mean estimate minus the truth, where the truth is a parameter of the true model.
    pub mean_error: Option<f64>,
}

/// A combination with its runs and their summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CombinationResult {
    pub combination: Combination,
    pub runs: Vec<RunRecord>,
    pub succeeded: usize,
    pub converged: usize,
    pub stages: Vec<StageSummary>,
    /// Median over runs of the largest stage condition number at the stages' ends.
    pub max_scaled_condition: f64,
    /// The same at the stages' starting points.
    pub max_start_scaled_condition: f64,
    /// Configured pairs some stage freed together: mean correlations over runs.
    pub pairs: Vec<PairSummary>,
    /// Largest correlations of the worst-conditioned stage (at its end), with its name.
    pub top_correlations: (String, Vec<Correlation>),
    /// Largest correlations of the worst-conditioned stage at its starting point.
    pub start_top_correlations: (String, Vec<Correlation>),
    pub scatter: Vec<Scatter>,
    /// Mean over runs of (estimate − truth), arcsec.
    pub external_error_arcsec: Option<[f64; 3]>,
    /// Mean tilt and mean twist of the mounting error, arcsec.
    pub mounting_tilt_twist_arcsec: Option<[f64; 2]>,
    pub map_rms_arcsec: f64,
    pub map_max_arcsec: f64,
    pub check_mean_arcsec: f64,
    pub seconds: f64,
    /// The first failure's reason, if any run failed.
    pub failure: Option<String>,
    /// What the failed runs' end points would give if used anyway (when they moved).
    pub endpoint: Option<Endpoint>,
}

/// Means over the failed runs whose solve stopped somewhere other than its start.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Endpoint {
    pub runs: usize,
    pub external_error_arcsec: [f64; 3],
    pub mounting_tilt_twist_arcsec: [f64; 2],
    pub map_rms_arcsec: f64,
    pub map_max_arcsec: f64,
    pub check_mean_arcsec: f64,
}

/// One stage of a combination, over the runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageSummary {
    pub name: String,
    /// Mean iterations.
    pub iterations: f64,
    /// Median scaled condition number at the stage's end.
    pub scaled_condition: f64,
    /// Median scaled condition number where the stage started.
    pub start_scaled_condition: f64,
}

/// A configured pair of parameters freed together by a stage: mean correlations over runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PairSummary {
    pub a: String,
    pub b: String,
    pub stage: String,
    /// At the stage's end.
    pub correlation: f64,
    /// Where the stage started.
    pub start_correlation: f64,
}

/// A correlation matrix to draw.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Heatmap {
    pub label: String,
    pub stage: String,
    pub names: Vec<String>,
    /// Correlation matrix (row-major) where the stage started (the ground values).
    pub start: Option<Vec<f64>>,
    /// Correlation matrix at the stage's end.
    pub end: Vec<f64>,
}

/// Everything `compare` computed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CompareReport {
    pub name: String,
    pub scenario: Scenario,
    pub runs: usize,
    pub seeds: Vec<u64>,
    /// Calibration rows per run.
    pub rows_per_run: Vec<usize>,
    pub results: Vec<CombinationResult>,
    pub heatmap: Option<Heatmap>,
    pub seconds: f64,
}

impl CompareReport {
    pub fn result(&self, label: &str) -> Option<&CombinationResult> {
        self.results.iter().find(|r| r.combination.label == label)
    }
}
