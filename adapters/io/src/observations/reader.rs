//! One streaming, validating observation reader over any row format (docs/spec.md §8.1,
//! §8.4, §5): the scan, the spill, the grouping by image, the passes in chunks, the bad-row
//! policy and the check that a file did not change between passes are written once here;
//! a [`RowFormat`] (the CSV's [`CsvRows`](super::csv::CsvRows), Arrow IPC and Parquet's
//! [`BatchRows`](super::arrow::BatchRows)) says how one pass reads its rows.
//!
//! The reader never holds the file as parsed observations: a pass re-reads it (or the
//! binary scratch file of [`ObservationReader::scan_and_spill`]) and hands out chunks, so
//! memory is constant in the number of rows.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use navcal_estimator::{EstimationError, ObservationSource};
use navcal_models::frames::Detector;
use navcal_models::Observation;

use crate::error::{FileError, FileErrorKind};
use crate::observations::csv::{group_spill, ScanStats, DEFAULT_CHUNK_ROWS};
use crate::observations::row::ObsRow;
use crate::observations::skipped::{BadRows, SkippedRows};
use crate::observations::spill::ObservationSpill;
use crate::observations::validate::{validating_scan, PassTotals, Tracking};

/// What one pass of a format is asked to do.
#[derive(Clone, Copy, Debug)]
pub struct PassSetup<'a> {
    pub path: &'a Path,
    pub detector: Detector,
    pub bad_rows: BadRows,
    /// Only the first this many images (accuracy versus number of images).
    pub image_limit: Option<u64>,
    /// The scan's statistics, once scanned (an unordered row is then a changed file).
    pub scanned: Option<&'a ScanStats>,
    pub tracking: Tracking,
    /// Read every row as written, with its carried columns (`star_id`, `mag`), taking the
    /// header the file has now (converters, tools).
    pub carry_extras: bool,
}

/// How one file format reads its rows: opened once (its layout: the header or schema), then
/// one [`RowFormat::drive`] per pass.
pub trait RowFormat: Clone + std::fmt::Debug + Sized {
    /// Opens `path` and checks its header or schema.
    fn open(path: &Path) -> Result<Self, FileError>;

    /// One pass: read, parse, validate, convert, each good row to `on_row`; bad rows to the
    /// setup's policy. Format errors become `E` through `wrap`; `on_row`'s pass through.
    fn drive<E>(
        &self,
        setup: &PassSetup<'_>,
        wrap: &dyn Fn(FileError) -> E,
        on_row: &mut dyn FnMut(&ObsRow, Observation) -> Result<(), E>,
    ) -> Result<PassTotals, E>;

    fn has_velocity(&self) -> bool;

    /// The column names, in file order.
    fn names(&self) -> &[String];

    /// Columns carried but not used by the solve.
    fn ignored(&self) -> Vec<String>;

    /// The position of the `image` column (named when an image reappears).
    fn image_column(&self) -> usize;

    /// The error of a file without rows.
    fn no_rows(path: &Path) -> FileError {
        FileError::new(path, FileErrorKind::NoRows)
    }

    /// The bytes a scan read.
    fn bytes(path: &Path, totals: &PassTotals) -> u64;
}

/// A streaming, validating reader of one observation file of format `F`.
#[derive(Clone, Debug)]
pub struct ObservationReader<F: RowFormat> {
    path: PathBuf,
    detector: Detector,
    chunk_rows: usize,
    image_limit: Option<u64>,
    format: F,
    scanned: Option<ScanStats>,
    /// The validated observations of the last [`ObservationReader::scan_and_spill`].
    spill: Option<Arc<ObservationSpill>>,
    bad_rows: BadRows,
    /// How the last scan tracked images, which every later pass reuses (meaningful only
    /// while `scanned` is set; see [`ObservationReader::pass_tracking`]).
    tracking: Tracking,
}

