//! The observation CSV of docs/spec.md §8 (`image,q0,q1,q2,q3,s,l,ra_deg,dec_deg`, header required,
//! optional `vx_kms,vy_kms,vz_kms` for stellar aberration, optional carried columns such as
//! `star_id, mag, t`): a streaming reader that is an [`ObservationSource`], a validating
//! [`ObservationFile::scan`], and the writer the simulator uses.
//!
//! The reader never holds the file as parsed observations: every pass re-reads it through a
//! fixed buffer and hands out chunks of [`DEFAULT_CHUNK_ROWS`] observations, so memory is
//! constant in the number of rows (docs/spec.md §5). Parsing is byte-level (memchr for separators,
//! Eisel–Lemire float parsing) because a year of telemetry is hundreds of millions of rows
//! (target ≥ 300 MB/s on one core).
//!
//! Every bad input is a [`FileError`] naming the file, the 1-based line (the header is
//! line 1) and the 1-based column with its name — never a panic and never a silently wrong
//! row.
//! `scan()` runs the same validation once over the whole file so that the solver's later
//! passes cannot fail half-way (and a file changed between passes is detected).

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use memchr::memchr;
use navcal_models::frames::Detector;
use navcal_models::Observation;

use crate::error::{FileError, FileErrorKind};
use crate::fields::{field_count, header_names, is_blank, parse_f64, parse_u64, LineReader};
use crate::kind::FileKind;
pub use crate::limits::{REQUIRED_COLUMNS, VELOCITY_COLUMNS};
use crate::observations::reader::{ObservationReader, PassSetup, RowFormat};
use crate::observations::row::ObsRow;
use crate::observations::skipped::SkippedRows;
use crate::observations::spill::ObservationSpill;
use crate::observations::validate::{PassTotals, Reappearance, Rejection, RowField, RowValidator};

/// Rows per chunk handed to the solver.
pub const DEFAULT_CHUNK_ROWS: usize = 8192;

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
    /// `sigma_s` (0) or `sigma_l` (1).
    Sigma(usize),
    /// `t` (time, s) and `temp_c` (temperature, °C): what a parameter's dependence is
    /// evaluated at (docs/spec.md §15).
    Time,
    Temp,
    Ignored,
}

/// The docs/spec.md §8 columns a header lacks: every required one, and the other velocity columns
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

/// The optional columns navcal uses or carries by name (docs/spec.md §8.1).
pub const OPTIONAL_COLUMNS: [&str; 9] = [
    "vx_kms", "vy_kms", "vz_kms", "star_id", "mag", "sigma_s", "sigma_l", "t", "temp_c",
];

/// The known optional column an unrecognised header name was probably meant to be
/// (`vx_km_s`, `VX_KMS`, `vx_kmss` for `vx_kms`): equal after dropping case and `_`, `-`,
/// spaces, or one edit away. A near miss silently turns a feature off (no aberration
/// correction without the velocity columns), so readers report it.
pub fn near_miss(name: &str) -> Option<&'static str> {
    let norm = |s: &str| -> Vec<char> {
        s.chars()
            .filter(|c| !matches!(c, '_' | '-' | ' '))
            .flat_map(char::to_lowercase)
            .collect()
    };
    if OPTIONAL_COLUMNS.contains(&name) || REQUIRED_COLUMNS.contains(&name) {
        return None;
    }
    let n = norm(name);
    OPTIONAL_COLUMNS
        .iter()
        .map(|c| (edit_distance(&norm(c), &n), *c))
        .filter(|&(d, c)| d == 0 || (c.len() > 3 && d <= 1))
        .min_by_key(|&(d, _)| d)
        .map(|(_, c)| c)
}

/// Levenshtein distance.
fn edit_distance(a: &[char], b: &[char]) -> usize {
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.iter().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != cb))
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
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
                // The centroid σ is data of the observation (the per-row weights of
                // `--centroid-sigma-from-file`), so every pass reads it.
                "sigma_s" => Role::Sigma(0),
                "sigma_l" => Role::Sigma(1),
                // Data of the observation like σ: a dependence (docs/spec.md §15) reads them.
                "t" => Role::Time,
                "temp_c" => Role::Temp,
                _ => Role::Ignored,
            });
        }
        let missing = missing_columns(&names);
        if !missing.is_empty() {
            let header = names.join(",");
            return Err(
                match FileKind::mismatch(&header, FileKind::ObservationCsv) {
                    Some(m) => (FileErrorKind::Invalid(m), 0),
                    None => (FileErrorKind::MissingColumns(missing), 0),
                },
            );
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
            .filter(|(_, r)| {
                matches!(
                    r,
                    Role::Ignored
                        | Role::StarId
                        | Role::Mag
                        | Role::Sigma(_)
                        | Role::Time
                        | Role::Temp
                )
            })
            .map(|(n, _)| n.clone())
            .collect()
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
    /// Rows passed over under [`BadRows::Skip`] (docs/spec.md §8.4).
    #[serde(default)]
    pub skipped: SkippedRows,
    /// Where an image first comes back after rows of other images (docs/spec.md §8.1);
    /// `None` when the rows of every image are contiguous.
    #[serde(default)]
    pub first_reappearance: Option<Reappearance>,
}

/// A streaming, validating reader of one observation CSV (the reader of
/// [`crate::observations::reader`] over [`CsvRows`]).
pub type ObservationFile = ObservationReader<CsvRows>;

/// The CSV as a row format: its header's layout.
#[derive(Clone, Debug)]
pub struct CsvRows {
    layout: Layout,
}

impl RowFormat for CsvRows {
    fn open(path: &Path) -> Result<Self, FileError> {
        Ok(Self {
            layout: read_layout(path, false)?,
        })
    }

