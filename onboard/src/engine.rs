//! The stepwise calibration as a state machine fed one star at a time (docs/onboard.md, the
//! paper's eqs. 14-25, docs/spec.md §4-§5): the external step (mounting angles, and their
//! orbit harmonics when configured) by Gauss-Newton over passes, then the internal step
//! (the pointing polynomial) by the shared-block linear solve, optionally with the per-image
//! attitude nuisance eliminated image by image (Schur complement). The caller replays its
//! stored stars once per pass: `begin_pass`, `add_star` for each, `end_pass`, until
//! `end_pass` says [`Status::Done`].
//!
//! Start, step, stopping rule and scaling are the host's (`navcal calibrate`): the
//! Gauss-Newton of navcal-estimator's `solver` (step `−N⁻¹b` by the scaled Cholesky, stop
//! when the step in units of each parameter's scale is ≤ ε or the cost stalls, an iteration
//! cap that ends the stage without failing the scheme), the external fold of navcal-models'
//! `problems::external_fast`, the internal block of `problems::internal_fast` (answered at
//! later iterates without another pass), the general fold with the Schur complement of
//! navcal-estimator's `linearization` when the attitude term or a dependence is on.

use crate::linalg::{scaled_solve, sym, Conditioning, Normals, Spd, Square};
use crate::polynomial::{degree_of, dot, Scaling};
use crate::rotation::{apply, attitude, mounting, mul, skew, Mat3, Vec3};
use crate::status::Status;

/// The most Gauss-Newton iterations a stage may run (the history kept per stage).
pub const MAX_ITERATIONS: usize = 50;
/// The most orbit harmonics of the mounting.
pub const MAX_HARMONICS: usize = 2;
/// A star is in front of the camera when `u3 > MIN_U3` (the host's rule).
const MIN_U3: f64 = 1e-6;
/// Scale of a mounting angle and its harmonic coefficients (rad), and of a polynomial
/// coefficient (rad): the units the stopping rule measures steps in (the host's).
const EXTERNAL_SCALE: f64 = 1e-5;
const INTERNAL_SCALE: f64 = 1e-6;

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
/// The cost changed by less than the cost tolerance.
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
    const NEW: Self = Self {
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

/// What one Gauss-Newton iteration decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Verdict {
    Continue,
    Stop(u32),
}

/// `Σ w m mᵀ` (upper triangle), the two right-hand sides `Σ w m r_k`, `Σ w r²`, the counts,
/// and the coefficients `a0` the residuals were taken at (navcal-estimator's
/// `SharedBlockNormals`, navcal-models' `internal_fast`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Block<const NT: usize> {
    g: Square<NT>,
    c: [[f64; NT]; 2],
    rtr: f64,
    observations: u64,
    a0: [[f64; NT]; 2],
}

/// One image's attitude block being eliminated: `H_ll = Σ J_lᵀJ_l + prior`,
/// `H_gl = Σ J_gᵀJ_l`, `b_l = Σ J_lᵀ r` (navcal-estimator's `Schur`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Group<const N: usize> {
    key: Option<u64>,
    hll: Square<3>,
    hgl: [[f64; 3]; N],
    bl: [f64; 3],
    rows: u32,
}

impl<const N: usize> Group<N> {
    const fn new(prior: f64) -> Self {
        Self {
            key: None,
            hll: [[prior, 0.0, 0.0], [0.0, prior, 0.0], [0.0, 0.0, prior]],
            hgl: [[0.0; 3]; N],
            bl: [0.0; 3],
            rows: 0,
        }
    }

    #[inline(always)]
    fn add_row(&mut self, acc: &mut Normals<N>, jg: &[f64; N], jl: &[f64; 3], r: f64) {
        acc.add_row(jg, r, 1.0);
        for (a, (hrow, bl)) in self.hll.iter_mut().zip(self.bl.iter_mut()).enumerate() {
            let wa = jl.get(a).copied().unwrap_or(f64::NAN);
            for (h, jb) in hrow.iter_mut().zip(jl.iter()) {
                *h += wa * jb;
            }
            *bl += wa * r;
            for (hg, jgv) in self.hgl.iter_mut().zip(jg.iter()) {
                if let Some(slot) = hg.get_mut(a) {
                    *slot += wa * jgv;
                }
            }
        }
        self.rows = self.rows.saturating_add(1);
    }

    /// Eliminate the group from `acc` (rows of a group whose block cannot be factored stay
    /// unreduced, as on the host), then start the next one.
    fn flush(&mut self, acc: &mut Normals<N>, prior: f64) {
        if self.rows > 0 {
            if let Some(h) = Spd::new(&self.hll) {
                let x = self.hgl.map(|row| h.solve(&row));
                let y = h.solve(&self.bl);
                let mut dn = [[0.0; N]; N];
                for (dn_row, hg) in dn.iter_mut().zip(self.hgl.iter()) {
                    for (v, xb) in dn_row.iter_mut().zip(x.iter()) {
                        *v = hg[0] * xb[0] + hg[1] * xb[1] + hg[2] * xb[2];
                    }
                }
                let db = self
                    .hgl
                    .map(|hg| hg[0] * y[0] + hg[1] * y[1] + hg[2] * y[2]);
                let dr = self.bl[0] * y[0] + self.bl[1] * y[1] + self.bl[2] * y[2];
                acc.subtract(&dn, &db, dr);
            }
        }
        *self = Self::new(prior);
    }
}