impl<F: RowFormat> ObservationReader<F> {
    /// Opens `path` and checks its header; centroids are checked against `detector`.
    pub fn open(path: impl AsRef<Path>, detector: Detector) -> Result<Self, FileError> {
        let path = path.as_ref().to_path_buf();
        let format = F::open(&path)?;
        Ok(Self {
            path,
            detector,
            chunk_rows: DEFAULT_CHUNK_ROWS,
            image_limit: None,
            format,
            scanned: None,
            spill: None,
            bad_rows: BadRows::Fail,
            tracking: Tracking::Exact,
        })
    }

    /// What to do with a bad row (docs/spec.md §8.4): fail (the default) or skip it.
    pub fn with_bad_rows(mut self, policy: BadRows) -> Self {
        self.bad_rows = policy;
        self.scanned = None;
        self.spill = None;
        self
    }

    /// Most observations per chunk handed to the solver (at least 1).
    pub fn with_chunk_rows(mut self, rows: usize) -> Self {
        self.chunk_rows = rows.max(1);
        self
    }

    /// Use only the first `images` images of the file (accuracy versus number of images).
    pub fn with_image_limit(mut self, images: Option<u64>) -> Self {
        self.image_limit = images;
        self.scanned = None;
        self.spill = None;
        self
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    pub fn has_velocity(&self) -> bool {
        self.format.has_velocity()
    }

    /// The statistics of the last successful [`ObservationReader::scan`].
    pub fn stats(&self) -> Option<&ScanStats> {
        self.scanned.as_ref()
    }

    /// Validates the whole file once and returns its statistics. Later passes check that
    /// they see the same number of rows, so a file changed in between is an error rather
    /// than a silently different solve.
    pub fn scan(&mut self) -> Result<ScanStats, FileError> {
        self.scanned = None;
        self.spill = None;
        let (totals, (), tracking) =
            validating_scan(|t| Ok((self.drive(t, &|e| e, &mut |_, _| Ok(()), false)?, ())))?;
        self.tracking = tracking;
        self.finish_scan(totals)
    }

    /// [`ObservationReader::scan`], writing the validated observations once to a compact
    /// binary scratch file in `dir` (the system temporary directory when `None`); every
    /// later pass reads that file instead of parsing the file again. The scratch file is
    /// unnamed and vanishes with the reader; memory stays constant in the number of rows.
    pub fn scan_and_spill(&mut self, dir: Option<&Path>) -> Result<ScanStats, FileError> {
        self.scanned = None;
        self.spill = None;
        let (totals, mut spill, tracking) = validating_scan(|t| {
            let mut spill = ObservationSpill::create(dir)?;
            let totals = self.drive(t, &|e| e, &mut |_, obs| spill.push(&obs), false)?;
            Ok((totals, spill))
        })?;
        spill.finish()?;
        self.tracking = tracking;
        let stats = self.finish_scan(totals)?;
        self.spill = Some(Arc::new(spill));
        Ok(stats)
    }

    /// Whether later passes read a scratch file rather than the file.
    pub fn is_spilled(&self) -> bool {
        self.spill.is_some()
    }

    /// Makes later passes deliver the rows of each image together, as the per-image
    /// attitude term needs (docs/spec.md §11.1): nothing to do when the scan found every
    /// image contiguous; the spilled observations sorted by image (stable: file order
    /// within an image) when they are not; an error naming the first reappearing row and
    /// saying how to sort when there is no spill to sort.
    pub fn group_by_image(&mut self) -> Result<(), FileError> {
        let again = self.scanned.as_ref().and_then(|s| s.first_reappearance);
        let column = self.format.image_column();
        self.spill =
            group_spill(&self.path, self.spill.as_deref(), again, column)?.or(self.spill.take());
        Ok(())
    }

    fn finish_scan(&mut self, totals: PassTotals) -> Result<ScanStats, FileError> {
        if totals.rows == 0 {
            return Err(F::no_rows(&self.path));
        }
        let stats = ScanStats {
            rows: totals.rows,
            images: totals.images,
            min_rows_per_image: totals.min_rows,
            max_rows_per_image: totals.max_rows,
            mean_rows_per_image: totals.rows as f64 / totals.images.max(1) as f64,
            has_velocity: self.format.has_velocity(),
            columns: self.format.names().to_vec(),
            ignored_columns: self.format.ignored(),
            bytes: F::bytes(&self.path, &totals),
            skipped: totals.skipped,
            first_reappearance: totals.first_reappearance,
        };
        self.scanned = Some(stats.clone());
        Ok(stats)
    }

    /// One pass in chunks; `visit` errors pass through unchanged, file errors become `E`.
    pub fn try_for_each_chunk<E>(
        &self,
        wrap: impl Fn(FileError) -> E,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), E>,
    ) -> Result<(), E> {
        if let Some(spill) = &self.spill {
            return spill.try_for_each_chunk(self.chunk_rows, &wrap, visit);
        }
        let mut chunk: Vec<Observation> = Vec::with_capacity(self.chunk_rows);
        let n = self.chunk_rows;
        let mut push = |_: &ObsRow, obs| {
            chunk.push(obs);
            if chunk.len() == n {
                visit(&chunk)?;
                chunk.clear();
            }
            Ok(())
        };
        self.drive(self.pass_tracking(), &wrap, &mut push, false)?;
        if !chunk.is_empty() {
            visit(&chunk)?;
        }
        Ok(())
    }

