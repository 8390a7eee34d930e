//! Wahba's problem in one streaming pass: the rotation `R` minimising
//! `Σ w |b − R r|²` over weighted pairs of unit vectors (`b` in the target frame, `r` in the
//! source frame), from the 3×3 attitude profile matrix `B = Σ w b rᵀ` by SVD with the
//! determinant correction (Markley 1988): `B = U S Vᵀ`, `R = U diag(1, 1, det U det V) Vᵀ`.
//!
//! Used by navcal to start the mounting without starting angles (`b` the
//! camera-frame line of sight of a centroid, `r` the ADCS-frame star direction, docs/spec.md §4
//! eq. 14), and as a solver of its own; here it is generic and knows no cameras.
//!
//! The accumulator is `B`, `Σ w r rᵀ`, `Σ w (|b|² + |r|²)`, `Σ w` and the count: fixed
//! size, mergeable over disjoint batches, serde for checkpoints (docs/spec.md §5).
//!
//! Covariance: for `b = exp([φ]×) R r + e`, `e` of variance `1/w` per axis, the Fisher
//! information of the target-frame rotation error `φ` is `Σ w (|r|² I − (Rr)(Rr)ᵀ)`
//! `= tr(S) I − R S Rᵀ` with `S = Σ w r rᵀ` (Shuster's QUEST measurement model); its
//! inverse is the formal covariance. It is exactly the Gauss-Newton covariance of the
//! chordal residuals `b − R r`.

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::EstimationError;

/// Streaming attitude profile of weighted vector pairs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AttitudeProfile {
    /// B = Σ w b rᵀ, row-major.
    profile: [[f64; 3]; 3],
    /// Σ w r rᵀ, row-major.
    source_scatter: [[f64; 3]; 3],
    /// Σ w (|b|² + |r|²).
    norm_sum: f64,
    weight_sum: f64,
    pairs: u64,
}

/// The rotation `R` with `b ≈ R r`, and how well the pairs determine it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WahbaSolution {
    /// Proper rotation matrix (det = +1) mapping source-frame vectors to the target frame.
    pub rotation: Matrix3<f64>,
    /// Formal covariance of the target-frame rotation error `φ` (`R_true = exp([φ]×) R`),
    /// rad², valid when the weights are `1/σ²`.
    pub covariance: Matrix3<f64>,
    /// Σ w |b − R r|² at the solution, from the accumulated sums (by difference, so its
    /// absolute precision is about ε · Σ w (|b|² + |r|²)).
    pub loss: f64,
    /// A posteriori variance factor `loss / (2·pairs − 3)`: unit vectors carry their noise
    /// in the two tangent directions. 1 when not estimable.
    pub variance_factor: f64,
    /// Singular values of `B`, descending.
    pub singular_values: [f64; 3],
    pub pairs: u64,
}

impl WahbaSolution {
    /// `variance_factor · covariance`: the covariance when the weights are only relative.
    pub fn scaled_covariance(&self) -> Matrix3<f64> {
        self.covariance * self.variance_factor
    }

    /// Standard deviations of φ from [`Self::scaled_covariance`], rad.
    pub fn std_dev(&self) -> [f64; 3] {
        let c = self.scaled_covariance();
        [
            c[(0, 0)].max(0.0).sqrt(),
            c[(1, 1)].max(0.0).sqrt(),
            c[(2, 2)].max(0.0).sqrt(),
        ]
    }
}

