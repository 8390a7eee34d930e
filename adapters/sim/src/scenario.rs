//! Simulation scenario (docs/spec.md §7): the TOML description of a simulated calibration run —
//! camera truth (strict model of §3.2 and mounting of eq. 10), the ground (initial) camera,
//! the synthetic catalog, the attitude sequence, the noise model, the check images and the
//! optional aberration and misidentification effects.
//!
//! Every angle in the file is in degrees (`*_deg`, `*_arcsec`); conversion to radians
//! happens in the accessors. Every table rejects unknown keys, and every missing key takes
//! the paper's value (table 2 and docs/spec.md §7), so an empty file is the paper's setup.

use std::path::Path;

use navcal_models::{Detector, Mounting, Pinhole, StrictCamera};
use serde::{Deserialize, Serialize};

pub use navcal_catalogs::CatalogSection;
use navcal_io::camera_file::CameraFile;
use navcal_models::aberration::SPEED_OF_LIGHT_KMS;

use crate::render_section::RenderSection;

/// Errors of reading, writing or validating a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario `{path}`: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot write scenario `{path}`: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("scenario `{path}`: {message}")]
    Parse { path: String, message: String },
    #[error("scenario: invalid `{key}`: {message}")]
    Invalid { key: &'static str, message: String },
}

/// Mounting angles as written in files (degrees); all three are required.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountingDeg {
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub yaw_deg: f64,
}

impl MountingDeg {
    pub fn new(pitch_deg: f64, roll_deg: f64, yaw_deg: f64) -> Self {
        Self {
            pitch_deg,
            roll_deg,
            yaw_deg,
        }
    }

    /// The mounting in radians.
    pub fn mounting(&self) -> Mounting {
        Mounting::from_degrees(self.pitch_deg, self.roll_deg, self.yaw_deg)
    }

    pub fn from_mounting(m: &Mounting) -> Self {
        let [p, r, y] = m.degrees();
        Self::new(p, r, y)
    }

    /// The paper's true mounting (table 2, "true").
    pub fn paper_truth() -> Self {
        Self::new(30.004, 20.005, 14.997)
    }

    /// The paper's initial (ground) mounting (table 2, "initial").
    pub fn paper_initial() -> Self {
        Self::new(30.0, 20.0, 15.0)
    }
}

/// Strict-model parameters in file units (docs/spec.md §3.2, §8.3): the camera without its detector.
/// Missing keys take table 2's true values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrictParams {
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

impl StrictParams {
    /// Table 2, "true" (λ = 1): the values of [`StrictCamera::paper_truth`].
    pub fn paper_truth() -> Self {
        Self::from_camera(&StrictCamera::paper_truth())
    }

    pub fn camera(&self, detector: Detector) -> StrictCamera {
        StrictCamera {
            detector,
            focal_mm: self.focal_mm,
            x0_px: self.x0_px,
            y0_px: self.y0_px,
            phi_deg: self.phi_deg,
            omega_deg: self.omega_deg,
            kappa_deg: self.kappa_deg,
            scale: self.scale,
            k1: self.k1,
            p1: self.p1,
            p2: self.p2,
        }
    }

    pub fn from_camera(c: &StrictCamera) -> Self {
        Self {
            focal_mm: c.focal_mm,
            x0_px: c.x0_px,
            y0_px: c.y0_px,
            phi_deg: c.phi_deg,
            omega_deg: c.omega_deg,
            kappa_deg: c.kappa_deg,
            scale: c.scale,
            k1: c.k1,
            p1: c.p1,
            p2: c.p2,
        }
    }
}

impl Default for StrictParams {
    fn default() -> Self {
        Self::paper_truth()
    }
}

/// The ground (initial) internal model, tagged by kind as in the camera file's
/// `[internal]` table (docs/spec.md §8.3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "lowercase", deny_unknown_fields)]
pub enum GroundInternal {
    Pinhole {
        focal_mm: f64,
        x0_px: f64,
        y0_px: f64,
    },
    Strict {
        focal_mm: f64,
        x0_px: f64,
        y0_px: f64,
        phi_deg: f64,
        omega_deg: f64,
        kappa_deg: f64,
        scale: f64,
        k1: f64,
        p1: f64,
        p2: f64,
    },
}

