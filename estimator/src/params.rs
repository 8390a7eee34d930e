//! Parameter vectors: names, units and the masks that say which parameters a solve frees.
//!
//! A scheme (docs/spec.md §1, §4) is a sequence of solves over masks of one parameter vector, in the
//! way GIANT's `estimation_parameters` and Ceres's constant parameter blocks work: the
//! problem always evaluates the full vector, the mask picks the columns a solve moves.

use serde::{Deserialize, Serialize};

use crate::error::EstimationError;

/// One scalar parameter of a problem.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// Name used in diagnostics and configs (`pitch`, `x0`, `ax3`, ...).
    pub name: String,
    /// Unit of the internal value (`rad`, `px`, `mm`, `1`, ...).
    pub unit: String,
    /// Typical magnitude of a change of this parameter; step-size tests divide by it so
    /// that one tolerance serves radians, pixels and millimetres.
    pub scale: f64,
    /// Group a scheme can free as a whole (`external`, `internal`, ...).
    pub group: String,
}

impl Parameter {
    pub fn new(
        name: impl Into<String>,
        unit: impl Into<String>,
        scale: f64,
        group: impl Into<String>,
    ) -> Self {
        Self {
            name: name.into(),
            unit: unit.into(),
            scale,
            group: group.into(),
        }
    }
}

/// Which parameters of a vector are free in a solve.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mask {
    free: Vec<bool>,
}

impl Mask {
    /// Every parameter free.
    pub fn all(n: usize) -> Self {
        Self {
            free: vec![true; n],
        }
    }

    /// No parameter free.
    pub fn none(n: usize) -> Self {
        Self {
            free: vec![false; n],
        }
    }

    /// Free exactly the parameters in `range`.
    pub fn range(n: usize, range: std::ops::Range<usize>) -> Self {
        let mut m = Self::none(n);
        for i in range {
            m.free[i] = true;
        }
        m
    }

    /// Free every parameter whose name or group is listed; a selector that matches
    /// nothing is an error (so a typo in a scheme never silently freezes a parameter).
    pub fn from_selectors(
        params: &[Parameter],
        selectors: &[String],
    ) -> Result<Self, EstimationError> {
        let mut m = Self::none(params.len());
        for sel in selectors {
            let mut hit = false;
            for (i, p) in params.iter().enumerate() {
                if sel == "all" || p.name == *sel || p.group == *sel {
                    m.free[i] = true;
                    hit = true;
                }
            }
            if !hit {
                return Err(EstimationError::InvalidInput(format!(
                    "`{sel}` names no parameter or group of this problem"
                )));
            }
        }
        Ok(m)
    }

    pub fn from_flags(free: Vec<bool>) -> Self {
        Self { free }
    }

    pub fn len(&self) -> usize {
        self.free.len()
    }

    pub fn is_empty(&self) -> bool {
        self.free.is_empty()
    }

    pub fn is_free(&self, i: usize) -> bool {
        self.free[i]
    }

    pub fn set(&mut self, i: usize, free: bool) {
        self.free[i] = free;
    }

    /// Indices of the free parameters, in order.
    pub fn free_indices(&self) -> Vec<usize> {
        (0..self.free.len()).filter(|&i| self.free[i]).collect()
    }

    pub fn n_free(&self) -> usize {
        self.free.iter().filter(|&&f| f).count()
    }
}