fn matrix(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

impl AttitudeProfile {
    pub fn new() -> Self {
        Self::default()
    }

    /// Fold one pair: `target ≈ R · source`, weight `w` (1/σ² for a formal covariance).
    #[inline]
    pub fn add(&mut self, target: [f64; 3], source: [f64; 3], w: f64) {
        for i in 0..3 {
            let wb = w * target[i];
            let wr = w * source[i];
            for (j, &s) in source.iter().enumerate() {
                self.profile[i][j] += wb * s;
                self.source_scatter[i][j] += wr * s;
            }
        }
        let n2 = |v: [f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        self.norm_sum += w * (n2(target) + n2(source));
        self.weight_sum += w;
        self.pairs += 1;
    }

    /// Add the profile of a disjoint batch.
    pub fn merge(&mut self, other: &AttitudeProfile) {
        for i in 0..3 {
            for j in 0..3 {
                self.profile[i][j] += other.profile[i][j];
                self.source_scatter[i][j] += other.source_scatter[i][j];
            }
        }
        self.norm_sum += other.norm_sum;
        self.weight_sum += other.weight_sum;
        self.pairs += other.pairs;
    }

    pub fn pairs(&self) -> u64 {
        self.pairs
    }

    pub fn weight_sum(&self) -> f64 {
        self.weight_sum
    }

    /// The attitude profile matrix `B = Σ w b rᵀ`.
    pub fn profile_matrix(&self) -> Matrix3<f64> {
        matrix(&self.profile)
    }

    /// Σ w |b − R r|² for any rotation `R`, from the accumulated sums.
    pub fn loss_at(&self, rotation: &Matrix3<f64>) -> f64 {
        let b = self.profile_matrix();
        self.norm_sum - 2.0 * b.component_mul(rotation).sum()
    }

    /// The optimal rotation, its loss and formal covariance. Fewer than two pairs, or
    /// pairs that are all parallel (which leave the rotation about them free), are an error.
    pub fn solve(&self) -> Result<WahbaSolution, EstimationError> {
        if self.pairs < 2 {
            return Err(EstimationError::TooFewObservations {
                rows: 2 * self.pairs,
                params: 3,
            });
        }
        let b = self.profile_matrix();
        if !b.iter().all(|v| v.is_finite()) {
            return Err(EstimationError::InvalidInput(
                "attitude profile matrix is not finite (a weight or vector is NaN or infinite)"
                    .into(),
            ));
        }
        // The general (bidiagonalising) SVD: nalgebra's special 3×3 path goes through BᵀB and
        // would square the spread of the singular values, which is large for the narrow
        // fields of view this is used with.
        let svd = DMatrix::from_fn(3, 3, |i, j| b[(i, j)]).svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return Err(EstimationError::InvalidInput(
                "SVD of the attitude profile failed".into(),
            ));
        };
        let u = Matrix3::from_fn(|i, j| u[(i, j)]);
        let v_t = Matrix3::from_fn(|i, j| v_t[(i, j)]);
        let s = [
            svd.singular_values[0],
            svd.singular_values[1],
            svd.singular_values[2],
        ];
        let d = (u.determinant() * v_t.determinant()).signum();
        // The solution is unique iff s2 + d·s3 > 0 (Markley 1988).
        // Written so that a NaN also fails the test.
        let determined = s[1] + d * s[2] > 1e-12 * s[0];
        if !determined {
            return Err(EstimationError::InvalidInput(format!(
                "the {} vector pairs do not determine a rotation (singular values {:.3e} {:.3e} {:.3e}): \
                 they are (nearly) all parallel",
                self.pairs, s[0], s[1], s[2]
            )));
        }
        let rotation = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
        let scatter = matrix(&self.source_scatter);
        let info =
            Matrix3::identity() * scatter.trace() - rotation * scatter * rotation.transpose();
        let covariance = info.try_inverse().ok_or_else(|| {
            EstimationError::InvalidInput(
                "the information matrix of the rotation is singular".into(),
            )
        })?;
        let loss = (self.norm_sum - 2.0 * (s[0] + s[1] + d * s[2])).max(0.0);
        let dof = 2.0 * self.pairs as f64 - 3.0;
        let variance_factor = if dof > 0.0 { loss / dof } else { 1.0 };
        Ok(WahbaSolution {
            rotation,
            covariance,
            loss,
            variance_factor,
            singular_values: s,
            pairs: self.pairs,
        })
    }
}
