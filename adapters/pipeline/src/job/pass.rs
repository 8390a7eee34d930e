//! What crosses between a calibration job and whoever folds its passes (docs/distributed.md):
//! the [`Task`] (which pass, at which parameter point, under which robust scale) and the
//! [`Part`] one part of the data gives back for it (normal equations, cost, robust-scale
//! histogram, screening counts, attitude corrections), mergeable in any order. Both are
//! serde values, so a part may be folded in another process; never observations.

use serde::{Deserialize, Serialize};

use navcal_estimator::{EstimationError, NormalEquations, RobustState, Screening};
use navcal_models::frames::Attitude;
use navcal_models::problems::AttitudeCorrection;

use crate::SCREEN_WORST;

/// One pass over every part of the data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Op {
    /// Normal equations over `free` at `x`.
    Normals { x: Vec<f64>, free: Vec<usize> },
    /// Σ w r² at `x`.
    Cost { x: Vec<f64> },
    /// The robust loss's estimating pass at an accepted `x`: the histogram of the next scale.
    Accept { x: Vec<f64> },
    /// The screening's first pass (its robust scale) at the solution.
    ScreenScale { x: Vec<f64> },
    /// The screening's second pass against the scale `sigma`.
    ScreenCount { x: Vec<f64>, sigma: f64 },
    /// Each image's attitude correction at the solution `x` (`--attitude-out`,
    /// docs/spec.md §8.7), its σ scaled by the last stage's `variance_factor`.
    Attitudes { x: Vec<f64>, variance_factor: f64 },
}

/// A pass as the job asks for it: what to fold, under the robust state in force.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Task {
    pub op: Op,
    /// The robust loss's state on the job's side (the scale in force, nothing seen yet).
    pub robust: RobustState,
}

impl Task {
    /// The pass `op` under the job's robust state `robust` (its scale, nothing seen).
    pub fn new(op: Op, robust: &RobustState) -> Self {
        let mut robust = robust.for_part();
        robust.set_estimating(false);
        Self { op, robust }
    }
}

/// One image's attitude correction as a part sends it
/// ([`AttitudeCorrection`] is not serialisable).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttitudeRow {
    pub image: u64,
    pub q: [f64; 4],
    pub correction_arcsec: [f64; 3],
    pub sigma_arcsec: [f64; 3],
    pub rows: u64,
}

impl AttitudeRow {
    pub fn of(c: &AttitudeCorrection) -> Self {
        Self {
            image: c.image,
            q: c.corrected.q,
            correction_arcsec: c.correction_arcsec,
            sigma_arcsec: c.sigma_arcsec,
            rows: c.rows,
        }
    }

    pub fn correction(&self) -> AttitudeCorrection {
        AttitudeCorrection {
            image: self.image,
            corrected: Attitude { q: self.q },
            correction_arcsec: self.correction_arcsec,
            sigma_arcsec: self.sigma_arcsec,
            rows: self.rows,
        }
    }
}

/// What one part (or a merge of parts) gives back for a task.
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
pub struct Part {
    pub normals: Option<NormalEquations>,
    pub cost: f64,
    pub robust: Option<RobustState>,
    pub screening: Option<Screening>,
    /// The image of each row the robust loss flagged or excluded (to order them as the
    /// single-process image-grouped pass does).
    pub images: Vec<(u64, u64)>,
    /// The attitude corrections of the part's images ([`Op::Attitudes`]).
    #[serde(default)]
    pub attitudes: Vec<AttitudeRow>,
}

impl Part {
    /// Adds `b`, a part of the same task (the order of merging changes only the rounding of
    /// the sums).
    pub fn merge(&mut self, b: Part) -> Result<(), EstimationError> {
        self.normals = match (self.normals.take(), b.normals) {
            (Some(mut x), Some(y)) => {
                x.merge(&y)?;
                Some(x)
            }
            (x, y) => x.or(y),
        };
        self.cost += b.cost;
        self.robust = match (self.robust.take(), b.robust) {
            (Some(mut x), Some(y)) => {
                x.merge(&y);
                Some(x)
            }
            (x, y) => x.or(y),
        };
        self.screening = match (self.screening.take(), b.screening) {
            (Some(mut x), Some(y)) => {
                x.merge(&y, SCREEN_WORST);
                Some(x)
            }
            (x, y) => x.or(y),
        };
        self.images.extend(b.images);
        self.attitudes.extend(b.attitudes);
        Ok(())
    }
}

/// The job's robust state after the estimating pass whose merged part is `part` (the
/// solver's `accept`): the scale of the whole pass, from the merged histogram.
pub fn absorb_scale(robust: &mut RobustState, part: &Part) {
    robust.set_estimating(true);
    robust.begin_pass();
    if let Some(p) = &part.robust {
        robust.merge(p);
    }
    robust.end_pass();
    robust.set_estimating(false);
}

/// The rows a non-estimating pass (`part`, merged) could not evaluate join the job's
/// excluded list, as they do in the single-process fold.
pub fn note_excluded(robust: &mut RobustState, part: &Part) {
    if let Some(r) = &part.robust {
        for e in r.excluded() {
            robust.exclude(e);
        }
    }
}
