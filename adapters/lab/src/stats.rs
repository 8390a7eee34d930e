//! The statistics over seeds and runs that the studies and the comparison report: means,
//! medians, sample standard deviations and the per-seed summary [`SeedStats`]. NaN marks
//! a failed run in the comparison (`median`, `mean`, `max_nan` say how they treat it).

use serde::{Deserialize, Serialize};

/// Summary over seeds of one statistic.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeedStats {
    pub n: usize,
    pub mean: f64,
    /// Quadratic mean `sqrt(mean(v²))`.
    pub quadratic_mean: f64,
    pub std_dev: f64,
    /// Standard error of the mean.
    pub std_error: f64,
    pub min: f64,
    pub max: f64,
}

impl SeedStats {
    /// The summary of `v` (the spread is zero below two values).
    pub fn of(v: &[f64]) -> Self {
        let n = v.len();
        let nf = n.max(1) as f64;
        let mean = v.iter().sum::<f64>() / nf;
        let qm = (v.iter().map(|x| x * x).sum::<f64>() / nf).sqrt();
        let var = if n > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)
        } else {
            0.0
        };
        Self {
            n,
            mean,
            quadratic_mean: qm,
            std_dev: var.sqrt(),
            std_error: (var / nf).sqrt(),
            min: v.iter().cloned().fold(f64::INFINITY, f64::min),
            max: v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// Largest value, NaN only when every value is NaN (or there is none).
pub fn max_nan(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter()
        .fold(f64::NAN, |a, b| if a.is_nan() || b > a { b } else { a })
}

/// Median of the values that are not NaN; NaN when there are none.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| !x.is_nan());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Arithmetic mean; NaN when there are no values.
pub fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (s, n) = v
        .into_iter()
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// Sample standard deviation (divisor n − 1); NaN below two values.
pub fn sample_sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v.iter().copied());
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}
