//! navcal-estimator: a generic streaming least-squares framework (`docs/spec.md` §4-§5). It
//! knows nothing about cameras. A [`Problem`] gives residual rows and their [`Jacobian`]
//! per observation; a [`Linearization`] folds one pass of them into [`NormalEquations`]; a
//! [`Solver`] builds a [`StepMachine`] that decides steps, run by one driver ([`drive`], or
//! argmin's executor through [`run_argmin`]) that owns the history, the iteration cap, the
//! checkpoints ([`SolverState`]) and the [`SolveSummary`]; a [`Scheme`] orders solves over
//! parameter selectors; [`Diagnostics`] explain the result; [`LocalEstimate`]s give back the eliminated per-group
//! nuisance at the solution (`StreamingLinearization::recover_locals`). [`SharedBlockNormals`] is the
//! fast accumulator for rows that share one design row; [`WahbaSolution`] is the
//! closed-form rotation of Wahba's problem; [`ParallelSliceLinearization`] folds in-memory
//! data on several threads. Names of solvers and robust losses come from one table each
//! ([`SOLVERS`], [`LOSSES`]). See `docs/embedding.md` for using it outside navcal.

mod argmin_glue;
mod block;
mod damping;
mod diagnostics;
mod error;
mod linearization;
mod lm;
mod locals;
mod named;
mod normal;
mod parallel;
mod params;
mod problem;
mod registry;
mod robust;
mod scheme;
mod screening;
mod solver;
mod source;
mod summary;
mod tracking;
mod wahba;

pub use argmin_glue::{
    run_argmin, ArgminGaussNewton, ArgminLevenbergMarquardt, ArgminSteps, HistoryObserver,
    LinearizationOperator, StreamState,
};
pub use block::SharedBlockNormals;
pub use damping::Damping;
pub use diagnostics::{Correlation, Diagnostics};
pub use error::{EstimationError, SingularNormals, SourceError};
pub use linearization::{Linearization, StreamingLinearization};
pub use lm::{LevenbergMarquardt, LevenbergMarquardtSteps};
pub use locals::LocalEstimate;
pub use named::{Entry, Registry, UnknownName};
pub use normal::NormalEquations;
pub use parallel::{fold_slice, thread_pool, ParallelSliceLinearization, SameGroup};
pub use params::{Mask, Parameter};
pub use problem::{EvalError, Evaluator, LocalParameters, Problem};
pub use registry::{solver_by_name, MakeSolver, SOLVERS};
pub use robust::{MakeLoss, RobustLoss, RobustState, LOSSES};
pub use scheme::{Scheme, SchemeState, SchemeSummary, Stage};
pub use screening::{
    screen, screen_count, screen_scale, screen_scale_part, screen_scale_state, Screening, FAR_Z,
};
pub use solver::{
    drive, GaussNewton, GaussNewtonSteps, Progress, Solver, SolverState, Step, StepMachine,
};
pub use source::{FnSource, ObservationSource, SliceSource, Visit};
pub use summary::{IterationRecord, SolveSummary, Termination};
pub use tracking::ForgettingTracker;
pub use wahba::{AttitudeProfile, WahbaSolution};
