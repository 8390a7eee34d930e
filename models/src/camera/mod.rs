//! Camera models (docs/spec.md §3): each maps a centroid `(s, l)` to the two tangents `(tx, ty)`
//! of its line of sight `u ∝ (−tx, −ty, 1)` in the camera frame, and back.
//!
//! A model carries its detector and its parameter vector (internal units: px, mm, rad,
//! dimensionless), exposes the Jacobian of the tangents with respect to its parameters
//! (for the internal and joint solves) and to the pixel (for the Newton inverse), and is
//! serde + typetag so configs and calibration files name it by kind (`"model": "strict"`).
//! Every kind also registers a [`registry::ModelKind`] (name, degrees, camera-file form,
//! starting-model rule), which is all the rest of navcal knows about it. Each model also
//! says how its parameters are shown to a person ([`DisplayUnit`]): in the unit of the
//! camera-file / calibration-JSON field that holds them (degrees where the file has `_deg`).

pub mod fit;
pub mod pinhole;
pub mod polynomial;
pub mod registry;
pub mod strict;

use nalgebra::{Matrix2, Vector2, Vector3};

use crate::frames::Detector;
use navcal_estimator::Parameter;

pub use fit::fit_polynomial;
pub use pinhole::Pinhole;
pub use polynomial::PointingPolynomial;
pub use registry::{ModelChoice, ModelKind};
pub use strict::StrictCamera;

/// Errors of camera models.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ModelError {
    #[error("direction {0:?} is not in front of the camera (z <= 0)")]
    BehindCamera([f64; 3]),
    #[error("inverse projection did not converge to 1e-9 px after {iterations} iterations (last correction {last_px:.3e} px) for direction {direction:?}")]
    NoConvergence {
        iterations: usize,
        last_px: f64,
        direction: [f64; 3],
    },
    #[error("parameter vector has {got} entries, model `{kind}` has {want}")]
    ParameterCount {
        kind: &'static str,
        got: usize,
        want: usize,
    },
    #[error("invalid model: {0}")]
    Invalid(String),
    #[error("unknown camera model `{name}` (registered: {known})")]
    UnknownKind { name: String, known: String },
    #[error("model `{kind}`: {}", got.map_or(format!("needs a degree in {range}"), |d| format!("degree {d} is outside {range}")))]
    Degree {
        kind: &'static str,
        got: Option<u32>,
        range: String,
    },
    #[error("cannot start a {to} model from a {from} model")]
    NoConversion {
        to: &'static str,
        from: &'static str,
    },
}

/// Validation helpers of the models' fields, so every model words a bad value the same way
/// and names the field (the camera file reader locates the error by that name).
pub(crate) fn check_finite(kind: &str, key: &str, x: f64) -> Result<f64, ModelError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(ModelError::Invalid(format!(
            "{kind}: `{key}` must be a finite number, got {x}"
        )))
    }
}

pub(crate) fn check_positive(kind: &str, key: &str, x: f64) -> Result<f64, ModelError> {
    if check_finite(kind, key, x)? > 0.0 {
        Ok(x)
    } else {
        Err(ModelError::Invalid(format!(
            "{kind}: `{key}` must be > 0, got {x}"
        )))
    }
}

/// A detector a model can be evaluated on: non-empty, positive finite pitch.
pub(crate) fn check_detector(kind: &str, d: &Detector) -> Result<(), ModelError> {
    if d.width == 0 || d.height == 0 {
        return Err(ModelError::Invalid(format!(
            "{kind}: detector {}x{} is empty",
            d.width, d.height
        )));
    }
    check_positive(kind, "pixel_pitch_mm", d.pixel_pitch_mm).map(|_| ())
}

/// Tolerance of every inverse projection (docs/spec.md §3).
pub const INVERSE_TOLERANCE_PX: f64 = 1e-9;

/// How one parameter is shown to a person: the file field that holds it and that field's unit.
#[derive(Clone, Debug, PartialEq)]
pub struct DisplayUnit {
    /// The camera-file / calibration-JSON field (`phi_deg`, `focal_mm`, `ax[3]`).
    pub field: String,
    /// The field's unit (`deg`, `mm`, `px`, `rad`, `1`, ...).
    pub unit: String,
    /// Field units per internal unit: a value (or σ) times this is in `unit`.
    pub per_internal: f64,
}

impl DisplayUnit {
    pub fn new(field: impl Into<String>, unit: impl Into<String>, per_internal: f64) -> Self {
        Self {
            field: field.into(),
            unit: unit.into(),
            per_internal,
        }
    }

    /// An angle held in radians, shown (and filed) in degrees.
    pub fn degrees(field: impl Into<String>) -> Self {
        Self::new(field, "deg", 180.0 / std::f64::consts::PI)
    }

    /// A parameter shown as it is held: its own name and internal unit.
    pub fn internal(p: &Parameter) -> Self {
        Self::new(p.name.clone(), p.unit.clone(), 1.0)
    }

    /// `value` (internal units) in this unit.
    pub fn show(&self, value: f64) -> f64 {
        value * self.per_internal
    }
}

/// A pixel → line-of-sight model.
#[typetag::serde(tag = "model")]
pub trait CameraModel: std::fmt::Debug + Send + Sync + CameraModelClone {
    /// The kind name used in files (`pinhole`, `strict`, `polynomial`).
    fn kind(&self) -> &'static str;

    fn detector(&self) -> &Detector;

    /// The parameter vector's names, units and scales (group `internal`).
    fn parameters(&self) -> Vec<Parameter>;