/// What the stars of the current image share: the attitude, and for the fast folds the
/// products with the mounting (one image: one quaternion, one time).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Frame {
    key: [u64; 5],
    a: Mat3,
    m: Mat3,
    d: [Mat3; 3],
    ma: Mat3,
    da: [Mat3; 3],
    /// Basis values of the harmonics at the image's time: cos 1θ, sin 1θ, cos 2θ, sin 2θ.
    basis: [f64; 2 * MAX_HARMONICS],
    /// The angles `m` and `d` are of.
    mounting_at: Option<[f64; 3]>,
}

/// The calibration state: `NT` polynomial terms per axis, `N2 = 2·NT` internal parameters,
/// `NE = 3 + 6H` external parameters (the angles and `H` orbit harmonics of each). Its size
/// is fixed at compile time (docs/onboard.md gives it per configuration).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibrator<const NT: usize, const N2: usize, const NE: usize> {
    cfg: Config,
    scaling: Scaling,
    /// `1/σ_t` (the rows' whitening) and `1/σ_t²` (the block's weight), as the host forms them.
    weights: [f64; 2],
    ext: [f64; NE],
    coef: [[f64; NT]; 2],
    step: Option<Step>,
    in_pass: bool,
    prev_cost: f64,
    /// Whitened RMS per row of the previous pass (the σ gate's scale); NaN before it.
    prev_rms: f64,
    ne: Normals<NE>,
    ni: Normals<N2>,
    block: Block<NT>,
    ge: Group<NE>,
    gi: Group<N2>,
    frame: Frame,
    health: Health,
}

/// The health of both stages.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Health {
    external: StageHealth,
    internal: StageHealth,
}

impl Health {
    fn of(&self, step: Step) -> &StageHealth {
        match step {
            Step::External => &self.external,
            Step::Internal => &self.internal,
        }
    }

    fn of_mut(&mut self, step: Step) -> &mut StageHealth {
        match step {
            Step::External => &mut self.external,
            Step::Internal => &mut self.internal,
        }
    }
}

/// The degree-`d` configurations without harmonics (`Calibrator<NT, 2·NT, 3>`).
pub type Degree1 = Calibrator<3, 6, 3>;
pub type Degree2 = Calibrator<6, 12, 3>;
pub type Degree3 = Calibrator<10, 20, 3>;
pub type Degree4 = Calibrator<15, 30, 3>;
pub type Degree5 = Calibrator<21, 42, 3>;
/// The paper's cubic with one and two orbit harmonics of each mounting angle.
pub type Degree3Orbit1 = Calibrator<10, 20, 9>;
pub type Degree3Orbit2 = Calibrator<10, 20, 15>;

impl<const NT: usize, const N2: usize, const NE: usize> Calibrator<NT, N2, NE> {
    /// Sizes that are not a polynomial of degree 1..=5 or an external vector of 0..=2
    /// harmonics do not compile.
    const SIZES_OK: () =
        assert!(degree_of(NT).is_some() && N2 == 2 * NT && matches!(NE, 3 | 9 | 15));
    /// Harmonics per angle (`NE = 3 + 6H`).
    pub const HARMONICS: usize = match NE {
        9 => 1,
        15 => 2,
        _ => 0,
    };

    /// A state that calibrates nothing yet (its step is set by [`Calibrator::reset`]): a
    /// constant, so a state can be placed in its buffer without a copy on the stack.
    pub const EMPTY: Self = Self {
        cfg: Config::paper(2, 2),
        scaling: Scaling { hx: 0.5, hy: 0.5 },
        weights: [1.0, 1.0],
        ext: [0.0; NE],
        coef: [[0.0; NT]; 2],
        step: None,
        in_pass: false,
        prev_cost: f64::NAN,
        prev_rms: f64::NAN,
        ne: Normals::ZERO,
        ni: Normals::ZERO,
        block: Block {
            g: [[0.0; NT]; NT],
            c: [[0.0; NT]; 2],
            rtr: 0.0,
            observations: 0,
            a0: [[0.0; NT]; 2],
        },
        ge: Group::new(0.0),
        gi: Group::new(0.0),
        frame: Frame {
            key: [u64::MAX; 5],
            a: [[0.0; 3]; 3],
            m: [[0.0; 3]; 3],
            d: [[[0.0; 3]; 3]; 3],
            ma: [[0.0; 3]; 3],
            da: [[[0.0; 3]; 3]; 3],
            basis: [0.0; 2 * MAX_HARMONICS],
            mounting_at: None,
        },
        health: Health {
            external: StageHealth::NEW,
            internal: StageHealth::NEW,
        },
    };

