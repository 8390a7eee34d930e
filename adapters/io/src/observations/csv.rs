//! The observation CSV of SPEC §8 (`image,q0,q1,q2,q3,s,l,ra_deg,dec_deg`, header required,
//! optional `vx_kms,vy_kms,vz_kms` for stellar aberration, optional carried columns such as
//! `star_id, mag, t`): a streaming reader that is an [`ObservationSource`], a validating
//! [`ObservationFile::scan`], and the writer the simulator uses.
//!
//! The reader never holds the file as parsed observations: every pass re-reads it through a
//! fixed buffer and hands out chunks of [`DEFAULT_CHUNK_ROWS`] observations, so memory is
//! constant in the number of rows (SPEC §5). Parsing is byte-level (memchr for separators,
//! Eisel–Lemire float parsing) because a year of telemetry is hundreds of millions of rows
//! (issue 6: ≥ 300 MB/s on one core).
//!
//! Every bad input is a [`FileError`] naming the file, the 1-based line (the header is
//! line 1) and the 1-based column with its name — never a panic and never a silently wrong
//! row.
//! `scan()` runs the same validation once over the whole file so that the solver's later
//! passes cannot fail half-way (and a file changed between passes is detected).

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use memchr::memchr;
use nalgebra::Vector3;
use navcal_estimator::{EstimationError, ObservationSource};
use navcal_models::frames::{star_vector, Attitude, Detector};
use navcal_models::Observation;

use navcal_models::aberration::aberrate;

use crate::error::{FileError, FileErrorKind};

/// Rows per chunk handed to the solver.
pub const DEFAULT_CHUNK_ROWS: usize = 8192;

/// Largest accepted deviation of a quaternion norm from 1; smaller ones are normalised.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Largest difference between the quaternion components of two rows of one image.
pub const SAME_ATTITUDE_TOLERANCE: f64 = 1e-12;

/// The required columns, in the order the writer emits them.
pub const REQUIRED_COLUMNS: [&str; 9] = [
    "image", "q0", "q1", "q2", "q3", "s", "l", "ra_deg", "dec_deg",
];

/// The optional velocity columns (all three or none).
pub const VELOCITY_COLUMNS: [&str; 3] = ["vx_kms", "vy_kms", "vz_kms"];

const READ_BUFFER: usize = 1 << 20;
pub(crate) const MAX_LINE: usize = 1 << 26;

// ---------------------------------------------------------------------------------------
// Byte-level line and field handling, shared with the PIXELS.csv reader.

/// Reads a file line by line through one reusable buffer.
pub(crate) struct LineReader<R> {
    input: R,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    eof: bool,
    /// Number of the line last returned (1-based).
    pub line: u64,
    pub bytes: u64,
}

impl<R: Read> LineReader<R> {
    pub fn new(input: R) -> Self {
        Self {
            input,
            buf: vec![0; READ_BUFFER],
            start: 0,
            end: 0,
            eof: false,
            line: 0,
            bytes: 0,
        }
    }

