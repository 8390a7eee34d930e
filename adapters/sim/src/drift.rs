//! A camera whose calibration changes with temperature and time (docs/spec.md §15): the
//! scenario's `[drift]` table. Image `k` is taken at `t = k · image_interval_s`; the
//! optics' temperature follows the orbit, `T(t) = temp_mean_c + temp_amplitude_k ·
//! sin(2π t/P + temp_phase_deg)`; the focal length and principal point move linearly with
//! it (dF/dT in µm/K, dx0/dT and dy0/dT in px/K), and each mounting angle breathes once
//! (and optionally twice) per orbit, `A₁ cos(θ + φ₁) + A₂ cos(2θ + φ₂)`, `θ = 2π t/P`.
//!
//! The truth is written in the terms of the models' dependence
//! (`navcal_models::dependence`): `f.temp1 = dF/dT`, `x0.temp1`, `y0.temp1` about
//! `T₀ = temp_mean_c`, and `pitch.cos1 = A₁ cos φ₁`, `pitch.sin1 = −A₁ sin φ₁`, …, so a
//! calibration with the same dependence has every coefficient to recover.

use std::collections::BTreeMap;
use std::f64::consts::TAU;

use navcal_models::dependence::{
    Basis, Conditions, Dependence, OrbitSeries, TemperaturePolynomial,
};
use navcal_models::{Mounting, StrictCamera};
use serde::{Deserialize, Serialize};

const ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;

/// `[drift]`: thermal and orbit-periodic changes of the true camera. Every key defaults to
/// no change (one image a minute, a 90-minute orbit, 20 °C).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriftSection {
    /// Time between calibration images, s.
    pub image_interval_s: f64,
    pub orbit_period_s: f64,
    pub temp_mean_c: f64,
    /// Half the peak-to-peak swing of the optics' temperature over an orbit, K.
    pub temp_amplitude_k: f64,
    pub temp_phase_deg: f64,
    /// dF/dT, µm/K.
    pub focal_um_per_k: f64,
    /// dx0/dT, dy0/dT, px/K.
    pub x0_px_per_k: f64,
    pub y0_px_per_k: f64,
    /// Once-per-orbit amplitude and phase of pitch, roll, yaw.
    pub mounting_amplitude_arcsec: [f64; 3],
    pub mounting_phase_deg: [f64; 3],
    /// Twice-per-orbit amplitude and phase (0: none).
    pub mounting_amplitude2_arcsec: [f64; 3],
    pub mounting_phase2_deg: [f64; 3],
}

impl Default for DriftSection {
    fn default() -> Self {
        Self {
            image_interval_s: 60.0,
            orbit_period_s: 5400.0,
            temp_mean_c: 20.0,
            temp_amplitude_k: 0.0,
            temp_phase_deg: 0.0,
            focal_um_per_k: 0.0,
            x0_px_per_k: 0.0,
            y0_px_per_k: 0.0,
            mounting_amplitude_arcsec: [0.0; 3],
            mounting_phase_deg: [0.0; 3],
            mounting_amplitude2_arcsec: [0.0; 3],
            mounting_phase2_deg: [0.0; 3],
        }
    }
}

/// The truth of a drifting camera in the models' terms: the dependence a calibration
/// should be given, and its true coefficients by name (internal units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriftTruth {
    pub terms: Dependence,
    pub coefficients: Vec<(String, f64)>,
}

