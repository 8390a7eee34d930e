//! navcal-models: frames (docs/spec.md §2), camera models (docs/spec.md §3) and the calibration problems
//! (docs/spec.md §4) that implement the estimator's traits.

pub mod aberration;
pub mod camera;
pub mod dependence;
pub mod frames;
pub mod observation;
pub mod problems;
pub mod projection;
pub mod schemes;

pub use camera::{
    CameraModel, ModelChoice, ModelError, ModelKind, Pinhole, PointingPolynomial, StrictCamera,
};
pub use dependence::{Basis, Dependence, ResolvedDependence};
pub use frames::{Attitude, Detector, Mounting};
pub use observation::Observation;
pub use problems::{AttitudeNuisance, CalibrationLinearization, CalibrationProblem};
