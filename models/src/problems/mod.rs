//! The calibration problems of SPEC §4, as implementations of the estimator's traits.
//!
//! One parameter vector serves every scheme: `[pitch, roll, yaw | internal model params]`,
//! groups `external` and `internal`. The external step (eq. 14, 16-21) is a solve with the
//! `external` group free, the internal step (eq. 15, 22-25) one with `internal` free, the
//! joint solve frees both. The residual of one star is its predicted tangents from the
//! mounting minus the tangents the internal model gives its centroid:
//! `F = −u1/u3 − tx(s,l)`, `G = −u2/u3 − ty(s,l)`, `u = M(θE) A(q) v`, divided by the
//! tangent-space noise σ_t when weights are given.

pub mod attitude;
pub mod external_fast;
pub mod internal_fast;

use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

use nalgebra::{Matrix3, Vector3};

use crate::camera::CameraModel;
use crate::frames::Mounting;
use crate::observation::Observation;
use navcal_estimator::{EvalError, Jacobian, Parameter, Problem};

pub use attitude::AttitudeNuisance;
pub use external_fast::{ExternalFrame, ExternalSums};
pub use internal_fast::CalibrationLinearization;

/// Number of external parameters at the head of the vector.
pub const N_EXTERNAL: usize = 3;

/// The internal parameter values a camera instance was built for, and the instance.
pub type CachedCamera = Arc<(Vec<f64>, Box<dyn CameraModel>)>;

/// Star-calibration problem: external angles and an internal camera model.
pub struct CalibrationProblem {
    params: Vec<Parameter>,
    /// Tangent-space standard deviation that whitens residuals (1 = unit weights).
    sigma_t: f64,
    /// The camera at the last `x` seen (per-observation evaluation must not rebuild it).
    cache: RwLock<CachedCamera>,
    /// Identifies this problem in the per-thread evaluation cache.
    id: u64,
}

static NEXT_PROBLEM_ID: AtomicU64 = AtomicU64::new(1);

/// What one thread's per-observation evaluations reuse while `x` does not change: the camera
/// at the internal part, the mounting and its derivatives at the angles. Per thread, not
/// behind the shared lock: a read lock and an `Arc` clone per observation are atomic writes
/// to one cache line, which two threads folding at once bounce between their cores.
struct Evaluation {
    problem: u64,
    internal: Vec<f64>,
    camera: Box<dyn CameraModel>,
    angles: [f64; 3],
    m: Matrix3<f64>,
    d: [Matrix3<f64>; 3],
}

thread_local! {
    static EVALUATION: RefCell<Option<Evaluation>> = const { RefCell::new(None) };
}

impl CalibrationProblem {
    /// A problem over `[mounting | camera]`, with residuals divided by `sigma_t`.
    pub fn new(camera: &dyn CameraModel, sigma_t: f64) -> Self {
        let mut params = vec![
            Parameter::new("pitch", "rad", 1e-5, "external"),
            Parameter::new("roll", "rad", 1e-5, "external"),
            Parameter::new("yaw", "rad", 1e-5, "external"),
        ];
        params.extend(camera.parameters());
        let values = camera.values();
        Self {
            params,
            sigma_t,
            cache: RwLock::new(Arc::new((values, camera.clone_box()))),
            id: NEXT_PROBLEM_ID.fetch_add(1, Ordering::Relaxed),
        }
    }

    /// The starting vector for a mounting and camera.
    pub fn start(mounting: &Mounting, camera: &dyn CameraModel) -> Vec<f64> {
        let mut x = mounting.as_array().to_vec();
        x.extend(camera.values());
        x
    }

    /// The parameter vector (owned copy).
    pub fn parameters_owned(&self) -> Vec<Parameter> {
        self.params.clone()
    }

    pub fn parameters_len(&self) -> usize {
        self.params.len()
    }

