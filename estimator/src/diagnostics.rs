//! Diagnostics of a solve (docs/spec.md §4 "Joint solve", §5): condition numbers of the raw and the
//! Jacobi-scaled normal matrix, formal covariance and standard deviations, the parameter
//! correlation matrix, the most correlated pairs by name and, for a (near-)singular matrix,
//! the parameter combination that the data cannot see.
//!
//! Everything comes from one symmetric eigen-decomposition (faer) of the scaled matrix
//! `S N S`, `S = diag(1/sqrt(N_ii))`, so it is defined (and explains the trouble) even when
//! `N` is singular: the covariance then uses a pseudo-inverse regularised at `1e-12` of the
//! largest eigenvalue, and the correlations of the unseen combination come out near ±1.

use faer::{Mat, Side};
use serde::{Deserialize, Serialize};

use crate::normal::NormalEquations;
use crate::params::Parameter;

/// One entry of the correlation ranking.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Correlation {
    pub a: String,
    pub b: String,
    pub correlation: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Names of the parameters the matrices below refer to (the free ones).
    pub parameters: Vec<String>,
    /// λmax/λmin of the raw normal matrix (depends on units).
    pub condition_number: f64,
    /// λmax/λmin of the Jacobi-scaled normal matrix: the unit-free measure of how nearly
    /// dependent the parameters are (1 for orthogonal, ∞ for dependent).
    pub scaled_condition_number: f64,
    /// Eigenvalues of the scaled matrix, ascending.
    pub scaled_eigenvalues: Vec<f64>,
    /// A posteriori variance factor σ0² = rᵀr / (rows − free); 1 when not estimable.
    pub variance_factor: f64,
    /// Formal covariance `σ0² N⁻¹` (row-major, parameters × parameters), internal units.
    pub covariance: Vec<f64>,
    /// Formal standard deviations, internal units.
    pub std_dev: Vec<f64>,
    /// Correlation matrix (row-major).
    pub correlation: Vec<f64>,
    /// Off-diagonal correlations sorted by |ρ|, largest first (at most 10).
    pub top_correlations: Vec<Correlation>,
    /// For a near-singular matrix: the dominant components of the weakest eigenvector.
    pub null_space: Option<String>,
    /// For a near-singular matrix: parameters that, held at their start values together,
    /// leave none of the weak combinations free (one per scaled eigenvalue below 1e-8 of the
    /// largest; the `--fix` advice names them all at once).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub null_fix: Vec<String>,
}

/// The parameters to hold so that no weak combination stays free: the eigenvectors of the
/// scaled eigenvalues below `floor` span the weak subspace W (k vectors), and holding a set of
/// k parameters removes it when W's rows for them are independent. They are chosen greedily by
/// column-pivoted Gram-Schmidt on Wᵀ: the parameter with the largest remaining share of W,
/// then that direction projected out of the others, k times (the largest share first, so the
/// weakest combination's dominant parameter leads as in `null_space`).
fn fix_set(u: &Mat<f64>, evals: &[f64], floor: f64) -> Vec<usize> {
    let n = evals.len();
    let weak: Vec<usize> = (0..n).filter(|&k| evals[k] < floor).collect();
    // rows[a] = parameter a's components in the weak subspace.
    let mut rows: Vec<Vec<f64>> = (0..n)
        .map(|a| weak.iter().map(|&k| u[(a, k)]).collect())
        .collect();
    let mut chosen = Vec::new();
    for _ in 0..weak.len() {
        let norm2 = |r: &Vec<f64>| r.iter().map(|x| x * x).sum::<f64>();
        let free = || (0..n).filter(|a| !chosen.contains(a));
        let Some(top) = free().map(|a| norm2(&rows[a])).max_by(f64::total_cmp) else {
            break;
        };
        // Of shares within 20 % of the largest, the last parameter: a problem lists the
        // mounting angles first, and holding an internal parameter at its ground value
        // (the principal point rather than pitch) keeps free what a calibration is for.
        let Some(best) = free().rev().find(|&a| norm2(&rows[a]) >= 0.8 * top) else {
            break;
        };
        let len = norm2(&rows[best]).sqrt();
        if len < 1e-6 {
            break;
        }
        let q: Vec<f64> = rows[best].iter().map(|x| x / len).collect();
        for r in rows.iter_mut() {
            let dot: f64 = r.iter().zip(&q).map(|(x, y)| x * y).sum();
            r.iter_mut().zip(&q).for_each(|(x, y)| *x -= dot * y);
        }
        chosen.push(best);
    }
    chosen
}

