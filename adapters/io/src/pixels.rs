//! The line-of-sight query of docs/spec.md §8/§9 (`navcal los`): read `PIXELS.csv` (header `s,l`,
//! or `s,l,q0,q1,q2,q3` for the inertial frame; columns found by name, extra columns
//! ignored), and write `s,l,x,y,z` — `s,l` echoed as given, the unit line of sight with 17
//! significant digits (`{:.16e}`, enough to round-trip every double).
//!
//! The ADCS line of sight is `Mᵀ u_cam`, the inertial one `A(q)ᵀ Mᵀ u_cam` (eq. 13), from
//! [`Calibration`]. Rows stream through one buffer: any number of pixels, constant memory.
//! Bad input is a [`FileError`] with file, line and column; pixels beyond the physical
//! detector area `[−0.5, W−0.5] × [−0.5, H−0.5]` are refused (the models are not defined
//! there).

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::Path;
use std::str::FromStr;

use nalgebra::Vector3;
use navcal_models::dependence::Conditions;
use navcal_models::frames::Attitude;
use navcal_models::projection;

use crate::calib_file::Calibration;
use crate::error::{extent_text, FileError, FileErrorKind};
use crate::fields::{field_count, header_names, is_blank, parse_f64, trim, LineReader};
use crate::kind::FileKind;
use crate::observations::validate::QUATERNION_NORM_TOLERANCE;

/// The frame of the answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Frame {
    /// ADCS (spacecraft body) frame; needs only `s,l`.
    #[default]
    Adcs,
    /// Inertial frame; needs the attitude `q0..q3` of each row.
    Inertial,
}

impl FromStr for Frame {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "adcs" => Ok(Frame::Adcs),
            "inertial" => Ok(Frame::Inertial),
            other => Err(format!(
                "unknown frame {other:?}, expected \"adcs\" or \"inertial\""
            )),
        }
    }
}

/// One query row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelRow {
    pub s: f64,
    pub l: f64,
    /// The attitude quaternion as written (scalar first), when the file has one.
    pub q: Option<[f64; 4]>,
    /// The row's `t` (s) and `temp_c` (°C) columns, when the file has them: the conditions
    /// a calibration with a dependence is evaluated at (docs/spec.md §15).
    pub t: Option<f64>,
    pub temp_c: Option<f64>,
    /// File line (header is line 1).
    pub line: u64,
}

/// Errors of the query: bad input, or the output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum LosError {
    #[error(transparent)]
    Input(#[from] FileError),
    #[error("cannot write the line-of-sight output: {0}")]
    Output(io::Error),
}

struct PixelLayout {
    names: Vec<String>,
    s: usize,
    l: usize,
    q: Option<[usize; 4]>,
    t: Option<usize>,
    temp_c: Option<usize>,
}

