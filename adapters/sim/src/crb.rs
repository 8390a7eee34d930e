//! The linearised Cramér-Rao bound of the focal-plane map (docs/spec.md §6 map, §7 "What the
//! paper's numbers mean", §4 "Weights", §11), and the covariance the paper's
//! unit-weight estimator actually has under the true noise.
//!
//! **Fisher information.** At the truth (true mounting, the cubic polynomial closest to
//! the true strict model), each star gives two tangent residuals with centroid noise
//! `σ_t = σ_centroid_px / F` per row and, shared by all stars of its image, an attitude
//! rotation ε with prior `N(0, σ_att² I)` (the simulation's `A_rep = exp(−[ε]×)·A_true`).
//! The information of the calibration parameters with every image's ε profiled out is
//! exactly what the estimator accumulates: [`StreamingLinearization`] with
//! [`AttitudeNuisance`] eliminates ε image by image (Schur complement) from the whitened
//! normal matrix. Its inverse is the bound of the parameters; navcal's attitude-aware
//! estimator is the generalised least-squares estimator of this model, so its covariance is
//! that inverse (it attains the bound to first order).
//!
//! **Unit weights (the paper).** The paper's estimator solves `(JᵀJ) δ = −Jᵀr`, whose
//! covariance under the true, per-image correlated noise is the sandwich
//! `(JᵀJ)⁻¹ Jᵀ Σ J (JᵀJ)⁻¹`, `Σ` block diagonal over images with the block
//! `σ_t² I + σ_att² J_ε J_εᵀ`. Per image, `Jᵀ Σ J = σ_t² JᵀJ + σ_att² K Kᵀ` with
//! `K = J_imgᵀ J_ε` (parameters × 3), so it streams image by image in constant memory.
//!
//! **From parameters to the map.** A pixel's ADCS line of sight is `L = Mᵀ normalize(−tx,
//! −ty, 1)`; its angular error is the part of `dL` perpendicular to `L`,
//! `Mᵀ (I − uuᵀ) dv/|v|` for a change `dv = (−dtx, −dty, 0)` of the camera-frame vector and
//! `(∂M/∂θ)ᵀ u` for a mounting change. With `G` that 3 × p Jacobian, the pixel's angular
//! covariance is `G C Gᵀ` and its expected squared error `trace(G C Gᵀ)`; the map's
//! expected RMS is `sqrt(mean over the grid of the trace)`. Its expected maximum (the
//! statistic the paper quotes) has no closed form: it is estimated by drawing parameter
//! errors from `C` (seeded ChaCha8) and taking each draw's worst pixel.
//!
//! **Mounting versus polynomial.** A small rotation of the camera changes the tangents by
//! `δ(1 + tx²)`, `δ tx ty` (pitch, roll) and a linear map (yaw): polynomials the cubic
//! already contains. So a mounting change is (to first order, and to micro-arcseconds at
//! this field) a polynomial change, and the joint Fisher matrix over
//! `[pitch, roll, yaw | polynomial]` is singular in that direction, while the map, which
//! sees only `L`, is not affected by it. [`BoundParameters::Internal`] fixes the mounting at
//! the truth (a full-rank 20 × 20 problem, what the stepwise estimator's internal step
//! estimates after the external step); [`BoundParameters::Joint`] frees all 23 and uses
//! the Jacobi-scaled eigen-decomposition with the unseen directions dropped, which is exact
//! for the map when `G` has no component along them. Both give the same map bound (tested).
//!
//! **Parameters that change with temperature and time** (docs/spec.md §15).
//! [`augmented_covariance`] is the bound of the augmented vector `[mounting | camera |
//! coefficients]`: each row linearised at its own conditions, so a coefficient's column is
//! its base's times the basis value, and the attitude rotations eliminated at the row's
//! mounting. [`augmented_los_jacobian`] is `G` at given conditions, for the map at a time.

use nalgebra::{DMatrix, DVector, SymmetricEigen, Vector3};
use navcal_estimator::{
    EstimationError, Evaluator, Linearization, LocalParameters, Problem, SliceSource,
    StreamingLinearization,
};
use navcal_models::camera::{fit_polynomial, CameraModel, PointingPolynomial};
use navcal_models::dependence::{Conditions, Dependence};
use navcal_models::frames::Mounting;
use navcal_models::problems::{AttitudeNuisance, CalibrationProblem, N_EXTERNAL};
use navcal_models::{ModelError, Observation};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::evaluate::ARCSEC_PER_RAD;
use crate::scenario::Scenario;

