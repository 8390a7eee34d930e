//! The per-image attitude error as a nuisance rotation (docs/spec.md §4 "Weights", §9
//! `--attitude-sigma-arcsec`). The reported attitude is `A_rep = exp(−[ε]×)·A_true`, so the
//! true one is `A_true ≈ (I + [ε]×)·A_rep` and a star's camera direction is
//! `u = M (I + [ε]×) w`, `w = A_rep v`, giving `∂u/∂ε = −M [w]×`.
//!
//! ε is common to the stars of one image and eliminated image by image (Schur complement in
//! the estimator), with the prior `ε ~ N(0, σ_att² I)`. The prior is what separates ε from the
//! mounting: a free rotation per image would absorb any mounting change (the same rotation in
//! every image), leaving the mounting unobservable. With the prior, the mounting is the part
//! of the rotation common to all images and ε the zero-mean scatter around it.
//!
//! After the solve the eliminated ε of each image is recovered by back-substitution
//! ([`navcal_estimator::LocalEstimate`]); [`AttitudeNuisance::correction`] says what its three
//! numbers mean: the corrected attitude `A_true ≈ exp([ε]×)·A_rep` and ε per ADCS axis with
//! its 1-σ, in arcseconds (docs/spec.md §8.7).

use nalgebra::Vector3;

use crate::frames::{exp_so3, skew, Attitude, Mounting};
use crate::observation::Observation;
use navcal_estimator::{EvalError, LocalEstimate, LocalParameters};

const ARCSEC_PER_RAD: f64 = 180.0 * 3600.0 / std::f64::consts::PI;

/// The estimated attitude error of one image (docs/spec.md §8.7).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeCorrection {
    pub image: u64,
    /// The reported attitude corrected by ε, `exp([ε]×)·A(q_reported)`, its quaternion of
    /// the reported one's sign.
    pub corrected: Attitude,
    /// ε per ADCS axis, arcsec (`A_reported = exp(−[ε]×)·A_true`).
    pub correction_arcsec: [f64; 3],
    /// Formal 1-σ of each component of ε, arcsec.
    pub sigma_arcsec: [f64; 3],
    /// Observation rows of the image that entered the estimate.
    pub rows: u64,
}

use std::sync::Arc;

use super::{CalibrationProblem, Whitening, N_EXTERNAL};
use crate::dependence::{Conditions, ResolvedDependence};

pub struct AttitudeNuisance {
    /// Prior σ per axis, rad.
    pub sigma_rad: f64,
    /// What whitens the residual rows (the problem's).
    pub whitening: Whitening,
    /// The problem's dependence, when the mounting varies with the row's conditions.
    dependence: Option<Arc<ResolvedDependence>>,
}

impl AttitudeNuisance {
    /// With residual rows whitened by one tangent-space σ `sigma_t`.
    pub fn new(sigma_arcsec: f64, sigma_t: f64) -> Self {
        Self::whitened(sigma_arcsec, Whitening::constant(sigma_t))
    }

    /// With residual rows whitened as the problem's are ([`CalibrationProblem::whitening`]).
    ///
    /// [`CalibrationProblem::whitening`]: super::CalibrationProblem::whitening
    pub fn whitened(sigma_arcsec: f64, whitening: Whitening) -> Self {
        Self {
            sigma_rad: (sigma_arcsec / 3600.0).to_radians(),
            whitening,
            dependence: None,
        }
    }

    /// The nuisance of `problem`'s rows: its whitening, and its mounting at each row's
    /// conditions when the mounting depends on them (docs/spec.md §15).
    pub fn for_problem(sigma_arcsec: f64, problem: &CalibrationProblem) -> Self {
        let dep = problem.dependence();
        let mut out = Self::whitened(sigma_arcsec, problem.whitening());
        if (0..N_EXTERNAL).any(|i| dep.touches(i)) {
            out.dependence = Some(Arc::new(dep.clone()));
        }
        out
    }
}

impl AttitudeNuisance {
    /// What an image's recovered local estimate (ε in rad, its covariance in rad²) means.
    pub fn correction(&self, e: &LocalEstimate<Observation>) -> AttitudeCorrection {
        let eps = Vector3::new(e.delta[0], e.delta[1], e.delta[2]);
        let reported = e.first.attitude;
        let mut corrected = Attitude::from_matrix(&(exp_so3(&eps) * reported.matrix()));
        let dot: f64 = (0..4).map(|k| corrected.q[k] * reported.q[k]).sum();
        if dot < 0.0 {
            corrected.q.iter_mut().for_each(|v| *v = -*v);
        }
        AttitudeCorrection {
            image: e.group,
            corrected,
            correction_arcsec: [0, 1, 2].map(|k| eps[k] * ARCSEC_PER_RAD),
            sigma_arcsec: [0, 1, 2].map(|k| e.covariance[k * 3 + k].sqrt() * ARCSEC_PER_RAD),
            rows: e.observations,
        }
    }
}

impl LocalParameters<Observation> for AttitudeNuisance {
    fn n_local(&self) -> usize {
        3
    }

    fn group(&self, obs: &Observation) -> u64 {
        obs.image
    }

    fn local_jacobian(
        &self,
        x: &[f64],
        obs: &Observation,
        jl: &mut [f64],
    ) -> Result<(), EvalError> {
        let m = match &self.dependence {
            None => Mounting::from_array(&x[..N_EXTERNAL]).matrix(),
            Some(dep) => {
                let at = Conditions {
                    t: obs.t,
                    temp_c: obs.temp_c,
                };
                let mut b = vec![0.0; dep.coefficients().len()];
                let mut eff = vec![0.0; dep.n_base()];
                dep.effective(x, at, &mut b, &mut eff).map_err(EvalError)?;
                Mounting::from_array(&eff[..N_EXTERNAL]).matrix()
            }
        };
        let w = obs.star_adcs();
        let u = m * w;
        if u.z <= 1e-6 {
            return Err(EvalError("star is not in front of the camera".into()));
        }
        let du = -(m * skew(&w)); // 3×3: column k = ∂u/∂ε_k
        let iz = 1.0 / u.z;
        let [ix, iy] = self.whitening.inverse(obs)?;
        for k in 0..3 {
            let d = du.column(k);
            jl[k] = -(d.x - u.x * iz * d.z) * iz * ix;
            jl[3 + k] = -(d.y - u.y * iz * d.z) * iz * iy;
        }
        Ok(())
    }

    fn prior_information(&self) -> Vec<f64> {
        vec![1.0 / (self.sigma_rad * self.sigma_rad); 3]
    }
}
