//! Levenberg-Marquardt's damping state and Nielsen's rule for updating it (Madsen, Nielsen
//! & Tingleff, "Methods for non-linear least squares problems", 2004, eq. 3.16): the state a
//! checkpoint saves between iterations (`SolverState`), so its own module, beneath both the
//! solver mechanism and LM.

use serde::{Deserialize, Serialize};

/// Nielsen's damping state: `(λ, ν)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Damping {
    pub lambda: f64,
    nu: f64,
}

impl Damping {
    pub(crate) fn new(lambda: f64) -> Self {
        Self { lambda, nu: 2.0 }
    }

    pub(crate) fn accepted(&mut self, rho: f64) {
        let f = 1.0 - (2.0 * rho - 1.0).powi(3);
        self.lambda *= f.max(1.0 / 3.0);
        self.nu = 2.0;
    }

    pub(crate) fn rejected(&mut self) {
        self.lambda *= self.nu;
        self.nu *= 2.0;
    }
}
