//! The calibration problems of docs/spec.md §4, as implementations of the estimator's traits.
//!
//! One parameter vector serves every scheme: `[pitch, roll, yaw | internal model params]`,
//! groups `external` and `internal`. The external step (eq. 14, 16-21) is a solve with the
//! `external` group free, the internal step (eq. 15, 22-25) one with `internal` free, the
//! joint solve frees both. The residual of one star is its predicted tangents from the
//! mounting minus the tangents the internal model gives its centroid:
//! `F = −u1/u3 − tx(s,l)`, `G = −u2/u3 − ty(s,l)`, `u = M(θE) A(q) v`, divided by the
//! tangent-space noise σ_t when weights are given: one σ_t for every row, or each row's own
//! centroid σ ([`Whitening`], docs/spec.md §4 "Weights").

pub mod attitude;
pub mod external_fast;
pub mod internal_fast;

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};

use crate::camera::{CameraModel, DisplayUnit, ModelError};
use crate::dependence::{Conditions, Dependence, ResolvedDependence};
use crate::frames::Mounting;
use crate::observation::Observation;
use navcal_estimator::{EvalError, Evaluator, Parameter, Problem};

pub use attitude::{AttitudeCorrection, AttitudeNuisance};
pub use external_fast::{ExternalFrame, ExternalSums};
pub use internal_fast::CalibrationLinearization;

/// Number of external parameters at the head of the vector.
pub const N_EXTERNAL: usize = 3;

/// How the two residual rows of a star are whitened (docs/spec.md §4 "Weights"): divided
/// by one tangent-space σ_t, or by the row's own centroid σ per axis converted to tangent
/// units as the constant one is (`σ_s/F₀` for the x tangent, `σ_l/F₀` for y: the tangents
/// run along s and l), with σ_t for rows that carry none. The one place the problem, its
/// specialised folds and the attitude nuisance take their weights from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Whitening {
    /// Tangent σ of every row, or of the rows without their own σ when `per_row` is set.
    sigma_t: f64,
    /// Per-row weights: the focal length F₀ (px) converting a row's σ to tangent units,
    /// and whether rows without one fall back to `sigma_t` (else they cannot be evaluated).
    per_row: Option<(f64, bool)>,
}

impl Whitening {
    /// One σ_t for every row (1 = unit weights).
    pub fn constant(sigma_t: f64) -> Self {
        Self {
            sigma_t,
            per_row: None,
        }
    }

    /// Each row by its own centroid σ over `focal_px`; rows without one by `fallback_t`
    /// (tangent units), or an evaluation error without it.
    pub fn per_row(focal_px: f64, fallback_t: Option<f64>) -> Self {
        Self {
            sigma_t: fallback_t.unwrap_or(f64::NAN),
            per_row: Some((focal_px, fallback_t.is_some())),
        }
    }

    /// Whether rows are weighted by their own σ.
    pub fn is_per_row(&self) -> bool {
        self.per_row.is_some()
    }

    /// The constant σ_t (the fallback's with per-row weights; NaN when there is none).
    pub fn sigma_t(&self) -> f64 {
        self.sigma_t
    }

    /// `[1/σ_x, 1/σ_y]` in tangent units for `obs`.
    #[inline]
    pub fn inverse(&self, obs: &Observation) -> Result<[f64; 2], EvalError> {
        match (self.per_row, obs.centroid_sigma_px) {
            (Some((f, _)), Some([ss, sl])) => Ok([f / ss, f / sl]),
            (Some((_, false)), None) => Err(EvalError(
                "the row has no sigma_s, sigma_l to weight it by (give --centroid-sigma-px as the fallback)".into(),
            )),
            _ => {
                let inv = 1.0 / self.sigma_t;
                Ok([inv, inv])
            }
        }
    }
}

/// Star-calibration problem: external angles and an internal camera model.
pub struct CalibrationProblem {
    params: Vec<Parameter>,
    /// What whitens the residuals.
    whitening: Whitening,
    /// The model whose parameter values the internal part of `x` replaces.
    camera: Box<dyn CameraModel>,
    /// The coefficients after `[mounting | camera]` (docs/spec.md §15); empty: constants.
    dependence: Arc<ResolvedDependence>,
}

