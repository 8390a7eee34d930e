//! navcal-models: frames (SPEC §2), camera models (SPEC §3) and the calibration problems
//! (SPEC §4) that implement the estimator's traits.

pub mod aberration;
pub mod camera;
pub mod frames;
pub mod observation;
pub mod problems;
pub mod schemes;

pub use camera::{
    CameraModel, ModelChoice, ModelError, ModelKind, Pinhole, PointingPolynomial, StrictCamera,
};
pub use frames::{Attitude, Detector, Mounting};
pub use observation::Observation;
pub use problems::{AttitudeNuisance, CalibrationLinearization, CalibrationProblem};
