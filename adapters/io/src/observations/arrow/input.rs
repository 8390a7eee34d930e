//! Either observation format, as `calibrate` reads it: [`ObservationInput`] opens CSV, Arrow
//! IPC or Parquet by content or name (docs/spec.md §8.1–§8.2).

use std::fs::File;
use std::io::Read;
use std::path::Path;

use navcal_estimator::{EstimationError, ObservationSource};
use navcal_models::frames::Detector;
use navcal_models::Observation;

use crate::error::FileError;
use crate::observations::csv::{ObservationFile, ScanStats};
use crate::observations::skipped::BadRows;

use super::*;

// ---------------------------------------------------------------------------------------
// Either format.

/// Whether `path` is a Parquet file: by its first bytes (`PAR1`), else its `.parquet`
/// extension.
pub fn is_parquet_file(path: &Path) -> bool {
    let mut magic = [0u8; 4];
    let by_content = File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && &magic == PARQUET_MAGIC;
    by_content
        || path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("parquet"))
}

/// Whether `path` is a file of record batches that [`ArrowObservationFile`] reads: Arrow
/// IPC by its `.arrow` / `.feather` / `.ipc` extension or its first bytes, or Parquet
/// ([`is_parquet_file`]).
pub fn is_arrow_file(path: &Path) -> bool {
    if is_parquet_file(path) {
        return true;
    }
    let by_name = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "arrow" | "feather" | "ipc"));
    by_name || {
        let mut magic = [0u8; 6];
        File::open(path)
            .and_then(|mut f| f.read_exact(&mut magic))
            .is_ok()
            && &magic == ARROW_MAGIC
    }
}

/// An observation file of either format, as `calibrate` reads it.
#[derive(Clone, Debug)]
pub enum ObservationInput {
    Csv(ObservationFile),
    Arrow(ArrowObservationFile),
}

impl ObservationInput {
    /// Opens `path` as Arrow ([`is_arrow_file`]) or CSV.
    pub fn open(path: impl AsRef<Path>, detector: Detector) -> Result<Self, FileError> {
        let path = path.as_ref();
        if path.is_dir() {
            return Err(FileError::new(
                path,
                crate::error::FileErrorKind::Invalid(
                    "is a directory, not an observation file (CSV, Arrow or Parquet; \
docs/spec.md §8.1, §8.2)"
                        .into(),
                ),
            ));
        }
        if is_arrow_file(path) {
            Ok(Self::Arrow(ArrowObservationFile::open(path, detector)?))
        } else {
            Ok(Self::Csv(ObservationFile::open(path, detector)?))
        }
    }

    /// Validates the file; with `spill`, the validated observations go once to a binary
    /// scratch file in `spill_dir` that every later pass reads (see
    /// [`ObservationFile::scan_and_spill`]); without, every pass re-reads the file.
    pub fn scan(&mut self, spill: bool, spill_dir: Option<&Path>) -> Result<ScanStats, FileError> {
        match self {
            Self::Csv(f) if spill => f.scan_and_spill(spill_dir),
            Self::Csv(f) => f.scan(),
            Self::Arrow(f) if spill => f.scan_and_spill(spill_dir),
            Self::Arrow(f) => f.scan(),
        }
    }

    pub fn is_arrow(&self) -> bool {
        matches!(self, Self::Arrow(_))
    }

    /// What to do with a bad row (docs/spec.md §8.4); set before [`ObservationInput::scan`].
    pub fn with_bad_rows(self, policy: BadRows) -> Self {
        match self {
            Self::Csv(f) => Self::Csv(f.with_bad_rows(policy)),
            Self::Arrow(f) => Self::Arrow(f.with_bad_rows(policy)),
        }
    }

    /// Rows of each image together on every later pass, after [`ObservationInput::scan`]
    /// (see [`ObservationFile::group_by_image`]).
    pub fn group_by_image(&mut self) -> Result<(), FileError> {
        match self {
            Self::Csv(f) => f.group_by_image(),
            Self::Arrow(f) => f.group_by_image(),
        }
    }
}

impl ObservationSource<Observation> for ObservationInput {
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        match self {
            Self::Csv(f) => f.pass(visit),
            Self::Arrow(f) => f.pass(visit),
        }
    }
}
