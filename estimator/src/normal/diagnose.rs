//! The diagnosis of normal equations ([`Diagnostics::from_normals`], docs/spec.md §4 "Joint
//! solve", §5): one symmetric eigen-decomposition (faer) of the Jacobi-scaled matrix
//! `S N S`, `S = diag(1/sqrt(N_ii))`, gives the condition numbers, the formal covariance
//! (a pseudo-inverse regularised at `1e-12` of the largest eigenvalue, so a singular `N`
//! still explains itself), the correlations and the unseen combination.

use faer::{Mat, Side};

use super::NormalEquations;
use crate::diagnostics::{Correlation, Diagnostics};
use crate::params::Parameter;

/// A scaled condition number beyond which the weakest eigenvector is reported as the
/// combination the data cannot see.
const NULL_SPACE_CONDITION: f64 = 1e10;
/// A scaled condition number beyond which the parameters to hold are named (`null_fix`).
const FIX_CONDITION: f64 = 1e8;
/// A scaled eigenvalue below this fraction of the largest is a weak combination to hold.
const FIX_EIGENVALUE: f64 = 1e-8;
/// How many of the most correlated pairs a diagnosis lists.
const TOP_CORRELATIONS: usize = 10;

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
        let finite = (0..n).all(|a| (0..n).all(|b| normals.get(a, b).is_finite()));
        let (evals, evecs) = if finite {
            scaled_eigen(normals, &s)
        } else {
            (vec![f64::NAN; n], None)
        };
        let scaled_cond = condition(&evals);
        let raw_cond = if finite {
            let raw = Mat::from_fn(n, n, |a, b| normals.get(a, b));
            raw.self_adjoint_eigenvalues(Side::Lower)
                .map(|v| condition(&v))
                .unwrap_or(f64::INFINITY)
        } else {
            f64::INFINITY
        };
        let s02 = variance_factor.unwrap_or_else(|| a_posteriori_variance(normals));
        let (cov, null_space, null_fix) = match &evecs {
            Some(u) => {
                let cov = covariance(u, &evals, &s, s02);
                let weak = (scaled_cond > NULL_SPACE_CONDITION).then(|| unseen(u, &names));
                let fix = if scaled_cond > FIX_CONDITION {
                    let lmax = evals.iter().cloned().fold(0.0, f64::max);
                    let chosen = fix_set(u, &evals, lmax * FIX_EIGENVALUE);
                    chosen.into_iter().map(|a| names[a].clone()).collect()
                } else {
                    Vec::new()
                };
                (cov, weak, fix)
            }
            None => (vec![f64::NAN; n * n], None, Vec::new()),
        };
        let std_dev: Vec<f64> = (0..n).map(|i| cov[i * n + i].max(0.0).sqrt()).collect();
        let corr = correlation(&cov, &std_dev);
        let top_correlations = top_pairs(&corr, &names);
        Self {
            parameters: names,
            condition_number: raw_cond,
            scaled_condition_number: scaled_cond,
            scaled_eigenvalues: evals,
            variance_factor: s02,
            covariance: cov,
            std_dev,
            correlation: corr,
            top_correlations,
            null_space,
            null_fix,
        }
    }
}

/// The eigenvalues (ascending) and eigenvectors of `S N S`, or NaNs when faer cannot
/// decompose it.
fn scaled_eigen(normals: &NormalEquations, s: &[f64]) -> (Vec<f64>, Option<Mat<f64>>) {
    let n = normals.dim();
    let scaled = Mat::from_fn(n, n, |a, b| normals.get(a, b) * s[a] * s[b]);
    match scaled.self_adjoint_eigen(Side::Lower) {
        Ok(e) => {
            let vals: Vec<f64> = (0..n).map(|i| e.S()[i]).collect();
            let vecs = Mat::from_fn(n, n, |a, b| e.U()[(a, b)]);
            (vals, Some(vecs))
        }
        Err(_) => (vec![f64::NAN; n], None),
    }
}

/// λmax/λmin, infinite when the smallest is not positive or either is not finite.
fn condition(v: &[f64]) -> f64 {
    let max = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let min = v.iter().cloned().fold(f64::INFINITY, f64::min);
    if !(max.is_finite() && min.is_finite()) || min <= 0.0 {
        f64::INFINITY
    } else {
        max / min
    }
}

/// σ0² = rᵀr / (rows − free), 1 when there are no degrees of freedom.
fn a_posteriori_variance(normals: &NormalEquations) -> f64 {
    let dof = normals.rows() as f64 - normals.dim() as f64;
    if dof > 0.0 && normals.rtr().is_finite() {
        normals.rtr() / dof
    } else {
        1.0
    }
}

/// `σ0² N⁻¹` (row-major): the scaled inverse `U diag(1/λ) Uᵀ` with λ floored at `1e-12`
/// of the largest, unscaled.
fn covariance(u: &Mat<f64>, evals: &[f64], s: &[f64], s02: f64) -> Vec<f64> {
    let n = evals.len();
    let lmax = evals.iter().cloned().fold(0.0, f64::max);
    let floor = lmax * 1e-12;
    let mut cov = vec![f64::NAN; n * n];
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
    cov
}

/// The dominant components of the weakest eigenvector, as `+0.707·x0 -0.707·kappa`.
fn unseen(u: &Mat<f64>, names: &[String]) -> String {
    let mut comps: Vec<(usize, f64)> = (0..names.len()).map(|a| (a, u[(a, 0)])).collect();
    comps.sort_by(|x, y| y.1.abs().total_cmp(&x.1.abs()));
    let desc: Vec<String> = comps
        .iter()
        .take(4)
        .filter(|c| c.1.abs() > 0.05)
        .map(|c| format!("{:+.3}·{}", c.1, names[c.0]))
        .collect();
    desc.join(" ")
}

/// The correlation matrix (row-major) of a covariance and its standard deviations.
fn correlation(cov: &[f64], std_dev: &[f64]) -> Vec<f64> {
    let n = std_dev.len();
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
    corr
}

/// The off-diagonal correlations by |ρ|, largest first.
fn top_pairs(corr: &[f64], names: &[String]) -> Vec<Correlation> {
    let n = names.len();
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
    pairs.truncate(TOP_CORRELATIONS);
    pairs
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