/// Errors of a bound computation.
#[derive(Debug, thiserror::Error)]
pub enum CrbError {
    #[error("no observations to compute a bound from")]
    NoObservations,
    #[error("noise model: {0}")]
    Noise(String),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Estimation(#[from] EstimationError),
    #[error("observation {index}: {reason}")]
    Evaluation { index: usize, reason: String },
    #[error(
        "the information matrix is singular ({0}): these observations do not determine the map"
    )]
    Singular(String),
}

/// The true noise of the data (docs/spec.md §7): per-axis centroid σ and per-axis, per-image
/// attitude σ.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    pub centroid_sigma_px: f64,
    pub attitude_sigma_arcsec: f64,
}

impl NoiseModel {
    pub fn from_scenario(s: &Scenario) -> Self {
        Self {
            centroid_sigma_px: s.noise.centroid_sigma_px,
            attitude_sigma_arcsec: s.noise.attitude_sigma_arcsec,
        }
    }

    fn check(&self) -> Result<(), CrbError> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(self.centroid_sigma_px.is_finite() && self.centroid_sigma_px > 0.0) {
            return Err(CrbError::Noise(format!(
                "centroid σ must be > 0 px, got {}",
                self.centroid_sigma_px
            )));
        }
        if !ok(self.attitude_sigma_arcsec) {
            return Err(CrbError::Noise(format!(
                "attitude σ must be >= 0 arcsec, got {}",
                self.attitude_sigma_arcsec
            )));
        }
        Ok(())
    }
}

/// Which parameters the bound treats as unknown.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundParameters {
    /// The polynomial, mounting fixed at the truth (full rank).
    Internal,
    /// Mounting and polynomial (rank deficient by the mounting–polynomial degeneracy).
    Joint,
}

impl BoundParameters {
    fn free(&self, n_params: usize) -> Vec<usize> {
        match self {
            Self::Internal => (N_EXTERNAL..n_params).collect(),
            Self::Joint => (0..n_params).collect(),
        }
    }
}

/// Covariance of a subset of `[pitch, roll, yaw | internal]` (internal units: rad).
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterCovariance {
    /// Indices into the full parameter vector, in the order of `covariance`.
    pub free: Vec<usize>,
    pub names: Vec<String>,
    pub covariance: DMatrix<f64>,
    /// Directions of the scaled information matrix dropped as unseen (0 when full rank).
    pub dropped_directions: usize,
}

/// The polynomial of total degree `degree` closest to `truth` on a 4-px grid: the value
/// the estimator would converge to without noise, where the bound is linearised.
pub fn truth_polynomial(
    truth: &dyn CameraModel,
    degree: u32,
) -> Result<PointingPolynomial, CrbError> {
    Ok(fit_polynomial(truth, degree, 4)?)
}

fn sigma_t(camera: &dyn CameraModel, noise: &NoiseModel) -> f64 {
    noise.centroid_sigma_px / camera.focal_px()
}

fn attitude_rad(noise: &NoiseModel) -> f64 {
    noise.attitude_sigma_arcsec / ARCSEC_PER_RAD
}

/// The Fisher information of the calibration parameters `params` (whitened, per-image
/// attitude rotations with their prior eliminated), at `mounting` and `camera`.
pub fn fisher_information(
    obs: &[Observation],
    mounting: &Mounting,
    camera: &dyn CameraModel,
    noise: &NoiseModel,
    params: BoundParameters,
) -> Result<(Vec<usize>, DMatrix<f64>), CrbError> {
    noise.check()?;
    if obs.is_empty() {
        return Err(CrbError::NoObservations);
    }
    let st = sigma_t(camera, noise);
    let problem = CalibrationProblem::new(camera, st);
    let x = CalibrationProblem::start(mounting, camera);
    let free = params.free(x.len());
    let normals = if noise.attitude_sigma_arcsec > 0.0 {
        let local = AttitudeNuisance::new(noise.attitude_sigma_arcsec, st);
        let mut lin =
            StreamingLinearization::new(&problem, SliceSource::new(obs)).with_local(&local);
        lin.normals(&x, &free)?
    } else {
        let mut lin = StreamingLinearization::new(&problem, SliceSource::new(obs));
        lin.normals(&x, &free)?
    };
    Ok((free, normals.matrix()))
}

