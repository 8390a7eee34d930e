//! What the core is told and what it tells: the configuration, one star, the health of a
//! stage and the steps (docs/onboard.md, "The C API"; C: `navcal_onboard.h`).

/// The most Gauss-Newton iterations a stage may run (the history kept per stage).
pub const MAX_ITERATIONS: usize = 50;
/// The most orbit harmonics of the mounting.
pub const MAX_HARMONICS: usize = 2;

/// Which steps run: the external (1), the internal (2), or both in that order (3, the
/// paper's stepwise scheme).
pub const STAGES_EXTERNAL: u32 = 1;
pub const STAGES_INTERNAL: u32 = 2;
pub const STAGES_STEPWISE: u32 = 3;

/// How to calibrate (C: `navcal_onboard_config`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// Detector size, px (the polynomial's scaling).
    pub width: u32,
    pub height: u32,
    /// [`STAGES_EXTERNAL`], [`STAGES_INTERNAL`] or [`STAGES_STEPWISE`].
    pub stages: u32,
    /// Gauss-Newton iteration cap per stage, 1..=[`MAX_ITERATIONS`] (host default 50).
    pub max_iterations: u32,
    /// Tangent σ the residuals are divided by (rad); 1 gives the paper's unit weights.
    pub sigma_t: f64,
    /// Prior σ of each image's attitude error per axis (rad); 0: no attitude term.
    pub attitude_sigma_rad: f64,
    /// ε on the scaled step (host default 1e-9).
    pub step_tolerance: f64,
    /// Converged also when the cost changes by less than this fraction (host 1e-12).
    pub cost_tolerance: f64,
    /// σ gate: after the first pass, a star with a whitened residual beyond `gate_k` times
    /// the previous pass's RMS is rejected; 0 turns the gate off (the host has none).
    pub gate_k: f64,
    /// Orbit period (s) and time of phase 0 (s) of the mounting's harmonics.
    pub orbit_period_s: f64,
    pub orbit_t0_s: f64,
}

impl Config {
    /// The paper's method: stepwise, unit weights, the host's Gauss-Newton defaults.
    pub const fn paper(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            stages: STAGES_STEPWISE,
            max_iterations: 50,
            sigma_t: 1.0,
            attitude_sigma_rad: 0.0,
            step_tolerance: 1e-9,
            cost_tolerance: 1e-12,
            gate_k: 0.0,
            orbit_period_s: 0.0,
            orbit_t0_s: 0.0,
        }
    }
}

/// One identified star (C: `navcal_onboard_star`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Star {
    /// Image the star was seen in: consecutive stars of one image share it (and `q`, `t`).
    pub image: u64,
    /// Reported attitude of the image, scalar-first quaternion (inertial → ADCS).
    pub q: [f64; 4],
    /// Catalogue direction, inertial unit vector (aberration applied by the caller).
    pub v: [f64; 3],
    /// Centroid: sample and line, px.
    pub s: f64,
    pub l: f64,
    /// Time of the image, s (used by the orbit harmonics; otherwise ignored).
    pub t: f64,
}

/// How a stage ended (C: `NAVCAL_ONBOARD_STAGE_*`).
pub const STAGE_NOT_RUN: u32 = 0;
pub const STAGE_RUNNING: u32 = 1;
/// The scaled step was ≤ ε.
pub const STAGE_CONVERGED_STEP: u32 = 2;
/// The cost changed by less than the cost tolerance, or the step predicted a decrease
/// below it once the cost had settled (the host's rules, docs/spec.md §4).
pub const STAGE_CONVERGED_STALL: u32 = 3;
/// The iteration cap was reached (not a failure: the next stage still runs).
pub const STAGE_ITERATION_CAP: u32 = 4;
/// The stage failed; `failure` says why.
pub const STAGE_FAILED: u32 = 5;

/// The health of one stage (C: `navcal_onboard_health`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageHealth {
    /// One of the `STAGE_*` values.
    pub state: u32,
    /// The [`Status`] of a failed stage, 0 otherwise.
    pub failure: i32,
    pub iterations: u32,
    pub passes: u32,
    /// Numerical rank of the last solve's normal matrix (free parameters when full).
    pub rank: u32,
    pub free: u32,
    /// Stars folded in the last pass, rejected by the σ gate, skipped as invalid or behind
    /// the camera.
    pub stars_used: u64,
    pub stars_rejected: u64,
    pub stars_skipped: u64,
    /// Residual rows of the last normals.
    pub rows: u64,
    /// Σ r² (whitened) at the stage's start and at its last normals; RMS per row.
    pub initial_cost: f64,
    pub final_cost: f64,
    pub rms: f64,
    /// Spread of the last solve's scaled Cholesky pivots (the condition of its matrix).
    pub pivot_ratio: f64,
    /// Cost and scaled step of each iteration.
    pub history_cost: [f64; MAX_ITERATIONS],
    pub history_step: [f64; MAX_ITERATIONS],
}

impl StageHealth {
    pub(super) const NEW: Self = Self {
        state: STAGE_NOT_RUN,
        failure: 0,
        iterations: 0,
        passes: 0,
        rank: 0,
        free: 0,
        stars_used: 0,
        stars_rejected: 0,
        stars_skipped: 0,
        rows: 0,
        initial_cost: f64::NAN,
        final_cost: f64::NAN,
        rms: f64::NAN,
        pivot_ratio: f64::NAN,
        history_cost: [f64::NAN; MAX_ITERATIONS],
        history_step: [f64::NAN; MAX_ITERATIONS],
    };

    /// Whether the stage met its stopping rule.
    pub fn converged(&self) -> bool {
        self.state == STAGE_CONVERGED_STEP || self.state == STAGE_CONVERGED_STALL
    }
}

/// The two steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    External,
    Internal,
}