    /// A calibration from the start `mounting` (rad), polynomial coefficients `ax`, `ay`
    /// and harmonic coefficients `orbit` (host order: `pitch.cos1, pitch.sin1, …, roll…`).
    pub fn new(
        cfg: Config,
        mounting: [f64; 3],
        ax: [f64; NT],
        ay: [f64; NT],
        orbit: &[f64],
    ) -> Result<Self, Status> {
        let mut out = Self::EMPTY;
        out.reset(cfg, mounting, &ax, &ay, orbit)?;
        Ok(out)
    }

    /// [`Calibrator::new`] in place: this state starts the calibration afresh (an error
    /// leaves it finished, so every later call is refused).
    pub fn reset(
        &mut self,
        cfg: Config,
        mounting: [f64; 3],
        ax: &[f64; NT],
        ay: &[f64; NT],
        orbit: &[f64],
    ) -> Result<(), Status> {
        let () = Self::SIZES_OK;
        self.step = None;
        let scaling = check_config(&cfg, Self::HARMONICS)?;
        let mut ext = [0.0; NE];
        for (dst, v) in ext.iter_mut().zip(mounting.iter().chain(orbit.iter())) {
            *dst = *v;
        }
        if orbit.len() != NE.saturating_sub(3)
            || !ext
                .iter()
                .chain(ax.iter())
                .chain(ay.iter())
                .all(|v| v.is_finite())
        {
            return Err(Status::BadConfig);
        }
        let step = if cfg.stages & STAGES_EXTERNAL != 0 {
            Step::External
        } else {
            Step::Internal
        };
        let prior = prior_information(&cfg);
        self.cfg = cfg;
        self.scaling = scaling;
        self.weights = [1.0 / cfg.sigma_t, 1.0 / (cfg.sigma_t * cfg.sigma_t)];
        self.ext = ext;
        self.coef = [*ax, *ay];
        self.in_pass = false;
        self.prev_cost = f64::NAN;
        self.prev_rms = f64::NAN;
        self.ne = Normals::ZERO;
        self.ni = Normals::ZERO;
        self.block.a0 = [*ax, *ay];
        self.ge = Group::new(prior);
        self.gi = Group::new(prior);
        self.frame.key = [u64::MAX; 5];
        self.frame.mounting_at = None;
        self.health.external = StageHealth::NEW;
        self.health.internal = StageHealth::NEW;
        self.start_stage(step);
        Ok(())
    }

    fn start_stage(&mut self, step: Step) {
        self.step = Some(step);
        self.prev_cost = f64::NAN;
        let h = self.health.of_mut(step);
        *h = StageHealth::NEW;
        h.state = STAGE_RUNNING;
        h.free = match step {
            Step::External => NE as u32,
            Step::Internal => N2 as u32,
        };
    }

    /// The step under way, `None` when the calibration is finished.
    pub fn step(&self) -> Option<Step> {
        self.step
    }

    /// The health of a stage.
    pub fn health(&self, step: Step) -> &StageHealth {
        self.health.of(step)
    }

    /// The current mounting angles and harmonic coefficients (rad), host order.
    pub fn external(&self) -> &[f64; NE] {
        &self.ext
    }

    /// The current polynomial coefficients `(ax, ay)` on the scaled coordinates.
    pub fn coefficients(&self) -> (&[f64; NT], &[f64; NT]) {
        (&self.coef[0], &self.coef[1])
    }

    /// The external stage's last normal equations (the matrix its formal σ come from).
    pub fn external_normals(&self) -> &Normals<NE> {
        &self.ne
    }

    /// The internal stage's last normal equations (`[ax | ay]` order).
    pub fn internal_normals(&self) -> &Normals<N2> {
        &self.ni
    }

    fn general(&self) -> bool {
        self.cfg.attitude_sigma_rad > 0.0 || Self::HARMONICS > 0
    }

    /// Start a pass over the stored stars at the current iterate.
    pub fn begin_pass(&mut self) -> Status {
        if self.in_pass || self.step.is_none() {
            return Status::BadState;
        }
        self.in_pass = true;
        // Only the stage under way starts afresh: the other's last normals stay readable.
        match self.step {
            Some(Step::External) => self.ne = Normals::ZERO,
            _ => self.ni = Normals::ZERO,
        }
        self.block.g = [[0.0; NT]; NT];
        self.block.c = [[0.0; NT]; 2];
        self.block.rtr = 0.0;
        self.block.observations = 0;
        self.block.a0 = self.coef;
        let prior = prior_information(&self.cfg);
        self.ge = Group::new(prior);
        self.gi = Group::new(prior);
        self.frame.key = [u64::MAX; 5];
        if let Some(step) = self.step {
            let h = self.health.of_mut(step);
            h.stars_used = 0;
            h.stars_rejected = 0;
            h.stars_skipped = 0;
        }
        Status::Ok
    }

