//! Reading `navcal los` output back (docs/spec.md §8.5): `s,l,x,y,z`, optionally with the
//! trailing `frame` column of `los --frame-column`. Columns are found by name, so either
//! shape reads; a row's frame is `None` when the file has no `frame` column (the plain
//! output does not say: the frame is the `--frame` the query was run with).

use std::fs::File;
use std::path::Path;

use nalgebra::Vector3;

use crate::error::{FileError, FileErrorKind};
use crate::fields::{field_count, header_names, is_blank, parse_f64, trim, LineReader};
use crate::pixels::Frame;

/// One row of a line-of-sight file.
#[derive(Clone, Debug, PartialEq)]
pub struct LosRow {
    /// `s` and `l` exactly as written (the query echoes its input's text).
    pub s: String,
    pub l: String,
    /// The unit line of sight.
    pub u: Vector3<f64>,
    /// The row's `frame` column, when the file has one.
    pub frame: Option<Frame>,
    /// File line (header is line 1).
    pub line: u64,
}

/// Every row of the line-of-sight file at `path`; a missing column, a bad number or an
/// unknown frame is an error at its line and column.
pub fn read_los(path: impl AsRef<Path>) -> Result<Vec<LosRow>, FileError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| FileError::io(path, e))?;
    let mut reader = LineReader::new(file);
    let names = match reader
        .next_line()
        .map_err(|k| FileError::new(path, k).at_line(1))?
    {
        Some(r) => header_names(reader.bytes_of(r)),
        None => Vec::new(),
    };
    let col = |n: &str| names.iter().position(|x| x == n);
    let need: Vec<&str> = ["s", "l", "x", "y", "z"]
        .into_iter()
        .filter(|n| col(n).is_none())
        .collect();
    if !need.is_empty() {
        let msg = format!(
            "missing column(s) {}: a line-of-sight file's header is `s,l,x,y,z` (or `s,l,x,y,z,frame`)",
            need.join(", ")
        );
        return Err(FileError::new(path, FileErrorKind::Invalid(msg)).at_line(1));
    }
    let [s, l, x, y, z] = ["s", "l", "x", "y", "z"].map(|n| col(n).unwrap());
    let frame_col = col("frame");
    let mut out = Vec::new();
    while let Some(range) = reader
        .next_line()
        .map_err(|k| FileError::new(path, k).at_line(reader.line + 1))?
    {
        let line_no = reader.line;
        let line = reader.bytes_of(range);
        if is_blank(line) {
            continue;
        }
        let fields: Vec<&[u8]> = line.split(|&b| b == b',').collect();
        let at = |c: usize, k: FileErrorKind| {
            FileError::new(path, k)
                .at_line(line_no)
                .at_column(c + 1, names[c].clone())
        };
        if fields.len() != names.len() {
            let got = field_count(line);
            let k = FileErrorKind::FieldCount {
                expected: names.len(),
                got,
            };
            return Err(FileError::new(path, k).at_line(line_no));
        }
        let num = |c: usize| parse_f64(fields[c]).map_err(|k| at(c, k));
        let text = |c: usize| String::from_utf8_lossy(trim(fields[c])).into_owned();
        let frame = match frame_col {
            Some(c) => Some(
                text(c)
                    .parse::<Frame>()
                    .map_err(|m| at(c, FileErrorKind::Invalid(m)))?,
            ),
            None => None,
        };
        out.push(LosRow {
            s: text(s),
            l: text(l),
            u: Vector3::new(num(x)?, num(y)?, num(z)?),
            frame,
            line: line_no,
        });
    }
    Ok(out)
}