/// Inverse of a symmetric positive (semi)definite matrix through its Jacobi-scaled
/// eigen-decomposition. Directions with an eigenvalue below `1e-10` of the largest are
/// dropped (pseudo-inverse); `allow_drop` false makes any such direction an error.
fn scaled_inverse(m: &DMatrix<f64>, allow_drop: bool) -> Result<(DMatrix<f64>, usize), CrbError> {
    let n = m.nrows();
    let s: Vec<f64> = (0..n)
        .map(|i| {
            let d = m[(i, i)];
            if d > 0.0 && d.is_finite() {
                1.0 / d.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    if !m.iter().all(|v| v.is_finite()) {
        return Err(CrbError::Singular("non-finite information".into()));
    }
    let scaled = DMatrix::from_fn(n, n, |a, b| m[(a, b)] * s[a] * s[b]);
    let eig = SymmetricEigen::new(scaled);
    let lmax = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let floor = 1e-10 * lmax;
    let mut dropped = 0;
    let mut inv = DMatrix::zeros(n, n);
    for k in 0..n {
        let l = eig.eigenvalues[k];
        if l.is_nan() || l <= floor {
            dropped += 1;
            continue;
        }
        let u = eig.eigenvectors.column(k);
        inv += (u * u.transpose()) / l;
    }
    if dropped > 0 && !allow_drop {
        return Err(CrbError::Singular(format!(
            "{dropped} of {n} directions unseen (scaled eigenvalue below 1e-10 of the largest)"
        )));
    }
    if lmax <= 0.0 {
        return Err(CrbError::Singular("zero information".into()));
    }
    Ok((
        DMatrix::from_fn(n, n, |a, b| inv[(a, b)] * s[a] * s[b]),
        dropped,
    ))
}

fn names_of(camera: &dyn CameraModel, free: &[usize]) -> Vec<String> {
    let p = CalibrationProblem::new(camera, 1.0).parameters_owned();
    free.iter().map(|&i| p[i].name.clone()).collect()
}

/// The Cramér-Rao bound of the parameters: the inverse Fisher information (with the
/// per-image attitude rotations eliminated). For [`BoundParameters::Joint`] the unseen
/// mounting–polynomial direction is dropped (see the module docs).
pub fn cramer_rao_covariance(
    obs: &[Observation],
    mounting: &Mounting,
    camera: &dyn CameraModel,
    noise: &NoiseModel,
    params: BoundParameters,
) -> Result<ParameterCovariance, CrbError> {
    let (free, fisher) = fisher_information(obs, mounting, camera, noise, params)?;
    let (covariance, dropped) = scaled_inverse(&fisher, params == BoundParameters::Joint)?;
    Ok(ParameterCovariance {
        names: names_of(camera, &free),
        free,
        covariance,
        dropped_directions: dropped,
    })
}

/// The covariance of the paper's unit-weight least-squares estimate under the true noise:
/// `(JᵀJ)⁻¹ Jᵀ Σ J (JᵀJ)⁻¹`, streamed image by image (rows of one image contiguous).
pub fn unit_weight_covariance(
    obs: &[Observation],
    mounting: &Mounting,
    camera: &dyn CameraModel,
    noise: &NoiseModel,
    params: BoundParameters,
) -> Result<ParameterCovariance, CrbError> {
    noise.check()?;
    if obs.is_empty() {
        return Err(CrbError::NoObservations);
    }
    let st = sigma_t(camera, noise);
    let sa = attitude_rad(noise);
    // Unit weights: residuals and Jacobians in raw tangent units.
    let problem = CalibrationProblem::new(camera, 1.0);
    let local = AttitudeNuisance::new(noise.attitude_sigma_arcsec.max(1e-9), 1.0);
    let x = CalibrationProblem::start(mounting, camera);
    let np = x.len();
    let free = params.free(np);
    let nf = free.len();
    let mut h = DMatrix::<f64>::zeros(nf, nf);
    let mut kkt = DMatrix::<f64>::zeros(nf, nf);
    let mut k = DMatrix::<f64>::zeros(nf, 3);
    let mut r = [0.0; 2];
    let mut jac = vec![0.0; 2 * np];
    let mut jl = [0.0; 6];
    let mut jf = DVector::<f64>::zeros(nf);
    let mut group: Option<u64> = None;
    let mut evaluator = problem.prepare(&x).map_err(|e| CrbError::Evaluation {
        index: 0,
        reason: e.0,
    })?;
    let flush = |k: &mut DMatrix<f64>, kkt: &mut DMatrix<f64>| {
        *kkt += &*k * k.transpose();
        k.fill(0.0);
    };
    for (index, o) in obs.iter().enumerate() {
        if group != Some(o.image) {
            flush(&mut k, &mut kkt);
            group = Some(o.image);
        }
        let fail = |e: navcal_estimator::EvalError| CrbError::Evaluation { index, reason: e.0 };
        evaluator.jacobian(o, &mut r, &mut jac).map_err(fail)?;
        local.local_jacobian(&x, o, &mut jl).map_err(fail)?;
        for row in 0..2 {
            for (a, &c) in free.iter().enumerate() {
                jf[a] = jac[row * np + c];
            }
            h.ger(1.0, &jf, &jf, 1.0);
            for e in 0..3 {
                let v = jl[row * 3 + e];
                for a in 0..nf {
                    k[(a, e)] += jf[a] * v;
                }
            }
        }
    }
    flush(&mut k, &mut kkt);
    let meat = &h * (st * st) + &kkt * (sa * sa);
    let (hinv, dropped) = scaled_inverse(&h, params == BoundParameters::Joint)?;
    let covariance = &hinv * meat * &hinv;
    Ok(ParameterCovariance {
        names: names_of(camera, &free),
        free,
        covariance,
        dropped_directions: dropped,
    })
}

/// The 3 × p Jacobian of a pixel's ADCS line-of-sight angular error with respect to the
/// parameters `free` of `[pitch, roll, yaw | internal]`, row-major.
pub fn los_jacobian(
    camera: &dyn CameraModel,
    mounting: &Mounting,
    free: &[usize],
    s: f64,
    l: f64,
) -> Vec<[f64; 3]> {
    let ni = camera.values().len();
    let mut jt = vec![0.0; 2 * ni];
    let t = camera.tangents_with_jacobian(s, l, &mut jt);
    let v = Vector3::new(-t.x, -t.y, 1.0);
    let norm = v.norm();
    let u = v / norm;
    let mt = mounting.matrix().transpose();
    let d = mounting.derivatives();
    free.iter()
        .map(|&c| {
            let e = if c < N_EXTERNAL {
                d[c].transpose() * u
            } else {
                let p = c - N_EXTERNAL;
                let dv = Vector3::new(-jt[p], -jt[ni + p], 0.0);
                mt * ((dv - u * u.dot(&dv)) / norm)
            };
            [e.x, e.y, e.z]
        })
        .collect()
}

/// Statistics of an expected focal-plane error map, arcsec.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoundStats {
    /// `sqrt(mean over the grid of E|e|²)`: the expected map RMS (in the quadratic mean).
    pub rms_arcsec: f64,
    /// Largest per-pixel `sqrt(E|e|²)`.
    pub max_pixel_sigma_arcsec: f64,
    /// Mean over draws of the map RMS (E[RMS], slightly below `rms_arcsec`).
    pub expected_rms_arcsec: f64,
    /// Mean over draws of the map's worst pixel (E[max]).
    pub expected_max_arcsec: f64,
    /// Mean over draws of the map's mean error.
    pub expected_mean_arcsec: f64,
    pub draws: usize,
}

/// The expected focal-plane error map of a parameter covariance, on the grid of docs/spec.md §7.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapBound {
    pub samples: Vec<f64>,
    pub lines: Vec<f64>,
    /// Per-node `sqrt(E|e|²)`, arcsec; row-major with lines outer (as [`crate::evaluate::FocalPlaneMap`]).
    pub sigma_arcsec: Vec<f64>,
    pub stats: BoundStats,
}

/// Propagates `cov` to every pixel of the grid `step` (docs/spec.md §7: 8) of `camera`'s detector,
/// and estimates the expected map statistics from `draws` parameter draws (seeded).
pub fn map_bound(
    cov: &ParameterCovariance,
    camera: &dyn CameraModel,
    mounting: &Mounting,
    step: u32,
    draws: usize,
    seed: u64,
) -> Result<MapBound, CrbError> {
    let d = *camera.detector();
    let grid = d.grid(step);
    let p = cov.free.len();
    // Square root of the covariance (eigen, so a dropped direction is simply absent).
    let eig = SymmetricEigen::new(cov.covariance.clone());
    let mut root = DMatrix::<f64>::zeros(p, p);
    for k in 0..p {
        let l = eig.eigenvalues[k].max(0.0).sqrt();
        for a in 0..p {
            root[(a, k)] = eig.eigenvectors[(a, k)] * l;
        }
    }
    let jacobians: Vec<Vec<[f64; 3]>> = grid
        .iter()
        .map(|&(s, l)| los_jacobian(camera, mounting, &cov.free, s, l))
        .collect();
    // Per pixel trace(G C Gᵀ) = ‖G R‖_F² with C = R Rᵀ.
    let mut sigma = Vec::with_capacity(grid.len());
    for g in &jacobians {
        let mut tr = 0.0;
        for k in 0..p {
            let mut e = [0.0; 3];
            for (a, ga) in g.iter().enumerate() {
                let r = root[(a, k)];
                for c in 0..3 {
                    e[c] += ga[c] * r;
                }
            }
            tr += e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
        }
        sigma.push(tr.sqrt() * ARCSEC_PER_RAD);
    }
    let n = sigma.len() as f64;
    let rms = (sigma.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    let max_pixel = sigma.iter().cloned().fold(0.0, f64::max);

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut sum_rms, mut sum_max, mut sum_mean) = (0.0, 0.0, 0.0);
    let mut z = DVector::<f64>::zeros(p);
    for _ in 0..draws {
        for v in z.iter_mut() {
            *v = rng.sample(StandardNormal);
        }
        let dtheta = &root * &z;
        let (mut s2, mut mx, mut s1) = (0.0f64, 0.0f64, 0.0f64);
        for g in &jacobians {
            let mut e = [0.0; 3];
            for (a, ga) in g.iter().enumerate() {
                for c in 0..3 {
                    e[c] += ga[c] * dtheta[a];
                }
            }
            let m = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt() * ARCSEC_PER_RAD;
            s2 += m * m;
            s1 += m;
            mx = mx.max(m);
        }
        sum_rms += (s2 / n).sqrt();
        sum_max += mx;
        sum_mean += s1 / n;
    }
    let dn = draws.max(1) as f64;
    let mut samples: Vec<f64> = grid.iter().map(|g| g.0).collect();
    samples.sort_by(f64::total_cmp);
    samples.dedup();
    let lines: Vec<f64> = grid.chunks(samples.len()).map(|row| row[0].1).collect();
    Ok(MapBound {
        samples,
        lines,
        sigma_arcsec: sigma,
        stats: BoundStats {
            rms_arcsec: rms,
            max_pixel_sigma_arcsec: max_pixel,
            expected_rms_arcsec: if draws > 0 { sum_rms / dn } else { f64::NAN },
            expected_max_arcsec: if draws > 0 { sum_max / dn } else { f64::NAN },
            expected_mean_arcsec: if draws > 0 { sum_mean / dn } else { f64::NAN },
            draws,
        },
    })
}

/// Both predictions for one data set: the bound (navcal's estimator) and the unit-weight
/// sandwich (the paper's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AccuracyBound {
    pub observations: usize,
    /// Images with at least one observation.
    pub images: usize,
    pub noise: NoiseModel,
    /// Cramér-Rao bound, mounting fixed at the truth (20 polynomial coefficients).
    pub bound: MapBound,
    /// Cramér-Rao bound with the mounting free too (23 parameters, unseen direction dropped).
    pub bound_joint: BoundStats,
    /// Directions dropped in the joint bound.
    pub joint_dropped_directions: usize,
    /// Unit-weight (paper) estimator's predicted map.
    pub unit_weight: MapBound,
}

