//! navcal-images: the front half of a calibration — star images in, identified stars out
//! (docs/spec.md §14). Image files, star extraction (background, detection, centroiding)
//! and identification against a catalog. Rendering simulated images is the simulator's
//! (`navcal_sim::render`), which writes through this crate's encoders.
//!
//! May depend on `navcal-estimator` (the PSF fit is a least-squares problem like any other),
//! `navcal-models`, `navcal-io`, `navcal-catalogs` and `navcal-lis`; never on `navcal-sim`
//! (tests/tests/architecture.rs). The pipeline, the lab and the CLI may use it, never the
//! other way round.

pub mod batch;
pub mod extract;
pub mod formats;
pub mod identify;
pub mod raster;

pub use raster::{Image, RasterError};
