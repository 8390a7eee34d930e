//! Robust losses by iteratively reweighted passes (docs/spec.md §9 `--robust`), in the streaming
//! setting: the scale and the weights of a pass come from the previous accepted estimate.
//!
//! For each observation `z = ‖r‖ / σ̂`, with `r` its whitened residual rows and σ̂ a robust
//! per-row scale: `σ̂² = median(‖r‖²) / median(χ²_m)` (`m` rows per observation), the median
//! taken from a fixed log-spaced histogram so memory does not grow with the data. Weights:
//! Huber `min(1, k/z)`, Cauchy `1/(1+(z/k)²)`, clip `z ≤ k ? 1 : 0`.

use serde::{Deserialize, Serialize};

use crate::named::{Entry, Registry, UnknownName};

/// The robust loss of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RobustLoss {
    #[default]
    None,
    Huber {
        k: f64,
    },
    Cauchy {
        k: f64,
    },
    Clip {
        k: f64,
    },
}

impl RobustLoss {
    /// The threshold K in robust standard deviations (infinite when there is no loss).
    pub fn k(&self) -> f64 {
        match *self {
            RobustLoss::None => f64::INFINITY,
            RobustLoss::Huber { k } | RobustLoss::Cauchy { k } | RobustLoss::Clip { k } => k,
        }
    }