impl Diagnostics {
    /// Diagnostics of `normals` over `params` (same length). `variance_factor` overrides the
    /// a posteriori σ0² (pass `Some(1.0)` for a problem whose residuals are whitened and
    /// whose covariance should be purely formal).
    pub fn from_normals(
        normals: &NormalEquations,
        params: &[Parameter],
        variance_factor: Option<f64>,
    ) -> Self {
        let n = normals.dim();
        let names: Vec<String> = (0..n)
            .map(|i| {
                params
                    .get(i)
                    .map(|p| p.name.clone())
                    .unwrap_or_else(|| format!("p{i}"))
            })
            .collect();
        if n == 0 {
            return Self::empty(names);
        }
        let s = normals.jacobi_scales();
        let scaled = Mat::from_fn(n, n, |a, b| normals.get(a, b) * s[a] * s[b]);
        let raw = Mat::from_fn(n, n, |a, b| normals.get(a, b));
        let finite = (0..n).all(|a| (0..n).all(|b| normals.get(a, b).is_finite()));
        let (evals, evecs) = if finite {
            match scaled.self_adjoint_eigen(Side::Lower) {
                Ok(e) => {
                    let vals: Vec<f64> = (0..n).map(|i| e.S()[i]).collect();
                    let vecs = Mat::from_fn(n, n, |a, b| e.U()[(a, b)]);
                    (vals, Some(vecs))
                }
                Err(_) => (vec![f64::NAN; n], None),
            }
        } else {
            (vec![f64::NAN; n], None)
        };
        let cond_of = |v: &Vec<f64>| {
            let max = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let min = v.iter().cloned().fold(f64::INFINITY, f64::min);
            if !(max.is_finite() && min.is_finite()) || min <= 0.0 {
                f64::INFINITY
            } else {
                max / min
            }
        };
        let scaled_cond = cond_of(&evals);
        let raw_cond = if finite {
            raw.self_adjoint_eigenvalues(Side::Lower)
                .map(|v| cond_of(&v))
                .unwrap_or(f64::INFINITY)
        } else {
            f64::INFINITY
        };

        let dof = normals.rows() as f64 - n as f64;
        let s02 = variance_factor.unwrap_or_else(|| {
            if dof > 0.0 && normals.rtr().is_finite() {
                normals.rtr() / dof
            } else {
                1.0
            }
        });

        let mut cov = vec![f64::NAN; n * n];
        let mut null_space = None;
        let mut null_fix = Vec::new();
        if let Some(u) = &evecs {
            let lmax = evals.iter().cloned().fold(0.0, f64::max);
            let floor = lmax * 1e-12;
            // Scaled inverse C_s = U diag(1/λ) Uᵀ with λ floored, then unscale.
            for a in 0..n {
                for b in 0..n {
                    let mut acc = 0.0;
                    for k in 0..n {
                        let l = evals[k].max(floor).max(f64::MIN_POSITIVE);
                        acc += u[(a, k)] * u[(b, k)] / l;
                    }
                    cov[a * n + b] = s02 * acc * s[a] * s[b];
                }
            }
            if scaled_cond > 1e10 {
                let mut comps: Vec<(usize, f64)> = (0..n).map(|a| (a, u[(a, 0)])).collect();
                comps.sort_by(|x, y| y.1.abs().total_cmp(&x.1.abs()));
                let desc: Vec<String> = comps
                    .iter()
                    .take(4)
                    .filter(|c| c.1.abs() > 0.05)
                    .map(|c| format!("{:+.3}·{}", c.1, names[c.0]))
                    .collect();
                null_space = Some(desc.join(" "));
            }
            if scaled_cond > 1e8 {
                null_fix = fix_set(u, &evals, lmax * 1e-8)
                    .into_iter()
                    .map(|a| names[a].clone())
                    .collect();
            }
        }
        let std_dev: Vec<f64> = (0..n).map(|i| cov[i * n + i].max(0.0).sqrt()).collect();
        let mut corr = vec![f64::NAN; n * n];
        for a in 0..n {
            for b in 0..n {
                let d = std_dev[a] * std_dev[b];
                corr[a * n + b] = if d > 0.0 {
                    cov[a * n + b] / d
                } else {
                    f64::NAN
                };
            }
        }
        let mut pairs = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                let c = corr[a * n + b];
                if c.is_finite() {
                    pairs.push(Correlation {
                        a: names[a].clone(),
                        b: names[b].clone(),
                        correlation: c,
                    });
                }
            }
        }
        pairs.sort_by(|x, y| y.correlation.abs().total_cmp(&x.correlation.abs()));
        pairs.truncate(10);

        Self {
            parameters: names,
            condition_number: raw_cond,
            scaled_condition_number: scaled_cond,
            scaled_eigenvalues: evals,
            variance_factor: s02,
            covariance: cov,
            std_dev,
            correlation: corr,
            top_correlations: pairs,
            null_space,
            null_fix,
        }
    }

    fn empty(names: Vec<String>) -> Self {
        Self {
            parameters: names,
            condition_number: 1.0,
            scaled_condition_number: 1.0,
            scaled_eigenvalues: vec![],
            variance_factor: 1.0,
            covariance: vec![],
            std_dev: vec![],
            correlation: vec![],
            top_correlations: vec![],
            null_space: None,
            null_fix: vec![],
        }
    }

    /// Correlation between two named parameters, if both are present.
    pub fn correlation_of(&self, a: &str, b: &str) -> Option<f64> {
        let n = self.parameters.len();
        let ia = self.parameters.iter().position(|p| p == a)?;
        let ib = self.parameters.iter().position(|p| p == b)?;
        Some(self.correlation[ia * n + ib])
    }

    /// Standard deviation of a named parameter.
    pub fn std_dev_of(&self, a: &str) -> Option<f64> {
        let ia = self.parameters.iter().position(|p| p == a)?;
        Some(self.std_dev[ia])
    }
}