impl DriftSection {
    /// Every number finite, the period and interval positive: the message names the key.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let scalars = [
            ("drift.image_interval_s", self.image_interval_s),
            ("drift.orbit_period_s", self.orbit_period_s),
            ("drift.temp_mean_c", self.temp_mean_c),
            ("drift.temp_amplitude_k", self.temp_amplitude_k),
            ("drift.temp_phase_deg", self.temp_phase_deg),
            ("drift.focal_um_per_k", self.focal_um_per_k),
            ("drift.x0_px_per_k", self.x0_px_per_k),
            ("drift.y0_px_per_k", self.y0_px_per_k),
        ];
        for (k, v) in scalars {
            if !v.is_finite() {
                return Err((k, format!("{v} is not a finite number")));
            }
        }
        for (k, v) in [
            (
                "drift.mounting_amplitude_arcsec",
                self.mounting_amplitude_arcsec,
            ),
            ("drift.mounting_phase_deg", self.mounting_phase_deg),
            (
                "drift.mounting_amplitude2_arcsec",
                self.mounting_amplitude2_arcsec,
            ),
            ("drift.mounting_phase2_deg", self.mounting_phase2_deg),
        ] {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err((k, format!("{x} is not a finite number")));
            }
        }
        for (k, v) in [
            ("drift.image_interval_s", self.image_interval_s),
            ("drift.orbit_period_s", self.orbit_period_s),
        ] {
            if v <= 0.0 {
                return Err((k, format!("must be > 0, got {v}")));
            }
        }
        Ok(())
    }

    /// Time and temperature of calibration image `k`.
    pub fn conditions(&self, k: u64) -> Conditions {
        let t = k as f64 * self.image_interval_s;
        Conditions {
            t: Some(t),
            temp_c: Some(self.temperature(t)),
        }
    }

    /// The optics' temperature at `t`, °C.
    pub fn temperature(&self, t: f64) -> f64 {
        self.temp_mean_c
            + self.temp_amplitude_k
                * (TAU * t / self.orbit_period_s + self.temp_phase_deg.to_radians()).sin()
    }

    /// The true camera at `at` (the reference camera moved by the thermal terms).
    pub fn camera(&self, reference: &StrictCamera, at: Conditions) -> StrictCamera {
        let dt = at.temp_c.unwrap_or(self.temp_mean_c) - self.temp_mean_c;
        StrictCamera {
            focal_mm: reference.focal_mm + 1e-3 * self.focal_um_per_k * dt,
            x0_px: reference.x0_px + self.x0_px_per_k * dt,
            y0_px: reference.y0_px + self.y0_px_per_k * dt,
            ..reference.clone()
        }
    }

    /// The true mounting at `at` (the reference mounting plus the orbit terms).
    pub fn mounting(&self, reference: &Mounting, at: Conditions) -> Mounting {
        let theta = TAU * at.t.unwrap_or(0.0) / self.orbit_period_s;
        let mut a = reference.as_array();
        for (i, angle) in a.iter_mut().enumerate() {
            *angle += ARCSEC
                * (self.mounting_amplitude_arcsec[i]
                    * (theta + self.mounting_phase_deg[i].to_radians()).cos()
                    + self.mounting_amplitude2_arcsec[i]
                        * (2.0 * theta + self.mounting_phase2_deg[i].to_radians()).cos());
        }
        Mounting::from_array(&a)
    }

    /// The dependence that describes this drift exactly, and its true coefficients. Only the
    /// terms the drift has are listed (a zero slope or amplitude is no term).
    pub fn truth(&self) -> DriftTruth {
        let mut terms = BTreeMap::new();
        let mut coefficients = Vec::new();
        let temperature = Basis {
            temperature: Some(TemperaturePolynomial {
                t0_c: self.temp_mean_c,
                degree: 1,
            }),
            ..Basis::default()
        };
        let harmonics = if self.mounting_amplitude2_arcsec.iter().any(|a| *a != 0.0) {
            2
        } else if self.mounting_amplitude_arcsec.iter().any(|a| *a != 0.0) {
            1
        } else {
            0
        };
        if harmonics > 0 {
            terms.insert(
                "mounting".to_string(),
                Basis {
                    orbit: Some(OrbitSeries {
                        period_s: self.orbit_period_s,
                        harmonics,
                        t0_s: 0.0,
                    }),
                    ..Basis::default()
                },
            );
            for (i, name) in ["pitch", "roll", "yaw"].into_iter().enumerate() {
                let pairs = [
                    (
                        self.mounting_amplitude_arcsec[i],
                        self.mounting_phase_deg[i],
                    ),
                    (
                        self.mounting_amplitude2_arcsec[i],
                        self.mounting_phase2_deg[i],
                    ),
                ];
                for (k, (amp, phase)) in pairs.iter().take(harmonics as usize).enumerate() {
                    let (a, p) = (amp * ARCSEC, phase.to_radians());
                    // A cos(kθ + φ) = A cos φ · cos kθ − A sin φ · sin kθ.
                    coefficients.push((format!("{name}.cos{}", k + 1), a * p.cos()));
                    coefficients.push((format!("{name}.sin{}", k + 1), -a * p.sin()));
                }
            }
        }
        for (key, name, slope) in [
            ("x0", "x0.temp1", self.x0_px_per_k),
            ("y0", "y0.temp1", self.y0_px_per_k),
            ("f", "f.temp1", 1e-3 * self.focal_um_per_k),
        ] {
            if slope != 0.0 {
                terms.insert(key.to_string(), temperature);
                coefficients.push((name.to_string(), slope));
            }
        }
        DriftTruth {
            terms: Dependence { terms },
            coefficients,
        }
    }
}
