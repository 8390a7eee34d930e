//! navcal-adapters: everything that talks to the outside world — star catalogs (synthetic,
//! Tycho-2, Hipparcos, Gaia DR3 binary, CSV), the observation, camera and calibration files
//! of SPEC §8, stellar aberration, the simulator and evaluation of SPEC §6–§7, the config
//! driven pipelines (`calibrate`, `experiment paper`, `compare`, `study`), checkpoints,
//! reports and plots. It wires `models` problems to `estimator` solvers; the CLI only calls it.
pub mod aberration;
pub mod bench;
pub mod calib_file;
pub mod camera_file;
pub mod catalog;
pub mod checkpoint;
pub mod compare;
pub mod crb;
pub mod evaluate;
pub mod experiment;
pub mod obs_arrow;
pub mod obs_csv;
pub mod pipeline;
pub mod pixels;
pub mod plots;
pub mod report;
pub mod scenario;
pub mod simulate;
pub mod study;
