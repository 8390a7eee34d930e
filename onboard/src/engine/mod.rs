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

mod config;
mod fold;
mod kernels;
#[cfg(test)]
mod tests;

pub use config::*;
use kernels::*;

use crate::linalg::{sym, Normals, Spd, Square};
use crate::polynomial::{degree_of, dot, Scaling};
use crate::rotation::{apply, attitude, mounting, mul, Mat3, Vec3};
use crate::status::Status;

/// A star is in front of the camera when `u3 > MIN_U3` (the host's rule).
const MIN_U3: f64 = 1e-6;
/// Scale of a mounting angle and its harmonic coefficients (rad), and of a polynomial
/// coefficient (rad): the units the stopping rule measures steps in (the host's).
const EXTERNAL_SCALE: f64 = 1e-5;
const INTERNAL_SCALE: f64 = 1e-6;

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