    /// Fold one star into the pass. A skipped star (invalid, behind the camera, beyond the
    /// σ gate) is counted in the stage's health and reported by its status; the pass goes on.
    pub fn add_star(&mut self, star: &Star) -> Status {
        let Some(step) = self.step.filter(|_| self.in_pass) else {
            return Status::BadState;
        };
        let status = match self.fold(step, star) {
            Ok(()) => Status::Ok,
            Err(s) => s,
        };
        let h = self.health.of_mut(step);
        match status {
            Status::Ok => h.stars_used = h.stars_used.saturating_add(1),
            Status::Rejected => h.stars_rejected = h.stars_rejected.saturating_add(1),
            _ => h.stars_skipped = h.stars_skipped.saturating_add(1),
        }
        status
    }

    /// The shared quantities of the star's image (recomputed when `q` or `t` changes).
    fn frame_for(&mut self, star: &Star) -> Result<(), Status> {
        let key = [
            star.q[0].to_bits(),
            star.q[1].to_bits(),
            star.q[2].to_bits(),
            star.q[3].to_bits(),
            if Self::HARMONICS > 0 {
                star.t.to_bits()
            } else {
                0
            },
        ];
        let k = &self.frame.key;
        // Element by element: `==` on the arrays calls `bcmp`, a sixth of a star's time.
        if key[0] == k[0] && key[1] == k[1] && key[2] == k[2] && key[3] == k[3] && key[4] == k[4] {
            return Ok(());
        }
        let a = attitude(&star.q).ok_or(Status::BadStar)?;
        let mut eff = [self.ext[0], self.ext[1], self.ext[2]];
        if Self::HARMONICS > 0 {
            if !star.t.is_finite() {
                return Err(Status::BadStar);
            }
            self.frame.basis = harmonics(&self.cfg, star.t);
            // eff_c = θ_c + Σ_k c_ck b_k, summed in the host's coefficient order.
            for (c, e) in eff.iter_mut().enumerate() {
                for (k, b) in self
                    .frame
                    .basis
                    .iter()
                    .take(2 * Self::HARMONICS)
                    .enumerate()
                {
                    let i = 3 + c * 2 * Self::HARMONICS + k;
                    *e += self.ext.get(i).copied().unwrap_or(f64::NAN) * b;
                }
            }
        }
        // Constant angles: the pass's mounting (six sines and cosines once per pass, not
        // per image).
        if Self::HARMONICS > 0 || self.frame.mounting_at != Some(eff) {
            (self.frame.m, self.frame.d) = mounting(&eff);
            self.frame.mounting_at = Some(eff);
        }
        self.frame.a = a;
        if !self.general() {
            self.frame.ma = mul(&self.frame.m, &a);
            if self.step == Some(Step::External) {
                let d = self.frame.d;
                self.frame.da = d.map(|dc| mul(&dc, &a));
            }
        }
        self.frame.key = key;
        Ok(())
    }

    fn fold(&mut self, step: Step, star: &Star) -> Result<(), Status> {
        let finite = star.q.iter().chain(star.v.iter()).all(|v| v.is_finite())
            && star.s.is_finite()
            && star.l.is_finite();
        let vn = star.v[0] * star.v[0] + star.v[1] * star.v[1] + star.v[2] * star.v[2];
        if !finite || vn.is_nan() || vn <= 0.0 {
            return Err(Status::BadStar);
        }
        self.frame_for(star)?;
        let general = self.general();
        let iw = self.weights[0];
        let mono = self.scaling.monomials::<NT>(star.s, star.l);
        let t = [dot(&self.coef[0], &mono), dot(&self.coef[1], &mono)];
        let f = &self.frame;
        // The fast folds take (M A) v, the general one M (A v): as the host's paths.
        let (u, w) = if general {
            let w = apply(&f.a, &star.v);
            (apply(&f.m, &w), w)
        } else {
            (apply(&f.ma, &star.v), star.v)
        };
        if u[2].is_nan() || u[2] <= MIN_U3 {
            return Err(Status::BehindCamera);
        }
        let (px, py) = (-u[0] / u[2], -u[1] / u[2]);
        let r = [(px - t[0]) * iw, (py - t[1]) * iw];
        self.gate(&r)?;
        let jl = if self.cfg.attitude_sigma_rad > 0.0 {
            Some(local_jacobian(&f.m, &w, &u, iw))
        } else {
            None
        };
        match (step, general) {
            (Step::External, false) => self.fold_external_fast(&u, &star.v, &r, iw),
            (Step::External, true) => self.fold_external(star.image, &u, &w, &r, jl.as_ref(), iw),
            (Step::Internal, false) => self.fold_block(&mono, [px - t[0], py - t[1]]),
            (Step::Internal, true) => self.fold_internal(star.image, &mono, &r, jl.as_ref(), iw),
        }
        Ok(())
    }

    /// The σ gate: after the first pass, a star beyond `gate_k` previous-pass RMS is out.
    fn gate(&self, r: &[f64; 2]) -> Result<(), Status> {
        let k = self.cfg.gate_k;
        if k > 0.0 && self.prev_rms.is_finite() {
            let limit = k * self.prev_rms;
            if r[0].abs() > limit || r[1].abs() > limit {
                return Err(Status::Rejected);
            }
        }
        Ok(())
    }

