//! `navcal track` (docs/spec.md §15 "Tracking"): the calibration followed image batch by
//! image batch as an on-board filter would, with the estimator's
//! [`ForgettingTracker`] (recursive Gauss-Newton, exponential forgetting). Each batch of
//! consecutive images is linearised at the current estimate through the same calibration
//! problem as `calibrate` (its weights, its per-image attitude term, its dependences), and
//! one step is taken; the state between batches is the tracker's n × n information.
//!
//! The rows come from any [`ObservationSource`] (a CSV, Arrow or Parquet file read as it
//! comes, or a slice): the tracker holds one batch of rows at a time besides its n × n
//! information ([`TrackSummary::held_rows_max`]), so its memory does not grow with the file.

use navcal_estimator::{
    EstimationError, ForgettingTracker, Linearization, Mask, ObservationSource, SliceSource,
    StreamingLinearization,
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

/// What a streamed track saw, besides the points it handed out.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackSummary {
    /// The tracked parameters' display units (names), in the order of the points' values.
    pub units: Vec<DisplayUnit>,
    pub rows: u64,
    pub batches: u64,
    /// The most rows the tracker held at once (one batch): the memory it needs besides its
    /// n × n information and the source's own buffer.
    pub held_rows_max: usize,
}

/// What a batch goes to: its first row's index in the stream, its rows, its images.
type OnBatch<'a> = dyn FnMut(u64, &[Observation], usize) -> Result<(), PipelineError> + 'a;

/// Cuts a stream of rows (rows of an image together) into batches of `images` consecutive
/// images, holding one batch at a time.
struct ImageBatcher {
    images: usize,
    pending: Vec<Observation>,
    pending_images: usize,
    /// Row index (0-based over the stream) of the first pending row.
    first: u64,
    rows: u64,
    held_max: usize,
}

impl ImageBatcher {
    fn new(images: usize) -> Self {
        Self {
            images,
            pending: Vec::new(),
            pending_images: 0,
            first: 0,
            rows: 0,
            held_max: 0,
        }
    }

    /// Takes `chunk`, handing each completed batch (its first row's index, rows, images)
    /// to `on_batch` before the row that starts the next one is kept.
    fn push(
        &mut self,
        chunk: &[Observation],
        on_batch: &mut OnBatch<'_>,
    ) -> Result<(), PipelineError> {
        for o in chunk {
            let new_image = self.pending.last().is_none_or(|p| p.image != o.image);
            if new_image {
                if self.pending_images == self.images {
                    self.flush(on_batch)?;
                }
                // An image seen earlier in the batch: its rows are not together, so the
                // per-image attitude term would see two images (docs/spec.md §11.1).
                if self.pending.iter().any(|p| p.image == o.image) {
                    return Err(PipelineError::Config(format!(
                        "line {}: image {} reappears after rows of other images; tracking needs the rows of each image together (sort the file by image)",
                        o.line, o.image
                    )));
                }
                self.pending_images += 1;
            }
            self.pending.push(*o);
            self.held_max = self.held_max.max(self.pending.len());
        }
        Ok(())
    }

    fn flush(&mut self, on_batch: &mut OnBatch<'_>) -> Result<(), PipelineError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        on_batch(self.first, &self.pending, self.pending_images)?;
        self.first += self.pending.len() as u64;
        self.rows += self.pending.len() as u64;
        self.pending.clear();
        self.pending_images = 0;
        Ok(())
    }
}

/// Tracks the `cfg.free` parameters of `camera0` mounted at `mounting0` over `obs` (rows of
/// one image together, images in time order), from `dependence`-free constants. Returns
/// the tracked parameters' display units (names) and hands each batch's point to `visit`.
/// The in-memory form of [`track_source`].
pub fn track(
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    obs: &[Observation],
    cfg: &TrackConfig,
    visit: &mut dyn FnMut(&TrackPoint) -> Result<(), PipelineError>,
) -> Result<Vec<DisplayUnit>, PipelineError> {
    let mut source = SliceSource::new(obs);
    track_source(mounting0, camera0, &mut source, cfg, visit).map(|s| s.units)
}

/// [`track`] over a stream: one pass over `source`, a batch of `cfg.batch_images`
/// consecutive images at a time. An error of the source (a file's, naming its line) ends
/// the track with that error, after the points of the batches before it.
pub fn track_source(
    mounting0: &Mounting,
    camera0: &dyn CameraModel,
    source: &mut dyn ObservationSource<Observation>,
    cfg: &TrackConfig,
    visit: &mut dyn FnMut(&TrackPoint) -> Result<(), PipelineError>,
) -> Result<TrackSummary, PipelineError> {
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
    let mut step = |first: u64, batch: &[Observation], images: usize| {
        let mut lin =
            StreamingLinearization::new(&problem, SliceSource::new(batch)).starting_at(first);
        if let Some(l) = &local {
            lin = lin.with_local(l);
        }
        let normals = lin.normals(tracker.x(), &free).map_err(|e| match e {
            EstimationError::Evaluation { index, reason } => PipelineError::Unevaluable {
                // The file's line when the row has one, else its index in the stream.
                line: batch.get((index - first) as usize).map_or(index, |o| {
                    if o.line > 0 {
                        o.line
                    } else {
                        index
                    }
                }),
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
        visit(&point)
    };
    let mut batcher = ImageBatcher::new(cfg.batch_images);
    // The source's callback speaks `EstimationError`; the tracker's own error waits here
    // and replaces the marker it returns.
    let mut failed: Option<PipelineError> = None;
    let passed = source.pass(&mut |chunk| {
        batcher.push(chunk, &mut step).map_err(|e| {
            failed = Some(e);
            EstimationError::InvalidInput("tracking stopped".into())
        })
    });
    if let Some(e) = failed {
        return Err(e);
    }
    passed?;
    batcher.flush(&mut step)?;
    Ok(TrackSummary {
        units,
        rows: batcher.rows,
        batches: tracker.batches(),
        held_rows_max: batcher.held_max,
    })
}
