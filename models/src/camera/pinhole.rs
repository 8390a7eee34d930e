//! The pinhole ground model (docs/spec.md §3.1, eq. 1/8): `tx = (x − x0)/F`, `ty = (y − y0)/F`,
//! `F = f / pixel_pitch`. Parameters `x0_px, y0_px, focal_mm`.

use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::registry::{focal_and_principal_point, no_conversion, ModelKind};
use super::{check_detector, check_finite, check_positive, CameraModel, DisplayUnit, ModelError};
use crate::frames::Detector;
use navcal_estimator::Parameter;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PinholeFile")]
pub struct Pinhole {
    pub detector: Detector,
    pub focal_mm: f64,
    pub x0_px: f64,
    pub y0_px: f64,
}

/// What a file holds; validated into a [`Pinhole`] (positive focal length, finite
/// principal point, a usable detector).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PinholeFile {
    detector: Detector,
    focal_mm: f64,
    x0_px: f64,
    y0_px: f64,
}

impl TryFrom<PinholeFile> for Pinhole {
    type Error = ModelError;

    fn try_from(f: PinholeFile) -> Result<Self, ModelError> {
        check_detector("pinhole", &f.detector)?;
        Ok(Pinhole::new(
            f.detector,
            check_positive("pinhole", "focal_mm", f.focal_mm)?,
            check_finite("pinhole", "x0_px", f.x0_px)?,
            check_finite("pinhole", "y0_px", f.y0_px)?,
        ))
    }
}

crate::register_camera_model!(ModelKind {
    name: "pinhole",
    about: "ground model: principal point and focal length",
    degrees: None,
    camera_file: true,
    start: start_pinhole,
    default_fixed: &[],
});

/// A pinhole is kept, or taken from any model with `f`, `x0`, `y0` (a strict model's
/// rotation, scale and distortion dropped).
fn start_pinhole(
    from: &dyn CameraModel,
    _degree: Option<u32>,
) -> Result<Box<dyn CameraModel>, ModelError> {
    if from.kind() == "pinhole" {
        return Ok(from.clone_box());
    }
    let (f, x0, y0) =
        focal_and_principal_point(from).ok_or_else(|| no_conversion("pinhole", from))?;
    Ok(Box::new(Pinhole::new(*from.detector(), f, x0, y0)))
}

impl Pinhole {
    pub fn new(detector: Detector, focal_mm: f64, x0_px: f64, y0_px: f64) -> Self {
        Self {
            detector,
            focal_mm,
            x0_px,
            y0_px,
        }
    }
}

#[typetag::serde(name = "pinhole")]
impl CameraModel for Pinhole {
    fn kind(&self) -> &'static str {
        "pinhole"
    }

    fn detector(&self) -> &Detector {
        &self.detector
    }

    fn parameters(&self) -> Vec<Parameter> {
        vec![
            Parameter::new("x0", "px", 1.0, "internal"),
            Parameter::new("y0", "px", 1.0, "internal"),
            Parameter::new("f", "mm", 1.0, "internal"),
        ]
    }

    fn display_units(&self) -> Vec<DisplayUnit> {
        vec![
            DisplayUnit::new("x0_px", "px", 1.0),
            DisplayUnit::new("y0_px", "px", 1.0),
            DisplayUnit::new("focal_mm", "mm", 1.0),
        ]
    }

    fn values(&self) -> Vec<f64> {
        vec![self.x0_px, self.y0_px, self.focal_mm]
    }

    fn set_values(&mut self, v: &[f64]) -> Result<(), ModelError> {
        if v.len() != 3 {
            return Err(ModelError::ParameterCount {
                kind: "pinhole",
                got: v.len(),
                want: 3,
            });
        }
        self.x0_px = v[0];
        self.y0_px = v[1];
        self.focal_mm = v[2];
        Ok(())
    }

    fn tangents(&self, s: f64, l: f64) -> Vector2<f64> {
        let (x, y) = self.detector.centred(s, l);
        let f = self.detector.focal_px(self.focal_mm);
        Vector2::new((x - self.x0_px) / f, (y - self.y0_px) / f)
    }

    fn tangents_with_jacobian(&self, s: f64, l: f64, jac: &mut [f64]) -> Vector2<f64> {
        let t = self.tangents(s, l);
        let f = self.detector.focal_px(self.focal_mm);
        // ∂t/∂f_mm = −t / f_mm.
        jac[..6].copy_from_slice(&[
            -1.0 / f,
            0.0,
            -t.x / self.focal_mm,
            0.0,
            -1.0 / f,
            -t.y / self.focal_mm,
        ]);
        t
    }

    fn pixel_jacobian(&self, _s: f64, _l: f64) -> Matrix2<f64> {
        let f = self.detector.focal_px(self.focal_mm);
        Matrix2::new(1.0 / f, 0.0, 0.0, 1.0 / f)
    }

    fn project(&self, u: &Vector3<f64>) -> Result<Vector2<f64>, ModelError> {
        if u.z <= 0.0 || !u.iter().all(|v| v.is_finite()) {
            return Err(ModelError::BehindCamera([u.x, u.y, u.z]));
        }
        let f = self.detector.focal_px(self.focal_mm);
        let x = self.x0_px - f * u.x / u.z;
        let y = self.y0_px - f * u.y / u.z;
        let (s, l) = self.detector.uncentred(x, y);
        Ok(Vector2::new(s, l))
    }

    fn focal_px(&self) -> f64 {
        self.detector.focal_px(self.focal_mm)
    }
}