    /// Weight of an observation at normalised residual `z`.
    pub fn weight(&self, z: f64) -> f64 {
        match *self {
            RobustLoss::None => 1.0,
            RobustLoss::Huber { k } => {
                if z <= k {
                    1.0
                } else {
                    k / z
                }
            }
            RobustLoss::Cauchy { k } => 1.0 / (1.0 + (z / k).powi(2)),
            RobustLoss::Clip { k } => {
                if z <= k {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }
}

const BINS: usize = 2400;
const LOG_MIN: f64 = -60.0;
const LOG_MAX: f64 = 60.0;

/// Median of χ² with `m` degrees of freedom (Wilson–Hilferty; exact for m = 2).
fn chi2_median(m: usize) -> f64 {
    match m {
        0 => 1.0,
        1 => 0.454_936_423_119_572_8,
        2 => 2.0 * std::f64::consts::LN_2,
        _ => {
            let m = m as f64;
            m * (1.0 - 2.0 / (9.0 * m)).powi(3)
        }
    }
}

/// Streaming state of a robust loss: the scale in force and, while estimating, a histogram
/// of squared residual norms for the next scale.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RobustState {
    loss: RobustLoss,
    sigma: Option<f64>,
    estimating: bool,
    hist: Vec<u64>,
    flagged: Vec<(u64, f64)>,
    /// Observations that could not be evaluated at the last passes (weight 0), by label.
    #[serde(default)]
    excluded: Vec<u64>,
    rows: usize,
}

impl RobustState {
    pub fn new(loss: RobustLoss) -> Self {
        Self {
            loss,
            sigma: None,
            estimating: false,
            hist: Vec::new(),
            flagged: Vec::new(),
            excluded: Vec::new(),
            rows: 0,
        }
    }

    pub fn is_active(&self) -> bool {
        self.loss != RobustLoss::None
    }

    /// The robust per-row scale in force (none before the first estimating pass ends).
    pub fn sigma(&self) -> Option<f64> {
        self.sigma
    }

    pub fn set_estimating(&mut self, on: bool) {
        self.estimating = on;
    }

    pub fn begin_pass(&mut self) {
        if self.estimating {
            self.hist = vec![0; BINS];
            self.flagged.clear();
            self.excluded.clear();
        }
    }

    /// An observation that could not be evaluated: under a robust loss it is the grossest
    /// outlier there is, so it gets weight 0 and is listed rather than aborting the pass.
    pub fn exclude(&mut self, label: u64) {
        if !self.excluded.contains(&label) {
            self.excluded.push(label);
        }
    }

    pub fn excluded(&self) -> Vec<u64> {
        self.excluded.clone()
    }

    /// Weight of one observation with residual rows `r`.
    pub fn weight(&mut self, label: u64, r: &[f64]) -> f64 {
        if !self.is_active() {
            return 1.0;
        }
        let r2: f64 = r.iter().map(|v| v * v).sum();
        self.rows = r.len();
        if self.estimating {
            let l = if r2 > 0.0 { r2.log10() } else { LOG_MIN };
            let b =
                (((l - LOG_MIN) / (LOG_MAX - LOG_MIN)) * BINS as f64).clamp(0.0, (BINS - 1) as f64);
            self.hist[b as usize] += 1;
        }
        match self.sigma {
            None => 1.0,
            Some(s) => {
                let z = r2.sqrt() / s;
                let w = self.loss.weight(z);
                // Listed when beyond K robust σ (docs/spec.md §9), not when down-weighted: Cauchy
                // gives every row a weight below 1, and a list of every row says nothing.
                if self.estimating && z > self.loss.k() {
                    self.flagged.push((label, w));
                }
                w
            }
        }
    }

    pub fn end_pass(&mut self) {
        if !self.estimating || self.hist.is_empty() {
            return;
        }
        let total: u64 = self.hist.iter().sum();
        if total == 0 {
            return;
        }
        let half = total.div_ceil(2);
        let mut acc = 0;
        for (i, &c) in self.hist.iter().enumerate() {
            acc += c;
            if acc >= half {
                let l = LOG_MIN + (i as f64 + 0.5) / BINS as f64 * (LOG_MAX - LOG_MIN);
                let med_r2 = 10f64.powf(l);
                let s = (med_r2 / chi2_median(self.rows)).sqrt();
                let first = self.sigma.is_none();
                self.sigma = Some(s);
                if first {
                    // The flags of this pass were made without a scale; they are redone at
                    // the next estimating pass.
                    self.flagged.clear();
                }
                break;
            }
        }
    }

    pub fn flagged(&self) -> Vec<(u64, f64)> {
        self.flagged.clone()
    }

    /// The state a part of a pass folded elsewhere starts from: the loss and the scale in
    /// force, nothing seen yet (what the part sees comes back through [`Self::merge`]).
    pub fn for_part(&self) -> Self {
        Self {
            sigma: self.sigma,
            estimating: self.estimating,
            ..Self::new(self.loss)
        }
    }

    /// Adds what `part` saw of the same pass over other observations (a partition of the
    /// data folded elsewhere, docs/spec.md §5): histogram counts add, flagged and excluded
    /// rows append in the order the parts are merged. The scale follows at [`Self::end_pass`]
    /// of the merged state, so it is the median of the whole pass, not of a part.
    pub fn merge(&mut self, part: &RobustState) {
        if !part.hist.is_empty() {
            if self.hist.is_empty() {
                self.hist = vec![0; BINS];
            }
            for (a, b) in self.hist.iter_mut().zip(&part.hist) {
                *a += b;
            }
        }
        self.flagged.extend_from_slice(&part.flagged);
        for &e in &part.excluded {
            self.exclude(e);
        }
        self.rows = self.rows.max(part.rows);
    }
}

/// A constructor of a loss from its threshold `k`.
pub type MakeLoss = fn(f64) -> RobustLoss;

/// Every robust loss, by the names of `--robust`.
pub static LOSSES: Registry<MakeLoss> = Registry::new(
    "robust loss",
    &[
        Entry {
            name: "none",
            aliases: &[],
            make: |_| RobustLoss::None,
        },
        Entry {
            name: "huber",
            aliases: &[],
            make: |k| RobustLoss::Huber { k },
        },
        Entry {
            name: "cauchy",
            aliases: &[],
            make: |k| RobustLoss::Cauchy { k },
        },
        Entry {
            name: "clip",
            aliases: &[],
            make: |k| RobustLoss::Clip { k },
        },
    ],
);

impl RobustLoss {
    /// The loss named `name` (one of [`LOSSES`]) with threshold `k`.
    pub fn by_name(name: &str, k: f64) -> Result<Self, UnknownName> {
        LOSSES.parse(name).map(|make| make(k))
    }

    /// This loss's name in [`LOSSES`] (the entry that makes the same kind of loss).
    pub fn name(&self) -> &'static str {
        let kind = std::mem::discriminant(self);
        LOSSES
            .entries()
            .iter()
            .find(|e| std::mem::discriminant(&(e.make)(1.0)) == kind)
            .map_or("none", |e| e.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two estimating passes over rows with a known scale: the first sets σ̂, the second
    /// weights and lists. Rows are (label, residual).
    fn run(loss: RobustLoss, rows: &[(u64, [f64; 2])]) -> (f64, Vec<(u64, f64)>) {
        let mut st = RobustState::new(loss);
        st.set_estimating(true);
        for _ in 0..2 {
            st.begin_pass();
            for (label, r) in rows {
                st.weight(*label, r);
            }
            st.end_pass();
        }
        (st.sigma().unwrap(), st.flagged())
    }

    fn rows() -> Vec<(u64, [f64; 2])> {
        // 1000 rows with ‖r‖ spread over (0, 2], and three far outliers.
        let mut v: Vec<(u64, [f64; 2])> =
            (1..=1000).map(|i| (i, [i as f64 / 500.0, 0.0])).collect();
        v.extend([
            (2001, [50.0, 0.0]),
            (2002, [0.0, -80.0]),
            (2003, [30.0, 40.0]),
        ]);
        v
    }

    #[test]
    fn every_loss_lists_exactly_the_rows_beyond_k() {
        for loss in [
            RobustLoss::Huber { k: 5.0 },
            RobustLoss::Cauchy { k: 5.0 },
            RobustLoss::Clip { k: 5.0 },
        ] {
            let (sigma, flagged) = run(loss, &rows());
            // Median ‖r‖² of the 1003 rows is that of row 502: (502/500)², histogram-binned.
            let expect = (502.0f64 / 500.0).powi(2) / (2.0 * std::f64::consts::LN_2);
            // Bins are 0.05 decade wide, so the binned median is within ±6 % in ‖r‖².
            approx::assert_relative_eq!(sigma * sigma, expect, max_relative = 0.07);
            let labels: Vec<u64> = flagged.iter().map(|f| f.0).collect();
            assert_eq!(labels, vec![2001, 2002, 2003], "{loss:?}");
            for (_, w) in &flagged {
                assert!(*w < loss.weight(5.0) + 1e-12, "{loss:?}: weight {w}");
            }
        }
    }

    #[test]
    fn merged_parts_give_the_scale_and_flags_of_one_pass() {
        let loss = RobustLoss::Cauchy { k: 5.0 };
        let all = rows();
        let (sigma, flagged) = run(loss, &all);
        // The same two estimating passes, each over three parts merged in order.
        let mut st = RobustState::new(loss);
        for _ in 0..2 {
            st.set_estimating(true);
            st.begin_pass();
            for part in all.chunks(400) {
                let mut p = st.clone();
                p.begin_pass();
                for (label, r) in part {
                    p.weight(*label, r);
                }
                st.merge(&p);
            }
            st.end_pass();
        }
        assert_eq!(st.sigma().unwrap(), sigma);
        assert_eq!(st.flagged(), flagged);
    }

    #[test]
    fn no_loss_lists_nothing_and_k_is_infinite() {
        assert_eq!(RobustLoss::None.k(), f64::INFINITY);
        let mut st = RobustState::new(RobustLoss::None);
        st.set_estimating(true);
        st.begin_pass();
        assert_eq!(st.weight(1, &[1e9, 0.0]), 1.0);
        st.end_pass();
        assert!(st.flagged().is_empty());
    }
}
