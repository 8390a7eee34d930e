//! Residual screening after a solve: how many observations sit beyond `k` robust standard
//! deviations at the solution, and which are the worst. It answers "did a plain
//! least-squares solve absorb outliers?" and "which rows stop a solve from converging?"
//! without changing the solution: two extra passes, the first for the robust scale (the same
//! streaming median as [`crate::robust`]), the second for the normalised residuals.

use crate::error::EstimationError;
use crate::problem::{Evaluator, Problem};
use crate::robust::{RobustLoss, RobustState};
use crate::source::ObservationSource;

/// The outcome of [`screen`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Screening {
    /// Robust per-observation scale σ̂ of the residual norm (whitened units).
    pub sigma: f64,
    /// The threshold in σ̂.
    pub k: f64,
    /// Observations evaluated.
    pub observations: u64,
    /// Observations with ‖r‖/σ̂ > k.
    pub beyond: u64,
    /// Observations with ‖r‖/σ̂ > [`FAR_Z`], whatever `k`: each is worth a look.
    #[serde(default)]
    pub far: u64,
    /// Observations that could not be evaluated at the solution, by label.
    pub unevaluable: Vec<u64>,
    /// The largest ‖r‖/σ̂, largest first, as (label, z); at most the number asked for.
    pub worst: Vec<(u64, f64)>,
}

/// A residual this many robust σ out is not noise under any reasonable model (a Gaussian
/// sample of 10⁹ rows has none beyond 7σ): one such row is reported even when few are.
pub const FAR_Z: f64 = 10.0;

impl Screening {
    /// Fraction of the evaluated observations beyond `k` σ̂.
    pub fn fraction(&self) -> f64 {
        if self.observations == 0 {
            0.0
        } else {
            self.beyond as f64 / self.observations as f64
        }
    }
}

/// Screen the residuals of `problem` over `source` at `x`: the robust scale, the count beyond
/// `k` robust σ and the `keep` worst observations. Unlabelled observations are named by
/// position.
pub fn screen<P: Problem, S: ObservationSource<P::Obs>>(
    problem: &P,
    source: &mut S,
    x: &[f64],
    k: f64,
    keep: usize,
) -> Result<Screening, EstimationError> {
    let mut state = screen_scale_state(k);
    state.merge(&screen_scale_part(problem, source, x, k)?);
    let sigma = screen_scale(state);
    screen_count(problem, source, x, sigma, k, keep)
}

/// The empty state that [`screen_scale_part`]s of one pass merge into.
pub fn screen_scale_state(k: f64) -> RobustState {
    let mut state = RobustState::new(RobustLoss::Clip { k });
    state.set_estimating(true);
    state.begin_pass();
    state
}

/// Pass 1 of [`screen`] over `source` (all the data, or a part of it): the histogram of
/// the robust scale, to [`RobustState::merge`] into a [`screen_scale_state`].
pub fn screen_scale_part<P: Problem, S: ObservationSource<P::Obs>>(
    problem: &P,
    source: &mut S,
    x: &[f64],
    k: f64,
) -> Result<RobustState, EstimationError> {
    let nr = problem.n_rows();
    let mut r = vec![0.0; nr];
    let mut state = screen_scale_state(k);
    let mut eval = prepare(problem, x)?;
    let mut index = 0u64;
    source.pass(&mut |chunk| {
        for obs in chunk {
            let label = problem.label(obs).unwrap_or(index);
            index += 1;
            if eval.residuals(obs, &mut r).is_ok() {
                state.weight(label, &r);
            }
        }
        Ok(())
    })?;
    Ok(state)
}

/// The robust scale of the merged pass-1 histograms (NaN when nothing was evaluated).
pub fn screen_scale(mut state: RobustState) -> f64 {
    state.end_pass();
    state.sigma().unwrap_or(f64::NAN)
}

fn prepare<'a, P: Problem>(problem: &'a P, x: &[f64]) -> Result<P::Evaluator<'a>, EstimationError> {
    problem.prepare(x).map_err(|e| EstimationError::Evaluation {
        index: 0,
        reason: e.0,
    })
}

/// Pass 2 of [`screen`] over `source` (all the data, or a part: merge the parts with
/// [`Screening::merge`]): the normalised residuals against the scale `sigma`.
pub fn screen_count<P: Problem, S: ObservationSource<P::Obs>>(
    problem: &P,
    source: &mut S,
    x: &[f64],
    sigma: f64,
    k: f64,
    keep: usize,
) -> Result<Screening, EstimationError> {
    let nr = problem.n_rows();
    let mut r = vec![0.0; nr];
    let mut out = Screening {
        sigma,
        k,
        observations: 0,
        beyond: 0,
        far: 0,
        unevaluable: Vec::new(),
        worst: Vec::new(),
    };
    let mut eval = prepare(problem, x)?;
    let mut index = 0u64;
    source.pass(&mut |chunk| {
        for obs in chunk {
            let label = problem.label(obs).unwrap_or(index);
            index += 1;
            if eval.residuals(obs, &mut r).is_err() {
                out.unevaluable.push(label);
                continue;
            }
            let z = r.iter().map(|v| v * v).sum::<f64>().sqrt() / sigma;
            out.observations += 1;
            if z > k {
                out.beyond += 1;
            }
            if z > FAR_Z {
                out.far += 1;
            }
            out.keep_worst(label, z, keep);
        }
        Ok(())
    })?;
    Ok(out)
}