impl CalibrationProblem {
    /// A problem over `[mounting | camera]`, with residuals divided by `sigma_t`.
    pub fn new(camera: &dyn CameraModel, sigma_t: f64) -> Self {
        Self::whitened(camera, Whitening::constant(sigma_t))
    }

    /// A problem over `[mounting | camera]`, with residuals whitened by `whitening`.
    pub fn whitened(camera: &dyn CameraModel, whitening: Whitening) -> Self {
        let mut params = vec![
            Parameter::new("pitch", "rad", 1e-5, "external"),
            Parameter::new("roll", "rad", 1e-5, "external"),
            Parameter::new("yaw", "rad", 1e-5, "external"),
        ];
        params.extend(camera.parameters());
        Self {
            params,
            whitening,
            camera: camera.clone_box(),
            dependence: Arc::new(ResolvedDependence::default()),
        }
    }

    /// The problem with parameters that depend on temperature and time (docs/spec.md §15):
    /// the coefficients of `dep` follow `[mounting | camera]` in the vector.
    pub fn with_dependence(mut self, dep: &Dependence) -> Result<Self, ModelError> {
        let n_base = N_EXTERNAL + self.camera.parameters().len();
        let base = &self.params[..n_base];
        let display = self.display_units();
        let resolved = ResolvedDependence::new(dep, base, &display[..n_base])?;
        let extra = resolved.parameters(base);
        self.params.truncate(n_base);
        self.params.extend(extra);
        self.dependence = Arc::new(resolved);
        Ok(self)
    }

    /// The resolved dependence (empty when every parameter is a constant).
    pub fn dependence(&self) -> &ResolvedDependence {
        &self.dependence
    }

    /// Whether some parameter depends on temperature or time: the fast folds, which
    /// assume one camera and mounting for every row, do not apply.
    pub fn has_dependence(&self) -> bool {
        !self.dependence.is_empty()
    }

    /// Entries of `[mounting | camera]`, before the coefficients.
    pub fn n_base(&self) -> usize {
        N_EXTERNAL + self.camera.parameters().len()
    }

    /// `x0` of `[mounting | camera]` (e.g. [`CalibrationProblem::start`]) with the
    /// coefficients appended: `coefficients` when given, else zeros (constants).
    pub fn full_start(&self, mut x0: Vec<f64>, coefficients: Option<&[f64]>) -> Vec<f64> {
        let n = self.dependence.coefficients().len();
        x0.truncate(self.n_base());
        match coefficients {
            Some(c) => x0.extend_from_slice(&c[..n]),
            None => x0.extend(std::iter::repeat_n(0.0, n)),
        }
        x0
    }
    /// The starting vector for a mounting and camera.
    pub fn start(mounting: &Mounting, camera: &dyn CameraModel) -> Vec<f64> {
        let mut x = mounting.as_array().to_vec();
        x.extend(camera.values());
        x
    }

    /// How each parameter of the vector is shown to a person: the external angles in
    /// degrees (the calibration's `pitch_deg`, ...), the internal ones as the camera model
    /// files them ([`CameraModel::display_units`]).
    pub fn display_units(&self) -> Vec<DisplayUnit> {
        let mut base: Vec<DisplayUnit> = ["pitch_deg", "roll_deg", "yaw_deg"]
            .into_iter()
            .map(DisplayUnit::degrees)
            .chain(self.camera.display_units())
            .collect();
        let extra = self.dependence.display_units(&base);
        base.extend(extra);
        base
    }

    /// The parameter vector (owned copy).
    pub fn parameters_owned(&self) -> Vec<Parameter> {
        self.params.clone()
    }

    /// The camera model this problem was built for (its values are the start's, not the
    /// iterate's: see [`CalibrationProblem::camera_at`]).
    pub fn camera(&self) -> &dyn CameraModel {
        self.camera.as_ref()
    }

    /// The constant σ_t (see [`Whitening::sigma_t`]).
    pub fn sigma_t(&self) -> f64 {
        self.whitening.sigma_t()
    }

    pub fn whitening(&self) -> Whitening {
        self.whitening
    }

    /// The camera model with the internal part of `x`.
    pub fn camera_at(&self, x: &[f64]) -> Result<Box<dyn CameraModel>, EvalError> {
        let mut cam = self.camera.clone_box();
        cam.set_values(&x[N_EXTERNAL..self.n_base()])
            .map_err(|e| EvalError(e.to_string()))?;
        Ok(cam)
    }