    /// The external fold of navcal-models' `external_fast`: both rows of a star summed
    /// before they are added, as the host's fold does.
    fn fold_external_fast(&mut self, u: &Vec3, v: &Vec3, r: &[f64; 2], iw: f64) {
        let iz = 1.0 / u[2];
        let mut j0 = [0.0; NE];
        let mut j1 = [0.0; NE];
        for ((j0c, j1c), da) in j0.iter_mut().zip(j1.iter_mut()).zip(self.frame.da.iter()) {
            let du = apply(da, v);
            *j0c = -(du[0] - u[0] * iz * du[2]) * iz * iw;
            *j1c = -(du[1] - u[1] * iz * du[2]) * iz * iw;
        }
        let n = &mut self.ne;
        for (a, (row, ba)) in n.ata.iter_mut().zip(n.atb.iter_mut()).enumerate() {
            let (ja0, ja1) = (j0.get(a).copied(), j1.get(a).copied());
            let (ja0, ja1) = (ja0.unwrap_or(f64::NAN), ja1.unwrap_or(f64::NAN));
            for ((dst, jb0), jb1) in row.iter_mut().zip(j0.iter()).zip(j1.iter()).skip(a) {
                *dst += ja0 * jb0 + ja1 * jb1;
            }
            *ba += ja0 * r[0] + ja1 * r[1];
        }
        n.rtr += r[0] * r[0] + r[1] * r[1];
        n.rows = n.rows.saturating_add(2);
        n.observations = n.observations.saturating_add(1);
    }

    /// The general external fold (attitude term or harmonics): each row added on its own,
    /// the harmonic columns the angle's column times the basis value.
    fn fold_external(
        &mut self,
        image: u64,
        u: &Vec3,
        w: &Vec3,
        r: &[f64; 2],
        jl: Option<&[[f64; 3]; 2]>,
        iw: f64,
    ) {
        let iz = 1.0 / u[2];
        let mut jx = [0.0; NE];
        let mut jy = [0.0; NE];
        let nh = 2 * Self::HARMONICS;
        for (c, d) in self.frame.d.iter().enumerate() {
            let du = apply(d, w);
            let (gx, gy) = (
                -(du[0] - u[0] * iz * du[2]) * iz * iw,
                -(du[1] - u[1] * iz * du[2]) * iz * iw,
            );
            if let (Some(x), Some(y)) = (jx.get_mut(c), jy.get_mut(c)) {
                (*x, *y) = (gx, gy);
            }
            for (k, b) in self.frame.basis.iter().take(nh).enumerate() {
                let i = 3 + c * nh + k;
                if let (Some(x), Some(y)) = (jx.get_mut(i), jy.get_mut(i)) {
                    (*x, *y) = (gx * b, gy * b);
                }
            }
        }
        fold_rows(
            &mut self.ne,
            &mut self.ge,
            prior_information(&self.cfg),
            image,
            [&jx, &jy],
            r,
            jl,
        );
    }

    /// The general internal fold: `∂r/∂a = −m/σ` on its axis's block.
    fn fold_internal(
        &mut self,
        image: u64,
        mono: &[f64; NT],
        r: &[f64; 2],
        jl: Option<&[[f64; 3]; 2]>,
        iw: f64,
    ) {
        let mut jx = [0.0; N2];
        let mut jy = [0.0; N2];
        for (i, m) in mono.iter().enumerate() {
            if let Some(x) = jx.get_mut(i) {
                *x = -m * iw;
            }
            if let Some(y) = jy.get_mut(i + NT) {
                *y = -m * iw;
            }
        }
        fold_rows(
            &mut self.ni,
            &mut self.gi,
            prior_information(&self.cfg),
            image,
            [&jx, &jy],
            r,
            jl,
        );
    }

    /// The shared block of `internal_fast`: residuals about the pass's coefficients,
    /// weight `1/σ²`.
    fn fold_block(&mut self, mono: &[f64; NT], r: [f64; 2]) {
        let w = self.weights[1];
        let b = &mut self.block;
        // Row `a` from column `a` rounded down to even, so the updates are whole pairs
        // (they vectorise); the entries left of the diagonal are scratch, never read, and
        // each upper entry is the host's `(w m_a) m_b` sum.
        for (a, (row, ma)) in b.g.iter_mut().zip(mono.iter()).enumerate() {
            let wa = w * ma;
            let from = a & !1;
            if let (Some(dst), Some(src)) = (row.get_mut(from..), mono.get(from..)) {
                for (d, mb) in dst.iter_mut().zip(src.iter()) {
                    *d += wa * mb;
                }
            }
        }
        let mut s = 0.0;
        for (ck, rk) in b.c.iter_mut().zip(r.iter()) {
            let wr = w * rk;
            for (dst, m) in ck.iter_mut().zip(mono.iter()) {
                *dst += wr * m;
            }
            s += rk * rk;
        }
        b.rtr += w * s;
        b.observations = b.observations.saturating_add(1);
    }

