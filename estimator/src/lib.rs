//! navcal-estimator: a generic streaming least-squares framework (SPEC §4-§5). It knows
//! nothing about cameras. A [`problem::Problem`] gives residual rows and their Jacobian per
//! observation; [`normal::NormalEquations`] folds them; a [`solver::Solver`] decides steps;
//! a [`scheme::Scheme`] orders solves over parameter masks; [`diagnostics`] explains the
//! result. See `docs/embedding.md` for using it outside navcal.

pub mod diagnostics;
pub mod error;
pub mod linearization;
pub mod normal;
pub mod params;
pub mod problem;
pub mod robust;
pub mod scheme;
pub mod solver;
pub mod source;
pub mod summary;

pub use diagnostics::{Correlation, Diagnostics};
pub use error::{EstimationError, SingularNormals};
pub use linearization::{Linearization, StreamingLinearization};
pub use normal::NormalEquations;
pub use params::{Mask, Parameter};
pub use problem::{EvalError, Jacobian, LocalParameters, Problem};
pub use robust::RobustLoss;
pub use scheme::{Scheme, SchemeSummary, Stage};
pub use solver::{GaussNewton, Solver};
pub use source::{FnSource, ObservationSource, SliceSource};
pub use summary::{IterationRecord, SolveSummary, Termination};