impl Screening {
    fn keep_worst(&mut self, label: u64, z: f64, keep: usize) {
        if keep > 0 && (self.worst.len() < keep || z > self.worst[keep - 1].1) {
            let at = self.worst.partition_point(|w| w.1 >= z);
            self.worst.insert(at, (label, z));
            self.worst.truncate(keep);
        }
    }

    /// Adds the screening of another part of the same pass (same σ̂ and k): counts add,
    /// unevaluable rows append, the `keep` worst of both remain (ties keep the earlier part's
    /// first, as one pass over the parts in order would).
    pub fn merge(&mut self, part: &Screening, keep: usize) {
        self.observations += part.observations;
        self.beyond += part.beyond;
        self.far += part.far;
        self.unevaluable.extend_from_slice(&part.unevaluable);
        for &(label, z) in &part.worst {
            self.keep_worst(label, z, keep);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Parameter;
    use crate::problem::EvalError;
    use crate::source::SliceSource;

    /// r = obs − x[0], one row; an observation of NaN cannot be evaluated.
    struct Offset(Vec<Parameter>);
    struct OffsetEval(f64);

    impl Evaluator<f64> for OffsetEval {
        fn residuals(&mut self, obs: &f64, r: &mut [f64]) -> Result<(), EvalError> {
            if obs.is_nan() {
                return Err(EvalError("not evaluable".into()));
            }
            r[0] = obs - self.0;
            Ok(())
        }
        fn jacobian(&mut self, obs: &f64, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
            j[0] = -1.0;
            self.residuals(obs, r)
        }
    }

    impl Problem for Offset {
        type Obs = f64;
        type Evaluator<'a> = OffsetEval;
        fn parameters(&self) -> &[Parameter] {
            &self.0
        }
        fn n_rows(&self) -> usize {
            1
        }
        fn prepare(&self, x: &[f64]) -> Result<OffsetEval, EvalError> {
            Ok(OffsetEval(x[0]))
        }
    }

    #[test]
    fn counts_rows_beyond_k_and_ranks_the_worst() {
        // 100 residuals ±1 (robust σ: |r| median 1 over χ²₁ median 0.4549 → σ̂ = 1.4826),
        // two gross ones at 50 and -80 and one that cannot be evaluated.
        let mut data: Vec<f64> = (0..100)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        data.extend([50.0, -80.0, f64::NAN]);
        let p = Offset(vec![Parameter::new("a", "1", 1.0, "g")]);
        let s = screen(&p, &mut SliceSource::new(&data), &[0.0], 5.0, 2).unwrap();
        // The median comes from a histogram of 0.05-decade bins in ‖r‖²: σ̂ within 3 %.
        assert!((s.sigma - 1.4826).abs() < 0.03 * 1.4826, "σ̂ {}", s.sigma);
        assert_eq!(s.observations, 102);
        assert_eq!(s.beyond, 2);
        assert_eq!(s.unevaluable, vec![102]);
        assert_eq!(
            s.worst.iter().map(|w| w.0).collect::<Vec<_>>(),
            vec![101, 100]
        );
        assert!((s.worst[0].1 - 80.0 / s.sigma).abs() < 1e-12);
    }

    #[test]
    fn merged_parts_screen_as_one_pass() {
        let mut data: Vec<f64> = (0..300)
            .map(|i| ((i * 37) % 101) as f64 / 50.0 - 1.0)
            .collect();
        data.extend([50.0, -80.0, 30.0]);
        let p = Offset(vec![Parameter::new("a", "1", 1.0, "g")]);
        let whole = screen(&p, &mut SliceSource::new(&data), &[0.0], 5.0, 2).unwrap();
        let parts: Vec<&[f64]> = data.chunks(110).collect();
        let mut state = screen_scale_state(5.0);
        for part in &parts {
            state.merge(&screen_scale_part(&p, &mut SliceSource::new(part), &[0.0], 5.0).unwrap());
        }
        let sigma = screen_scale(state);
        assert_eq!(sigma, whole.sigma);
        let mut merged: Option<Screening> = None;
        for part in &parts {
            let s = screen_count(&p, &mut SliceSource::new(part), &[0.0], sigma, 5.0, 2).unwrap();
            match merged.as_mut() {
                Some(m) => m.merge(&s, 2),
                None => merged = Some(s),
            }
        }
        let m = merged.unwrap();
        assert_eq!(
            (m.observations, m.beyond),
            (whole.observations, whole.beyond)
        );
        // Positions restart in each part; the z values are the whole pass's.
        let z = |s: &Screening| s.worst.iter().map(|w| w.1).collect::<Vec<_>>();
        assert_eq!(z(&m), z(&whole));
    }
}
