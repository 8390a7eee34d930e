//! Robust losses by iteratively reweighted passes (SPEC §9 `--robust`), in the streaming
//! setting: the scale and the weights of a pass come from the previous accepted estimate.
//!
//! For each observation `z = ‖r‖ / σ̂`, with `r` its whitened residual rows and σ̂ a robust
//! per-row scale: `σ̂² = median(‖r‖²) / median(χ²_m)` (`m` rows per observation), the median
//! taken from a fixed log-spaced histogram so memory does not grow with the data. Weights:
//! Huber `min(1, k/z)`, Cauchy `1/(1+(z/k)²)`, clip `z ≤ k ? 1 : 0`.

use serde::{Deserialize, Serialize};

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
            rows: 0,
        }
    }

    pub fn is_active(&self) -> bool {
        self.loss != RobustLoss::None
    }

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
        }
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
                let w = self.loss.weight(r2.sqrt() / s);
                if self.estimating && w < 1.0 {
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
}
