//! The observation CSV writer (docs/spec.md §8): the required columns, optional velocity and
//! carried columns, shortest round-trip float printing.

use std::fmt;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::atomic::AtomicFile;
use crate::error::{FileError, FileErrorKind};
use crate::observations::csv::{REQUIRED_COLUMNS, VELOCITY_COLUMNS};
use crate::observations::row::ObsRow;

/// Which optional columns a written file has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OutputColumns {
    pub velocity: bool,
    pub star_id: bool,
    pub mag: bool,
    /// `sigma_s, sigma_l` (the centroid σ, px).
    pub centroid_sigma: bool,
    /// `t` (s) and `temp_c` (°C), each when any row has one (docs/spec.md §15).
    pub t: bool,
    pub temp_c: bool,
}

impl OutputColumns {
    /// The columns that `rows` need: velocity when every row has one (mixing is an error
    /// at write time), `star_id`/`mag` when any row has one.
    pub fn for_rows(rows: &[ObsRow]) -> Self {
        Self {
            velocity: rows.first().is_some_and(|r| r.velocity_kms.is_some()),
            star_id: rows.iter().any(|r| r.star_id.is_some()),
            mag: rows.iter().any(|r| r.mag.is_some()),
            centroid_sigma: rows.iter().any(|r| r.centroid_sigma_px.is_some()),
            t: rows.iter().any(|r| r.t.is_some()),
            temp_c: rows.iter().any(|r| r.temp_c.is_some()),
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
        if self.centroid_sigma {
            h.extend(["sigma_s", "sigma_l"]);
        }
        if self.t {
            h.push("t");
        }
        if self.temp_c {
            h.push("temp_c");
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

impl ObservationWriter<AtomicFile> {
    /// Starts writing `path`; the file appears there only when [`ObservationWriter::commit`]
    /// succeeds ([`crate::atomic`]).
    pub fn create(path: impl AsRef<Path>, columns: OutputColumns) -> Result<Self, FileError> {
        let path = path.as_ref();
        let file =
            AtomicFile::create(path).map_err(|e| FileError::new(path, FileErrorKind::Write(e)))?;
        Self::new(file, path, columns)
    }

    /// Flushes the rows and puts the file in place.
    pub fn commit(self) -> Result<(), FileError> {
        let path = self.path.clone();
        self.finish()?
            .commit()
            .map_err(|e| FileError::new(path, FileErrorKind::Write(e)))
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
        if self.columns.centroid_sigma {
            for k in 0..2 {
                line.push(',');
                if let Some(sg) = row.centroid_sigma_px.filter(|sg| sg[k].is_finite()) {
                    line.push_str(self.buf.format_finite(sg[k]));
                }
            }
        }
        for (on, v) in [(self.columns.t, row.t), (self.columns.temp_c, row.temp_c)] {
            if on {
                line.push(',');
                if let Some(v) = v.filter(|v| v.is_finite()) {
                    line.push_str(self.buf.format_finite(v));
                }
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

impl<W: Write> fmt::Debug for ObservationWriter<W> {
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
    w.commit()
}