    /// End the pass: eliminate the last image, take the stage's Gauss-Newton step(s), and
    /// say whether another pass is needed.
    pub fn end_pass(&mut self) -> Status {
        let Some(step) = self.step.filter(|_| self.in_pass) else {
            return Status::BadState;
        };
        self.in_pass = false;
        let prior = prior_information(&self.cfg);
        self.ge.flush(&mut self.ne, prior);
        self.gi.flush(&mut self.ni, prior);
        {
            let h = self.health.of_mut(step);
            h.passes = h.passes.saturating_add(1);
        }
        let verdict = match (step, self.general()) {
            (Step::External, _) => self.iterate_external(),
            (Step::Internal, true) => self.iterate_internal(),
            (Step::Internal, false) => self.iterate_block(),
        };
        match verdict {
            Err(status) => {
                let h = self.health.of_mut(step);
                h.state = STAGE_FAILED;
                h.failure = status as i32;
                self.step = None;
                status
            }
            Ok(Verdict::Continue) => Status::Continue,
            Ok(Verdict::Stop(state)) => {
                self.health.of_mut(step).state = state;
                if step == Step::External && self.cfg.stages & STAGES_INTERNAL != 0 {
                    self.start_stage(Step::Internal);
                    Status::Continue
                } else {
                    self.step = None;
                    Status::Done
                }
            }
        }
    }

    fn iterate_external(&mut self) -> Result<Verdict, Status> {
        let n = &self.ne;
        self.prev_rms = rms(n.rtr, n.rows);
        let h = self.health.of_mut(Step::External);
        let (dx, verdict) = gauss_newton(&self.cfg, h, &mut self.prev_cost, n, EXTERNAL_SCALE)?;
        for (x, d) in self.ext.iter_mut().zip(dx.iter()) {
            *x += d;
        }
        Ok(verdict)
    }

    fn iterate_internal(&mut self) -> Result<Verdict, Status> {
        let n = &self.ni;
        self.prev_rms = rms(n.rtr, n.rows);
        let h = self.health.of_mut(Step::Internal);
        let (dx, verdict) = gauss_newton(&self.cfg, h, &mut self.prev_cost, n, INTERNAL_SCALE)?;
        self.move_coefficients(&dx);
        Ok(verdict)
    }

    fn move_coefficients(&mut self, dx: &[f64; N2]) {
        let (dxa, dya) = dx.split_at(NT);
        for (x, d) in self.coef[0].iter_mut().zip(dxa.iter()) {
            *x += d;
        }
        for (x, d) in self.coef[1].iter_mut().zip(dya.iter()) {
            *x += d;
        }
    }

    /// The linear internal step from its one pass: every iteration's normals are the
    /// block's at the current coefficients, `N = diag(G, G)`, `b_k = G δ_k − c_k`,
    /// `Σr² = Σ_k (T_k − 2 δ_kᵀc_k + δ_kᵀ G δ_k)` with `δ = a − a0` (the host's
    /// `fast_normals`), until the stopping rule holds.
    fn iterate_block(&mut self) -> Result<Verdict, Status> {
        loop {
            self.block_normals();
            let n = &self.ni;
            self.prev_rms = rms(n.rtr, n.rows);
            let h = self.health.of_mut(Step::Internal);
            let (dx, verdict) = gauss_newton(&self.cfg, h, &mut self.prev_cost, n, INTERNAL_SCALE)?;
            self.move_coefficients(&dx);
            if verdict != Verdict::Continue {
                return Ok(verdict);
            }
        }
    }

    /// Written in place into the internal normals (a 20×20 copy less on the stack).
    fn block_normals(&mut self) {
        let b = &self.block;
        let n = &mut self.ni;
        *n = Normals::ZERO;
        let mut rtr = b.rtr;
        for (k, ((ck, a0), a)) in
            b.c.iter()
                .zip(b.a0.iter())
                .zip(self.coef.iter())
                .enumerate()
        {
            let mut d = [0.0; NT];
            for ((dk, x), x0) in d.iter_mut().zip(a.iter()).zip(a0.iter()) {
                *dk = x - x0;
            }
            let mut ga = [0.0; NT];
            for (i, gi) in ga.iter_mut().enumerate() {
                for (j, dj) in d.iter().enumerate() {
                    let g = sym(&b.g, i, j);
                    *gi += g * dj;
                    if j >= i {
                        set(&mut n.ata, k * NT + i, k * NT + j, g);
                    }
                }
            }
            for (i, ((gai, cki), di)) in ga.iter().zip(ck.iter()).zip(d.iter()).enumerate() {
                if let Some(slot) = n.atb.get_mut(k * NT + i) {
                    *slot = gai - cki;
                }
                rtr += -2.0 * di * cki + di * gai;
            }
        }
        n.rtr = rtr.max(0.0);
        n.observations = b.observations;
        n.rows = b.observations.saturating_mul(2);
    }
}