    /// Every observation of the file in memory (tests, small files).
    pub fn read_all(&self) -> Result<Vec<Observation>, FileError> {
        let mut out = Vec::new();
        let mut push = |_: &ObsRow, obs| {
            out.push(obs);
            Ok(())
        };
        self.drive(self.pass_tracking(), &|e| e, &mut push, false)?;
        Ok(out)
    }

    /// Every row as written, with the carried `star_id` and `mag` columns (tests, tools).
    pub fn read_rows(&self) -> Result<Vec<ObsRow>, FileError> {
        let mut out = Vec::new();
        let mut push = |row: &ObsRow, _| {
            out.push(*row);
            Ok(())
        };
        self.drive(self.pass_tracking(), &|e| e, &mut push, true)?;
        Ok(out)
    }

    /// Every row as written, streamed (with the carried `star_id` and `mag` columns):
    /// how a converter reads a file too large to hold. Returns the rows the bad-row policy
    /// skipped.
    pub fn try_for_each_row(
        &self,
        f: &mut dyn FnMut(&ObsRow, &Observation) -> Result<(), FileError>,
    ) -> Result<SkippedRows, FileError> {
        let mut each = |row: &ObsRow, obs: Observation| f(row, &obs);
        Ok(self
            .drive(self.pass_tracking(), &|e| e, &mut each, true)?
            .skipped)
    }

    /// How a pass after the scan tracks images: as the scan did (it found whether the ids
    /// increase); without a scan, exactly (any order, memory growing with the images).
    fn pass_tracking(&self) -> Tracking {
        match self.scanned {
            Some(_) => self.tracking,
            None => Tracking::Exact,
        }
    }

    /// The format's pass, and after a scan the check that it saw the scanned rows.
    fn drive<E>(
        &self,
        tracking: Tracking,
        wrap: &dyn Fn(FileError) -> E,
        on_row: &mut dyn FnMut(&ObsRow, Observation) -> Result<(), E>,
        carry_extras: bool,
    ) -> Result<PassTotals, E> {
        let setup = PassSetup {
            path: &self.path,
            detector: self.detector,
            bad_rows: self.bad_rows,
            image_limit: self.image_limit,
            scanned: self.scanned.as_ref(),
            tracking,
            carry_extras,
        };
        let totals = self.format.drive(&setup, wrap, on_row)?;
        if let Some(stats) = &self.scanned {
            if stats.rows != totals.rows {
                let why = format!("{} rows now, {} when scanned", totals.rows, stats.rows);
                return Err(wrap(FileError::new(
                    &self.path,
                    FileErrorKind::Changed(why),
                )));
            }
        }
        Ok(totals)
    }
}

impl<F: RowFormat> ObservationSource<Observation> for ObservationReader<F> {
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        self.try_for_each_chunk(|e| EstimationError::Source(Box::new(e)), visit)
    }
}
