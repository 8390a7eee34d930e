//! The stars file `identify` reads (docs/spec.md §14.3, §14.4): the extraction's
//! `STARS.csv`, `image,file,s,l,sigma_s,sigma_l,flux,snr,fwhm_px,peak,npix,flags`, columns
//! found by name. Required here: `image, s, l, sigma_s, sigma_l, flux, snr`; `file` and
//! `flags` are optional (empty name, flags 0), the rest is ignored.
//!
//! A minimal reader on navcal-io's CSV fields and errors (every bad value names
//! file:line:column); the extraction's own reader and this one are to become one.

use std::fs::File;
use std::path::Path;

use navcal_io::fields::{field_count, header_names, is_blank, parse_f64, parse_u64, LineReader};
use navcal_io::{FileError, FileErrorKind};

use super::Detection;

/// The columns a stars file must have.
pub const STARS_REQUIRED: [&str; 7] = ["image", "s", "l", "sigma_s", "sigma_l", "flux", "snr"];

/// A stars file: every detection in file order, with its image's file name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StarsFile {
    pub detections: Vec<Detection>,
    /// `(image, file)` in order of first appearance (the `file` column, or empty).
    pub files: Vec<(u64, String)>,
    /// File line of each detection (header is line 1).
    pub lines: Vec<u64>,
}

/// Reads a stars file.
pub fn read_stars(path: impl AsRef<Path>) -> Result<StarsFile, FileError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| FileError::io(path, e))?;
    let mut reader = LineReader::new(file);
    let header = match reader
        .next_line()
        .map_err(|k| FileError::new(path, k).at_line(1))?
    {
        Some(r) => header_names(reader.bytes_of(r)),
        None => return Err(FileError::new(path, FileErrorKind::Invalid(empty_text()))),
    };
    let col = |n: &str| header.iter().position(|h| h == n);
    let missing: Vec<&str> = STARS_REQUIRED
        .iter()
        .copied()
        .filter(|c| col(c).is_none())
        .collect();
    if !missing.is_empty() {
        return Err(FileError::new(
            path,
            FileErrorKind::Invalid(format!(
                "not a stars file: missing column{} {} (the header must name {})",
                if missing.len() == 1 { "" } else { "s" },
                missing
                    .iter()
                    .map(|c| format!("`{c}`"))
                    .collect::<Vec<_>>()
                    .join(", "),
                STARS_REQUIRED.join(",")
            )),
        )
        .at_line(1));
    }
    let idx: Vec<usize> = STARS_REQUIRED.iter().map(|c| col(c).unwrap()).collect();
    let file_col = col("file");
    let flags_col = col("flags");
    let n = header.len();
    let mut out = StarsFile::default();
    while let Some(r) = reader
        .next_line()
        .map_err(|k| FileError::new(path, k).at_line(reader.line + 1))?
    {
        let line_no = reader.line;
        let line = reader.bytes_of(r);
        if is_blank(line) {
            continue;
        }
        let got = field_count(line);
        if got != n {
            return Err(
                FileError::new(path, FileErrorKind::FieldCount { expected: n, got })
                    .at_line(line_no),
            );
        }
        let fields: Vec<&[u8]> = line.split(|&b| b == b',').collect();
        let at = |k: FileErrorKind, c: usize| {
            FileError::new(path, k)
                .at_line(line_no)
                .at_column(c + 1, header[c].clone())
        };
        let num = |c: usize| parse_f64(fields[c]).map_err(|k| at(k, c));
        let image = parse_u64(fields[idx[0]]).map_err(|k| at(k, idx[0]))?;
        let (s, l) = (num(idx[1])?, num(idx[2])?);
        let (sigma_s, sigma_l) = (num(idx[3])?, num(idx[4])?);
        for (v, c) in [(sigma_s, idx[3]), (sigma_l, idx[4])] {
            if v < 0.0 {
                return Err(at(
                    FileErrorKind::Invalid(format!(
                        "a standard deviation cannot be negative ({v})"
                    )),
                    c,
                ));
            }
        }
        let (flux, snr) = (num(idx[5])?, num(idx[6])?);
        let flags = match flags_col {
            Some(c) => {
                let v = parse_u64(fields[c]).map_err(|k| at(k, c))?;
                u32::try_from(v).map_err(|_| {
                    at(
                        FileErrorKind::Invalid(format!("flags {v} do not fit in 32 bits")),
                        c,
                    )
                })?
            }
            None => 0,
        };
        if out.files.last().is_none_or(|(i, _)| *i != image)
            && !out.files.iter().any(|(i, _)| *i == image)
        {
            let name = file_col
                .map(|c| String::from_utf8_lossy(navcal_io::fields::trim(fields[c])).into_owned())
                .unwrap_or_default();
            out.files.push((image, name));
        }
        out.detections.push(Detection {
            image,
            s,
            l,
            sigma_s,
            sigma_l,
            flux,
            snr,
            flags,
        });
        out.lines.push(line_no);
    }
    Ok(out)
}

fn empty_text() -> String {
    format!(
        "file is empty (the first line must be the stars header, e.g. `{}`)",
        STARS_REQUIRED.join(",")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("STARS.csv");
        std::fs::write(&p, text).unwrap();
        (dir, p)
    }

    #[test]
    fn reads_the_extraction_columns() {
        let (_d, p) = write(
            "image,file,s,l,sigma_s,sigma_l,flux,snr,fwhm_px,peak,npix,flags\n\
             0,a.fits,10.5,20.25,0.1,0.2,1500,42,2.1,300,9,0\n\
             \n\
             3,b.fits,1,2,0.3,0.3,10,5,2,3,4,2\n",
        );
        let f = read_stars(&p).unwrap();
        assert_eq!(f.detections.len(), 2);
        let d = f.detections[0];
        assert_eq!(
            (d.image, d.s, d.l, d.sigma_l, d.flux, d.snr),
            (0, 10.5, 20.25, 0.2, 1500.0, 42.0)
        );
        assert_eq!(f.detections[1].flags, 2);
        assert_eq!(f.files, vec![(0, "a.fits".into()), (3, "b.fits".into())]);
        assert_eq!(f.lines, vec![2, 4]);
    }

    #[test]
    fn bad_values_name_file_line_and_column() {
        let (_d, p) = write("image,s,l,sigma_s,sigma_l,flux,snr\n0,1,2,0.1,0.1,5,abc\n");
        let e = read_stars(&p).unwrap_err().to_string();
        assert!(e.contains("STARS.csv:2:7 (column `snr`)"), "{e}");
        let (_d, p) = write("image,s,l,sigma_s,sigma_l,flux,snr\n0,1,2,-0.1,0.1,5,7\n");
        let e = read_stars(&p).unwrap_err().to_string();
        assert!(e.contains(":2:4") && e.contains("negative"), "{e}");
        let (_d, p) = write("image,s,l,sigma_s,flux,snr\n0,1,2,0.1,5,7\n");
        let e = read_stars(&p).unwrap_err().to_string();
        assert!(e.contains("STARS.csv:1") && e.contains("`sigma_l`"), "{e}");
        let (_d, p) = write("image,s,l,sigma_s,sigma_l,flux,snr\n0,1,2,0.1,5,7\n");
        let e = read_stars(&p).unwrap_err().to_string();
        assert!(e.contains(":2") && e.contains("expected 7 fields"), "{e}");
        let (_d, p) = write("");
        let e = read_stars(&p).unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
    }
}