/// One Gauss-Newton iteration on `n` (the host's `GaussNewtonSteps::next_iter`): the step
/// `−N⁻¹b`, its size in units of `scale`, the stage's history, and the stopping rule.
fn gauss_newton<const N: usize>(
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
    let verdict = if size <= cfg.step_tolerance {
        Verdict::Stop(STAGE_CONVERGED_STEP)
    } else if stalled {
        Verdict::Stop(STAGE_CONVERGED_STALL)
    } else if h.iterations >= cfg.max_iterations {
        Verdict::Stop(STAGE_ITERATION_CAP)
    } else {
        Verdict::Continue
    };
    Ok((dx, verdict))
}

#[inline(always)]
fn set<const N: usize>(m: &mut Square<N>, i: usize, j: usize, v: f64) {
    if let Some(x) = m.get_mut(i).and_then(|r| r.get_mut(j)) {
        *x = v;
    }
}

/// Fold a star's two rows into `acc`, through its image's Schur group with the attitude
/// term (a new image eliminates the previous one first).
fn fold_rows<const N: usize>(
    acc: &mut Normals<N>,
    group: &mut Group<N>,
    prior: f64,
    image: u64,
    j: [&[f64; N]; 2],
    r: &[f64; 2],
    jl: Option<&[[f64; 3]; 2]>,
) {
    match jl {
        Some(jl) => {
            if group.key != Some(image) {
                group.flush(acc, prior);
                group.key = Some(image);
            }
            group.add_row(acc, j[0], &jl[0], r[0]);
            group.add_row(acc, j[1], &jl[1], r[1]);
        }
        None => {
            acc.add_row(j[0], r[0], 1.0);
            acc.add_row(j[1], r[1], 1.0);
        }
    }
    acc.observations = acc.observations.saturating_add(1);
}

