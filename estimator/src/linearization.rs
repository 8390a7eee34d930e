//! Linearization: couples a [`Problem`] with an [`ObservationSource`] and folds one
//! pass of residual rows into [`NormalEquations`] over the free parameters. This is the only
//! thing a solver sees, so solvers stay independent of observation types (and object-safe,
//! which lets typetag pick them from config).
//!
//! Optional pieces, each orthogonal to the problem: nuisance parameters per group
//! ([`LocalParameters`], eliminated by a Schur complement at each group's end) and a robust
//! loss ([`crate::robust::RobustLoss`], iteratively reweighted from the previous pass).

use crate::error::EstimationError;
use crate::normal::NormalEquations;
use crate::params::Parameter;
use crate::problem::{Evaluator, LocalParameters, Problem};
use crate::robust::{RobustLoss, RobustState};
use crate::source::ObservationSource;

/// What a solver needs from a problem: one pass giving the normal equations over the free
/// parameters at `x`, or the cost at `x`.
pub trait Linearization {
    fn parameters(&self) -> &[Parameter];

    /// One pass: normal equations (and Σ w r²) over the parameters `free` at `x`.
    fn normals(&mut self, x: &[f64], free: &[usize]) -> Result<NormalEquations, EstimationError>;

    /// One pass: Σ w r² at `x` (eliminated nuisance included), without Jacobians.
    fn cost(&mut self, x: &[f64]) -> Result<f64, EstimationError> {
        Ok(self.normals(x, &[])?.rtr())
    }

    /// Called by solvers when they accept `x` as the new iterate: a robust loss updates
    /// its scale and weights here (IRLS: weights come from the previous pass's estimate).
    fn accept(&mut self, _x: &[f64]) -> Result<(), EstimationError> {
        Ok(())
    }

    /// Observations the robust loss rejected or down-weighted at the last pass, by label.
    fn flagged(&self) -> Vec<(u64, f64)> {
        Vec::new()
    }

    /// Observations that could not be evaluated and were excluded (weight 0) under a robust
    /// loss, by label. Without a robust loss such an observation is an error instead.
    fn excluded(&self) -> Vec<u64> {
        Vec::new()
    }
}

/// The general streaming linearization.
///
/// Each pass prepares the problem's evaluator at `x` once (at its first observation, so a
/// failed preparation is reported against it) and evaluates every observation with it.
pub struct StreamingLinearization<'a, P: Problem, S> {
    pub(crate) problem: &'a P,
    pub(crate) source: S,
    pub(crate) local: Option<&'a dyn LocalParameters<P::Obs>>,
    pub(crate) robust: RobustState,
    /// Position of the source's first observation in the whole pass (unlabelled
    /// observations are reported by position; a part of a parallel fold starts inside).
    pub(crate) first_index: u64,
}

impl<'a, P: Problem, S: ObservationSource<P::Obs>> StreamingLinearization<'a, P, S> {
    pub fn new(problem: &'a P, source: S) -> Self {
        Self {
            problem,
            source,
            local: None,
            robust: RobustState::new(RobustLoss::None),
            first_index: 0,
        }
    }

    /// Number unlabelled observations from `first` on (the source is part of a larger pass
    /// that starts `first` observations earlier).
    pub fn starting_at(mut self, first: u64) -> Self {
        self.first_index = first;
        self
    }

    /// Eliminate per-group nuisance parameters (Schur complement).
    pub fn with_local(mut self, local: &'a dyn LocalParameters<P::Obs>) -> Self {
        self.local = Some(local);
        self
    }

    /// Reweight observations with a robust loss.
    pub fn with_robust(mut self, loss: RobustLoss) -> Self {
        self.robust = RobustState::new(loss);
        self
    }

    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// The robust loss's state: its scale in force and what the last estimating pass saw.
    pub fn robust_state(&self) -> &RobustState {
        &self.robust
    }

