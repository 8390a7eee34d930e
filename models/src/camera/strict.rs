//! The strict physical model (docs/spec.md §3.2, the paper's eqs. 3-5 as resolved by the spec):
//! principal point, scale on x and y, detector rotation `(Rφ Rω Rκ)ᵀ`, then the
//! photogrammetric radial + tangential distortion correction of eq. 4, then tangents.
//!
//! Parameter vector (internal units): `x0, y0` (px), `f` (mm), `φ, ω, κ` (rad), `λ` (1),
//! `k1` (px⁻²), `p1, p2` (px⁻¹). The struct keeps the file units of docs/spec.md §9 (angles in
//! degrees), so it reads and writes the camera file's `[internal]` table directly.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::registry::{focal_and_principal_point, no_conversion, ModelKind};
use super::{check_detector, check_finite, check_positive, CameraModel, DisplayUnit, ModelError};
use crate::frames::{paper_detector, rx, ry, rz, Detector};
use navcal_estimator::Parameter;

/// Number of parameters of the strict model.
pub const STRICT_N_PARAMS: usize = 10;

/// Strict camera. Fields in file units (angles in degrees), as docs/spec.md §9's camera file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "StrictCameraFile")]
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

/// What a file holds; validated into a [`StrictCamera`] so a bad file never yields a
/// model that silently produces NaN.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StrictCameraFile {
    detector: Detector,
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
}

impl TryFrom<StrictCameraFile> for StrictCamera {
    type Error = ModelError;

    fn try_from(f: StrictCameraFile) -> Result<Self, ModelError> {
        let c = StrictCamera {
            detector: f.detector,
            focal_mm: f.focal_mm,
            x0_px: f.x0_px,
            y0_px: f.y0_px,
            phi_deg: f.phi_deg,
            omega_deg: f.omega_deg,
            kappa_deg: f.kappa_deg,
            scale: f.scale,
            k1: f.k1,
            p1: f.p1,
            p2: f.p2,
        };
        c.validate()?;
        Ok(c)
    }
}

/// Intermediate quantities of one evaluation, shared by the value and both Jacobians.
struct Eval {
    /// `Rᵀ = (Rφ Rω Rκ)ᵀ`.
    rt: Matrix3<f64>,
    /// Scaled, translated image point `(xa, ya, −F)`.
    a: Vector3<f64>,
    /// Rotated point `(xt, yt, zt)`.
    t: Vector3<f64>,
    /// `∂(xd, yd)/∂(xt, yt)`.
    dd_dt: Matrix2<f64>,
    /// Tangents.
    tan: Vector2<f64>,
}

impl StrictCamera {
    /// Pinhole-equivalent strict camera: no rotation, no distortion, unit scale.
    pub fn new(detector: Detector, focal_mm: f64, x0_px: f64, y0_px: f64) -> Self {
        Self {
            detector,
            focal_mm,
            x0_px,
            y0_px,
            phi_deg: 0.0,
            omega_deg: 0.0,
            kappa_deg: 0.0,
            scale: 1.0,
            k1: 0.0,
            p1: 0.0,
            p2: 0.0,
        }
    }

    /// The paper's true internal parameters (docs/spec.md §7, table 2) on the paper's detector.
    pub fn paper_truth() -> Self {
        Self {
            detector: paper_detector(),
            focal_mm: 2095.0,
            x0_px: -3.0,
            y0_px: 2.0,
            phi_deg: 9e-4,
            omega_deg: -6e-4,
            kappa_deg: 1e-3,
            scale: 1.0,
            k1: 6e-8,
            p1: 5e-7,
            p2: 6e-7,
        }
    }

    /// The paper's initial (ground) internal parameters (docs/spec.md §7, table 2).
    pub fn paper_initial() -> Self {
        Self::new(paper_detector(), 2100.0, 0.0, 0.0)
    }