/// `∂r/∂ε` of the attitude nuisance (navcal-models' `AttitudeNuisance`):
/// `∂u/∂ε = −M [w]×`, through the tangent's derivative, whitened.
fn local_jacobian(m: &Mat3, w: &Vec3, u: &Vec3, iw: f64) -> [[f64; 3]; 2] {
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
fn harmonics(cfg: &Config, t: f64) -> [f64; 2 * MAX_HARMONICS] {
    let tau = core::f64::consts::TAU;
    let arg = |k: f64| k * tau * (t - cfg.orbit_t0_s) / cfg.orbit_period_s;
    [
        libm::cos(arg(1.0)),
        libm::sin(arg(1.0)),
        libm::cos(arg(2.0)),
        libm::sin(arg(2.0)),
    ]
}

fn prior_information(cfg: &Config) -> f64 {
    let s = cfg.attitude_sigma_rad;
    if s > 0.0 {
        1.0 / (s * s)
    } else {
        0.0
    }
}

fn rms(rtr: f64, rows: u64) -> f64 {
    if rows == 0 {
        return f64::NAN;
    }
    libm::sqrt(rtr / rows as f64)
}

fn check_config(cfg: &Config, harmonics: usize) -> Result<Scaling, Status> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::transpose;

    /// A deterministic stream in [0, 1) (no dependency for a unit test).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    const TRUE_M: [f64; 3] = [0.52, 0.35, 0.26];

    fn true_poly() -> ([f64; 10], [f64; 10]) {
        let mut ax = [0.0; 10];
        let mut ay = [0.0; 10];
        // A 1024 px detector at ~2000 px focal length, some distortion.
        ax[1] = -0.256;
        ay[2] = -0.256;
        ax[8] = 2e-4;
        ay[9] = -1.5e-4;
        ax[0] = 1e-4;
        (ax, ay)
    }

    /// Stars of `images` images seen by the true camera, with centroid noise `noise_px`
    /// and one outlier every 97th star when `outliers`.
    fn stars(images: u64, noise_px: f64, outliers: bool) -> Vec<Star> {
        let sc = Scaling::new(1024, 1024).unwrap();
        let (ax, ay) = true_poly();
        let (m, _) = mounting(&TRUE_M);
        let mut rng = Lcg(7);
        let mut out = Vec::new();
        for image in 0..images {
            let mut q = [
                rng.next() - 0.5,
                rng.next() - 0.5,
                rng.next() - 0.5,
                rng.next() - 0.5,
            ];
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            q.iter_mut().for_each(|v| *v /= n);
            let a = attitude(&q).unwrap();
            for _ in 0..20 {
                let (s, l) = (rng.next() * 1023.0, rng.next() * 1023.0);
                let mono = sc.monomials::<10>(s, l);
                let u = [-dot(&ax, &mono), -dot(&ay, &mono), 1.0];
                let w = apply(&transpose(&m), &u);
                let v = apply(&transpose(&a), &w);
                let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                let mut ds = (rng.next() - 0.5) * noise_px * 3.46;
                if outliers && out.len() % 97 == 5 {
                    ds += 40.0;
                }
                out.push(Star {
                    image,
                    q,
                    v: v.map(|x| x / n),
                    s: s + ds,
                    l: l + (rng.next() - 0.5) * noise_px * 3.46,
                    t: image as f64 * 10.0,
                });
            }
        }
        out
    }

    fn run(cal: &mut Degree3, stars: &[Star]) -> (Status, u32) {
        let mut passes = 0;
        loop {
            assert_eq!(cal.begin_pass(), Status::Ok);
            for s in stars {
                cal.add_star(s);
            }
            passes += 1;
            let st = cal.end_pass();
            if st != Status::Continue {
                return (st, passes);
            }
        }
    }

    fn start(cfg: Config) -> Degree3 {
        let (mut ax, mut ay) = true_poly();
        ax[1] *= 1.01;
        ay[2] *= 0.99;
        ax[8] = 0.0;
        ay[9] = 0.0;
        Degree3::new(cfg, [0.521, 0.349, 0.261], ax, ay, &[]).unwrap()
    }

    #[test]
    fn stepwise_recovers_the_mounting_and_polynomial_of_noise_free_stars() {
        let stars = stars(60, 0.0, false);
        let mut cal = start(Config::paper(1024, 1024));
        let (st, passes) = run(&mut cal, &stars);
        assert_eq!(st, Status::Done);
        let he = cal.health(Step::External);
        let hi = cal.health(Step::Internal);
        assert!(
            he.converged() && hi.converged(),
            "{} {}",
            he.state,
            hi.state
        );
        // The internal step is linear: its one pass answers every iteration.
        assert_eq!(hi.passes, 1);
        assert_eq!(passes, he.passes + 1);
        assert_eq!((he.stars_used, he.rank, hi.rank), (1200, 3, 20));
        // With the internal model wrong the external step absorbs what it can; the cubic
        // then fits the rest up to the perspective terms a rotation leaves (< 0.002").
        assert!(hi.rms < 1e-8, "{}", hi.rms);
        assert!(he.rms > 1e-5, "{}", he.rms);
    }

    #[test]
    fn the_attitude_term_and_the_gate_run_and_report() {
        let stars = stars(60, 0.3, true);
        let mut cfg = Config::paper(1024, 1024);
        cfg.sigma_t = 0.3 / 2000.0;
        cfg.attitude_sigma_rad = (3.0f64 / 3600.0).to_radians();
        cfg.gate_k = 5.0;
        let mut cal = start(cfg);
        let (st, _) = run(&mut cal, &stars);
        assert_eq!(st, Status::Done);
        let hi = cal.health(Step::Internal);
        assert!(hi.converged());
        // 1200 stars, one outlier in 97: the gate removes them after the first pass.
        assert_eq!(hi.stars_rejected, 13, "{hi:?}");
        assert_eq!(hi.stars_used + hi.stars_rejected, 1200);
        // Whitened by the true noise, the RMS per row is ~1 with the outliers out.
        assert!(hi.rms > 0.5 && hi.rms < 1.5, "{}", hi.rms);
        let (ax, _) = cal.coefficients();
        assert!((ax[1] - true_poly().0[1]).abs() < 2e-4 * 0.256, "{}", ax[1]);
    }

    #[test]
    fn misuse_is_a_status_never_a_panic() {
        let mut cfg = Config::paper(1024, 1024);
        cfg.max_iterations = 0;
        assert_eq!(
            Degree3::new(cfg, [0.0; 3], [0.0; 10], [0.0; 10], &[]).err(),
            Some(Status::BadConfig)
        );
        let mut cal = start(Config::paper(1024, 1024));
        assert_eq!(cal.end_pass(), Status::BadState);
        let s = stars(1, 0.0, false)[0];
        assert_eq!(cal.add_star(&s), Status::BadState);
        assert_eq!(cal.begin_pass(), Status::Ok);
        let behind = Star {
            v: s.v.map(|x| -x),
            ..s
        };
        assert_eq!(cal.add_star(&behind), Status::BehindCamera);
        assert_eq!(cal.add_star(&Star { q: [0.0; 4], ..s }), Status::BadStar);
        assert_eq!(cal.end_pass(), Status::TooFewStars);
        assert_eq!(cal.step(), None);
        assert_eq!(cal.begin_pass(), Status::BadState);
        // Harmonics without a time are bad stars; a period of 0 a bad configuration.
        let mut cfg = Config::paper(1024, 1024);
        assert_eq!(
            Degree3Orbit1::new(cfg, [0.0; 3], [0.0; 10], [0.0; 10], &[0.0; 6]).err(),
            Some(Status::BadConfig)
        );
        cfg.orbit_period_s = 5400.0;
        let mut h =
            Degree3Orbit1::new(cfg, TRUE_M, true_poly().0, true_poly().1, &[0.0; 6]).unwrap();
        assert_eq!(h.begin_pass(), Status::Ok);
        assert_eq!(h.add_star(&Star { t: f64::NAN, ..s }), Status::BadStar);
        assert_eq!(h.add_star(&s), Status::Ok);
    }
}