    /// The mounting and camera of the full vector `x` (`[mounting | camera | coefficients]`)
    /// at the conditions `at` (docs/spec.md §15): the constants moved by their dependences;
    /// the error names a condition the dependence needs and `at` lacks.
    pub fn model_at(
        &self,
        x: &[f64],
        at: Conditions,
    ) -> Result<(Mounting, Box<dyn CameraModel>), String> {
        let mut b = vec![0.0; self.dependence.coefficients().len()];
        let mut eff = vec![0.0; self.n_base()];
        self.dependence.effective(x, at, &mut b, &mut eff)?;
        let camera = self.camera_at(&eff).map_err(|e| e.0)?;
        Ok((Mounting::from_array(&eff[..N_EXTERNAL]), camera))
    }
}

/// [`CalibrationProblem`] at one parameter vector: the camera with its internal part, the
/// mounting matrix and its derivatives, and the scratch row of the internal Jacobian (sized
/// for this model, whatever its parameter count).
pub struct CalibrationEvaluator {
    camera: Box<dyn CameraModel>,
    m: Matrix3<f64>,
    d: [Matrix3<f64>; 3],
    whitening: Whitening,
    n_params: usize,
    /// `2 × n_internal`, row-major: `∂t/∂p` of the current star.
    jt: Vec<f64>,
    /// With a dependence: the parameters at each row's conditions.
    varying: Option<Varying>,
}

/// The state of an evaluator whose parameters depend on the conditions (docs/spec.md §15):
/// `x`, the basis values and effective base vector of the last conditions (rows of one
/// image share them, so the camera and mounting are rebuilt once per image).
struct Varying {
    dependence: Arc<ResolvedDependence>,
    x: Vec<f64>,
    basis: Vec<f64>,
    effective: Vec<f64>,
    last: Option<[u64; 2]>,
    external: bool,
    internal: bool,
}

impl CalibrationEvaluator {
    /// Brings the camera and mounting to `obs`'s conditions (no-op for constants).
    #[inline]
    fn condition(&mut self, obs: &Observation) -> Result<(), EvalError> {
        let Some(v) = self.varying.as_mut() else {
            return Ok(());
        };
        let key = [obs.t, obs.temp_c].map(|c| c.map_or(u64::MAX, f64::to_bits));
        if v.last == Some(key) {
            return Ok(());
        }
        let at = Conditions {
            t: obs.t,
            temp_c: obs.temp_c,
        };
        v.dependence
            .effective(&v.x, at, &mut v.basis, &mut v.effective)
            .map_err(EvalError)?;
        if v.external {
            let mounting = Mounting::from_array(&v.effective[..N_EXTERNAL]);
            self.m = mounting.matrix();
            self.d = mounting.derivatives();
        }
        if v.internal {
            self.camera
                .set_values(&v.effective[N_EXTERNAL..])
                .map_err(|e| EvalError(e.to_string()))?;
        }
        v.last = Some(key);
        Ok(())
    }

    /// Camera-frame direction of an observation's star, and the ADCS direction `A v`.
    #[inline]
    fn star_camera(&self, obs: &Observation) -> (Vector3<f64>, Vector3<f64>) {
        let w = obs.star_adcs();
        (self.m * w, w)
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
    type Evaluator<'a> = CalibrationEvaluator;

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        2
    }

    fn prepare(&self, x: &[f64]) -> Result<CalibrationEvaluator, EvalError> {
        if x.len() != self.params.len() {
            return Err(EvalError(format!(
                "parameter vector has {} entries, problem has {}",
                x.len(),
                self.params.len()
            )));
        }
        let mounting = Mounting::from_array(&x[..N_EXTERNAL]);
        let n_base = self.n_base();
        let dep = &self.dependence;
        let varying = (!dep.is_empty()).then(|| Varying {
            dependence: dep.clone(),
            x: x.to_vec(),
            basis: vec![0.0; dep.coefficients().len()],
            effective: vec![0.0; n_base],
            last: None,
            external: (0..N_EXTERNAL).any(|i| dep.touches(i)),
            internal: (N_EXTERNAL..n_base).any(|i| dep.touches(i)),
        });
        Ok(CalibrationEvaluator {
            camera: self.camera_at(x)?,
            m: mounting.matrix(),
            d: mounting.derivatives(),
            whitening: self.whitening,
            n_params: self.params.len(),
            jt: vec![0.0; 2 * (n_base - N_EXTERNAL)],
            varying,
        })
    }

