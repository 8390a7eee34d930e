//! Row validation shared by the CSV and Arrow readers (docs/spec.md §8): finite fields, unit
//! quaternions, one attitude per image, contiguous images, unique star ids per image.

use std::collections::BTreeMap;

use navcal_models::frames::{Attitude, Detector};
use navcal_models::Observation;

use crate::error::FileErrorKind;
use crate::observations::row::ObsRow;

/// Largest accepted deviation of a quaternion norm from 1; smaller ones are normalised.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Largest rotation (arcsec) between the attitudes of two rows of one image, compared
/// normalised and up to sign (docs/spec.md §8): far below any ADCS accuracy, far above the
/// rounding of a quaternion written with 9 or more significant digits.
pub const SAME_ATTITUDE_TOLERANCE_ARCSEC: f64 = 0.01;

const ARCSEC_PER_RAD: f64 = 180.0 / std::f64::consts::PI * 3600.0;

/// Contiguity of image ids: the ids of finished images as disjoint inclusive intervals, so
/// the usual increasing ids cost one interval whatever the number of images.
#[derive(Default, Debug)]
struct IdSet {
    intervals: BTreeMap<u64, u64>,
}

impl IdSet {
    fn contains(&self, x: u64) -> bool {
        self.intervals
            .range(..=x)
            .next_back()
            .is_some_and(|(_, &end)| end >= x)
    }

    fn insert(&mut self, x: u64) {
        if self.contains(x) {
            return;
        }
        let below = self
            .intervals
            .range(..x)
            .next_back()
            .filter(|(_, &end)| end.checked_add(1) == Some(x))
            .map(|(&start, _)| start);
        let above = x
            .checked_add(1)
            .and_then(|n| self.intervals.get(&n).map(|&end| (n, end)));
        match (below, above) {
            (Some(start), Some((n, end))) => {
                self.intervals.remove(&n);
                self.intervals.insert(start, end);
            }
            (Some(start), None) => {
                self.intervals.insert(start, x);
            }
            (None, Some((n, end))) => {
                self.intervals.remove(&n);
                self.intervals.insert(x, end);
            }
            (None, None) => {
                self.intervals.insert(x, x);
            }
        }
    }
}

struct CurrentImage {
    id: u64,
    q: [f64; 4],
    attitude: Attitude,
    first_line: u64,
    rows: u64,
}

/// Per-pass validation state that spans rows.
#[derive(Default)]
struct ImageTracker {
    current: Option<CurrentImage>,
    finished: IdSet,
    images: u64,
    rows: u64,
    min_rows: u64,
    max_rows: u64,
}

impl ImageTracker {
    /// Whether a row of image `id` starts a new image.
    fn is_new_image(&self, id: u64) -> bool {
        self.current.as_ref().is_none_or(|c| c.id != id)
    }

    fn finish_current(&mut self) {
        if let Some(c) = self.current.take() {
            self.finished.insert(c.id);
            self.min_rows = if self.images == 1 {
                c.rows
            } else {
                self.min_rows.min(c.rows)
            };
            self.max_rows = self.max_rows.max(c.rows);
        }
    }

    /// Attitude of the row, or the error and the 0-based quaternion component to blame.
    fn observe(
        &mut self,
        id: u64,
        q: [f64; 4],
        line: u64,
    ) -> Result<Attitude, (FileErrorKind, Option<usize>)> {
        self.rows += 1;
        if let Some(c) = &mut self.current {
            if c.id == id {
                if q != c.q {
                    let angle = c.attitude.angle_to(&Attitude::new(q)) * ARCSEC_PER_RAD;
                    if angle.is_nan() || angle > SAME_ATTITUDE_TOLERANCE_ARCSEC {
                        return Err((
                            FileErrorKind::AttitudeMismatch {
                                image: id,
                                first_line: c.first_line,
                                arcsec: angle,
                            },
                            Some(0),
                        ));
                    }
                }
                c.rows += 1;
                return Ok(c.attitude);
            }
        }
        self.finish_current();
        if self.finished.contains(id) {
            return Err((FileErrorKind::NonContiguousImage { image: id }, None));
        }
        let attitude = Attitude::new(q);
        self.images += 1;
        self.current = Some(CurrentImage {
            id,
            q,
            attitude,
            first_line: line,
            rows: 1,
        });
        Ok(attitude)
    }
}

/// The field of a row a validation error blames (each format maps it to its column).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RowField {
    Image,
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

    /// Whether a row of `image` would start an image beyond `limit`.
    pub(crate) fn reached(&self, limit: Option<u64>, image: u64) -> bool {
        limit.is_some_and(|limit| self.tracker.images >= limit && self.tracker.is_new_image(image))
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
            .map_err(|(k, comp)| (k, comp.map_or(RowField::Image, RowField::Q)))?;
        Ok(Observation {
            image: row.image,
            attitude,
            s: row.s,
            l: row.l,
            star: row.star_direction(),
            line,
        })
    }

    pub(crate) fn finish(mut self) -> PassTotals {
        self.tracker.finish_current();
        PassTotals {
            rows: self.tracker.rows,
            images: self.tracker.images,
            min_rows: self.tracker.min_rows,
            max_rows: self.tracker.max_rows,
            bytes: 0,
        }
    }

    /// Rows and images so far, with the per-image extremes.
    pub(crate) fn totals(self) -> (u64, u64, u64, u64) {
        let t = self.finish();
        (t.rows, t.images, t.min_rows, t.max_rows)
    }
}

/// Counts of one validating pass over a file.
pub(crate) struct PassTotals {
    pub(crate) rows: u64,
    pub(crate) images: u64,
    pub(crate) min_rows: u64,
    pub(crate) max_rows: u64,
    pub(crate) bytes: u64,
}
