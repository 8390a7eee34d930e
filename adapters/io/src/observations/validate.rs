//! Row validation shared by the CSV and Arrow readers (docs/spec.md §8): finite fields, unit
//! quaternions, one attitude per image wherever its rows are, and where an image first
//! reappears after rows of other images (docs/spec.md §8.1: allowed, but the per-image
//! attitude term needs the rows of an image together, §11.1).

use std::collections::HashMap;

use navcal_models::frames::{Attitude, Detector};
use navcal_models::Observation;

use crate::error::FileErrorKind;
use crate::observations::row::ObsRow;
use crate::observations::skipped::SkippedRows;

/// Largest accepted deviation of a quaternion norm from 1; smaller ones are normalised.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Largest rotation (arcsec) between the attitudes of two rows of one image, compared
/// normalised and up to sign (docs/spec.md §8): far below any ADCS accuracy, far above the
/// rounding of a quaternion written with 9 or more significant digits.
pub const SAME_ATTITUDE_TOLERANCE_ARCSEC: f64 = 0.01;

const ARCSEC_PER_RAD: f64 = 180.0 / std::f64::consts::PI * 3600.0;

/// What the validator keeps of one image: the attitude of its first row (compared against
/// every later row of the image, wherever in the file it is) and its row count. Per image,
/// not per row, so memory grows with the images and not with the rows.
#[derive(Clone, Copy, Debug)]
struct ImageState {
    /// The first row's quaternion as written: an identical later one skips the comparison.
    q: [f64; 4],
    attitude: Attitude,
    first_line: u64,
    rows: u64,
}

/// The first row of an image that follows rows of other images after the image's own rows
/// (docs/spec.md §8.1): harmless unless a per-image term needs the image's rows together.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Reappearance {
    pub image: u64,
    /// 1-based file line of the row (row index + 2 in an Arrow file).
    pub line: u64,
}

/// Per-pass validation state that spans rows: the image being read (the fast path for the
/// usual contiguous files) and every other image seen so far.
#[derive(Default)]
struct ImageTracker {
    current: Option<(u64, ImageState)>,
    others: HashMap<u64, ImageState>,
    first_reappearance: Option<Reappearance>,
    rows: u64,
}

impl ImageTracker {
    fn images(&self) -> u64 {
        self.others.len() as u64 + u64::from(self.current.is_some())
    }

    /// Whether image `id` has had no row yet.
    fn is_unseen(&self, id: u64) -> bool {
        self.current.as_ref().is_none_or(|(c, _)| *c != id) && !self.others.contains_key(&id)
    }

    /// Makes `id` the current image; `None` when it had no row yet.
    fn switch_to(&mut self, id: u64, line: u64) -> Option<ImageState> {
        if let Some((c, state)) = self.current.take() {
            self.others.insert(c, state);
        }
        let back = self.others.remove(&id)?;
        if self.first_reappearance.is_none() {
            self.first_reappearance = Some(Reappearance { image: id, line });
        }
        Some(back)
    }

    /// Attitude of the row, or the error and the 0-based quaternion component to blame.
    /// A rejected row leaves the counts as they were (only an image that already has rows
    /// can reject one), so a skipped row counts nowhere.
    fn observe(
        &mut self,
        id: u64,
        q: [f64; 4],
        line: u64,
    ) -> Result<Attitude, (FileErrorKind, usize)> {
        if self.current.as_ref().is_none_or(|(c, _)| *c != id) {
            let state = match self.switch_to(id, line) {
                Some(state) => state,
                None => ImageState {
                    q,
                    attitude: Attitude::new(q),
                    first_line: line,
                    rows: 0,
                },
            };
            self.current = Some((id, state));
        }
        let (_, c) = self.current.as_mut().expect("set above");
        if q != c.q {
            let angle = c.attitude.angle_to(&Attitude::new(q)) * ARCSEC_PER_RAD;
            if angle.is_nan() || angle > SAME_ATTITUDE_TOLERANCE_ARCSEC {
                let err = FileErrorKind::AttitudeMismatch {
                    image: id,
                    first_line: c.first_line,
                    arcsec: angle,
                };
                return Err((err, 0));
            }
        }
        c.rows += 1;
        self.rows += 1;
        Ok(c.attitude)
    }

    /// Rows, images and the per-image extremes.
    fn totals(&self) -> PassTotals {
        let counts = self
            .others
            .values()
            .chain(self.current.as_ref().map(|(_, s)| s))
            .map(|s| s.rows);
        let (min_rows, max_rows) = counts.fold((u64::MAX, 0), |(lo, hi), n| (lo.min(n), hi.max(n)));
        PassTotals {
            rows: self.rows,
            images: self.images(),
            min_rows: if self.images() == 0 { 0 } else { min_rows },
            max_rows,
            bytes: 0,
            first_reappearance: self.first_reappearance,
            skipped: SkippedRows::default(),
        }
    }
}

/// The field of a row a validation error blames (each format maps it to its column).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RowField {
    Q(usize),
    S,
    L,
    Dec,
}

/// The checks of docs/spec.md §8 on rows in file order, shared by every observation format.
pub(crate) struct RowValidator {
    tracker: ImageTracker,
    detector: Detector,
}

impl RowValidator {
    pub(crate) fn new(detector: Detector) -> Self {
        Self {
            tracker: ImageTracker::default(),
            detector,
        }
    }

    /// Whether a row of `image` belongs to an image beyond the first `limit` (such rows are
    /// passed over: with rows in any order, rows of earlier images may still follow).
    pub(crate) fn beyond(&self, limit: Option<u64>, image: u64) -> bool {
        limit.is_some_and(|limit| self.tracker.images() >= limit && self.tracker.is_unseen(image))
    }

    /// Checks one row (numbers already finite) and builds its observation at `line`.
    pub(crate) fn check(
        &mut self,
        row: &ObsRow,
        line: u64,
    ) -> Result<Observation, (FileErrorKind, RowField)> {
        let d = self.detector;
        let norm = row.q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err((FileErrorKind::QuaternionNorm { norm }, RowField::Q(0)));
        }
        if !(row.dec_deg >= -90.0 && row.dec_deg <= 90.0) {
            return Err((FileErrorKind::Declination(row.dec_deg), RowField::Dec));
        }
        if !d.on_detector(row.s, row.l) {
            let s_in = d.on_detector(row.s, d.extent().1[0]);
            return Err((
                FileErrorKind::OffDetector {
                    s: row.s,
                    l: row.l,
                    detector: d,
                },
                if s_in { RowField::L } else { RowField::S },
            ));
        }
        let attitude = self
            .tracker
            .observe(row.image, row.q, line)
            .map_err(|(k, comp)| (k, RowField::Q(comp)))?;
        Ok(Observation {
            image: row.image,
            attitude,
            s: row.s,
            l: row.l,
            star: row.star_direction(),
            line,
            centroid_sigma_px: row.centroid_sigma_px,
            t: row.t,
            temp_c: row.temp_c,
        })
    }

    pub(crate) fn finish(self) -> PassTotals {
        self.tracker.totals()
    }
}

/// Counts of one validating pass over a file.
pub(crate) struct PassTotals {
    pub(crate) rows: u64,
    pub(crate) images: u64,
    pub(crate) min_rows: u64,
    pub(crate) max_rows: u64,
    pub(crate) bytes: u64,
    pub(crate) first_reappearance: Option<Reappearance>,
    pub(crate) skipped: SkippedRows,
}