/// Draws used for the expected-maximum estimates.
pub const DEFAULT_DRAWS: usize = 2000;

/// The bound and the unit-weight prediction of the focal-plane map (grid step 8) for the
/// observations `obs` of a camera whose truth is `truth` (strict) and `mounting`, estimated
/// with a polynomial of `degree`.
pub fn accuracy_bound(
    obs: &[Observation],
    truth: &dyn CameraModel,
    mounting: &Mounting,
    noise: &NoiseModel,
    degree: u32,
    draws: usize,
) -> Result<AccuracyBound, CrbError> {
    let poly = truth_polynomial(truth, degree)?;
    let crb = cramer_rao_covariance(obs, mounting, &poly, noise, BoundParameters::Internal)?;
    let bound = map_bound(&crb, &poly, mounting, 8, draws, 1)?;
    let joint = cramer_rao_covariance(obs, mounting, &poly, noise, BoundParameters::Joint)?;
    let bound_joint = map_bound(&joint, &poly, mounting, 8, draws, 1)?.stats;
    let unit = unit_weight_covariance(obs, mounting, &poly, noise, BoundParameters::Internal)?;
    let unit_weight = map_bound(&unit, &poly, mounting, 8, draws, 2)?;
    let mut images = 0;
    let mut last = None;
    for o in obs {
        if last != Some(o.image) {
            images += 1;
            last = Some(o.image);
        }
    }
    Ok(AccuracyBound {
        observations: obs.len(),
        images,
        noise: *noise,
        bound,
        bound_joint,
        joint_dropped_directions: joint.dropped_directions,
        unit_weight,
    })
}

