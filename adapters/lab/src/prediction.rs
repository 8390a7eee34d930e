//! The predicted accuracy curves: the Cramér-Rao bound and the unit-weight (sandwich)
//! prediction of `navcal_sim::crb` per number of images, shared by the paper report and the
//! Monte Carlo study.

use navcal_models::camera::CameraModel;
use navcal_models::frames::Mounting;
use navcal_models::Observation;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::judge::first_images;
use navcal_sim::crb::{accuracy_bound, AccuracyBound, BoundStats, NoiseModel};
use navcal_sim::evaluate::AccuracyPoint;

/// The predicted (bound / sandwich) curve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredictionPoint {
    pub images: usize,
    pub bound: Option<BoundStats>,
    pub unit_weight: Option<BoundStats>,
}

/// The bound and the unit-weight prediction for the first `n` images of `obs`, for each `n`
/// of `counts` (`draws` parameter draws at the full count, a quarter of them elsewhere;
/// `full` reuses a bound already computed at its count). Too few stars for the
/// coefficients leaves a gap (`None`), as in the runs' curves.
#[allow(clippy::too_many_arguments)]
pub fn prediction_curve(
    obs: &[Observation],
    truth: &dyn CameraModel,
    mounting: &Mounting,
    noise: &NoiseModel,
    degree: u32,
    counts: &[usize],
    draws: usize,
    full: Option<(usize, &AccuracyBound)>,
) -> Vec<PredictionPoint> {
    let all = counts.iter().copied().max().unwrap_or(0);
    counts
        .par_iter()
        .map(|&n| {
            let b = match full {
                Some((m, b)) if m == n => Some(b.clone()),
                _ => {
                    let d = if n == all { draws } else { draws / 4 };
                    accuracy_bound(first_images(obs, n), truth, mounting, noise, degree, d).ok()
                }
            };
            PredictionPoint {
                images: n,
                bound: b.as_ref().map(|b| b.bound.stats),
                unit_weight: b.as_ref().map(|b| b.unit_weight.stats),
            }
        })
        .collect()
}

pub(crate) fn point_from_bound(n: usize, b: &BoundStats) -> AccuracyPoint {
    AccuracyPoint {
        images: n,
        map_max_arcsec: b.expected_max_arcsec,
        // The Monte Carlo curves are means over seeds, so the prediction is E[RMS].
        map_rms_arcsec: b.expected_rms_arcsec,
        map_mean_arcsec: b.expected_mean_arcsec,
        check_mean_arcsec: f64::NAN,
        check_rms_arcsec: f64::NAN,
        check_max_arcsec: f64::NAN,
    }
}
