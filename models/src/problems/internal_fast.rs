//! The linearization navcal's schemes run on: the general streaming path of the estimator,
//! plus two specialised paths — the external step's fold (`external_fast`) and, here, the
//! internal step of docs/spec.md §4 for a model linear in its parameters (one that gives a
//! [`crate::camera::LinearDesign`]: the pointing polynomial). With only its coefficients
//! free (no nuisance, no robust loss) the problem is linear and its normal matrix is block
//! diagonal with two identical blocks `Σ m mᵀ` (10×10 for the cubic): one pass
//! accumulates that block and the two right-hand sides `c_k = Σ m r0_k` of the residuals at
//! the coefficients `a0` in force during the pass, and every later request at the same
//! external angles — at any coefficients `a = a0 + δ` — is answered without another pass:
//! `N = diag(G, G)`, `b_k = G δ_k − c_k`, `Σr² = Σ_k (T_k − 2 δ_kᵀc_k + δ_kᵀ G δ_k)`.
//! Accumulating residuals about `a0` rather than the raw tangents keeps `Σr²` accurate: the
//! raw form cancels ~12 digits (tangents ~1e-3, residuals ~1e-9).

use navcal_estimator::fold_slice;
use navcal_estimator::{
    EstimationError, Linearization, LocalEstimate, LocalParameters, NormalEquations,
    ObservationSource, Parameter, Problem, RobustLoss, SharedBlockNormals, SliceSource,
    StreamingLinearization,
};

use super::external_fast::{is_external_only, ExternalFrame, ExternalSums};
use super::{predicted, CalibrationProblem, N_EXTERNAL};
use crate::frames::Mounting;
use crate::observation::Observation;

/// Linearization of a [`CalibrationProblem`] over a stream of observations.
pub struct CalibrationLinearization<'a, S: ObservationSource<Observation>> {
    problem: &'a CalibrationProblem,
    inner: StreamingLinearization<'a, CalibrationProblem, S>,
    general_only: bool,
    /// The external fold applies (no nuisance, no robust loss, not forced general).
    external_fast: bool,
    /// Shared block at the external angles it was accumulated for.
    block: Option<([f64; 3], Vec<f64>, SharedBlockNormals)>,
    /// Passes the specialised path made (for tests and reports).
    fast_passes: usize,
    /// Passes made by the external fold.
    external_passes: usize,
    /// The last normals came from the external fold (costs then do too).
    external_stage: bool,
    /// Fold the external and general passes chunk by chunk on this pool.
    pool: Option<rayon::ThreadPool>,
}

impl<'a, S: ObservationSource<Observation>> CalibrationLinearization<'a, S> {
    pub fn new(problem: &'a CalibrationProblem, source: S) -> Self {
        // Rows of their own σ weight the two tangents differently, so the two blocks of the
        // linear internal step are no longer one shared block: the general path then.
        let linear =
            problem.camera().linear_design().is_some() && !problem.whitening().is_per_row();
        // Both specialised folds assume one camera and one mounting for every row; with a
        // dependence on temperature or time each row has its own (docs/spec.md §15).
        let constant = !problem.has_dependence();
        Self {
            problem,
            inner: StreamingLinearization::new(problem, source),
            general_only: !(linear && constant),
            external_fast: constant,
            block: None,
            fast_passes: 0,
            external_passes: 0,
            external_stage: false,
            pool: None,
        }
    }

    /// Eliminate a per-image nuisance (attitude error) image by image.
    pub fn with_local(mut self, local: &'a dyn LocalParameters<Observation>) -> Self {
        self.inner = self.inner.with_local(local);
        self.general_only = true;
        self.external_fast = false;
        self
    }

    pub fn with_robust(mut self, loss: RobustLoss) -> Self {
        if loss != RobustLoss::None {
            self.general_only = true;
            self.external_fast = false;
        }
        self.inner = self.inner.with_robust(loss);
        self
    }

    /// The robust loss's state (its scale in force, the last estimating pass's histogram).
    pub fn robust_state(&self) -> &navcal_estimator::RobustState {
        self.inner.robust_state()
    }

    /// Replaces the robust state (a part of a pass takes the scale of the pass's driver).
    pub fn set_robust_state(&mut self, state: navcal_estimator::RobustState) {
        self.inner.set_robust_state(state);
    }

    /// The observations, for a pass of one's own after the solve (e.g. residual screening).
    pub fn source_mut(&mut self) -> &mut S {
        self.inner.source_mut()
    }