/// The Cramér-Rao bound of an **augmented** model (docs/spec.md §15): the parameters
/// `[mounting | camera | coefficients]` of a calibration problem whose parameters depend on
/// temperature and time through `dependence`, linearised at `mounting`, `camera` and the
/// coefficient values `coefficients` (the truth), each row evaluated at its own `t`/`temp_c`.
/// The coefficients' Jacobian columns are in the Fisher information beside the base
/// parameters', and the per-image attitude rotations are eliminated at each row's mounting
/// ([`AttitudeNuisance::for_problem`]). `free` indexes that vector; directions the data do
/// not see (the mounting–principal-point near-degeneracy) are dropped as in
/// [`BoundParameters::Joint`]. An attitude σ of 0 gives the bound with the attitude known.
pub fn augmented_covariance(
    obs: &[Observation],
    mounting: &Mounting,
    camera: &dyn CameraModel,
    dependence: &Dependence,
    coefficients: &[f64],
    noise: &NoiseModel,
    free: &[usize],
) -> Result<ParameterCovariance, CrbError> {
    noise.check()?;
    if obs.is_empty() {
        return Err(CrbError::NoObservations);
    }
    let problem =
        CalibrationProblem::new(camera, sigma_t(camera, noise)).with_dependence(dependence)?;
    let x = problem.full_start(
        CalibrationProblem::start(mounting, camera),
        Some(coefficients),
    );
    let normals = if noise.attitude_sigma_arcsec > 0.0 {
        let local = AttitudeNuisance::for_problem(noise.attitude_sigma_arcsec, &problem);
        let mut lin =
            StreamingLinearization::new(&problem, SliceSource::new(obs)).with_local(&local);
        lin.normals(&x, free)?
    } else {
        let mut lin = StreamingLinearization::new(&problem, SliceSource::new(obs));
        lin.normals(&x, free)?
    };
    let (covariance, dropped) = scaled_inverse(&normals.matrix(), true)?;
    let params = problem.parameters_owned();
    Ok(ParameterCovariance {
        names: free.iter().map(|&i| params[i].name.clone()).collect(),
        free: free.to_vec(),
        covariance,
        dropped_directions: dropped,
    })
}

