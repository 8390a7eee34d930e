//! Row validation shared by the CSV and Arrow readers (docs/spec.md §8): finite fields, unit
//! quaternions, one attitude per image wherever its rows are, and where an image first
//! reappears after rows of other images (docs/spec.md §8.1: allowed, but the per-image
//! attitude term needs the rows of an image together, §11.1).

use std::collections::HashMap;

use navcal_models::frames::{Attitude, Detector};
use navcal_models::Observation;

use crate::error::FileErrorKind;
pub use crate::limits::{QUATERNION_NORM_TOLERANCE, SAME_ATTITUDE_TOLERANCE_ARCSEC};
use crate::observations::row::ObsRow;
use crate::observations::skipped::SkippedRows;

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

/// How a pass tracks the images it has seen.
///
/// `Increasing` holds a fixed amount of state whatever the number of rows: it is exact while
/// every new image's id is larger than every earlier image's (the simulator's files,
/// time-ordered telemetry), and reports [`Rejection::Unordered`] at the first image that
/// breaks that order, since it no longer knows whether the image was seen. `Exact` keeps
/// the state of every image (memory grows with the images) and accepts any order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Tracking {
    Increasing,
    #[default]
    Exact,
}

/// Per-pass validation state that spans rows: the image being read (the fast path for the
/// usual contiguous files) and what is kept of the images before it — under
/// [`Tracking::Increasing`] only the largest id and the row-count extremes, under
/// [`Tracking::Exact`] every image's state.
#[derive(Default)]
struct ImageTracker {
    tracking: Tracking,
    current: Option<(u64, ImageState)>,
    others: HashMap<u64, ImageState>,
    /// Increasing tracking: the largest id of a finished image, how many images finished
    /// and their row-count extremes.
    last_closed: Option<u64>,
    closed: u64,
    closed_rows: (u64, u64),
    first_reappearance: Option<Reappearance>,
    rows: u64,
}

impl ImageTracker {
    fn new(tracking: Tracking) -> Self {
        Self {
            tracking,
            closed_rows: (u64::MAX, 0),
            ..Self::default()
        }
    }

    fn images(&self) -> u64 {
        self.others.len() as u64 + self.closed + u64::from(self.current.is_some())
    }

    fn is_current(&self, id: u64) -> bool {
        self.current.as_ref().is_some_and(|(c, _)| *c == id)
    }

    /// Whether image `id` has had no row yet (under increasing tracking an id below the
    /// largest one seen counts as seen; the row then stops the pass as unordered).
    fn is_unseen(&self, id: u64) -> bool {
        if self.is_current(id) {
            return false;
        }
        match self.tracking {
            Tracking::Exact => !self.others.contains_key(&id),
            Tracking::Increasing => self.newest().is_none_or(|m| id > m),
        }
    }

    /// The largest image id seen so far (increasing tracking).
    fn newest(&self) -> Option<u64> {
        self.current.as_ref().map(|(c, _)| *c).or(self.last_closed)
    }

    /// Makes `id` the current image; `Ok(None)` when it had no row yet.
    fn switch_to(&mut self, id: u64, line: u64) -> Result<Option<ImageState>, Rejection> {
        if self.tracking == Tracking::Increasing {
            if !self.is_unseen(id) {
                return Err(Rejection::Unordered);
            }
            if let Some((c, state)) = self.current.take() {
                self.last_closed = Some(c);
                self.closed += 1;
                let (lo, hi) = self.closed_rows;
                self.closed_rows = (lo.min(state.rows), hi.max(state.rows));
            }
            return Ok(None);
        }
        if let Some((c, state)) = self.current.take() {
            self.others.insert(c, state);
        }
        let Some(back) = self.others.remove(&id) else {
            return Ok(None);
        };
        if self.first_reappearance.is_none() {
            self.first_reappearance = Some(Reappearance { image: id, line });
        }
        Ok(Some(back))
    }

