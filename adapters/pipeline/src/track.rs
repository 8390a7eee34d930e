//! `navcal track` (docs/spec.md §15 "Tracking"): the calibration followed image batch by
//! image batch as an on-board filter would, with the estimator's
//! [`ForgettingTracker`] (recursive Gauss-Newton, exponential forgetting). Each batch of
//! consecutive images is linearised at the current estimate through the same calibration
//! problem as `calibrate` (its weights, its per-image attitude term, its dependences), and
//! one step is taken; the state between batches is the tracker's n × n information.

use navcal_estimator::{
    EstimationError, ForgettingTracker, Linearization, Mask, SliceSource, StreamingLinearization,
};
use navcal_models::camera::{CameraModel, DisplayUnit};
use navcal_models::frames::Mounting;
use navcal_models::problems::{AttitudeNuisance, CalibrationProblem, Whitening};
use navcal_models::Observation;

use crate::{residuals, CalibrateConfig, PipelineError};

/// How to track.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackConfig {
    /// Forgetting factor per batch, in (0, 1] (memory ≈ 1/(1 − λ) batches).
    pub lambda: f64,
    /// Consecutive images per batch (one update each).
    pub batch_images: usize,
    /// Selectors of the tracked parameters (groups or names, as `--free`).
    pub free: Vec<String>,
    pub centroid_sigma_px: Option<f64>,
    pub attitude_sigma_arcsec: Option<f64>,
    /// Prior σ of each tracked parameter at the start, in units of its scale.
    pub prior_scales: f64,
}

impl Default for TrackConfig {
    fn default() -> Self {
        Self {
            lambda: 0.98,
            batch_images: 10,
            free: vec!["external".into()],
            centroid_sigma_px: Some(0.3),
            attitude_sigma_arcsec: Some(3.0),
            prior_scales: 1e3,
        }
    }
}

/// The estimate after one batch, in display units (degrees for angles, as the files).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackPoint {
    /// Mean `t` of the batch's rows (s), or of their image ids when the rows have no `t`.
    pub t: f64,
    pub images: u64,
    pub values: Vec<f64>,
    pub sigmas: Vec<f64>,
}

/// Tracks the `cfg.free` parameters of `camera0` mounted at `mounting0` over `obs` (rows of
/// one image together, images in time order), from `dependence`-free constants. Returns
/// the tracked parameters' display units (names) and hands each batch's point to `visit`.
pub fn track(
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    obs: &[Observation],
    cfg: &TrackConfig,
    visit: &mut dyn FnMut(&TrackPoint) -> Result<(), PipelineError>,
) -> Result<Vec<DisplayUnit>, PipelineError> {
    if cfg.batch_images == 0 {
        return Err(PipelineError::Config("--batch-images must be >= 1".into()));
    }
    if !(cfg.prior_scales.is_finite() && cfg.prior_scales > 0.0) {
        return Err(PipelineError::Config(format!(
            "the prior must be > 0 scales, got {}",
            cfg.prior_scales
        )));
    }
    let weights = CalibrateConfig {
        centroid_sigma_px: cfg.centroid_sigma_px,
        attitude_sigma_arcsec: cfg.attitude_sigma_arcsec,
        ..CalibrateConfig::paper()
    };
    let sigma_t = residuals::tangent_sigma(&weights, camera0.focal_px());
    let problem = CalibrationProblem::whitened(camera0, Whitening::constant(sigma_t));
    let local = match cfg.attitude_sigma_arcsec {
        Some(s) if s.is_finite() && s > 0.0 => Some(AttitudeNuisance::for_problem(s, &problem)),
        Some(s) => {
            return Err(PipelineError::Config(format!(
                "--attitude-sigma-arcsec must be > 0, got {s}"
            )))
        }
        None => None,
    };
    let params = problem.parameters_owned();
    let mask = Mask::from_selectors(&params, &cfg.free)
        .map_err(|e| PipelineError::Config(format!("--free: {e}")))?;
    let free: Vec<usize> = (0..params.len()).filter(|&i| mask.is_free(i)).collect();
    if free.is_empty() {
        return Err(PipelineError::Config("--free selects no parameter".into()));
    }
    let free_params: Vec<_> = free.iter().map(|&i| params[i].clone()).collect();
    let units: Vec<DisplayUnit> = free
        .iter()
        .map(|&i| problem.display_units()[i].clone())
        .collect();
    let prior: Vec<f64> = free_params
        .iter()
        .map(|p| 1.0 / (cfg.prior_scales * p.scale).powi(2))
        .collect();
    let x0 = CalibrationProblem::start(mounting0, camera0);
    let mut tracker = ForgettingTracker::new(x0, free.clone(), &prior, cfg.lambda)?;
    let mut start = 0;
    while start < obs.len() {
        // The next `batch_images` images (rows of an image are together).
        let mut end = start;
        let mut images = 0;
        while end < obs.len() {
            if end == start || obs[end].image != obs[end - 1].image {
                if images == cfg.batch_images {
                    break;
                }
                images += 1;
            }
            end += 1;
        }
        let batch = &obs[start..end];
        let mut lin = StreamingLinearization::new(&problem, SliceSource::new(batch))
            .starting_at(start as u64);
        if let Some(l) = &local {
            lin = lin.with_local(l);
        }
        let normals = lin.normals(tracker.x(), &free).map_err(|e| match e {
            EstimationError::Evaluation { index, reason } => PipelineError::Unevaluable {
                line: index,
                reason,
            },
            other => other.into(),
        })?;
        tracker.update(&normals, &free_params)?;
        let sigmas = tracker.sigma(&free_params)?;
        let ts: Vec<f64> = batch.iter().filter_map(|o| o.t).collect();
        let t = if ts.len() == batch.len() {
            ts.iter().sum::<f64>() / ts.len() as f64
        } else {
            batch.iter().map(|o| o.image as f64).sum::<f64>() / batch.len() as f64
        };
        let point = TrackPoint {
            t,
            images: images as u64,
            values: free
                .iter()
                .zip(&units)
                .map(|(&i, u)| u.show(tracker.x()[i]))
                .collect(),
            sigmas: sigmas.iter().zip(&units).map(|(s, u)| u.show(*s)).collect(),
        };
        visit(&point)?;
        start = end;
    }
    Ok(units)
}
