//! navcal-lis: lost-in-space star identification (docs/spec.md §14.5) — which catalog stars
//! an image shows when nothing is known of its attitude and its field of view is known only
//! within a range. It owns the pattern database (built from a catalog, stored in a versioned
//! binary file that is memory-mapped when used: `db`, `build`), the 4-star pattern key
//! (`pattern`) and the solve of one image's star directions (`solve`), with the false-match
//! probability of its verification (`verify`). It knows catalogs and rotations (the
//! estimator's Wahba solver), not camera models nor image files: navcal-images turns pixels
//! into directions and calls it when `identify` has no attitude prior.
//!
//! Why 4-star patterns with edge-ratio keys (tetra3 / cedar-solve) rather than triangles or
//! the pyramid: one hash look-up per pattern gives a handful of candidates, independent of
//! the catalog's size, and the five ratios do not depend on the focal length, so an unknown
//! field of view within a range costs nothing extra — the FOV comes out of the match from
//! the pattern's largest edge. Triangles need a separate search over scale; the pyramid's
//! pair catalogue is sorted by angle, which assumes the focal length.

mod build;
mod db;
mod grid;
mod pattern;
mod solve;
mod verify;

pub use build::{build_database, BuildParams};
pub use db::{seal, Database, DbHeader, Region, FORMAT_VERSION, MAGIC};
pub use solve::{solve, Field, Solution, SolveOutcome, SolveParams, Unsolved};
pub use verify::binomial_tail;

use std::path::PathBuf;

/// Errors of building, reading or writing a database; a solve that fails is an outcome,
/// not an error.
#[derive(Debug, thiserror::Error)]
pub enum LisError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a usable lost-in-space database: {message}", path.display())]
    Format { path: PathBuf, message: String },
    #[error("lost-in-space database: {0}")]
    Parameter(String),
}