impl GroundInternal {
    /// Nominal focal length, mm (defines the nominal IFOV of docs/spec.md §7).
    pub fn focal_mm(&self) -> f64 {
        match *self {
            Self::Pinhole { focal_mm, .. } | Self::Strict { focal_mm, .. } => focal_mm,
        }
    }

    /// The model as a boxed [`navcal_models::CameraModel`].
    pub fn model(&self, detector: Detector) -> Box<dyn navcal_models::CameraModel> {
        match *self {
            Self::Pinhole {
                focal_mm,
                x0_px,
                y0_px,
            } => Box::new(Pinhole::new(detector, focal_mm, x0_px, y0_px)),
            Self::Strict {
                focal_mm,
                x0_px,
                y0_px,
                phi_deg,
                omega_deg,
                kappa_deg,
                scale,
                k1,
                p1,
                p2,
            } => Box::new(
                StrictParams {
                    focal_mm,
                    x0_px,
                    y0_px,
                    phi_deg,
                    omega_deg,
                    kappa_deg,
                    scale,
                    k1,
                    p1,
                    p2,
                }
                .camera(detector),
            ),
        }
    }
}

impl Default for GroundInternal {
    /// Table 2, "initial": pinhole, f = 2100 mm, principal point at the detector centre.
    fn default() -> Self {
        Self::Pinhole {
            focal_mm: 2100.0,
            x0_px: 0.0,
            y0_px: 0.0,
        }
    }
}

/// The ground camera: what the calibration starts from, laid out like docs/spec.md §8.3 camera
/// file (`[detector]`, `[external]`, `[internal]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundCamera {
    pub detector: Detector,
    pub external: MountingDeg,
    pub internal: GroundInternal,
}

impl GroundCamera {
    pub fn paper(detector: Detector) -> Self {
        Self {
            detector,
            external: MountingDeg::paper_initial(),
            internal: GroundInternal::default(),
        }
    }

    pub fn mounting(&self) -> Mounting {
        self.external.mounting()
    }

    pub fn model(&self) -> Box<dyn navcal_models::CameraModel> {
        self.internal.model(self.detector)
    }

    /// Nominal IFOV, rad: pixel pitch / nominal focal length (docs/spec.md §7).
    pub fn ifov_rad(&self) -> f64 {
        self.detector.pixel_pitch_mm / self.internal.focal_mm()
    }

    /// The camera file of docs/spec.md §8.3 this ground camera is (write it with
    /// [`CameraFile::write`]).
    pub fn camera_file(&self) -> CameraFile {
        CameraFile {
            detector: self.detector,
            mounting: self.mounting(),
            internal: self.model(),
            readout: Default::default(),
            dependence: Default::default(),
        }
    }
}

/// `[camera]`: the detector and the truth the simulation renders with.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    pub detector: Detector,
    /// True internal model (strict, table 2 "true").
    pub truth: StrictParams,
    /// True mounting (table 2 "true").
    pub mounting: MountingDeg,
}

impl Default for CameraSection {
    fn default() -> Self {
        Self {
            detector: navcal_models::frames::paper_detector(),
            truth: StrictParams::paper_truth(),
            mounting: MountingDeg::paper_truth(),
        }
    }
}

/// `[ground]`: the initial camera (table 2 "initial"); the detector is `[camera]`'s.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundSection {
    pub external: MountingDeg,
    pub internal: GroundInternal,
}

impl Default for GroundSection {
    fn default() -> Self {
        Self {
            external: MountingDeg::paper_initial(),
            internal: GroundInternal::default(),
        }
    }
}

