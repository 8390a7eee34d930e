//! Back-substitution of the eliminated local parameters (docs/spec.md §11.1): the solve only
//! ever sees the global normals with each group's nuisance profiled out by a Schur
//! complement; this pass gives the nuisance itself back, group by group, at the solution.
//!
//! For one group, the full normal system at `x` is
//! `[N_gg H_gl; H_glᵀ H_ll] [Δg; Δl] = −[b_g; b_l]`, so once the global step `Δg` is known
//! (≈ 0 at convergence) the group's local step is `Δl = −H_ll⁻¹ (b_l + H_glᵀ Δg)` and its
//! covariance `σ0² H_ll⁻¹`, scaled by the same variance factor as the global covariance
//! (conditional on the globals, whose uncertainty is shared by every group). The local
//! Jacobian is taken at zero local parameters on every pass, so `Δl` is the local estimate
//! itself, the one the solve's elimination implied. One streaming pass, memory constant in
//! the number of groups: each estimate is handed to a visitor as soon as its group ends.

use crate::error::EstimationError;
use crate::linearization::{Schur, StreamingLinearization};
use crate::normal::NormalEquations;
use crate::problem::{Evaluator, Problem};
use crate::source::ObservationSource;

/// One group's local parameters, recovered at the solution.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalEstimate<O> {
    /// The group key ([`crate::LocalParameters::group`]).
    pub group: u64,
    /// The group's first observation (what a caller needs to say what the estimate applies to,
    /// e.g. an image's reported attitude).
    pub first: O,
    /// Observations of the group that entered the estimate (excluded ones do not).
    pub observations: u64,
    /// The local estimate `Δl`, `n_local` entries.
    pub delta: Vec<f64>,
    /// Its covariance `σ0² H_ll⁻¹`, `n_local × n_local`, row-major.
    pub covariance: Vec<f64>,
}

impl Schur {
    /// The current group's `Δl = −H_ll⁻¹ (b_l + H_glᵀ Δg)` and `H_ll⁻¹`, or `None` when its
    /// block cannot be factored (the group was then kept unreduced in the solve).
    fn local_solution(&self, dg: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let (nl, nf) = (self.nl, self.nf);
        let h = nalgebra::DMatrix::from_row_slice(nl, nl, &self.hll);
        let chol = h.cholesky()?;
        let mut rhs = nalgebra::DVector::from_column_slice(&self.bl);
        for a in 0..nl {
            rhs[a] += (0..nf).map(|g| self.hgl[g * nl + a] * dg[g]).sum::<f64>();
        }
        let delta = chol.solve(&rhs);
        let inv = chol.inverse();
        Some((
            delta.iter().map(|v| -v).collect(),
            inv.transpose().iter().copied().collect(),
        ))
    }
}

