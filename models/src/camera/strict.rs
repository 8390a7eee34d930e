//! The strict physical model (SPEC §3.2, the paper's eqs. 3-5 as resolved by the spec).
//! SKELETON: the implementation is being written; struct and constructor are fixed.

use serde::{Deserialize, Serialize};

use crate::frames::Detector;

/// Strict camera. Fields in file units (angles in degrees), as SPEC §9's camera file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StrictCamera {
    pub detector: Detector,
    pub focal_mm: f64,
    pub x0_px: f64,
    pub y0_px: f64,
    pub phi_deg: f64,
    pub omega_deg: f64,
    pub kappa_deg: f64,
    pub scale: f64,
    pub k1: f64,
    pub p1: f64,
    pub p2: f64,
}
