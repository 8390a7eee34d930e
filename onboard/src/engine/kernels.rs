//! The numerics of one stage that need no star: the Gauss-Newton iteration and its stopping
//! rule (the host's `GaussNewtonSteps`), the attitude nuisance's Jacobian, the orbit
//! harmonics, the prior, the RMS and the configuration check (docs/onboard.md).

use super::config::{
    Config, StageHealth, MAX_HARMONICS, MAX_ITERATIONS, STAGE_CONVERGED_STALL,
    STAGE_CONVERGED_STEP, STAGE_ITERATION_CAP,
};
use crate::linalg::{scaled_solve, sym, Conditioning, Normals, Square};
use crate::polynomial::Scaling;
use crate::rotation::{mul, skew, Mat3, Vec3};
use crate::status::Status;

/// What one Gauss-Newton iteration decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Verdict {
    Continue,
    Stop(u32),
}

/// One Gauss-Newton iteration on `n` (the host's `GaussNewtonSteps::next_iter`): the step
/// `−N⁻¹b`, its size in units of `scale`, the stage's history, and the stopping rule.
pub(super) fn gauss_newton<const N: usize>(
    cfg: &Config,
    h: &mut StageHealth,
    prev_cost: &mut f64,
    n: &Normals<N>,
    scale: f64,
) -> Result<([f64; N], Verdict), Status> {
    let it = h.iterations as usize;
    h.rows = n.rows;
    h.final_cost = n.rtr;
    h.rms = rms(n.rtr, n.rows);
    if it == 0 {
        h.initial_cost = n.rtr;
        if n.rows < N as u64 {
            return Err(Status::TooFewStars);
        }
    }
    let cost = n.rtr;
    if !cost.is_finite() {
        return Err(Status::NotFinite);
    }
    let prev = *prev_cost;
    let stalled = prev.is_finite() && (prev - cost).abs() <= cfg.cost_tolerance * prev.abs();
    *prev_cost = cost;
    let neg = n.atb.map(|v| -v);
    let (dx, cond): ([f64; N], Conditioning) =
        scaled_solve(&n.ata, &neg).ok_or(Status::Singular)?;
    h.pivot_ratio = cond.pivot_ratio;
    h.rank = cond.rank;
    let size = dx
        .iter()
        .map(|d| (d / scale.max(f64::MIN_POSITIVE)).abs())
        .fold(0.0, f64::max);
    if let (Some(c), Some(s)) = (h.history_cost.get_mut(it), h.history_step.get_mut(it)) {
        *c = cost;
        *s = size;
    }
    h.iterations = h.iterations.saturating_add(1);
    // The host's third rule (`GaussNewtonSteps`): the step predicts a negligible decrease
    // −(2bᵀΔ + ΔᵀNΔ) while the cost has settled (moved by ≤ 1e-9 of itself), reported as
    // a stall: the cost has stopped moving.
    let predicted = predicted_reduction(n, &dx);
    let settled = prev.is_finite() && (prev - cost).abs() <= SETTLED_COST * cost.abs();
    let negligible = predicted.abs() <= cfg.cost_tolerance * cost.abs() && settled;
    let verdict = if size <= cfg.step_tolerance {
        Verdict::Stop(STAGE_CONVERGED_STEP)
    } else if negligible || stalled {
        Verdict::Stop(STAGE_CONVERGED_STALL)
    } else if h.iterations >= cfg.max_iterations {
        Verdict::Stop(STAGE_ITERATION_CAP)
    } else {
        Verdict::Continue
    };
    Ok((dx, verdict))
}

/// The host's `SETTLED_COST` (navcal-estimator's Gauss-Newton).
const SETTLED_COST: f64 = 1e-9;