impl<'a, P: Problem, S: ObservationSource<P::Obs>> StreamingLinearization<'a, P, S>
where
    P::Obs: Clone,
{
    /// One pass at `x` recovering every group's local parameters, handed to `visit` in
    /// stream order. `free` and `dg` give the global step `Δg` over those parameters (empty:
    /// `Δg = 0`, the solution of a converged solve); `variance_factor` scales the
    /// covariances as the global covariance is (`Diagnostics::variance_factor`). Weights are
    /// the robust loss's at its last estimate; an observation that cannot be evaluated is
    /// left out under a robust loss and an error without one, as in a solve. A group whose
    /// block cannot be factored is not visited. Without local parameters, an error.
    pub fn recover_locals(
        &mut self,
        x: &[f64],
        free: &[usize],
        dg: &[f64],
        variance_factor: f64,
        visit: &mut dyn FnMut(LocalEstimate<P::Obs>) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        let problem = self.problem;
        let Some(local) = self.local else {
            return Err(EstimationError::InvalidInput(
                "no local parameters to recover: the linearization has none".into(),
            ));
        };
        let np = problem.parameters().len();
        if x.len() != np || free.len() != dg.len() || free.iter().any(|&c| c >= np) {
            return Err(EstimationError::InvalidInput(format!(
                "recovering locals at {} parameters (problem has {np}) with a step of {} over {} free",
                x.len(),
                dg.len(),
                free.len()
            )));
        }
        let nr = problem.n_rows();
        let nf = free.len();
        let nl = local.n_local();
        let prior = local.prior_information();
        let mut r = vec![0.0; nr];
        let mut jac = vec![0.0; nr * np];
        let mut jf = vec![0.0; nf];
        let mut jl = vec![0.0; nr * nl];
        let mut group = Schur::new(nf, nl, &prior);
        // The Schur fold adds each row to a global accumulator as well; this one is not used.
        let mut scratch = NormalEquations::new(nf);
        let mut current: Option<(P::Obs, u64)> = None;
        let mut index = self.first_index;
        let mut evaluator: Option<P::Evaluator<'a>> = None;
        let robust = &mut self.robust;
        let mut finish = |group: &mut Schur,
                          current: &mut Option<(P::Obs, u64)>|
         -> Result<(), EstimationError> {
            if let Some((first, observations)) = current.take() {
                if group.rows > 0 {
                    if let Some((delta, inv)) = group.local_solution(dg) {
                        visit(LocalEstimate {
                            group: group.key.unwrap_or_default(),
                            first,
                            observations,
                            delta,
                            covariance: inv.iter().map(|v| v * variance_factor).collect(),
                        })?;
                    }
                }
            }
            group.reset();
            Ok(())
        };
        self.source.pass(&mut |chunk| {
            for obs in chunk {
                let label = problem.label(obs).unwrap_or(index);
                index += 1;
                let fail = |e: crate::problem::EvalError| EstimationError::Evaluation {
                    index: label,
                    reason: e.0,
                };
                let eval = match evaluator.as_mut() {
                    Some(e) => e,
                    None => evaluator.insert(problem.prepare(x).map_err(fail)?),
                };
                let g = local.group(obs);
                if group.key != Some(g) {
                    finish(&mut group, &mut current)?;
                    group.key = Some(g);
                }
                let evaluated = if nf > 0 {
                    eval.jacobian(obs, &mut r, &mut jac)
                } else {
                    eval.residuals(obs, &mut r)
                }
                .and_then(|()| local.local_jacobian(x, obs, &mut jl));
                if let Err(e) = evaluated {
                    if !robust.is_active() {
                        return Err(fail(e));
                    }
                    robust.exclude(label);
                    continue;
                }
                let w = robust.weight(label, &r);
                match current.as_mut() {
                    Some((_, n)) => *n += 1,
                    None => current = Some((obs.clone(), 1)),
                }
                for row in 0..nr {
                    for (k, &c) in free.iter().enumerate() {
                        jf[k] = jac[row * np + c];
                    }
                    group.add_row(&mut scratch, &jf, &jl[row * nl..row * nl + nl], r[row], w);
                }
            }
            Ok(())
        })?;
        finish(&mut group, &mut current)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Parameter;
    use crate::problem::{EvalError, LocalParameters};
    use crate::source::SliceSource;
    use crate::Linearization;

    /// Observation `(group, t, y)`: `y = a + b·t + c_group + noise`, with a global line
    /// `(a, b)` and one offset `c` per group under the prior `c ~ N(0, 1/prior)`.
    type Obs = (u64, f64, f64);
    struct Line(Vec<Parameter>);
    struct LineEval(f64, f64);
    struct Offset(f64);

    impl Evaluator<Obs> for LineEval {
        fn residuals(&mut self, o: &Obs, r: &mut [f64]) -> Result<(), EvalError> {
            r[0] = self.0 + self.1 * o.1 - o.2;
            Ok(())
        }
        fn jacobian(&mut self, o: &Obs, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
            j[0] = 1.0;
            j[1] = o.1;
            self.residuals(o, r)
        }
    }

    impl Problem for Line {
        type Obs = Obs;
        type Evaluator<'a> = LineEval;
        fn parameters(&self) -> &[Parameter] {
            &self.0
        }
        fn n_rows(&self) -> usize {
            1
        }
        fn prepare(&self, x: &[f64]) -> Result<LineEval, EvalError> {
            Ok(LineEval(x[0], x[1]))
        }
    }

    impl LocalParameters<Obs> for Offset {
        fn n_local(&self) -> usize {
            1
        }
        fn group(&self, o: &Obs) -> u64 {
            o.0
        }
        fn local_jacobian(&self, _x: &[f64], _o: &Obs, jl: &mut [f64]) -> Result<(), EvalError> {
            jl[0] = 1.0;
            Ok(())
        }
        fn prior_information(&self) -> Vec<f64> {
            vec![self.0]
        }
    }

    fn data() -> Vec<Obs> {
        // Three groups with offsets +0.5, −0.2, −0.3 (they sum to zero, so the global line
        // absorbs none of them), four points each, small deterministic "noise".
        let offsets = [0.5, -0.2, -0.3];
        let mut v = Vec::new();
        for (g, c) in offsets.iter().enumerate() {
            for k in 0..4 {
                let t = k as f64 - 1.5 + 0.1 * g as f64;
                let noise = 1e-3 * (((g * 4 + k) * 7919 % 13) as f64 - 6.0);
                v.push((g as u64, t, 1.0 + 2.0 * t + c + noise));
            }
        }
        v
    }

    #[test]
    fn recovered_locals_are_the_joint_solution_of_globals_and_locals() {
        let obs = data();
        let p = Line(vec![
            Parameter::new("a", "1", 1.0, "g"),
            Parameter::new("b", "1", 1.0, "g"),
        ]);
        let prior = 1e-2;
        let local = Offset(prior);
        // The joint dense solution: unknowns [a, b, c0, c1, c2], prior on the c's.
        let n = 5;
        let mut a = nalgebra::DMatrix::<f64>::zeros(n, n);
        let mut rhs = nalgebra::DVector::<f64>::zeros(n);
        for o in &obs {
            let mut j = [0.0; 5];
            j[0] = 1.0;
            j[1] = o.1;
            j[2 + o.0 as usize] = 1.0;
            for i in 0..n {
                rhs[i] += j[i] * o.2;
                for k in 0..n {
                    a[(i, k)] += j[i] * j[k];
                }
            }
        }
        for g in 0..3 {
            a[(2 + g, 2 + g)] += prior;
        }
        let joint = a.clone().cholesky().unwrap().solve(&rhs);
        let cov = a.cholesky().unwrap().inverse();

        // Solve the reduced problem (it is linear: one Gauss-Newton step from 0), then
        // recover the locals at the solution, with Δg = 0 and with the step from x0 = 0.
        let mut lin = StreamingLinearization::new(&p, SliceSource::new(&obs)).with_local(&local);
        let x0 = [0.0, 0.0];
        let normals = lin.normals(&x0, &[0, 1]).unwrap();
        let step = normals.step(0.0, &p.0).unwrap();
        let x = [x0[0] + step[0], x0[1] + step[1]];
        assert!((x[0] - joint[0]).abs() < 1e-12 && (x[1] - joint[1]).abs() < 1e-12);

        let mut at_solution = Vec::new();
        lin.recover_locals(&x, &[], &[], 2.0, &mut |e| {
            at_solution.push(e);
            Ok(())
        })
        .unwrap();
        let mut from_start = Vec::new();
        lin.recover_locals(&x0, &[0, 1], &step, 1.0, &mut |e| {
            from_start.push(e);
            Ok(())
        })
        .unwrap();
        assert_eq!(at_solution.len(), 3);
        assert_eq!(from_start.len(), 3);
        for g in 0..3 {
            let e = &at_solution[g];
            assert_eq!(e.group, g as u64);
            assert_eq!(e.observations, 4);
            assert_eq!(e.first, obs[4 * g]);
            // Same local estimate as the joint solve, to rounding.
            assert!(
                (e.delta[0] - joint[2 + g]).abs() < 1e-12,
                "{e:?} vs {joint}"
            );
            assert!((from_start[g].delta[0] - joint[2 + g]).abs() < 1e-12);
            // The conditional covariance H_ll⁻¹ = 1/(4 + prior), times the variance factor.
            assert!((e.covariance[0] - 2.0 / (4.0 + prior)).abs() < 1e-14);
            // It is conditional on the globals: never above the joint solve's marginal
            // covariance, which adds their uncertainty.
            let marginal = cov[(2 + g, 2 + g)];
            assert!(from_start[g].covariance[0] <= marginal * (1.0 + 1e-12));
        }
    }

    #[test]
    fn recovering_without_local_parameters_is_an_error() {
        let obs = data();
        let p = Line(vec![
            Parameter::new("a", "1", 1.0, "g"),
            Parameter::new("b", "1", 1.0, "g"),
        ]);
        let mut lin = StreamingLinearization::new(&p, SliceSource::new(&obs));
        let e = lin
            .recover_locals(&[0.0, 0.0], &[], &[], 1.0, &mut |_| Ok(()))
            .unwrap_err();
        assert!(e.to_string().contains("no local parameters"), "{e}");
    }
}