    /// Replaces the robust state: a part of a pass folded elsewhere takes the scale the
    /// driver of the pass holds (the distributed fold of the Python package).
    pub fn set_robust_state(&mut self, state: RobustState) {
        self.robust = state;
    }

    fn pass(
        &mut self,
        x: &[f64],
        free: &[usize],
        want_jacobian: bool,
    ) -> Result<NormalEquations, EstimationError> {
        let problem = self.problem;
        let np = problem.parameters().len();
        if x.len() != np {
            return Err(EstimationError::InvalidInput(format!(
                "parameter vector has {} entries, problem has {}",
                x.len(),
                np
            )));
        }
        let nr = problem.n_rows();
        let nf = free.len();
        let local = self.local;
        let nl = local.map(|l| l.n_local()).unwrap_or(0);
        let prior = local.map(|l| l.prior_information()).unwrap_or_default();
        let mut acc = NormalEquations::new(nf);
        let mut r = vec![0.0; nr];
        let mut jac = vec![0.0; nr * np];
        let mut jf = vec![0.0; nf];
        let mut jl = vec![0.0; nr * nl];
        let mut group = Schur::new(nf, nl, &prior);
        let mut index: u64 = self.first_index;
        let mut evaluator: Option<P::Evaluator<'a>> = None;
        let robust = &mut self.robust;
        robust.begin_pass();
        self.source.pass(&mut |chunk| {
            for obs in chunk {
                let fail = |e: crate::problem::EvalError| EstimationError::Evaluation {
                    index: problem.label(obs).unwrap_or(index),
                    reason: e.0,
                };
                let eval = match evaluator.as_mut() {
                    Some(e) => e,
                    None => evaluator.insert(problem.prepare(x).map_err(fail)?),
                };
                let label = problem.label(obs).unwrap_or(index);
                let evaluated = if want_jacobian && nf > 0 {
                    eval.jacobian(obs, &mut r, &mut jac)
                } else {
                    eval.residuals(obs, &mut r)
                }
                .and_then(|()| match local {
                    Some(l) => l.local_jacobian(x, obs, &mut jl),
                    None => Ok(()),
                });
                if let Err(e) = evaluated {
                    if !robust.is_active() {
                        return Err(fail(e));
                    }
                    robust.exclude(label);
                    index += 1;
                    continue;
                }
                let w = robust.weight(label, &r);
                if let Some(l) = local {
                    let g = l.group(obs);
                    if group.key != Some(g) {
                        group.flush(&mut acc);
                        group.key = Some(g);
                    }
                    for row in 0..nr {
                        for (k, &c) in free.iter().enumerate() {
                            jf[k] = jac[row * np + c];
                        }
                        group.add_row(&mut acc, &jf, &jl[row * nl..row * nl + nl], r[row], w);
                    }
                } else {
                    for row in 0..nr {
                        for (k, &c) in free.iter().enumerate() {
                            jf[k] = jac[row * np + c];
                        }
                        acc.add_row(&jf, r[row], w);
                    }
                }
                acc.count_observation();
                index += 1;
            }
            Ok(())
        })?;
        group.flush(&mut acc);
        robust.end_pass();
        Ok(acc)
    }
}

impl<P: Problem, S: ObservationSource<P::Obs>> Linearization for StreamingLinearization<'_, P, S> {
    fn parameters(&self) -> &[Parameter] {
        self.problem.parameters()
    }

    fn normals(&mut self, x: &[f64], free: &[usize]) -> Result<NormalEquations, EstimationError> {
        self.pass(x, free, true)
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EstimationError> {
        if self.local.is_some() {
            // The eliminated nuisance changes the cost: it needs the local Jacobian.
            Ok(self.pass(x, &[], true)?.rtr())
        } else {
            Ok(self.pass(x, &[], false)?.rtr())
        }
    }

    fn accept(&mut self, x: &[f64]) -> Result<(), EstimationError> {
        if self.robust.is_active() {
            self.robust.set_estimating(true);
            let r = self.pass(x, &[], false).map(|_| ());
            self.robust.set_estimating(false);
            r?;
        }
        Ok(())
    }

    fn flagged(&self) -> Vec<(u64, f64)> {
        self.robust.flagged()
    }

    fn excluded(&self) -> Vec<u64> {
        self.robust.excluded()
    }
}