    fn label(&self, obs: &Observation) -> Option<u64> {
        (obs.line > 0).then_some(obs.line)
    }
}

impl Evaluator<Observation> for CalibrationEvaluator {
    fn residuals(&mut self, obs: &Observation, r: &mut [f64]) -> Result<(), EvalError> {
        self.condition(obs)?;
        let (u, _) = self.star_camera(obs);
        let (px, py) = predicted(&u)?;
        let t = self.camera.tangents(obs.s, obs.l);
        let [ix, iy] = self.whitening.inverse(obs)?;
        r[0] = (px - t.x) * ix;
        r[1] = (py - t.y) * iy;
        Ok(())
    }

    fn jacobian(
        &mut self,
        obs: &Observation,
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        self.condition(obs)?;
        let np = self.n_params;
        let ni = self.jt.len() / 2;
        let (u, w) = self.star_camera(obs);
        let (px, py) = predicted(&u)?;
        // Internal part: −∂t/∂p, copied into the Jacobian rows.
        let jt = &mut self.jt[..];
        let t = self.camera.tangents_with_jacobian(obs.s, obs.l, jt);
        let [ix, iy] = self.whitening.inverse(obs)?;
        r[0] = (px - t.x) * ix;
        r[1] = (py - t.y) * iy;
        // External part: ∂(−u1/u3)/∂θ = −(u1' u3 − u1 u3')/u3², u' = (∂M/∂θ) w.
        let iz = 1.0 / u.z;
        for k in 0..N_EXTERNAL {
            let du = self.d[k] * w;
            jac[k] = -(du.x - u.x * iz * du.z) * iz * ix;
            jac[np + k] = -(du.y - u.y * iz * du.z) * iz * iy;
        }
        for p in 0..ni {
            jac[N_EXTERNAL + p] = -jt[p] * ix;
            jac[np + N_EXTERNAL + p] = -jt[ni + p] * iy;
        }
        // The coefficients: their base's column times the basis value (docs/spec.md §15).
        if let Some(v) = &self.varying {
            let nb = N_EXTERNAL + ni;
            for (k, c) in v.dependence.coefficients().iter().enumerate() {
                jac[nb + k] = jac[c.base] * v.basis[k];
                jac[np + nb + k] = jac[np + c.base] * v.basis[k];
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::registry::to_fields;
    use crate::camera::{Pinhole, PointingPolynomial, StrictCamera};
    use crate::frames::paper_detector;

    #[test]
    fn display_units_are_the_file_fields_and_their_values() {
        let strict = StrictCamera::paper_truth();
        let pinhole = Pinhole::new(paper_detector(), 2100.0, 1.5, -0.5);
        // Every parameter of a camera-file model is shown as its file field holds it.
        for cam in [&strict as &dyn CameraModel, &pinhole] {
            let fields = to_fields(cam).unwrap();
            let units = cam.display_units();
            assert_eq!(units.len(), cam.parameters().len());
            for (u, v) in units.iter().zip(cam.values()) {
                let (_, filed) = fields
                    .iter()
                    .find(|(k, _)| *k == u.field)
                    .unwrap_or_else(|| panic!("{} is not a field of {}", u.field, cam.kind()));
                assert!(
                    (u.show(v) - filed).abs() <= 1e-15 * filed.abs().max(1e-300),
                    "{}: {} vs {filed}",
                    u.field,
                    u.show(v)
                );
            }
        }
        let phi = &strict.display_units()[3];
        assert_eq!((phi.field.as_str(), phi.unit.as_str()), ("phi_deg", "deg"));
        assert!((phi.show(strict.values()[3]) - 9e-4).abs() < 1e-18);
        let poly = PointingPolynomial::new(paper_detector(), 3).unwrap();
        let units = poly.display_units();
        assert_eq!(units.len(), 20);
        assert_eq!(
            (units[13].field.as_str(), units[13].unit.as_str()),
            ("ay[3]", "rad")
        );
        let problem = CalibrationProblem::new(&strict, 1.0);
        let all = problem.display_units();
        assert_eq!(all.len(), problem.parameters().len());
        assert_eq!(all[1].field, "roll_deg");
        assert!((all[1].show(1.0) - 57.29577951308232).abs() < 1e-12);
    }
}