    /// The next line (without `\n` or `\r\n`) as a range of [`LineReader::bytes_of`].
    pub fn next_line(&mut self) -> Result<Option<(usize, usize)>, FileErrorKind> {
        loop {
            if let Some(p) = memchr(b'\n', &self.buf[self.start..self.end]) {
                let a = self.start;
                self.start += p + 1;
                self.line += 1;
                return Ok(Some((a, strip_cr(&self.buf, a, a + p))));
            }
            if self.eof {
                if self.start < self.end {
                    let a = self.start;
                    self.start = self.end;
                    self.line += 1;
                    return Ok(Some((a, strip_cr(&self.buf, a, self.end))));
                }
                return Ok(None);
            }
            if self.start > 0 {
                self.buf.copy_within(self.start..self.end, 0);
                self.end -= self.start;
                self.start = 0;
            }
            if self.end == self.buf.len() {
                if self.buf.len() >= MAX_LINE {
                    return Err(FileErrorKind::LineTooLong);
                }
                let n = self.buf.len() * 2;
                self.buf.resize(n, 0);
            }
            match self.input.read(&mut self.buf[self.end..]) {
                Ok(0) => self.eof = true,
                Ok(n) => {
                    self.end += n;
                    self.bytes += n as u64;
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(FileErrorKind::Io(e)),
            }
        }
    }

    pub fn bytes_of(&self, range: (usize, usize)) -> &[u8] {
        &self.buf[range.0..range.1]
    }
}

fn strip_cr(buf: &[u8], a: usize, b: usize) -> usize {
    if b > a && buf[b - 1] == b'\r' {
        b - 1
    } else {
        b
    }
}

#[inline]
pub(crate) fn trim(mut f: &[u8]) -> &[u8] {
    while let [first, rest @ ..] = f {
        if first.is_ascii_whitespace() {
            f = rest;
        } else {
            break;
        }
    }
    while let [rest @ .., last] = f {
        if last.is_ascii_whitespace() {
            f = rest;
        } else {
            break;
        }
    }
    f
}

pub(crate) fn is_blank(line: &[u8]) -> bool {
    line.iter().all(|b| b.is_ascii_whitespace())
}

/// Header names of a CSV line (a UTF-8 byte-order mark before the first is dropped).
pub(crate) fn header_names(line: &[u8]) -> Vec<String> {
    let line = line.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(line);
    line.split(|&b| b == b',')
        .map(|f| String::from_utf8_lossy(trim(f)).into_owned())
        .collect()
}

/// Number of fields of a CSV line.
pub(crate) fn field_count(line: &[u8]) -> usize {
    memchr::memchr_iter(b',', line).count() + 1
}

/// Parse a float field; errors carry no location (the caller adds it).
#[inline]
pub(crate) fn parse_f64(field: &[u8]) -> Result<f64, FileErrorKind> {
    let f = trim(field);
    match fast_float2::parse::<f64, _>(f) {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(FileErrorKind::NotFinite(lossy(f))),
        Err(_) => Err(FileErrorKind::NotANumber(lossy(f))),
    }
}

#[inline]
fn parse_u64(field: &[u8]) -> Result<u64, FileErrorKind> {
    let f = trim(field);
    let digits = f.strip_prefix(b"+").unwrap_or(f);
    if digits.is_empty() || digits.len() > 20 {
        return Err(FileErrorKind::NotAnInteger(lossy(f)));
    }
    let mut v: u64 = 0;
    for &b in digits {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            return Err(FileErrorKind::NotAnInteger(lossy(f)));
        }
        v = v
            .checked_mul(10)
            .and_then(|v| v.checked_add(d as u64))
            .ok_or_else(|| FileErrorKind::NotAnInteger(lossy(f)))?;
    }
    Ok(v)
}

fn lossy(f: &[u8]) -> String {
    String::from_utf8_lossy(f).into_owned()
}

// ---------------------------------------------------------------------------------------
// Column layout.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Image,
    Q(usize),
    S,
    L,
    Ra,
    Dec,
    V(usize),
    StarId,
    Mag,
    Ignored,
}

/// The SPEC §8 columns a header lacks: every required one, and the other velocity columns
/// when only some of the three are present (shared by the CSV and Arrow readers).
pub(crate) fn missing_columns(names: &[String]) -> Vec<String> {
    let has = |name: &str| names.iter().any(|n| n == name);
    let mut missing: Vec<String> = REQUIRED_COLUMNS
        .iter()
        .filter(|c| !has(c))
        .map(|c| c.to_string())
        .collect();
    let nv = VELOCITY_COLUMNS.iter().filter(|c| has(c)).count();
    if nv != 0 && nv != 3 {
        missing.extend(
            VELOCITY_COLUMNS
                .iter()
                .filter(|c| !has(c))
                .map(|c| c.to_string()),
        );
    }
    missing
}

#[derive(Clone, Debug)]
struct Layout {
    names: Vec<String>,
    roles: Vec<Role>,
    /// 0-based field index of each quaternion component, s, l, dec.
    q_col: [usize; 4],
    s_col: usize,
    l_col: usize,
    dec_col: usize,
    image_col: usize,
    has_velocity: bool,
}

