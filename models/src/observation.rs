//! One identified star (docs/spec.md §8): its image, the reported attitude, the centroid and the
//! catalog direction (already propagated and corrected for aberration by the reader), and the
//! centroid's own σ when the row carries one (docs/spec.md §8.1 `sigma_s, sigma_l`).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::frames::Attitude;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Image identifier; rows of one image share the attitude (and are contiguous in what a
    /// source delivers when a per-image term is estimated, docs/spec.md §11.1).
    pub image: u64,
    /// Reported ADCS attitude.
    pub attitude: Attitude,
    /// Centroid sample (column), px.
    pub s: f64,
    /// Centroid line (row), px.
    pub l: f64,
    /// Inertial unit vector of the star.
    pub star: Vector3<f64>,
    /// Line in the source file (1-based, header is line 1), 0 when not from a file.
    pub line: u64,
    /// The centroid's standard deviation per axis `[σ_s, σ_l]`, px, when the row carries
    /// one; what `--centroid-sigma-from-file` weights the row by (docs/spec.md §4 "Weights").
    #[serde(default)]
    pub centroid_sigma_px: Option<[f64; 2]>,
    /// Time of the image, s (docs/spec.md §8.1 `t`), when the row carries one: what a
    /// time or orbit-phase dependence of a parameter is evaluated at (docs/spec.md §15).
    #[serde(default)]
    pub t: Option<f64>,
    /// Temperature of the optics, °C (docs/spec.md §8.1 `temp_c`), when the row carries one:
    /// what a temperature dependence is evaluated at (docs/spec.md §15).
    #[serde(default)]
    pub temp_c: Option<f64>,
}

impl Observation {
    /// Star direction in ADCS components, `A(q) v`.
    pub fn star_adcs(&self) -> Vector3<f64> {
        self.attitude.matrix() * self.star
    }
}