    /// Attitude of the row, or why it is rejected (an error and the 0-based quaternion
    /// component to blame). A rejected row leaves the counts as they were (only an image
    /// that already has rows can reject one), so a skipped row counts nowhere.
    fn observe(&mut self, id: u64, q: [f64; 4], line: u64) -> Result<Attitude, Rejection> {
        if !self.is_current(id) {
            let state = match self.switch_to(id, line)? {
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
                return Err(Rejection::Row(err, RowField::Q(0)));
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
        let (min_rows, max_rows) =
            counts.fold(self.closed_rows, |(lo, hi), n| (lo.min(n), hi.max(n)));
        PassTotals {
            rows: self.rows,
            images: self.images(),
            min_rows: if self.images() == 0 { 0 } else { min_rows },
            max_rows,
            bytes: 0,
            first_reappearance: self.first_reappearance,
            skipped: SkippedRows::default(),
            unordered: false,
        }
    }
}

/// Why [`RowValidator::check`] gives no observation for a row.
#[derive(Debug)]
pub(crate) enum Rejection {
    /// The row is bad: the error and the field to blame.
    Row(FileErrorKind, RowField),
    /// Under [`Tracking::Increasing`], the row's image id is below an earlier image's: the
    /// pass must start again with [`Tracking::Exact`].
    Unordered,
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
    pub(crate) fn new(detector: Detector, tracking: Tracking) -> Self {
        Self {
            tracker: ImageTracker::new(tracking),
            detector,
        }
    }

    /// Whether a row of `image` belongs to an image beyond the first `limit` (such rows are
    /// passed over: with rows in any order, rows of earlier images may still follow).
    pub(crate) fn beyond(&self, limit: Option<u64>, image: u64) -> bool {
        limit.is_some_and(|limit| self.tracker.images() >= limit && self.tracker.is_unseen(image))
    }

    /// Checks one row (numbers already finite) and builds its observation at `line`.
    pub(crate) fn check(&mut self, row: &ObsRow, line: u64) -> Result<Observation, Rejection> {
        let d = self.detector;
        let norm = row.q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            let k = FileErrorKind::QuaternionNorm { norm };
            return Err(Rejection::Row(k, RowField::Q(0)));
        }
        if !(row.dec_deg >= -90.0 && row.dec_deg <= 90.0) {
            let k = FileErrorKind::Declination(row.dec_deg);
            return Err(Rejection::Row(k, RowField::Dec));
        }
        if !d.on_detector(row.s, row.l) {
            let s_in = d.on_detector(row.s, d.extent().1[0]);
            return Err(Rejection::Row(
                FileErrorKind::OffDetector {
                    s: row.s,
                    l: row.l,
                    detector: d,
                },
                if s_in { RowField::L } else { RowField::S },
            ));
        }
        let attitude = self.tracker.observe(row.image, row.q, line)?;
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

/// A validating pass over a whole file as a scan makes it: first with
/// [`Tracking::Increasing`] (fixed memory), and when the file's image ids are not
/// increasing, once more from the start with [`Tracking::Exact`]. Each call of `pass` must
/// start afresh (a new spill, nothing kept from an abandoned attempt) and returns its totals
/// with what it built (`T`: a spill, observations). Returns those of the pass that ran to
/// the end and the tracking every later pass over the same rows must use.
pub(crate) fn validating_scan<T, E>(
    mut pass: impl FnMut(Tracking) -> Result<(PassTotals, T), E>,
) -> Result<(PassTotals, T, Tracking), E> {
    let (totals, built) = pass(Tracking::Increasing)?;
    if !totals.unordered {
        return Ok((totals, built, Tracking::Increasing));
    }
    // The abandoned attempt's spill or rows go before the second pass builds its own.
    drop(built);
    let (totals, built) = pass(Tracking::Exact)?;
    Ok((totals, built, Tracking::Exact))
}

/// Counts of one validating pass over a file.
pub struct PassTotals {
    pub(crate) rows: u64,
    pub(crate) images: u64,
    pub(crate) min_rows: u64,
    pub(crate) max_rows: u64,
    pub(crate) bytes: u64,
    pub(crate) first_reappearance: Option<Reappearance>,
    pub(crate) skipped: SkippedRows,
    /// The pass stopped at a row [`Tracking::Increasing`] cannot judge.
    pub(crate) unordered: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    const DET: Detector = Detector {
        width: 512,
        height: 512,
        pixel_pitch_mm: 0.021,
    };

    fn row(image: u64) -> ObsRow {
        ObsRow {
            image,
            q: [1.0, 0.0, 0.0, 0.0],
            s: 100.0,
            l: 200.0,
            ra_deg: 10.0,
            dec_deg: 5.0,
            velocity_kms: None,
            star_id: None,
            mag: None,
            centroid_sigma_px: None,
            t: None,
            temp_c: None,
        }
    }

    /// The rows of `images` (row k at line k + 2) under `tracking`: the totals, or the line
    /// of the row that stopped the pass as unordered.
    fn pass(images: &[u64], tracking: Tracking) -> Result<PassTotals, u64> {
        let mut v = RowValidator::new(DET, tracking);
        for (k, &im) in images.iter().enumerate() {
            let line = k as u64 + 2;
            match v.check(&row(im), line) {
                Ok(obs) => assert_eq!((obs.image, obs.line), (im, line)),
                Err(Rejection::Unordered) => return Err(line),
                Err(Rejection::Row(e, _)) => panic!("line {line}: {e}"),
            }
        }
        Ok(v.finish())
    }

    fn counts(t: &PassTotals) -> (u64, u64, u64, u64) {
        (t.rows, t.images, t.min_rows, t.max_rows)
    }

    /// Increasing ids (gaps allowed): both trackings give the same counts, extremes
    /// included, and no reappearance.
    #[test]
    fn increasing_tracking_counts_as_exact_on_increasing_ids() {
        let ids = [3, 3, 3, 7, 8, 8, 8, 8, 20, 20];
        let inc = pass(&ids, Tracking::Increasing).unwrap();
        let exact = pass(&ids, Tracking::Exact).unwrap();
        assert_eq!(counts(&inc), (10, 4, 1, 4));
        assert_eq!(counts(&inc), counts(&exact));
        assert_eq!(inc.first_reappearance, None);
        assert!(!inc.unordered);
    }

    /// An image that comes back (1 at line 5), or a smaller new id (0 at line 4), stops the
    /// increasing pass at that row; the exact pass accepts both orders and reports the
    /// reappearance, and `validating_scan` returns the exact pass's totals and tracking.
    #[test]
    fn an_earlier_id_stops_increasing_tracking_and_the_scan_retries_exactly() {
        assert_eq!(pass(&[1, 1, 2, 1], Tracking::Increasing).err(), Some(5));
        assert_eq!(pass(&[5, 6, 0, 7], Tracking::Increasing).err(), Some(4));
        let ids = [1, 1, 2, 1, 3];
        let mut tried = Vec::new();
        let (totals, (), tracking) = validating_scan::<(), ()>(|t| {
            tried.push(t);
            let totals = pass(&ids, t).unwrap_or_else(|_| PassTotals {
                unordered: true,
                ..RowValidator::new(DET, t).finish()
            });
            Ok((totals, ()))
        })
        .unwrap();
        assert_eq!(tried, [Tracking::Increasing, Tracking::Exact]);
        assert_eq!(tracking, Tracking::Exact);
        assert_eq!(counts(&totals), (5, 3, 1, 3));
        assert_eq!(
            totals.first_reappearance,
            Some(Reappearance { image: 1, line: 5 })
        );
    }

    /// Two attitudes in one image are still the mismatch error under increasing tracking.
    #[test]
    fn increasing_tracking_still_compares_attitudes_within_an_image() {
        let mut v = RowValidator::new(DET, Tracking::Increasing);
        v.check(&row(4), 2).unwrap();
        let mut turned = row(4);
        turned.q = [0.0, 1.0, 0.0, 0.0];
        match v.check(&turned, 3) {
            Err(Rejection::Row(
                FileErrorKind::AttitudeMismatch {
                    image, first_line, ..
                },
                _,
            )) => {
                assert_eq!((image, first_line), (4, 2))
            }
            other => panic!("expected an attitude mismatch, got {other:?}"),
        }
    }
}
