//! navcal-sim: the paper's experiment in software (docs/spec.md §6, §7) — scenarios, simulated
//! observations, the row generator for benchmarks, evaluation against the truth (eq. 26)
//! and the Cramér-Rao bound of a scenario.
//!
//! May depend on `navcal-models`, `navcal-estimator`, `navcal-io` (the files a simulation
//! writes, the camera TOML) and `navcal-catalogs` (the sky it observes); not on the
//! pipeline or the lab.

pub mod crb;
pub mod drift;
pub mod evaluate;
pub mod generator;
pub mod render_section;
pub mod scenario;
pub mod simulate;