    /// Kind of the internal model (`polynomial`, `strict`, `pinhole`).
    pub fn camera_kind(&self) -> &'static str {
        self.cache.read().expect("camera cache poisoned").1.kind()
    }

    pub(crate) fn label_of(&self, obs: &Observation) -> Option<u64> {
        (obs.line > 0).then_some(obs.line)
    }

    pub fn sigma_t(&self) -> f64 {
        self.sigma_t
    }

    /// The camera model with the internal part of `x`.
    pub fn camera_at(&self, x: &[f64]) -> Result<CachedCamera, EvalError> {
        let internal = &x[N_EXTERNAL..];
        {
            let c = self.cache.read().expect("camera cache poisoned");
            if c.0.as_slice() == internal {
                return Ok(c.clone());
            }
        }
        let mut cam = self
            .cache
            .read()
            .expect("camera cache poisoned")
            .1
            .clone_box();
        cam.set_values(internal)
            .map_err(|e| EvalError(e.to_string()))?;
        let fresh = Arc::new((internal.to_vec(), cam));
        *self.cache.write().expect("camera cache poisoned") = fresh.clone();
        Ok(fresh)
    }

    /// Run `f` with this thread's camera, mounting matrix and mounting derivatives at `x`,
    /// building them only when `x` changed since this thread's last call.
    fn with_evaluation<R>(
        &self,
        x: &[f64],
        f: impl FnOnce(&dyn CameraModel, &Matrix3<f64>, &[Matrix3<f64>; 3]) -> R,
    ) -> Result<R, EvalError> {
        let internal = &x[N_EXTERNAL..];
        let angles = [x[0], x[1], x[2]];
        EVALUATION.with(|cell| {
            let mut slot = cell.borrow_mut();
            let camera_ok =
                matches!(&*slot, Some(e) if e.problem == self.id && e.internal == internal);
            if !camera_ok {
                let cam = self.camera_at(x)?;
                let mounting = Mounting::from_array(&angles);
                *slot = Some(Evaluation {
                    problem: self.id,
                    internal: internal.to_vec(),
                    camera: cam.1.clone_box(),
                    angles,
                    m: mounting.matrix(),
                    d: mounting.derivatives(),
                });
            }
            let e = slot.as_mut().expect("just set");
            if e.angles != angles {
                let mounting = Mounting::from_array(&angles);
                e.angles = angles;
                e.m = mounting.matrix();
                e.d = mounting.derivatives();
            }
            Ok(f(e.camera.as_ref(), &e.m, &e.d))
        })
    }

    /// Camera-frame direction of an observation's star, and the ADCS direction `A v`.
    #[inline]
    fn star_camera(m: &Matrix3<f64>, obs: &Observation) -> (Vector3<f64>, Vector3<f64>) {
        let w = obs.star_adcs();
        (m * w, w)
    }
}

/// Predicted tangents of a camera-frame direction, with a check that it is in front.
#[inline]
pub(crate) fn predicted(u: &Vector3<f64>) -> Result<(f64, f64), EvalError> {
    if u.z <= 1e-6 {
        return Err(EvalError(format!(
            "star is not in front of the camera with these angles (u3 = {:.3e})",
            u.z
        )));
    }
    Ok((-u.x / u.z, -u.y / u.z))
}

impl Problem for CalibrationProblem {
    type Obs = Observation;

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        2
    }

    fn residuals(&self, x: &[f64], obs: &Observation, r: &mut [f64]) -> Result<(), EvalError> {
        self.with_evaluation(x, |cam, m, _| {
            let (u, _) = Self::star_camera(m, obs);
            let (px, py) = predicted(&u)?;
            let t = cam.tangents(obs.s, obs.l);
            r[0] = (px - t.x) / self.sigma_t;
            r[1] = (py - t.y) / self.sigma_t;
            Ok(())
        })?
    }

    fn label(&self, obs: &Observation) -> Option<u64> {
        (obs.line > 0).then_some(obs.line)
    }
}

impl Jacobian for CalibrationProblem {
    fn jacobian(
        &self,
        x: &[f64],
        obs: &Observation,
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        let np = self.params.len();
        let ni = np - N_EXTERNAL;
        self.with_evaluation(x, |cam, m, d| {
            let (u, w) = Self::star_camera(m, obs);
            let (px, py) = predicted(&u)?;
            // Internal part: −∂t/∂p, written straight into the Jacobian rows.
            let mut jt = [0.0f64; 64];
            let jt = &mut jt[..2 * ni];
            let t = cam.tangents_with_jacobian(obs.s, obs.l, jt);
            r[0] = (px - t.x) / self.sigma_t;
            r[1] = (py - t.y) / self.sigma_t;
            let inv = 1.0 / self.sigma_t;
            // External part: ∂(−u1/u3)/∂θ = −(u1' u3 − u1 u3')/u3², u' = (∂M/∂θ) w.
            let iz = 1.0 / u.z;
            for k in 0..N_EXTERNAL {
                let du = d[k] * w;
                jac[k] = -(du.x - u.x * iz * du.z) * iz * inv;
                jac[np + k] = -(du.y - u.y * iz * du.z) * iz * inv;
            }
            for p in 0..ni {
                jac[N_EXTERNAL + p] = -jt[p] * inv;
                jac[np + N_EXTERNAL + p] = -jt[ni + p] * inv;
            }
            Ok(())
        })?
    }
}