impl Layout {
    fn from_header(names: Vec<String>, carry_extras: bool) -> Result<Self, (FileErrorKind, usize)> {
        let mut roles = Vec::with_capacity(names.len());
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) && !n.is_empty() {
                return Err((FileErrorKind::DuplicateColumn(n.clone()), i));
            }
            roles.push(match n.as_str() {
                "image" => Role::Image,
                "q0" => Role::Q(0),
                "q1" => Role::Q(1),
                "q2" => Role::Q(2),
                "q3" => Role::Q(3),
                "s" => Role::S,
                "l" => Role::L,
                "ra_deg" => Role::Ra,
                "dec_deg" => Role::Dec,
                "vx_kms" => Role::V(0),
                "vy_kms" => Role::V(1),
                "vz_kms" => Role::V(2),
                "star_id" if carry_extras => Role::StarId,
                "mag" if carry_extras => Role::Mag,
                _ => Role::Ignored,
            });
        }
        let missing = missing_columns(&names);
        if !missing.is_empty() {
            return Err((FileErrorKind::MissingColumns(missing), 0));
        }
        let col = |name: &str| names.iter().position(|n| n == name);
        let nv = VELOCITY_COLUMNS.iter().filter(|c| col(c).is_some()).count();
        let c = |name: &str| col(name).unwrap();
        Ok(Self {
            q_col: [c("q0"), c("q1"), c("q2"), c("q3")],
            s_col: c("s"),
            l_col: c("l"),
            dec_col: c("dec_deg"),
            image_col: c("image"),
            has_velocity: nv == 3,
            roles,
            names,
        })
    }

    fn ignored(&self) -> Vec<String> {
        self.names
            .iter()
            .zip(&self.roles)
            .filter(|(_, r)| matches!(r, Role::Ignored | Role::StarId | Role::Mag))
            .map(|(n, _)| n.clone())
            .collect()
    }
}

// ---------------------------------------------------------------------------------------
// Rows.

/// One row of an observation file, field by field as written (angles in degrees).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObsRow {
    pub image: u64,
    /// Reported attitude quaternion, scalar first, as written (not normalised).
    pub q: [f64; 4],
    pub s: f64,
    pub l: f64,
    pub ra_deg: f64,
    pub dec_deg: f64,
    /// Spacecraft barycentric velocity, inertial, km/s.
    pub velocity_kms: Option<[f64; 3]>,
    /// Carried column `star_id`, when present and an unsigned integer.
    pub star_id: Option<u64>,
    /// Carried column `mag`, when present and a number.
    pub mag: Option<f64>,
}

impl ObsRow {
    /// Catalog direction corrected for aberration when the row carries a velocity (SPEC §8).
    pub fn star_direction(&self) -> Vector3<f64> {
        let v = star_vector(self.ra_deg.to_radians(), self.dec_deg.to_radians());
        match self.velocity_kms {
            Some(vel) => aberrate(&v, &Vector3::from(vel)),
            None => v,
        }
    }