impl PixelLayout {
    fn from_header(path: &Path, names: Vec<String>, frame: Frame) -> Result<Self, FileError> {
        let col = |n: &str| names.iter().position(|x| x == n);
        let mut required = vec!["s", "l"];
        let q_names = ["q0", "q1", "q2", "q3"];
        let any_q = q_names.iter().any(|n| col(n).is_some());
        if frame == Frame::Inertial || any_q {
            required.extend(q_names);
        }
        let missing: Vec<String> = required
            .iter()
            .filter(|n| col(n).is_none())
            .map(|n| n.to_string())
            .collect();
        if !missing.is_empty() {
            let message = if let Some(m) = FileKind::mismatch(&names.join(","), FileKind::PixelsCsv)
            {
                m
            } else if frame == Frame::Inertial && !any_q {
                "the inertial frame needs the attitude of every pixel: header `s,l,q0,q1,q2,q3`"
                    .into()
            } else {
                // Not the observation header: a pixels file has its own (docs/spec.md §8.5).
                format!(
                    "missing column(s) {}: the header of a pixels file is `s,l` (or \
                     `s,l,q0,q1,q2,q3` with the attitude of each pixel)",
                    missing
                        .iter()
                        .map(|c| format!("`{c}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            };
            return Err(FileError::new(path, FileErrorKind::Invalid(message)).at_line(1));
        }
        for (i, n) in names.iter().enumerate() {
            if !n.is_empty() && names[..i].contains(n) {
                return Err(
                    FileError::new(path, FileErrorKind::DuplicateColumn(n.clone()))
                        .at_line(1)
                        .at_column(i + 1, n.clone()),
                );
            }
        }
        Ok(Self {
            s: col("s").unwrap(),
            l: col("l").unwrap(),
            q: any_q.then(|| q_names.map(|n| col(n).unwrap())),
            t: col("t"),
            temp_c: col("temp_c"),
            names,
        })
    }
}

type PixelVisitor<'a, E> = dyn FnMut(&PixelRow, &[u8], &[u8]) -> Result<(), E> + 'a;

/// Streams the rows of a pixels file; `on_row` gets each validated row and the raw bytes of
/// its `s` and `l` fields (for echoing).
fn for_each_pixel<E: From<FileError>>(
    calib: &Calibration,
    path: &Path,
    frame: Frame,
    on_row: &mut PixelVisitor<'_, E>,
) -> Result<u64, E> {
    let file = File::open(path).map_err(|e| FileError::io(path, e))?;
    let mut reader = LineReader::new(file);
    let header = match reader
        .next_line()
        .map_err(|k| FileError::new(path, k).at_line(1))?
    {
        Some(r) => header_names(reader.bytes_of(r)),
        None => {
            return Err(FileError::new(
                path,
                FileErrorKind::Invalid(
                    "file is empty (the first line must be the header `s,l`)".into(),
                ),
            )
            .into())
        }
    };
    let layout = PixelLayout::from_header(path, header, frame)?;
    let n = layout.names.len();
    let d = *calib.internal.detector();
    let mut rows = 0u64;
    loop {
        let range = match reader.next_line() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(k) => return Err(FileError::new(path, k).at_line(reader.line + 1).into()),
        };
        let line_no = reader.line;
        let line = reader.bytes_of(range);
        if is_blank(line) {
            continue;
        }
        let fields: Vec<&[u8]> = line.split(|&b| b == b',').collect();
        if fields.len() != n {
            return Err(FileError::new(
                path,
                FileErrorKind::FieldCount {
                    expected: n,
                    got: field_count(line),
                },
            )
            .at_line(line_no)
            .into());
        }
        let at = |c: usize, k: FileErrorKind| {
            FileError::new(path, k)
                .at_line(line_no)
                .at_column(c + 1, layout.names[c].clone())
        };
        let num = |c: usize| parse_f64(fields[c]).map_err(|k| at(c, k));
        let s = num(layout.s)?;
        let l = num(layout.l)?;
        if !d.on_detector(s, l) {
            let c = if d.on_detector(s, d.extent().1[0]) {
                layout.l
            } else {
                layout.s
            };
            return Err(at(
                c,
                FileErrorKind::Invalid(format!(
                    "pixel (s, l) = ({s}, {l}) is off the {}",
                    extent_text(&d)
                )),
            )
            .into());
        }
        let q = match layout.q {
            Some(cols) => {
                let q = [num(cols[0])?, num(cols[1])?, num(cols[2])?, num(cols[3])?];
                let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                    return Err(at(cols[0], FileErrorKind::QuaternionNorm { norm }).into());
                }
                Some(q)
            }
            None => None,
        };
        let row = PixelRow {
            s,
            l,
            q,
            t: layout.t.map(num).transpose()?,
            temp_c: layout.temp_c.map(num).transpose()?,
            line: line_no,
        };
        on_row(&row, trim(fields[layout.s]), trim(fields[layout.l]))?;
        rows += 1;
    }
    Ok(rows)
}

/// Every row of a pixels file (tests, tools).
pub fn read_pixels(
    calib: &Calibration,
    path: impl AsRef<Path>,
    frame: Frame,
) -> Result<Vec<PixelRow>, FileError> {
    let mut out = Vec::new();
    for_each_pixel::<FileError>(calib, path.as_ref(), frame, &mut |r, _, _| {
        out.push(*r);
        Ok(())
    })?;
    Ok(out)
}

/// Line of sight of one query row in `frame` (a calibration without a dependence).
pub fn line_of_sight(calib: &Calibration, row: &PixelRow, frame: Frame) -> Vector3<f64> {
    match (frame, row.q) {
        (Frame::Inertial, Some(q)) => calib.line_of_sight_inertial(row.s, row.l, &Attitude::new(q)),
        _ => calib.line_of_sight_adcs(row.s, row.l),
    }
}

/// Line of sight of one query row in `frame` at its conditions (the row's `t`, `temp_c`,
/// else `defaults`: `los --t/--temp-c`), docs/spec.md §15.
pub fn line_of_sight_at(
    calib: &Calibration,
    row: &PixelRow,
    frame: Frame,
    defaults: Conditions,
) -> Result<Vector3<f64>, String> {
    if calib.dependence.is_none() {
        return Ok(line_of_sight(calib, row, frame));
    }
    let at = Conditions {
        t: row.t.or(defaults.t),
        temp_c: row.temp_c.or(defaults.temp_c),
    };
    let (mounting, camera) = calib.at(at).map_err(|e| {
        // Name only what is missing (a user who gave --temp-c was told to give it again).
        let hint = match (at.t, at.temp_c) {
            (None, Some(_)) => "give the pixels file a `t` column, or `los --t SECONDS`",
            (Some(_), None) => "give the pixels file a `temp_c` column, or `los --temp-c CELSIUS`",
            _ => "give the pixels file `t` and `temp_c` columns, or `los --t` and `--temp-c`",
        };
        format!("{e}: {hint}")
    })?;
    let adcs = projection::adcs_line_of_sight(camera.as_ref(), &mounting, row.s, row.l);
    Ok(match (frame, row.q) {
        (Frame::Inertial, Some(q)) => projection::adcs_to_inertial(&Attitude::new(q), &adcs),
        _ => adcs,
    })
}

/// Answers the query of `pixels_path` into `out` (header `s,l,x,y,z`); returns the number
/// of rows written.
pub fn run_los(
    calib: &Calibration,
    pixels_path: impl AsRef<Path>,
    frame: Frame,
    out: &mut impl Write,
) -> Result<u64, LosError> {
    run_los_at(calib, pixels_path, frame, Conditions::default(), out)
}

/// [`run_los`] for a calibration whose parameters depend on temperature and time: each row
/// at its own `t`/`temp_c` columns, else at `defaults` (docs/spec.md §15). A row whose
/// conditions the dependence needs and that has none is an error at its line.
///
/// Validate first, then write: every row is read and every line of sight computed and
/// checked into a spool (memory up to [`LOS_SPOOL_BYTES`], then an unnamed scratch file),
/// which reaches `out` only when all are good — a failure never leaves a header and some
/// rows on stdout (a `> los.csv` redirect would keep them). The pixels file is read once
/// (a pipe works) and memory stays constant in the number of pixels.
pub fn run_los_at(
    calib: &Calibration,
    pixels_path: impl AsRef<Path>,
    frame: Frame,
    defaults: Conditions,
    out: &mut impl Write,
) -> Result<u64, LosError> {
    run_los_with(calib, pixels_path, frame, defaults, false, out)
}

/// [`run_los_at`], with `frame_column` adding a trailing `frame` column (`adcs` or
/// `inertial` on every row, `los --frame-column`, docs/spec.md §8.5): the output then names
/// its frame. The first five columns are those of the plain output, so a reader of
/// `s,l,x,y,z` by name or by position reads it unchanged.
pub fn run_los_with(
    calib: &Calibration,
    pixels_path: impl AsRef<Path>,
    frame: Frame,
    defaults: Conditions,
    frame_column: bool,
    out: &mut impl Write,
) -> Result<u64, LosError> {
    let path = pixels_path.as_ref();
    let mut w = BufWriter::with_capacity(1 << 16, tempfile::spooled_tempfile(LOS_SPOOL_BYTES));
    let (header, tail) = match (frame_column, frame) {
        (false, _) => ("s,l,x,y,z\n", ""),
        (true, Frame::Adcs) => ("s,l,x,y,z,frame\n", ",adcs"),
        (true, Frame::Inertial) => ("s,l,x,y,z,frame\n", ",inertial"),
    };
    w.write_all(header.as_bytes()).map_err(LosError::Output)?;
    let rows = for_each_pixel::<LosError>(calib, path, frame, &mut |row, s, l| {
        let u = checked_line_of_sight(calib, path, row, frame, defaults)?;
        w.write_all(s)
            .and_then(|_| w.write_all(b","))
            .and_then(|_| w.write_all(l))
            .and_then(|_| writeln!(w, ",{:.16e},{:.16e},{:.16e}{tail}", u.x, u.y, u.z))
            .map_err(LosError::Output)
    })?;
    let mut spool = w
        .into_inner()
        .map_err(|e| LosError::Output(e.into_error()))?;
    spool.seek(SeekFrom::Start(0)).map_err(LosError::Output)?;
    io::copy(&mut spool, out).map_err(LosError::Output)?;
    out.flush().map_err(LosError::Output)?;
    Ok(rows)
}

/// Bytes of `los` output held in memory before the spool moves to a scratch file.
pub const LOS_SPOOL_BYTES: usize = 8 << 20;

/// How far from 1 the norm of a computed line of sight may be: the models return unit
/// vectors to rounding, so anything farther is a calibration whose numbers overflowed.
const UNIT_TOLERANCE: f64 = 1e-9;

/// The line of sight of `row`, refused unless it is a finite unit vector (a calibration
/// with extreme coefficients, e.g. `k1 = 1e308` or `pixel_pitch_mm = 1e308`, gives NaN or
/// a zero vector: never written as a number).
fn checked_line_of_sight(
    calib: &Calibration,
    path: &Path,
    row: &PixelRow,
    frame: Frame,
    defaults: Conditions,
) -> Result<Vector3<f64>, FileError> {
    let at_row = |m: String| FileError::new(path, FileErrorKind::Invalid(m)).at_line(row.line);
    let u = line_of_sight_at(calib, row, frame, defaults).map_err(at_row)?;
    let finite = u.iter().all(|v| v.is_finite());
    if finite && (u.norm() - 1.0).abs() <= UNIT_TOLERANCE {
        return Ok(u);
    }
    Err(at_row(format!(
        "the calibration gives no line of sight at pixel (s, l) = ({}, {}): ({}, {}, {}){}; its parameters are out of any usable range ({})",
        row.s,
        row.l,
        u.x,
        u.y,
        u.z,
        if finite { format!(", norm {}", u.norm()) } else { String::new() },
        extreme_parameters(calib)
    )))
}

/// The calibration's largest parameters by magnitude, for the diagnostic.
fn extreme_parameters(calib: &Calibration) -> String {
    let model = &calib.internal;
    let d = model.detector();
    let mut all: Vec<(String, f64)> = model
        .parameters()
        .iter()
        .map(|p| p.name.to_string())
        .zip(model.values())
        .collect();
    all.push(("pixel_pitch_mm".into(), d.pixel_pitch_mm));
    all.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
    let listed: Vec<String> = all
        .iter()
        .filter(|(_, v)| !v.is_finite() || v.abs() > 1e6)
        .take(3)
        .map(|(n, v)| format!("{n} = {v:e}"))
        .collect();
    if listed.is_empty() {
        format!("model `{}`", model.kind())
    } else {
        format!("model `{}`: {}", model.kind(), listed.join(", "))
    }
}
