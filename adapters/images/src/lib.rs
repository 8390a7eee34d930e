//! navcal-images: the front half of a calibration — star images in, identified stars out
//! (docs/spec.md §14). Image files, rendering of a scenario's sky into images, star
//! extraction (background, detection, centroiding) and identification against a catalog.
//!
//! May depend on `navcal-estimator` (the PSF fit is a least-squares problem like any other),
//! `navcal-models`, `navcal-io`, `navcal-catalogs` and `navcal-sim` (a rendering is a
//! simulation); the pipeline, the lab and the CLI may use it, never the other way round.

pub mod batch;
pub mod extract;
pub mod formats;
pub mod identify;
pub mod raster;
pub mod render;

pub use raster::{Image, RasterError};
