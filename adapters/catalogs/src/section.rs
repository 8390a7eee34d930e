//! The `[catalog]` section of a scenario or a run configuration (docs/spec.md §7): which
//! synthetic Tycho-2-like catalog to draw — seed, star count, magnitude limit, epoch. It
//! lives with the catalogs, not the simulation, because star identification picks its
//! catalog by the same section.

use serde::{Deserialize, Serialize};

use crate::{CatalogError, SyntheticCatalog};

/// `[catalog]`: the synthetic catalog the simulation draws its stars from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CatalogSection {
    pub seed: u64,
    /// Number of stars over the whole sky brighter than `mag_limit`.
    pub count: usize,
    /// Faintest magnitude the camera detects (the paper: Tycho-2 brighter than 12).
    pub mag_limit: f64,
    /// Observation epoch, Julian years (catalogs with proper motion are propagated to it).
    pub epoch_jyear: f64,
}

impl CatalogSection {
    /// The synthetic catalog this section describes.
    pub fn build(&self) -> Result<SyntheticCatalog, CatalogError> {
        SyntheticCatalog::new(self.seed, self.count, self.mag_limit)
    }
}

impl Default for CatalogSection {
    fn default() -> Self {
        Self {
            seed: 2016,
            count: 2_500_000,
            mag_limit: 12.0,
            epoch_jyear: 2016.0,
        }
    }
}
