//! Test problems that are not cameras: an exponential-decay curve fit, a rotation fit with
//! chordal residuals, a rank-deficient line fit and a grouped problem with per-group
//! offsets (for the Schur elimination).
#![allow(dead_code)]

use nalgebra::{Matrix3, Vector3};
use navcal_estimator::{EvalError, Evaluator, LocalParameters, Parameter, Problem};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Largest |a − b| / max(|b|, floor) over two slices.
pub fn max_rel(a: &[f64], b: &[f64], floor: f64) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(floor))
        .fold(0.0, f64::max)
}

/// Check a problem's Jacobian against central differences at `x` for every observation.
pub fn check_jacobian<P: Problem>(p: &P, x: &[f64], data: &[P::Obs], tol: f64) {
    let nr = p.n_rows();
    let np = x.len();
    let mut r = vec![0.0; nr];
    let mut jac = vec![0.0; nr * np];
    let mut rp = vec![0.0; nr];
    let mut rm = vec![0.0; nr];
    for obs in data {
        p.jacobian(x, obs, &mut r, &mut jac).unwrap();
        for c in 0..np {
            let h = 1e-6 * p.parameters()[c].scale;
            let mut xp = x.to_vec();
            let mut xm = x.to_vec();
            xp[c] += h;
            xm[c] -= h;
            p.residuals(&xp, obs, &mut rp).unwrap();
            p.residuals(&xm, obs, &mut rm).unwrap();
            for row in 0..nr {
                let fd = (rp[row] - rm[row]) / (2.0 * h);
                let an = jac[row * np + c];
                assert!(
                    (fd - an).abs() <= tol * (1.0 + an.abs()),
                    "d r{row} / d {}: analytic {an}, central difference {fd}",
                    p.parameters()[c].name
                );
            }
        }
    }
}

/// The test problems have no per-pass state: their evaluator is the problem and `x`, and
/// each problem writes its residuals as an override of `Problem::residuals` (which the
/// evaluator calls, so a problem using `At` must override it) and its Jacobian in
/// [`Pointwise`].
pub struct At<'a, P> {
    problem: &'a P,
    x: Vec<f64>,
}

impl<'a, P> At<'a, P> {
    pub fn new(problem: &'a P, x: &[f64]) -> Self {
        Self {
            problem,
            x: x.to_vec(),
        }
    }
}

/// The Jacobian of a stateless test problem at `x`.
pub trait Pointwise: Problem {
    fn jacobian_at(
        &self,
        x: &[f64],
        obs: &Self::Obs,
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError>;
}

impl<P: Pointwise> Evaluator<P::Obs> for At<'_, P> {
    fn residuals(&mut self, obs: &P::Obs, r: &mut [f64]) -> Result<(), EvalError> {
        self.problem.residuals(&self.x, obs, r)
    }

    fn jacobian(&mut self, obs: &P::Obs, r: &mut [f64], jac: &mut [f64]) -> Result<(), EvalError> {
        self.problem.jacobian_at(&self.x, obs, r, jac)
    }
}

// ---------------------------------------------------------------------------------------

/// y = a·exp(−k t) + c.
pub struct DecayFit {
    params: Vec<Parameter>,
}

impl DecayFit {
    pub fn new() -> Self {
        Self {
            params: vec![
                Parameter::new("amplitude", "1", 1.0, "model"),
                Parameter::new("rate", "1/s", 1.0, "model"),
                Parameter::new("offset", "1", 1.0, "background"),
            ],
        }
    }

    pub fn model(x: &[f64], t: f64) -> f64 {
        x[0] * (-x[1] * t).exp() + x[2]
    }

    /// `n` samples on t ∈ [0, 5] with Gaussian noise `sigma`.
    pub fn data(truth: &[f64], n: usize, sigma: f64, seed: u64) -> Vec<(f64, f64)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 1.0).unwrap();
        (0..n)
            .map(|i| {
                let t = 5.0 * i as f64 / (n - 1) as f64;
                (t, Self::model(truth, t) + sigma * noise.sample(&mut rng))
            })
            .collect()
    }
}

impl Problem for DecayFit {
    type Obs = (f64, f64);
    type Evaluator<'a> = At<'a, Self>;

    fn prepare(&self, x: &[f64]) -> Result<At<'_, Self>, EvalError> {
        Ok(At::new(self, x))
    }

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        1
    }

    fn residuals(&self, x: &[f64], obs: &(f64, f64), r: &mut [f64]) -> Result<(), EvalError> {
        r[0] = Self::model(x, obs.0) - obs.1;
        Ok(())
    }
}

