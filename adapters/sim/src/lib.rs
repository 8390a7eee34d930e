//! navcal-sim: the paper's experiment in software (docs/spec.md §6, §7) — scenarios, simulated
//! observations, the rendering of a scenario's sky into star images (§14.2), the row
//! generator for benchmarks, evaluation against the truth (eq. 26) and the Cramér-Rao bound
//! of a scenario.
//!
//! May depend on `navcal-models`, `navcal-estimator`, `navcal-io` (the files a simulation
//! writes, the camera TOML), `navcal-catalogs` (the sky it observes) and `navcal-images`
//! (the image encoders a rendering writes through); not on the pipeline or the lab. No
//! production crate depends on it (tests/tests/architecture.rs): only the CLI's `simulate`,
//! `render` and study commands, the lab and the tests.

pub mod crb;
pub mod drift;
pub mod evaluate;
pub mod generator;
pub mod render;
pub mod render_section;
pub mod scenario;
pub mod simulate;
