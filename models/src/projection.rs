//! Where a star lands and where a pixel looks (docs/spec.md §2, §3.2 and §8.4): the forward
//! projection of an inertial star direction through the mounting, the attitude and a camera
//! model (eq. 10 and 9, inverted by [`CameraModel::project`]), the back-projection of a
//! pixel into the ADCS and inertial frames (eq. 13), and the field radius of a model.
//!
//! Written once here for the simulation, star identification, evaluation and the
//! line-of-sight query: none of them may carry a copy.

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::camera::{CameraModel, ModelError};
use crate::frames::{Attitude, Mounting};

/// Largest angle between the boresight (+z) and the line of sight of any detector border
/// pixel, rad.
pub fn field_radius(model: &dyn CameraModel) -> f64 {
    let d = *model.detector();
    let (w, h) = (d.width as f64 - 1.0, d.height as f64 - 1.0);
    let z = Vector3::z();
    let mut max: f64 = 0.0;
    let n = 16;
    for i in 0..=n {
        let f = i as f64 / n as f64;
        for (s, l) in [(f * w, 0.0), (f * w, h), (0.0, f * h), (w, f * h)] {
            let u = model.line_of_sight(s, l);
            max = max.max(u.cross(&z).norm().atan2(u.dot(&z)));
        }
    }
    max
}

/// Where a star of inertial direction `v` lands on the detector of `model` for the
/// inertial → camera matrix `c` (`M A`, eq. 10 and 9): `None` when it is behind the camera
/// or off the pixel centres' area `[0, W−1] × [0, H−1]`; an error when the model cannot
/// invert it. The one projection path of the simulation and of star identification.
pub fn project_star(
    model: &dyn CameraModel,
    c: &Matrix3<f64>,
    v: &Vector3<f64>,
) -> Result<Option<Vector2<f64>>, ModelError> {
    let u = c * v;
    if u.z <= 0.0 {
        return Ok(None);
    }
    let p = model.project(&u)?;
    Ok(model.detector().contains(p.x, p.y).then_some(p))
}

/// Line of sight of pixel `(s, l)` in the ADCS frame: `Mᵀ u(s, l)`.
pub fn adcs_line_of_sight(
    model: &dyn CameraModel,
    mounting: &Mounting,
    s: f64,
    l: f64,
) -> Vector3<f64> {
    mounting.matrix().transpose() * model.line_of_sight(s, l)
}

/// An ADCS-frame direction in the inertial frame for the reported attitude (eq. 13's outer
/// factor): `A(q)ᵀ w`.
pub fn adcs_to_inertial(attitude: &Attitude, adcs: &Vector3<f64>) -> Vector3<f64> {
    attitude.matrix().transpose() * adcs
}

/// Line of sight of pixel `(s, l)` in the inertial frame (eq. 13): `A(q)ᵀ Mᵀ u(s, l)`.
pub fn inertial_line_of_sight(
    model: &dyn CameraModel,
    mounting: &Mounting,
    attitude: &Attitude,
    s: f64,
    l: f64,
) -> Vector3<f64> {
    adcs_to_inertial(attitude, &adcs_line_of_sight(model, mounting, s, l))
}
