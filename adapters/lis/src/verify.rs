//! The false-match probability of a verified solution (docs/spec.md §14.5; tetra3's
//! `match_threshold`): with `n` catalog stars predicted in the field besides the pattern's
//! four, each lands within the match radius of one of the `m` detections by chance with
//! probability `p = m·πρ²/A` (`A` the field's area), so the number of chance matches is
//! binomial `B(n, p)` and the probability that a wrong attitude matches at least `k` of them
//! is the upper tail `P(X ≥ k)`. The solve multiplies it by the number of hypotheses it has
//! verified so far (a Bonferroni bound over the patterns tried).

/// `P(X ≥ k)` for `X ~ Binomial(n, p)`, summed in log space (no overflow for large `n`).
pub fn binomial_tail(n: usize, k: usize, p: f64) -> f64 {
    if k == 0 {
        return 1.0;
    }
    if k > n || p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return 1.0;
    }
    let (lp, lq) = (p.ln(), (-p).ln_1p());
    // ln C(n, j) by the running product, from j = 0.
    let mut ln_c = 0.0;
    let mut sum = 0.0;
    for j in 0..=n {
        if j > 0 {
            ln_c += ((n - j + 1) as f64).ln() - (j as f64).ln();
        }
        if j >= k {
            sum += (ln_c + j as f64 * lp + (n - j) as f64 * lq).exp();
        }
    }
    sum.min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn binomial_tail_matches_closed_forms() {
        // P(X ≥ 1) = 1 − (1 − p)^n.
        assert_relative_eq!(
            binomial_tail(30, 1, 0.01),
            1.0 - 0.99f64.powi(30),
            max_relative = 1e-12
        );
        // P(X ≥ n) = p^n.
        assert_relative_eq!(binomial_tail(5, 5, 0.1), 1e-5, max_relative = 1e-10);
        // Two of three at p = 1/2: (3 + 1)/8.
        assert_relative_eq!(binomial_tail(3, 2, 0.5), 0.5, max_relative = 1e-12);
        assert_eq!(binomial_tail(3, 0, 0.2), 1.0);
        assert_eq!(binomial_tail(3, 4, 0.2), 0.0);
        // Large n: no overflow, and the tail shrinks as k grows.
        let a = binomial_tail(2000, 10, 1e-3);
        let b = binomial_tail(2000, 12, 1e-3);
        assert!(a > b && b > 0.0 && a < 1e-2, "{a} {b}");
    }
}