    /// How each parameter, in the order of `parameters()`, is shown to a person: the field
    /// of the model's file form and its unit. The default shows each as it is held (its
    /// name, internal unit); a model whose file stores a parameter in another unit (degrees
    /// for an angle held in radians) says so.
    fn display_units(&self) -> Vec<DisplayUnit> {
        self.parameters()
            .iter()
            .map(DisplayUnit::internal)
            .collect()
    }

    /// Current parameter values in internal units, in the order of `parameters()`.
    fn values(&self) -> Vec<f64>;

    /// Replace the parameter values.
    fn set_values(&mut self, values: &[f64]) -> Result<(), ModelError>;

    /// Tangents `(tx, ty)` of pixel `(s, l)`.
    fn tangents(&self, s: f64, l: f64) -> Vector2<f64>;

    /// Tangents and their Jacobian with respect to the parameters, written row-major
    /// (`2 × n_params`) into `jac`.
    fn tangents_with_jacobian(&self, s: f64, l: f64, jac: &mut [f64]) -> Vector2<f64>;

    /// `∂(tx, ty)/∂(s, l)`.
    fn pixel_jacobian(&self, s: f64, l: f64) -> Matrix2<f64>;

    /// Unit line of sight of pixel `(s, l)` in the camera frame.
    fn line_of_sight(&self, s: f64, l: f64) -> Vector3<f64> {
        let t = self.tangents(s, l);
        Vector3::new(-t.x, -t.y, 1.0).normalize()
    }

    /// Pixel `(s, l)` of a camera-frame direction, by Newton iteration on the tangents
    /// (models with a closed form override it). Fails, rather than returning a wrong pixel,
    /// when it does not converge to [`INVERSE_TOLERANCE_PX`].
    fn project(&self, u: &Vector3<f64>) -> Result<Vector2<f64>, ModelError> {
        newton_project(self, u)
    }

    /// The model's linear structure, when its tangents are linear in its parameters
    /// through one design row both axes share ([`LinearDesign`]). A model that gives it
    /// gets the one-pass internal step (the shared-block fold); `None` (the default) keeps
    /// the general fold.
    fn linear_design(&self) -> Option<&dyn LinearDesign> {
        None
    }

    /// Focal length in pixels that best describes the model near the centre (used for
    /// whitening and reports).
    fn focal_px(&self) -> f64 {
        let d = self.detector();
        let (cx, cy) = d.uncentred(0.0, 0.0);
        let j = self.pixel_jacobian(cx, cy);
        1.0 / (0.5 * (j[(0, 0)].abs() + j[(1, 1)].abs()))
    }
}

/// A camera model linear in its parameters with one design row shared by both axes:
/// `tx = Σ_i a_i m_i(s, l)`, `ty = Σ_i b_i m_i(s, l)`, its parameter vector `[a | b]` (each
/// of [`LinearDesign::design_len`] entries). The internal step of such a model is linear
/// and block diagonal (docs/spec.md §4), which the internal fold exploits.
pub trait LinearDesign {
    /// Entries of the design row (parameters per axis).
    fn design_len(&self) -> usize;

    /// The design row `m(s, l)` into `row[..design_len()]`.
    fn design_row(&self, s: f64, l: f64, row: &mut [f64]);
}

/// Newton inverse shared by models without a closed form.
pub fn newton_project<M: CameraModel + ?Sized>(
    model: &M,
    u: &Vector3<f64>,
) -> Result<Vector2<f64>, ModelError> {
    if u.z <= 0.0 || !u.iter().all(|v| v.is_finite()) {
        return Err(ModelError::BehindCamera([u.x, u.y, u.z]));
    }
    let target = Vector2::new(-u.x / u.z, -u.y / u.z);
    let d = model.detector();
    // Start from the pinhole guess with the model's own central scale.
    let (cx, cy) = d.uncentred(0.0, 0.0);
    let j0 = model.pixel_jacobian(cx, cy);
    let t0 = model.tangents(cx, cy);
    let mut p = Vector2::new(cx, cy)
        + j0.try_inverse()
            .ok_or_else(|| ModelError::Invalid("singular pixel Jacobian".into()))?
            * (target - t0);
    let mut last = f64::INFINITY;
    for _ in 0..50 {
        let t = model.tangents(p.x, p.y);
        let j = model.pixel_jacobian(p.x, p.y);
        let Some(ji) = j.try_inverse() else {
            break;
        };
        let dp = ji * (target - t);
        p += dp;
        last = dp.norm();
        if !last.is_finite() {
            break;
        }
        if last < INVERSE_TOLERANCE_PX * 1e-3 {
            return Ok(p);
        }
    }
    // Accept when the last correction is below tolerance (rounding may stop it short of
    // the stricter inner threshold).
    if last < INVERSE_TOLERANCE_PX {
        return Ok(p);
    }
    Err(ModelError::NoConvergence {
        iterations: 50,
        last_px: last,
        direction: [u.x, u.y, u.z],
    })
}

/// Object-safe cloning of boxed models, and downcasting for specialised paths.
pub trait CameraModelClone {
    fn clone_box(&self) -> Box<dyn CameraModel>;
    fn as_any(&self) -> &dyn std::any::Any;
}

impl<T: CameraModel + Clone + 'static> CameraModelClone for T {
    fn clone_box(&self) -> Box<dyn CameraModel> {
        Box::new(self.clone())
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

impl Clone for Box<dyn CameraModel> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}