/// Running Schur complement of one group's nuisance parameters.
///
/// Within a group: `H_ll = Σ w J_lᵀJ_l + prior`, `H_gl = Σ w J_gᵀJ_l`, `b_l = Σ w J_lᵀ r`.
/// At its end: `N −= H_gl H_ll⁻¹ H_glᵀ`, `b −= H_gl H_ll⁻¹ b_l`, `rᵀr −= b_lᵀ H_ll⁻¹ b_l`,
/// i.e. the global normals of the problem with each group's nuisance profiled out.
pub struct Schur {
    pub(crate) nf: usize,
    pub(crate) nl: usize,
    prior: Vec<f64>,
    pub key: Option<u64>,
    pub(crate) hll: Vec<f64>,
    pub(crate) hgl: Vec<f64>,
    pub(crate) bl: Vec<f64>,
    pub(crate) rows: usize,
}

impl Schur {
    pub fn new(nf: usize, nl: usize, prior: &[f64]) -> Self {
        let mut s = Self {
            nf,
            nl,
            prior: prior.to_vec(),
            key: None,
            hll: vec![0.0; nl * nl],
            hgl: vec![0.0; nf * nl],
            bl: vec![0.0; nl],
            rows: 0,
        };
        s.reset();
        s
    }

    pub(crate) fn reset(&mut self) {
        self.hll.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..self.nl {
            self.hll[i * self.nl + i] = self.prior.get(i).copied().unwrap_or(0.0);
        }
        self.hgl.iter_mut().for_each(|v| *v = 0.0);
        self.bl.iter_mut().for_each(|v| *v = 0.0);
        self.rows = 0;
    }

    #[inline]
    pub fn add_row(&mut self, acc: &mut NormalEquations, jg: &[f64], jl: &[f64], r: f64, w: f64) {
        acc.add_row(jg, r, w);
        let nl = self.nl;
        for a in 0..nl {
            let wa = w * jl[a];
            for (h, &jb) in self.hll[a * nl..a * nl + nl].iter_mut().zip(jl) {
                *h += wa * jb;
            }
            self.bl[a] += wa * r;
            for (g, &jgv) in jg.iter().enumerate() {
                self.hgl[g * nl + a] += wa * jgv;
            }
        }
        self.rows += 1;
    }

    /// Eliminate the current group (no-op when it is empty).
    pub fn flush(&mut self, acc: &mut NormalEquations) {
        if self.rows == 0 || self.nl == 0 {
            self.reset();
            return;
        }
        let nl = self.nl;
        let nf = self.nf;
        let h = nalgebra::DMatrix::from_row_slice(nl, nl, &self.hll);
        let Some(chol) = h.cholesky() else {
            // A group whose nuisance is not determined (no prior, too few rows) cannot be
            // eliminated; its rows stay in the global normals un-reduced.
            self.reset();
            return;
        };
        let hgl = nalgebra::DMatrix::from_row_slice(nf, nl, &self.hgl);
        let bl = nalgebra::DVector::from_column_slice(&self.bl);
        // X = H_ll⁻¹ H_glᵀ (nl × nf), y = H_ll⁻¹ b_l.
        let x = chol.solve(&hgl.transpose());
        let y = chol.solve(&bl);
        let dn = &hgl * &x;
        let db = &hgl * &y;
        let dr = bl.dot(&y);
        let neg_n: Vec<f64> = dn.transpose().iter().map(|v| -v).collect();
        let neg_b: Vec<f64> = db.iter().map(|v| -v).collect();
        acc.add_dense(&neg_n, &neg_b, -dr);
        self.reset();
    }
}