    /// Recover each group's eliminated local parameters at `x` (one pass, the general
    /// fold's weights): [`StreamingLinearization::recover_locals`].
    pub fn recover_locals(
        &mut self,
        x: &[f64],
        free: &[usize],
        dg: &[f64],
        variance_factor: f64,
        visit: &mut dyn FnMut(LocalEstimate<Observation>) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        self.inner
            .recover_locals(x, free, dg, variance_factor, visit)
    }

    /// Force the general path (to compare both in tests).
    pub fn general_only(mut self) -> Self {
        self.general_only = true;
        self.external_fast = false;
        self
    }

    /// Fold every pass except the internal polynomial step's (which is one pass of a cheap
    /// kernel) on `pool`: each chunk the source hands out is cut into one part per thread,
    /// each part folded into its own accumulator, and the parts merged in order (docs/spec.md §5:
    /// accumulators of disjoint batches add). The source is still read once per pass, in
    /// order, so memory stays constant. Ignored with a nuisance or a robust loss, whose state
    /// spans chunks. A given thread count is bitwise reproducible.
    pub fn with_pool(mut self, pool: rayon::ThreadPool) -> Self {
        self.pool = Some(pool);
        self
    }

    /// One pass at `x` that is not the internal block's: the external fold when the last
    /// normals were the external step's, the general fold otherwise; with the Jacobian over
    /// `free`, or the cost only.
    fn pass(
        &mut self,
        x: &[f64],
        free: &[usize],
        jacobian: bool,
    ) -> Result<NormalEquations, EstimationError> {
        let problem = self.problem;
        let external = self.external_stage;
        let frame = if external {
            self.external_passes += 1;
            Some(ExternalFrame::new(problem, x)?)
        } else {
            None
        };
        let pool = match &self.pool {
            Some(pool) if self.external_fast => pool,
            _ => {
                return match frame {
                    Some(frame) => {
                        let mut sums = ExternalSums::default();
                        let mut index = 0u64;
                        self.inner.source_mut().pass(&mut |chunk| {
                            sums.add(problem, &frame, chunk, index, jacobian)?;
                            index += chunk.len() as u64;
                            Ok(())
                        })?;
                        Ok(sums.normals(jacobian))
                    }
                    None if jacobian => self.inner.normals(x, free),
                    None => {
                        let mut n = NormalEquations::new(0);
                        n.add_dense(&[], &[], self.inner.cost(x)?);
                        Ok(n)
                    }
                };
            }
        };
        // One part of a chunk; `first` is its position in the pass.
        let fold = |part: &[Observation], first: u64| -> Result<NormalEquations, EstimationError> {
            if let Some(frame) = &frame {
                let mut sums = ExternalSums::default();
                sums.add(problem, frame, part, first, jacobian)?;
                return Ok(sums.normals(jacobian));
            }
            let mut lin =
                StreamingLinearization::new(problem, SliceSource::new(part)).starting_at(first);
            if jacobian {
                lin.normals(x, free)
            } else {
                lin.cost(x).map(|c| {
                    let mut n = NormalEquations::new(0);
                    n.add_dense(&[], &[], c);
                    n
                })
            }
        };
        let threads = pool.current_num_threads();
        let mut total: Option<NormalEquations> = None;
        let mut offset = 0u64;
        self.inner.source_mut().pass(&mut |chunk| {
            let merged = fold_slice(pool, chunk, threads, None, offset, fold)?;
            offset += chunk.len() as u64;
            if let Some(n) = merged {
                match total.as_mut() {
                    None => total = Some(n),
                    Some(t) => t.merge(&n)?,
                }
            }
            Ok(())
        })?;
        // No observations: the empty fold's answer (right size, input checks).
        total.map_or_else(|| fold(&[], 0), Ok)
    }

    /// Passes made by the specialised internal path.
    pub fn fast_passes(&self) -> usize {
        self.fast_passes
    }

    /// Passes made by the external fold.
    pub fn external_passes(&self) -> usize {
        self.external_passes
    }

    fn is_internal_only(&self, free: &[usize]) -> bool {
        let np = self.problem.parameters().len();
        free.len() == np - N_EXTERNAL && free.iter().enumerate().all(|(k, &i)| i == N_EXTERNAL + k)
    }

