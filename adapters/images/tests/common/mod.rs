//! Synthetic star images for the extraction tests: the library's (`extract::accuracy`).

#![allow(unused_imports)]

pub use navcal_images::extract::accuracy::{grid_stars, Frame, TrueStar};
