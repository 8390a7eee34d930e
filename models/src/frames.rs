//! Frames and rotations of docs/spec.md §2: star unit vectors (eq. 7), the attitude matrix of a
//! scalar-first quaternion (eq. 9), the mounting matrix `M = Ry(pitch)·Rx(roll)·Rz(yaw)ᵀ`
//! (eq. 10, read literally) with its analytic derivatives, and centred detector coordinates.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Unit vector of a star at right ascension `ra` and declination `dec` (radians), eq. 7.
pub fn star_vector(ra: f64, dec: f64) -> Vector3<f64> {
    let (sa, ca) = ra.sin_cos();
    let (sd, cd) = dec.sin_cos();
    Vector3::new(ca * cd, sa * cd, sd)
}

/// Right ascension in [0, 2π) and declination of a direction.
pub fn ra_dec(v: &Vector3<f64>) -> (f64, f64) {
    let v = v.normalize();
    let ra = v.y.atan2(v.x).rem_euclid(std::f64::consts::TAU);
    (ra, v.z.clamp(-1.0, 1.0).asin())
}

/// Cross-product matrix `[v]×`, so that `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// ADCS attitude: a unit quaternion `q = (q0, q1, q2, q3)`, scalar first.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Attitude {
    pub q: [f64; 4],
}

impl Attitude {
    /// From a quaternion, normalised. `q` and `-q` are the same attitude.
    pub fn new(q: [f64; 4]) -> Self {
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        Self {
            q: [q[0] / n, q[1] / n, q[2] / n, q[3] / n],
        }
    }

    /// The rotation angle (rad) between two attitudes, `q` and `−q` being the same:
    /// `4 asin(|q₁ − q₂| / 2)` with the sign of `q₂` that makes `q₁·q₂ ≥ 0`, which keeps
    /// full precision for the tiny angles a file's rounding gives (an `acos` would not).
    pub fn angle_to(&self, other: &Attitude) -> f64 {
        let dot: f64 = (0..4).map(|k| self.q[k] * other.q[k]).sum();
        let sign = if dot < 0.0 { -1.0 } else { 1.0 };
        let d = (0..4)
            .map(|k| (self.q[k] - sign * other.q[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        4.0 * (d / 2.0).min(1.0).asin()
    }

    /// The attitude matrix `A(q)` of eq. 9, mapping inertial to ADCS components.
    ///
    /// nalgebra's rotation of a unit quaternion is the active rotation `R(q)`; the attitude
    /// matrix of the same (scalar-first) quaternion is its transpose.
    pub fn matrix(&self) -> Matrix3<f64> {
        let [w, x, y, z] = self.q;
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
            .to_rotation_matrix()
            .into_inner()
            .transpose()
    }

    /// The attitude whose matrix is `a` (a proper rotation).
    pub fn from_matrix(a: &Matrix3<f64>) -> Self {
        let r = nalgebra::Rotation3::from_matrix_unchecked(a.transpose());
        let uq = UnitQuaternion::from_rotation_matrix(&r);
        let q = uq.quaternion();
        Self::new([q.w, q.i, q.j, q.k])
    }
}

/// The rotation of angle `|e|` about `e`: `exp([e]×)`.
pub fn exp_so3(e: &Vector3<f64>) -> Matrix3<f64> {
    nalgebra::Rotation3::new(*e).into_inner()
}

/// `Ry(p)` of docs/spec.md §2 (note the sign of its sines: it is the frame rotation about y).
pub fn ry(p: f64) -> Matrix3<f64> {
    let (s, c) = p.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// `Rx(r)` of docs/spec.md §2.
pub fn rx(r: f64) -> Matrix3<f64> {
    let (s, c) = r.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// `Rz(y)` of docs/spec.md §2.
pub fn rz(y: f64) -> Matrix3<f64> {
    let (s, c) = y.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

fn dry(p: f64) -> Matrix3<f64> {
    let (s, c) = p.sin_cos();
    Matrix3::new(-s, 0.0, -c, 0.0, 0.0, 0.0, c, 0.0, -s)
}

fn drx(r: f64) -> Matrix3<f64> {
    let (s, c) = r.sin_cos();
    Matrix3::new(0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s)
}

fn drz(y: f64) -> Matrix3<f64> {
    let (s, c) = y.sin_cos();
    Matrix3::new(-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0)
}

/// Camera mounting angles (radians): ADCS → camera is `M = Ry(pitch)·Rx(roll)·Rz(yaw)ᵀ`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct Mounting {
    pub pitch: f64,
    pub roll: f64,
    pub yaw: f64,
}

impl Mounting {
    pub fn new(pitch: f64, roll: f64, yaw: f64) -> Self {
        Self { pitch, roll, yaw }
    }

    pub fn from_degrees(pitch: f64, roll: f64, yaw: f64) -> Self {
        Self::new(pitch.to_radians(), roll.to_radians(), yaw.to_radians())
    }

    pub fn degrees(&self) -> [f64; 3] {
        [
            self.pitch.to_degrees(),
            self.roll.to_degrees(),
            self.yaw.to_degrees(),
        ]
    }

    pub fn as_array(&self) -> [f64; 3] {
        [self.pitch, self.roll, self.yaw]
    }

    pub fn from_array(a: &[f64]) -> Self {
        Self::new(a[0], a[1], a[2])
    }

    /// `M`, ADCS components → camera components.
    pub fn matrix(&self) -> Matrix3<f64> {
        ry(self.pitch) * rx(self.roll) * rz(self.yaw).transpose()
    }

    /// `∂M/∂pitch, ∂M/∂roll, ∂M/∂yaw`.
    pub fn derivatives(&self) -> [Matrix3<f64>; 3] {
        let (y, x, z) = (ry(self.pitch), rx(self.roll), rz(self.yaw).transpose());
        [
            dry(self.pitch) * x * z,
            y * drx(self.roll) * z,
            y * x * drz(self.yaw).transpose(),
        ]
    }

    /// Angles of a mounting matrix (inverse of [`Mounting::matrix`]); `None` at gimbal lock
    /// (|roll| = 90°).
    pub fn from_matrix(m: &Matrix3<f64>) -> Option<Self> {
        // M = Ry(p) Rx(r) Rz(y)ᵀ: row 1 of M is (−cos r sin y, cos r cos y, −sin r) and
        // column 2 is (−sin p cos r, −sin r, cos p cos r).
        let sr = -m[(1, 2)];
        if sr.abs() > 1.0 - 1e-12 {
            return None;
        }
        let roll = sr.asin();
        let yaw = (-m[(1, 0)]).atan2(m[(1, 1)]);
        let pitch = (-m[(0, 2)]).atan2(m[(2, 2)]);
        Some(Self::new(pitch, roll, yaw))
    }
}

/// Detector geometry: size in pixels and pixel pitch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Detector {
    pub width: u32,
    pub height: u32,
    pub pixel_pitch_mm: f64,
}

/// As a person reads it in a message: `512 x 512 px of 0.021 mm`.
impl std::fmt::Display for Detector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} x {} px of {} mm",
            self.width, self.height, self.pixel_pitch_mm
        )
    }
}

