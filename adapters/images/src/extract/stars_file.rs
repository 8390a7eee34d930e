//! The stars file (docs/spec.md §14.3): one row per extracted star,
//! `image,file,s,l,sigma_s,sigma_l,flux,snr,fwhm_px,peak,npix,flags`, written atomically
//! and read back with errors that name file, line and column (the byte-level helpers and
//! the error type of `navcal-io`). Numbers are written with Rust's shortest round-trip
//! formatting, so a write–read cycle is exact.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use navcal_io::atomic::AtomicFile;
use navcal_io::fields::{header_names, is_blank, parse_f64, parse_u64, LineReader};
use navcal_io::{FileError, FileErrorKind};

use super::{Flags, Star};

/// The header, in order. Readers accept extra columns after (or between) these.
pub const STARS_COLUMNS: [&str; 12] = [
    "image", "file", "s", "l", "sigma_s", "sigma_l", "flux", "snr", "fwhm_px", "peak", "npix",
    "flags",
];

/// One row: a star of one image.
#[derive(Debug, Clone, PartialEq)]
pub struct StarRow {
    /// Image number (0-based, in the order the images were given).
    pub image: u64,
    /// The image file, as given on the command line.
    pub file: String,
    pub star: Star,
}

/// Writes a stars file row by row; nothing appears at the path until [`StarsWriter::finish`].
pub struct StarsWriter {
    out: BufWriter<AtomicFile>,
    path: PathBuf,
    rows: u64,
}

impl StarsWriter {
    pub fn create(path: impl AsRef<Path>) -> Result<Self, FileError> {
        let path = path.as_ref().to_path_buf();
        let err = |e| FileError::new(&path, FileErrorKind::Write(e));
        let mut out = BufWriter::new(AtomicFile::create(&path).map_err(err)?);
        writeln!(out, "{}", STARS_COLUMNS.join(",")).map_err(err)?;
        Ok(Self { out, path, rows: 0 })
    }

