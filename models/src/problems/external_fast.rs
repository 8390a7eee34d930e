//! The specialised fold of the external step (docs/spec.md §4, the paper's eq. 14 and 16–21;
//! docs/spec.md §5): the three mounting angles free, the internal model fixed, no per-image nuisance
//! and no robust reweighting. Per star the general path rebuilds the mounting matrix and its
//! three derivatives from the angles (six `sin_cos`), evaluates the internal model's full
//! parameter Jacobian and then keeps three of its columns. Here the mounting and its
//! derivatives are computed once per pass, the attitude matrix once per run of stars with
//! the same quaternion (one image), the internal model gives only its tangents, and the
//! 3×3 normals are summed in registers. Residuals and Jacobian are those of
//! [`CalibrationProblem`]'s `Jacobian` impl (same formulas; `(M A) v` instead of `M (A v)`),
//! so the result equals the general fold to rounding (tested to 1e-12).
//!
//! The same fold answers cost-only passes at any parameter vector (Levenberg–Marquardt's
//! trial points, the scheme's final cost): the residual does not need a Jacobian.

use nalgebra::Matrix3;
use navcal_estimator::{EstimationError, NormalEquations, Problem};

use super::{predicted, CalibrationProblem, Whitening, N_EXTERNAL};
use crate::camera::polynomial::monomials_scaled;
use crate::camera::{CameraModel, PointingPolynomial};
use crate::frames::Mounting;
use crate::observation::Observation;

/// What one pass of the external fold holds fixed: the mounting, its derivatives and the
/// internal model at the pass's parameter vector.
pub struct ExternalFrame {
    m: Matrix3<f64>,
    d: [Matrix3<f64>; 3],
    whitening: Whitening,
    camera: Box<dyn CameraModel>,
}

impl ExternalFrame {
    pub fn new(problem: &CalibrationProblem, x: &[f64]) -> Result<Self, EstimationError> {
        if x.len() != problem.parameters().len() {
            return Err(EstimationError::InvalidInput(format!(
                "parameter vector has {} entries, problem has {}",
                x.len(),
                problem.parameters().len()
            )));
        }
        let mounting = Mounting::from_array(&x[..N_EXTERNAL]);
        let camera = problem
            .camera_at(x)
            .map_err(|e| EstimationError::InvalidInput(e.0))?;
        Ok(Self {
            m: mounting.matrix(),
            d: mounting.derivatives(),
            whitening: problem.whitening(),
            camera,
        })
    }
}

/// Running sums of the external step's normal equations: `N` (upper triangle of the 3×3),
/// `b = Σ Jᵀr`, `Σ r²` and the count, for one batch or a whole pass.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExternalSums {
    /// N00, N01, N02, N11, N12, N22.
    n: [f64; 6],
    b: [f64; 3],
    rtr: f64,
    observations: u64,
}

