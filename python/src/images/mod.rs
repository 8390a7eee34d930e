//! The images front end from Python (docs/spec.md §14.3–§14.5, `navcal.extract`,
//! `navcal.identify`): the same drivers as `navcal extract` and `navcal identify`, with the
//! files of their flags replaced by columns. It owns no algorithm: images are read by
//! `navcal_images::formats` (or taken from a 2-D numpy array as a file's stored raster, then
//! the camera's readout orientation), stars are measured by `navcal_images::extract`,
//! identified by `navcal_images::identify` (with a prior, or lost in space against a
//! `navcal_lis` database), and the observation rows are `identify::output::observation_rows`,
//! the rows the CLI writes.
//!
//! `extract` reads images (files or numpy arrays) and measures their stars; `identify` takes
//! stars (a file or columns) and attitudes (or none: lost in space) to observation rows.

mod extract;
mod identify;

pub(crate) use extract::{extract_images, list_images};
pub(crate) use identify::identify_stars;

/// An image the batch skipped: its number, its name, why.
type SkippedImage = (usize, String, String);

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);