    /// Checks that the model can be evaluated: finite values, positive focal length,
    /// pixel pitch and scale, a non-empty detector.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_detector("strict", &self.detector)?;
        check_positive("strict", "focal_mm", self.focal_mm)?;
        let named = [
            ("x0_px", self.x0_px),
            ("y0_px", self.y0_px),
            ("phi_deg", self.phi_deg),
            ("omega_deg", self.omega_deg),
            ("kappa_deg", self.kappa_deg),
        ];
        for (name, v) in named {
            check_finite("strict", name, v)?;
        }
        check_positive("strict", "scale", self.scale)?;
        for (name, v) in [("k1", self.k1), ("p1", self.p1), ("p2", self.p2)] {
            check_finite("strict", name, v)?;
        }
        Ok(())
    }

    /// Focal length in pixels, `F = f / pitch`.
    fn f_px(&self) -> f64 {
        self.detector.focal_px(self.focal_mm)
    }

    fn angles_rad(&self) -> (f64, f64, f64) {
        (
            self.phi_deg.to_radians(),
            self.omega_deg.to_radians(),
            self.kappa_deg.to_radians(),
        )
    }

    fn eval(&self, s: f64, l: f64) -> Eval {
        let (x, y) = self.detector.centred(s, l);
        let (phi, omega, kappa) = self.angles_rad();
        let rt = (ry(phi) * rx(omega) * rz(kappa)).transpose();
        let a = Vector3::new(
            self.scale * (x - self.x0_px),
            self.scale * (y - self.y0_px),
            -self.f_px(),
        );
        let t = rt * a;
        let (xt, yt) = (t.x, t.y);
        let (k1, p1, p2) = (self.k1, self.p1, self.p2);
        let r2 = xt * xt + yt * yt;
        // Eq. 4 (photogrammetric convention: p1 carries 3x²+y² in x).
        let xd = xt - (k1 * xt * r2 + p1 * (3.0 * xt * xt + yt * yt) + 2.0 * p2 * xt * yt);
        let yd = yt - (k1 * yt * r2 + p2 * (3.0 * yt * yt + xt * xt) + 2.0 * p1 * xt * yt);
        let cross = -2.0 * (k1 * xt * yt + p1 * yt + p2 * xt);
        let dd_dt = Matrix2::new(
            1.0 - k1 * (3.0 * xt * xt + yt * yt) - 6.0 * p1 * xt - 2.0 * p2 * yt,
            cross,
            cross,
            1.0 - k1 * (xt * xt + 3.0 * yt * yt) - 6.0 * p2 * yt - 2.0 * p1 * xt,
        );
        let w = -t.z;
        Eval {
            rt,
            a,
            t,
            dd_dt,
            tan: Vector2::new(xd / w, yd / w),
        }
    }

    /// Tangent derivatives for a change `dt` of the rotated point (before distortion).
    /// With `w = −zt`: `∂tx = (∂xd + tx ∂zt) / w`, likewise for ty.
    #[inline]
    fn tangent_derivative(e: &Eval, dt: &Vector3<f64>) -> Vector2<f64> {
        let dd = e.dd_dt * Vector2::new(dt.x, dt.y);
        let w = -e.t.z;
        Vector2::new((dd.x + e.tan.x * dt.z) / w, (dd.y + e.tan.y * dt.z) / w)
    }
}

crate::register_camera_model!(ModelKind {
    name: "strict",
    about: "physical model: principal point, focal length, detector rotation, scale, distortion",
    degrees: None,
    camera_file: true,
    start: start_strict,
    // The detector tilts φ, ω are twins of the principal point (correlation −0.9999999 with
    // x0, y0 on `navcal simulate` data: the internal stage's matrix is singular with them
    // free); held, the internal stage's scaled condition number is 2.4e1 (docs/spec.md §3.2).
    default_fixed: &["phi", "omega"],
});

/// A strict model is kept, or started distortion-free from any model with `f`, `x0`, `y0`.
fn start_strict(
    from: &dyn CameraModel,
    _degree: Option<u32>,
) -> Result<Box<dyn CameraModel>, ModelError> {
    if from.kind() == "strict" {
        return Ok(from.clone_box());
    }
    let (f, x0, y0) =
        focal_and_principal_point(from).ok_or_else(|| no_conversion("strict", from))?;
    Ok(Box::new(StrictCamera::new(*from.detector(), f, x0, y0)))
}

