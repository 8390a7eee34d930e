//! navcal-lab: the config-driven experiments around a calibration — `run` and `experiment
//! paper`, the Monte Carlo and robust studies, `compare`, the paper report and the plots,
//! with the statistics over seeds and runs written once (`stats`).
//!
//! The top room: it may depend on every library crate (`navcal-pipeline`, `navcal-images`, `navcal-sim`,
//! `navcal-io`, `navcal-catalogs`, `navcal-models`, `navcal-estimator`); only the CLI and
//! the test crate depend on it.

pub mod compare;
pub mod error;
pub mod experiment;
pub mod images;
pub mod images_experiment;
pub mod judge;
pub mod plots;
pub mod prediction;
pub mod report;
pub mod stats;
pub mod study;
pub mod thermal_experiment;