impl ExternalSums {
    /// Fold a batch of observations; `first_index` is the position of `chunk[0]` in the
    /// pass (an error names an unlabelled observation by it). Without `jacobian` only
    /// `Σ r²` is summed.
    pub fn add(
        &mut self,
        problem: &CalibrationProblem,
        frame: &ExternalFrame,
        chunk: &[Observation],
        first_index: u64,
        jacobian: bool,
    ) -> Result<(), EstimationError> {
        let cam = frame.camera.as_ref();
        // The paper's cubic evaluated inline (its coefficients and scaling hoisted out of the
        // loop); any other model through the trait.
        let cubic = cam
            .as_any()
            .downcast_ref::<PointingPolynomial>()
            .filter(|p| p.degree == 3)
            .map(Cubic::new);
        let (m, d) = (&frame.m, &frame.d);
        let [mut n00, mut n01, mut n02, mut n11, mut n12, mut n22] = self.n;
        let [mut b0, mut b1, mut b2] = self.b;
        let mut rtr = self.rtr;
        // Stars of one image share the quaternion: per image, M·A(q) and (∂M/∂θ)·A(q), so a
        // star costs four matrix-vector products.
        let mut last_q = [f64::NAN; 4];
        let mut ma = Matrix3::zeros();
        let mut da = [Matrix3::zeros(); 3];
        for (k, o) in chunk.iter().enumerate() {
            if o.attitude.q != last_q {
                let a = o.attitude.matrix();
                ma = m * a;
                for c in 0..3 {
                    da[c] = d[c] * a;
                }
                last_q = o.attitude.q;
            }
            let u = ma * o.star;
            let (px, py) = predicted(&u).map_err(|e| EstimationError::Evaluation {
                index: problem.label(o).unwrap_or(first_index + k as u64),
                reason: e.0,
            })?;
            let t = match &cubic {
                Some(c) => c.tangents(o.s, o.l),
                None => cam.tangents(o.s, o.l),
            };
            let [ix, iy] = frame
                .whitening
                .inverse(o)
                .map_err(|e| EstimationError::Evaluation {
                    index: problem.label(o).unwrap_or(first_index + k as u64),
                    reason: e.0,
                })?;
            let r0 = (px - t.x) * ix;
            let r1 = (py - t.y) * iy;
            rtr += r0 * r0 + r1 * r1;
            if jacobian {
                // ∂(−u1/u3)/∂θ = −(u1' u3 − u1 u3')/u3², u' = (∂M/∂θ) A v: as the general path.
                let iz = 1.0 / u.z;
                let mut j0 = [0.0; 3];
                let mut j1 = [0.0; 3];
                for c in 0..3 {
                    let du = da[c] * o.star;
                    j0[c] = -(du.x - u.x * iz * du.z) * iz * ix;
                    j1[c] = -(du.y - u.y * iz * du.z) * iz * iy;
                }
                n00 += j0[0] * j0[0] + j1[0] * j1[0];
                n01 += j0[0] * j0[1] + j1[0] * j1[1];
                n02 += j0[0] * j0[2] + j1[0] * j1[2];
                n11 += j0[1] * j0[1] + j1[1] * j1[1];
                n12 += j0[1] * j0[2] + j1[1] * j1[2];
                n22 += j0[2] * j0[2] + j1[2] * j1[2];
                b0 += j0[0] * r0 + j1[0] * r1;
                b1 += j0[1] * r0 + j1[1] * r1;
                b2 += j0[2] * r0 + j1[2] * r1;
            }
        }
        self.n = [n00, n01, n02, n11, n12, n22];
        self.b = [b0, b1, b2];
        self.rtr = rtr;
        self.observations += chunk.len() as u64;
        Ok(())
    }

    pub fn rtr(&self) -> f64 {
        self.rtr
    }

    /// The normal equations over the three angles (two rows per observation), or with
    /// `jacobian` false only `Σ r²` and the counts (a cost pass: no parameter free).
    pub fn normals(&self, jacobian: bool) -> NormalEquations {
        let mut ne = if jacobian {
            let [n00, n01, n02, n11, n12, n22] = self.n;
            let full = [n00, n01, n02, n01, n11, n12, n02, n12, n22];
            let mut ne = NormalEquations::new(N_EXTERNAL);
            ne.add_dense(&full, &self.b, self.rtr);
            ne
        } else {
            let mut ne = NormalEquations::new(0);
            ne.add_dense(&[], &[], self.rtr);
            ne
        };
        ne.add_counts(self.observations, 2 * self.observations);
        ne
    }
}

/// Whether `free` is exactly the external angles.
pub fn is_external_only(free: &[usize]) -> bool {
    free.len() == N_EXTERNAL && free.iter().enumerate().all(|(k, &i)| i == k)
}

/// The cubic pointing polynomial of eq. 11 in its scaled coordinates, laid out for the
/// inner loop: its coefficients in fixed-size arrays, the monomials of
/// [`monomials_scaled`], the sums of [`PointingPolynomial::tangents`].
struct Cubic {
    /// Half sizes `(W−1)/2`, `(H−1)/2`: the centre offset and the scale (docs/spec.md §2, §3.3).
    h: (f64, f64),
    ax: [f64; 10],
    ay: [f64; 10],
}

impl Cubic {
    fn new(p: &PointingPolynomial) -> Self {
        let mut ax = [0.0; 10];
        let mut ay = [0.0; 10];
        ax.copy_from_slice(&p.ax[..10]);
        ay.copy_from_slice(&p.ay[..10]);
        Self {
            h: p.detector.half_size(),
            ax,
            ay,
        }
    }

    #[inline(always)]
    fn tangents(&self, s: f64, l: f64) -> nalgebra::Vector2<f64> {
        let u = (s - self.h.0) / self.h.0;
        let v = (l - self.h.1) / self.h.1;
        let mut m = [0.0; 10];
        monomials_scaled(3, u, v, &mut m);
        let mut tx = 0.0;
        let mut ty = 0.0;
        for ((m, ax), ay) in m.iter().zip(&self.ax).zip(&self.ay) {
            tx += ax * m;
            ty += ay * m;
        }
        nalgebra::Vector2::new(tx, ty)
    }
}