    pub fn write(&mut self, row: &StarRow) -> Result<(), FileError> {
        if row.file.contains([',', '\n', '\r']) {
            return Err(FileError::new(
                &self.path,
                FileErrorKind::Invalid(format!(
                    "image file name {:?} contains a comma or line break, which the stars file \
                     cannot hold",
                    row.file
                )),
            ));
        }
        let s = &row.star;
        writeln!(
            self.out,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            row.image,
            row.file,
            s.s,
            s.l,
            s.sigma_s,
            s.sigma_l,
            s.flux,
            s.snr,
            s.fwhm_px,
            s.peak,
            s.npix,
            s.flags
        )
        .map_err(|e| FileError::new(&self.path, FileErrorKind::Write(e)))?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flush and rename onto the final path.
    pub fn finish(self) -> Result<(), FileError> {
        let path = self.path;
        let err = |e| FileError::new(&path, FileErrorKind::Write(e));
        let file = self.out.into_inner().map_err(|e| err(e.into_error()))?;
        file.commit().map_err(err)
    }
}

/// Reads every row of a stars file.
pub fn read_stars(path: impl AsRef<Path>) -> Result<Vec<StarRow>, FileError> {
    Ok(read_stars_with_lines(path)?
        .into_iter()
        .map(|(_, r)| r)
        .collect())
}

/// Reads every row of a stars file with its file line (the header is line 1), for readers
/// that report rows by line (identification).
pub fn read_stars_with_lines(path: impl AsRef<Path>) -> Result<Vec<(u64, StarRow)>, FileError> {
    let path = path.as_ref();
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
                FileErrorKind::Invalid(format!(
                    "file is empty (the first line must be the header `{}`)",
                    STARS_COLUMNS.join(",")
                )),
            ))
        }
    };
    let missing: Vec<String> = STARS_COLUMNS
        .iter()
        .filter(|c| !header.iter().any(|h| h == *c))
        .map(|c| c.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(FileError::new(
            path,
            FileErrorKind::Invalid(format!(
                "missing column(s) {}: the header of a stars file is `{}`",
                missing
                    .iter()
                    .map(|c| format!("`{c}`"))
                    .collect::<Vec<_>>()
                    .join(", "),
                STARS_COLUMNS.join(",")
            )),
        )
        .at_line(1));
    }
    for (i, n) in header.iter().enumerate() {
        if header[..i].contains(n) {
            return Err(
                FileError::new(path, FileErrorKind::DuplicateColumn(n.clone()))
                    .at_line(1)
                    .at_column(i + 1, n.clone()),
            );
        }
    }
    let col: Vec<usize> = STARS_COLUMNS
        .iter()
        .map(|c| header.iter().position(|h| h == c).unwrap_or(0))
        .collect();
    let mut rows = Vec::new();
    loop {
        let range = match reader.next_line() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(k) => return Err(FileError::new(path, k).at_line(reader.line + 1)),
        };
        let line_no = reader.line;
        let line = reader.bytes_of(range);
        if is_blank(line) {
            continue;
        }
        let fields: Vec<&[u8]> = line.split(|&b| b == b',').collect();
        if fields.len() != header.len() {
            return Err(FileError::new(
                path,
                FileErrorKind::FieldCount {
                    expected: header.len(),
                    got: fields.len(),
                },
            )
            .at_line(line_no));
        }
        let at = |k: usize, e: FileErrorKind| {
            FileError::new(path, e)
                .at_line(line_no)
                .at_column(col[k] + 1, STARS_COLUMNS[k])
        };
        let num = |k: usize| parse_f64(fields[col[k]]).map_err(|e| at(k, e));
        let int = |k: usize| parse_u64(fields[col[k]]).map_err(|e| at(k, e));
        let flags_text = String::from_utf8_lossy(fields[col[11]]);
        let flags = flags_text
            .trim()
            .parse::<Flags>()
            .map_err(|e| at(11, FileErrorKind::Invalid(e)))?;
        let star = Star {
            s: num(2)?,
            l: num(3)?,
            sigma_s: num(4)?,
            sigma_l: num(5)?,
            flux: num(6)?,
            snr: num(7)?,
            fwhm_px: num(8)?,
            peak: num(9)?,
            npix: int(10)?,
            flags,
        };
        if star.sigma_s < 0.0 || star.sigma_l < 0.0 {
            let k = if star.sigma_s < 0.0 { 4 } else { 5 };
            return Err(at(
                k,
                FileErrorKind::Invalid("a centroid σ cannot be negative".into()),
            ));
        }
        rows.push((
            line_no,
            StarRow {
                image: int(0)?,
                file: String::from_utf8_lossy(fields[col[1]]).trim().to_string(),
                star,
            },
        ));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(image: u64, s: f64, flags: Flags) -> StarRow {
        StarRow {
            image,
            file: format!("img_{image:03}.pgm"),
            star: Star {
                s,
                l: 17.0 / 3.0,
                sigma_s: 0.0123456789,
                sigma_l: 1e-7,
                flux: 12345.678,
                snr: 87.1,
                fwhm_px: 2.5,
                peak: 4000.25,
                npix: 31,
                flags,
            },
        }
    }

    #[test]
    fn write_then_read_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("stars.csv");
        let rows = vec![
            row(0, 1.0 / 3.0, Flags::NONE),
            row(0, 511.49, Flags::SATURATED | Flags::EDGE),
            row(4, 7.25, Flags::BLENDED | Flags::SUSPECT | Flags::NO_FIT),
        ];
        let mut w = StarsWriter::create(&path).unwrap();
        for r in &rows {
            w.write(r).unwrap();
        }
        w.finish().unwrap();
        assert_eq!(read_stars(&path).unwrap(), rows);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(&STARS_COLUMNS.join(",")), "{text}");
        assert!(text.contains(",saturated|edge\n"), "{text}");
    }

    #[test]
    fn bad_fields_name_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("stars.csv");
        let header = STARS_COLUMNS.join(",");
        std::fs::write(
            &path,
            format!("{header}\n0,a.pgm,1,2,0.1,0.1,100,10,2,50,9,\n0,a.pgm,1,x,0.1,0.1,100,10,2,50,9,\n"),
        )
        .unwrap();
        let e = read_stars(&path).unwrap_err().to_string();
        assert!(e.contains("stars.csv:3:4 (column `l`)"), "{e}");
        std::fs::write(
            &path,
            format!("{header}\n0,a.pgm,1,2,0.1,0.1,100,10,2,50,9,hot\n"),
        )
        .unwrap();
        let e = read_stars(&path).unwrap_err().to_string();
        assert!(
            e.contains(":2:12 (column `flags`)") && e.contains("hot"),
            "{e}"
        );
        std::fs::write(&path, "image,file,s\n").unwrap();
        let e = read_stars(&path).unwrap_err().to_string();
        assert!(e.contains("stars.csv:1") && e.contains("`sigma_s`"), "{e}");
    }
}
