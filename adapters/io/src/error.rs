//! The crate-wide file error: every bad input of every navcal file names the file, the
//! 1-based line and the 1-based column with its name (docs/spec.md §8), never a panic.

use std::io;
use std::path::{Path, PathBuf};

use navcal_models::frames::Detector;

use crate::limits::{
    MAX_LINE, QUATERNION_NORM_TOLERANCE, REQUIRED_COLUMNS, SAME_ATTITUDE_TOLERANCE_ARCSEC,
};

/// What went wrong in a file.
#[derive(Debug, thiserror::Error)]
pub enum FileErrorKind {
    #[error("cannot read: {0}")]
    Io(io::Error),
    #[error("cannot write: {0}")]
    Write(io::Error),
    #[error("file is empty (the first line must be the header `{}`)", REQUIRED_COLUMNS.join(","))]
    Empty,
    #[error("missing required column{} {} (the first line must be the header, e.g. `{}`)",
        if .0.len() == 1 { "" } else { "s" },
        .0.iter().map(|c| format!("`{c}`")).collect::<Vec<_>>().join(", "),
        REQUIRED_COLUMNS.join(","))]
    MissingColumns(Vec<String>),
    #[error("column `{0}` appears twice in the header")]
    DuplicateColumn(String),
    #[error("expected {expected} fields (as in the header), found {got}")]
    FieldCount { expected: usize, got: usize },
    #[error("{}", if .0.is_empty() { "empty field, expected a number".to_string() } else { format!("not a number: {:?}", .0) })]
    NotANumber(String),
    #[error("not a non-negative integer: {0:?}")]
    NotAnInteger(String),
    #[error("not a finite number: {0:?} (NaN and infinity are not allowed)")]
    NotFinite(String),
    #[error("quaternion norm {norm:.9} differs from 1 by more than {QUATERNION_NORM_TOLERANCE:e}")]
    QuaternionNorm { norm: f64 },
    #[error("centroid (s, l) = ({s}, {l}) is off the {}", extent_text(detector))]
    OffDetector { s: f64, l: f64, detector: Detector },
    #[error("declination {0} deg is outside [-90, 90]")]
    Declination(f64),
    #[error(
        "image {image} reappears after rows of other images; the per-image attitude term \
(--attitude-sigma-arcsec, docs/spec.md §11.1) estimates one correction per image from all of its \
rows at once, so they must be contiguous: let navcal group them through its scratch file (drop \
--no-spill), or sort the rows by image, e.g. for a CSV whose first column is `image`: \
(head -n1 obs.csv; tail -n+2 obs.csv | sort -t, -k1,1n -s) > sorted.csv"
    )]
    NonContiguousImage { image: u64 },
    #[error("image {image}: this row's attitude is {arcsec:.4} arcsec from the one on line {first_line} \
(rows of one image share one attitude; quaternions are compared normalised and up to sign, \
tolerance {SAME_ATTITUDE_TOLERANCE_ARCSEC} arcsec)")]
    AttitudeMismatch {
        image: u64,
        first_line: u64,
        arcsec: f64,
    },
    #[error("no observation rows after the header")]
    NoRows,
    #[error("line longer than {MAX_LINE} bytes")]
    LineTooLong,
    #[error("file changed since it was scanned: {0}")]
    Changed(String),
    #[error("{0}")]
    Syntax(String),
    #[error("{0}")]
    Invalid(String),
}

/// An error in a file, with where it happened.
///
/// Displays as `obs.csv:12:6 (column `s`): not a number: "abc"`.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", location(path, *line, *column, column_name.as_deref()))]
pub struct FileError {
    pub path: PathBuf,
    /// 1-based line (the header of a CSV file is line 1).
    pub line: Option<u64>,
    /// 1-based column: the field number of a CSV row, the character of a TOML/JSON line.
    pub column: Option<usize>,
    /// Name of the CSV column or the TOML/JSON key, when known.
    pub column_name: Option<String>,
    pub kind: FileErrorKind,
}

fn location(path: &Path, line: Option<u64>, column: Option<usize>, name: Option<&str>) -> String {
    let mut s = path.display().to_string();
    if let Some(l) = line {
        s.push_str(&format!(":{l}"));
        if let Some(c) = column {
            s.push_str(&format!(":{c}"));
        }
    }
    if let Some(n) = name {
        s.push_str(&format!(" (column `{n}`)"));
    }
    s
}

impl FileError {
    pub fn new(path: impl Into<PathBuf>, kind: FileErrorKind) -> Self {
        Self {
            path: path.into(),
            line: None,
            column: None,
            column_name: None,
            kind,
        }
    }

    pub fn at_line(mut self, line: u64) -> Self {
        self.line = Some(line);
        self
    }

    pub fn at_column(mut self, column: usize, name: impl Into<String>) -> Self {
        self.column = Some(column);
        self.column_name = Some(name.into());
        self
    }

    pub fn at_position(mut self, line: u64, column: usize) -> Self {
        self.line = Some(line);
        self.column = Some(column);
        self
    }

    /// A read failure of `path`. A directory where a file was expected is said in words
    /// (the OS's "Is a directory (os error 21)" names no fix).
    pub fn io(path: &Path, e: io::Error) -> Self {
        let e = if e.kind() == io::ErrorKind::IsADirectory {
            io::Error::new(e.kind(), "it is a directory, not a file")
        } else {
            e
        };
        Self::new(path, FileErrorKind::Io(e))
    }
}

/// `512 x 512 detector ([-0.5, 511.5] x [-0.5, 511.5])`: the physical extent every reader
/// checks pixel positions against (docs/spec.md §2).
pub fn extent_text(d: &Detector) -> String {
    let ([s0, s1], [l0, l1]) = d.extent();
    format!(
        "{} x {} detector ([{s0}, {s1}] x [{l0}, {l1}])",
        d.width, d.height
    )
}
