//! Statistical studies (`navcal study`): the Monte Carlo of the paper's E2
//! setup (docs/spec.md §7) comparing navcal's attitude-aware weighting with the paper's unit
//! weights against the Cramér-Rao bound and the unit-weight prediction of [`navcal_sim::crb`],
//! with the accuracy-versus-images curves of docs/spec.md §6; and the robust-estimation study
//! (misidentified stars, docs/spec.md §9 `--robust`).
//!
//! Both studies vary only `scenario.seed` (the catalog is fixed), run the same
//! [`calibrate`] the command line runs, and judge by the focal-plane map of docs/spec.md §6, so the
//! numbers are what a user would get.

use navcal_estimator::{GaussNewton, RobustLoss, SliceSource};
use navcal_models::Observation;
use serde::{Deserialize, Serialize};

use crate::plots::PlotError;
use navcal_pipeline::{calibrate, starting_camera, CalibrateConfig, ModelChoice, PipelineError};
use navcal_sim::crb::CrbError;
use navcal_sim::evaluate::{check_stars, focal_plane_map, CheckStats, MapStats};
use navcal_sim::simulate::{SimError, Simulation};

mod mc;
mod robust;

pub use mc::*;
pub use robust::*;

/// Errors of a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("study: {0}")]
    Config(String),
    #[error("simulation (seed {seed}) failed")]
    Simulation {
        seed: u64,
        #[source]
        source: SimError,
    },
    #[error("calibration `{what}` (seed {seed}) failed")]
    Calibration {
        what: String,
        seed: u64,
        #[source]
        source: PipelineError,
    },
    #[error("evaluation failed: {0}")]
    Evaluation(String),
    #[error("bound")]
    Bound(#[from] CrbError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error("writing {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// The two estimators compared.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// The paper: unit weights.
    Unit,
    /// navcal: centroid σ and a per-image attitude rotation with a prior, eliminated.
    AttitudeAware {
        centroid_sigma_px: f64,
        attitude_sigma_arcsec: f64,
    },
}

impl Weighting {
    fn config(&self, degree: u32, robust: RobustLoss) -> CalibrateConfig {
        let (c, a) = match *self {
            Weighting::Unit => (None, None),
            Weighting::AttitudeAware {
                centroid_sigma_px,
                attitude_sigma_arcsec,
            } => (Some(centroid_sigma_px), Some(attitude_sigma_arcsec)),
        };
        CalibrateConfig {
            scheme: navcal_models::schemes::stepwise(1),
            model: ModelChoice::polynomial(degree),
            solver: Box::new(GaussNewton::default()),
            centroid_sigma_px: c,
            centroid_sigma_from_file: false,
            attitude_sigma_arcsec: a,
            robust,
            screen: false,
            dependence: Default::default(),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Weighting::Unit => "unit weights (paper)",
            Weighting::AttitudeAware { .. } => "attitude-aware (navcal)",
        }
    }
}

/// E2 (docs/spec.md §7): stepwise from the ground values, evaluated by the focal-plane map and
/// the check stars.
fn run_e2(
    sim: &Simulation,
    obs: &[Observation],
    check: &[Observation],
    cfg: &CalibrateConfig,
) -> Result<(MapStats, CheckStats, navcal_pipeline::CalibrationRun), PipelineError> {
    let ground = &sim.truth.ground;
    let camera0 = starting_camera(ground.model().as_ref(), cfg.model)?;
    let run = calibrate(
        &ground.mounting(),
        camera0.as_ref(),
        SliceSource::new(obs),
        cfg,
    )?;
    let map = focal_plane_map(
        run.internal.as_ref(),
        &run.mounting,
        &sim.truth.true_camera,
        &sim.truth.true_mounting(),
        ground.ifov_rad(),
        8,
    )
    .map_err(|e| PipelineError::Config(format!("focal-plane map: {e}")))?;
    let chk = check_stars(run.internal.as_ref(), &run.mounting, check)
        .map_err(|e| PipelineError::Config(format!("check stars: {e}")))?;
    Ok((map.stats, chk, run))
}

/// Silence for callers that do not report progress.
pub fn no_progress(_: &str) {}