/// [`los_jacobian`] of the augmented model at the conditions `at`: the base columns at the
/// parameters in effect there (`x[..n_base] + Σ cₖ bₖ(at)`), and a coefficient's column its
/// base's times its basis value, `∂L/∂cₖ = ∂L/∂p · bₖ(at)`. `x` is the full vector of
/// `problem` (`[mounting | camera | coefficients]`), `free` indexes it.
pub fn augmented_los_jacobian(
    problem: &CalibrationProblem,
    x: &[f64],
    free: &[usize],
    at: Conditions,
    s: f64,
    l: f64,
) -> Result<Vec<[f64; 3]>, CrbError> {
    let dep = problem.dependence();
    let n_base = problem.n_base();
    let mut b = vec![0.0; dep.coefficients().len()];
    let mut eff = vec![0.0; n_base];
    let fail = |reason: String| CrbError::Evaluation { index: 0, reason };
    dep.effective(x, at, &mut b, &mut eff).map_err(fail)?;
    let camera = problem.camera_at(&eff).map_err(|e| fail(e.0))?;
    let mounting = Mounting::from_array(&eff[..N_EXTERNAL]);
    let all: Vec<usize> = (0..n_base).collect();
    let base = los_jacobian(camera.as_ref(), &mounting, &all, s, l);
    Ok(free
        .iter()
        .map(|&c| {
            if c < n_base {
                base[c]
            } else {
                let k = c - n_base;
                let g = base[dep.coefficients()[k].base];
                [g[0] * b[k], g[1] * b[k], g[2] * b[k]]
            }
        })
        .collect())
}
