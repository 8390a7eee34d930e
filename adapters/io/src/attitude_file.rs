//! The attitude-corrections CSV of `calibrate --attitude-out` (docs/spec.md §8.7): per image
//! the corrected quaternion, the estimated attitude error ε per ADCS axis and its 1-σ, in
//! arcseconds, and the rows behind it. Written streaming and atomically (`crate::atomic`);
//! read back by [`read`] (for tests and tools), which checks the header and every field.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use navcal_models::frames::Attitude;
use navcal_models::problems::AttitudeCorrection;

use crate::atomic::AtomicFile;
use crate::error::{FileError, FileErrorKind};

/// The header, the file's only accepted first line.
pub const HEADER: [&str; 12] = [
    "image",
    "q0",
    "q1",
    "q2",
    "q3",
    "dx_arcsec",
    "dy_arcsec",
    "dz_arcsec",
    "sigma_x_arcsec",
    "sigma_y_arcsec",
    "sigma_z_arcsec",
    "rows",
];

/// An attitude-corrections file being written; it appears at its path only on
/// [`AttitudeWriter::commit`].
pub struct AttitudeWriter {
    out: BufWriter<AtomicFile>,
    path: PathBuf,
    rows: u64,
}

impl AttitudeWriter {
    /// Starts the file (its folder must exist) with its header.
    pub fn create(path: &Path) -> Result<Self, FileError> {
        let write = |e| FileError::new(path, FileErrorKind::Write(e));
        let mut out = BufWriter::new(AtomicFile::create(path).map_err(write)?);
        writeln!(out, "{}", HEADER.join(",")).map_err(write)?;
        Ok(Self {
            out,
            path: path.to_path_buf(),
            rows: 0,
        })
    }

    /// Rows (images) written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// One image's row; floats in shortest round-trip form.
    pub fn write(&mut self, c: &AttitudeCorrection) -> Result<(), FileError> {
        let [q0, q1, q2, q3] = c.corrected.q;
        let [dx, dy, dz] = c.correction_arcsec;
        let [sx, sy, sz] = c.sigma_arcsec;
        self.rows += 1;
        writeln!(
            self.out,
            "{},{q0:?},{q1:?},{q2:?},{q3:?},{dx:?},{dy:?},{dz:?},{sx:?},{sy:?},{sz:?},{}",
            c.image, c.rows
        )
        .map_err(|e| FileError::new(&self.path, FileErrorKind::Write(e)))
    }

    /// Flushes and renames the file onto its path.
    pub fn commit(self) -> Result<(), FileError> {
        let path = self.path;
        let write = |e| FileError::new(&path, FileErrorKind::Write(e));
        let file = self.out.into_inner().map_err(|e| write(e.into_error()))?;
        file.commit().map_err(write)
    }
}

/// Reads an attitude-corrections file: the header of [`HEADER`], then one row per image.
pub fn read(path: &Path) -> Result<Vec<AttitudeCorrection>, FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, e))?;
    let mut lines = text.lines().enumerate().map(|(i, l)| (i as u64 + 1, l));
    let header = lines.next().map(|(_, h)| h.trim()).unwrap_or_default();
    if header != HEADER.join(",") {
        return Err(FileError::new(
            path,
            FileErrorKind::Invalid(format!(
                "not an attitude-corrections file: the header must be `{}`",
                HEADER.join(",")
            )),
        )
        .at_line(1));
    }
    let mut out = Vec::new();
    for (line, text) in lines {
        if text.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        if fields.len() != HEADER.len() {
            return Err(FileError::new(
                path,
                FileErrorKind::FieldCount {
                    expected: HEADER.len(),
                    got: fields.len(),
                },
            )
            .at_line(line));
        }
        let at = |k: usize, kind| {
            FileError::new(path, kind)
                .at_line(line)
                .at_column(k + 1, HEADER[k])
        };
        let integer = |k: usize| {
            fields[k]
                .parse::<u64>()
                .map_err(|_| at(k, FileErrorKind::NotAnInteger(fields[k].into())))
        };
        let number = |k: usize| match fields[k].parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(at(k, FileErrorKind::NotFinite(fields[k].into()))),
            Err(_) => Err(at(k, FileErrorKind::NotANumber(fields[k].into()))),
        };
        let v = (1..=10).map(number).collect::<Result<Vec<f64>, _>>()?;
        out.push(AttitudeCorrection {
            image: integer(0)?,
            // Kept as written (a unit quaternion to rounding), so a read gives back the
            // written bits.
            corrected: Attitude {
                q: [v[0], v[1], v[2], v[3]],
            },
            correction_arcsec: [v[4], v[5], v[6]],
            sigma_arcsec: [v[7], v[8], v[9]],
            rows: integer(11)?,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(image: u64, k: f64) -> AttitudeCorrection {
        AttitudeCorrection {
            image,
            corrected: Attitude::new([0.3 + k, -0.5, 0.1 * k, 0.8]),
            correction_arcsec: [1.0 / 3.0 * k, -2.718_281_9, 1e-17],
            sigma_arcsec: [0.1 + k, std::f64::consts::PI, 7.25e3],
            rows: 17 + image,
        }
    }

    #[test]
    fn a_written_file_reads_back_bit_identical() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("att.csv");
        let rows: Vec<AttitudeCorrection> =
            (0..5).map(|i| sample(3 * i, i as f64 * 0.07)).collect();
        let mut w = AttitudeWriter::create(&path).unwrap();
        for r in &rows {
            w.write(r).unwrap();
        }
        assert!(!path.exists(), "visible before commit");
        assert_eq!(w.rows(), 5);
        w.commit().unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back, rows);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(
            "image,q0,q1,q2,q3,dx_arcsec,dy_arcsec,dz_arcsec,sigma_x_arcsec,sigma_y_arcsec,sigma_z_arcsec,rows\n"
        ));
    }

    #[test]
    fn an_uncommitted_file_leaves_nothing_and_bad_rows_are_named() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("att.csv");
        let mut w = AttitudeWriter::create(&path).unwrap();
        w.write(&sample(1, 0.0)).unwrap();
        drop(w);
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);

        std::fs::write(
            &path,
            format!("{}\n1,1,0,0,0,0.5,x,0,1,1,1,4\n", HEADER.join(",")),
        )
        .unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(
            e.ends_with("att.csv:2:7 (column `dy_arcsec`): not a number: \"x\""),
            "{e}"
        );
        std::fs::write(&path, "s,l\n1,2\n").unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(
            e.contains("att.csv:1: not an attitude-corrections file"),
            "{e}"
        );
    }
}