impl Detector {
    /// The largest detector side a camera file may give (docs/spec.md §8.3): 65536 px, four
    /// times today's largest astronomical sensors; beyond it a file is refused, so no
    /// per-pixel structure is ever sized from a header's absurd width.
    pub const MAX_SIDE_PX: u32 = 65_536;

    /// Centred coordinates `x = s − (W−1)/2`, `y = l − (H−1)/2` (docs/spec.md §2).
    #[inline]
    pub fn centred(&self, s: f64, l: f64) -> (f64, f64) {
        (
            s - (self.width as f64 - 1.0) / 2.0,
            l - (self.height as f64 - 1.0) / 2.0,
        )
    }

    /// Inverse of [`Detector::centred`].
    #[inline]
    pub fn uncentred(&self, x: f64, y: f64) -> (f64, f64) {
        (
            x + (self.width as f64 - 1.0) / 2.0,
            y + (self.height as f64 - 1.0) / 2.0,
        )
    }

    /// Half-sizes `(W−1)/2`, `(H−1)/2` used to scale polynomial coordinates.
    pub fn half_size(&self) -> (f64, f64) {
        (
            (self.width as f64 - 1.0) / 2.0,
            (self.height as f64 - 1.0) / 2.0,
        )
    }

    /// The physical extent of the detector in pixel coordinates: the outer pixel edges,
    /// `([−0.5, W−0.5], [−0.5, H−0.5])` (docs/spec.md §2). A centroider reports positions
    /// anywhere in the edge pixels, so every reader and command accepts this extent.
    pub fn extent(&self) -> ([f64; 2], [f64; 2]) {
        (
            [-0.5, self.width as f64 - 0.5],
            [-0.5, self.height as f64 - 0.5],
        )
    }

    /// Whether `(s, l)` lies on the detector's physical [`Detector::extent`] (edges included).
    pub fn on_detector(&self, s: f64, l: f64) -> bool {
        let ([s0, s1], [l0, l1]) = self.extent();
        s >= s0 && s <= s1 && l >= l0 && l <= l1
    }

    /// Whether `(s, l)` lies in the span of pixel centres `[0, W−1] × [0, H−1]`: where the
    /// simulator places centroids (docs/spec.md §7). Input is checked with
    /// [`Detector::on_detector`] instead.
    pub fn contains(&self, s: f64, l: f64) -> bool {
        s >= 0.0 && l >= 0.0 && s <= self.width as f64 - 1.0 && l <= self.height as f64 - 1.0
    }

    /// Focal length in pixels for a focal length in mm.
    pub fn focal_px(&self, focal_mm: f64) -> f64 {
        focal_mm / self.pixel_pitch_mm
    }

    /// The focal-plane grid of docs/spec.md §7: every `step` px plus the last row and column.
    pub fn grid(&self, step: u32) -> Vec<(f64, f64)> {
        let axis = |n: u32| {
            let mut v: Vec<f64> = (0..n)
                .step_by(step.max(1) as usize)
                .map(|i| i as f64)
                .collect();
            if *v.last().unwrap() != (n - 1) as f64 {
                v.push((n - 1) as f64);
            }
            v
        };
        let xs = axis(self.width);
        let ys = axis(self.height);
        let mut out = Vec::with_capacity(xs.len() * ys.len());
        for &l in &ys {
            for &s in &xs {
                out.push((s, l));
            }
        }
        out
    }
}

/// The paper's detector (docs/spec.md §7): 512 × 512, 21 µm.
pub fn paper_detector() -> Detector {
    Detector {
        width: 512,
        height: 512,
        pixel_pitch_mm: 0.021,
    }
}
