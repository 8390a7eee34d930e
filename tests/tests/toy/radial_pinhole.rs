//! A toy camera model added the way docs/extending.md describes: this one file (the model,
//! its `CameraModel` impl with its typetag name, and one registration line) is all it takes
//! for `--model radial-pinhole`, a camera-file form, compare configs and calibration JSON.
//!
//! The model: a pinhole with one radial term, `t = (x − x0, y − y0) (1 − k1 r²) / F`,
//! `r² = (x − x0)² + (y − y0)²` (px), `F = f / pitch`. It is the strict model of docs/spec.md §3.2
//! without rotation, scale or tangential terms, so simulated data from such a strict truth
//! is exactly representable.

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use navcal_estimator::Parameter;
use navcal_models::camera::registry::{focal_and_principal_point, no_conversion, ModelKind};
use navcal_models::camera::{CameraModel, ModelError};
use navcal_models::frames::Detector;

/// Fields in file units; `deny_unknown_fields` makes a misspelt camera-file key an error
/// (and gives the registry the model's key list).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadialPinhole {
    pub detector: Detector,
    pub focal_mm: f64,
    pub x0_px: f64,
    pub y0_px: f64,
    pub k1: f64,
}

// The registration line.
navcal_models::register_camera_model!(ModelKind {
    name: "radial-pinhole",
    about: "pinhole with one radial distortion term",
    degrees: None,
    camera_file: true,
    start: start_radial_pinhole,
    default_fixed: &[],
});

/// Kept as is, or started distortion-free from any model with `f`, `x0`, `y0`.
fn start_radial_pinhole(
    from: &dyn CameraModel,
    _degree: Option<u32>,
) -> Result<Box<dyn CameraModel>, ModelError> {
    if from.kind() == "radial-pinhole" {
        return Ok(from.clone_box());
    }
    let (focal_mm, x0_px, y0_px) =
        focal_and_principal_point(from).ok_or_else(|| no_conversion("radial-pinhole", from))?;
    Ok(Box::new(RadialPinhole {
        detector: *from.detector(),
        focal_mm,
        x0_px,
        y0_px,
        k1: 0.0,
    }))
}

impl RadialPinhole {
    /// `(xt, yt, 1 − k1 r², F)` at pixel `(s, l)`.
    fn eval(&self, s: f64, l: f64) -> (f64, f64, f64, f64) {
        let (x, y) = self.detector.centred(s, l);
        let (xt, yt) = (x - self.x0_px, y - self.y0_px);
        let g = 1.0 - self.k1 * (xt * xt + yt * yt);
        (xt, yt, g, self.detector.focal_px(self.focal_mm))
    }
}

#[typetag::serde(name = "radial-pinhole")]
impl CameraModel for RadialPinhole {
    fn kind(&self) -> &'static str {
        "radial-pinhole"
    }

    fn detector(&self) -> &Detector {
        &self.detector
    }

    fn parameters(&self) -> Vec<Parameter> {
        vec![
            Parameter::new("x0", "px", 1.0, "internal"),
            Parameter::new("y0", "px", 1.0, "internal"),
            Parameter::new("f", "mm", 1.0, "internal"),
            Parameter::new("k1", "px^-2", 1e-8, "internal"),
        ]
    }

    fn values(&self) -> Vec<f64> {
        vec![self.x0_px, self.y0_px, self.focal_mm, self.k1]
    }

    fn set_values(&mut self, v: &[f64]) -> Result<(), ModelError> {
        let [x0, y0, f, k1] = v else {
            return Err(ModelError::ParameterCount {
                kind: "radial-pinhole",
                got: v.len(),
                want: 4,
            });
        };
        (self.x0_px, self.y0_px, self.focal_mm, self.k1) = (*x0, *y0, *f, *k1);
        Ok(())
    }

    fn tangents(&self, s: f64, l: f64) -> Vector2<f64> {
        let (xt, yt, g, f) = self.eval(s, l);
        Vector2::new(xt * g / f, yt * g / f)
    }

    fn tangents_with_jacobian(&self, s: f64, l: f64, jac: &mut [f64]) -> Vector2<f64> {
        let (xt, yt, g, f) = self.eval(s, l);
        let (k1, r2) = (self.k1, xt * xt + yt * yt);
        let t = Vector2::new(xt * g / f, yt * g / f);
        // Rows ∂tx, ∂ty over (x0, y0, f_mm, k1); ∂r²/∂x0 = −2 xt, and t ∝ 1/f_mm.
        jac[..8].copy_from_slice(&[
            (2.0 * k1 * xt * xt - g) / f,
            2.0 * k1 * xt * yt / f,
            -t.x / self.focal_mm,
            -xt * r2 / f,
            2.0 * k1 * xt * yt / f,
            (2.0 * k1 * yt * yt - g) / f,
            -t.y / self.focal_mm,
            -yt * r2 / f,
        ]);
        t
    }

    fn pixel_jacobian(&self, s: f64, l: f64) -> Matrix2<f64> {
        let (xt, yt, g, f) = self.eval(s, l);
        let k1 = self.k1;
        Matrix2::new(
            (g - 2.0 * k1 * xt * xt) / f,
            -2.0 * k1 * xt * yt / f,
            -2.0 * k1 * xt * yt / f,
            (g - 2.0 * k1 * yt * yt) / f,
        )
    }
}