impl Pointwise for DecayFit {
    fn jacobian_at(
        &self,
        x: &[f64],
        obs: &(f64, f64),
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        let e = (-x[1] * obs.0).exp();
        r[0] = x[0] * e + x[2] - obs.1;
        jac[0] = e;
        jac[1] = -x[0] * obs.0 * e;
        jac[2] = 1.0;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------

/// R(α, β, γ) = Rz(γ) Ry(β) Rx(α), residual `R s − b` (3 rows) for pairs (s, b).
pub struct RotationFit {
    params: Vec<Parameter>,
}

pub fn rx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}
pub fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
pub fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}
fn drx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s)
}
fn dry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s)
}
fn drz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0)
}

impl RotationFit {
    pub fn new() -> Self {
        Self {
            params: vec![
                Parameter::new("alpha", "rad", 1e-3, "rotation"),
                Parameter::new("beta", "rad", 1e-3, "rotation"),
                Parameter::new("gamma", "rad", 1e-3, "rotation"),
            ],
        }
    }

    pub fn rotation(x: &[f64]) -> Matrix3<f64> {
        rz(x[2]) * ry(x[1]) * rx(x[0])
    }

    /// ∂R/∂θ_k.
    pub fn derivatives(x: &[f64]) -> [Matrix3<f64>; 3] {
        [
            rz(x[2]) * ry(x[1]) * drx(x[0]),
            rz(x[2]) * dry(x[1]) * rx(x[0]),
            drz(x[2]) * ry(x[1]) * rx(x[0]),
        ]
    }

    /// `n` unit source vectors within `half_angle` of +z, targets `R s` perturbed by
    /// tangent noise `sigma` (rad) and renormalised.
    pub fn data(
        truth: &[f64],
        n: usize,
        half_angle: f64,
        sigma: f64,
        seed: u64,
    ) -> Vec<([f64; 3], [f64; 3])> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let r = Self::rotation(truth);
        (0..n)
            .map(|_| {
                let th = half_angle * rng.gen::<f64>().sqrt();
                let ph = 2.0 * std::f64::consts::PI * rng.gen::<f64>();
                let s = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                let b = r * s;
                let e = Vector3::new(
                    noise.sample(&mut rng),
                    noise.sample(&mut rng),
                    noise.sample(&mut rng),
                );
                let e = (e - b * b.dot(&e)) * sigma;
                let b = (b + e).normalize();
                ([s.x, s.y, s.z], [b.x, b.y, b.z])
            })
            .collect()
    }
}

impl Problem for RotationFit {
    type Obs = ([f64; 3], [f64; 3]);
    type Evaluator<'a> = At<'a, Self>;

    fn prepare(&self, x: &[f64]) -> Result<At<'_, Self>, EvalError> {
        Ok(At::new(self, x))
    }

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        3
    }

    fn residuals(&self, x: &[f64], obs: &Self::Obs, r: &mut [f64]) -> Result<(), EvalError> {
        let v = Self::rotation(x) * Vector3::from(obs.0) - Vector3::from(obs.1);
        r.copy_from_slice(v.as_slice());
        Ok(())
    }
}