/// `[attitude]`: the calibration sequence — an initial attitude and a constant rate.
///
/// The initial attitude is given by where the camera looks: boresight at
/// (`initial_ra_deg`, `initial_dec_deg`), camera +x rotated by `initial_roll_deg` from the
/// direction of increasing right ascension. The spacecraft then turns about a body-fixed
/// axis that makes `axis_from_boresight_deg` with the boresight (at azimuth
/// `axis_azimuth_deg` from camera +x towards +y), by an angle per image chosen so the
/// boresight moves `boresight_step_deg` per image: `step / sin(axis_from_boresight)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AttitudeSection {
    pub initial_ra_deg: f64,
    pub initial_dec_deg: f64,
    pub initial_roll_deg: f64,
    pub boresight_step_deg: f64,
    pub axis_from_boresight_deg: f64,
    pub axis_azimuth_deg: f64,
}

impl Default for AttitudeSection {
    fn default() -> Self {
        Self {
            initial_ra_deg: 60.0,
            initial_dec_deg: 20.0,
            initial_roll_deg: 0.0,
            boresight_step_deg: 0.2,
            axis_from_boresight_deg: 70.0,
            axis_azimuth_deg: 30.0,
        }
    }
}

impl AttitudeSection {
    /// Rotation angle per image, rad.
    pub fn rotation_per_image_rad(&self) -> f64 {
        self.boresight_step_deg.to_radians() / self.axis_from_boresight_deg.to_radians().sin()
    }
}

/// `[noise]`: centroid noise per axis per star and attitude noise per ADCS axis per image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSection {
    pub centroid_sigma_px: f64,
    pub attitude_sigma_arcsec: f64,
}

impl Default for NoiseSection {
    fn default() -> Self {
        Self {
            centroid_sigma_px: 0.3,
            attitude_sigma_arcsec: 3.0,
        }
    }
}

/// `[check]`: the noise-free check images of docs/spec.md §6 (random attitudes).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckSection {
    pub images: usize,
}

impl Default for CheckSection {
    fn default() -> Self {
        Self { images: 100 }
    }
}

/// A whole simulation scenario (the file `simulate` reads).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Seed of every random draw of the simulation (the catalog has its own).
    pub seed: u64,
    /// Number of calibration images.
    pub images: usize,
    pub camera: CameraSection,
    pub ground: GroundSection,
    pub catalog: CatalogSection,
    pub attitude: AttitudeSection,
    pub noise: NoiseSection,
    pub check: CheckSection,
    /// Spacecraft barycentric velocity, km/s, inertial frame. When set, the rendered star
    /// directions are aberrated and the observation rows carry `vx_kms, vy_kms, vz_kms`.
    pub velocity_kms: Option<[f64; 3]>,
    /// Fraction of calibration observations whose catalog star is replaced by another
    /// catalog star within `wrong_star_radius_deg` (misidentifications, for robust tests).
    pub wrong_star_fraction: f64,
    pub wrong_star_radius_deg: f64,
    /// `[render]`: the image rendering of `navcal render` (docs/spec.md §14.2).
    pub render: RenderSection,
    /// `[drift]`: a true camera that changes with temperature and time (docs/spec.md §15);
    /// when set, every row carries its image's `t` and `temp_c`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drift: Option<crate::drift::DriftSection>,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            seed: 1,
            images: 1000,
            camera: CameraSection::default(),
            ground: GroundSection::default(),
            catalog: CatalogSection::default(),
            attitude: AttitudeSection::default(),
            noise: NoiseSection::default(),
            check: CheckSection::default(),
            velocity_kms: None,
            wrong_star_fraction: 0.0,
            wrong_star_radius_deg: 1.0,
            render: RenderSection::default(),
            drift: None,
        }
    }
}

fn invalid(key: &'static str, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key,
        message: message.into(),
    }
}

fn finite(key: &'static str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} is not a finite number")))
    }
}

impl Scenario {
    /// The paper's setup (docs/spec.md §7).
    pub fn paper() -> Self {
        Self::default()
    }

    /// The true internal model.
    pub fn true_camera(&self) -> StrictCamera {
        self.camera.truth.camera(self.camera.detector)
    }

    pub fn true_mounting(&self) -> Mounting {
        self.camera.mounting.mounting()
    }

