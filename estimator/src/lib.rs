//! navcal-estimator: a generic streaming least-squares framework (SPEC §4-§5). It knows
//! nothing about cameras. A [`problem::Problem`] gives residual rows and their Jacobian per
//! observation; [`normal::NormalEquations`] folds them; a [`solver::Solver`] decides steps;
//! a [`scheme::Scheme`] orders solves over parameter masks; [`diagnostics`] explains the
//! result. Solvers: [`solver::GaussNewton`], [`lm::LevenbergMarquardt`], and argmin-driven
//! ones in [`argmin_glue`]; [`block::SharedBlockNormals`] is the fast accumulator for rows
//! that share one design row; [`wahba`] is the closed-form rotation of Wahba's problem;
//! [`parallel`] folds in-memory data on several threads. See `docs/embedding.md` for using
//! it outside navcal.

pub mod argmin_glue;
pub mod block;
pub mod diagnostics;
pub mod error;
pub mod linearization;
pub mod lm;
pub mod normal;
pub mod parallel;
pub mod params;
pub mod problem;
pub mod robust;
pub mod scheme;
pub mod solver;
pub mod source;
pub mod summary;
pub mod wahba;

pub use argmin_glue::{ArgminGaussNewton, ArgminLevenbergMarquardt, ArgminNativeGaussNewton};
pub use block::SharedBlockNormals;
pub use diagnostics::{Correlation, Diagnostics};
pub use error::{EstimationError, SingularNormals};
pub use linearization::{Linearization, StreamingLinearization};
pub use lm::LevenbergMarquardt;
pub use normal::NormalEquations;
pub use parallel::ParallelSliceLinearization;
pub use params::{Mask, Parameter};
pub use problem::{EvalError, Evaluator, Jacobian, LocalParameters, Problem};
pub use robust::RobustLoss;
pub use scheme::{Scheme, SchemeState, SchemeSummary, Stage};
pub use solver::{GaussNewton, Solver, SolverState};
pub use source::{FnSource, ObservationSource, SliceSource, Visit};
pub use summary::{IterationRecord, SolveSummary, Termination};
pub use wahba::{AttitudeProfile, WahbaSolution};