impl Pointwise for RotationFit {
    fn jacobian_at(
        &self,
        x: &[f64],
        obs: &Self::Obs,
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        self.residuals(x, obs, r)?;
        let s = Vector3::from(obs.0);
        let d = Self::derivatives(x);
        for (k, dk) in d.iter().enumerate() {
            let col = dk * s;
            for row in 0..3 {
                jac[row * 3 + k] = col[row];
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------

/// y = slope_a·t + slope_b·t + intercept: two identical columns.
pub struct DegenerateLine {
    params: Vec<Parameter>,
}

impl DegenerateLine {
    pub fn new() -> Self {
        Self {
            params: vec![
                Parameter::new("slope_a", "1", 1.0, "line"),
                Parameter::new("slope_b", "1", 1.0, "line"),
                Parameter::new("intercept", "1", 1.0, "line"),
            ],
        }
    }
}

impl Problem for DegenerateLine {
    type Obs = (f64, f64);
    type Evaluator<'a> = At<'a, Self>;

    fn prepare(&self, x: &[f64]) -> Result<At<'_, Self>, EvalError> {
        Ok(At::new(self, x))
    }

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        1
    }

    fn residuals(&self, x: &[f64], obs: &(f64, f64), r: &mut [f64]) -> Result<(), EvalError> {
        r[0] = (x[0] + x[1]) * obs.0 + x[2] - obs.1;
        Ok(())
    }
}

impl Pointwise for DegenerateLine {
    fn jacobian_at(
        &self,
        x: &[f64],
        obs: &(f64, f64),
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        self.residuals(x, obs, r)?;
        jac[0] = obs.0;
        jac[1] = obs.0;
        jac[2] = 1.0;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------

/// Grouped decay: y = a·exp(−k t) + l_g·(1 + t/5), with an unknown per-group offset `l_g`
/// (the local parameter, linear in the residual) observed with prior information.
#[derive(Clone, Copy, Debug)]
pub struct GroupedObs {
    pub group: u64,
    pub t: f64,
    pub y: f64,
}

pub struct GroupedDecay {
    params: Vec<Parameter>,
    pub prior_info: f64,
}

impl GroupedDecay {
    pub fn new(prior_info: f64) -> Self {
        Self {
            params: vec![
                Parameter::new("amplitude", "1", 1.0, "model"),
                Parameter::new("rate", "1/s", 1.0, "model"),
            ],
            prior_info,
        }
    }

    pub fn local_shape(t: f64) -> f64 {
        1.0 + t / 5.0
    }

    pub fn data(
        truth: &[f64],
        groups: usize,
        per_group: usize,
        sigma: f64,
        seed: u64,
    ) -> Vec<GroupedObs> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let mut out = Vec::new();
        for g in 0..groups {
            let offset = 0.3 * noise.sample(&mut rng);
            for i in 0..per_group {
                let t = 5.0 * (i as f64 + rng.gen::<f64>()) / per_group as f64;
                let y = truth[0] * (-truth[1] * t).exp()
                    + offset * Self::local_shape(t)
                    + sigma * noise.sample(&mut rng);
                out.push(GroupedObs {
                    group: g as u64,
                    t,
                    y,
                });
            }
        }
        out
    }
}

impl Problem for GroupedDecay {
    type Obs = GroupedObs;
    type Evaluator<'a> = At<'a, Self>;

    fn prepare(&self, x: &[f64]) -> Result<At<'_, Self>, EvalError> {
        Ok(At::new(self, x))
    }

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        1
    }

    fn residuals(&self, x: &[f64], o: &GroupedObs, r: &mut [f64]) -> Result<(), EvalError> {
        r[0] = x[0] * (-x[1] * o.t).exp() - o.y;
        Ok(())
    }
}

impl Pointwise for GroupedDecay {
    fn jacobian_at(
        &self,
        x: &[f64],
        o: &GroupedObs,
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        let e = (-x[1] * o.t).exp();
        r[0] = x[0] * e - o.y;
        jac[0] = e;
        jac[1] = -x[0] * o.t * e;
        Ok(())
    }
}

impl LocalParameters<GroupedObs> for GroupedDecay {
    fn n_local(&self) -> usize {
        1
    }

    fn group(&self, o: &GroupedObs) -> u64 {
        o.group
    }

    fn local_jacobian(&self, _x: &[f64], o: &GroupedObs, jl: &mut [f64]) -> Result<(), EvalError> {
        jl[0] = Self::local_shape(o.t);
        Ok(())
    }

    fn prior_information(&self) -> Vec<f64> {
        vec![self.prior_info]
    }
}

/// The same grouped problem with every group's offset an ordinary parameter
/// (`[a, k, l_0, …, l_{G−1}]`), for the explicit joint solve.
pub struct GroupedExplicit {
    params: Vec<Parameter>,
}

impl GroupedExplicit {
    pub fn new(groups: usize) -> Self {
        let mut params = vec![
            Parameter::new("amplitude", "1", 1.0, "model"),
            Parameter::new("rate", "1/s", 1.0, "model"),
        ];
        for g in 0..groups {
            params.push(Parameter::new(format!("offset{g}"), "1", 1.0, "local"));
        }
        Self { params }
    }
}

impl Problem for GroupedExplicit {
    type Obs = GroupedObs;
    type Evaluator<'a> = At<'a, Self>;

    fn prepare(&self, x: &[f64]) -> Result<At<'_, Self>, EvalError> {
        Ok(At::new(self, x))
    }

    fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    fn n_rows(&self) -> usize {
        1
    }

    fn residuals(&self, x: &[f64], o: &GroupedObs, r: &mut [f64]) -> Result<(), EvalError> {
        r[0] = x[0] * (-x[1] * o.t).exp()
            + x[2 + o.group as usize] * GroupedDecay::local_shape(o.t)
            - o.y;
        Ok(())
    }
}

impl Pointwise for GroupedExplicit {
    fn jacobian_at(
        &self,
        x: &[f64],
        o: &GroupedObs,
        r: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), EvalError> {
        self.residuals(x, o, r)?;
        jac.iter_mut().for_each(|v| *v = 0.0);
        let e = (-x[1] * o.t).exp();
        jac[0] = e;
        jac[1] = -x[0] * o.t * e;
        jac[2 + o.group as usize] = GroupedDecay::local_shape(o.t);
        Ok(())
    }
}