    fn has_velocity(&self) -> bool {
        self.layout.has_velocity
    }

    fn names(&self) -> &[String] {
        &self.layout.names
    }

    fn ignored(&self) -> Vec<String> {
        self.layout.ignored()
    }

    fn image_column(&self) -> usize {
        self.layout.image_col
    }

    /// The header is line 1, so a file of a header alone has no row at line 1's end.
    fn no_rows(path: &Path) -> FileError {
        FileError::new(path, FileErrorKind::NoRows).at_line(1)
    }

    fn bytes(_: &Path, totals: &PassTotals) -> u64 {
        totals.bytes
    }

    /// The pass shared by everything above: read, parse, validate, convert. Under
    /// [`Tracking::Increasing`] the pass stops at the first row of an earlier image: the
    /// scan's totals then say `unordered`, and after a scan that found the ids increasing
    /// the file has changed.
    fn drive<E>(
        &self,
        setup: &PassSetup<'_>,
        wrap: &dyn Fn(FileError) -> E,
        on_row: &mut dyn FnMut(&ObsRow, Observation) -> Result<(), E>,
    ) -> Result<PassTotals, E> {
        let path = setup.path;
        let file = File::open(path).map_err(|e| wrap(FileError::io(path, e)))?;
        let mut reader = LineReader::new(file);
        let at = |line: u64| move |k: FileErrorKind| wrap(FileError::new(path, k).at_line(line));
        let header = match reader.next_line().map_err(at(1))? {
            Some(r) => header_names(reader.bytes_of(r)),
            None => return Err(wrap(FileError::new(path, FileErrorKind::Empty))),
        };
        let layout = if setup.carry_extras {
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
        let mut validator = RowValidator::new(setup.detector, setup.tracking);
        let mut skipped = SkippedRows::default();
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
                FileError::new(path, k)
                    .at_line(line_no)
                    .at_column(c + 1, layout.names[c].clone())
            };
            let row = match parse_row(&layout, line) {
                Ok(row) => row,
                Err((k, c)) => {
                    let e = match c {
                        Some(c) => col_err(k, c),
                        None => FileError::new(path, k).at_line(line_no),
                    };
                    skipped.take(setup.bad_rows, e).map_err(wrap)?;
                    continue;
                }
            };
            if validator.beyond(setup.image_limit, row.image) {
                continue;
            }
            match validator.check(&row, line_no) {
                Ok(obs) => on_row(&row, obs)?,
                Err(Rejection::Unordered) => {
                    return unordered(path, setup.scanned, validator, line_no).map_err(wrap)
                }
                Err(Rejection::Row(k, field)) => {
                    let c = match field {
                        RowField::Q(c) => layout.q_col[c],
                        RowField::S => layout.s_col,
                        RowField::L => layout.l_col,
                        RowField::Dec => layout.dec_col,
                    };
                    skipped.take(setup.bad_rows, col_err(k, c)).map_err(wrap)?;
                }
            }
        }
        let totals = validator.finish();
        Ok(PassTotals {
            bytes: reader.bytes,
            skipped,
            ..totals
        })
    }
}

/// The totals of a pass that stopped at a row of an earlier image under
/// [`Tracking::Increasing`]: a scan's (`scanned` is `None`) tell it to start again exactly;
/// after a scan that found the image ids increasing, the file has changed (shared with the
/// Arrow reader).
pub(crate) fn unordered(
    path: &Path,
    scanned: Option<&ScanStats>,
    validator: RowValidator,
    line: u64,
) -> Result<PassTotals, FileError> {
    match scanned {
        None => Ok(PassTotals {
            unordered: true,
            ..validator.finish()
        }),
        Some(_) => Err(FileError::new(
            path,
            FileErrorKind::Changed(
                "an image's rows now follow rows of a later image; when scanned the image ids only increased"
                    .into(),
            ),
        )
        .at_line(line)),
    }
}

/// The spill of [`ObservationFile::group_by_image`] and its Arrow twin: `None` when nothing
/// needs grouping, a sorted copy when it does and can be.
pub(crate) fn group_spill(
    path: &Path,
    spill: Option<&ObservationSpill>,
    again: Option<Reappearance>,
    image_col: usize,
) -> Result<Option<Arc<ObservationSpill>>, FileError> {
    let Some(again) = again else {
        return Ok(None);
    };
    match spill {
        Some(spill) => Ok(Some(Arc::new(spill.grouped_by_image()?))),
        None => Err(FileError::new(
            path,
            FileErrorKind::NonContiguousImage { image: again.image },
        )
        .at_line(again.line)
        .at_column(image_col + 1, "image")),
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
        centroid_sigma_px: None,
        t: None,
        temp_c: None,
    };
    let mut v = [0.0; 3];
    // A carried σ counts only when both axes parse.
    let mut sigma = [None; 2];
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
            Role::Sigma(k) => sigma[k] = parse_f64(field).ok(),
            // Carried like σ: a field that is not a finite number is absent, and a
            // dependence that needs it is an error at this row's line (docs/spec.md §15).
            Role::Time => row.t = parse_f64(field).ok().filter(|v| v.is_finite()),
            Role::Temp => row.temp_c = parse_f64(field).ok().filter(|v| v.is_finite()),
            Role::Ignored => {}
        }
    }
    if let [Some(a), Some(b)] = sigma {
        row.centroid_sigma_px = Some([a, b]);
    }
    if layout.has_velocity {
        row.velocity_kms = Some(v);
    }
    Ok(row)
}

/// Reads and validates every observation of `path` (tests, small files).
pub fn read_all(path: impl AsRef<Path>, detector: Detector) -> Result<Vec<Observation>, FileError> {
    ObservationFile::open(path, detector)?.read_all()
}