    /// The shared block at the angles of `x`, accumulating it if needed (one pass).
    fn block_at(&mut self, x: &[f64]) -> Result<(&Vec<f64>, &SharedBlockNormals), EstimationError> {
        let angles = [x[0], x[1], x[2]];
        let fresh = !matches!(&self.block, Some((a, _, _)) if *a == angles);
        if fresh {
            // The model at `x` (validates the coefficients); its design row does not depend
            // on them, and the residuals about `a0` use them straight from `x`.
            let cam = self
                .problem
                .camera_at(x)
                .map_err(|e| EstimationError::InvalidInput(e.0))?;
            let design = cam.linear_design().ok_or_else(|| {
                EstimationError::InvalidInput(
                    "the camera model is not linear in its parameters".into(),
                )
            })?;
            let nt = design.design_len();
            let (ax, ay) = x[N_EXTERNAL..].split_at(nt);
            let mut acc = SharedBlockNormals::new(nt, 2);
            let m = Mounting::from_array(&angles).matrix();
            let w = 1.0 / (self.problem.sigma_t() * self.problem.sigma_t());
            let mut mono = vec![0.0f64; nt];
            let mut index = 0u64;
            let problem = self.problem;
            // One M·A(q) per image: its stars share the quaternion.
            let mut last_q = [f64::NAN; 4];
            let mut ma = m;
            self.inner.source_mut().pass(&mut |chunk| {
                for o in chunk {
                    if o.attitude.q != last_q {
                        ma = m * o.attitude.matrix();
                        last_q = o.attitude.q;
                    }
                    let u = ma * o.star;
                    let (px, py) = predicted(&u).map_err(|e| EstimationError::Evaluation {
                        index: problem.label(o).unwrap_or(index),
                        reason: e.0,
                    })?;
                    design.design_row(o.s, o.l, &mut mono);
                    let (mut tx, mut ty) = (0.0, 0.0);
                    for ((m, ax), ay) in mono.iter().zip(ax).zip(ay) {
                        tx += ax * m;
                        ty += ay * m;
                    }
                    acc.add(&mono, &[px - tx, py - ty], w);
                    index += 1;
                }
                Ok(())
            })?;
            self.fast_passes += 1;
            self.block = Some((angles, x[N_EXTERNAL..].to_vec(), acc));
        }
        let (_, a0, acc) = self.block.as_ref().expect("just set");
        Ok((a0, acc))
    }

    fn fast_normals(&mut self, x: &[f64]) -> Result<NormalEquations, EstimationError> {
        let (a0, acc) = self.block_at(x)?;
        let (a0, acc) = (a0.clone(), acc.clone());
        let nt = acc.design_len();
        let a: Vec<f64> = x[N_EXTERNAL..]
            .iter()
            .zip(&a0)
            .map(|(a, b)| a - b)
            .collect();
        let n = 2 * nt;
        let mut full = vec![0.0; n * n];
        let mut b = vec![0.0; n];
        let mut rtr = acc.rtr();
        for k in 0..2 {
            let ak = &a[k * nt..(k + 1) * nt];
            let ck = acc.rhs(k);
            let mut ga = vec![0.0; nt];
            for i in 0..nt {
                for j in 0..nt {
                    let g = acc.get(i, j);
                    full[(k * nt + i) * n + k * nt + j] = g;
                    ga[i] += g * ak[j];
                }
            }
            for i in 0..nt {
                b[k * nt + i] = ga[i] - ck[i];
                rtr += -2.0 * ak[i] * ck[i] + ak[i] * ga[i];
            }
        }
        let mut ne = NormalEquations::new(n);
        // Rounding can leave a tiny negative sum at an exact fit.
        ne.add_dense(&full, &b, rtr.max(0.0));
        ne.add_counts(acc.observations(), acc.rows());
        Ok(ne)
    }
}

impl<S: ObservationSource<Observation>> Linearization for CalibrationLinearization<'_, S> {
    fn parameters(&self) -> &[Parameter] {
        self.inner.parameters()
    }

    fn normals(&mut self, x: &[f64], free: &[usize]) -> Result<NormalEquations, EstimationError> {
        self.external_stage = self.external_fast && is_external_only(free);
        if !self.general_only && self.is_internal_only(free) {
            return self.fast_normals(x);
        }
        self.pass(x, free, true)
    }

    fn cost(&mut self, x: &[f64]) -> Result<f64, EstimationError> {
        if !self.general_only {
            if let Some((angles, _, _)) = &self.block {
                if *angles == [x[0], x[1], x[2]] {
                    return Ok(self.fast_normals(x)?.rtr());
                }
            }
        }
        // A solver compares costs with the `rᵀr` of its normals: `pass` evaluates both on one
        // fold, or rounding differences (1e-14 relative) decide LM's steps on ill-conditioned
        // stages.
        Ok(self.pass(x, &[], false)?.rtr())
    }

    fn accept(&mut self, x: &[f64]) -> Result<(), EstimationError> {
        self.inner.accept(x)
    }

    fn flagged(&self) -> Vec<(u64, f64)> {
        self.inner.flagged()
    }

    fn excluded(&self) -> Vec<u64> {
        self.inner.excluded()
    }
}
