//! Residual RMS in physical units. The solver reports the RMS of whitened residuals
//! (tangent-plane residuals divided by the weighting σ_t), whose number means something
//! different with unit weights (tangent units, ~1e-5) and with σ's (≈ 1 when the σ's are
//! right). This module owns the weighting σ_t and turns a stage's RMS back into pixels on the
//! detector and arcseconds on the sky, per axis.

use navcal_estimator::SolveSummary;

use crate::CalibrateConfig;

/// Arcseconds per radian.
pub const ARCSEC_PER_RAD: f64 = 180.0 * 3600.0 / std::f64::consts::PI;

/// The paper's centroid noise (px), the relative weight of an attitude prior given without a
/// centroid σ.
pub const DEFAULT_CENTROID_SIGMA_PX: f64 = 0.3;

/// Whether the run is weighted by σ's (docs/spec.md §4 "Weights").
pub fn weighted(cfg: &CalibrateConfig) -> bool {
    cfg.centroid_sigma_px.is_some()
        || cfg.centroid_sigma_from_file
        || cfg.attitude_sigma_arcsec.is_some()
}

/// σ_t, the tangent-unit σ the residuals are divided by: a centroid σ in px maps to σ/F;
/// unit weights (the paper) keep σ_t = 1. With an attitude prior but no centroid σ, the
/// paper's centroid noise sets the relative weight. With each row's own σ
/// (`--centroid-sigma-from-file`) it is the σ_t of the rows without one.
pub fn tangent_sigma(cfg: &CalibrateConfig, focal_px: f64) -> f64 {
    if weighted(cfg) {
        cfg.centroid_sigma_px.unwrap_or(DEFAULT_CENTROID_SIGMA_PX) / focal_px
    } else {
        1.0
    }
}

/// A stage's residual RMS per axis, in the units a person checks it in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResidualRms {
    /// On the detector, px (NaN when each row has its own σ: the whitened RMS then does
    /// not give the physical one).
    pub px: f64,
    /// On the sky, arcsec (NaN as `px`).
    pub arcsec: f64,
    /// The whitened RMS (residual / σ, 1 when the σ's are right), when σ's weight the run.
    pub whitened: Option<f64>,
}

impl ResidualRms {
    /// The RMS of a stage of a run with `cfg` from a starting camera of focal length
    /// `focal_px` (the focal length σ_t was set with). With a robust loss it is the
    /// robust-weighted RMS the solver minimised.
    pub fn of(stage: &SolveSummary, cfg: &CalibrateConfig, focal_px: f64) -> Self {
        let tangent = if cfg.centroid_sigma_from_file {
            f64::NAN
        } else {
            stage.rms * tangent_sigma(cfg, focal_px)
        };
        Self {
            px: tangent * focal_px,
            arcsec: tangent * ARCSEC_PER_RAD,
            whitened: weighted(cfg).then_some(stage.rms),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage(rms: f64) -> SolveSummary {
        let mut s: SolveSummary = serde_json::from_value(serde_json::json!({
            "solver": "gauss-newton",
            "termination": {"status": "converged", "reason": "step"},
            "iterations": 1, "passes": 1, "x": [], "free": [], "initial_cost": 0.0,
            "final_cost": 0.0, "rms": 0.0, "observations": 1, "rows": 2, "history": [],
            "diagnostics": null
        }))
        .unwrap();
        s.rms = rms;
        s
    }

    /// Unit weights: the RMS is in tangent units; 1e-5 at F = 2000 px is 0.02 px, 2.06".
    #[test]
    fn unit_weights_convert_tangent_units() {
        let cfg = CalibrateConfig::paper();
        let r = ResidualRms::of(&stage(1e-5), &cfg, 2000.0);
        assert!((r.px - 0.02).abs() < 1e-15);
        assert!((r.arcsec - 2.062_648_062_470_964).abs() < 1e-12);
        assert_eq!(r.whitened, None);
    }

    /// With σ = 0.3 px a whitened RMS of 1 is 0.3 px, whatever the focal length.
    #[test]
    fn sigmas_convert_whitened_rms() {
        let mut cfg = CalibrateConfig::paper();
        cfg.centroid_sigma_px = Some(0.3);
        let r = ResidualRms::of(&stage(1.0), &cfg, 1500.0);
        assert!((r.px - 0.3).abs() < 1e-14);
        assert!((r.arcsec - 0.3 / 1500.0 * ARCSEC_PER_RAD).abs() < 1e-12);
        assert_eq!(r.whitened, Some(1.0));
    }
}
