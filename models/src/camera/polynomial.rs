//! The pointing-angle polynomial (SPEC §3.3, eq. 11).
//! SKELETON: the implementation is being written.

use serde::{Deserialize, Serialize};

use crate::frames::Detector;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointingPolynomial {
    pub detector: Detector,
    pub degree: u32,
    /// Coefficients of tx on the scaled monomials (x/hx, y/hy), in term order.
    pub ax: Vec<f64>,
    /// Coefficients of ty on the scaled monomials.
    pub ay: Vec<f64>,
}