/// `−(2 bᵀΔ + ΔᵀNΔ)`: the cost decrease the linear model predicts for the step `dx` (`N`
/// is stored as its upper triangle: [`sym`] reads it whole).
fn predicted_reduction<const N: usize>(n: &Normals<N>, dx: &[f64; N]) -> f64 {
    let mut lin = 0.0;
    let mut quad = 0.0;
    for (a, (b, da)) in n.atb.iter().zip(dx).enumerate() {
        lin += b * da;
        let row: f64 = dx
            .iter()
            .enumerate()
            .map(|(c, dc)| sym(&n.ata, a, c) * dc)
            .sum();
        quad += da * row;
    }
    -(2.0 * lin + quad)
}

#[inline(always)]
pub(super) fn set<const N: usize>(m: &mut Square<N>, i: usize, j: usize, v: f64) {
    if let Some(x) = m.get_mut(i).and_then(|r| r.get_mut(j)) {
        *x = v;
    }
}

/// `∂r/∂ε` of the attitude nuisance (navcal-models' `AttitudeNuisance`):
/// `∂u/∂ε = −M [w]×`, through the tangent's derivative, whitened.
pub(super) fn local_jacobian(m: &Mat3, w: &Vec3, u: &Vec3, iw: f64) -> [[f64; 3]; 2] {
    let p = mul(m, &skew(w));
    let du = p.map(|row| row.map(|v| -v));
    let iz = 1.0 / u[2];
    let mut out = [[0.0; 3]; 2];
    for k in 0..3 {
        let d = [
            du[0].get(k).copied().unwrap_or(f64::NAN),
            du[1].get(k).copied().unwrap_or(f64::NAN),
            du[2].get(k).copied().unwrap_or(f64::NAN),
        ];
        if let Some(x) = out[0].get_mut(k) {
            *x = -(d[0] - u[0] * iz * d[2]) * iz * iw;
        }
        if let Some(y) = out[1].get_mut(k) {
            *y = -(d[1] - u[1] * iz * d[2]) * iz * iw;
        }
    }
    out
}

/// `cos kθ, sin kθ` for k = 1, 2 at time `t`, `θ = 2π (t − t0)/P` (the host's basis,
/// its order of operations).
pub(super) fn harmonics(cfg: &Config, t: f64) -> [f64; 2 * MAX_HARMONICS] {
    let tau = core::f64::consts::TAU;
    let arg = |k: f64| k * tau * (t - cfg.orbit_t0_s) / cfg.orbit_period_s;
    [
        libm::cos(arg(1.0)),
        libm::sin(arg(1.0)),
        libm::cos(arg(2.0)),
        libm::sin(arg(2.0)),
    ]
}

pub(super) fn prior_information(cfg: &Config) -> f64 {
    let s = cfg.attitude_sigma_rad;
    if s > 0.0 {
        1.0 / (s * s)
    } else {
        0.0
    }
}

pub(super) fn rms(rtr: f64, rows: u64) -> f64 {
    if rows == 0 {
        return f64::NAN;
    }
    libm::sqrt(rtr / rows as f64)
}

pub(super) fn check_config(cfg: &Config, harmonics: usize) -> Result<Scaling, Status> {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let ok = positive(cfg.sigma_t)
        && cfg.attitude_sigma_rad.is_finite()
        && cfg.attitude_sigma_rad >= 0.0
        && cfg.step_tolerance.is_finite()
        && cfg.step_tolerance >= 0.0
        && cfg.cost_tolerance.is_finite()
        && cfg.cost_tolerance >= 0.0
        && cfg.gate_k.is_finite()
        && cfg.gate_k >= 0.0
        && (1..=MAX_ITERATIONS as u32).contains(&cfg.max_iterations)
        && (1..=3).contains(&cfg.stages)
        && (harmonics == 0 || (positive(cfg.orbit_period_s) && cfg.orbit_t0_s.is_finite()));
    if !ok {
        return Err(Status::BadConfig);
    }
    Scaling::new(cfg.width, cfg.height).ok_or(Status::BadConfig)
}