    pub fn ground_camera(&self) -> GroundCamera {
        GroundCamera {
            detector: self.camera.detector,
            external: self.ground.external,
            internal: self.ground.internal,
        }
    }

    /// Spacecraft velocity as a fraction of c, when set.
    pub fn beta(&self) -> Option<[f64; 3]> {
        self.velocity_kms.map(|v| v.map(|c| c / SPEED_OF_LIGHT_KMS))
    }

    /// Checks every value for sense; the simulation refuses a scenario that fails this.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        // A simulation without calibration images writes an empty observation file that no
        // command can use (`[check] images = 0` is fine: no check stars).
        if self.images == 0 {
            return Err(invalid(
                "images",
                "must be at least 1 (the number of calibration images)",
            ));
        }
        if let Some(d) = &self.drift {
            d.check().map_err(|(k, m)| invalid(k, m))?;
        }
        self.check_detector()?;
        self.check_finite()?;
        self.check_ranges()?;
        self.render
            .validate()
            .map_err(|(key, message)| invalid(key, message))?;
        if self.catalog.count == 0 {
            return Err(invalid("catalog.count", "must be > 0"));
        }
        if self.catalog.count > navcal_catalogs::MAX_SYNTHETIC_STARS {
            return Err(invalid(
                "catalog.count",
                format!("must be at most {}", navcal_catalogs::MAX_SYNTHETIC_STARS),
            ));
        }
        self.check_velocity()
    }

    /// The detector's size and pixel pitch.
    fn check_detector(&self) -> Result<(), ScenarioError> {
        let d = &self.camera.detector;
        let most = Detector::MAX_SIDE_PX;
        if d.width < 2 || d.height < 2 || d.width > most || d.height > most {
            return Err(invalid(
                "camera.detector",
                format!(
                    "detector must be from 2 x 2 to {most} x {most} px, got {} x {}",
                    d.width, d.height
                ),
            ));
        }
        finite("camera.detector.pixel_pitch_mm", d.pixel_pitch_mm)?;
        if d.pixel_pitch_mm <= 0.0 {
            return Err(invalid("camera.detector.pixel_pitch_mm", "must be > 0"));
        }
        Ok(())
    }

    /// Every number of the scenario that must be finite (before the range checks, which
    /// NaN would pass).
    fn check_finite(&self) -> Result<(), ScenarioError> {
        let t = &self.camera.truth;
        for (key, v) in [
            ("camera.truth.focal_mm", t.focal_mm),
            ("camera.truth.x0_px", t.x0_px),
            ("camera.truth.y0_px", t.y0_px),
            ("camera.truth.phi_deg", t.phi_deg),
            ("camera.truth.omega_deg", t.omega_deg),
            ("camera.truth.kappa_deg", t.kappa_deg),
            ("camera.truth.scale", t.scale),
            ("camera.truth.k1", t.k1),
            ("camera.truth.p1", t.p1),
            ("camera.truth.p2", t.p2),
            ("camera.mounting.pitch_deg", self.camera.mounting.pitch_deg),
            ("camera.mounting.roll_deg", self.camera.mounting.roll_deg),
            ("camera.mounting.yaw_deg", self.camera.mounting.yaw_deg),
            ("ground.external.pitch_deg", self.ground.external.pitch_deg),
            ("ground.external.roll_deg", self.ground.external.roll_deg),
            ("ground.external.yaw_deg", self.ground.external.yaw_deg),
            ("ground.internal.focal_mm", self.ground.internal.focal_mm()),
            ("catalog.mag_limit", self.catalog.mag_limit),
            ("catalog.epoch_jyear", self.catalog.epoch_jyear),
            ("attitude.initial_ra_deg", self.attitude.initial_ra_deg),
            ("attitude.initial_dec_deg", self.attitude.initial_dec_deg),
            ("attitude.initial_roll_deg", self.attitude.initial_roll_deg),
            (
                "attitude.boresight_step_deg",
                self.attitude.boresight_step_deg,
            ),
            (
                "attitude.axis_from_boresight_deg",
                self.attitude.axis_from_boresight_deg,
            ),
            ("attitude.axis_azimuth_deg", self.attitude.axis_azimuth_deg),
            ("noise.centroid_sigma_px", self.noise.centroid_sigma_px),
            (
                "noise.attitude_sigma_arcsec",
                self.noise.attitude_sigma_arcsec,
            ),
            ("wrong_star_fraction", self.wrong_star_fraction),
            ("wrong_star_radius_deg", self.wrong_star_radius_deg),
        ] {
            finite(key, v)?;
        }
        Ok(())
    }

    /// The ranges of the camera, attitude and noise settings.
    fn check_ranges(&self) -> Result<(), ScenarioError> {
        let t = &self.camera.truth;
        if t.focal_mm <= 0.0 {
            return Err(invalid("camera.truth.focal_mm", "must be > 0"));
        }
        if t.scale <= 0.0 {
            return Err(invalid("camera.truth.scale", "must be > 0"));
        }
        if self.ground.internal.focal_mm() <= 0.0 {
            return Err(invalid("ground.internal.focal_mm", "must be > 0"));
        }
        if self.camera.mounting.roll_deg.abs() >= 90.0 {
            return Err(invalid("camera.mounting.roll_deg", "|roll| must be < 90°"));
        }
        if self.attitude.initial_dec_deg.abs() > 90.0 {
            return Err(invalid(
                "attitude.initial_dec_deg",
                "must be in [-90°, 90°]",
            ));
        }
        let a = self.attitude.axis_from_boresight_deg;
        if a <= 0.0 || a >= 180.0 {
            return Err(invalid(
                "attitude.axis_from_boresight_deg",
                format!("must be in (0°, 180°) so the boresight moves, got {a}"),
            ));
        }
        if self.attitude.boresight_step_deg < 0.0 {
            return Err(invalid("attitude.boresight_step_deg", "must be >= 0"));
        }
        if self.noise.centroid_sigma_px < 0.0 {
            return Err(invalid("noise.centroid_sigma_px", "must be >= 0"));
        }
        if self.noise.attitude_sigma_arcsec < 0.0 {
            return Err(invalid("noise.attitude_sigma_arcsec", "must be >= 0"));
        }
        if !(0.0..=1.0).contains(&self.wrong_star_fraction) {
            return Err(invalid("wrong_star_fraction", "must be in [0, 1]"));
        }
        if self.wrong_star_radius_deg <= 0.0 || self.wrong_star_radius_deg > 90.0 {
            return Err(invalid("wrong_star_radius_deg", "must be in (0°, 90°]"));
        }
        Ok(())
    }

    /// The velocity of the aberration, when given.
    fn check_velocity(&self) -> Result<(), ScenarioError> {
        if let Some(v) = self.velocity_kms {
            for c in v {
                finite("velocity_kms", c)?;
            }
            let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            // First-order aberration (docs/spec.md §8) is only exact enough below 1e-3 c.
            if speed >= 1e-3 * SPEED_OF_LIGHT_KMS {
                return Err(invalid(
                    "velocity_kms",
                    format!("speed {speed:.1} km/s is beyond the first-order aberration range (< 299.8 km/s)"),
                ));
            }
        }
        Ok(())
    }

    /// Parses a scenario from TOML text; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: origin.to_string(),
            message: navcal_io::toml_error::one_line(&e, text),
        })?;
        // A value out of range is reported at the file it came from.
        s.validate().map_err(|e| match e {
            ScenarioError::Invalid { key, message } => ScenarioError::Parse {
                path: origin.to_string(),
                message: format!("invalid `{key}`: {message}"),
            },
            other => other,
        })?;
        Ok(s)
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("a scenario always serialises to TOML")
    }

    pub fn read(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    pub fn write(&self, path: &Path) -> Result<(), ScenarioError> {
        navcal_io::atomic::write_atomic(path, self.to_toml_string()).map_err(|source| {
            ScenarioError::Write {
                path: path.display().to_string(),
                source,
            }
        })
    }
}
