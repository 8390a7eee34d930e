//! The attitude file `identify` reads (docs/spec.md §14.2, §14.4): `image,file,q0,q1,q2,q3[,t]`,
//! one row per image, the telemetry's quaternion scalar first (inertial J2000 → ADCS, `A(q)`
//! of docs/spec.md §2, as in the observation file). Columns found by name; `file` and `t` are
//! optional, others ignored. The norm must be within 1e-3 of 1 (as in docs/spec.md §8.1); an
//! image listed twice is an error naming both lines.

use std::fs::File;
use std::path::Path;

use navcal_io::fields::{
    field_count, header_names, is_blank, parse_f64, parse_u64, trim, LineReader,
};
use navcal_io::observations::validate::QUATERNION_NORM_TOLERANCE;
use navcal_io::{FileError, FileErrorKind};

/// The columns an attitude file must have.
pub const ATTITUDE_REQUIRED: [&str; 5] = ["image", "q0", "q1", "q2", "q3"];

/// One image's telemetry attitude.
#[derive(Clone, Debug, PartialEq)]
pub struct AttitudeRow {
    pub image: u64,
    /// The `file` column, or empty.
    pub file: String,
    /// The quaternion as written (scalar first).
    pub q: [f64; 4],
    /// File line (header is line 1).
    pub line: u64,
}

/// Reads an attitude file, rows in file order.
pub fn read_attitudes(path: impl AsRef<Path>) -> Result<Vec<AttitudeRow>, FileError> {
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
                    "file is empty (the first line must be the attitude header `{}`)",
                    "image,file,q0,q1,q2,q3"
                )),
            ))
        }
    };
    let col = |n: &str| header.iter().position(|h| h == n);
    let missing: Vec<String> = ATTITUDE_REQUIRED
        .iter()
        .filter(|c| col(c).is_none())
        .map(|c| format!("`{c}`"))
        .collect();
    if !missing.is_empty() {
        return Err(FileError::new(
            path,
            FileErrorKind::Invalid(format!(
                "not an attitude file: missing {} (the header must be `image,file,q0,q1,q2,q3[,t]`)",
                missing.join(", ")
            )),
        )
        .at_line(1));
    }
    let idx: Vec<usize> = ATTITUDE_REQUIRED.iter().map(|c| col(c).unwrap()).collect();
    let file_col = col("file");
    let n = header.len();
    let mut rows: Vec<AttitudeRow> = Vec::new();
    let mut seen = std::collections::HashMap::new();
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
        let image = parse_u64(fields[idx[0]]).map_err(|k| at(k, idx[0]))?;
        let mut q = [0.0; 4];
        for k in 0..4 {
            q[k] = parse_f64(fields[idx[k + 1]]).map_err(|e| at(e, idx[k + 1]))?;
        }
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(
                FileError::new(path, FileErrorKind::QuaternionNorm { norm }).at_line(line_no)
            );
        }
        if let Some(first) = seen.insert(image, line_no) {
            return Err(FileError::new(
                path,
                FileErrorKind::Invalid(format!(
                    "image {image} has a second attitude (the first is on line {first})"
                )),
            )
            .at_line(line_no));
        }
        let file = file_col
            .map(|c| String::from_utf8_lossy(trim(fields[c])).into_owned())
            .unwrap_or_default();
        rows.push(AttitudeRow {
            image,
            file,
            q,
            line: line_no,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("attitude.csv");
        std::fs::write(&p, text).unwrap();
        (dir, p)
    }

    #[test]
    fn reads_rows_with_and_without_time() {
        let (_d, p) = write("image,file,q0,q1,q2,q3,t\n4,x.png,1,0,0,0,12.5\n5,y.png,0,1,0,0,13\n");
        let rows = read_attitudes(&p).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(
            (rows[0].image, rows[0].file.as_str(), rows[0].q),
            (4, "x.png", [1.0, 0.0, 0.0, 0.0])
        );
        assert_eq!(rows[1].line, 3);
    }

    #[test]
    fn bad_rows_are_errors_at_their_place() {
        let (_d, p) = write("image,file,q0,q1,q2,q3\n0,a,1,0,0,x\n");
        let e = read_attitudes(&p).unwrap_err().to_string();
        assert!(e.contains("attitude.csv:2:6 (column `q3`)"), "{e}");
        let (_d, p) = write("image,file,q0,q1,q2,q3\n0,a,0.9,0,0,0\n");
        let e = read_attitudes(&p).unwrap_err().to_string();
        assert!(e.contains(":2") && e.contains("quaternion norm"), "{e}");
        let (_d, p) = write("image,file,q0,q1,q2,q3\n0,a,1,0,0,0\n0,b,1,0,0,0\n");
        let e = read_attitudes(&p).unwrap_err().to_string();
        assert!(e.contains(":3") && e.contains("line 2"), "{e}");
        let (_d, p) = write("image,s,l\n");
        let e = read_attitudes(&p).unwrap_err().to_string();
        assert!(
            e.contains("not an attitude file") && e.contains("`q0`"),
            "{e}"
        );
    }
}