#[typetag::serde(name = "strict")]
impl CameraModel for StrictCamera {
    fn kind(&self) -> &'static str {
        "strict"
    }

    fn detector(&self) -> &Detector {
        &self.detector
    }

    fn parameters(&self) -> Vec<Parameter> {
        vec![
            Parameter::new("x0", "px", 1.0, "internal"),
            Parameter::new("y0", "px", 1.0, "internal"),
            Parameter::new("f", "mm", 1.0, "internal"),
            Parameter::new("phi", "rad", 1e-5, "internal"),
            Parameter::new("omega", "rad", 1e-5, "internal"),
            Parameter::new("kappa", "rad", 1e-5, "internal"),
            // λ multiplies (x − x0) and F divides it: the two enter the tangents only as
            // λ/F, except through the px-unit distortion terms, so freeing both makes the
            // normal matrix (near-)singular. Its own group keeps `internal` solves to f;
            // a scheme that really wants λ names it (`free = ["scale", ...]`).
            Parameter::new("scale", "1", 1e-5, "internal-scale"),
            Parameter::new("k1", "px^-2", 1e-8, "internal"),
            Parameter::new("p1", "px^-1", 1e-7, "internal"),
            Parameter::new("p2", "px^-1", 1e-7, "internal"),
        ]
    }

    fn display_units(&self) -> Vec<DisplayUnit> {
        vec![
            DisplayUnit::new("x0_px", "px", 1.0),
            DisplayUnit::new("y0_px", "px", 1.0),
            DisplayUnit::new("focal_mm", "mm", 1.0),
            DisplayUnit::degrees("phi_deg"),
            DisplayUnit::degrees("omega_deg"),
            DisplayUnit::degrees("kappa_deg"),
            DisplayUnit::new("scale", "1", 1.0),
            DisplayUnit::new("k1", "px^-2", 1.0),
            DisplayUnit::new("p1", "px^-1", 1.0),
            DisplayUnit::new("p2", "px^-1", 1.0),
        ]
    }

    fn values(&self) -> Vec<f64> {
        let (phi, omega, kappa) = self.angles_rad();
        vec![
            self.x0_px,
            self.y0_px,
            self.focal_mm,
            phi,
            omega,
            kappa,
            self.scale,
            self.k1,
            self.p1,
            self.p2,
        ]
    }

    fn set_values(&mut self, v: &[f64]) -> Result<(), ModelError> {
        if v.len() != STRICT_N_PARAMS {
            return Err(ModelError::ParameterCount {
                kind: "strict",
                got: v.len(),
                want: STRICT_N_PARAMS,
            });
        }
        let mut next = self.clone();
        next.x0_px = v[0];
        next.y0_px = v[1];
        next.focal_mm = v[2];
        next.phi_deg = v[3].to_degrees();
        next.omega_deg = v[4].to_degrees();
        next.kappa_deg = v[5].to_degrees();
        next.scale = v[6];
        next.k1 = v[7];
        next.p1 = v[8];
        next.p2 = v[9];
        next.validate()?;
        *self = next;
        Ok(())
    }

    fn tangents(&self, s: f64, l: f64) -> Vector2<f64> {
        self.eval(s, l).tan
    }

    fn tangents_with_jacobian(&self, s: f64, l: f64, jac: &mut [f64]) -> Vector2<f64> {
        let e = self.eval(s, l);
        let n = STRICT_N_PARAMS;
        let mut put = |k: usize, d: Vector2<f64>| {
            jac[k] = d.x;
            jac[n + k] = d.y;
        };
        let lam = self.scale;
        let pitch = self.detector.pixel_pitch_mm;
        // Parameters entering through the image point a = (xa, ya, −F): ∂t = Rᵀ ∂a.
        let col = |c: usize| Vector3::new(e.rt[(0, c)], e.rt[(1, c)], e.rt[(2, c)]);
        put(0, Self::tangent_derivative(&e, &(-lam * col(0))));
        put(1, Self::tangent_derivative(&e, &(-lam * col(1))));
        put(2, Self::tangent_derivative(&e, &(-col(2) / pitch)));
        // ∂a/∂λ = (x − x0, y − y0, 0) = (xa, ya, 0)/λ.
        let da_dlam = Vector3::new(e.a.x / lam, e.a.y / lam, 0.0);
        put(6, Self::tangent_derivative(&e, &(e.rt * da_dlam)));
        // Rotations: Rᵀ = Rκᵀ Rωᵀ Rφᵀ, differentiate one factor at a time.
        let (phi, omega, kappa) = self.angles_rad();
        let (rp, ro, rk) = (ry(phi), rx(omega), rz(kappa));
        let dr = [
            d_ry(phi) * ro * rk,
            rp * d_rx(omega) * rk,
            rp * ro * d_rz(kappa),
        ];
        for (i, d) in dr.iter().enumerate() {
            put(3 + i, Self::tangent_derivative(&e, &(d.transpose() * e.a)));
        }
        // Distortion coefficients act on (xd, yd) directly.
        let (xt, yt) = (e.t.x, e.t.y);
        let w = -e.t.z;
        let r2 = xt * xt + yt * yt;
        put(7, Vector2::new(-xt * r2 / w, -yt * r2 / w));
        put(
            8,
            Vector2::new(-(3.0 * xt * xt + yt * yt) / w, -2.0 * xt * yt / w),
        );
        put(
            9,
            Vector2::new(-2.0 * xt * yt / w, -(3.0 * yt * yt + xt * xt) / w),
        );
        e.tan
    }

    fn pixel_jacobian(&self, s: f64, l: f64) -> Matrix2<f64> {
        let e = self.eval(s, l);
        let lam = self.scale;
        let c0 = Vector3::new(e.rt[(0, 0)], e.rt[(1, 0)], e.rt[(2, 0)]) * lam;
        let c1 = Vector3::new(e.rt[(0, 1)], e.rt[(1, 1)], e.rt[(2, 1)]) * lam;
        let ds = Self::tangent_derivative(&e, &c0);
        let dl = Self::tangent_derivative(&e, &c1);
        Matrix2::new(ds.x, dl.x, ds.y, dl.y)
    }
}

fn d_ry(p: f64) -> Matrix3<f64> {
    let (s, c) = p.sin_cos();
    Matrix3::new(-s, 0.0, -c, 0.0, 0.0, 0.0, c, 0.0, -s)
}

fn d_rx(r: f64) -> Matrix3<f64> {
    let (s, c) = r.sin_cos();
    Matrix3::new(0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s)
}

fn d_rz(y: f64) -> Matrix3<f64> {
    let (s, c) = y.sin_cos();
    Matrix3::new(-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0)
}