    /// The observation the reader delivers for this row at file line `line`.
    pub fn to_observation(&self, line: u64) -> Observation {
        Observation {
            image: self.image,
            attitude: Attitude::new(self.q),
            s: self.s,
            l: self.l,
            star: self.star_direction(),
            line,
        }
    }
}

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
                    let same = (0..4).all(|k| (q[k] - c.q[k]).abs() <= SAME_ATTITUDE_TOLERANCE);
                    let flipped = (0..4).all(|k| (q[k] + c.q[k]).abs() <= SAME_ATTITUDE_TOLERANCE);
                    if !same && !flipped {
                        let k = (0..4)
                            .find(|&k| (q[k] - c.q[k]).abs() > SAME_ATTITUDE_TOLERANCE)
                            .unwrap_or(0);
                        return Err((
                            FileErrorKind::AttitudeMismatch {
                                image: id,
                                first_line: c.first_line,
                            },
                            Some(k),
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

/// The checks of SPEC §8 on rows in file order, shared by every observation format.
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
        let (w_max, h_max) = (d.width as f64 - 1.0, d.height as f64 - 1.0);
        let norm = row.q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err((FileErrorKind::QuaternionNorm { norm }, RowField::Q(0)));
        }
        if !(row.dec_deg >= -90.0 && row.dec_deg <= 90.0) {
            return Err((FileErrorKind::Declination(row.dec_deg), RowField::Dec));
        }
        let s_in = row.s >= 0.0 && row.s <= w_max;
        if !(s_in && row.l >= 0.0 && row.l <= h_max) {
            return Err((
                FileErrorKind::OffDetector {
                    s: row.s,
                    l: row.l,
                    width: d.width,
                    height: d.height,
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

    fn finish(mut self) -> PassTotals {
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

// ---------------------------------------------------------------------------------------
// The reader.

/// Summary of a validated observation file.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScanStats {
    pub rows: u64,
    pub images: u64,
    pub min_rows_per_image: u64,
    pub max_rows_per_image: u64,
    pub mean_rows_per_image: f64,
    /// Whether the velocity columns are present (aberration is corrected).
    pub has_velocity: bool,
    /// Header names in file order.
    pub columns: Vec<String>,
    /// Columns carried but not used by the solve (`star_id`, `mag`, `t`, others).
    pub ignored_columns: Vec<String>,
    /// Bytes read.
    pub bytes: u64,
}

/// A streaming, validating reader of one observation file.
#[derive(Clone, Debug)]
pub struct ObservationFile {
    path: PathBuf,
    detector: Detector,
    chunk_rows: usize,
    image_limit: Option<u64>,
    layout: Layout,
    scanned: Option<ScanStats>,
    /// The validated observations of the last [`ObservationFile::scan_and_spill`].
    spill: Option<Arc<ObservationSpill>>,
}

struct PassTotals {
    rows: u64,
    images: u64,
    min_rows: u64,
    max_rows: u64,
    bytes: u64,
}

impl ObservationFile {
    /// Opens `path` and checks its header; centroids are checked against `detector`.
    pub fn open(path: impl AsRef<Path>, detector: Detector) -> Result<Self, FileError> {
        let path = path.as_ref().to_path_buf();
        let layout = read_layout(&path, false)?;
        Ok(Self {
            path,
            detector,
            chunk_rows: DEFAULT_CHUNK_ROWS,
            image_limit: None,
            layout,
            scanned: None,
            spill: None,
        })
    }

    /// Rows per chunk handed to the solver (at least 1).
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
        self.layout.has_velocity
    }

    /// The statistics of the last successful [`ObservationFile::scan`].
    pub fn stats(&self) -> Option<&ScanStats> {
        self.scanned.as_ref()
    }

    /// Validates the whole file once and returns its statistics. Later passes check that
    /// they see the same number of rows, so a file changed in between is an error rather
    /// than a silently different solve.
    pub fn scan(&mut self) -> Result<ScanStats, FileError> {
        self.scanned = None;
        self.spill = None;
        let totals = self.drive(&|e| e, &mut |_, _| Ok(()), false)?;
        self.finish_scan(totals)
    }

    /// [`ObservationFile::scan`], writing the validated observations once to a compact
    /// binary scratch file in `dir` (the system temporary directory when `None`); every
    /// later pass reads that file instead of parsing the CSV again. The scratch file is
    /// unnamed and vanishes with the reader; memory stays constant in the number of rows.
    pub fn scan_and_spill(&mut self, dir: Option<&Path>) -> Result<ScanStats, FileError> {
        self.scanned = None;
        self.spill = None;
        let mut spill = ObservationSpill::create(dir)?;
        let totals = self.drive(&|e| e, &mut |_, obs| spill.push(&obs), false)?;
        spill.finish()?;
        let stats = self.finish_scan(totals)?;
        self.spill = Some(Arc::new(spill));
        Ok(stats)
    }

    /// Whether later passes read a scratch file rather than the CSV.
    pub fn is_spilled(&self) -> bool {
        self.spill.is_some()
    }

    fn finish_scan(&mut self, totals: PassTotals) -> Result<ScanStats, FileError> {
        if totals.rows == 0 {
            return Err(FileError::new(&self.path, FileErrorKind::NoRows).at_line(1));
        }
        let stats = ScanStats {
            rows: totals.rows,
            images: totals.images,
            min_rows_per_image: totals.min_rows,
            max_rows_per_image: totals.max_rows,
            mean_rows_per_image: totals.rows as f64 / totals.images.max(1) as f64,
            has_velocity: self.layout.has_velocity,
            columns: self.layout.names.clone(),
            ignored_columns: self.layout.ignored(),
            bytes: totals.bytes,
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
        self.drive(
            &wrap,
            &mut |_, obs| {
                chunk.push(obs);
                if chunk.len() == n {
                    visit(&chunk)?;
                    chunk.clear();
                }
                Ok(())
            },
            false,
        )?;
        if !chunk.is_empty() {
            visit(&chunk)?;
        }
        Ok(())
    }

    /// Every observation of the file in memory (tests, small files).
    pub fn read_all(&self) -> Result<Vec<Observation>, FileError> {
        let mut out = Vec::new();
        self.drive(
            &|e| e,
            &mut |_, obs| {
                out.push(obs);
                Ok(())
            },
            false,
        )?;
        Ok(out)
    }

    /// Every row as written, with the carried `star_id` and `mag` columns (tests, tools).
    pub fn read_rows(&self) -> Result<Vec<ObsRow>, FileError> {
        let mut out = Vec::new();
        self.drive(
            &|e| e,
            &mut |row, _| {
                out.push(*row);
                Ok(())
            },
            true,
        )?;
        Ok(out)
    }

    /// Every row as written, streamed (with the carried `star_id` and `mag` columns):
    /// how a converter reads a file too large to hold.
    pub fn try_for_each_row(
        &self,
        f: &mut dyn FnMut(&ObsRow, &Observation) -> Result<(), FileError>,
    ) -> Result<(), FileError> {
        self.drive(&|e| e, &mut |row, obs| f(row, &obs), true)?;
        Ok(())
    }

    /// The pass shared by everything above: read, parse, validate, convert.
    fn drive<E>(
        &self,
        wrap: &dyn Fn(FileError) -> E,
        on_row: &mut dyn FnMut(&ObsRow, Observation) -> Result<(), E>,
        carry_extras: bool,
    ) -> Result<PassTotals, E> {
        let path = &self.path;
        let file = File::open(path).map_err(|e| wrap(FileError::io(path, e)))?;
        let mut reader = LineReader::new(file);
        let at = |line: u64| move |k: FileErrorKind| wrap(FileError::new(path, k).at_line(line));
        let header = match reader.next_line().map_err(at(1))? {
            Some(r) => header_names(reader.bytes_of(r)),
            None => return Err(wrap(FileError::new(path, FileErrorKind::Empty))),
        };
        let layout = if carry_extras {
            Layout::from_header(header, true).map_err(|(k, c)| header_error(path, k, c))
        } else if header == self.layout.names {
            Ok(self.layout.clone())
        } else {
            Err(
                FileError::new(path, FileErrorKind::Changed("the header differs".into()))
                    .at_line(1),
            )
        }
        .map_err(wrap)?;
        let mut validator = RowValidator::new(self.detector);
        loop {
            let range = match reader.next_line() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(k) => return Err(at(reader.line + 1)(k)),
            };
            let line_no = reader.line;
            let line = reader.bytes_of(range);
            if is_blank(line) {
                continue;
            }
            let col_err = |k: FileErrorKind, c: usize| {
                wrap(
                    FileError::new(path, k)
                        .at_line(line_no)
                        .at_column(c + 1, layout.names[c].clone()),
                )
            };
            let row = parse_row(&layout, line).map_err(|(k, c)| match c {
                Some(c) => col_err(k, c),
                None => wrap(FileError::new(path, k).at_line(line_no)),
            })?;
            if validator.reached(self.image_limit, row.image) {
                break;
            }
            let obs = validator.check(&row, line_no).map_err(|(k, field)| {
                col_err(
                    k,
                    match field {
                        RowField::Image => layout.image_col,
                        RowField::Q(c) => layout.q_col[c],
                        RowField::S => layout.s_col,
                        RowField::L => layout.l_col,
                        RowField::Dec => layout.dec_col,
                    },
                )
            })?;
            on_row(&row, obs)?;
        }
        let totals = validator.finish();
        if let Some(stats) = &self.scanned {
            if stats.rows != totals.rows {
                return Err(wrap(FileError::new(
                    path,
                    FileErrorKind::Changed(format!(
                        "{} rows now, {} when scanned",
                        totals.rows, stats.rows
                    )),
                )));
            }
        }
        Ok(PassTotals {
            bytes: reader.bytes,
            ..totals
        })
    }
}

fn header_error(path: &Path, kind: FileErrorKind, col: usize) -> FileError {
    let e = FileError::new(path, kind).at_line(1);
    match &e.kind {
        FileErrorKind::DuplicateColumn(n) => {
            let n = n.clone();
            e.at_column(col + 1, n)
        }
        _ => e,
    }
}

fn read_layout(path: &Path, carry_extras: bool) -> Result<Layout, FileError> {
    let file = File::open(path).map_err(|e| FileError::io(path, e))?;
    let mut reader = LineReader::new(file);
    let header = match reader
        .next_line()
        .map_err(|k| FileError::new(path, k).at_line(1))?
    {
        Some(r) => header_names(reader.bytes_of(r)),
        None => return Err(FileError::new(path, FileErrorKind::Empty)),
    };
    if header.len() == 1 && header[0].is_empty() {
        return Err(FileError::new(path, FileErrorKind::Empty).at_line(1));
    }
    Layout::from_header(header, carry_extras).map_err(|(k, c)| header_error(path, k, c))
}

/// Splits and parses one data line; the error names the 0-based field when there is one.
#[inline]
fn parse_row(layout: &Layout, line: &[u8]) -> Result<ObsRow, (FileErrorKind, Option<usize>)> {
    let n = layout.roles.len();
    let mut row = ObsRow {
        image: 0,
        q: [0.0; 4],
        s: 0.0,
        l: 0.0,
        ra_deg: 0.0,
        dec_deg: 0.0,
        velocity_kms: None,
        star_id: None,
        mag: None,
    };
    let mut v = [0.0; 3];
    let mut rest = line;
    for (i, role) in layout.roles.iter().enumerate() {
        let field = match memchr(b',', rest) {
            Some(p) => {
                let f = &rest[..p];
                rest = &rest[p + 1..];
                if i + 1 == n {
                    let got = n + field_count(rest);
                    return Err((FileErrorKind::FieldCount { expected: n, got }, None));
                }
                f
            }
            None => {
                if i + 1 < n {
                    return Err((
                        FileErrorKind::FieldCount {
                            expected: n,
                            got: i + 1,
                        },
                        None,
                    ));
                }
                rest
            }
        };
        let num = |f: &[u8]| parse_f64(f).map_err(|k| (k, Some(i)));
        match *role {
            Role::Image => row.image = parse_u64(field).map_err(|k| (k, Some(i)))?,
            Role::Q(k) => row.q[k] = num(field)?,
            Role::S => row.s = num(field)?,
            Role::L => row.l = num(field)?,
            Role::Ra => row.ra_deg = num(field)?,
            Role::Dec => row.dec_deg = num(field)?,
            Role::V(k) => v[k] = num(field)?,
            Role::StarId => row.star_id = parse_u64(field).ok(),
            Role::Mag => row.mag = parse_f64(field).ok(),
            Role::Ignored => {}
        }
    }
    if layout.has_velocity {
        row.velocity_kms = Some(v);
    }
    Ok(row)
}

impl ObservationSource<Observation> for ObservationFile {
    fn pass(
        &mut self,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), EstimationError>,
    ) -> Result<(), EstimationError> {
        self.try_for_each_chunk(|e| EstimationError::Source(Box::new(e)), visit)
    }
}

/// Reads and validates every observation of `path` (tests, small files).
pub fn read_all(path: impl AsRef<Path>, detector: Detector) -> Result<Vec<Observation>, FileError> {
    ObservationFile::open(path, detector)?.read_all()
}

// ---------------------------------------------------------------------------------------
// The binary scratch file.

/// Bytes of one observation in a scratch file: image, attitude quaternion (normalised),
/// s, l, star direction, file line — eleven little-endian 8-byte words.
pub const SPILL_RECORD_BYTES: usize = 88;

/// Validated observations spilled once to an unnamed scratch file, so the solver's later
/// passes cost a sequential read and a copy instead of a parse (issue 6). The values are
/// the exact `f64`s the parser produced, so a solve gives the bit-identical answer.
#[derive(Debug)]
pub struct ObservationSpill {
    file: File,
    /// Where errors point: the scratch file has no name of its own.
    dir: PathBuf,
    writer: Option<BufWriter<File>>,
    rows: u64,
}

impl ObservationSpill {
    /// An empty scratch file in `dir` (the system temporary directory when `None`).
    pub fn create(dir: Option<&Path>) -> Result<Self, FileError> {
        let dir = dir
            .map(Path::to_path_buf)
            .unwrap_or_else(std::env::temp_dir);
        let file = tempfile::tempfile_in(&dir)
            .map_err(|e| FileError::new(&dir, FileErrorKind::Write(e)))?;
        let writer = file
            .try_clone()
            .map_err(|e| FileError::new(&dir, FileErrorKind::Write(e)))?;
        Ok(Self {
            file,
            dir,
            writer: Some(BufWriter::with_capacity(1 << 20, writer)),
            rows: 0,
        })
    }

    /// Appends one observation.
    pub fn push(&mut self, o: &Observation) -> Result<(), FileError> {
        let mut rec = [0u8; SPILL_RECORD_BYTES];
        let words: [u64; 11] = [
            o.image,
            o.attitude.q[0].to_bits(),
            o.attitude.q[1].to_bits(),
            o.attitude.q[2].to_bits(),
            o.attitude.q[3].to_bits(),
            o.s.to_bits(),
            o.l.to_bits(),
            o.star.x.to_bits(),
            o.star.y.to_bits(),
            o.star.z.to_bits(),
            o.line,
        ];
        for (dst, w) in rec.chunks_exact_mut(8).zip(words) {
            dst.copy_from_slice(&w.to_le_bytes());
        }
        let w = self.writer.as_mut().ok_or_else(|| {
            FileError::new(
                &self.dir,
                FileErrorKind::Invalid("scratch file already closed".into()),
            )
        })?;
        w.write_all(&rec)
            .map_err(|e| FileError::new(&self.dir, FileErrorKind::Write(e)))?;
        self.rows += 1;
        Ok(())
    }

    /// Flushes what was pushed; the file is then ready to be read.
    pub fn finish(&mut self) -> Result<(), FileError> {
        if let Some(w) = self.writer.take() {
            w.into_inner()
                .map_err(|e| FileError::new(&self.dir, FileErrorKind::Write(e.into_error())))?;
        }
        Ok(())
    }

    /// Observations in the file.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// One pass in chunks of `chunk_rows`, through one fixed buffer.
    pub fn try_for_each_chunk<E>(
        &self,
        chunk_rows: usize,
        wrap: &dyn Fn(FileError) -> E,
        visit: &mut dyn FnMut(&[Observation]) -> Result<(), E>,
    ) -> Result<(), E> {
        use std::os::unix::fs::FileExt;
        let chunk_rows = chunk_rows.max(1);
        let mut bytes = vec![0u8; chunk_rows * SPILL_RECORD_BYTES];
        let mut chunk: Vec<Observation> = Vec::with_capacity(chunk_rows);
        let mut done = 0u64;
        while done < self.rows {
            let n = (self.rows - done).min(chunk_rows as u64) as usize;
            let buf = &mut bytes[..n * SPILL_RECORD_BYTES];
            self.file
                .read_exact_at(buf, done * SPILL_RECORD_BYTES as u64)
                .map_err(|e| wrap(FileError::io(&self.dir, e)))?;
            chunk.clear();
            chunk.extend(buf.chunks_exact(SPILL_RECORD_BYTES).map(decode_record));
            visit(&chunk)?;
            done += n as u64;
        }
        Ok(())
    }
}

#[inline]
fn decode_record(rec: &[u8]) -> Observation {
    let w = |k: usize| u64::from_le_bytes(rec[8 * k..8 * k + 8].try_into().expect("8 bytes"));
    let f = |k: usize| f64::from_bits(w(k));
    Observation {
        image: w(0),
        // Stored already normalised: rebuilding through `Attitude::new` would divide by a
        // norm that rounds to 1 ± 1 ulp and could change the bits.
        attitude: Attitude {
            q: [f(1), f(2), f(3), f(4)],
        },
        s: f(5),
        l: f(6),
        star: Vector3::new(f(7), f(8), f(9)),
        line: w(10),
    }
}

// ---------------------------------------------------------------------------------------
// The writer.

/// Which optional columns a written file has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OutputColumns {
    pub velocity: bool,
    pub star_id: bool,
    pub mag: bool,
}

impl OutputColumns {
    /// The columns that `rows` need: velocity when every row has one (mixing is an error
    /// at write time), `star_id`/`mag` when any row has one.
    pub fn for_rows(rows: &[ObsRow]) -> Self {
        Self {
            velocity: rows.first().is_some_and(|r| r.velocity_kms.is_some()),
            star_id: rows.iter().any(|r| r.star_id.is_some()),
            mag: rows.iter().any(|r| r.mag.is_some()),
        }
    }

    fn header(&self) -> String {
        let mut h: Vec<&str> = REQUIRED_COLUMNS.to_vec();
        if self.velocity {
            h.extend(VELOCITY_COLUMNS);
        }
        if self.star_id {
            h.push("star_id");
        }
        if self.mag {
            h.push("mag");
        }
        h.join(",")
    }
}

/// Streams rows to an observation file. Floats are written in shortest round-trip form,
/// so reading the file back gives the identical `f64` values.
pub struct ObservationWriter<W: Write> {
    out: BufWriter<W>,
    path: PathBuf,
    columns: OutputColumns,
    line: u64,
    buf: ryu::Buffer,
}

impl ObservationWriter<File> {
    pub fn create(path: impl AsRef<Path>, columns: OutputColumns) -> Result<Self, FileError> {
        let path = path.as_ref();
        let file = File::create(path).map_err(|e| FileError::new(path, FileErrorKind::Write(e)))?;
        Self::new(file, path, columns)
    }
}

impl<W: Write> ObservationWriter<W> {
    /// Writes the header to `out`; `name` is used in error messages.
    pub fn new(
        out: W,
        name: impl Into<PathBuf>,
        columns: OutputColumns,
    ) -> Result<Self, FileError> {
        let mut w = Self {
            out: BufWriter::with_capacity(1 << 16, out),
            path: name.into(),
            columns,
            line: 1,
            buf: ryu::Buffer::new(),
        };
        let header = columns.header();
        writeln!(w.out, "{header}").map_err(|e| w.write_error(e))?;
        Ok(w)
    }

    fn write_error(&self, e: io::Error) -> FileError {
        FileError::new(&self.path, FileErrorKind::Write(e))
    }

    fn invalid(&self, msg: String) -> FileError {
        FileError::new(&self.path, FileErrorKind::Invalid(msg)).at_line(self.line + 1)
    }

    /// Appends one row.
    pub fn write_row(&mut self, row: &ObsRow) -> Result<(), FileError> {
        let mut values: Vec<(&str, f64)> = vec![
            ("q0", row.q[0]),
            ("q1", row.q[1]),
            ("q2", row.q[2]),
            ("q3", row.q[3]),
            ("s", row.s),
            ("l", row.l),
            ("ra_deg", row.ra_deg),
            ("dec_deg", row.dec_deg),
        ];
        match (self.columns.velocity, row.velocity_kms) {
            (true, Some(v)) => {
                values.extend([("vx_kms", v[0]), ("vy_kms", v[1]), ("vz_kms", v[2])])
            }
            (false, None) => {}
            (true, None) => {
                return Err(self.invalid(format!(
                    "image {}: row has no velocity but the file has velocity columns",
                    row.image
                )))
            }
            (false, Some(_)) => {
                return Err(self.invalid(format!(
                    "image {}: row has a velocity but the file has no velocity columns",
                    row.image
                )))
            }
        }
        if let Some((name, x)) = values.iter().find(|(_, x)| !x.is_finite()) {
            return Err(self.invalid(format!("column `{name}` is not finite ({x})")));
        }
        let mut line = String::with_capacity(256);
        line.push_str(itoa_u64(row.image).as_str());
        for (_, x) in &values {
            line.push(',');
            line.push_str(self.buf.format_finite(*x));
        }
        if self.columns.star_id {
            line.push(',');
            if let Some(id) = row.star_id {
                line.push_str(&itoa_u64(id));
            }
        }
        if self.columns.mag {
            line.push(',');
            if let Some(m) = row.mag.filter(|m| m.is_finite()) {
                line.push_str(self.buf.format_finite(m));
            }
        }
        line.push('\n');
        self.out
            .write_all(line.as_bytes())
            .map_err(|e| self.write_error(e))?;
        self.line += 1;
        Ok(())
    }

    /// Flushes and returns the underlying writer.
    pub fn finish(self) -> Result<W, FileError> {
        let path = self.path;
        self.out
            .into_inner()
            .map_err(|e| FileError::new(path, FileErrorKind::Write(e.into_error())))
    }
}

fn itoa_u64(v: u64) -> String {
    v.to_string()
}

impl fmt::Debug for ObservationWriter<File> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ObservationWriter")
            .field("path", &self.path)
            .field("line", &self.line)
            .finish()
    }
}

/// Writes `rows` to `path` with the columns they need ([`OutputColumns::for_rows`]).
pub fn write_observations(path: impl AsRef<Path>, rows: &[ObsRow]) -> Result<(), FileError> {
    let mut w = ObservationWriter::create(path, OutputColumns::for_rows(rows))?;
    for r in rows {
        w.write_row(r)?;
    }
    let file = w.finish()?;
    drop(file);
    Ok(())
}
