//! navcal-io: every file navcal reads or writes (docs/spec.md §8) — observations (CSV, Arrow, the
//! spill file, their validation), camera TOML, calibration JSON, pixels/LOS CSV, attitude
//! corrections and solver checkpoints — with one error type, [`FileError`], that names file, line and column.
//!
//! May depend on `navcal-models` (the types the files hold, aberration) and
//! `navcal-estimator` (the `ObservationSource` the readers implement); nothing above it.

pub mod atomic;
pub mod attitude_file;
pub mod calib_file;
pub mod camera_file;
pub mod checkpoint;
pub mod error;
pub mod fields;
pub mod kind;
pub mod limits;
pub mod los_file;
pub mod nonfinite;
pub mod observations;
pub mod options;
pub mod pixels;
pub mod run_files;
pub mod toml_error;

pub use error::{FileError, FileErrorKind};
